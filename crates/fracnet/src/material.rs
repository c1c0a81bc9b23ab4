//! Elastic materials of the rock matrix, reduced to plane strain.
//!
//! The 2D model lies in a plane (x, y); the out-of-plane direction z is held at zero strain
//! (plane strain, ε_z = 0). Each material is given by its 3D compliance S (6×6 in Voigt
//! order xx, yy, zz, yz, zx, xy with engineering shear strains), eq. 2.14–2.17 of the
//! dissertation, and reduced to the in-plane 3×3 compliance
//!
//! ```text
//!   S'_ij = S_ij − S_i3 S_j3 / S_33        (i, j ∈ {xx, yy, xy})
//! ```
//!
//! whose inverse is the plane-strain stiffness D (σ = D ε, ε = [ε_xx, ε_yy, γ_xy]).
//! Anisotropic materials are then rotated in the plane by their dip.
//!
//! Transversely isotropic rock uses the *vertical-section* convention of the laminated
//! study (dissertation section 6): the model plane contains the symmetry axis. Material
//! axis 1 runs along the bedding in the plane, axis 2 is normal to the bedding (the
//! symmetry axis, modulus E_v), and the out-of-plane axis lies in the bedding (E_h).
//! `dip` rotates axis 1 counter-clockwise from +x. When G_v is not given it follows
//! Lekhnitskii's estimate, eq. 2.16: G_v = E_v E_h / (E_h (1 + 2ν_v) + E_v).
//!
//! Units: moduli in Pa, angles in degrees, Poisson's ratios dimensionless.

use serde::{Deserialize, Serialize};

/// A symmetric 3×3 matrix in Voigt notation (xx, yy, xy), row major.
pub type Mat3 = [[f64; 3]; 3];

/// Errors in elastic constants: each names the constant and the admissible range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MaterialError {
    #[error("{name} = {value} is out of range: {expected}")]
    OutOfRange {
        name: &'static str,
        value: f64,
        expected: &'static str,
    },
    #[error("the elastic constants do not give a positive-definite compliance ({detail})")]
    NotPositiveDefinite { detail: String },
}

/// Linear elasticity of the rock matrix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Elasticity {
    /// Isotropic: Young's modulus E (Pa) and Poisson's ratio ν, eq. 2.14.
    Isotropic {
        youngs_modulus: f64,
        poisson_ratio: f64,
    },
    /// Transversely isotropic (eq. 2.15), symmetry axis in the model plane, normal to the
    /// bedding; `dip` (degrees from +x) is the bedding direction.
    TransverselyIsotropic {
        e_h: f64,
        e_v: f64,
        nu_h: f64,
        nu_v: f64,
        /// Shear modulus in a plane containing the symmetry axis; eq. 2.16 when absent.
        g_v: Option<f64>,
        dip: f64,
    },
    /// Orthotropic (eq. 2.17): material axes x, y in the model plane rotated by
    /// `rotation` (degrees, counter-clockwise from +x), z out of plane. ν_ij is the
    /// contraction along j under a stress along i, so S_ij = −ν_ij / E_i.
    Orthotropic {
        e_x: f64,
        e_y: f64,
        e_z: f64,
        nu_xy: f64,
        nu_yz: f64,
        nu_zx: f64,
        g_xy: f64,
        /// Out-of-plane shear moduli do not enter a plane-strain model; accepted for
        /// completeness.
        g_yz: Option<f64>,
        g_zx: Option<f64>,
        rotation: f64,
    },
}

impl Elasticity {
    /// An isotropic material.
    pub fn isotropic(youngs_modulus: f64, poisson_ratio: f64) -> Self {
        Self::Isotropic {
            youngs_modulus,
            poisson_ratio,
        }
    }

