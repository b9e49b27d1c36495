//! FIRE 2.0 (Guénolé et al., Comput. Mater. Sci. 175, 109584 (2020); after Bitzek et al.,
//! PRL 97, 170201 (2006)) for the disk packing, optionally constrained to the hyperplane
//! ⟨c|r − r₀⟩ = const of an AQRD step (§7).
//!
//! State: velocities v (real coordinates, unit masses), time step Δt, mixing α, the count of
//! consecutive downhill steps. One iteration, with P = F·v:
//! * P > 0: after N_delay downhill steps, Δt ← min(f_inc Δt, Δt_max), α ← f_α α;
//! * P ≤ 0: (after the first N_delay iterations) Δt ← max(f_dec Δt, Δt_min), α ← α₀; then the
//!   FIRE 2.0 correction x ← x − ½Δt v and v ← 0;
//! * semi-implicit Euler: v ← v + Δt F, mixing v ← (1−α) v + α |v| F/|F|, x ← x + Δt v.
//!
//! Norms |v|, |F| are over the whole 2N vector (no ε regularization: TOOLCHAIN.md notes that
//! sqrt(ΣF² + ε) degrades FIRE to damped dynamics at small forces). Convergence is
//! max_i |F_i| < ftol on the per-particle force norm (§5). With a constraint c (⟨c|c⟩ = 1) the
//! forces and velocities are projected, F⊥ = F − ⟨F|c⟩c (a Lagrange multiplier), and convergence
//! is judged on F⊥. Positions move in real coordinates; the reduced frame follows
//! (s_x += Δx − γΔy).

use super::Residual;
use crate::config::Minimizer as MinimizerConfig;
use crate::error::Termination;
use crate::model::{Evaluation, ForceField, Packing};
use std::sync::atomic::{AtomicBool, Ordering};

/// FIRE parameters (see `[minimizer]` in the config for meanings and defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FireParams {
    pub ftol: f64,
    pub max_iterations: u64,
    pub dt0: f64,
    pub dt_max: f64,
    pub dt_min: f64,
    pub n_delay: u32,
    pub f_inc: f64,
    pub f_dec: f64,
    pub alpha0: f64,
    pub f_alpha: f64,
    /// Newton–CG polish once max|F| < polish_below (0 = off; see `minimize::newton`).
    pub polish_below: f64,
    /// Inexact-Newton forcing η of the polish (0 = off; see `minimize::newton`).
    pub polish_forcing: f64,
    /// Precondition the polish's CG by a lagged sparse LDLᵀ factor (see `minimize::newton`).
    pub polish_factor: bool,
}

impl FireParams {
    pub fn from_config(m: &MinimizerConfig) -> FireParams {
        FireParams {
            ftol: m.ftol,
            max_iterations: m.max_iterations,
            dt0: m.dt0,
            dt_max: m.dt_max,
            dt_min: m.dt_min,
            n_delay: m.n_delay,
            f_inc: m.f_inc,
            f_dec: m.f_dec,
            alpha0: m.alpha0,
            f_alpha: m.f_alpha,
            polish_below: m.polish_below,
            polish_forcing: m.polish_forcing,
            polish_factor: m.polish_factor,
        }
    }
}

/// The outcome of one minimization.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FireStats {
    pub termination: Termination,
    /// Force evaluations after the initial one (0 if the start was already converged).
    pub iterations: u64,
    /// Final max_i |F_i| (projected for a constrained minimization).
    pub max_force: f64,
    /// Energy, virial and contacts at the final positions.
    pub evaluation: Evaluation,
    /// ⟨F|c⟩ of the full force at the final positions (0 without constraint).
    pub force_along_pattern: f64,
    /// Hessian-vector products of the Newton polish (0 without polish).
    pub hessian_products: u64,
}

/// FIRE with its work buffers (reused between minimizations: no allocation per step).
#[derive(Debug, Clone)]
pub struct Fire {
    pub params: FireParams,
    vx: Vec<f64>,
    vy: Vec<f64>,
    /// Forces at the last evaluated positions (projected when constrained).
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
    /// The polish's lagged factor (`polish_factor`), kept from one minimization to the next.
    pub factor_cache: super::newton::FactorCache,
}

/// Polls for a stop request every this many iterations (an atomic load is cheap, but not free).
const STOP_POLL_INTERVAL: u64 = 256;

