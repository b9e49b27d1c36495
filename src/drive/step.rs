//! One quasistatic step of either protocol, checked (docs/physics.md §12).
//!
//! * AQS (§6): γ ← nΔγ at fixed reduced positions (the affine displacement x ← x + Δγ y), then
//!   relaxation at fixed γ. Recorded: γ and σ = (1/L²) Σ V' d_x d_y / r.
//! * AQRD (§7): ũ ← nΔũ, rᵢ ← rᵢ + (Δũ) cᵢ, then relaxation with forces projected ⊥ c.
//!   Recorded: γ̃ = ũ / (L √(N/3)) and σ̃ = −⟨F|c⟩ √(N/3) / L with F the full residual force.
//!
//! **How a step is relaxed.** From the affinely driven state x_a:
//! 1. with `[minimizer] continuation`, the chord iteration of `minimize::branch` with the factor
//!    of the last verified minimum: the tangent of the current branch, then corrections. It is
//!    accepted only if it contracts at every iteration (an elastic step on the branch).
//! 2. Otherwise (a plastic event, or continuation off) FIRE 2.0 from x_a, with the Newton
//!    polish of `[minimizer] polish_below` where that is on (off in the presets: it can end an
//!    avalanche early, docs/physics.md §12).
//!
//! **What every accepted step satisfies** (`[minimizer] check_invariants`, on by default):
//! * energy balance: U(k) − U(k−1) ≤ W(k) + τ. The drive moves the packing affinely at fixed
//!   internal coordinates, so the work it does is exactly W(k) = U(x_a) − U(k−1) =
//!   L² ∫ σ_a ds along the affine path (AQS: ∂U/∂γ = L²σ at fixed reduced positions; AQRD:
//!   ∂U/∂ũ = −⟨F|c⟩ and σ̃ dγ̃ = −⟨F|c⟩ dũ / L², the same form); relaxation at fixed s(k) only
//!   dissipates. Expanded in the recorded values, W = L²·½[σ(k−1) + σ(k)]Δs + ½L²[σ(k−1) −
//!   σ(k)]Δs + ½U_ss Δs² + O(Δs³): the trapezoid, its error at a drop (positive when the stress
//!   moves against the drive, bounded by ½L²|Δσ||Δs|) and the elastic curvature of the affine
//!   path (U_ss = L²μ_Born for AQS). W is stored per step (`/curves/work`). τ = 1e-12 (|U(k)| +
//!   |U(x_a)|) covers the rounding of the two energy sums; the energy a relaxation dissipates in
//!   an elastic step, ½L²(μ_Born − μ)Δs² ≈ 5e-7 at N = 2048, is 10⁵ times larger, and a step
//!   that climbs back over an avalanche gains ~1e-3 beyond W.
//! * the state is a minimum (on the constraint surface for AQRD), by the inertia of the LDLᵀ
//!   factor of its Hessian (`minimize::branch`), after every FIRE/Newton relaxation and
//!   whenever the continuation's factor is renewed. A continuation step between two renewals
//!   is a descent iteration with a positive definite preconditioner, for which a saddle is a
//!   repelling fixed point (`minimize::branch`).
//!
//! A step that violates either is redone from x_a by plain FIRE (no polish, no continuation) and
//! counted (`steps_redone`); if plain FIRE violates too, the task fails naming the step.
//!
//! **The end of a branch** (docs/physics.md §12). A step's minimum is the one whose basin
//! contains x_a. Near the end of a branch its minimum still exists, but the barrier out of it
//! can be below the energy U(x_a) − U that the affine step puts in: at a saddle-node it
//! vanishes as (γ_c − γ)^{3/2}, and a branch can also end along a mode that is not the softest,
//! or at a contact change. The gradient flow and plain FIRE from x_a then leave the basin; the
//! continuation, whose first step is the tangent, lands on the branch's minimum. So the driver
//! tracks the lowest modes of the accepted states (`drive::modes`: block preconditioned inverse
//! iteration with the kept factor, one step per driving step) and probes the energy along each
//! at the distance where its harmonic energy equals U(x_a) − U. A continued step with a mode
//! below [`crate::drive::modes::PROBE_RATIO`] of that is cross-checked by plain FIRE from x_a.
//! So is one whose minimum is not a minimum without its weak contacts, those whose overlap is
//! below twice what the step changed it by (`drive::weak`, counted in `weak_contact_checks`):
//! its basin is then only as wide as those overlaps. FIRE's result is taken if it is another
//! minimum (counted in `branch_diverted`); otherwise the continued state stands.

