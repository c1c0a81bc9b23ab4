//! VTK output for ParaView: the triangles with displacement, stress and material
//! (`mesh_NNNN.vtu`), the interfaces as line cells with state, opening, failure mode and
//! tag (`interfaces_NNNN.vtu`), and a `.pvd` series listing them by simulated time.

use crate::mechanics::{spring_kinematics, FailureMode, MechModel, MechState};
use crate::mesh::InterfaceTag;
use std::path::Path;
use vtkio::model::{
    Attribute, Attributes, ByteOrder, CellType, Cells, DataArray, DataSet, ElementType,
    UnstructuredGridPiece, Version, VertexNumbers, Vtk,
};

fn grid(
    title: &str,
    points: Vec<f64>,
    connectivity: Vec<u64>,
    offsets: Vec<u64>,
    types: Vec<CellType>,
    data: Attributes,
) -> Vtk {
    Vtk {
        version: Version::new_xml(1, 0),
        title: title.into(),
        byte_order: ByteOrder::LittleEndian,
        file_path: None,
        data: DataSet::inline(UnstructuredGridPiece {
            points: points.into(),
            cells: Cells {
                cell_verts: VertexNumbers::XML {
                    connectivity,
                    offsets,
                },
                types,
            },
            data,
        }),
    }
}

fn scalars(name: &str, values: Vec<f64>) -> Attribute {
    Attribute::DataArray(DataArray::scalars(name, 1).with_data(values))
}

fn encode(vtk: Vtk) -> std::io::Result<Vec<u8>> {
    let mut buf = Vec::new();
    vtk.write_xml(&mut buf)
        .map_err(|e| std::io::Error::other(format!("{e:?}")))?;
    Ok(buf)
}

/// The triangles: points are the FDEM nodes (three per triangle, undeformed positions),
/// point data `displacement_m`, cell data `stress_xx_pa`, `stress_yy_pa`, `stress_xy_pa`
/// (tension positive) and `material`.
pub fn mesh_vtu(model: &MechModel, state: &MechState) -> std::io::Result<Vec<u8>> {
    let nt = model.mesh.triangles.len();
    let mut points = Vec::with_capacity(9 * nt);
    let mut disp = Vec::with_capacity(9 * nt);
    for n in 0..3 * nt {
        let p = model.mesh.node_position(n);
        points.extend([p[0], p[1], 0.0]);
        disp.extend([state.u[2 * n], state.u[2 * n + 1], 0.0]);
    }
    let (mut sxx, mut syy, mut sxy) = (
        Vec::with_capacity(nt),
        Vec::with_capacity(nt),
        Vec::with_capacity(nt),
    );
    for t in 0..nt {
        let s = model.element_stress(&state.u, t);
        sxx.push(s.xx);
        syy.push(s.yy);
        sxy.push(s.xy);
    }
    let data = Attributes {
        point: vec![Attribute::DataArray(DataArray {
            name: "displacement_m".into(),
            elem: ElementType::Vectors,
            data: disp.into(),
        })],
        cell: vec![
            scalars("stress_xx_pa", sxx),
            scalars("stress_yy_pa", syy),
            scalars("stress_xy_pa", sxy),
            scalars(
                "material",
                model.tri_material.iter().map(|&m| m as f64).collect(),
            ),
        ],
    };
    let connectivity = (0..3 * nt as u64).collect();
    let offsets = (1..=nt as u64).map(|i| 3 * i).collect();
    encode(grid(
        "fracnet triangles",
        points,
        connectivity,
        offsets,
        vec![CellType::Triangle; nt],
        data,
    ))
}

/// The interfaces as lines between their two vertices, with cell data `broken` (0/1),
/// `opening_m` (mean of the two springs, ≥ 0), `pressure_pa` (fluid pressure, one value per
/// interface as given), `failure_mode` (0 none, 1 tensile, 2 shear, 3 pre-existing) and
/// `tag` (0 matrix, 1 natural fracture, 2 bedding plane).
pub fn interfaces_vtu(
    model: &MechModel,
    state: &MechState,
    pressure: &[f64],
) -> std::io::Result<Vec<u8>> {
    let mesh = &model.mesh;
    let points: Vec<f64> = mesh
        .vertices
        .iter()
        .flat_map(|p| [p[0], p[1], 0.0])
        .collect();
    let ni = mesh.interfaces.len();
    let mut connectivity = Vec::with_capacity(2 * ni);
    let (mut broken, mut opening, mut mode, mut tag) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (k, itf) in mesh.interfaces.iter().enumerate() {
        connectivity.extend(itf.vertices.map(|v| v as u64));
        broken.push(state.failures[k].is_some() as u8 as f64);
        let g: f64 = [2 * k, 2 * k + 1]
            .iter()
            .map(|&s| spring_kinematics(model, state, &state.u, s).0.max(0.0))
            .sum();
        opening.push(if state.failures[k].is_some() {
            0.5 * g
        } else {
            0.0
        });
        mode.push(match state.failures[k].map(|f| f.mode) {
            None => 0.0,
            Some(FailureMode::Tensile) => 1.0,
            Some(FailureMode::Shear) => 2.0,
            Some(FailureMode::Initial) => 3.0,
        });
        tag.push(match itf.tag {
            InterfaceTag::Matrix => 0.0,
            InterfaceTag::NaturalFracture(_) => 1.0,
            InterfaceTag::BeddingPlane(_) => 2.0,
        });
    }
    let data = Attributes {
        point: Vec::new(),
        cell: vec![
            scalars("broken", broken),
            scalars("opening_m", opening),
            scalars("pressure_pa", pressure.to_vec()),
            scalars("failure_mode", mode),
            scalars("tag", tag),
        ],
    };
    let offsets = (1..=ni as u64).map(|i| 2 * i).collect();
    encode(grid(
        "fracnet interfaces",
        points,
        connectivity,
        offsets,
        vec![CellType::Line; ni],
        data,
    ))
}

