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

/// Large-time half-length of a KGD fracture fed at total rate Q0 (per unit height) whose
/// fluid almost all leaks off through Carter's 2 C_L / √(t − τ): ℓ → Q0 √t / (π C'),
/// C' = 2 C_L, m.
pub fn leakoff_dominated_half_length(total_rate: f64, coefficient: f64, t: f64) -> f64 {
    total_rate * t.sqrt() / (std::f64::consts::PI * 2.0 * coefficient)
}

/// The KGD similarity solutions for a Newtonian fluid at constant total rate Q0 (per unit
/// height, both wings), no leak-off; ℓ is the half-length, w0 the inlet opening, p0 the
/// inlet net pressure. μ' = 12 μ, K' = √(32/π) K_Ic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kgd {
    /// Plane-strain modulus E', Pa.
    pub e_prime: f64,
    /// Fluid viscosity μ (not μ'), Pa·s.
    pub viscosity: f64,
    /// Total rate Q0, m²/s.
    pub rate: f64,
    /// Fracture toughness K_Ic, Pa·m^0.5.
    pub toughness: f64,
}

impl Kgd {
    fn mu_prime(&self) -> f64 {
        12.0 * self.viscosity
    }

    fn k_prime(&self) -> f64 {
        (32.0 / std::f64::consts::PI).sqrt() * self.toughness
    }

    /// Dimensionless toughness 𝒦 = K' / (E'³ μ' Q0)^(1/4).
    pub fn dimensionless_toughness(&self) -> f64 {
        self.k_prime() / (self.e_prime.powi(3) * self.mu_prime() * self.rate).powf(0.25)
    }

    /// Viscosity-dominated (M-vertex) half-length, inlet opening and inlet net pressure
    /// at time t: 0.61524 (E' Q0³ t⁴/μ')^(1/6), 1.1233 (μ' Q0³ t²/E')^(1/6),
    /// 0.5443 (μ' E'²/t)^(1/3) (Adachi & Detournay 2002; the 7-term series gives 0.61524
    /// for the length).
    pub fn viscosity_vertex(&self, t: f64) -> (f64, f64, f64) {
        let (e, m, q) = (self.e_prime, self.mu_prime(), self.rate);
        (
            0.61524 * (e * q.powi(3) * t.powi(4) / m).powf(1.0 / 6.0),
            1.1233 * (m * q.powi(3) * t * t / e).powf(1.0 / 6.0),
            0.5443 * (m * e * e / t).powf(1.0 / 3.0),
        )
    }

    /// Toughness-dominated (K-vertex, exact) half-length, inlet opening and uniform net
    /// pressure at time t: 0.932388 (E' Q0 t/K')^(2/3), 0.682784 (K'² Q0 t/E'²)^(1/3),
    /// 0.183074 (K'⁴/(E' Q0 t))^(1/3).
    pub fn toughness_vertex(&self, t: f64) -> (f64, f64, f64) {
        let (e, k, q) = (self.e_prime, self.k_prime(), self.rate);
        (
            0.932388 * (e * q * t / k).powf(2.0 / 3.0),
            0.682784 * (k * k * q * t / (e * e)).powf(1.0 / 3.0),
            0.183074 * (k.powi(4) / (e * q * t)).powf(1.0 / 3.0),
        )
    }
}

/// Constant-height (PKN) fracture fed at a constant one-wing rate q, Newtonian fluid, no
/// leak-off: x_f the half-length, w0 the largest opening at the wellbore, p0 the wellbore
/// net pressure. A map-view plane-strain model is not PKN; these are for comparison only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pkn {
    /// Plane-strain modulus E', Pa.
    pub e_prime: f64,
    /// Fluid viscosity μ, Pa·s.
    pub viscosity: f64,
    /// One-wing rate q, m³/s.
    pub wing_rate: f64,
    /// Fracture height h, m.
    pub height: f64,
}

impl Pkn {
    fn scales(&self, t: f64) -> (f64, f64, f64) {
        let (e, m, q, h) = (self.e_prime, self.viscosity, self.wing_rate, self.height);
        (
            (q.powi(3) * e / (m * h.powi(4))).powf(0.2) * t.powf(0.8),
            (q * q * m / (e * h)).powf(0.2) * t.powf(0.2),
            (e.powi(4) * m * q * q / h.powi(6)).powf(0.2) * t.powf(0.2),
        )
    }