use super::field::Pattern;
use super::modes::SoftModes;
use super::weak::weak_contact_test;
use crate::config::Config;
use crate::error::{SimError, Termination};
use crate::minimize::branch::{
    chord, displacement2_where, project_force, stability, state_hessian, Chord, ChordStop, Reach,
    CHORD_REFRESH_ITERATIONS, DISPLACEMENT_FACTOR,
};
use crate::minimize::newton::FactorCache;
use crate::minimize::{Fire, FireStats, Residual};
use crate::model::{Contact, ForceField, Packing};
use std::sync::atomic::AtomicBool;

/// Relative rounding allowance of the energy balance (module doc).
pub const ENERGY_ROUNDING: f64 = 1e-12;

/// What drives the packing.
#[derive(Debug, Clone)]
pub enum Mode {
    /// Global shear with strain step Δγ about the initial strain (0 for a seeded task; a given
    /// initial state may start sheared): position n is γ = offset + nΔγ.
    Aqs {
        strain_step: f64,
        strain_offset: f64,
    },
    /// Random displacement along the pattern with absolute step Δũ (= displacement_step · L).
    Aqrd { pattern: Pattern, step: f64 },
}

/// How a step's accepted state was reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Already converged (no relaxation needed).
    None,
    /// Branch continuation (chord iteration with the factor of the last minimum).
    Continuation,
    /// FIRE 2.0, with the Newton polish where configured.
    Fire,
    /// Plain FIRE 2.0 after the first result violated an invariant.
    Redone,
}

/// The record of one step (or of the initial state).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// γ (AQS) or γ̃ (AQRD).
    pub strain: f64,
    /// σ (AQS) or σ̃ (AQRD).
    pub stress: f64,
    pub energy: f64,
    /// Work done by the drive in this step, W = U(affine state) − U(previous) (0 for the
    /// initial state; module doc).
    pub work: f64,
    /// Force evaluations of the step (FIRE iterations, polish and chord evaluations).
    pub iterations: u64,
    /// Hessian-vector products of the Newton polish (0 without).
    pub hessian_products: u64,
    /// Residual max|F| (projected for AQRD).
    pub max_force: f64,
    pub contacts: usize,
    pub method: Method,
}

/// Why a step (or the initial relaxation) produced no state.
#[derive(Debug, Clone, PartialEq)]
pub enum StepFailure {
    /// A minimization did not converge.
    Minimization(FireStats),
    /// Plain FIRE's result violates an invariant too (the message says which).
    Invariant(String),
}

/// The minimizer options of a driver (from `[minimizer]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverOptions {
    pub continuation: bool,
    pub check_invariants: bool,
    /// The tests of "The end of a branch" on continued steps (module doc); on by default and
    /// not a config key: off only to show, in a test or a diagnostic, where the continuation
    /// alone would land.
    pub guard_branch_end: bool,
}

impl Default for DriverOptions {
    /// Plain FIRE, checked.
    fn default() -> Self {
        DriverOptions {
            continuation: false,
            check_invariants: true,
            guard_branch_end: true,
        }
    }
}

/// Counts over the steps of a driver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepCounts {
    /// Steps whose first result violated an invariant and were redone by plain FIRE.
    pub redone: u64,
    /// Steps accepted from the branch continuation.
    pub continued: u64,
    /// Continued steps cross-checked by FIRE from the affine state because they failed the
    /// weak-contact test or a tracked mode failed the budget probe (module doc, "The end of a
    /// branch").
    pub branch_checks: u64,
    /// Of those, the steps that failed the weak-contact test (`drive::weak`).
    pub weak_contact_checks: u64,
    /// Of those, the steps where FIRE reached another minimum, whose result was taken.
    pub branch_diverted: u64,
}

