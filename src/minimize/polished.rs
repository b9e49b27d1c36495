//! FIRE with the Newton polish of an event (docs/physics.md §12, `minimize::newton`): the loop
//! over [`Fire::init`] and [`Fire::apply`] that, once max|F| is below a threshold, hands the
//! state to an inexact Newton polish, and goes on with FIRE at rest from the polished point if
//! the polish moved it but did not converge. A failed attempt (Newton steps not accepted or not
//! positive definite: the state is still near an instability) makes the next one wait until
//! FIRE has brought max|F| [`POLISH_RETRY_FACTOR`] below the failure point.

use super::fire::{finished, stop_requested, Fire, FireStats};
use super::newton::{self, PolishRequest};
use super::stability::FactorCache;
use super::Residual;
use crate::error::Termination;
use crate::model::{ForceField, Packing};
use std::sync::atomic::AtomicBool;

/// Polish attempts per minimization (each may fail and hand back to FIRE).
const MAX_POLISH_ATTEMPTS: u32 = 6;
/// After a failed attempt the next one waits until FIRE has brought max|F| this factor below
/// the failure point.
pub const POLISH_RETRY_FACTOR: f64 = 1e-2;
/// CG budget of one Newton step of the polish.
const POLISH_CG_MAX_ITERATIONS: usize = 20_000;

/// The Newton polish a minimization switches to once max|F| < `below` (`minimize::newton`):
/// inexact with the forcing η = `forcing` (0 = off), its CG preconditioned by the factor of
/// `cache` where given (block-Jacobi otherwise), which it may renew.
#[derive(Debug)]
pub struct Polish<'a> {
    /// The max|F| below which the first attempt starts (0: never).
    pub below: f64,
    /// The inexact-Newton forcing η (0: exact solves).
    pub forcing: f64,
    /// The factor cache of the last accepted state, the CG's preconditioner where given.
    pub cache: Option<&'a mut FactorCache>,
}

/// Work of a minimization beyond FIRE's own iterations: the polish's Hessian products and force
/// evaluations.
#[derive(Debug, Default, Clone, Copy)]
struct Tally {
    hessian_products: u64,
    extra_evaluations: u64,
}

impl Tally {
    fn stats(&self, termination: Termination, iterations: u64, res: &Residual) -> FireStats {
        FireStats {
            iterations: iterations + self.extra_evaluations,
            hessian_products: self.hessian_products,
            ..FireStats::new(termination, iterations, res)
        }
    }
}

/// When a minimization's polish attempts start: the attempts made, the threshold max|F| of the
/// first (0: no polish) and max|F|² below which the next one starts (the threshold², then
/// [`POLISH_RETRY_FACTOR`]² below a failure point).
struct PolishGate {
    attempts: u32,
    below: f64,
    gate2: f64,
}

impl PolishGate {
    fn new(below: f64) -> PolishGate {
        PolishGate {
            attempts: 0,
            below,
            gate2: below * below,
        }
    }

    /// Whether a polish attempt starts at max|F|² = `fmax2`.
    fn opens(&self, fmax2: f64) -> bool {
        self.below > 0.0 && fmax2 < self.gate2 && self.attempts < MAX_POLISH_ATTEMPTS
    }
}

impl Polish<'_> {
    /// Minimizes `p` in place at fixed box and strain by `fire` with this polish (module doc);
    /// `constraint` = (c_x, c_y) with ⟨c|c⟩ = 1. The stats count the polish's force
    /// evaluations among the iterations and its Hessian products.
    pub fn minimize(
        mut self,
        fire: &mut Fire,
        p: &mut Packing,
        ff: &mut ForceField,
        constraint: Option<(&[f64], &[f64])>,
        stop: Option<&AtomicBool>,
    ) -> FireStats {
        let prm = *fire.params();
        let ftol2 = prm.ftol * prm.ftol;
        let mut res = fire.init(p, ff, constraint);
        let mut tally = Tally::default();
        if let Some(t) = finished(&res, ftol2) {
            return tally.stats(t, 0, &res);
        }
        let mut gate = PolishGate::new(self.below);
        while fire.iteration() < prm.max_iterations {
            res = fire.apply(p, ff, constraint);
            let it = fire.iteration();
            if let Some(t) = finished(&res, ftol2) {
                return tally.stats(t, it, &res);
            }
            if gate.opens(res.fmax2) {
                gate.attempts += 1;
                let pol = newton::polish(
                    p,
                    ff,
                    constraint,
                    fire.forces_mut(),
                    res,
                    PolishRequest {
                        ftol: prm.ftol,
                        forcing: self.forcing,
                        cg_max_iterations: POLISH_CG_MAX_ITERATIONS,
                        cache: self.cache.as_deref_mut(),
                    },
                );
                tally.hessian_products += pol.hessian_products;
                tally.extra_evaluations += pol.evaluations;
                res = pol.residual;
                if pol.converged {
                    return tally.stats(Termination::Converged, it, &res);
                }
                gate.gate2 = res.fmax2 * (POLISH_RETRY_FACTOR * POLISH_RETRY_FACTOR);
                // FIRE goes on from the best point, afresh — or, if the polish moved nothing
                // (no Newton step accepted: positions and forces are as they were), as if the
                // attempt had not been made.
                if pol.moved {
                    fire.restart_at_rest();
                }
            }
            if stop_requested(it, stop) {
                return tally.stats(Termination::Interrupted, it, &res);
            }
        }
        tally.stats(Termination::MaxIterations, prm.max_iterations, &res)
    }
}
