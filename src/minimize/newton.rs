//! Newton–CG polish of a minimization that FIRE has brought inside the basin (max|F| below
//! `[minimizer] polish_below`): the last decades of the tolerance cost FIRE most of its
//! iterations (its convergence is linear, set by the softest modes), while Newton steps
//! H δ = F, solved by block-Jacobi-preconditioned CG on the non-rattler, translation-free space
//! (⊥ c for an AQRD constraint), converge quadratically. Each step is accepted only if it lowers
//! max|Fᵢ| (halving it up to four times); otherwise the polish gives up and FIRE continues from
//! the best point, so the polish never ends anywhere FIRE would not: it only shortens the way to
//! the same minimum.

use crate::model::hessian::Hessian;
use crate::model::structure::rattlers;
use crate::model::{Evaluation, ForceField, Packing};

/// Newton steps per polish attempt.
const MAX_NEWTON_STEPS: usize = 6;
/// Step halvings of the acceptance test.
const MAX_HALVINGS: usize = 4;

/// The result of a polish attempt.
pub struct Polish {
    pub converged: bool,
    /// Force evaluations made.
    pub evaluations: u64,
    /// Hessian-vector products (CG iterations) made.
    pub hessian_products: u64,
    /// Max |F_i|² (projected) at the final positions.
    pub fmax2: f64,
    pub evaluation: Evaluation,
    /// ⟨F|c⟩ at the final positions.
    pub force_along_pattern: f64,
}

/// Projected max force² and ⟨F|c⟩ of the forces in (fx, fy) (projected in place).
fn project(fx: &mut [f64], fy: &mut [f64], c: Option<(&[f64], &[f64])>) -> (f64, f64) {
    let n = fx.len();
    let mut fc = 0.0;
    if let Some((cx, cy)) = c {
        fc = (0..n).map(|i| fx[i] * cx[i] + fy[i] * cy[i]).sum();
        for i in 0..n {
            fx[i] -= fc * cx[i];
            fy[i] -= fc * cy[i];
        }
    }
    let m = (0..n)
        .map(|i| fx[i] * fx[i] + fy[i] * fy[i])
        .fold(0.0f64, |a, b| if b > a || b.is_nan() { b } else { a });
    (m, fc)
}

/// Polishes `p` (forces at p in fx, fy, projected; their max² is `fmax2`) towards ftol.
#[allow(clippy::too_many_arguments)]
pub fn polish(
    p: &mut Packing,
    ff: &mut ForceField,
    constraint: Option<(&[f64], &[f64])>,
    fx: &mut [f64],
    fy: &mut [f64],
    mut fmax2: f64,
    mut evaluation: Evaluation,
    mut fc: f64,
    ftol: f64,
    cg_max_iterations: usize,
) -> Polish {
    let n = p.n();
    let mut out = Polish {
        converged: false,
        evaluations: 0,
        hessian_products: 0,
        fmax2,
        evaluation,
        force_along_pattern: fc,
    };
    let (mut x0, mut y0) = (vec![0.0; n], vec![0.0; n]);
    for _ in 0..MAX_NEWTON_STEPS {
        let contacts = ff.contacts(p);
        let rattler = rattlers(n, &contacts);
        let mut h = Hessian::new(ff.potential, n, &contacts, &rattler);
        if let Some((cx, cy)) = constraint {
            h = h.with_direction(cx, cy);
        }
        let b: Vec<f64> = (0..n).flat_map(|i| [fx[i], fy[i]]).collect();
        // Aim one step below ftol in the linear part (the quadratic part shrinks with |F|²).
        let rtol = (0.1 * ftol / fmax2.sqrt()).clamp(1e-10, 1e-2);
        let (delta, its, res) = h.solve(&b, rtol, cg_max_iterations);
        out.hessian_products += its as u64;
        if res.is_nan() || res > 10.0 * rtol {
            return out; // not positive definite here, or no convergence: leave it to FIRE
        }
        x0.copy_from_slice(&p.sx);
        y0.copy_from_slice(&p.sy);
        let g = p.strain;
        let mut accepted = false;
        let mut t = 1.0;
        for _ in 0..=MAX_HALVINGS {
            for i in 0..n {
                let (dx, dy) = (t * delta[2 * i], t * delta[2 * i + 1]);
                p.sx[i] = x0[i] + dx - g * dy;
                p.sy[i] = y0[i] + dy;
            }
            let ev = ff.compute(p, fx, fy);
            out.evaluations += 1;
            let (m2, c) = project(fx, fy, constraint);
            if ev.energy.is_finite() && m2 < fmax2 {
                fmax2 = m2;
                evaluation = ev;
                fc = c;
                accepted = true;
                break;
            }
            t *= 0.5;
        }
        if !accepted {
            // Back to the best point, with its forces.
            p.sx.copy_from_slice(&x0);
            p.sy.copy_from_slice(&y0);
            ff.compute(p, fx, fy);
            out.evaluations += 1;
            project(fx, fy, constraint);
            break;
        }
        out.fmax2 = fmax2;
        out.evaluation = evaluation;
        out.force_along_pattern = fc;
        if fmax2 < ftol * ftol {
            out.converged = true;
            return out;
        }
    }
    out.fmax2 = fmax2;
    out.evaluation = evaluation;
    out.force_along_pattern = fc;
    out
}