/// A packing being driven.
#[derive(Debug, Clone)]
pub struct Driver {
    pub packing: Packing,
    pub ff: ForceField,
    pub fire: Fire,
    pub mode: Mode,
    pub options: DriverOptions,
    pub counts: StepCounts,
    position: i64,
    /// Energy of the current accepted state (None before the first relaxation).
    energy: Option<f64>,
    affine: (Vec<f64>, Vec<f64>),
    /// The non-affine change of the reduced positions in the last step and its increment, kept
    /// only when that step was accepted by continuation (elastic: the secant predictor).
    last_elastic: Option<(Vec<f64>, Vec<f64>, i64)>,
    /// The tracked lowest modes of the accepted states and their curvatures at the last
    /// accepted state (module doc, "The end of a branch"; `drive::modes`).
    soft: Option<SoftModes>,
}

/// Two states are the same minimum if no particle is farther apart than this (real units;
/// distinct minima of a step differ by the non-affine displacement of an event, ≳ 1e-3).
pub const SAME_MINIMUM: f64 = 1e-6;

/// A candidate state of a step, before its checks.
struct Candidate {
    stats: FireStats,
    method: Method,
    /// Whether the factor cache holds a factor of this very state (renewed in the checks).
    needs_factor: bool,
}

impl Driver {
    /// `packing` must be at position 0 (γ = 0 for AQRD). Plain FIRE, checked; see
    /// [`Driver::from_config`] for the configured minimizer.
    pub fn new(packing: Packing, ff: ForceField, fire: Fire, mode: Mode) -> Driver {
        Driver {
            packing,
            ff,
            fire,
            mode,
            options: DriverOptions::default(),
            counts: StepCounts::default(),
            position: 0,
            energy: None,
            affine: (Vec::new(), Vec::new()),
            last_elastic: None,
            soft: None,
        }
    }

    /// The driver of a task of correlation length `xi` (None: AQS): [`Driver::from_config`],
    /// continuing elastic steps only where [`Config::continues`] says so (plain FIRE outside
    /// the range where the continuation was checked).
    pub fn for_task(config: &Config, packing: Packing, mode: Mode, xi: Option<f64>) -> Driver {
        let mut d = Driver::from_config(config, packing, mode);
        d.options.continuation = config.continues(xi);
        d
    }

    /// The driver a config describes: its potential, neighbor skin, minimizer and options, with
    /// `[minimizer] continuation` as written whatever the task (diagnostics; a task's driver is
    /// [`Driver::for_task`]).
    pub fn from_config(config: &Config, packing: Packing, mode: Mode) -> Driver {
        let mut d = Driver::new(
            packing,
            config.force_field(),
            Fire::from_config(&config.minimizer),
            mode,
        );
        d.options = DriverOptions {
            continuation: config.minimizer.continuation,
            check_invariants: config.minimizer.check_invariants,
            guard_branch_end: true,
        };
        d
    }

    /// √(N/3), the factor between ũ/L and γ̃.
    fn root_n3(&self) -> f64 {
        (self.packing.n() as f64 / 3.0).sqrt()
    }

    /// Strain coordinate (γ or γ̃) of a position.
    pub fn strain_of(&self, position: i64) -> f64 {
        match &self.mode {
            Mode::Aqs {
                strain_step,
                strain_offset,
            } => strain_offset + position as f64 * strain_step,
            Mode::Aqrd { step, .. } => {
                position as f64 * step / (self.packing.box_l * self.root_n3())
            }
        }
    }

    fn record(&self, stats: &FireStats, work: f64, method: Method) -> StepRecord {
        let l = self.packing.box_l;
        let stress = match &self.mode {
            Mode::Aqs { .. } => stats.evaluation.shear_stress(l),
            Mode::Aqrd { .. } => -stats.force_along_pattern * self.root_n3() / l,
        };
        StepRecord {
            strain: self.strain_of(self.position),
            stress,
            energy: stats.evaluation.energy,
            work,
            iterations: stats.iterations,
            hessian_products: stats.hessian_products,
            max_force: stats.max_force,
            contacts: stats.evaluation.contacts,
            method,
        }
    }