    /// Checks every constant and that the compliance is positive definite.
    pub fn validate(&self) -> Result<(), MaterialError> {
        let positive = |name: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(MaterialError::OutOfRange {
                    name,
                    value,
                    expected: "a finite modulus > 0 Pa",
                })
            }
        };
        let finite = |name: &'static str, value: f64| {
            if value.is_finite() {
                Ok(())
            } else {
                Err(MaterialError::OutOfRange {
                    name,
                    value,
                    expected: "a finite number",
                })
            }
        };
        match *self {
            Self::Isotropic {
                youngs_modulus,
                poisson_ratio,
            } => {
                positive("youngs_modulus", youngs_modulus)?;
                if !(poisson_ratio > -1.0 && poisson_ratio < 0.5) {
                    return Err(MaterialError::OutOfRange {
                        name: "poisson_ratio",
                        value: poisson_ratio,
                        expected: "−1 < ν < 0.5",
                    });
                }
            }
            Self::TransverselyIsotropic {
                e_h,
                e_v,
                nu_h,
                nu_v,
                g_v,
                dip,
            } => {
                positive("e_h", e_h)?;
                positive("e_v", e_v)?;
                finite("dip", dip)?;
                if !(nu_h > -1.0 && nu_h < 1.0) {
                    return Err(MaterialError::OutOfRange {
                        name: "nu_h",
                        value: nu_h,
                        expected: "−1 < ν_h < 1",
                    });
                }
                finite("nu_v", nu_v)?;
                if let Some(g) = g_v {
                    positive("g_v", g)?;
                }
            }
            Self::Orthotropic {
                e_x,
                e_y,
                e_z,
                nu_xy,
                nu_yz,
                nu_zx,
                g_xy,
                g_yz,
                g_zx,
                rotation,
            } => {
                positive("e_x", e_x)?;
                positive("e_y", e_y)?;
                positive("e_z", e_z)?;
                positive("g_xy", g_xy)?;
                finite("nu_xy", nu_xy)?;
                finite("nu_yz", nu_yz)?;
                finite("nu_zx", nu_zx)?;
                finite("rotation", rotation)?;
                if let Some(g) = g_yz {
                    positive("g_yz", g)?;
                }
                if let Some(g) = g_zx {
                    positive("g_zx", g)?;
                }
            }
        }
        let s = self.compliance_3d_normal();
        // Positive definiteness of the 3×3 normal block (shear terms are diagonal).
        let m1 = s[0][0];
        let m2 = s[0][0] * s[1][1] - s[0][1] * s[1][0];
        let m3 = det3(&s);
        if !(m1 > 0.0 && m2 > 0.0 && m3 > 0.0) {
            return Err(MaterialError::NotPositiveDefinite {
                detail: format!(
                    "leading minors of the normal compliance {m1:.3e}, {m2:.3e}, {m3:.3e} must be > 0"
                ),
            });
        }
        Ok(())
    }

    /// Shear modulus G_v (Pa) of the transversely isotropic case: given, or eq. 2.16.
    pub fn lekhnitskii_g_v(e_h: f64, e_v: f64, nu_v: f64) -> f64 {
        e_v * e_h / (e_h * (1.0 + 2.0 * nu_v) + e_v)
    }

    /// Anisotropy factor K0 = (E_h / E_v) · ν_v / (1 − ν_h), eq. 6.1 (Amadei 1983);
    /// `None` for materials that are not transversely isotropic.
    pub fn anisotropy_factor(&self) -> Option<f64> {
        match *self {
            Self::TransverselyIsotropic {
                e_h,
                e_v,
                nu_h,
                nu_v,
                ..
            } => Some(e_h / e_v * nu_v / (1.0 - nu_h)),
            _ => None,
        }
    }

    /// The normal block of the 3D compliance in material axes (1, 2 in plane, 3 out of
    /// plane), 1/Pa.
    fn compliance_3d_normal(&self) -> Mat3 {
        match *self {
            Self::Isotropic {
                youngs_modulus: e,
                poisson_ratio: nu,
            } => [
                [1.0 / e, -nu / e, -nu / e],
                [-nu / e, 1.0 / e, -nu / e],
                [-nu / e, -nu / e, 1.0 / e],
            ],
            Self::TransverselyIsotropic {
                e_h,
                e_v,
                nu_h,
                nu_v,
                ..
            } => {
                // axis 1: along bedding (E_h), axis 2: symmetry axis (E_v), axis 3: along
                // bedding out of plane (E_h); ν_v couples the bedding plane and the axis.
                let s12 = -nu_v / e_v;
                [
                    [1.0 / e_h, s12, -nu_h / e_h],
                    [s12, 1.0 / e_v, s12],
                    [-nu_h / e_h, s12, 1.0 / e_h],
                ]
            }
            Self::Orthotropic {
                e_x,
                e_y,
                e_z,
                nu_xy,
                nu_yz,
                nu_zx,
                ..
            } => {
                let s12 = -nu_xy / e_x;
                let s23 = -nu_yz / e_y;
                let s31 = -nu_zx / e_z;
                [
                    [1.0 / e_x, s12, s31],
                    [s12, 1.0 / e_y, s23],
                    [s31, s23, 1.0 / e_z],
                ]
            }
        }
    }

    /// In-plane shear compliance 1/G_12 (1/Pa) in material axes.
    fn shear_compliance(&self) -> f64 {
        match *self {
            Self::Isotropic {
                youngs_modulus: e,
                poisson_ratio: nu,
            } => 2.0 * (1.0 + nu) / e,
            Self::TransverselyIsotropic {
                e_h,
                e_v,
                nu_v,
                g_v,
                ..
            } => 1.0 / g_v.unwrap_or_else(|| Self::lekhnitskii_g_v(e_h, e_v, nu_v)),
            Self::Orthotropic { g_xy, .. } => 1.0 / g_xy,
        }
    }

    /// Angle (degrees, counter-clockwise from +x) of material axis 1.
    fn axis_angle_deg(&self) -> f64 {
        match *self {
            Self::Isotropic { .. } => 0.0,
            Self::TransverselyIsotropic { dip, .. } => dip,
            Self::Orthotropic { rotation, .. } => rotation,
        }
    }

    /// In-plane compliance of the unconstrained material (no plane-strain reduction),
    /// global axes: used for the directional moduli of the interface springs.
    fn in_plane_compliance_3d(&self) -> Mat3 {
        let s = self.compliance_3d_normal();
        let local = [
            [s[0][0], s[0][1], 0.0],
            [s[1][0], s[1][1], 0.0],
            [0.0, 0.0, self.shear_compliance()],
        ];
        rotate_compliance(&local, self.axis_angle_deg())
    }

    /// Plane-strain compliance S' (1/Pa) in global axes: ε = S' σ.
    pub fn plane_strain_compliance(&self) -> Mat3 {
        let s = self.compliance_3d_normal();
        let r = |i: usize, j: usize| s[i][j] - s[i][2] * s[j][2] / s[2][2];
        let local = [
            [r(0, 0), r(0, 1), 0.0],
            [r(1, 0), r(1, 1), 0.0],
            [0.0, 0.0, self.shear_compliance()],
        ];
        rotate_compliance(&local, self.axis_angle_deg())
    }

    /// Plane-strain stiffness D (Pa) in global axes: σ = D ε with engineering γ_xy.
    pub fn plane_strain_stiffness(&self) -> Mat3 {
        invert3(&self.plane_strain_compliance())
    }

    /// Directional Young's modulus E(n) = 1 / (n⊗n : S : n⊗n) and shear modulus G(n)
    /// across a plane with unit normal `n` (Pa): the moduli of eq. 2.26–2.27 for an
    /// interface spring. For isotropic rock they are E and E / (2(1 + ν)).
    pub fn directional_moduli(&self, normal: [f64; 2]) -> (f64, f64) {
        let s = self.in_plane_compliance_3d();
        // Frame with axis 2 along the normal: axis 1 is the tangent, at angle θ − 90°.
        let theta = normal[1].atan2(normal[0]).to_degrees() - 90.0;
        let t = strain_rotation(theta);
        let sf = mat_mul(&mat_mul(&t, &s), &transpose(&t));
        (1.0 / sf[1][1], 1.0 / sf[2][2])
    }
}

