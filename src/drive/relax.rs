//! The relaxation of a quasistatic step by either step definition (docs/physics.md §12), and
//! everything a task keeps between steps for it: FIRE's buffers, the factor of the last accepted
//! state, the secant predictor, the options and the counts ([`Relaxer`]). The driver
//! (`drive::step`) owns the packing, the mode, the position and the affine state, and hands
//! them to the relaxer for one step ([`StepState`]).
//!
//! * `fire`: plain FIRE 2.0 from the affinely driven state x_a to ftol.
//! * `branch`: the minimum continued from x(k−1), a verified minimum whose LDLᵀ factor is kept.
//!   The corrector (`minimize::corrector`: preconditioned nonlinear CG with that factor, its
//!   first iterate the tangent predictor, or the last step's non-affine change where the step
//!   repeats it) converges from x_a to a state that is accepted if it is a minimum (the inertia
//!   of its own factor, which is kept for the next step), satisfies the energy balance and
//!   releases at most [`crate::minimize::corrector::RELAXATION_ENERGY_FACTOR`] times the
//!   relaxation energy of the first iterate, the linear response (an event releases far more).
//!   Where the corrector does not get there in one step, the branch is followed from x(k−1) in
//!   sub-steps of the increment (halved down to 2^−[`SUBSTEP_HALVINGS`], each sub-step corrected
//!   with the newest factor). Only where that fails too has the branch ended within the step:
//!   an event, relaxed from x_a by FIRE 2.0 and, once max|F| < the polish's threshold, Newton to
//!   ftol (`minimize::newton`), then checked like every state.
//!
//! No test decides "would FIRE have gone elsewhere": the two definitions differ only in what
//! a step is, and where they differ (FIRE from x_a can leave a basin that still exists, up to
//! one step before the branch ends) it is by that definition.

use super::step::{energy_violation, Method, Mode, StepFailure};
use crate::error::Termination;
use crate::minimize::corrector::{correct, CorrectorStop, Reach};
use crate::minimize::polished::Polish;
use crate::minimize::project_force;
use crate::minimize::stability::{stability_with, BranchFactor, FactorCache, Stability};
use crate::minimize::Residual;
use crate::minimize::{Fire, FireParams, FireStats};
use crate::model::{ForceField, Packing};
use std::sync::atomic::AtomicBool;

/// How often a step's increment may be halved when the branch is followed in sub-steps
/// (module doc): the end of a branch is located to 2^−4 of a step before the step is called an
/// event.
pub const SUBSTEP_HALVINGS: u32 = 4;

/// What a step is (docs/physics.md §12).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Definition {
    /// The minimum continued from the last verified minimum while it exists; events by FIRE
    /// from the affinely driven state and the Newton polish.
    Branch,
    /// Plain FIRE 2.0 from the affinely driven state at every step.
    Fire,
}

/// The Newton polish of an event's relaxation (`minimize::newton`): from max|F| < `below`
/// (0 = FIRE to ftol), inexact with the forcing η = `forcing` (0 = off), its CG preconditioned
/// by the last minimum's factor where `factor` (block-Jacobi otherwise).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolishOptions {
    /// max|F| below which the polish starts (E/d; 0: no polish).
    pub below: f64,
    /// The inexact-Newton forcing η (0: exact solves).
    pub forcing: f64,
    /// Precondition the polish's CG with the last minimum's factor.
    pub factor: bool,
}

/// The options of a relaxer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelaxOptions {
    /// What a step is: the quasistatic branch or plain FIRE (§12).
    pub definition: Definition,
    /// The invariants of every state (docs/physics.md §12); always on under `branch`.
    pub check_invariants: bool,
    /// The polish of events (`branch` only).
    pub polish: PolishOptions,
}

impl RelaxOptions {
    /// The max|F| below which an event's relaxation switches to the Newton polish (0: none, as
    /// under `fire`).
    pub fn polish_below(&self) -> f64 {
        match self.definition {
            Definition::Branch => self.polish.below,
            Definition::Fire => 0.0,
        }
    }

