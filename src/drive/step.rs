//! One quasistatic step of either protocol (docs/physics.md §6, §7, §12): the [`Driver`] owns
//! the packing, its force field, the mode, the position and the affine state of the current step;
//! the relaxation of that state by the configured step definition is the relaxer's
//! (`drive::relax`).
//!
//! * AQS (§6): γ ← nΔγ at fixed reduced positions (the affine displacement x ← x + Δγ y), then
//!   relaxation at fixed γ. Recorded: γ and σ = (1/L²) Σ V' d_x d_y / r.
//! * AQRD (§7): ũ ← nΔũ, rᵢ ← rᵢ + (Δũ) cᵢ, then relaxation with forces projected ⊥ c.
//!   Recorded: γ̃ = ũ / (L √(N/3)) and σ̃ = −⟨F|c⟩ √(N/3) / L with F the full residual force.
//!
//! **What every accepted state satisfies** (`[minimizer] check_invariants`; always under
//! `branch`):
//! * energy balance: U(k) − U(k−1) ≤ W(k) + τ. The drive moves the packing affinely at fixed
//!   internal coordinates, so the work it does is exactly W(k) = U(x_a) − U(k−1) =
//!   L² ∫ σ_a ds along the affine path (AQS: ∂U/∂γ = L²σ at fixed reduced positions; AQRD:
//!   ∂U/∂ũ = −⟨F|c⟩ and σ̃ dγ̃ = −⟨F|c⟩ dũ / L², the same form); relaxation at fixed s(k) only
//!   dissipates, and along an elastic branch U(k) ≤ U(x_a) because the relaxed modulus is below
//!   the affine one. Expanded in the recorded values, W = L²·½[σ(k−1) + σ(k)]Δs + ½L²[σ(k−1) −
//!   σ(k)]Δs + ½U_ss Δs² + O(Δs³): the trapezoid, its error at a drop (positive when the stress
//!   moves against the drive, bounded by ½L²|Δσ||Δs|) and the elastic curvature of the affine
//!   path (U_ss = L²μ_Born for AQS). W is stored per step (`/curves/work`). τ = 1e-12 (|U(k)| +
//!   |U(x_a)|) covers the rounding of the two energy sums; the energy a relaxation dissipates in
//!   an elastic step, ½L²(μ_Born − μ)Δs² ≈ 5e-7 at N = 2048, is 10⁵ times larger.
//! * the state is a minimum (on the constraint surface for AQRD): no negative eigenvalue of its
//!   Hessian on the relaxation space, by the inertia of its LDLᵀ factor
//!   (`minimize::stability::stability`).
//!
//! Under `branch` an event whose FIRE + Newton result violates either is redone from x_a by
//! plain FIRE (counted in `steps_redone`); a result of plain FIRE that violates one fails the
//! task, naming the step.

use super::field::Pattern;
use super::relax::{Relaxer, StepCounts, StepState};
use crate::error::{SimError, Termination};
use crate::minimize::stability::BranchFactor;
use crate::minimize::FireStats;
use crate::model::{ForceField, Packing};
use std::sync::atomic::AtomicBool;

/// Relative rounding allowance of the energy balance (module doc).
pub const ENERGY_ROUNDING: f64 = 1e-12;

/// What drives the packing.
#[derive(Debug, Clone)]
pub enum Mode {
    /// Global shear with strain step Δγ about the initial strain (0 for a seeded task; a given
    /// initial state may start sheared): position n is γ = offset + nΔγ.
    Aqs {
        /// Δγ per step.
        strain_step: f64,
        /// The strain at position 0.
        strain_offset: f64,
    },
    /// Random displacement along the pattern with absolute step Δũ (= displacement_step · L).
    Aqrd {
        /// The frozen pattern |c⟩ (⟨c|c⟩ = 1).
        pattern: Pattern,
        /// Δũ per step (d).
        step: f64,
    },
}

impl Mode {
    /// The AQRD constraint, the pattern (c_x, c_y); None for AQS.
    pub fn constraint(&self) -> Option<(&[f64], &[f64])> {
        match self {
            Mode::Aqs { .. } => None,
            Mode::Aqrd { pattern, .. } => Some((&pattern.cx[..], &pattern.cy[..])),
        }
    }

    /// The strain coordinate (γ or γ̃ = ũ / (L √(N/3))) of a position, for the packing `p`.
    pub fn strain_of(&self, position: i64, p: &Packing) -> f64 {
        match self {
            Mode::Aqs {
                strain_step,
                strain_offset,
            } => strain_offset + position as f64 * strain_step,
            Mode::Aqrd { step, .. } => position as f64 * step / (p.box_l * root_n3(p)),
        }
    }
}

/// √(N/3), the factor between ũ/L and γ̃.
fn root_n3(p: &Packing) -> f64 {
    (p.n() as f64 / 3.0).sqrt()
}

/// How a step's accepted state was reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Already converged (no relaxation needed).
    None,
    /// The continued branch (`branch`).
    Continuation,
    /// Plain FIRE 2.0 from the affine state (`fire`).
    Fire,
    /// An event (`branch`: the branch ended within the step): FIRE from the affine state, then
    /// the Newton polish.
    Event,
    /// Plain FIRE 2.0 after an event's result violated an invariant.
    Redone,
}

