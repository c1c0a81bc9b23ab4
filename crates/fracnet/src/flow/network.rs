//! The flow network: broken interfaces connected to an injection point.
//!
//! Flow nodes are the geometric vertices of broken interfaces (a vertex is where the two
//! nodal groups of neighbouring fracture elements meet); junctions of any degree are
//! ordinary nodes. Elements are the broken interfaces, each with its two end nodes. Only
//! the part connected to a source through broken interfaces carries fluid: a newly broken
//! edge joins when it touches the network.

use crate::mesh::Mesh;
use std::collections::{BTreeMap, VecDeque};

/// One fracture element.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowElement {
    /// The interface it lies on.
    pub interface: u32,
    /// Flow nodes at the interface's vertices P and Q.
    pub nodes: [u32; 2],
    /// Length h_e, m.
    pub length: f64,
}

/// The connected fracture network.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FlowNetwork {
    /// Geometric vertex of each flow node (the first vertex of a source group).
    pub vertices: Vec<u32>,
    /// Flow node of a geometric vertex.
    pub node_of_vertex: BTreeMap<u32, u32>,
    /// Elements, sorted by interface index.
    pub elements: Vec<FlowElement>,
}

impl FlowNetwork {
    /// The broken interfaces (`broken(k)`) reachable from the `sources` through broken
    /// interfaces. Each source is a group of geometric vertices that share one flow node
    /// (the clusters of one well pumped together: the wellbore joins them at one
    /// pressure). Sources are nodes even when no broken interface touches them yet.
    pub fn connected(mesh: &Mesh, broken: impl Fn(usize) -> bool, sources: &[Vec<u32>]) -> Self {
        let mut by_vertex: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
        for (k, itf) in mesh.interfaces.iter().enumerate() {
            if broken(k) {
                for v in itf.vertices {
                    by_vertex.entry(v).or_default().push(k as u32);
                }
            }
        }
        let mut net = FlowNetwork::default();
        let mut queue: VecDeque<u32> = VecDeque::new();
        let mut taken = std::collections::BTreeSet::new();
        for group in sources {
            let Some(&first) = group.first() else {
                continue;
            };
            let node = match net.node_of_vertex.get(&first) {
                Some(&n) => n,
                None => {
                    net.vertices.push(first);
                    net.vertices.len() as u32 - 1
                }
            };
            for &s in group {
                if let std::collections::btree_map::Entry::Vacant(e) = net.node_of_vertex.entry(s) {
                    e.insert(node);
                    queue.push_back(s);
                }
            }
        }
        while let Some(v) = queue.pop_front() {
            for &k in by_vertex.get(&v).map(|x| x.as_slice()).unwrap_or(&[]) {
                if !taken.insert(k) {
                    continue;
                }
                for w in mesh.interfaces[k as usize].vertices {
                    if let std::collections::btree_map::Entry::Vacant(e) =
                        net.node_of_vertex.entry(w)
                    {
                        e.insert(net.vertices.len() as u32);
                        net.vertices.push(w);
                        queue.push_back(w);
                    }
                }
            }
        }
        for k in taken {
            let itf = &mesh.interfaces[k as usize];
            net.elements.push(FlowElement {
                interface: k,
                nodes: itf.vertices.map(|v| net.node_of_vertex[&v]),
                length: itf.length,
            });
        }
        net
    }

    /// Number of flow nodes.
    pub fn node_count(&self) -> usize {
        self.vertices.len()
    }

    /// Number of elements meeting at each node.
    pub fn degrees(&self) -> Vec<usize> {
        let mut d = vec![0; self.node_count()];
        for e in &self.elements {
            for n in e.nodes {
                d[n as usize] += 1;
            }
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{ConstraintSegment, InterfaceTag, MeshSpec};

    #[test]
    fn crack_and_branch_form_one_network_with_a_junction() {
        let mut spec = MeshSpec::rectangle(20.0, 20.0, 1.0, 3);
        spec.constraints = vec![
            ConstraintSegment {
                from: [4.0, 10.0],
                to: [16.0, 10.0],
                tag: InterfaceTag::NaturalFracture(0),
            },
            ConstraintSegment {
                from: [10.0, 10.0],
                to: [10.0, 16.0],
                tag: InterfaceTag::NaturalFracture(1),
            },
            // Not connected to the others.
            ConstraintSegment {
                from: [2.0, 2.0],
                to: [6.0, 3.0],
                tag: InterfaceTag::NaturalFracture(2),
            },
        ];
        let mesh = Mesh::build(&spec).unwrap();
        let broken = |k: usize| mesh.interfaces[k].tag != InterfaceTag::Matrix;
        let source = mesh.nearest_vertex([7.0, 10.0]) as u32;
        let net = FlowNetwork::connected(&mesh, broken, &[vec![source]]);
        let length: f64 = net.elements.iter().map(|e| e.length).sum();
        assert!((length - 18.0).abs() < 1e-9, "connected length {length}");
        let deg = net.degrees();
        assert_eq!(deg.iter().filter(|&&d| d == 3).count(), 1, "one T junction");
        assert_eq!(deg.iter().filter(|&&d| d == 1).count(), 3, "three tips");
        assert_eq!(net.node_count(), net.elements.len() + 1, "a tree");
    }
}