    /// Plain FIRE at every step, checked.
    pub fn plain_fire() -> RelaxOptions {
        RelaxOptions {
            definition: Definition::Fire,
            check_invariants: true,
            polish: PolishOptions {
                below: 0.0,
                forcing: 0.0,
                factor: false,
            },
        }
    }
}

/// Counts over the steps of a relaxer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepCounts {
    /// Steps accepted from the continued branch (`branch`).
    pub continued: u64,
    /// Of those, the steps whose branch was followed in sub-steps.
    pub substepped: u64,
    /// Steps where the branch ended: events, relaxed by FIRE from the affine state (`branch`).
    pub events: u64,
    /// Events whose result violated an invariant and were redone by plain FIRE.
    pub redone: u64,
}

/// The state of the driver one step works on: the packing (at x_a on entry), its force field,
/// the mode, the affine state x_a of the step and its end position.
pub struct StepState<'a> {
    /// The packing, at x_a on entry and at the accepted state on return.
    pub packing: &'a mut Packing,
    /// Its force field (the neighbor list it keeps).
    pub ff: &'a mut ForceField,
    /// How the packing is driven.
    pub mode: &'a Mode,
    /// The reduced positions of the affine state x_a.
    pub affine: &'a (Vec<f64>, Vec<f64>),
    /// The schedule position the step ends at (in steps of Δ).
    pub position: i64,
}

impl StepState<'_> {
    /// Puts the packing back at the affine state x_a (sub-steps move the strain too).
    fn restore_affine(&mut self) {
        self.packing.sx.copy_from_slice(&self.affine.0);
        self.packing.sy.copy_from_slice(&self.affine.1);
        if let Mode::Aqs { .. } = self.mode {
            self.packing.strain = self.mode.strain_of(self.position, self.packing);
        }
    }

    /// The (projected) forces at the current positions into `forces`, and their residual.
    fn residual_here(&mut self, forces: (&mut [f64], &mut [f64])) -> Residual {
        let (fx, fy) = forces;
        let ev = self.ff.compute(self.packing, fx, fy);
        let (fmax2, fc) = project_force(fx, fy, self.mode.constraint());
        Residual {
            fmax2,
            evaluation: ev,
            force_along_pattern: fc,
        }
    }
}

/// A candidate state of a step, before its checks, and how it was reached.
pub struct Candidate {
    /// The minimization's outcome at the candidate state.
    pub stats: FireStats,
    /// How the state was reached.
    pub method: Method,
}

/// Everything a task keeps between steps to relax them (module doc).
#[derive(Debug, Clone)]
pub struct Relaxer {
    fire: Fire,
    options: RelaxOptions,
    /// The factor of the last accepted state (`branch`, and the polish's).
    cache: FactorCache,
    counts: StepCounts,
    /// The reduced positions of the last accepted state (`branch`: where sub-steps start).
    previous: (Vec<f64>, Vec<f64>),
    /// The non-affine change of the reduced positions in the last step and its increment, kept
    /// only when that step was accepted by continuation (the secant predictor).
    last_elastic: Option<(Vec<f64>, Vec<f64>, i64)>,
    /// The corrector's force buffers.
    forces: (Vec<f64>, Vec<f64>),
}

impl Relaxer {
    /// A relaxer with FIRE's parameters `fire` and the options; `branch` runs checked whatever
    /// `options.check_invariants` says.
    pub fn new(fire: FireParams, mut options: RelaxOptions) -> Relaxer {
        options.check_invariants |= options.definition == Definition::Branch;
        Relaxer {
            fire: Fire::new(fire),
            options,
            cache: FactorCache::default(),
            counts: StepCounts::default(),
            previous: (Vec::new(), Vec::new()),
            last_elastic: None,
            forces: (Vec::new(), Vec::new()),
        }
    }

