//! Newton–CG polish of a minimization that FIRE has brought inside the basin (max|F| below
//! `[minimizer] polish_below`): the last decades of the tolerance cost FIRE most of its
//! iterations (its convergence is linear, set by the softest modes), while Newton steps
//! H δ = F, solved by block-Jacobi-preconditioned CG on the non-rattler, translation-free space
//! (⊥ c for an AQRD constraint), converge quadratically. Rattlers, whose rows H leaves out,
//! take their own Newton step with the normal stiffness of their contacts (`rattler_steps`):
//! without it a rattler's residual force stops the polish. Each step is accepted only if it
//! lowers max|Fᵢ| (halving it up to four times); otherwise the polish gives up and FIRE
//! continues from the best point (FIRE waits for max|F| to fall 100× below the failure point
//! before the next attempt: `polished::POLISH_RETRY_FACTOR`). Inside the basin the polish ends where
//! FIRE would, to within ftol; started high (the presets' 1e-5), close to an instability, it can
//! end in another minimum than FIRE — a trajectory-changing option (BENCHMARKS.md).
//!
//! Two options of the polish (`[minimizer]`):
//! * `polish_forcing` = η: each Newton step solves to the relative residual
//!   max(0.1 ftol / max|F|, η max|F|) (clamped to [1e-10, 1e-2]) instead of the first term only —
//!   an inexact Newton method whose forcing term shrinks with |F|, so convergence stays
//!   quadratic while the early steps, whose error is dominated by the quadratic part anyway,
//!   stop CG decades earlier. 0 = off.
//! * `polish_factor`: CG preconditioned by a sparse LDLᵀ factor of an earlier Hessian
//!   ([`crate::minimize::factor`]) instead of block-Jacobi. The factor is kept between
//!   minimizations (in the [`FactorCache`] of the minimizer) and rebuilt at the current state
//!   when a solve needed more than [`REFACTOR_ABOVE`] iterations, or failed with it; where the
//!   current Hessian has no factor (not positive definite: near an instability) the lagged one
//!   stays in use.

use super::project_force as project;
use super::rattlers::{complete_step, rattler_blocks};
use super::stability::{BranchFactor, FactorCache};
use crate::model::hessian::Hessian;
use crate::model::{ForceField, Packing};

/// Newton steps per polish attempt (damped steps near an instability need more than the
/// two or three of the quadratic regime).
const MAX_NEWTON_STEPS: usize = 12;
/// Step halvings of the acceptance test.
const MAX_HALVINGS: usize = 4;

/// A lagged factor solve slower than this many CG iterations marks the factor stale: the next
/// solve refactors at its own state. A factorization costs about as much as 40 factor-
/// preconditioned iterations at N = 2048 (BENCHMARKS.md).
pub const REFACTOR_ABOVE: usize = 10;

/// The result of a polish attempt.
pub struct Polish {
    /// Whether it reached max|F| < ftol.
    pub converged: bool,
    /// Whether any Newton step was accepted (otherwise `p` and the forces are as they came).
    pub moved: bool,
    /// Force evaluations made.
    pub evaluations: u64,
    /// Hessian-vector products (CG iterations) made.
    pub hessian_products: u64,
    /// The forces at the final positions.
    pub residual: super::Residual,
}

/// What a polish aims at and with what: the force tolerance, the inexact-Newton forcing η (0 =
/// off), the CG budget of one Newton step and the lagged factor (`polish_factor`; `None`: plain
/// CG).
pub struct PolishRequest<'a> {
    /// The force tolerance max|F| < ftol (E/d).
    pub ftol: f64,
    /// The inexact-Newton forcing η (0: exact solves).
    pub forcing: f64,
    /// CG iterations per Newton step.
    pub cg_max_iterations: usize,
    /// The factor cache whose factor preconditions the CG (block-Jacobi without), renewed where
    /// stale.
    pub cache: Option<&'a mut FactorCache>,
}

