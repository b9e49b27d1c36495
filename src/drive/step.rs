//! One quasistatic step of either protocol.
//!
//! * AQS (§6): γ ← nΔγ at fixed reduced positions (the affine displacement x ← x + Δγ y), then
//!   FIRE at fixed γ. Recorded: γ and σ = (1/L²) Σ V' d_x d_y / r.
//! * AQRD (§7): ũ ← nΔũ, rᵢ ← rᵢ + (Δũ) cᵢ, then FIRE with forces and velocities projected ⊥ c.
//!   Recorded: γ̃ = ũ / (L √(N/3)) and σ̃ = −⟨F|c⟩ √(N/3) / L with F the full residual force.

use super::field::Pattern;
use crate::error::{SimError, Termination};
use crate::minimize::{Fire, FireStats};
use crate::model::{ForceField, Packing};
use std::sync::atomic::AtomicBool;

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

/// The record of one step (or of the initial state).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// γ (AQS) or γ̃ (AQRD).
    pub strain: f64,
    /// σ (AQS) or σ̃ (AQRD).
    pub stress: f64,
    pub energy: f64,
    pub iterations: u64,
    /// Residual max|F| (projected for AQRD).
    pub max_force: f64,
    pub contacts: usize,
}

/// A packing being driven.
#[derive(Debug, Clone)]
pub struct Driver {
    pub packing: Packing,
    pub ff: ForceField,
    pub fire: Fire,
    pub mode: Mode,
    position: i64,
}

impl Driver {
    /// `packing` must be at position 0 (γ = 0 for AQRD).
    pub fn new(packing: Packing, ff: ForceField, fire: Fire, mode: Mode) -> Driver {
        Driver {
            packing,
            ff,
            fire,
            mode,
            position: 0,
        }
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

    fn record(&self, stats: &FireStats) -> StepRecord {
        let l = self.packing.box_l;
        let stress = match &self.mode {
            Mode::Aqs { .. } => stats.evaluation.shear_stress(l),
            Mode::Aqrd { .. } => -stats.force_along_pattern * self.root_n3() / l,
        };
        StepRecord {
            strain: self.strain_of(self.position),
            stress,
            energy: stats.evaluation.energy,
            iterations: stats.iterations,
            max_force: stats.max_force,
            contacts: stats.evaluation.contacts,
        }
    }

    /// Relaxes at the current position (a no-op beyond one evaluation if already converged)
    /// and records it; used for the initial state.
    pub fn relax(&mut self, stop: Option<&AtomicBool>) -> Result<StepRecord, FireStats> {
        let stats = self.minimize(stop);
        if stats.termination != Termination::Converged {
            return Err(stats);
        }
        Ok(self.record(&stats))
    }

    fn minimize(&mut self, stop: Option<&AtomicBool>) -> FireStats {
        let constraint = match &self.mode {
            Mode::Aqs { .. } => None,
            Mode::Aqrd { pattern, .. } => Some((&pattern.cx[..], &pattern.cy[..])),
        };
        self.fire
            .minimize(&mut self.packing, &mut self.ff, constraint, stop)
    }

    /// Moves to `position` (one step from the current one, or any jump) and relaxes.
    pub fn step_to(
        &mut self,
        position: i64,
        stop: Option<&AtomicBool>,
    ) -> Result<StepRecord, FireStats> {
        match &self.mode {
            Mode::Aqs { .. } => {
                self.packing.strain = self.strain_of(position);
            }
            Mode::Aqrd { pattern, step } => {
                let delta = (position - self.position) as f64 * step;
                for i in 0..self.packing.n() {
                    self.packing.sx[i] += delta * pattern.cx[i];
                    self.packing.sy[i] += delta * pattern.cy[i];
                }
            }
        }
        self.position = position;
        let stats = self.minimize(stop);
        if stats.termination != Termination::Converged {
            return Err(stats);
        }
        Ok(self.record(&stats))
    }

    /// Current position in units of the step.
    pub fn position(&self) -> i64 {
        self.position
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
