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
//! Norms |v|, |F| are over the whole 2N vector (no ε regularization: sqrt(ΣF² + ε) with a fixed ε
//! degrades FIRE to damped dynamics at small forces). Convergence is
//! max_i |F_i| < ftol on the per-particle force norm (§5). With a constraint c (⟨c|c⟩ = 1) the
//! forces and velocities are projected, F⊥ = F − ⟨F|c⟩c (a Lagrange multiplier), and convergence
//! is judged on F⊥. Positions move in real coordinates; the reduced frame follows
//! (s_x += Δx − γΔy).

use super::Residual;
use crate::avx2::avx2_or;
use crate::error::Termination;
use crate::model::{Evaluation, ForceField, Packing};
use std::sync::atomic::{AtomicBool, Ordering};

/// FIRE 2.0's parameters (docs/physics.md §5; `[minimizer]` in the config gives their defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FireParams {
    /// Convergence: max_i |F_i| < ftol (E/d).
    pub ftol: f64,
    /// Iteration budget of one minimization.
    pub max_iterations: u64,
    /// Initial time step Δt₀.
    pub dt0: f64,
    /// Largest time step Δt_max.
    pub dt_max: f64,
    /// Smallest time step Δt_min.
    pub dt_min: f64,
    /// N_delay: downhill steps before Δt may grow; iterations before an uphill step shrinks it.
    pub n_delay: u32,
    /// f_inc: Δt growth factor.
    pub f_inc: f64,
    /// f_dec: Δt reduction factor on an uphill step.
    pub f_dec: f64,
    /// α₀: the initial (and reset) mixing.
    pub alpha0: f64,
    /// f_α: α's reduction factor on a downhill step.
    pub f_alpha: f64,
}

/// The outcome of one minimization.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FireStats {
    /// Why it stopped.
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

/// FIRE's buffers and dynamical state (jax-md's `FireDescentState`: velocities, forces, Δt, α,
/// the downhill count), kept between minimizations so that no step allocates. A minimization is
/// [`Fire::init`] at the starting positions, then [`Fire::apply`] until the caller stops: the
/// loop is the caller's ([`Fire::minimize`] for plain FIRE, `minimize::polished` for FIRE with
/// the Newton polish of an event).
#[derive(Debug, Clone)]
pub struct Fire {
    params: FireParams,
    vx: Vec<f64>,
    vy: Vec<f64>,
    /// Forces at the current positions (projected when constrained).
    fx: Vec<f64>,
    fy: Vec<f64>,
    state: FireState,
    /// Iterations since [`Fire::init`] (the adaptation's clock: a restart at rest keeps it).
    iteration: u64,
}

/// Polls for a stop request every this many iterations (an atomic load is cheap, but not free).
pub const STOP_POLL_INTERVAL: u64 = 256;

/// Constrained minimizations re-project v ⊥ c every this many iterations (rounding drift only).
const VELOCITY_REPROJECT_INTERVAL: u64 = 64;

impl Fire {
    /// FIRE with parameters `params`, its buffers empty until the first [`Fire::init`].
    pub fn new(params: FireParams) -> Fire {
        Fire {
            params,
            vx: Vec::new(),
            vy: Vec::new(),
            fx: Vec::new(),
            fy: Vec::new(),
            state: FireState::at_rest(&params, 0.0),
            iteration: 0,
        }
    }

    /// The parameters it runs with.
    pub fn params(&self) -> &FireParams {
        &self.params
    }

    /// The velocities of the current iterate (FIRE's unit masses).
    pub fn velocities(&self) -> (&[f64], &[f64]) {
        (&self.vx, &self.vy)
    }

    /// Iterations (force evaluations) since [`Fire::init`].
    pub fn iteration(&self) -> u64 {
        self.iteration
    }

