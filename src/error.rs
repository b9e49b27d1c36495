//! Error types. `InputError` is everything a user can get wrong (files, keys, ranges, CLI
//! arguments, existing outputs): the binary maps it to exit code 2. `SimError` is a task that ran
//! and failed (a minimization that did not converge, a non-finite value): the sweep records it as
//! the task's error and goes on.

use std::fmt;

/// A user input error: names the file (or argument), the key and what is allowed.
#[derive(Debug, Clone, PartialEq)]
pub struct InputError {
    /// The file or source the input came from (a path, "command line", "embedded quick job").
    pub source: String,
    /// The key, e.g. `"[system] phi"`; empty when the error concerns the whole file.
    pub key: String,
    /// What is wrong and what is allowed, e.g. "must be in (0, 1) (got 1.2)".
    pub message: String,
}

impl InputError {
    /// An error of `source` at `key`: `message` says what is wrong and what is allowed.
    pub fn new(
        source: impl Into<String>,
        key: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        InputError {
            source: source.into(),
            key: key.into(),
            message: message.into(),
        }
    }

    /// An error about a whole file or argument, without a key.
    pub fn whole(source: impl Into<String>, message: impl Into<String>) -> Self {
        Self::new(source, "", message)
    }
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}: {}", self.source, self.message)
        } else {
            write!(f, "{}: {} {}", self.source, self.key, self.message)
        }
    }
}

impl std::error::Error for InputError {}

/// Why a minimization stopped (argmin-style typed termination; docs/physics.md §5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Termination {
    /// max_i |F_i| < ftol (for AQRD the projected force).
    Converged,
    /// The iteration budget ran out before convergence.
    MaxIterations,
    /// A force, energy or position became NaN or infinite.
    NonFinite,
    /// The caller asked to stop (signal); no result.
    Interrupted,
}

impl fmt::Display for Termination {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            Termination::Converged => "converged",
            Termination::MaxIterations => "maximum iterations reached",
            Termination::NonFinite => "non-finite value",
            Termination::Interrupted => "interrupted",
        };
        f.write_str(s)
    }
}

/// A task that ran and could not produce a result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A minimization failed; carries where and its numbers (docs/physics.md §5: never a silent pass).
    #[error("minimization failed during {stage} (step {step}): {termination} after {iterations} iterations, max|F| = {max_force:.3e} (ftol {ftol:.1e})")]
    Minimization {
        /// What was being minimized, e.g. "the quench to the initial state", "a driving step".
        stage: String,
        /// The step of the schedule (from 1; 0 for the quench and the initial relaxation).
        step: usize,
        /// Why the minimization stopped.
        termination: Termination,
        /// Its iterations (force evaluations after the initial one).
        iterations: u64,
        /// Its final max_i |F_i| (projected for AQRD; E/d).
        max_force: f64,
        /// The force tolerance it had to reach (`[minimizer] ftol`; E/d).
        ftol: f64,
    },
    /// A step's result violates an invariant of docs/physics.md §12 even after it was redone with
    /// plain FIRE (energy gained beyond the work done, or a saddle accepted).
    #[error("invariant violated during {stage} (step {step}): {what}")]
    Invariant {
        /// What was being relaxed, e.g. "the quench to the initial state", "a driving step".
        stage: String,
        /// The step of the schedule (from 1; 0 for the quench and the initial relaxation).
        step: usize,
        /// Which invariant, with its numbers.
        what: String,
    },
    /// A linear-response solve did not reach its tolerance.
    #[error("linear response ({what}) did not converge: residual {residual:.3e} after {iterations} CG iterations")]
    LinearResponse {
        /// The solve, e.g. "μ_AQS", "μ_AQRD".
        what: String,
        /// CG (and MINRES) iterations spent.
        iterations: usize,
        /// The smallest relative residual ‖r‖/‖b‖ reached.
        residual: f64,
    },
    /// Inconsistent input discovered while simulating (e.g. an --initial file of the wrong size).
    #[error("{0}")]
    Input(String),
    /// Stopped on request (SIGTERM/SIGINT); not a failure of the task.
    #[error("interrupted")]
    Interrupted,
}
