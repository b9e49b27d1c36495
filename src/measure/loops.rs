//! Loop measures of the last cycle (docs/physics.md §9): σmax, the loop centre σ_c, the centre
//! crossings γ_d and γ_u, γ₀ and the loop area I. For AQRD the same functions take σ̃ and γ̃.
//!
//! The cycle is given as its path of 4K + 1 points (K = A/Δ steps per quarter): point 0 at +A
//! (the end of the previous cycle), point 2K at −A, point 4K at +A (the end of this cycle).

use serde::{Deserialize, Serialize};

/// The loop measures of one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LoopMeasures {
    /// σmax = ½[σ(+A) − σ(−A)], with σ(+A) at the end of the cycle.
    pub sigma_max: f64,
    /// σ_c = ½[σ(+A) + σ(−A)].
    pub sigma_center: f64,
    /// First crossing of σ = σ_c on the branch +A → −A (linear interpolation; NaN if none).
    pub gamma_down: f64,
    /// First crossing of σ = σ_c on the branch −A → +A (NaN if none).
    pub gamma_up: f64,
    /// γ₀ = ½(γ_d − γ_u).
    pub gamma_0: f64,
    /// I = ∮ σ dγ (trapezoid rule along the path; > 0 for a dissipative loop).
    pub loop_area: f64,
}

/// Measures one cycle. `strain` and `stress` are the 4K + 1 path points (K ≥ 1).
pub fn measure_cycle(strain: &[f64], stress: &[f64]) -> LoopMeasures {
    let m = strain.len();
    assert!(
        m >= 5 && (m - 1).is_multiple_of(4) && stress.len() == m,
        "a cycle has 4K+1 points"
    );
    let half = (m - 1) / 2;
    let s_plus = stress[m - 1];
    let s_minus = stress[half];
    let sigma_max = 0.5 * (s_plus - s_minus);
    let sigma_center = 0.5 * (s_plus + s_minus);
    let gamma_down = crossing(&strain[..=half], &stress[..=half], sigma_center, true);
    let gamma_up = crossing(&strain[half..], &stress[half..], sigma_center, false);
    LoopMeasures {
        sigma_max,
        sigma_center,
        gamma_down,
        gamma_up,
        gamma_0: 0.5 * (gamma_down - gamma_up),
        loop_area: loop_area(strain, stress),
    }
}

/// First crossing of `level`: downward (from > level to ≤ level) or upward (from < to ≥),
/// linearly interpolated between the two bracketing points; NaN if the branch never crosses.
pub fn crossing(strain: &[f64], stress: &[f64], level: f64, downward: bool) -> f64 {
    for k in 0..strain.len().saturating_sub(1) {
        let (a, b) = (stress[k] - level, stress[k + 1] - level);
        let crosses = if downward {
            a > 0.0 && b <= 0.0
        } else {
            a < 0.0 && b >= 0.0
        };
        if crosses {
            let t = a / (a - b);
            return strain[k] + t * (strain[k + 1] - strain[k]);
        }
    }
    f64::NAN
}

/// ∮ σ dγ along the path by the trapezoid rule.
pub fn loop_area(strain: &[f64], stress: &[f64]) -> f64 {
    let mut area = 0.0;
    for k in 0..strain.len() - 1 {
        area += 0.5 * (stress[k] + stress[k + 1]) * (strain[k + 1] - strain[k]);
    }
    area
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Strain path of one cycle with K steps per quarter at step h: +A → −A → +A.
    fn path(k: usize, h: f64) -> Vec<f64> {
        let a = k as i64;
        let mut n: Vec<i64> = Vec::new();
        for i in 0..=2 * a {
            n.push(a - i);
        }
        for i in 1..=2 * a {
            n.push(-a + i);
        }
        n.into_iter().map(|v| v as f64 * h).collect()
    }

    /// Elastic–perfectly-plastic material in its limit cycle: slope μ, yield stress σ_y.
    fn epp(strain: &[f64], mu: f64, sy: f64) -> Vec<f64> {
        let mut s = sy; // at +A on the upper plateau
        let mut out = vec![s];
        for w in strain.windows(2) {
            s = (s + mu * (w[1] - w[0])).clamp(-sy, sy);
            out.push(s);
        }
        out
    }

    #[test]
    fn elastic_perfectly_plastic_loop_has_known_gamma0_and_area() {
        // A = 0.05 (K = 500, h = 1e-4), μ = 2, σ_y = 0.04 → σ_y/μ = 0.02 < A.
        let (mu, sy, a) = (2.0, 0.04, 0.05);
        let g = path(500, 1e-4);
        let s = epp(&g, mu, sy);
        let m = measure_cycle(&g, &s);
        // The plateau is reached exactly on grid points (2σ_y/μ = 400 steps), so the linear
        // interpolation and the trapezoid rule are exact up to rounding.
        assert!((m.sigma_max - sy).abs() < 1e-12);
        assert!(m.sigma_center.abs() < 1e-12);
        assert!(
            (m.gamma_0 - (a - sy / mu)).abs() < 1e-12,
            "γ0 = {}",
            m.gamma_0
        );
        let want = 4.0 * sy * (a - sy / mu);
        assert!(
            (m.loop_area - want).abs() < 1e-12 * want.max(1.0),
            "I = {} want {want}",
            m.loop_area
        );
    }

    #[test]
    fn offset_loop_is_measured_about_its_centre() {
        let g = path(500, 1e-4);
        let s: Vec<f64> = epp(&g, 2.0, 0.04).into_iter().map(|v| v + 0.1).collect();
        let m = measure_cycle(&g, &s);
        assert!((m.sigma_center - 0.1).abs() < 1e-12);
        assert!((m.gamma_0 - 0.03).abs() < 1e-12);
        assert!((m.loop_area - 4.0 * 0.04 * 0.03).abs() < 1e-12);
    }

    #[test]
    fn purely_elastic_loop_has_zero_gamma0_and_area() {
        let g = path(100, 1e-4);
        // Nonlinear but reversible: σ = σ_res + μγ + bγ³.
        let s: Vec<f64> = g
            .iter()
            .map(|&x| 3e-4 + 0.5 * x + 40.0 * x * x * x)
            .collect();
        let m = measure_cycle(&g, &s);
        assert!(m.gamma_0.abs() < 1e-15, "γ0 = {}", m.gamma_0);
        assert!(m.loop_area.abs() < 1e-15, "I = {}", m.loop_area);
        assert!((m.sigma_max - (0.5 * 0.01 + 40.0 * 1e-6)).abs() < 1e-15);
    }

    #[test]
    fn zero_crossing_interpolation_is_exact_on_a_linear_branch() {
        let g = [0.3, 0.2, 0.1, 0.0];
        let s: Vec<f64> = g.iter().map(|x| 2.0 * x - 0.37).collect(); // crosses 0 at 0.185
        let c = crossing(&g, &s, 0.0, true);
        assert!((c - 0.185).abs() < 1e-15, "{c}");
        let s2: Vec<f64> = g.iter().rev().map(|x| 2.0 * x - 0.37).collect();
        let g2: Vec<f64> = g.iter().rev().cloned().collect();
        assert!((crossing(&g2, &s2, 0.0, false) - 0.185).abs() < 1e-15);
        assert!(crossing(&g, &s, 5.0, true).is_nan());
    }
}