/// Polishes `p` towards `req.ftol`; `forces` hold the (projected) forces at p and `start` their
/// residual.
pub fn polish(
    p: &mut Packing,
    ff: &mut ForceField,
    constraint: Option<(&[f64], &[f64])>,
    forces: (&mut [f64], &mut [f64]),
    start: super::Residual,
    mut req: PolishRequest,
) -> Polish {
    let (fx, fy) = forces;
    let ftol = req.ftol;
    let (mut fmax2, mut evaluation, mut fc) =
        (start.fmax2, start.evaluation, start.force_along_pattern);
    let n = p.n();
    let mut out = Polish {
        converged: false,
        moved: false,
        evaluations: 0,
        hessian_products: 0,
        residual: start,
    };
    let (mut x0, mut y0) = (vec![0.0; n], vec![0.0; n]);
    for _ in 0..MAX_NEWTON_STEPS {
        let step = newton_step(
            p,
            ff,
            constraint,
            (&*fx, &*fy),
            fmax2,
            &mut req,
            &mut out.hessian_products,
        );
        let Some(delta) = step else {
            return out; // not positive definite here, or no convergence: leave it to FIRE
        };
        x0.copy_from_slice(&p.sx);
        y0.copy_from_slice(&p.sy);
        let (accepted, evaluations) = line_search(
            p,
            ff,
            constraint,
            (&mut *fx, &mut *fy),
            &delta,
            (&x0, &y0),
            fmax2,
        );
        out.evaluations += evaluations;
        let Some(r) = accepted else {
            // Back to the best point, with its forces.
            p.sx.copy_from_slice(&x0);
            p.sy.copy_from_slice(&y0);
            ff.compute(p, fx, fy);
            out.evaluations += 1;
            project(fx, fy, constraint);
            break;
        };
        (fmax2, evaluation, fc) = (r.fmax2, r.evaluation, r.force_along_pattern);
        out.moved = true;
        out.residual = super::Residual {
            fmax2,
            evaluation,
            force_along_pattern: fc,
        };
        if fmax2 < ftol * ftol {
            out.converged = true;
            return out;
        }
    }
    out.residual = super::Residual {
        fmax2,
        evaluation,
        force_along_pattern: fc,
    };
    out
}

/// The Newton step δ at `p`, whose (projected) forces are `forces` with max|F|² `fmax2`: H δ = F
/// solved to the relative residual of the module doc (with the lagged factor of `req.cache`,
/// if any), completed by the rattlers' own steps; None where the solve failed. Its Hessian
/// products are counted in `hessian_products`.
fn newton_step(
    p: &Packing,
    ff: &mut ForceField,
    constraint: Option<(&[f64], &[f64])>,
    forces: (&[f64], &[f64]),
    fmax2: f64,
    req: &mut PolishRequest,
    hessian_products: &mut u64,
) -> Option<Vec<f64>> {
    let (fx, fy) = forces;
    let n = p.n();
    let (h, contacts, rattler) = super::stability::state_hessian(p, ff, constraint);
    let b: Vec<f64> = (0..n).flat_map(|i| [fx[i], fy[i]]).collect();
    // Aim one step below ftol in the linear part (the quadratic part shrinks with |F|²),
    // or, inexactly, at η |F| when that is looser.
    let fnow = fmax2.sqrt();
    let rtol = (0.1 * req.ftol / fnow)
        .max(req.forcing * fnow)
        .clamp(1e-10, 1e-2);
    let system = NewtonSystem {
        h: &h,
        b: &b,
        rtol,
        cg_max_iterations: req.cg_max_iterations,
    };
    let (mut delta, its, res) = match req.cache.as_deref_mut() {
        None => system.solve(&None),
        Some(cache) => solve_lagged(&system, cache, p, &rattler, hessian_products),
    };
    *hessian_products += its as u64;
    if system.failed(res) {
        return None;
    }
    if rattler.iter().any(|&r| r) {
        let blocks = rattler_blocks(ff.potential, &contacts, &rattler);
        complete_step(&blocks, fx, fy, constraint, &mut delta);
    }
    Some(delta)
}

/// One Newton system H δ = b of the polish, with the relative residual and CG budget it is
/// solved to.
struct NewtonSystem<'a> {
    h: &'a Hessian,
    b: &'a [f64],
    rtol: f64,
    cg_max_iterations: usize,
}