/// Strain transformation T (engineering shear) from global to axes rotated by `deg`
/// counter-clockwise: ε_local = T ε_global.
pub fn strain_rotation(deg: f64) -> Mat3 {
    let (s, c) = deg.to_radians().sin_cos();
    [
        [c * c, s * s, c * s],
        [s * s, c * c, -c * s],
        [-2.0 * c * s, 2.0 * c * s, c * c - s * s],
    ]
}

/// Compliance given in axes rotated by `deg` expressed in global axes:
/// S_global = T⁻¹ S_local T⁻ᵀ.
fn rotate_compliance(local: &Mat3, deg: f64) -> Mat3 {
    let tinv = invert3(&strain_rotation(deg));
    mat_mul(&mat_mul(&tinv, local), &transpose(&tinv))
}

pub(crate) fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

pub(crate) fn transpose(a: &Mat3) -> Mat3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = a[j][i];
        }
    }
    c
}

fn det3(a: &Mat3) -> f64 {
    a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
}

/// Inverse of a 3×3 matrix (caller guarantees it is regular).
pub fn invert3(a: &Mat3) -> Mat3 {
    let d = det3(a);
    let c =
        |r0: usize, r1: usize, c0: usize, c1: usize| a[r0][c0] * a[r1][c1] - a[r0][c1] * a[r1][c0];
    [
        [c(1, 2, 1, 2) / d, -c(0, 2, 1, 2) / d, c(0, 1, 1, 2) / d],
        [-c(1, 2, 0, 2) / d, c(0, 2, 0, 2) / d, -c(0, 1, 0, 2) / d],
        [c(1, 2, 0, 1) / d, -c(0, 2, 0, 1) / d, c(0, 1, 0, 1) / d],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn isotropic_plane_strain_matches_lame_form() {
        let (e, nu) = (50.33e9, 0.2);
        let d = Elasticity::isotropic(e, nu).plane_strain_stiffness();
        let lambda = e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu));
        let mu = e / (2.0 * (1.0 + nu));
        assert_relative_eq!(d[0][0], lambda + 2.0 * mu, max_relative = 1e-12);
        assert_relative_eq!(d[0][1], lambda, max_relative = 1e-12);
        assert_relative_eq!(d[2][2], mu, max_relative = 1e-12);
        assert!(d[0][2].abs() < 1e-3 && d[1][2].abs() < 1e-3);
    }

    #[test]
    fn isotropic_is_rotation_invariant() {
        let m = Elasticity::isotropic(30e9, 0.25);
        let s = m.plane_strain_compliance();
        let r = rotate_compliance(&s, 37.0);
        for i in 0..3 {
            for j in 0..3 {
                assert!((s[i][j] - r[i][j]).abs() < 1e-12 * s[0][0].abs());
            }
        }
        let (en, gn) = m.directional_moduli([0.6, 0.8]);
        assert_relative_eq!(en, 30e9, max_relative = 1e-12);
        assert_relative_eq!(gn, 30e9 / 2.5, max_relative = 1e-12);
    }

    #[test]
    fn transversely_isotropic_axes_and_lekhnitskii() {
        let (e_h, e_v, nu_h, nu_v) = (40e9, 32e9, 0.21, 0.25);
        let m = Elasticity::TransverselyIsotropic {
            e_h,
            e_v,
            nu_h,
            nu_v,
            g_v: None,
            dip: 0.0,
        };
        m.validate().unwrap();
        let s = m.plane_strain_compliance();
        assert_relative_eq!(s[0][0], (1.0 - nu_h * nu_h) / e_h, max_relative = 1e-12);
        assert_relative_eq!(
            s[1][1],
            1.0 / e_v - nu_v * nu_v * e_h / (e_v * e_v),
            max_relative = 1e-12
        );
        assert_relative_eq!(s[0][1], -nu_v * (1.0 + nu_h) / e_v, max_relative = 1e-12);
        let g = Elasticity::lekhnitskii_g_v(e_h, e_v, nu_v);
        assert_relative_eq!(s[2][2], 1.0 / g, max_relative = 1e-12);
        // Directional moduli: along the bedding E_h, across it E_v.
        assert_relative_eq!(
            m.directional_moduli([1.0, 0.0]).0,
            e_h,
            max_relative = 1e-12
        );
        assert_relative_eq!(
            m.directional_moduli([0.0, 1.0]).0,
            e_v,
            max_relative = 1e-12
        );
        // Rotating by 90° swaps the axes.
        let m90 = Elasticity::TransverselyIsotropic {
            e_h,
            e_v,
            nu_h,
            nu_v,
            g_v: None,
            dip: 90.0,
        };
        let s90 = m90.plane_strain_compliance();
        assert_relative_eq!(s90[1][1], s[0][0], max_relative = 1e-9);
        assert_relative_eq!(s90[0][0], s[1][1], max_relative = 1e-9);
        let k0 = m.anisotropy_factor().unwrap();
        assert_relative_eq!(k0, 40.0 / 32.0 * 0.25 / 0.79, max_relative = 1e-12);
    }

    #[test]
    fn orthotropic_reduces_to_isotropic() {
        let (e, nu) = (20e9, 0.3);
        let m = Elasticity::Orthotropic {
            e_x: e,
            e_y: e,
            e_z: e,
            nu_xy: nu,
            nu_yz: nu,
            nu_zx: nu,
            g_xy: e / (2.0 * (1.0 + nu)),
            g_yz: None,
            g_zx: None,
            rotation: 12.0,
        };
        m.validate().unwrap();
        let a = m.plane_strain_stiffness();
        let b = Elasticity::isotropic(e, nu).plane_strain_stiffness();
        for i in 0..3 {
            for j in 0..3 {
                assert!((a[i][j] - b[i][j]).abs() < 1e-9 * b[0][0]);
            }
        }
    }

    #[test]
    fn rotated_stiffness_maps_rotated_strain() {
        // σ_local = D_local ε_local must equal the rotated global relation.
        let m = Elasticity::TransverselyIsotropic {
            e_h: 45e9,
            e_v: 25e9,
            nu_h: 0.2,
            nu_v: 0.3,
            g_v: Some(9e9),
            dip: 30.0,
        };
        let d = m.plane_strain_stiffness();
        // Uniaxial strain along the bedding direction (30°) in global components.
        let (s, c) = 30f64.to_radians().sin_cos();
        let eps = [c * c * 1e-4, s * s * 1e-4, 2.0 * c * s * 1e-4];
        let sig: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|k| d[i][k] * eps[k]).sum())
            .collect();
        // Normal stress along the bedding direction equals D_local[0][0] · 1e-4.
        let m0 = Elasticity::TransverselyIsotropic {
            e_h: 45e9,
            e_v: 25e9,
            nu_h: 0.2,
            nu_v: 0.3,
            g_v: Some(9e9),
            dip: 0.0,
        };
        let d0 = m0.plane_strain_stiffness();
        let sig_t = c * c * sig[0] + s * s * sig[1] + 2.0 * c * s * sig[2];
        assert_relative_eq!(sig_t, d0[0][0] * 1e-4, max_relative = 1e-10);
    }

    #[test]
    fn bad_constants_are_refused() {
        assert!(Elasticity::isotropic(-1.0, 0.2).validate().is_err());
        assert!(Elasticity::isotropic(1e9, 0.5).validate().is_err());
        assert!(Elasticity::isotropic(f64::NAN, 0.2).validate().is_err());
    }
}