/// Line segments (natural fractures) with cell data `set` (one value per segment).
pub fn segments_vtu(segments: &[([f64; 2], [f64; 2])], set: &[f64]) -> std::io::Result<Vec<u8>> {
    let points: Vec<f64> = segments
        .iter()
        .flat_map(|(a, b)| [a[0], a[1], 0.0, b[0], b[1], 0.0])
        .collect();
    let n = segments.len() as u64;
    let data = Attributes {
        point: Vec::new(),
        cell: vec![scalars("set", set.to_vec())],
    };
    encode(grid(
        "fracnet natural fractures",
        points,
        (0..2 * n).collect(),
        (1..=n).map(|i| 2 * i).collect(),
        vec![CellType::Line; segments.len()],
        data,
    ))
}

/// Writes frame `index` at simulated `time` into `dir` (both .vtu files, `pressure` per
/// interface) and rewrites the `fracnet.pvd` series with every frame listed in `times`.
pub fn write_frame(
    dir: &Path,
    index: usize,
    times: &[f64],
    model: &MechModel,
    state: &MechState,
    pressure: &[f64],
) -> std::io::Result<()> {
    super::write_atomic(
        &dir.join(format!("mesh_{index:04}.vtu")),
        &mesh_vtu(model, state)?,
    )?;
    super::write_atomic(
        &dir.join(format!("interfaces_{index:04}.vtu")),
        &interfaces_vtu(model, state, pressure)?,
    )?;
    let mut pvd = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n  <Collection>\n",
    );
    for (i, t) in times.iter().enumerate() {
        pvd.push_str(&format!(
            "    <DataSet timestep=\"{t}\" part=\"0\" file=\"mesh_{i:04}.vtu\"/>\n"
        ));
        pvd.push_str(&format!(
            "    <DataSet timestep=\"{t}\" part=\"1\" file=\"interfaces_{i:04}.vtu\"/>\n"
        ));
    }
    pvd.push_str("  </Collection>\n</VTKFile>\n");
    super::write_atomic(&dir.join("fracnet.pvd"), pvd.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use vtkio::model::Piece;

    #[test]
    fn frames_read_back_with_their_cells() {
        let model = crate::mechanics::test_model(5.0, 4.0, 2, 5e6, 6e6);
        let state = MechState::initial(&model);
        let tmp = crate::scratch("fracnet-vtk-");
        let dir = tmp.path();
        let pressure = vec![1e6; model.mesh.interfaces.len()];
        write_frame(dir, 0, &[0.0], &model, &state, &pressure).unwrap();
        let back = Vtk::import(dir.join("mesh_0000.vtu")).unwrap();
        match back.data {
            DataSet::UnstructuredGrid { pieces, .. } => match &pieces[0] {
                Piece::Inline(p) => {
                    assert_eq!(p.cells.types.len(), model.mesh.triangles.len());
                    assert_eq!(p.num_points(), 3 * model.mesh.triangles.len());
                    assert_eq!(p.data.cell.len(), 4);
                }
                _ => panic!("inline piece expected"),
            },
            _ => panic!("unstructured grid expected"),
        }
        let lines = Vtk::import(dir.join("interfaces_0000.vtu")).unwrap();
        match lines.data {
            DataSet::UnstructuredGrid { pieces, .. } => match &pieces[0] {
                Piece::Inline(p) => {
                    assert_eq!(p.cells.types.len(), model.mesh.interfaces.len());
                    // broken, opening, pressure, failure mode, tag.
                    assert_eq!(p.data.cell.len(), 5);
                }
                _ => panic!("inline piece expected"),
            },
            _ => panic!("unstructured grid expected"),
        }
        assert!(std::fs::read_to_string(dir.join("fracnet.pvd"))
            .unwrap()
            .contains("interfaces_0000.vtu"));
    }
}
