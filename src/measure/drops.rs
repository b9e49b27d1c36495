//! Stress drops (docs/physics.md §9): steps where the stress moves against the drive — σ decreases
//! while γ increases, or increases while γ decreases — by more than a threshold, with their
//! position and size |Δσ|.
//!
//! **The threshold.** A state converged to max|Fᵢ| < ftol is known only to within its residual
//! forces, and so is its stress. AQRD: σ̃ = −⟨F|c⟩√(N/3)/L, and a residual of per-particle size
//! ftol spread over the unit pattern c shifts ⟨F|c⟩ by ~ftol, i.e. σ̃ by ftol·√(N/3)/L. AQS: the
//! residual forces add (1/L²)Σᵢ yᵢFᵢˣ to the virial, ~(1/L²)·√N·(L/√3)·ftol with random signs —
//! the same ftol·√(N/3)/L. This stress resolution σ_res ≈ 0.52 ftol at φ = 0.95 (√(N/3)/L =
//! √(ρ/3), ρ = N/L² the number density) bounds the noise of one state; a step's Δσ carries two,
//! and soft modes can amplify the stress error of a residual (δσ = −L⁻²ΞᵀH⁺F). The default
//! threshold is [`DEFAULT_RESOLUTIONS`] = 100 σ_res: 5e-11 at ftol 1e-12, far below the
//! smallest plastic drops (≳ 1e-9 at N = 256) and far above the noise (seen ≲ 1e-13), so the
//! drops found do not depend on ftol (tested between 1e-12 and 1e-13).

/// The default drop threshold in units of the stress resolution ftol·√(N/3)/L.
pub const DEFAULT_RESOLUTIONS: f64 = 100.0;

/// The default threshold for N particles in a box of side L converged to ftol.
pub fn default_threshold(ftol: f64, n: usize, box_l: f64) -> f64 {
    DEFAULT_RESOLUTIONS * ftol * (n as f64 / 3.0).sqrt() / box_l
}

use serde::{Deserialize, Serialize};

/// One stress drop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StressDrop {
    /// Index of the step's end point in the path given (1-based step within the path).
    pub step: usize,
    /// Strain at the end of the step.
    pub strain: f64,
    /// |Δσ| of the step.
    pub size: f64,
}

/// All stress drops larger than `threshold` along a path of points (strain, stress).
pub fn stress_drops(strain: &[f64], stress: &[f64], threshold: f64) -> Vec<StressDrop> {
    let mut out = Vec::new();
    for k in 1..strain.len() {
        let dg = strain[k] - strain[k - 1];
        let ds = stress[k] - stress[k - 1];
        if dg * ds < 0.0 && ds.abs() > threshold {
            out.push(StressDrop {
                step: k,
                strain: strain[k],
                size: ds.abs(),
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sawtooth_drops_are_found_exactly() {
        // Loading γ = 0..40 steps with slope 1e-2 per step and drops of 0.05 at steps 10, 25, 33,
        // then unloading with symmetric upward jumps at steps 50 and 70.
        let mut g = vec![0.0];
        let mut s = vec![0.0];
        let drops_up = [10usize, 25, 33];
        for k in 1..=40 {
            g.push(k as f64);
            let jump = if drops_up.contains(&k) { -0.05 } else { 0.01 };
            s.push(s[k - 1] + jump);
        }
        for k in 41..=80 {
            g.push((80 - k) as f64);
            let jump = if k == 50 || k == 70 { 0.07 } else { -0.01 };
            s.push(s[k - 1] + jump);
        }
        let d = stress_drops(&g, &s, 0.0);
        let steps: Vec<usize> = d.iter().map(|x| x.step).collect();
        assert_eq!(steps, vec![10, 25, 33, 50, 70]);
        for x in &d[..3] {
            assert!((x.size - 0.05).abs() < 1e-12);
        }
        for x in &d[3..] {
            assert!((x.size - 0.07).abs() < 1e-12);
        }
        assert_eq!(d[1].strain, 25.0);
    }

    #[test]
    fn smooth_loading_has_no_drops() {
        let g: Vec<f64> = (0..100).map(|k| k as f64 * 1e-4).collect();
        let s: Vec<f64> = g.iter().map(|x| x.sin()).collect();
        assert!(stress_drops(&g, &s, 0.0).is_empty());
    }

    /// Noise at the stress resolution of ftol = 1e-12 (±σ_res per point, N = 256) on a smooth
    /// loading curve makes no drops at the default threshold, although about half its steps
    /// move against the drive by up to 2σ_res when the slope is small; a real drop of 1e-9 is
    /// kept with its size.
    #[test]
    fn noise_at_the_resolution_is_not_a_drop() {
        let (ftol, n, l) = (1e-12, 256, 17.698398861509457);
        let res = ftol * (n as f64 / 3.0).sqrt() / l;
        let thr = default_threshold(ftol, n, l);
        assert!((thr / res - DEFAULT_RESOLUTIONS).abs() < 1e-12);
        let g: Vec<f64> = (0..400).map(|k| k as f64 * 1e-4).collect();
        // Slope 1e-9 per unit strain (1e-13 per step): the noise dominates.
        let noise = |k: usize| {
            let h = (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
            res * ((h % 2001) as f64 / 1000.0 - 1.0)
        };
        let mut s: Vec<f64> = g
            .iter()
            .enumerate()
            .map(|(k, x)| 1e-9 * x + noise(k))
            .collect();
        assert!(
            stress_drops(&g, &s, 0.0).len() > 100,
            "noise moves against the drive"
        );
        assert!(stress_drops(&g, &s, thr).is_empty());
        for v in &mut s[200..] {
            *v -= 1e-9;
        }
        let d = stress_drops(&g, &s, thr);
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].step, 200);
        assert!((d[0].size - 1e-9).abs() < 4.0 * res);
    }
}
