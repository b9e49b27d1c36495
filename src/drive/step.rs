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
    /// Hessian-vector products of the Newton polish (0 without).
    pub hessian_products: u64,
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
    /// Start each step from the previous step's non-affine relaxation, extrapolated
    /// (`[minimizer] warm_start`; off by default, see BENCHMARKS.md).
    pub warm_start: bool,
    /// The non-affine change of the reduced positions in the last step, and that step's
    /// position increment.
    last_relaxation: Option<(Vec<f64>, Vec<f64>, i64)>,
    before: (Vec<f64>, Vec<f64>),
    scratch: (Vec<f64>, Vec<f64>),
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
            warm_start: false,
            last_relaxation: None,
            before: (Vec::new(), Vec::new()),
            scratch: (Vec::new(), Vec::new()),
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
            hessian_products: stats.hessian_products,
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
        let delta = position - self.position;
        let n = self.packing.n();
        if self.warm_start {
            self.before.0.clone_from(&self.packing.sx);
            self.before.1.clone_from(&self.packing.sy);
        }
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
        if self.warm_start {
            self.predict(delta);
        }
        let stats = self.minimize(stop);
        if stats.termination != Termination::Converged {
            return Err(stats);
        }
        if self.warm_start {
            // The non-affine part of this step's change (AQRD: minus the imposed Δũ c).
            let (mut dx, mut dy) = self
                .last_relaxation
                .take()
                .map(|(x, y, _)| (x, y))
                .unwrap_or_default();
            dx.resize(n, 0.0);
            dy.resize(n, 0.0);
            let d = match &self.mode {
                Mode::Aqs { .. } => 0.0,
                Mode::Aqrd { step, .. } => delta as f64 * step,
            };
            for i in 0..n {
                let (cx, cy) = match &self.mode {
                    Mode::Aqrd { pattern, .. } => (pattern.cx[i], pattern.cy[i]),
                    Mode::Aqs { .. } => (0.0, 0.0),
                };
                dx[i] = self.packing.sx[i] - self.before.0[i] - d * cx;
                dy[i] = self.packing.sy[i] - self.before.1[i] - d * cy;
            }
            self.last_relaxation = Some((dx, dy, delta));
        }
        Ok(self.record(&stats))
    }

    /// Warm start: add the last step's non-affine relaxation, scaled by the ratio of the
    /// increments (linear response: the non-affine displacement is ∝ the drive), if that lowers
    /// the max force of the starting point; otherwise start from the affinely driven point.
    fn predict(&mut self, delta: i64) {
        let Some((dx, dy, last)) = &self.last_relaxation else {
            return;
        };
        if *last == 0 || delta == 0 {
            return;
        }
        let ratio = delta as f64 / *last as f64;
        let n = self.packing.n();
        self.scratch.0.resize(n, 0.0);
        self.scratch.1.resize(n, 0.0);
        let fmax = |ff: &mut ForceField,
                    p: &Packing,
                    s: &mut (Vec<f64>, Vec<f64>),
                    c: Option<(&[f64], &[f64])>|
         -> f64 {
            ff.compute(p, &mut s.0, &mut s.1);
            if let Some((cx, cy)) = c {
                let fc: f64 = (0..p.n()).map(|i| s.0[i] * cx[i] + s.1[i] * cy[i]).sum();
                for i in 0..p.n() {
                    s.0[i] -= fc * cx[i];
                    s.1[i] -= fc * cy[i];
                }
            }
            s.0.iter()
                .zip(&s.1)
                .map(|(a, b)| a * a + b * b)
                .fold(0.0, f64::max)
        };
        let constraint = match &self.mode {
            Mode::Aqs { .. } => None,
            Mode::Aqrd { pattern, .. } => Some((&pattern.cx[..], &pattern.cy[..])),
        };
        let plain = fmax(&mut self.ff, &self.packing, &mut self.scratch, constraint);
        for i in 0..n {
            self.packing.sx[i] += ratio * dx[i];
            self.packing.sy[i] += ratio * dy[i];
        }
        let predicted = fmax(&mut self.ff, &self.packing, &mut self.scratch, constraint);
        if predicted.is_nan() || predicted >= plain {
            for i in 0..n {
                self.packing.sx[i] -= ratio * dx[i];
                self.packing.sy[i] -= ratio * dy[i];
            }
        }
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