    /// The same relaxer with other options from the next step on (what it keeps stays).
    pub fn set_options(&mut self, options: RelaxOptions) {
        self.options = options;
        self.options.check_invariants |= options.definition == Definition::Branch;
    }

    /// The options it runs with.
    pub fn options(&self) -> &RelaxOptions {
        &self.options
    }

    /// FIRE's parameters.
    pub fn fire_params(&self) -> &FireParams {
        self.fire.params()
    }

    /// How the steps so far were accepted (continued, events, redone, sub-steps).
    pub fn counts(&self) -> &StepCounts {
        &self.counts
    }

    /// The factor of the last accepted state (`branch`), if it has one.
    pub fn factor(&self) -> Option<&BranchFactor> {
        self.cache.factor()
    }

    /// LDLᵀ factorizations made so far (the minimum checks, the polish's and the corrector's).
    pub fn factorizations(&self) -> u64 {
        self.cache.factorizations
    }

    /// FIRE from the packing's current positions, with the polish of an event under `branch`
    /// unless `plain`.
    fn minimize(
        &mut self,
        st: &mut StepState,
        stop: Option<&AtomicBool>,
        plain: bool,
    ) -> FireStats {
        let o = self.options;
        let constraint = st.mode.constraint();
        if plain || o.definition != Definition::Branch {
            return self.fire.minimize(st.packing, st.ff, constraint, stop);
        }
        let polish = Polish {
            below: o.polish.below,
            forcing: o.polish.forcing,
            cache: o.polish.factor.then_some(&mut self.cache),
        };
        polish.minimize(&mut self.fire, st.packing, st.ff, constraint, stop)
    }

    /// Relaxes the packing where it is (the initial state): FIRE (the polish of events under
    /// `branch`), then, where checks are on, the minimum check, which keeps its factor.
    pub fn relax(
        &mut self,
        st: &mut StepState,
        stop: Option<&AtomicBool>,
    ) -> Result<Candidate, StepFailure> {
        let stats = self.minimize(st, stop, false);
        if stats.termination != Termination::Converged {
            return Err(StepFailure::Minimization(stats));
        }
        let method = if stats.iterations == 0 {
            Method::None
        } else {
            Method::Fire
        };
        if self.options.check_invariants {
            if let Err(v) = self.certify(st) {
                return Err(StepFailure::Invariant(format!("the initial state {v}")));
            }
        }
        Ok(Candidate { stats, method })
    }

    /// Keeps the packing's reduced positions as the last accepted state before the driver moves
    /// it to the next step's affine state (`branch` only needs them).
    pub fn begin_step(&mut self, p: &Packing) {
        if self.options.definition == Definition::Branch {
            self.previous.0.clone_from(&p.sx);
            self.previous.1.clone_from(&p.sy);
        }
    }

    /// Relaxes one step from the affine state of `st` by the configured definition, checked;
    /// `from` is the position of the last accepted state. Returns the accepted state and U(x_a).
    pub fn step(
        &mut self,
        st: &mut StepState,
        from: i64,
        stop: Option<&AtomicBool>,
    ) -> Result<(Candidate, f64), StepFailure> {
        let delta = st.position - from;
        let out = match self.options.definition {
            Definition::Fire => self.fire_step(st, stop)?,
            Definition::Branch => self.branch_step(st, from, stop)?,
        };
        self.keep_elastic(st, &out.0, delta);
        Ok(out)
    }

    /// Checks that the current state is a minimum ([`stability_with`], counted) and, if it
    /// is, keeps its factor for the branch (see [`keep_factor`]); returns a description of the
    /// violation otherwise, leaving the kept factor as it was.
    fn certify(&mut self, st: &mut StepState) -> Result<(), String> {
        let s = self.stability_here(st);
        certificate(&s)?;
        keep_factor(&mut self.cache, s);
        Ok(())
    }

