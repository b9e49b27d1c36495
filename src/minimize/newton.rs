//! Newton–CG polish of a minimization that FIRE has brought inside the basin (max|F| below
//! `[minimizer] polish_below`): the last decades of the tolerance cost FIRE most of its
//! iterations (its convergence is linear, set by the softest modes), while Newton steps
//! H δ = F, solved by block-Jacobi-preconditioned CG on the non-rattler, translation-free space
//! (⊥ c for an AQRD constraint), converge quadratically. Each step is accepted only if it lowers
//! max|Fᵢ| (halving it up to four times); otherwise the polish gives up and FIRE continues from
//! the best point, so the polish never ends anywhere FIRE would not: it only shortens the way to
//! the same minimum.
//!
//! Two options of the polish (`[minimizer]`):
//! * `polish_forcing` = η: each Newton step solves to the relative residual
//!   max(0.1 ftol / max|F|, η max|F|) (clamped to [1e-10, 1e-2]) instead of the first term only —
//!   an inexact Newton method whose forcing term shrinks with |F|, so convergence stays
//!   quadratic while the early steps, whose error is dominated by the quadratic part anyway,
//!   stop CG decades earlier. 0 = off.
//! * `polish_factor`: CG preconditioned by a sparse LDLᵀ factor of an earlier Hessian
//!   ([`crate::model::factor`]) instead of block-Jacobi. The factor is kept between
//!   minimizations (in the [`FactorCache`] of the minimizer) and rebuilt at the current state
//!   when a solve needed more than [`REFACTOR_ABOVE`] iterations, or failed with it.

use crate::model::factor::HessianFactor;
use crate::model::hessian::Hessian;
use crate::model::structure::rattlers;
use crate::model::{Evaluation, ForceField, Packing};

/// Newton steps per polish attempt.
const MAX_NEWTON_STEPS: usize = 6;
/// Step halvings of the acceptance test.
const MAX_HALVINGS: usize = 4;

/// A lagged factor solve slower than this many CG iterations marks the factor stale: the next
/// solve refactors at its own state. A factorization costs about as much as 40 factor-
/// preconditioned iterations at N = 2048 (BENCHMARKS.md).
pub const REFACTOR_ABOVE: usize = 10;

/// The factor of `polish_factor`, carried from one minimization to the next.
#[derive(Debug, Clone, Default)]
pub struct FactorCache {
    factor: Option<HessianFactor>,
    stale: bool,
    /// Factorizations made.
    pub factorizations: u64,
}

impl FactorCache {
    /// Drops the factor (the next solve factors afresh).
    pub fn clear(&mut self) {
        self.factor = None;
        self.stale = false;
    }
}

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
    forcing: f64,
    cg_max_iterations: usize,
    mut cache: Option<&mut FactorCache>,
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
        // Aim one step below ftol in the linear part (the quadratic part shrinks with |F|²),
        // or, inexactly, at η |F| when that is looser.
        let fnow = fmax2.sqrt();
        let rtol = (0.1 * ftol / fnow).max(forcing * fnow).clamp(1e-10, 1e-2);
        let failed = |res: f64| res.is_nan() || res > 10.0 * rtol;
        let (delta, its, res) = match cache.as_deref_mut() {
            None => h.solve(&b, rtol, cg_max_iterations),
            Some(cache) => {
                let mut fresh = false;
                if cache.factor.is_none() || cache.stale {
                    cache.factor = HessianFactor::new(ff.potential, p, &contacts);
                    cache.factorizations += 1;
                    cache.stale = false;
                    fresh = true;
                }
                let solve = |f: &Option<HessianFactor>| match f {
                    Some(f) => h.solve_with(&b, rtol, cg_max_iterations, &|r, z| f.apply(r, z)),
                    None => h.solve(&b, rtol, cg_max_iterations),
                };
                let (mut delta, mut its, mut res) = solve(&cache.factor);
                if failed(res) && !fresh {
                    // A lagged factor may be too far off (contacts changed): once more with a
                    // factor of this state.
                    out.hessian_products += its as u64;
                    cache.factor = HessianFactor::new(ff.potential, p, &contacts);
                    cache.factorizations += 1;
                    (delta, its, res) = solve(&cache.factor);
                }
                if its > REFACTOR_ABOVE {
                    cache.stale = true;
                }
                (delta, its, res)
            }
        };
        out.hessian_products += its as u64;
        if failed(res) {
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
