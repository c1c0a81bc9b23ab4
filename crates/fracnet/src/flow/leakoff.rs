//! Leak-off from fracture faces into the rock (eq. 2.3–2.7, Dean et al. 1984).
//!
//! A face element opened at time τ loses fluid at the Carter rate, both faces together,
//!
//! ```text
//!   q_L = 2 C / √(t − τ)            (m³/s per m of fracture per m of height)
//! ```
//!
//! with the combined coefficient of a viscous invaded zone (C_v) in series with the
//! compressible reservoir (C_c), equal flux through both:
//!
//! ```text
//!   C_v = √(k φ Δp / (2 μ_f))       C_c = Δp √(k φ c_t / (π μ_r))
//!   C   = 2 C_v C_c / (C_v + √(C_v² + 4 C_c²))
//! ```
//!
//! Δp = p − p_pore (no leak-off when Δp ≤ 0). The dissertation prints C_c² in place of
//! 4 C_c² in eq. 2.4 and uses C_t both for this coefficient and the total
//! compressibility; here the compressibility is `total_compressibility` (c_t, 1/Pa) and the
//! coefficient is `coefficient` (m/s^0.5).
//!
//! Over a time step [t0, t1] the leaked volume per unit length is the exact integral
//! 4 C (√(t1 − τ) − √(t0 − τ)), which stays finite at the opening instant.

/// Rock and fluid properties that set the leak-off coefficient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeakoffProperties {
    /// Permeability k of the material the fluid leaks into, m².
    pub permeability: f64,
    /// Porosity φ.
    pub porosity: f64,
    /// Total compressibility c_t of the reservoir, 1/Pa.
    pub total_compressibility: f64,
    /// Fracturing-fluid viscosity μ_f, Pa·s.
    pub fluid_viscosity: f64,
    /// Reservoir-fluid viscosity μ_r, Pa·s.
    pub reservoir_viscosity: f64,
}

impl LeakoffProperties {
    /// Combined coefficient C (m/s^0.5) at pressure difference Δp (Pa).
    pub fn coefficient(&self, dp: f64) -> f64 {
        self.coefficient_and_slope(dp).0
    }

    /// C and dC/dΔp (m/s^0.5 per Pa) at Δp: C_v ∝ √Δp and C_c ∝ Δp, so
    /// dC_v = C_v/(2Δp), dC_c = C_c/Δp, and with D = √(C_v² + 4C_c²) the quotient rule on
    /// C = 2 C_v C_c / (C_v + D).
    pub fn coefficient_and_slope(&self, dp: f64) -> (f64, f64) {
        if dp <= 0.0 || self.permeability <= 0.0 || self.porosity <= 0.0 {
            return (0.0, 0.0);
        }
        let kphi = self.permeability * self.porosity;
        let cv = (kphi * dp / (2.0 * self.fluid_viscosity)).sqrt();
        let cc = dp
            * (kphi * self.total_compressibility
                / (std::f64::consts::PI * self.reservoir_viscosity))
                .sqrt();
        if cc == 0.0 {
            return (0.0, 0.0);
        }
        let d = (cv * cv + 4.0 * cc * cc).sqrt();
        let (dcv, dcc) = (cv / (2.0 * dp), cc / dp);
        let dd = (cv * dcv + 4.0 * cc * dcc) / d;
        let den = cv + d;
        let c = 2.0 * cv * cc / den;
        let dc = 2.0 * ((dcv * cc + cv * dcc) * den - cv * cc * (dcv + dd)) / (den * den);
        (c, dc)
    }
}

/// The leak-off law of one interface.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Leakoff {
    /// Impermeable faces.
    #[default]
    None,
    /// The combined coefficient of the material's k, φ and c_t (depends on Δp).
    Dean(LeakoffProperties),
    /// A given Carter coefficient C_L, m/s^0.5 (verification and calibrated studies).
    Carter(f64),
}

impl Leakoff {
    /// Coefficient C (m/s^0.5) at pressure difference Δp = p − p_pore (Pa).
    pub fn coefficient(&self, dp: f64) -> f64 {
        self.coefficient_and_slope(dp).0
    }

    /// Coefficient and its derivative with respect to Δp. A given C_L applies above
    /// `CARTER_ONSET` of overpressure and fades to zero (C¹ smoothstep) toward Δp = 0: the
    /// fracture cannot leak below the reservoir pressure. Without the fade a small pumped
    /// flaw with C_L = 1.1e-4 m/s^0.5 lost more than it was fed (leak-off ∝ 1/√(t − τ) at
    /// its opening) and its pressure fell to −190 MPa in 0.02 s.
    pub fn coefficient_and_slope(&self, dp: f64) -> (f64, f64) {
        match self {
            Leakoff::None => (0.0, 0.0),
            Leakoff::Dean(props) => props.coefficient_and_slope(dp),
            Leakoff::Carter(c) => {
                let x = (dp / CARTER_ONSET).clamp(0.0, 1.0);
                let ramp = x * x * (3.0 - 2.0 * x);
                let slope = 6.0 * x * (1.0 - x) / CARTER_ONSET;
                (c * ramp, c * slope)
            }
        }
    }
}

/// Overpressure above which a given Carter coefficient applies in full, Pa.
pub const CARTER_ONSET: f64 = 1e5;

