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
