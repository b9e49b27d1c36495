//! The finite-difference route to the moduli (docs/physics.md §9), the cross-check of the exact
//! linear response: steps of ±h (default 1e-6; larger steps cross plastic events at small ξ),
//! re-minimized, central difference of the stress.
//! * μ_AQS ≈ [σ(γ₀ + h) − σ(γ₀ − h)] / 2h, AQS steps at fixed reduced positions (§6);
//! * μ_AQRD ≈ [σ̃(+h) − σ̃(−h)] / 2h, displacing by ±h·L√(N/3) along c and relaxing ⊥ c (§7).

use crate::error::{SimError, Termination};
use crate::minimize::{Fire, FireParams};
use crate::model::{ForceField, Packing, Potential};

/// The default FD step (§9).
pub const FD_STEP: f64 = 1e-6;

fn relax(
    p: &mut Packing,
    potential: Potential,
    skin: f64,
    params: FireParams,
    c: Option<(&[f64], &[f64])>,
) -> Result<crate::minimize::FireStats, SimError> {
    let mut ff = ForceField::new(potential, skin);
    let st = Fire::new(params).minimize(p, &mut ff, c, None);
    if st.termination != Termination::Converged {
        return Err(crate::drive::step::minimization_error(
            "a finite-difference step",
            0,
            &st,
            params.ftol,
        ));
    }
    Ok(st)
}

/// μ_AQS by central differences of σ around the state `p` (at its strain).
pub fn mu_aqs(
    p: &Packing,
    potential: Potential,
    skin: f64,
    params: FireParams,
    h: f64,
) -> Result<f64, SimError> {
    let mut s = [0.0; 2];
    for (k, sign) in [1.0, -1.0].into_iter().enumerate() {
        let mut q = p.clone();
        q.strain += sign * h;
        let st = relax(&mut q, potential, skin, params, None)?;
        s[k] = st.evaluation.shear_stress(q.box_l);
    }
    Ok((s[0] - s[1]) / (2.0 * h))
}

/// μ_AQRD of pattern c (⟨c|c⟩ = 1) by central differences of σ̃ (h in units of γ̃).
pub fn mu_aqrd(
    p: &Packing,
    cx: &[f64],
    cy: &[f64],
    potential: Potential,
    skin: f64,
    params: FireParams,
    h: f64,
) -> Result<f64, SimError> {
    let root = (p.n() as f64 / 3.0).sqrt();
    let u = h * p.box_l * root;
    let mut s = [0.0; 2];
    for (k, sign) in [1.0, -1.0].into_iter().enumerate() {
        let mut q = p.clone();
        for i in 0..q.n() {
            q.sx[i] += sign * u * cx[i];
            q.sy[i] += sign * u * cy[i];
        }
        let st = relax(&mut q, potential, skin, params, Some((cx, cy)))?;
        s[k] = -st.force_along_pattern * root / q.box_l;
    }
    Ok((s[0] - s[1]) / (2.0 * h))
}