/// Polish attempts per minimization (each may fail and hand back to FIRE).
const MAX_POLISH_ATTEMPTS: u32 = 6;
/// After a failed attempt (Newton steps not accepted or not positive definite: the state is
/// still near an instability) the next one waits until FIRE has brought max|F| this factor
/// below the failure point.
const POLISH_RETRY_FACTOR: f64 = 1e-2;
/// CG budget of one Newton step of the polish.
const POLISH_CG_MAX_ITERATIONS: usize = 20_000;

/// Constrained minimizations re-project v ⊥ c every this many iterations (rounding drift only).
const VELOCITY_REPROJECT_INTERVAL: u64 = 64;

impl Fire {
    /// FIRE with the configured parameters (`[minimizer]`).
    pub fn from_config(m: &MinimizerConfig) -> Fire {
        Fire::new(FireParams::from_config(m))
    }

    /// The velocities at the end of the last minimization (FIRE's unit masses).
    pub fn velocities(&self) -> (&[f64], &[f64]) {
        (&self.vx, &self.vy)
    }

    pub fn new(params: FireParams) -> Fire {
        Fire {
            params,
            vx: Vec::new(),
            vy: Vec::new(),
            fx: Vec::new(),
            fy: Vec::new(),
            factor_cache: Default::default(),
        }
    }