    /// The forces at the current positions (projected when constrained), for a method that
    /// moves the positions between FIRE's iterations and leaves them updated (the polish).
    pub fn forces_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        (&mut self.fx, &mut self.fy)
    }

    /// Starts a minimization at `p` (jax-md's `init`): velocities zeroed, the forces evaluated
    /// (projected on ⟨c|c⟩ = 1's complement when `constraint` = (c_x, c_y) is given), Δt₀ and
    /// α₀. Returns the residual at `p`.
    pub fn init(
        &mut self,
        p: &Packing,
        ff: &mut ForceField,
        constraint: Option<(&[f64], &[f64])>,
    ) -> Residual {
        let n = p.n();
        self.vx.clear();
        self.vx.resize(n, 0.0);
        self.vy.clear();
        self.vy.resize(n, 0.0);
        self.fx.resize(n, 0.0);
        self.fy.resize(n, 0.0);
        self.iteration = 0;
        let (res, fnorm2, _, _) = self.evaluate(p, ff, constraint);
        self.state = FireState::at_rest(&self.params, fnorm2);
        res
    }

    /// One FIRE iteration (jax-md's `apply`, module doc): the adaptation of Δt and α, one pass
    /// over the particles, and the forces at the new positions. Returns their residual.
    pub fn apply(
        &mut self,
        p: &mut Packing,
        ff: &mut ForceField,
        constraint: Option<(&[f64], &[f64])>,
    ) -> Residual {
        self.iteration += 1;
        self.advance(p, constraint);
        let (res, fnorm2, power, vv) = self.evaluate(p, ff, constraint);
        (self.state.fnorm2, self.state.power, self.state.vv) = (fnorm2, power, vv);
        res
    }

    /// FIRE afresh at the current positions (after another method moved them and updated
    /// [`Fire::forces_mut`]): velocities zeroed, Δt₀ and α₀, the iteration count kept.
    pub fn restart_at_rest(&mut self) {
        self.vx.fill(0.0);
        self.vy.fill(0.0);
        let fnorm2 = self
            .fx
            .iter()
            .zip(&self.fy)
            .map(|(a, b)| a * a + b * b)
            .sum();
        self.state = FireState::at_rest(&self.params, fnorm2);
    }

    /// Minimizes `p` in place at fixed box and strain by plain FIRE (the loop over
    /// [`Fire::init`] and [`Fire::apply`]) until converged, non-finite, `max_iterations` or a
    /// stop request. `constraint` = (c_x, c_y) with ⟨c|c⟩ = 1.
    pub fn minimize(
        &mut self,
        p: &mut Packing,
        ff: &mut ForceField,
        constraint: Option<(&[f64], &[f64])>,
        stop: Option<&AtomicBool>,
    ) -> FireStats {
        let ftol2 = self.params.ftol * self.params.ftol;
        let mut res = self.init(p, ff, constraint);
        if let Some(t) = finished(&res, ftol2) {
            return FireStats::new(t, 0, &res);
        }
        while self.iteration < self.params.max_iterations {
            res = self.apply(p, ff, constraint);
            if let Some(t) = finished(&res, ftol2) {
                return FireStats::new(t, self.iteration, &res);
            }
            if stop_requested(self.iteration, stop) {
                return FireStats::new(Termination::Interrupted, self.iteration, &res);
            }
        }
        FireStats::new(Termination::MaxIterations, self.iteration, &res)
    }

    /// Evaluates the forces at `p` into `self.fx, self.fy`, projected when constrained; returns
    /// the residual, |F|², P = F·v and Σv² with the current velocities.
    fn evaluate(
        &mut self,
        p: &Packing,
        ff: &mut ForceField,
        constraint: Option<(&[f64], &[f64])>,
    ) -> (Residual, f64, f64, f64) {
        let ev = ff.compute(p, &mut self.fx, &mut self.fy);
        let (fc, [fmax2, fnorm2, power, vv]) =
            project(&mut self.fx, &mut self.fy, constraint, &self.vx, &self.vy);
        let res = Residual {
            fmax2,
            evaluation: ev,
            force_along_pattern: fc,
        };
        (res, fnorm2, power, vv)
    }

    /// The particle pass of [`Fire::apply`] (module doc): the adaptation of Δt and α from
    /// P = F·v of the state, then — [uphill: x ← x − ½Δt v, v ← 0], v ← v + Δt F, mixing,
    /// x ← x + Δt v — with the forces of the current positions in `self.fx, self.fy`.
    fn advance(&mut self, p: &mut Packing, constraint: Option<(&[f64], &[f64])>) {
        let n = p.n();
        let it = self.iteration;
        let uphill = self.state.adapt(&self.params, it);
        let FireState {
            dt,
            alpha,
            vv,
            power,
            fnorm2,
            ..
        } = self.state;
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
        let coef = Coefficients {
            keep,
            vscale,
            dt,
            mix,
            back,
            strain: p.strain,
        };
        update(
            &coef,
            Arrays {
                vx: &mut self.vx[..n],
                vy: &mut self.vy[..n],
                fx: &self.fx[..n],
                fy: &self.fy[..n],
                sx: &mut p.sx[..n],
                sy: &mut p.sy[..n],
            },
        );
        if let Some((cx, cy)) = constraint {
            // v ⊥ c holds analytically (v is built from projected forces); remove the
            // rounding drift now and then.
            if it.is_multiple_of(VELOCITY_REPROJECT_INTERVAL) {
                let (vx, vy) = (&mut self.vx[..n], &mut self.vy[..n]);
                super::remove_pattern_component(vx, vy, Some((cx, cy)));
            }
        }
    }
}

