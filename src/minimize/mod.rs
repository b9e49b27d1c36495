//! Energy minimization (docs/physics.md §5, §12): FIRE 2.0 with an optional constraint direction
//! (the AQRD pattern, §7) as a state and a step (`fire`); the Newton polish (`newton`) and the
//! loop that hands FIRE's state to it near a minimum (`polished`); the
//! branch's corrector (`corrector`); the stability certificate of a state and the factor of its
//! Hessian that they share (`stability`, `factor`); the rattlers' own steps (`rattlers`); and the
//! constraint projection F⊥ every one of them uses (here).

use crate::avx2::avx2_or;

pub mod corrector;
pub mod factor;
pub mod fire;
pub mod newton;
pub mod polished;
pub mod rattlers;
pub mod stability;

pub use crate::error::Termination;

/// The force state at the current positions, as every minimizer hands it on: max_i |F_i|² of the
/// (projected) force, the evaluation (energy, virial, contacts) and ⟨F|c⟩ of the full force (0
/// without a constraint).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Residual {
    /// max_i |F_i|² of the (projected) force ((E/d)²).
    pub fmax2: f64,
    /// Energy, virial and contacts at the positions.
    pub evaluation: crate::model::Evaluation,
    /// ⟨F|c⟩ of the full force (E/d; 0 without a constraint).
    pub force_along_pattern: f64,
}

/// Removes the pattern's component from a vector field in place, v⊥ = v − ⟨v|c⟩c (§7; the AQRD
/// constraint, c normalized), and returns ⟨v|c⟩ of the field as given; without a constraint the
/// field is left alone and 0 returned. The one definition FIRE (forces and velocities), the polish
/// and the continuation corrector use; ⟨v|c⟩ is summed in particle order.
pub fn remove_pattern_component(
    vx: &mut [f64],
    vy: &mut [f64],
    constraint: Option<(&[f64], &[f64])>,
) -> f64 {
    let Some((cx, cy)) = constraint else {
        return 0.0;
    };
    avx2_or!(
        remove_along_avx2(vx, vy, cx, cy),
        remove_along(vx, vy, cx, cy)
    )
}

/// [`remove_along`] compiled for AVX2: the same IEEE operations in the same order (Rust never
/// contracts into FMA), so the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn remove_along_avx2(vx: &mut [f64], vy: &mut [f64], cx: &[f64], cy: &[f64]) -> f64 {
    remove_along(vx, vy, cx, cy)
}

/// v ← v − ⟨v|c⟩c, returning ⟨v|c⟩ (summed in particle order).
#[inline(always)]
fn remove_along(vx: &mut [f64], vy: &mut [f64], cx: &[f64], cy: &[f64]) -> f64 {
    let n = vx.len();
    let (cx, cy, vy) = (&cx[..n], &cy[..n], &mut vy[..n]);
    let mut along = 0.0;
    for i in 0..n {
        along += vx[i] * cx[i] + vy[i] * cy[i];
    }
    for i in 0..n {
        vx[i] -= along * cx[i];
        vy[i] -= along * cy[i];
    }
    along
}
pub use fire::{Fire, FireParams, FireStats};
pub use stability::BranchFactor;

/// Projects F ⊥ c in place (if constrained); returns (max_i |F_i|², ⟨F|c⟩ of the full force).
pub fn project_force(
    fx: &mut [f64],
    fy: &mut [f64],
    constraint: Option<(&[f64], &[f64])>,
) -> (f64, f64) {
    let n = fx.len();
    let fc = remove_pattern_component(fx, fy, constraint);
    let m = crate::model::sums::sticky_max((0..n).map(|i| fx[i] * fx[i] + fy[i] * fy[i]));
    (m, fc)
}