    /// Relaxes at the current position (a no-op beyond one evaluation if already converged),
    /// checks that the state is a minimum (if checks are on) and records it; used for the
    /// initial state. A converged start that is not a minimum (a saddle: FIRE cannot leave a
    /// zero-force point) is an invariant failure.
    pub fn relax(&mut self, stop: Option<&AtomicBool>) -> Result<StepRecord, StepFailure> {
        let stats = self.minimize(stop);
        if stats.termination != Termination::Converged {
            return Err(StepFailure::Minimization(stats));
        }
        let method = if stats.iterations == 0 {
            Method::None
        } else {
            Method::Fire
        };
        if self.options.check_invariants || self.options.continuation {
            if let Some(v) = self.renew_factor() {
                if self.options.check_invariants {
                    return Err(StepFailure::Invariant(format!("the initial state {v}")));
                }
            }
        }
        self.energy = Some(stats.evaluation.energy);
        Ok(self.record(&stats, 0.0, method))
    }

    fn minimize(&mut self, stop: Option<&AtomicBool>) -> FireStats {
        let constraint = constraint_of(&self.mode);
        self.fire
            .minimize(&mut self.packing, &mut self.ff, constraint, stop)
    }

    /// Factors the Hessian of the current state and keeps the factor if the state is a minimum;
    /// returns a description of the violation otherwise.
    fn renew_factor(&mut self) -> Option<String> {
        let constraint = constraint_of(&self.mode);
        renew(
            &self.packing,
            &mut self.ff,
            &mut self.fire.factor_cache,
            constraint,
        )
    }

    /// Moves to `position` (one step from the current one, or any jump) and relaxes, checked.
    pub fn step_to(
        &mut self,
        position: i64,
        stop: Option<&AtomicBool>,
    ) -> Result<StepRecord, StepFailure> {
        let previous_energy = match self.energy {
            Some(u) => u,
            None => self.relax(stop)?.energy,
        };
        let delta = position - self.position;
        self.drive_affinely(position, delta);
        let (candidate, affine_energy) = self.relax_candidate(delta, stop)?;
        let (candidate, tracked) = self.guard_branch_end(candidate, affine_energy, stop)?;
        let work = affine_energy - previous_energy;
        let accepted = self.accept(candidate, affine_energy, stop)?;
        if self.options.continuation && !(tracked && accepted.method == Method::Continuation) {
            // The tracked modes must be the accepted state's.
            self.track_modes();
        }
        self.keep_elastic(&accepted, delta);
        self.energy = Some(accepted.stats.evaluation.energy);
        Ok(self.record(&accepted.stats, work, accepted.method))
    }

    /// Drives the packing affinely to `position`, `delta` steps from the current one (AQS: the
    /// strain; AQRD: rᵢ ← rᵢ + (Δũ) cᵢ), and keeps the affine state x_a.
    fn drive_affinely(&mut self, position: i64, delta: i64) {
        let n = self.packing.n();
        match &self.mode {
            Mode::Aqs { .. } => {
                self.packing.strain = self.strain_of(position);
            }
            Mode::Aqrd { pattern, step } => {
                let d = delta as f64 * step;
                for i in 0..n {
                    self.packing.sx[i] += d * pattern.cx[i];
                    self.packing.sy[i] += d * pattern.cy[i];
                }
            }
        }
        self.position = position;
        self.affine.0.clone_from(&self.packing.sx);
        self.affine.1.clone_from(&self.packing.sy);
    }

    /// The candidate of the step from the affine state, and U(x_a): the branch continuation
    /// where it is on and converges, FIRE from x_a otherwise (module doc).
    fn relax_candidate(
        &mut self,
        delta: i64,
        stop: Option<&AtomicBool>,
    ) -> Result<(Candidate, f64), StepFailure> {
        let mut candidate = None;
        let mut affine_energy = f64::NAN;
        if self.options.continuation {
            let c = self.continue_branch(delta);
            affine_energy = c.1;
            candidate = c.0;
        }
        let candidate = match candidate {
            Some(c) => c,
            None => {
                self.restore_affine();
                if affine_energy.is_nan() {
                    affine_energy = self.ff.evaluate(&self.packing).energy;
                }
                let stats = self.minimize(stop);
                if stats.termination != Termination::Converged {
                    return Err(StepFailure::Minimization(stats));
                }
                Candidate {
                    stats,
                    method: if stats.iterations == 0 {
                        Method::None
                    } else {
                        Method::Fire
                    },
                    needs_factor: true,
                }
            }
        };
        Ok((candidate, affine_energy))
    }

