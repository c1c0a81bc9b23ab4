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

/// Scaled complementary error function exp(z²) erfc(z) for z ≥ 0 (Chebyshev fit of
/// Numerical Recipes' erfcc, fractional error below 1.2e-7), without overflow.
pub fn erfcx(z: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -1.26551223
        + t * (1.00002368
            + t * (0.37409196
                + t * (0.09678418
                    + t * (-0.18628806
                        + t * (0.27886807
                            + t * (-1.13520398
                                + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277))))))));
    t * poly.exp()
}

/// Carter's half-length of a KGD fracture of uniform width w̄ with total rate Q0 (per unit
/// height, both wings) and leak-off 2 C_L / √(t − τ) per unit length (both faces):
/// ℓ = Q0 w̄ / (8π C_L²) [exp(β²) erfc(β) + 2β/√π − 1], β = 2 C_L √(π t) / w̄, m.
pub fn carter_half_length(total_rate: f64, width: f64, coefficient: f64, t: f64) -> f64 {
    let beta = 2.0 * coefficient * (std::f64::consts::PI * t).sqrt() / width;
    total_rate * width / (8.0 * std::f64::consts::PI * coefficient * coefficient)
        * (erfcx(beta) + 2.0 * beta / std::f64::consts::PI.sqrt() - 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn carter_limits() {
        // Little leak-off (β = 0.01) stores almost all fluid: ℓ → Q0 t / (2 w̄) (1 − 0.75 β);
        // 2 % covers the β correction and erfcx's 1.2e-7 error against the β² bracket.
        let (q0, w, t) = (2e-3, 1e-3, 100.0);
        let c = 0.01 * w / (2.0 * (std::f64::consts::PI * t).sqrt());
        let l = carter_half_length(q0, w, c, t);
        assert!((l - q0 * t / (2.0 * w)).abs() / l < 0.02, "{l}");
        // Leak-off dominated (large β): ℓ → Q0 √t / (2π C).
        let c = 1e-2;
        let l = carter_half_length(q0, w, c, 1e4);
        let lim = q0 * 1e4f64.sqrt() / (2.0 * std::f64::consts::PI * c);
        assert!((l - lim).abs() / lim < 0.01, "{l} vs {lim}");
        assert!((erfcx(0.0) - 1.0).abs() < 2e-7);
    }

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
