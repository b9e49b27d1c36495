//! Stress drops (PHYSICS.md §9): steps where the stress moves against the drive — σ decreases
//! while γ increases, or increases while γ decreases — with their position and size |Δσ|.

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

/// All stress drops along a path of points (strain, stress).
pub fn stress_drops(strain: &[f64], stress: &[f64]) -> Vec<StressDrop> {
    let mut out = Vec::new();
    for k in 1..strain.len() {
        let dg = strain[k] - strain[k - 1];
        let ds = stress[k] - stress[k - 1];
        if dg * ds < 0.0 {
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
        let d = stress_drops(&g, &s);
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
        assert!(stress_drops(&g, &s).is_empty());
    }
}