    /// Minimizes `p` in place at fixed box and strain. `constraint` = (c_x, c_y) with ⟨c|c⟩ = 1.
    ///
    /// The loop: one [`Fire::advance`] of the state, a force evaluation, the termination tests,
    /// and — once max|F| is below `polish_below` — a Newton polish (`minimize::newton`), after
    /// which FIRE goes on at rest from the polished point if the polish moved it.
    pub fn minimize(
        &mut self,
        p: &mut Packing,
        ff: &mut ForceField,
        constraint: Option<(&[f64], &[f64])>,
        stop: Option<&AtomicBool>,
    ) -> FireStats {
        let prm = self.params;
        self.reset(p.n());
        let ftol2 = prm.ftol * prm.ftol;

        let (mut res, fnorm2, _) = self.evaluate(p, ff, constraint);
        let mut tally = Tally::default();
        if let Some(t) = finished(&res, ftol2) {
            return tally.stats(t, 0, &res);
        }
        let mut gate = PolishGate::new(&prm);
        let mut state = FireState::at_rest(&prm, fnorm2);
        for it in 1..=prm.max_iterations {
            self.advance(&mut state, it, p, constraint);
            let (now, fnorm2, power) = self.evaluate(p, ff, constraint);
            (state.fnorm2, state.power) = (fnorm2, power);
            res = now;
            if let Some(t) = finished(&res, ftol2) {
                return tally.stats(t, it, &res);
            }
            if gate.opens(&prm, res.fmax2) {
                gate.attempts += 1;
                let pol = self.polish(p, ff, constraint, res, &mut tally);
                res = pol.residual;
                if pol.converged {
                    return tally.stats(Termination::Converged, it, &res);
                }
                gate.gate2 = res.fmax2 * (POLISH_RETRY_FACTOR * POLISH_RETRY_FACTOR);
                // FIRE goes on from the best point, afresh — or, if the polish moved nothing
                // (no Newton step accepted: positions and forces are as they were), as if the
                // attempt had not been made.
                if pol.moved {
                    state = self.restart_at_rest(&prm);
                }
            }
            if it % STOP_POLL_INTERVAL == 0 && stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                return tally.stats(Termination::Interrupted, it, &res);
            }
        }
        tally.stats(Termination::MaxIterations, prm.max_iterations, &res)
    }

    /// Sizes the work buffers for `n` particles, velocities zeroed.
    fn reset(&mut self, n: usize) {
        self.vx.clear();
        self.vx.resize(n, 0.0);
        self.vy.clear();
        self.vy.resize(n, 0.0);
        self.fx.resize(n, 0.0);
        self.fy.resize(n, 0.0);
    }

    /// Evaluates the forces at `p` into `self.fx, self.fy`, projected when constrained; returns
    /// the residual, |F|² and P = F·v with the current velocities.
    fn evaluate(
        &mut self,
        p: &Packing,
        ff: &mut ForceField,
        constraint: Option<(&[f64], &[f64])>,
    ) -> (Residual, f64, f64) {
        let ev = ff.compute(p, &mut self.fx, &mut self.fy);
        let (fc, fmax2, fnorm2, power) =
            project(&mut self.fx, &mut self.fy, constraint, &self.vx, &self.vy);
        let res = Residual {
            fmax2,
            evaluation: ev,
            force_along_pattern: fc,
        };
        (res, fnorm2, power)
    }

    /// One Newton polish attempt (`minimize::newton`) from `res`, the residual of the forces in
    /// `self.fx, self.fy`; its Hessian products and force evaluations are counted in `tally`.
    fn polish(
        &mut self,
        p: &mut Packing,
        ff: &mut ForceField,
        constraint: Option<(&[f64], &[f64])>,
        res: Residual,
        tally: &mut Tally,
    ) -> super::newton::Polish {
        let prm = self.params;
        let pol = super::newton::polish(
            p,
            ff,
            constraint,
            (&mut self.fx, &mut self.fy),
            res,
            super::newton::PolishRequest {
                ftol: prm.ftol,
                forcing: prm.polish_forcing,
                cg_max_iterations: POLISH_CG_MAX_ITERATIONS,
                cache: prm.polish_factor.then_some(&mut self.factor_cache),
            },
        );
        tally.hessian_products += pol.hessian_products;
        tally.extra_evaluations += pol.evaluations;
        pol
    }

    /// FIRE afresh at the current positions: velocities zeroed, the state at rest with |F|² of
    /// the forces in `self.fx, self.fy`.
    fn restart_at_rest(&mut self, prm: &FireParams) -> FireState {
        self.vx.fill(0.0);
        self.vy.fill(0.0);
        let fnorm2 = self
            .fx
            .iter()
            .zip(&self.fy)
            .map(|(a, b)| a * a + b * b)
            .sum();
        FireState::at_rest(prm, fnorm2)
    }

    /// One FIRE iteration up to the next force evaluation (module doc): the adaptation of Δt and
    /// α from P = F·v of `state`, then one pass over the particles — [uphill: x ← x − ½Δt v,
    /// v ← 0], v ← v + Δt F, mixing, x ← x + Δt v — with the forces of the current positions in
    /// `self.fx, self.fy`. Leaves Σv² of the new velocities in `state.vv`; the caller sets
    /// `state.fnorm2` and `state.power` from the forces at the new positions.
    pub fn advance(
        &mut self,
        state: &mut FireState,
        it: u64,
        p: &mut Packing,
        constraint: Option<(&[f64], &[f64])>,
    ) {
        let n = p.n();
        let uphill = state.adapt(&self.params, it);
        let FireState {
            dt,
            alpha,
            vv,
            power,
            fnorm2,
            ..
        } = *state;
        // |v + Δt F|² = Σv² + 2Δt P + Δt² |F|² from the sums of the last pass.
        let vnorm2 = if uphill {
            dt * dt * fnorm2
        } else {
            (vv + 2.0 * dt * power + dt * dt * fnorm2).max(0.0)
        };
        let mix = if fnorm2 > 0.0 {
            alpha * (vnorm2 / fnorm2).sqrt()
        } else {
            0.0
        };
        let keep = 1.0 - alpha;
        let back = if uphill { -0.5 * dt } else { 0.0 };
        let vscale = if uphill { 0.0 } else { 1.0 };
        let g = p.strain;
        let mut vv = 0.0;
        {
            let (vx, vy) = (&mut self.vx[..n], &mut self.vy[..n]);
            let (fx, fy) = (&self.fx[..n], &self.fy[..n]);
            let (sx, sy) = (&mut p.sx[..n], &mut p.sy[..n]);
            for i in 0..n {
                let (ox, oy) = (vx[i], vy[i]);
                let nx = keep * (vscale * ox + dt * fx[i]) + mix * fx[i];
                let ny = keep * (vscale * oy + dt * fy[i]) + mix * fy[i];
                vx[i] = nx;
                vy[i] = ny;
                vv += nx * nx + ny * ny;
                let (dx, dy) = (back * ox + dt * nx, back * oy + dt * ny);
                sx[i] += dx - g * dy;
                sy[i] += dy;
            }
        }
        if let Some((cx, cy)) = constraint {
            // v ⊥ c holds analytically (v is built from projected forces); remove the
            // rounding drift now and then.
            if it.is_multiple_of(VELOCITY_REPROJECT_INTERVAL) {
                let (vx, vy) = (&mut self.vx[..n], &mut self.vy[..n]);
                super::remove_pattern_component(vx, vy, Some((cx, cy)));
                vv = 0.0;
                for i in 0..n {
                    vv += vx[i] * vx[i] + vy[i] * vy[i];
                }
            }
        }
        state.vv = vv;
    }
}