    /// The accepted state of the step: the candidate if it satisfies the invariants (when
    /// checked), else the step redone by plain FIRE; unchecked, the factor the continuation
    /// needs is renewed.
    fn accept(
        &mut self,
        candidate: Candidate,
        affine_energy: f64,
        stop: Option<&AtomicBool>,
    ) -> Result<Candidate, StepFailure> {
        let accepted = if self.options.check_invariants {
            match self.violation(&candidate, affine_energy) {
                None => candidate,
                Some(first) => self.redo(stop, affine_energy, &first)?,
            }
        } else {
            if self.options.continuation && candidate.needs_factor {
                self.renew_factor();
            }
            candidate
        };
        Ok(accepted)
    }

    /// Counts a step accepted by continuation and keeps its non-affine change and increment
    /// (the next step's secant predictor); forgets it after any other step.
    fn keep_elastic(&mut self, accepted: &Candidate, delta: i64) {
        let n = self.packing.n();
        if accepted.method == Method::Continuation {
            self.counts.continued += 1;
            let (mut dx, mut dy) = self
                .last_elastic
                .take()
                .map(|(x, y, _)| (x, y))
                .unwrap_or_default();
            dx.resize(n, 0.0);
            dy.resize(n, 0.0);
            for i in 0..n {
                dx[i] = self.packing.sx[i] - self.affine.0[i];
                dy[i] = self.packing.sy[i] - self.affine.1[i];
            }
            self.last_elastic = Some((dx, dy, delta));
        } else {
            self.last_elastic = None;
        }
    }

    fn restore_affine(&mut self) {
        self.packing.sx.copy_from_slice(&self.affine.0);
        self.packing.sy.copy_from_slice(&self.affine.1);
    }

    /// The branch continuation from the affine state x_a: the secant predictor (the last step's
    /// non-affine change, if that step was accepted by continuation and drove the same way), then
    /// the corrector of `minimize::branch` with the kept factor; a corrector that only ran out
    /// of iterations (slow, not an event) is finished with a factor of the state it reached.
    /// Returns the candidate, if the corrector converged, and U(x_a). On failure the packing is
    /// left for the caller to restore.
    fn continue_branch(&mut self, delta: i64) -> (Option<Candidate>, f64) {
        let n = self.packing.n();
        let (mut fx, mut fy) = (
            std::mem::take(&mut self.fire.fx),
            std::mem::take(&mut self.fire.fy),
        );
        fx.resize(n, 0.0);
        fy.resize(n, 0.0);
        let constraint = constraint_of(&self.mode);
        let ev = self.ff.compute(&self.packing, &mut fx, &mut fy);
        let affine_energy = ev.energy;
        let (fmax2, fc) = project_force(&mut fx, &mut fy, constraint);
        let mut start = Residual {
            fmax2,
            evaluation: ev,
            force_along_pattern: fc,
        };
        let mut evaluations = 1u64;
        let mut reach = Reach {
            ftol: self.fire.params.ftol,
            origin: self.affine.clone(),
            allowed: None,
        };
        evaluations += self.secant_predictor(delta, (&mut fx, &mut fy), &mut start, &mut reach);
        let out = self.correct((&mut fx, &mut fy), start, &mut reach, evaluations);
        self.fire.fx = fx;
        self.fire.fy = fy;
        (out, affine_energy)
    }

    /// The secant predictor from x_a: adds the last step's non-affine change if that step was
    /// accepted by continuation with the same increment, and keeps it (its forces into `forces`
    /// and `start`, and the reach it sets) if it lowers max|F| at a finite energy; restores x_a
    /// otherwise. Returns the force evaluations made.
    fn secant_predictor(
        &mut self,
        delta: i64,
        forces: (&mut Vec<f64>, &mut Vec<f64>),
        start: &mut Residual,
        reach: &mut Reach,
    ) -> u64 {
        let (fx, fy) = forces;
        let n = self.packing.n();
        let constraint = constraint_of(&self.mode);
        let mut evaluations = 0u64;
        if let Some((dx, dy, last)) = &self.last_elastic {
            if *last == delta {
                for i in 0..n {
                    self.packing.sx[i] += dx[i];
                    self.packing.sy[i] += dy[i];
                }
                let (mut gx, mut gy) = (vec![0.0; n], vec![0.0; n]);
                let e = self.ff.compute(&self.packing, &mut gx, &mut gy);
                evaluations += 1;
                let (m2, c) = project_force(&mut gx, &mut gy, constraint);
                if m2 < start.fmax2 && e.energy.is_finite() {
                    *start = Residual {
                        fmax2: m2,
                        evaluation: e,
                        force_along_pattern: c,
                    };
                    std::mem::swap(fx, &mut gx);
                    std::mem::swap(fy, &mut gy);
                    // The predictor is the last step's linear response: the reach is set by it.
                    let g = self.packing.strain;
                    let pred = crate::model::sums::sticky_max((0..n).map(|i| {
                        let (ddx, ddy) = (dx[i] + g * dy[i], dy[i]);
                        ddx * ddx + ddy * ddy
                    }));
                    reach.allowed = Some(DISPLACEMENT_FACTOR * pred.sqrt());
                } else {
                    self.packing.sx.copy_from_slice(&self.affine.0);
                    self.packing.sy.copy_from_slice(&self.affine.1);
                }
                drop((gx, gy));
            }
        }
        evaluations
    }

