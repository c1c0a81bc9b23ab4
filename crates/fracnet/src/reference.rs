//! Analytical solutions the verification cases compare against.
//!
//! Conventions: plane-strain modulus E' = E / (1 − ν²); w is the full opening (both faces).

/// Plane-strain modulus E' = E / (1 − ν²), Pa.
pub fn plane_strain_modulus(youngs_modulus: f64, poisson_ratio: f64) -> f64 {
    youngs_modulus / (1.0 - poisson_ratio * poisson_ratio)
}

/// Sneddon's pressurised line crack |x| < a under uniform net pressure p in an infinite
/// plane: opening w(x) = (4 p / E') √(a² − x²), m (zero outside the crack).
pub fn sneddon_opening(x: f64, half_length: f64, net_pressure: f64, e_prime: f64) -> f64 {
    let r = half_length * half_length - x * x;
    if r <= 0.0 {
        0.0
    } else {
        4.0 * net_pressure / e_prime * r.sqrt()
    }
}

/// Coulomb slip threshold of a plane: τ = S0 + tan φ σn (σn compression positive), Pa.
pub fn coulomb_shear_strength(cohesion: f64, friction_angle_deg: f64, normal_stress: f64) -> f64 {
    cohesion + friction_angle_deg.to_radians().tan() * normal_stress
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sneddon_centre_opening_and_volume() {
        let (a, p, e) = (5.0, 1e6, 50e9);
        assert!((sneddon_opening(0.0, a, p, e) - 4.0 * p * a / e).abs() < 1e-18);
        // Crack volume 2π p a² / E' by the trapezoid rule.
        let n = 200_000;
        let dx = 2.0 * a / n as f64;
        let v: f64 = (0..n)
            .map(|i| sneddon_opening(-a + (i as f64 + 0.5) * dx, a, p, e) * dx)
            .sum();
        let exact = 2.0 * std::f64::consts::PI * p * a * a / e;
        assert!((v - exact).abs() / exact < 1e-6);
    }
}