/// FIRE's dynamical state between iterations (module doc): the time step Δt, the mixing α, the
/// count of consecutive downhill steps, and the sums over the current velocities and forces
/// that the next iteration needs (the velocities themselves are `Fire`'s buffers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FireState {
    pub dt: f64,
    pub alpha: f64,
    pub n_pos: u32,
    /// Σ v².
    pub vv: f64,
    /// P = F·v.
    pub power: f64,
    /// |F|².
    pub fnorm2: f64,
}

impl FireState {
    /// At rest (v = 0), Δt₀ and α₀, with forces of squared norm `fnorm2`.
    pub fn at_rest(prm: &FireParams, fnorm2: f64) -> FireState {
        FireState {
            dt: prm.dt0,
            alpha: prm.alpha0,
            n_pos: 0,
            vv: 0.0,
            power: 0.0,
            fnorm2,
        }
    }

    /// The adaptation of iteration `it` (module doc): downhill (P > 0), after N_delay such steps,
    /// Δt grows and α shrinks; uphill, after the first N_delay iterations, Δt shrinks and α is
    /// reset. Returns whether the state is uphill (P ≤ 0).
    fn adapt(&mut self, prm: &FireParams, it: u64) -> bool {
        let uphill = self.power <= 0.0;
        if !uphill {
            self.n_pos += 1;
            if self.n_pos > prm.n_delay {
                self.dt = (self.dt * prm.f_inc).min(prm.dt_max);
                self.alpha *= prm.f_alpha;
            }
        } else {
            self.n_pos = 0;
            if it > prm.n_delay as u64 {
                self.dt = (self.dt * prm.f_dec).max(prm.dt_min);
                self.alpha = prm.alpha0;
            }
        }
        uphill
    }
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
            termination,
            iterations: iterations + self.extra_evaluations,
            max_force: res.fmax2.sqrt(),
            evaluation: res.evaluation,
            force_along_pattern: res.force_along_pattern,
            hessian_products: self.hessian_products,
        }
    }
}

/// When a minimization's polish attempts start: the attempts made, and max|F|² below which the
/// next one starts (`polish_below`², then [`POLISH_RETRY_FACTOR`]² below a failure point).
struct PolishGate {
    attempts: u32,
    gate2: f64,
}

impl PolishGate {
    fn new(prm: &FireParams) -> PolishGate {
        PolishGate {
            attempts: 0,
            gate2: prm.polish_below * prm.polish_below,
        }
    }

    /// Whether a polish attempt starts at max|F|² = `fmax2`.
    fn opens(&self, prm: &FireParams, fmax2: f64) -> bool {
        prm.polish_below > 0.0 && fmax2 < self.gate2 && self.attempts < MAX_POLISH_ATTEMPTS
    }
}

/// The termination a residual means on its own: non-finite energy or force, or converged.
fn finished(res: &Residual, ftol2: f64) -> Option<Termination> {
    if !res.evaluation.energy.is_finite() || !res.fmax2.is_finite() {
        Some(Termination::NonFinite)
    } else if res.fmax2 < ftol2 {
        Some(Termination::Converged)
    } else {
        None
    }
}

/// Projects F ⊥ c in place when constrained; returns (⟨F|c⟩ of the full force, max_i |F_i|²,
/// |F|², F·v) of the (projected) force, in one pass after the projection.
fn project(
    fx: &mut [f64],
    fy: &mut [f64],
    constraint: Option<(&[f64], &[f64])>,
    vx: &[f64],
    vy: &[f64],
) -> (f64, f64, f64, f64) {
    let n = fx.len();
    let fc = super::remove_pattern_component(fx, fy, constraint);
    let (vx, vy) = (&vx[..n], &vy[..n]);
    let (mut fmax2, mut fnorm2, mut power) = (0.0f64, 0.0, 0.0);
    for i in 0..n {
        let f2 = fx[i] * fx[i] + fy[i] * fy[i];
        fnorm2 += f2;
        power += fx[i] * vx[i] + fy[i] * vy[i];
        // `max` would drop a NaN; keep it visible.
        if f2 > fmax2 || f2.is_nan() {
            fmax2 = f2;
        }
    }
    (fc, fmax2, fnorm2, power)
}