    /// The corrector of `minimize::branch` with the kept factor, from the state whose forces are
    /// in `forces` with residual `start` (`evaluations` made so far); a corrector that only ran
    /// out of iterations is run once more with a factor of the state it reached, if that is a
    /// minimum's. Returns the candidate if it converged.
    fn correct(
        &mut self,
        forces: (&mut [f64], &mut [f64]),
        start: Residual,
        reach: &mut Reach,
        mut evaluations: u64,
    ) -> Option<Candidate> {
        let (fx, fy) = forces;
        let constraint = constraint_of(&self.mode);
        let (mut fmax2, mut ev, mut fc) =
            (start.fmax2, start.evaluation, start.force_along_pattern);
        let mut refreshed = false;
        while let Some(bf) = self.fire.factor_cache.factor() {
            let ch = chord(
                &mut self.packing,
                &mut self.ff,
                constraint,
                bf,
                (&mut *fx, &mut *fy),
                Residual {
                    fmax2,
                    evaluation: ev,
                    force_along_pattern: fc,
                },
                reach,
            );
            evaluations += ch.evaluations;
            if ch.converged {
                let stale = !refreshed && ch.iterations > CHORD_REFRESH_ITERATIONS;
                if stale {
                    self.fire.factor_cache.mark_stale();
                }
                return Some(continued(&ch, evaluations, stale));
            }
            if ch.stop != ChordStop::Budget || refreshed {
                break;
            }
            // Slow, not an event: a factor of the state reached (kept only if it is a
            // minimum's, i.e. positive definite on the relaxation space), and once more.
            refreshed = true;
            if renew(
                &self.packing,
                &mut self.ff,
                &mut self.fire.factor_cache,
                constraint,
            )
            .is_some()
            {
                break;
            }
            ev = self.ff.compute(&self.packing, fx, fy);
            evaluations += 1;
            (fmax2, fc) = project_force(fx, fy, constraint);
        }
        None
    }

    /// The invariant a candidate violates, if any (module doc); renews the factor (the
    /// stability check) where the candidate needs one.
    fn violation(&mut self, c: &Candidate, affine_energy: f64) -> Option<String> {
        if let Some(v) = energy_violation(affine_energy, c.stats.evaluation.energy) {
            return Some(v);
        }
        if c.needs_factor || self.fire.factor_cache.is_stale() {
            return self
                .renew_factor()
                .map(|v| format!("the relaxed state {v}"));
        }
        None
    }

    /// Redoes the current step from the affine state with plain FIRE, after `first` (the
    /// violation of the first result).
    fn redo(
        &mut self,
        stop: Option<&AtomicBool>,
        affine_energy: f64,
        first: &str,
    ) -> Result<Candidate, StepFailure> {
        self.counts.redone += 1;
        let stats = self.plain_fire_from_affine(stop)?;
        let c = Candidate {
            stats,
            method: Method::Redone,
            needs_factor: true,
        };
        match self.violation(&c, affine_energy) {
            None => Ok(c),
            Some(second) => Err(StepFailure::Invariant(format!(
                "{first}; redone with plain FIRE, which failed too: {second}"
            ))),
        }
    }

