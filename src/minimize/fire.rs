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
    pub fn minimize(
        &mut self,
        p: &mut Packing,
        ff: &mut ForceField,
        constraint: Option<(&[f64], &[f64])>,
        stop: Option<&AtomicBool>,
    ) -> FireStats {
        let n = p.n();
        let prm = self.params;
        self.vx.clear();
        self.vx.resize(n, 0.0);
        self.vy.clear();
        self.vy.resize(n, 0.0);
        self.fx.resize(n, 0.0);
        self.fy.resize(n, 0.0);
        let ftol2 = prm.ftol * prm.ftol;

        let mut ev = ff.compute(p, &mut self.fx, &mut self.fy);
        let (mut fc, mut fmax2, mut fnorm2, _) =
            project(&mut self.fx, &mut self.fy, constraint, &self.vx, &self.vy);
        let mut hessian_products = 0u64;
        let mut extra_evaluations = 0u64;
        let mut polish_attempts = 0;
        // max|F|² below which the next polish attempt starts.
        let mut polish_gate2 = prm.polish_below * prm.polish_below;
        let stats =
            |termination, iterations: u64, fmax2: f64, ev, fc, hp: u64, extra: u64| FireStats {
                termination,
                iterations: iterations + extra,
                max_force: fmax2.sqrt(),
                evaluation: ev,
                force_along_pattern: fc,
                hessian_products: hp,
            };
        if !ev.energy.is_finite() || !fmax2.is_finite() {
            return stats(Termination::NonFinite, 0, fmax2, ev, fc, 0, 0);
        }
        if fmax2 < ftol2 {
            return stats(Termination::Converged, 0, fmax2, ev, fc, 0, 0);
        }

        let mut dt = prm.dt0;
        let mut alpha = prm.alpha0;
        let mut n_pos: u32 = 0;
        // Σ v² and P = F·v of the current state (v = 0 at the start).
        let (mut vv, mut power) = (0.0f64, 0.0f64);
        for it in 1..=prm.max_iterations {
            let uphill = power <= 0.0;
            if !uphill {
                n_pos += 1;
                if n_pos > prm.n_delay {
                    dt = (dt * prm.f_inc).min(prm.dt_max);
                    alpha *= prm.f_alpha;
                }
            } else {
                n_pos = 0;
                if it > prm.n_delay as u64 {
                    dt = (dt * prm.f_dec).max(prm.dt_min);
                    alpha = prm.alpha0;
                }
            }
            // One pass: [uphill: x ← x − ½Δt v, v ← 0], v ← v + Δt F, mixing, x ← x + Δt v.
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
            vv = 0.0;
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
                if it % VELOCITY_REPROJECT_INTERVAL == 0 {
                    let (vx, vy) = (&mut self.vx[..n], &mut self.vy[..n]);
                    super::remove_pattern_component(vx, vy, Some((cx, cy)));
                    vv = 0.0;
                    for i in 0..n {
                        vv += vx[i] * vx[i] + vy[i] * vy[i];
                    }
                }
            }
            ev = ff.compute(p, &mut self.fx, &mut self.fy);
            (fc, fmax2, fnorm2, power) =
                project(&mut self.fx, &mut self.fy, constraint, &self.vx, &self.vy);
            if !ev.energy.is_finite() || !fmax2.is_finite() {
                return stats(
                    Termination::NonFinite,
                    it,
                    fmax2,
                    ev,
                    fc,
                    hessian_products,
                    extra_evaluations,
                );
            }
            if fmax2 < ftol2 {
                return stats(
                    Termination::Converged,
                    it,
                    fmax2,
                    ev,
                    fc,
                    hessian_products,
                    extra_evaluations,
                );
            }
            if prm.polish_below > 0.0
                && fmax2 < polish_gate2
                && polish_attempts < MAX_POLISH_ATTEMPTS
            {
                polish_attempts += 1;
                let pol = super::newton::polish(
                    p,
                    ff,
                    constraint,
                    &mut self.fx,
                    &mut self.fy,
                    fmax2,
                    ev,
                    fc,
                    prm.ftol,
                    prm.polish_forcing,
                    POLISH_CG_MAX_ITERATIONS,
                    prm.polish_factor.then_some(&mut self.factor_cache),
                );
                hessian_products += pol.hessian_products;
                extra_evaluations += pol.evaluations;
                (fmax2, ev, fc) = (pol.fmax2, pol.evaluation, pol.force_along_pattern);
                if pol.converged {
                    return stats(
                        Termination::Converged,
                        it,
                        fmax2,
                        ev,
                        fc,
                        hessian_products,
                        extra_evaluations,
                    );
                }
                polish_gate2 = fmax2 * (POLISH_RETRY_FACTOR * POLISH_RETRY_FACTOR);
                // FIRE goes on from the best point, afresh — or, if the polish moved nothing
                // (no Newton step accepted: positions and forces are as they were), as if the
                // attempt had not been made.
                if pol.moved {
                    self.vx.fill(0.0);
                    self.vy.fill(0.0);
                    (vv, power) = (0.0, 0.0);
                    fnorm2 = self
                        .fx
                        .iter()
                        .zip(&self.fy)
                        .map(|(a, b)| a * a + b * b)
                        .sum();
                    dt = prm.dt0;
                    alpha = prm.alpha0;
                    n_pos = 0;
                }
            }
            if it % STOP_POLL_INTERVAL == 0 && stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                return stats(
                    Termination::Interrupted,
                    it,
                    fmax2,
                    ev,
                    fc,
                    hessian_products,
                    extra_evaluations,
                );
            }
        }
        stats(
            Termination::MaxIterations,
            prm.max_iterations,
            fmax2,
            ev,
            fc,
            hessian_products,
            extra_evaluations,
        )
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