    /// The stability certificate of the current state, its factorizations counted.
    fn stability_here(&mut self, st: &mut StepState) -> Option<Stability> {
        let constraint = st.mode.constraint();
        let s = stability_with(st.packing, st.ff, constraint, &mut self.cache.orders);
        self.cache.factorizations += s.as_ref().map_or(1, |s| s.factorizations);
        s
    }

    /// `fire` (module doc): plain FIRE from x_a, checked where checks are on. Returns the state
    /// and U(x_a).
    fn fire_step(
        &mut self,
        st: &mut StepState,
        stop: Option<&AtomicBool>,
    ) -> Result<(Candidate, f64), StepFailure> {
        let affine_energy = st.ff.evaluate(st.packing).energy;
        let stats = self.minimize(st, stop, true);
        if stats.termination != Termination::Converged {
            return Err(StepFailure::Minimization(stats));
        }
        let method = if stats.iterations == 0 {
            Method::None
        } else {
            Method::Fire
        };
        let c = Candidate { stats, method };
        if self.options.check_invariants {
            if let Some(v) = self.violation(st, &c, affine_energy) {
                return Err(StepFailure::Invariant(format!(
                    "plain FIRE's relaxed state {v}"
                )));
            }
        }
        Ok((c, affine_energy))
    }

    /// `branch` (module doc): the continued minimum, in one step or in sub-steps, else an event.
    /// Returns the accepted state and U(x_a).
    fn branch_step(
        &mut self,
        st: &mut StepState,
        from: i64,
        stop: Option<&AtomicBool>,
    ) -> Result<(Candidate, f64), StepFailure> {
        let evaluations = st.ff.evaluations();
        let (mut accepted, affine_energy) = self.branch_relaxation(st, from, stop)?;
        // Every force evaluation of the step but the one at x_a: those of a corrector or of
        // sub-steps that did not reach the state count too.
        accepted.stats.iterations = st.ff.evaluations() - evaluations - 1;
        Ok((accepted, affine_energy))
    }

    /// The state of a `branch` step (iterations not set) and U(x_a): the continued minimum, in
    /// one step or in sub-steps, else the event's.
    fn branch_relaxation(
        &mut self,
        st: &mut StepState,
        from: i64,
        stop: Option<&AtomicBool>,
    ) -> Result<(Candidate, f64), StepFailure> {
        let delta = st.position - from;
        let (continued, affine_energy) = self.continue_branch(st, delta);
        if let Some(c) = continued {
            if energy_violation(affine_energy, c.stats.evaluation.energy).is_none() {
                let s = self.stability_here(st);
                if certificate(&s).is_ok() {
                    keep_factor(&mut self.cache, s);
                    self.counts.continued += 1;
                    return Ok((c, affine_energy));
                }
            }
        }
        if let Some(c) = self.follow_in_substeps(st, from, affine_energy) {
            self.counts.continued += 1;
            self.counts.substepped += 1;
            return Ok((c, affine_energy));
        }
        self.counts.events += 1;
        let stats = self.fire_from_affine(st, stop, false)?;
        let c = Candidate {
            stats,
            method: Method::Event,
        };
        let Some(first) = self.violation(st, &c, affine_energy) else {
            return Ok((c, affine_energy));
        };
        self.counts.redone += 1;
        let stats = self.fire_from_affine(st, stop, true)?;
        let c = Candidate {
            stats,
            method: Method::Redone,
        };
        match self.violation(st, &c, affine_energy) {
            None => Ok((c, affine_energy)),
            Some(second) => Err(StepFailure::Invariant(format!(
                "the event's relaxed state {first}; redone with plain FIRE, whose state {second}"
            ))),
        }
    }

    /// The invariant a relaxed state violates, if any: the energy balance, then the minimum
    /// check, which keeps the state's factor where it passes.
    fn violation(
        &mut self,
        st: &mut StepState,
        c: &Candidate,
        affine_energy: f64,
    ) -> Option<String> {
        if let Some(v) = energy_violation(affine_energy, c.stats.evaluation.energy) {
            return Some(v);
        }
        self.certify(st).err()
    }