/// Volume leaked per unit fracture length (both faces, per unit height) between t0 and t1
/// by a face opened at τ with coefficient C: 4 C (√(t1 − τ) − √(t0 − τ)), m².
pub fn leaked_volume(coefficient: f64, tau: f64, t0: f64, t1: f64) -> f64 {
    let a = (t1 - tau).max(0.0).sqrt();
    let b = (t0 - tau).max(0.0).sqrt();
    4.0 * coefficient * (a - b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::carter_half_length;

    #[test]
    fn combined_coefficient_limits() {
        let p = LeakoffProperties {
            permeability: 1e-18,
            porosity: 0.05,
            total_compressibility: 1e-9,
            fluid_viscosity: 3e-3,
            reservoir_viscosity: 2e-5,
        };
        let dp = 10e6;
        let c = p.coefficient(dp);
        let kphi = 1e-18 * 0.05;
        let cv = (kphi * dp / 6e-3).sqrt();
        let cc = dp * (kphi * 1e-9 / (std::f64::consts::PI * 2e-5)).sqrt();
        // Below both single-mechanism coefficients, above zero.
        assert!(c > 0.0 && c < cv && c < cc);
        // C_c → ∞: C → C_v; C_v → ∞: C → C_c (the series limits).
        let stiff = LeakoffProperties {
            total_compressibility: 1e3,
            ..p
        };
        let cv2 = (kphi * dp / 6e-3).sqrt();
        assert!((stiff.coefficient(dp) - cv2).abs() < 1e-3 * cv2);
        let thin = LeakoffProperties {
            fluid_viscosity: 1e-30,
            ..p
        };
        assert!((thin.coefficient(dp) - cc).abs() < 1e-3 * cc);
        assert_eq!(p.coefficient(-1.0), 0.0);
        // The slope against a central difference (relative step 1e-5: truncation error
        // ~1e-10, round-off ~1e-11 relative).
        for dp in [1e4, 1e6, 3e7] {
            let (_, slope) = p.coefficient_and_slope(dp);
            let h = 1e-5 * dp;
            let fd = (p.coefficient(dp + h) - p.coefficient(dp - h)) / (2.0 * h);
            assert!(
                (slope - fd).abs() <= 1e-7 * fd.abs(),
                "{slope} vs {fd} at {dp}"
            );
        }
    }

    /// A given C_L holds in full from `CARTER_ONSET` of overpressure, vanishes at and
    /// below the pore pressure, rises monotonically between, and its slope matches central
    /// differences (1e-6 relative: the smoothstep is a cubic, the step 1e-3 Pa).
    #[test]
    fn carter_coefficient_fades_below_the_onset() {
        let lk = Leakoff::Carter(1e-4);
        assert_eq!(lk.coefficient_and_slope(2.0 * CARTER_ONSET), (1e-4, 0.0));
        assert_eq!(lk.coefficient_and_slope(CARTER_ONSET), (1e-4, 0.0));
        assert_eq!(lk.coefficient_and_slope(0.0), (0.0, 0.0));
        assert_eq!(lk.coefficient_and_slope(-1e6), (0.0, 0.0));
        let mut last = 0.0;
        for i in 1..10 {
            let dp = CARTER_ONSET * i as f64 / 10.0;
            let (c, slope) = lk.coefficient_and_slope(dp);
            assert!(c > last && c < 1e-4, "C({dp}) = {c}");
            last = c;
            let h = 1e-3;
            let fd = (lk.coefficient(dp + h) - lk.coefficient(dp - h)) / (2.0 * h);
            assert!(
                (slope - fd).abs() <= 1e-6 * fd.abs(),
                "{slope} vs {fd} at {dp}"
            );
        }
    }

    /// Carter's uniform-width fracture (REFERENCE_SOLUTIONS §4): integrating the leak-off
    /// of elements that open as the front passes, with the volume balance
    /// Q0 t = w̄ ℓ(t) + leaked, reproduces ℓ(t) within 0.5 % (explicit front tracking with
    /// 4000 steps; the error is first order in the step).
    #[test]
    fn carter_length_from_leakoff_integration() {
        let (q0, wbar, c) = (1e-3, 2e-3, 5e-5);
        let t_end = 600.0;
        let n = 4000;
        let dt = t_end / n as f64;
        // Front positions (opening times) on a fine grid of elements.
        let dx = 0.05;
        let mut opened: Vec<f64> = Vec::new(); // opening time of each element
        let mut leaked = 0.0;
        let mut t = 0.0;
        for _ in 0..n {
            let t1 = t + dt;
            leaked += opened
                .iter()
                .map(|&tau| leaked_volume(c, tau, t, t1) * dx)
                .sum::<f64>();
            // Open elements while the volume allows: Q0 t1 = w̄ ℓ + leaked.
            while wbar * (opened.len() as f64 + 1.0) * dx + leaked <= q0 * t1 {
                opened.push(t1);
            }
            t = t1;
        }
        let l = opened.len() as f64 * dx;
        // One wing with rate q0 is half of a KGD fracture with total rate 2 q0.
        let exact = carter_half_length(2.0 * q0, wbar, c, t_end);
        assert!((l - exact).abs() / exact < 5e-3, "ℓ = {l}, Carter {exact}");
    }
}