    /// The end of a branch (module doc): for a continued candidate, the tracked modes are
    /// updated at its state; the weak-contact test (`drive::weak`) and the probes with the energy
    /// U(x_a) − U the affine step put in (`drive::modes`) follow. If either fails, FIRE from the
    /// affine state decides: its result replaces the candidate if it is another minimum.
    /// Returns the candidate and whether the tracked modes are its state's.
    fn guard_branch_end(
        &mut self,
        mut candidate: Candidate,
        affine_energy: f64,
        stop: Option<&AtomicBool>,
    ) -> Result<(Candidate, bool), StepFailure> {
        if candidate.method != Method::Continuation || !self.options.guard_branch_end {
            return Ok((candidate, false));
        }
        let (Some((contacts, rattler)), Some(modes)) = (self.track_modes(), &self.soft) else {
            return Ok((candidate, false));
        };
        let weak = self.fire.factor_cache.factor().and_then(|bf| {
            weak_contact_test(
                self.ff.potential,
                &self.packing,
                &contacts,
                (&self.affine.0, &self.affine.1),
                constraint_of(&self.mode),
                modes,
                bf,
            )
        });
        let weak_fails = weak.is_some_and(|w| w.fails());
        candidate.stats.hessian_products += weak.map_or(0, |w| w.products);
        if weak.is_some_and(|w| w.exact_indefinite.is_some()) {
            // The exact check factored H′ (counted with the cache's factorizations).
            self.fire.factor_cache.factorizations += 1;
        }
        if weak_fails {
            self.counts.weak_contact_checks += 1;
        } else {
            let energy = candidate.stats.evaluation.energy;
            let (failed, evaluations) =
                modes.probe(&self.packing, &mut self.ff, energy, affine_energy - energy);
            candidate.stats.iterations += evaluations;
            if failed.is_none() {
                return Ok((candidate, true));
            }
        }
        self.counts.branch_checks += 1;
        let kept = (self.packing.sx.clone(), self.packing.sy.clone());
        // Plain FIRE, whose dynamics are the reference (a Newton polish would land on the
        // branch's minimum like the continuation).
        let stats = self.plain_fire_from_affine(stop)?;
        // Either way the step's cost includes both relaxations.
        let evaluations = candidate.stats.iterations + stats.iterations;
        if self.distance_to(&kept, &rattler) < SAME_MINIMUM {
            self.packing.sx.copy_from_slice(&kept.0);
            self.packing.sy.copy_from_slice(&kept.1);
            let mut kept = candidate;
            kept.stats.iterations = evaluations;
            return Ok((kept, true));
        }
        self.counts.branch_diverted += 1;
        let mut fire = Candidate {
            stats,
            method: Method::Fire,
            needs_factor: true,
        };
        fire.stats.iterations = evaluations;
        fire.stats.hessian_products += candidate.stats.hessian_products;
        Ok((fire, false))
    }

    /// max_i |Δrᵢ| (real units) over the non-rattlers between the packing and the reduced
    /// positions `other` (a rattler's position in its cage is not determined by the minimum).
    fn distance_to(&self, other: &(Vec<f64>, Vec<f64>), rattler: &[bool]) -> f64 {
        displacement2_where(&self.packing, other, |i| !rattler[i]).sqrt()
    }

    /// Updates the tracked modes at the current state (`drive::modes`) with the kept factor and
    /// returns the state's contacts and rattlers; None without a factor (or if not finite: the
    /// recorded modes stay).
    fn track_modes(&mut self) -> Option<(Vec<Contact>, Vec<bool>)> {
        let bf = self.fire.factor_cache.factor()?;
        let n = self.packing.n();
        let (h, contacts, rattler) =
            state_hessian(&self.packing, &mut self.ff, constraint_of(&self.mode));
        let modes = self.soft.get_or_insert_with(|| SoftModes::new(n));
        modes.update(&h, bf).then_some((contacts, rattler))
    }

    /// Plain FIRE (no polish) from the affine state x_a: the reference relaxation of a step.
    fn plain_fire_from_affine(
        &mut self,
        stop: Option<&AtomicBool>,
    ) -> Result<FireStats, StepFailure> {
        self.restore_affine();
        let saved = self.fire.params;
        self.fire.params.polish_below = 0.0;
        let stats = self.minimize(stop);
        self.fire.params = saved;
        if stats.termination != Termination::Converged {
            return Err(StepFailure::Minimization(stats));
        }
        Ok(stats)
    }