/// The record of one step (or of the initial state).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// γ (AQS) or γ̃ (AQRD).
    pub strain: f64,
    /// σ (AQS) or σ̃ (AQRD).
    pub stress: f64,
    /// Energy U of the accepted state (E).
    pub energy: f64,
    /// Work done by the drive in this step, W = U(affine state) − U(previous) (0 for the
    /// initial state; module doc).
    pub work: f64,
    /// Force evaluations of the step (FIRE iterations, polish and corrector evaluations).
    pub iterations: u64,
    /// Hessian-vector products of the Newton polish (0 without).
    pub hessian_products: u64,
    /// Residual max|F| (projected for AQRD).
    pub max_force: f64,
    /// Contacts of the accepted state.
    pub contacts: usize,
    /// How the state was reached.
    pub method: Method,
}

/// Why a step (or the initial relaxation) produced no state.
#[derive(Debug, Clone, PartialEq)]
pub enum StepFailure {
    /// A minimization did not converge.
    Minimization(FireStats),
    /// Plain FIRE's result violates an invariant (the message says which).
    Invariant(String),
}

/// The state one step of a driver works on, borrowed field by field so that its relaxer can be
/// borrowed beside it.
macro_rules! state {
    ($d:expr) => {
        StepState {
            packing: &mut $d.packing,
            ff: &mut $d.ff,
            mode: &$d.mode,
            affine: &$d.affine,
            position: $d.position,
        }
    };
}

/// A packing being driven.
#[derive(Debug, Clone)]
pub struct Driver {
    /// The packing, at the last accepted state between steps.
    pub packing: Packing,
    /// Its force field.
    pub ff: ForceField,
    /// How it is driven.
    pub mode: Mode,
    relaxer: Relaxer,
    position: i64,
    /// Energy of the current accepted state (None before the first relaxation).
    energy: Option<f64>,
    /// The reduced positions of the affine state x_a of the current step.
    affine: (Vec<f64>, Vec<f64>),
}

impl Driver {
    /// `packing` must be at position 0 (γ = 0 for AQRD); its steps are relaxed by `relaxer`
    /// (`input::driver` builds the configured one).
    pub fn new(packing: Packing, ff: ForceField, relaxer: Relaxer, mode: Mode) -> Driver {
        Driver {
            packing,
            ff,
            mode,
            relaxer,
            position: 0,
            energy: None,
            affine: (Vec::new(), Vec::new()),
        }
    }

    /// Strain coordinate (γ or γ̃) of a position.
    pub fn strain_of(&self, position: i64) -> f64 {
        self.mode.strain_of(position, &self.packing)
    }

    fn record(&self, stats: &FireStats, work: f64, method: Method) -> StepRecord {
        let l = self.packing.box_l;
        let stress = match &self.mode {
            Mode::Aqs { .. } => stats.evaluation.shear_stress(l),
            Mode::Aqrd { .. } => -stats.force_along_pattern * root_n3(&self.packing) / l,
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

    /// The relaxer of the steps (its options, counts and kept factor).
    pub fn relaxer(&self) -> &Relaxer {
        &self.relaxer
    }

    /// The relaxer, to change its options between steps.
    pub fn relaxer_mut(&mut self) -> &mut Relaxer {
        &mut self.relaxer
    }

    /// Counts over the steps so far.
    pub fn counts(&self) -> &StepCounts {
        self.relaxer.counts()
    }

    /// The factor of the last accepted state (`branch`), if it has one.
    pub fn factor(&self) -> Option<&BranchFactor> {
        self.relaxer.factor()
    }

    /// LDLᵀ factorizations made so far (the minimum checks, the polish's and the corrector's).
    pub fn factorizations(&self) -> u64 {
        self.relaxer.factorizations()
    }

    /// Relaxes at the current position (a no-op beyond one evaluation if already converged),
    /// checks that the state is a minimum (if checks are on; `branch` keeps its factor) and
    /// records it; used for the initial state. A converged start that is not a minimum (a
    /// saddle: FIRE cannot leave a zero-force point) is an invariant failure.
    pub fn relax(&mut self, stop: Option<&AtomicBool>) -> Result<StepRecord, StepFailure> {
        let c = self.relaxer.relax(&mut state!(self), stop)?;
        self.energy = Some(c.stats.evaluation.energy);
        Ok(self.record(&c.stats, 0.0, c.method))
    }

    /// Moves to `position` (one step from the current one, or any jump) and relaxes it by the
    /// configured definition, checked.
    pub fn step_to(
        &mut self,
        position: i64,
        stop: Option<&AtomicBool>,
    ) -> Result<StepRecord, StepFailure> {
        let previous_energy = match self.energy {
            Some(u) => u,
            None => self.relax(stop)?.energy,
        };
        let from = self.position;
        self.relaxer.begin_step(&self.packing);
        self.drive_affinely(position, position - from);
        let (accepted, affine_energy) = self.relaxer.step(&mut state!(self), from, stop)?;
        let work = affine_energy - previous_energy;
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

    /// Current position in units of the step.
    pub fn position(&self) -> i64 {
        self.position
    }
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
