//! Energy minimization (docs/physics.md §5): FIRE 2.0 with an optional constraint direction (the AQRD
//! pattern, §7), returning a typed termination and its statistics; the Newton polish; and the
//! branch continuation of elastic steps with the stability certificate of a state (§12).

pub mod branch;
pub mod factor;
pub mod fire;
pub mod newton;

pub use crate::error::Termination;

/// The force state at the current positions, as every minimizer hands it on: max_i |F_i|² of the
/// (projected) force, the evaluation (energy, virial, contacts) and ⟨F|c⟩ of the full force (0
/// without a constraint).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Residual {
    pub fmax2: f64,
    pub evaluation: crate::model::Evaluation,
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
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked at run time).
            return unsafe { remove_along_avx2(vx, vy, cx, cy) };
        }
    }
    remove_along(vx, vy, cx, cy)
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
pub use branch::BranchFactor;
pub use fire::{Fire, FireParams, FireStats};
