//! Memory: mean square displacement between consecutive snapshots (docs/physics.md §9),
//! MSD(t, t−1) = (1/N) Σᵢ |rᵢ(t) − rᵢ(t−1)|², with the Lees-Edwards minimum image.

use crate::model::{min_image, Packing};

/// MSD between two configurations of the same particles in the same box and strain; the
/// displacement of each particle is taken as its minimum image (§3), so a particle that crossed
/// the boundary counts with its true displacement.
pub fn msd(a: &Packing, b: &Packing) -> f64 {
    assert_eq!(a.n(), b.n(), "MSD needs the same particles");
    let l = a.box_l;
    let g = a.strain;
    let mut sum = 0.0;
    for i in 0..a.n() {
        let (dsx, dsy) = min_image(b.sx[i] - a.sx[i], b.sy[i] - a.sy[i], l, g);
        let dx = dsx + g * dsy;
        sum += dx * dx + dsy * dsy;
    }
    sum / a.n() as f64
}

/// MSD(t, t−1) for t = 1..T over snapshots 0..T.
pub fn msd_per_cycle(snapshots: &[Packing]) -> Vec<f64> {
    snapshots.windows(2).map(|w| msd(&w[0], &w[1])).collect()
}

/// MSD(t, t−2) for t = 1..T over snapshots 0..T (NaN for t = 1, which has no snapshot t−2):
/// zero for a packing that repeats every two cycles (a period-2 orbit) as well as for a fixed
/// point.
pub fn msd_two_cycles(snapshots: &[Packing]) -> Vec<f64> {
    let t = snapshots.len().saturating_sub(1);
    (1..=t)
        .map(|k| {
            if k < 2 {
                f64::NAN
            } else {
                msd(&snapshots[k - 2], &snapshots[k])
            }
        })
        .collect()
}

/// Below this MSD two snapshots are the same configuration (§9). A state that repeats exactly
/// is found again to the minimizer's tolerance: the MSD of a repeated state sits at ≲ 1e-22
/// (the numerical floor, rms displacement 1e-11), and a single particle of N = 2048 moving by
/// 0.01 already gives 5e-8. 1e-16 (rms displacement 1e-8, the position resolution ftol/λ of a
/// soft mode λ ≈ 1e-4 at ftol = 1e-12) separates the two by orders of magnitude on both sides.
pub const LOCK_MSD: f64 = 1e-16;

/// When a packing locked into its limit cycle (§9).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Lock {
    /// The first cycle t from which the snapshots repeat with the final period until the end:
    /// MSD(t', t' − p) < [`LOCK_MSD`] for every t' ≥ t; NaN if the packing is not in a limit
    /// cycle at the end of the run.
    pub cycle: f64,
    /// The period p in cycles: 1 (a fixed point of the cycle map), 2 (a period-2 orbit), 0
    /// (neither by the end of the run).
    pub period: u64,
}

/// The lock of a run from its MSD(t, t−1) and MSD(t, t−2), t = 1..T.
pub fn lock(msd1: &[f64], msd2: &[f64]) -> Lock {
    for (period, m) in [(1u64, msd1), (2, msd2)] {
        let below = |v: f64| v < LOCK_MSD;
        if !m.last().is_some_and(|&v| below(v)) {
            continue;
        }
        // Walk back while the MSD stays below the threshold.
        let mut first = m.len();
        while first > period as usize && below(m[first - 2]) {
            first -= 1;
        }
        return Lock {
            cycle: first as f64,
            period,
        };
    }
    Lock {
        cycle: f64::NAN,
        period: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn packing(sx: Vec<f64>, sy: Vec<f64>, strain: f64) -> Packing {
        let n = sx.len();
        Packing {
            box_l: 10.0,
            strain,
            sx,
            sy,
            radius: vec![0.5; n],
        }
    }

    /// The lock: a fixed point from cycle 3 on; a period-2 orbit from cycle 4 on (MSD(t, t−1)
    /// stays large, MSD(t, t−2) falls); a packing that locks and unlocks is locked only from
    /// the last time it falls below; no lock at all.
    #[test]
    fn lock_cycle_and_period() {
        let nan = f64::NAN;
        let big = 1e-3;
        let tiny = 1e-24;
        let l = lock(&[big, big, tiny, tiny, tiny], &[nan, big, big, tiny, tiny]);
        assert_eq!((l.cycle, l.period), (3.0, 1));
        let l = lock(
            &[big, big, big, big, big, big],
            &[nan, big, big, tiny, tiny, tiny],
        );
        assert_eq!((l.cycle, l.period), (4.0, 2));
        let l = lock(&[tiny, big, big, tiny, tiny], &[nan, big, big, big, tiny]);
        assert_eq!((l.cycle, l.period), (4.0, 1));
        let l = lock(&[big, big, big], &[nan, big, big]);
        assert!(l.cycle.is_nan() && l.period == 0);
        // Locked from the first cycle: the ramp's end already repeats.
        let l = lock(&[tiny, tiny], &[nan, tiny]);
        assert_eq!((l.cycle, l.period), (1.0, 1));
        // Just above and below the threshold.
        let l = lock(&[big, 2.0 * LOCK_MSD, 0.5 * LOCK_MSD], &[nan, big, big]);
        assert_eq!((l.cycle, l.period), (3.0, 1));
    }

    #[test]
    fn identical_snapshots_have_zero_msd() {
        let a = packing(vec![1.0, 2.0, 9.9], vec![0.5, 3.0, 9.99], 0.07);
        assert_eq!(msd(&a, &a.clone()), 0.0);
    }

    #[test]
    fn known_displacement_gives_its_mean_square() {
        // Displacements (0.3, −0.4) [|d|² = 0.25] and (0.1, 0) across the x boundary
        // [|d|² = 0.01]; at γ = 0 real = reduced.
        let a = packing(vec![1.0, 9.95], vec![1.0, 5.0], 0.0);
        let b = packing(vec![1.3, 0.05], vec![0.6, 5.0], 0.0);
        let want = (0.25 + 0.01) / 2.0;
        assert!((msd(&a, &b) - want).abs() < 1e-14);
        // At strain γ a real displacement (dx, dy) is the reduced (dx − γ dy, dy).
        let g = 0.08;
        let a = packing(vec![1.0], vec![9.9], g);
        // Real displacement (0.2, 0.3) carrying the particle through the top boundary.
        let b = packing(vec![1.0 + 0.2 - g * 0.3], vec![9.9 + 0.3 - 10.0], g);
        assert!((msd(&a, &b) - 0.13).abs() < 1e-13);
    }
}