    /// Keeps a step accepted by continuation's non-affine change and increment (the next step's
    /// secant predictor); forgets it after any other step.
    fn keep_elastic(&mut self, st: &StepState, accepted: &Candidate, delta: i64) {
        let n = st.packing.n();
        if accepted.method != Method::Continuation {
            self.last_elastic = None;
            return;
        }
        let (mut dx, mut dy) = self
            .last_elastic
            .take()
            .map(|(x, y, _)| (x, y))
            .unwrap_or_default();
        dx.resize(n, 0.0);
        dy.resize(n, 0.0);
        for i in 0..n {
            dx[i] = st.packing.sx[i] - st.affine.0[i];
            dy[i] = st.packing.sy[i] - st.affine.1[i];
        }
        self.last_elastic = Some((dx, dy, delta));
    }

    /// The corrector's force buffers, sized for the packing.
    fn take_forces(&mut self, n: usize) -> (Vec<f64>, Vec<f64>) {
        let (mut fx, mut fy) = std::mem::take(&mut self.forces);
        fx.resize(n, 0.0);
        fy.resize(n, 0.0);
        (fx, fy)
    }

    /// The branch continued from the affine state x_a in one step: the secant predictor (the
    /// last step's non-affine change, if that step was continued with the same increment), then
    /// the corrector with the kept factor. Returns the candidate, if the corrector converged
    /// (not yet checked), and U(x_a). On failure the packing is left for the caller to restore.
    fn continue_branch(&mut self, st: &mut StepState, delta: i64) -> (Option<Candidate>, f64) {
        let (mut fx, mut fy) = self.take_forces(st.packing.n());
        let start = st.residual_here((&mut fx, &mut fy));
        let affine_energy = start.evaluation.energy;
        let mut reach = Reach::new(self.fire.params().ftol, affine_energy);
        let evaluations = st.ff.evaluations();
        let start = self.secant_predictor(st, delta, (&mut fx, &mut fy), start, &mut reach);
        let out = self
            .correct(st, (&mut fx, &mut fy), start, &mut reach)
            .map(|stats| continued(stats, st.ff.evaluations() > evaluations));
        self.forces = (fx, fy);
        (out, affine_energy)
    }

    /// The secant predictor from x_a: adds the last step's non-affine change if that step was
    /// accepted by continuation with the same increment, and keeps it (its forces into `forces`,
    /// and the reach it sets) if it lowers max|F| at a finite energy; restores x_a otherwise.
    /// Returns the residual the corrector starts from.
    fn secant_predictor(
        &mut self,
        st: &mut StepState,
        delta: i64,
        forces: (&mut Vec<f64>, &mut Vec<f64>),
        start: Residual,
        reach: &mut Reach,
    ) -> Residual {
        let (fx, fy) = forces;
        let n = st.packing.n();
        let Some((dx, dy, last)) = self.last_elastic.take() else {
            return start;
        };
        let mut out = start;
        if last == delta {
            for i in 0..n {
                st.packing.sx[i] += dx[i];
                st.packing.sy[i] += dy[i];
            }
            let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
            let r = st.residual_here((&mut gx, &mut gy));
            if r.fmax2 < start.fmax2 && r.evaluation.energy.is_finite() {
                out = r;
                std::mem::swap(fx, &mut gx);
                std::mem::swap(fy, &mut gy);
                // The predictor is the last step's linear response: the reach is set by it.
                reach.set_from(r.evaluation.energy);
            } else {
                st.restore_affine();
            }
        }
        self.last_elastic = Some((dx, dy, last));
        out
    }