impl NewtonSystem<'_> {
    /// CG on the system, preconditioned by `factor` (block-Jacobi without one): (δ, iterations,
    /// relative residual).
    fn solve(&self, factor: &Option<BranchFactor>) -> (Vec<f64>, usize, f64) {
        let (h, b, rtol, cg_max_iterations) = (self.h, self.b, self.rtol, self.cg_max_iterations);
        match factor {
            Some(f) => h.solve_with(b, rtol, cg_max_iterations, &|r, z| f.apply(r, z)),
            None => h.solve(b, rtol, cg_max_iterations),
        }
    }

    /// Whether a solve with this relative residual failed (NaN, or 10× beyond the aim).
    fn failed(&self, res: f64) -> bool {
        res.is_nan() || res > 10.0 * self.rtol
    }
}

/// The solve with the lagged factor of `cache` (`polish_factor`, module doc): a factor of this
/// state first where there is none or it is stale, once more with one where the lagged factor's
/// solve failed, and the factor marked stale after a slow solve. The Hessian products of a solve
/// that is redone are counted in `hessian_products`.
fn solve_lagged(
    system: &NewtonSystem,
    cache: &mut FactorCache,
    p: &Packing,
    rattler: &[bool],
    hessian_products: &mut u64,
) -> (Vec<f64>, usize, f64) {
    let h = system.h;
    let mut fresh = false;
    if cache.factor.is_none() || cache.stale {
        cache.factorizations += 1;
        cache.stale = false;
        // No usable factor where H is not positive definite on the relaxation
        // space (close to an instability): the lagged one, which is, goes on
        // serving.
        if let Some((f, _)) =
            BranchFactor::with_borders(h.clone(), p, rattler, &[], &mut cache.orders)
        {
            fresh = cache.offer(f);
        }
    }
    let (mut delta, mut its, mut res) = system.solve(&cache.factor);
    if system.failed(res) && !fresh {
        // A lagged factor may be too far off (contacts changed): once more with a
        // factor of this state, if it has one.
        cache.factorizations += 1;
        if let Some((f, _)) =
            BranchFactor::with_borders(h.clone(), p, rattler, &[], &mut cache.orders)
        {
            if cache.offer(f) {
                *hessian_products += its as u64;
                (delta, its, res) = system.solve(&cache.factor);
            }
        }
    }
    if its > REFACTOR_ABOVE {
        cache.stale = true;
    }
    (delta, its, res)
}

/// The acceptance test of a Newton step `delta` from `origin`: p = x0 + tδ for t = 1, ½, …
/// ([`MAX_HALVINGS`] halvings at most) until the energy is finite and max|F|² below `fmax2`.
/// Returns the residual of the accepted point, if any (the forces of the last trial are left in
/// `forces`), and the force evaluations made.
fn line_search(
    p: &mut Packing,
    ff: &mut ForceField,
    constraint: Option<(&[f64], &[f64])>,
    forces: (&mut [f64], &mut [f64]),
    delta: &[f64],
    origin: (&[f64], &[f64]),
    fmax2: f64,
) -> (Option<super::Residual>, u64) {
    let (fx, fy) = forces;
    let (x0, y0) = origin;
    let n = p.n();
    let g = p.strain;
    let mut evaluations = 0u64;
    let mut t = 1.0;
    for _ in 0..=MAX_HALVINGS {
        for i in 0..n {
            let (dx, dy) = (t * delta[2 * i], t * delta[2 * i + 1]);
            p.sx[i] = x0[i] + dx - g * dy;
            p.sy[i] = y0[i] + dy;
        }
        let ev = ff.compute(p, fx, fy);
        evaluations += 1;
        let (m2, c) = project(fx, fy, constraint);
        if ev.energy.is_finite() && m2 < fmax2 {
            let accepted = super::Residual {
                fmax2: m2,
                evaluation: ev,
                force_along_pattern: c,
            };
            return (Some(accepted), evaluations);
        }
        t *= 0.5;
    }
    (None, evaluations)
}