    /// Nordgren's exact similarity solution at time t: x_f = 0.5786 (q³E'/(μh⁴))^(1/5)
    /// t^(4/5), w0 = 2.922 (q²μ/(E'h))^(1/5) t^(1/5), p0 = 1.461 (E'⁴μq²/h⁶)^(1/5) t^(1/5).
    pub fn nordgren(&self, t: f64) -> (f64, f64, f64) {
        let (l, w, p) = self.scales(t);
        (0.5786 * l, 2.922 * w, 1.461 * p)
    }

    /// The Perkins–Kern width with a volume balance (the dissertation's eq. 3.1–3.3, net of
    /// σ_h): 0.524, 3.04 and 1.52 in place of Nordgren's constants.
    pub fn perkins_kern(&self, t: f64) -> (f64, f64, f64) {
        let (l, w, p) = self.scales(t);
        (0.524 * l, 3.04 * w, 1.52 * p)
    }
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
        let lim = leakoff_dominated_half_length(q0, c, 1e4);
        assert!((l - lim).abs() / lim < 0.01, "{l} vs {lim}");
        assert!((erfcx(0.0) - 1.0).abs() < 2e-7);
    }

    #[test]
    fn kgd_vertices_are_consistent() {
        // K-vertex: the uniform pressure is K_Ic / √(π ℓ), and the volume π ℓ w0 / 2 of the
        // elliptical opening equals Q0 t (both to the 6 digits of the constants).
        let kgd = Kgd {
            e_prime: 20e9,
            viscosity: 1e-3,
            rate: 1e-4,
            toughness: 2e6,
        };
        let t = 100.0;
        let (l, w0, p) = kgd.toughness_vertex(t);
        let p_lefm = kgd.toughness / (std::f64::consts::PI * l).sqrt();
        assert!((p - p_lefm).abs() / p < 1e-5, "{p} vs {p_lefm}");
        let volume = std::f64::consts::PI * l * w0 / 2.0;
        assert!((volume - kgd.rate * t).abs() / volume < 1e-5);
        // M-vertex: the volume ∫ w ≈ w0 ∫(1 − ξ²)^(2/3) dξ ℓ (leading-order profile)
        // matches Q0 t to the profile's accuracy (a few per cent).
        let (l, w0, _) = kgd.viscosity_vertex(t);
        let volume = w0 * l * 1.478_348; // 2 ∫_0^1 (1 − ξ²)^(2/3) dξ = √π Γ(5/3)/Γ(13/6)
        assert!((volume - kgd.rate * t).abs() / volume < 0.03, "{volume}");
    }

    #[test]
    fn pkn_solutions_conserve_volume() {
        // One wing holds q t. Perkins–Kern: elliptical section (π/4) and a (1 − x/x_f)^(1/4)
        // profile (mean 4/5), so q t = (π/5) h w0 x_f to the constants' 3 digits; Nordgren's
        // shape factor is 0.5915 (q t = 0.5915 · 1.6907 h w0 x_f with its constants).
        let pkn = Pkn {
            e_prime: 2e10 / 0.96,
            viscosity: 0.3,
            wing_rate: 0.05,
            height: 6.0,
        };
        let t = 30.0;
        let (l, w, _) = pkn.perkins_kern(t);
        let v = std::f64::consts::PI / 5.0 * pkn.height * w * l;
        assert!((v - pkn.wing_rate * t).abs() / v < 2e-3, "{v}");
        // The dissertation's length is 9.4 % below Nordgren's, its width 4.0 % above.
        let (ln, wn, pn) = pkn.nordgren(t);
        let (lp, wp, pp) = pkn.perkins_kern(t);
        assert!((lp / ln - 0.9056).abs() < 1e-3 && (wp / wn - 1.0404).abs() < 1e-3);
        assert!((pp / pn - 1.0404).abs() < 1e-3);
        // Net pressure and width of a plane-strain ellipse of height h: p = E' w0 / (2h).
        assert!((pp - pkn.e_prime * wp / (2.0 * pkn.height)).abs() / pp < 2e-3);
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