    /// The corrector of `minimize::corrector` with the kept factor from the state whose forces
    /// are in `forces` with residual `start`; a corrector that only ran out of iterations is run
    /// once more with a factor of the state it reached, if that is a minimum's (the kept factor
    /// is not replaced: the accepted state gets its own). Returns the converged state's
    /// statistics (iterations not yet set).
    fn correct(
        &mut self,
        st: &mut StepState,
        forces: (&mut [f64], &mut [f64]),
        start: Residual,
        reach: &mut Reach,
    ) -> Option<FireStats> {
        let (fx, fy) = forces;
        let mut residual = start;
        let mut refreshed: Option<BranchFactor> = None;
        loop {
            let constraint = st.mode.constraint();
            let bf = match &refreshed {
                Some(f) => f,
                None => self.cache.factor()?,
            };
            let ch = correct(
                st.packing,
                st.ff,
                constraint,
                bf,
                (&mut *fx, &mut *fy),
                residual,
                reach,
            );
            if ch.converged {
                return Some(converged(ch.residual));
            }
            if ch.stop != CorrectorStop::Budget || refreshed.is_some() {
                return None;
            }
            // Slow, not an event: a factor of the state reached (only if it is a minimum's,
            // i.e. positive definite on the relaxation space), and once more.
            refreshed = preconditioner(self.stability_here(st));
            refreshed.as_ref()?;
            residual = st.residual_here((&mut *fx, &mut *fy));
        }
    }

    /// The branch followed from the last accepted state x(k−1) to s(k) in sub-steps (module doc):
    /// each sub-step drives affinely by its share of the increment and corrects with the newest
    /// factor, the kept one of x(k−1) at first. A sub-step that fails with a factor older than
    /// its start is tried once more with a factor of its start (which must be a minimum's);
    /// one that fails with that is halved, down to 2^−[`SUBSTEP_HALVINGS`] of the step. The state
    /// at s(k) is checked like every state (energy balance against U(x_a), minimum) and its
    /// factor kept; the intermediate states are not accepted states, only the way there.
    /// Returns None where the branch ended within the step (the packing is left for the caller
    /// to restore).
    fn follow_in_substeps(
        &mut self,
        st: &mut StepState,
        from: i64,
        affine_energy: f64,
    ) -> Option<Candidate> {
        self.cache.factor()?;
        let delta = st.position - from;
        let units = 1i64 << SUBSTEP_HALVINGS;
        let (mut at, mut h) = (0i64, units / 2);
        let mut base = self.previous.clone();
        // A factor of `base` (None: the kept one, which is x(k−1)'s) and whether the factor in
        // use is of `base` itself.
        let mut local: Option<BranchFactor> = None;
        let mut fresh = true;
        let (mut fx, mut fy) = self.take_forces(st.packing.n());
        let mut out = None;
        while at < units {
            h = h.min(units - at);
            drive_fraction(st, &base, from, delta, (at, at + h, units));
            let start = st.residual_here((&mut fx, &mut fy));
            let mut reach = Reach::new(self.fire.params().ftol, start.evaluation.energy);
            let constraint = st.mode.constraint();
            let Some(bf) = local.as_ref().or(self.cache.factor()) else {
                break;
            };
            let ch = correct(
                st.packing,
                st.ff,
                constraint,
                bf,
                (&mut fx, &mut fy),
                start,
                &mut reach,
            );
            if ch.converged && at + h < units {
                at += h;
                base = (st.packing.sx.clone(), st.packing.sy.clone());
                fresh = false;
                continue;
            }
            if ch.converged {
                let stats = converged(ch.residual);
                let s = self.stability_here(st);
                if certificate(&s).is_ok()
                    && energy_violation(affine_energy, stats.evaluation.energy).is_none()
                {
                    keep_factor(&mut self.cache, s);
                    out = Some(continued(stats, true));
                    break;
                }
            }
            if !fresh {
                // A factor of this sub-step's start, and the same sub-step once more.
                drive_fraction(st, &base, from, delta, (at, at, units));
                local = preconditioner(self.stability_here(st));
                if local.is_none() {
                    break;
                }
                fresh = true;
            } else if h == 1 {
                break;
            } else {
                h /= 2;
            }
        }
        self.forces = (fx, fy);
        out
    }