    /// The tracked lowest modes of the last accepted state (`drive::modes`; None before the
    /// first step by continuation).
    pub fn tracked_modes(&self) -> Option<&SoftModes> {
        self.soft.as_ref()
    }

    /// Current position in units of the step.
    pub fn position(&self) -> i64 {
        self.position
    }
}

/// The AQRD constraint of a mode, the pattern (c_x, c_y); None for AQS.
fn constraint_of(mode: &Mode) -> Option<(&[f64], &[f64])> {
    match mode {
        Mode::Aqs { .. } => None,
        Mode::Aqrd { pattern, .. } => Some((&pattern.cx[..], &pattern.cy[..])),
    }
}

/// The candidate of a converged corrector after `evaluations` force evaluations of the step (the
/// first, at x_a, not counted as an iteration); `needs_factor` where its factor went stale.
fn continued(ch: &Chord, evaluations: u64, needs_factor: bool) -> Candidate {
    Candidate {
        stats: FireStats {
            termination: Termination::Converged,
            iterations: evaluations - 1,
            max_force: ch.residual.fmax2.sqrt(),
            evaluation: ch.residual.evaluation,
            force_along_pattern: ch.residual.force_along_pattern,
            hessian_products: 0,
        },
        method: if evaluations == 1 {
            Method::None
        } else {
            Method::Continuation
        },
        needs_factor,
    }
}

/// Factors the Hessian of `p` (counted) and checks that `p` is a minimum
/// ([`stability`]: over every particle); returns a description of the violation if not. The
/// non-rattler factor of a minimum goes into `cache`; where the cache does not take it (not
/// positive definite on its own space, or its f32 solves disagree with its factorization,
/// [`BranchFactor::solves_are_consistent`]) the cache is emptied, so that no factor of an
/// earlier state stands in for this one's: the next step then runs FIRE.
fn renew(
    p: &Packing,
    ff: &mut ForceField,
    cache: &mut FactorCache,
    constraint: Option<(&[f64], &[f64])>,
) -> Option<String> {
    let Some(st) = stability(p, ff, constraint) else {
        cache.factorizations += 1;
        return Some("has a numerically singular Hessian (stability undetermined)".into());
    };
    cache.factorizations += st.factorizations;
    if !st.minimum {
        return Some(format!(
            "is a saddle, not a minimum: {} negative Hessian mode(s) on the relaxation space",
            st.negative_modes
        ));
    }
    // The non-rattler factor is kept only if it is itself positive definite on its space
    // (`FactorCache::offer`); with a load-bearing rattler held fixed it need not be.
    if !st.factor.is_some_and(|f| cache.offer(f)) {
        cache.factor = None;
    }
    None
}

/// The energy balance of a step (module doc): with W = U(x_a) − U(k−1), U(k) − U(k−1) ≤ W + τ
/// is U(k) ≤ U(x_a) + τ, τ = [`ENERGY_ROUNDING`] (|U(k)| + |U(x_a)|). Returns the violation, if
/// any (NaN energies violate).
pub fn energy_violation(affine_energy: f64, relaxed_energy: f64) -> Option<String> {
    let (ua, u) = (affine_energy, relaxed_energy);
    let tau = ENERGY_ROUNDING * (u.abs() + ua.abs());
    if u <= ua + tau {
        return None;
    }
    Some(format!(
        "gained energy beyond the work done: U = {u:.12e} after relaxation, {:.3e} above the \
         affinely driven state's {ua:.12e}",
        u - ua
    ))
}

/// Turns a failed step into the task's error.
pub fn step_error(stage: &str, step: usize, failure: &StepFailure, ftol: f64) -> SimError {
    match failure {
        StepFailure::Minimization(stats) => minimization_error(stage, step, stats, ftol),
        StepFailure::Invariant(what) => SimError::Invariant {
            stage: stage.to_string(),
            step,
            what: what.clone(),
        },
    }
}

/// Turns a failed minimization into the task's error.
pub fn minimization_error(stage: &str, step: usize, stats: &FireStats, ftol: f64) -> SimError {
    if stats.termination == Termination::Interrupted {
        return SimError::Interrupted;
    }
    SimError::Minimization {
        stage: stage.to_string(),
        step,
        termination: stats.termination,
        iterations: stats.iterations,
        max_force: stats.max_force,
        ftol,
    }
}