/// FIRE's dynamical state between iterations (module doc): the time step Δt, the mixing α, the
/// count of consecutive downhill steps, and the sums over the current velocities and forces
/// that the next iteration needs (the velocities themselves are `Fire`'s buffers).
#[derive(Debug, Clone, Copy, PartialEq)]
struct FireState {
    dt: f64,
    alpha: f64,
    n_pos: u32,
    /// Σ v².
    vv: f64,
    /// P = F·v.
    power: f64,
    /// |F|².
    fnorm2: f64,
}

impl FireState {
    /// At rest (v = 0), Δt₀ and α₀, with forces of squared norm `fnorm2`.
    fn at_rest(prm: &FireParams, fnorm2: f64) -> FireState {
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

impl FireStats {
    /// The stats of a minimization that ended by `termination` after `iterations` force
    /// evaluations at the residual `res`, without a polish.
    pub fn new(termination: Termination, iterations: u64, res: &Residual) -> FireStats {
        FireStats {
            termination,
            iterations,
            max_force: res.fmax2.sqrt(),
            evaluation: res.evaluation,
            force_along_pattern: res.force_along_pattern,
            hessian_products: 0,
        }
    }
}

/// Whether a stop was requested, looked at every [`STOP_POLL_INTERVAL`] iterations.
pub fn stop_requested(iteration: u64, stop: Option<&AtomicBool>) -> bool {
    iteration.is_multiple_of(STOP_POLL_INTERVAL) && stop.is_some_and(|s| s.load(Ordering::Relaxed))
}

/// The termination a residual means on its own: non-finite energy or force, or converged.
pub fn finished(res: &Residual, ftol2: f64) -> Option<Termination> {
    if !res.evaluation.energy.is_finite() || !res.fmax2.is_finite() {
        Some(Termination::NonFinite)
    } else if res.fmax2 < ftol2 {
        Some(Termination::Converged)
    } else {
        None
    }
}

/// Projects F ⊥ c in place when constrained; returns ⟨F|c⟩ of the full force and
/// [max_i |F_i|², |F|², F·v, Σv²] of the (projected) force and the velocities, in one pass after
/// the projection.
fn project(
    fx: &mut [f64],
    fy: &mut [f64],
    constraint: Option<(&[f64], &[f64])>,
    vx: &[f64],
    vy: &[f64],
) -> (f64, [f64; 4]) {
    let fc = super::remove_pattern_component(fx, fy, constraint);
    (fc, force_sums(fx, fy, vx, vy))
}

/// The scalars of one FIRE update pass ([`Fire::advance`]).
struct Coefficients {
    keep: f64,
    vscale: f64,
    dt: f64,
    mix: f64,
    back: f64,
    strain: f64,
}

/// The arrays of one FIRE update pass: velocities and positions written, forces read.
struct Arrays<'a> {
    vx: &'a mut [f64],
    vy: &'a mut [f64],
    fx: &'a [f64],
    fy: &'a [f64],
    sx: &'a mut [f64],
    sy: &'a mut [f64],
}

/// The per-particle update of [`Fire::advance`]: v ← keep (vscale v + Δt F) + mix F, then
/// x ← x + back v_old + Δt v (real frame, s_x += Δx − γΔy).
///
/// Element-wise, so it vectorizes; where the CPU has AVX2 it runs as [`update_avx2`]. Σv² of the
/// new velocities is summed in the next [`force_sums`] pass, beside |F|² and F·v: three
/// independent in-order sums in one pass instead of one chain per pass. The operations and the
/// summation orders are those of one fused scalar loop over the particles (Rust never
/// reassociates or contracts into FMA), so every build gives the same bits as before (unit
/// test; like the force kernel, docs/physics.md §10). The same holds for the AQRD projection
/// (`minimize::remove_pattern_component`).
fn update(c: &Coefficients, a: Arrays) {
    avx2_or!(update_avx2(c, a), update_body(c, a))
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn update_avx2(c: &Coefficients, a: Arrays) {
    update_body(c, a)
}

#[inline(always)]
fn update_body(c: &Coefficients, a: Arrays) {
    let Arrays {
        vx,
        vy,
        fx,
        fy,
        sx,
        sy,
    } = a;
    let n = vx.len();
    let (vy, fx, fy, sx, sy) = (&mut vy[..n], &fx[..n], &fy[..n], &mut sx[..n], &mut sy[..n]);
    let Coefficients {
        keep,
        vscale,
        dt,
        mix,
        back,
        strain: g,
    } = *c;
    for i in 0..n {
        let (ox, oy) = (vx[i], vy[i]);
        let nx = keep * (vscale * ox + dt * fx[i]) + mix * fx[i];
        let ny = keep * (vscale * oy + dt * fy[i]) + mix * fy[i];
        vx[i] = nx;
        vy[i] = ny;
        let (dx, dy) = (back * ox + dt * nx, back * oy + dt * ny);
        sx[i] += dx - g * dy;
        sy[i] += dy;
    }
}

/// [max_i |F_i|², |F|², F·v, Σv²], the sums in particle order; a NaN force makes the maximum
/// NaN.
fn force_sums(fx: &[f64], fy: &[f64], vx: &[f64], vy: &[f64]) -> [f64; 4] {
    avx2_or!(
        force_sums_avx2(fx, fy, vx, vy),
        force_sums_body(fx, fy, vx, vy)
    )
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn force_sums_avx2(fx: &[f64], fy: &[f64], vx: &[f64], vy: &[f64]) -> [f64; 4] {
    force_sums_body(fx, fy, vx, vy)
}

#[inline(always)]
fn force_sums_body(fx: &[f64], fy: &[f64], vx: &[f64], vy: &[f64]) -> [f64; 4] {
    let n = fx.len();
    let (fy, vx, vy) = (&fy[..n], &vx[..n], &vy[..n]);
    let (mut fmax2, mut fnorm2, mut power, mut vv) = (0.0f64, 0.0, 0.0, 0.0);
    for i in 0..n {
        let f2 = fx[i] * fx[i] + fy[i] * fy[i];
        fnorm2 += f2;
        power += fx[i] * vx[i] + fy[i] * vy[i];
        vv += vx[i] * vx[i] + vy[i] * vy[i];
        // `max` would drop a NaN; keep it visible.
        if f2 > fmax2 || f2.is_nan() {
            fmax2 = f2;
        }
    }
    [fmax2, fnorm2, power, vv]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// Random vectors of length `n` with magnitudes over many decades (a FIRE run's forces and
    /// velocities span 1e-14 … 1), both signs.
    fn field(rng: &mut impl rand::Rng, n: usize) -> Vec<f64> {
        (0..n)
            .map(|_| {
                let m = 10f64.powf(-14.0 * rng.random::<f64>());
                if rng.random::<bool>() {
                    m
                } else {
                    -m
                }
            })
            .collect()
    }

    /// FIRE's update pass as one fused scalar loop with Σv² summed in it (the update written
    /// plainly): the reference the split passes must reproduce bit for bit.
    fn reference_update(c: &Coefficients, a: Arrays) -> f64 {
        let mut vv = 0.0;
        for i in 0..a.vx.len() {
            let (ox, oy) = (a.vx[i], a.vy[i]);
            let nx = c.keep * (c.vscale * ox + c.dt * a.fx[i]) + c.mix * a.fx[i];
            let ny = c.keep * (c.vscale * oy + c.dt * a.fy[i]) + c.mix * a.fy[i];
            a.vx[i] = nx;
            a.vy[i] = ny;
            vv += nx * nx + ny * ny;
            let (dx, dy) = (c.back * ox + c.dt * nx, c.back * oy + c.dt * ny);
            a.sx[i] += dx - c.strain * dy;
            a.sy[i] += dy;
        }
        vv
    }

    /// The AVX2 builds of FIRE's two per-particle passes (the update and the force sums) give
    /// the baseline build's bits and those of the fused scalar loop, for lengths with and without a remainder and for the
    /// uphill (back ≠ 0, vscale = 0) and downhill coefficients, and a NaN force keeps the
    /// maximum NaN: a task's result must not depend on the CPU it lands on (docs/physics.md
    /// §10). The two builds differ only in instruction selection; a reassociated sum or an FMA
    /// contraction would change bits here.
    #[test]
    fn avx2_fire_passes_are_bit_identical_to_baseline() {
        #[cfg(target_arch = "x86_64")]
        {
            if !std::arch::is_x86_feature_detected!("avx2") {
                return;
            }
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
            for n in [1usize, 3, 4, 5, 17, 2048] {
                let (fx, fy) = (field(&mut rng, n), field(&mut rng, n));
                let (vx0, vy0) = (field(&mut rng, n), field(&mut rng, n));
                let (sx0, sy0): (Vec<f64>, Vec<f64>) = (0..n)
                    .map(|_| (rng.random::<f64>() * 40.0, rng.random::<f64>() * 40.0))
                    .unzip();
                for (back, vscale) in [(0.0, 1.0), (-0.05, 0.0)] {
                    let c = Coefficients {
                        keep: 0.93,
                        vscale,
                        dt: 0.1,
                        mix: 0.07 * 3.1,
                        back,
                        strain: 0.013,
                    };
                    let (mut vx1, mut vy1, mut sx1, mut sy1) =
                        (vx0.clone(), vy0.clone(), sx0.clone(), sy0.clone());
                    let (mut vx2, mut vy2, mut sx2, mut sy2) =
                        (vx0.clone(), vy0.clone(), sx0.clone(), sy0.clone());
                    let (mut vx3, mut vy3, mut sx3, mut sy3) =
                        (vx0.clone(), vy0.clone(), sx0.clone(), sy0.clone());
                    let arrays = |vx, vy, sx, sy| Arrays {
                        vx,
                        vy,
                        fx: &fx,
                        fy: &fy,
                        sx,
                        sy,
                    };
                    update_body(&c, arrays(&mut vx1, &mut vy1, &mut sx1, &mut sy1));
                    // SAFETY: AVX2 checked above.
                    unsafe { update_avx2(&c, arrays(&mut vx2, &mut vy2, &mut sx2, &mut sy2)) };
                    let vv3 = reference_update(&c, arrays(&mut vx3, &mut vy3, &mut sx3, &mut sy3));
                    for (a, b, r) in [
                        (&vx1, &vx2, &vx3),
                        (&vy1, &vy2, &vy3),
                        (&sx1, &sx2, &sx3),
                        (&sy1, &sy2, &sy3),
                    ] {
                        assert_eq!(bits(a), bits(b), "n {n}");
                        assert_eq!(bits(a), bits(r), "n {n}");
                    }
                    // Σv² of the next force pass is the fused loop's, bit for bit.
                    let vv1 = force_sums_body(&fx, &fy, &vx1, &vy1)[3];
                    // SAFETY: AVX2 checked above.
                    let vv2 = unsafe { force_sums_avx2(&fx, &fy, &vx2, &vy2) }[3];
                    assert_eq!(vv1.to_bits(), vv3.to_bits(), "Σv², n {n}");
                    assert_eq!(vv2.to_bits(), vv3.to_bits(), "Σv², n {n}");
                    assert!(vv1 > 0.0 && vv1.is_finite());
                }
                let s1 = force_sums_body(&fx, &fy, &vx0, &vy0);
                // SAFETY: AVX2 checked above.
                let s2 = unsafe { force_sums_avx2(&fx, &fy, &vx0, &vy0) };
                assert_eq!(bits(&s1), bits(&s2), "force sums, n {n}");
                // The maximum is a maximum: no element above it, one equal to it.
                let f2: Vec<f64> = (0..n).map(|i| fx[i] * fx[i] + fy[i] * fy[i]).collect();
                assert!(f2.iter().all(|&v| v <= s1[0]) && f2.contains(&s1[0]));
                let mut nan = fx.clone();
                nan[n / 2] = f64::NAN;
                // SAFETY: AVX2 checked above.
                let s3 = unsafe { force_sums_avx2(&nan, &fy, &vx0, &vy0) };
                assert!(s3[0].is_nan() && force_sums_body(&nan, &fy, &vx0, &vy0)[0].is_nan());
                // The projection v ← v − ⟨v|c⟩c of the AQRD constraint (`minimize`).
                let (cx, cy) = (field(&mut rng, n), field(&mut rng, n));
                let (mut ax, mut ay, mut bx, mut by) =
                    (vx0.clone(), vy0.clone(), vx0.clone(), vy0.clone());
                let a1 = crate::minimize::remove_along(&mut ax, &mut ay, &cx, &cy);
                // SAFETY: AVX2 checked above.
                let a2 = unsafe { crate::minimize::remove_along_avx2(&mut bx, &mut by, &cx, &cy) };
                assert_eq!(a1.to_bits(), a2.to_bits(), "⟨v|c⟩, n {n}");
                assert_eq!((bits(&ax), bits(&ay)), (bits(&bx), bits(&by)), "v⊥, n {n}");
            }
        }
    }
}