    /// FIRE from the affine state x_a, with the Newton polish of events unless `plain` (the
    /// relaxation of an event, and its redo).
    fn fire_from_affine(
        &mut self,
        st: &mut StepState,
        stop: Option<&AtomicBool>,
        plain: bool,
    ) -> Result<FireStats, StepFailure> {
        st.restore_affine();
        let stats = self.minimize(st, stop, plain);
        if stats.termination != Termination::Converged {
            return Err(StepFailure::Minimization(stats));
        }
        Ok(stats)
    }
}

/// Sets the packing to the affine image of `base` (reduced positions at the fraction `a/units`
/// of the step from position `from` by `delta`) at the fraction `b/units`. At b = units the
/// drive is exactly the step's (the strain of its end position for AQS).
fn drive_fraction(
    st: &mut StepState,
    base: &(Vec<f64>, Vec<f64>),
    from: i64,
    delta: i64,
    (a, b, units): (i64, i64, i64),
) {
    st.packing.sx.copy_from_slice(&base.0);
    st.packing.sy.copy_from_slice(&base.1);
    match st.mode {
        Mode::Aqs {
            strain_step,
            strain_offset,
        } => {
            st.packing.strain = if b == units {
                st.mode.strain_of(from + delta, st.packing)
            } else {
                let s = from as f64 + (b as f64 / units as f64) * delta as f64;
                strain_offset + s * strain_step
            };
        }
        Mode::Aqrd { pattern, step } => {
            let d = ((b - a) as f64 / units as f64) * delta as f64 * step;
            for i in 0..st.packing.n() {
                st.packing.sx[i] += d * pattern.cx[i];
                st.packing.sy[i] += d * pattern.cy[i];
            }
        }
    }
}

/// The statistics of a converged corrector's state (its iterations are set by the step).
fn converged(residual: Residual) -> FireStats {
    FireStats {
        termination: Termination::Converged,
        iterations: 0,
        max_force: residual.fmax2.sqrt(),
        evaluation: residual.evaluation,
        force_along_pattern: residual.force_along_pattern,
        hessian_products: 0,
    }
}

/// The candidate of a continued step; `moved`: the corrector evaluated anything beyond x_a
/// (otherwise x_a was already converged).
fn continued(stats: FireStats, moved: bool) -> Candidate {
    Candidate {
        stats,
        method: if moved {
            Method::Continuation
        } else {
            Method::None
        },
    }
}

/// The factor of a certified minimum that the corrector can use (see
/// [`BranchFactor::can_precondition`]).
fn preconditioner(st: Option<Stability>) -> Option<BranchFactor> {
    st.filter(|s| s.minimum)
        .and_then(|s| s.factor)
        .filter(BranchFactor::can_precondition)
}

/// What a stability certificate says against a state: nothing if it is a minimum.
fn certificate(st: &Option<Stability>) -> Result<(), String> {
    match st {
        None => Err("has a numerically singular Hessian (stability undetermined)".into()),
        Some(s) if !s.minimum => Err(format!(
            "is a saddle, not a minimum: {} negative Hessian mode(s) on the relaxation space",
            s.negative_modes
        )),
        Some(_) => Ok(()),
    }
}

/// Keeps the factor of a minimum's certificate for the branch, if the cache takes it (positive
/// definite on its own space and its f32 solves consistent with its factorization,
/// [`BranchFactor::solves_are_consistent`]: with a load-bearing rattler held fixed it need not
/// be); otherwise empties the cache, so that no factor of an earlier state stands in for this
/// one's (the next step is then an event).
fn keep_factor(cache: &mut FactorCache, st: Option<Stability>) {
    if !st.and_then(|s| s.factor).is_some_and(|f| cache.offer(f)) {
        cache.factor = None;
    }
}
