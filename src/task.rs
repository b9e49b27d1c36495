//! One task of a sweep ([`Task`]: protocol, ξ, amplitude, seed) and what its [`Protocol`] means,
//! in this one place: the config key of the protocol's step and the step Δ itself (Δγ from
//! `[drive] strain_step`, Δũ/L from `[drive] displacement_step`), the steps per amplitude
//! K = A/Δ (a whole number of steps, §8), and the `drive::step::Mode` that drives a packing in
//! those steps (§6, §7). The schedule of a task, ramp and T cycles of K(1 + 4T) steps, is
//! `drive::cycle`'s.

use crate::config::Config;
use crate::drive::field::Pattern;
use crate::drive::step::Mode;
use crate::model::Packing;
use serde::{Deserialize, Serialize};

/// The two driving protocols.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    /// Athermal quasistatic shear (§6).
    Aqs,
    /// Athermal quasistatic random displacement (§7).
    Aqrd,
}

/// Relative tolerance for "A is a whole number of steps": 0.0175/1e-4 is 174.99999999999997 in
/// binary, so exact division cannot be required; a genuine mismatch is ≥ 1/K ≫ 1e-9.
pub const STEP_MULTIPLE_RTOL: f64 = 1e-9;

/// Largest number of steps per amplitude K accepted.
const MAX_STEPS_PER_AMPLITUDE: f64 = 1e8;

impl Protocol {
    /// The lowercase name, "aqs" or "aqrd" (also its `Display`).
    pub fn name(self) -> &'static str {
        match self {
            Protocol::Aqs => "aqs",
            Protocol::Aqrd => "aqrd",
        }
    }

    /// The protocol of a name, case-insensitive ("aqs", "aqrd"); None for any other.
    pub fn parse(s: &str) -> Option<Protocol> {
        match s.to_ascii_lowercase().as_str() {
            "aqs" => Some(Protocol::Aqs),
            "aqrd" => Some(Protocol::Aqrd),
            _ => None,
        }
    }

    /// The config key of the protocol's step, as messages name it.
    pub fn step_key(self) -> &'static str {
        match self {
            Protocol::Aqs => "[drive] strain_step",
            Protocol::Aqrd => "[drive] displacement_step",
        }
    }

    /// The protocol's step Δ in its own units: Δγ (AQS) or Δũ/L (AQRD).
    pub fn step(self, config: &Config) -> f64 {
        match self {
            Protocol::Aqs => config.drive.strain_step,
            Protocol::Aqrd => config.drive.displacement_step,
        }
    }

    /// K = A/Δ of `amplitude` at this protocol's step in `config`, if A is a positive whole
    /// number of steps (relative tolerance [`STEP_MULTIPLE_RTOL`]) and K ≤ 1e8; otherwise why
    /// not, e.g. "must be a whole multiple of the step 0.0005 (got …)".
    pub fn steps_per_amplitude(self, config: &Config, amplitude: f64) -> Result<usize, String> {
        whole_steps(amplitude, self.step(config))
    }

    /// How an error of [`Protocol::steps_per_amplitude`] names the step: `"the step is
    /// [drive] strain_step = 0.0005 in SOURCE"` (SOURCE: the config's file, `source`).
    pub fn step_in_words(self, config: &Config, source: &str) -> String {
        format!(
            "the step is {} = {} in {source}",
            self.step_key(),
            self.step(config)
        )
    }

    /// The mode that drives a packing from `initial` in this protocol's steps: AQS, γ = γ₀ + nΔγ
    /// about the initial state's strain γ₀ (0 for a seeded state); AQRD, along `pattern` in
    /// absolute steps Δũ = (Δũ/L)·L of the initial box. Panics for AQRD without a pattern.
    pub fn mode(self, config: &Config, initial: &Packing, pattern: Option<Pattern>) -> Mode {
        let step = self.step(config);
        match self {
            Protocol::Aqs => Mode::Aqs {
                strain_step: step,
                strain_offset: initial.strain,
            },
            Protocol::Aqrd => Mode::Aqrd {
                pattern: pattern.expect("AQRD drives along a pattern"),
                step: step * initial.box_l,
            },
        }
    }
}

impl std::fmt::Display for Protocol {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// K = A/Δ if A is a positive whole number of steps Δ (relative tolerance
/// [`STEP_MULTIPLE_RTOL`]) and K ≤ 1e8.
fn whole_steps(amplitude: f64, step: f64) -> Result<usize, String> {
    if !(amplitude.is_finite() && amplitude > 0.0) {
        return Err(format!("must be a finite number > 0 (got {amplitude})"));
    }
    let ratio = amplitude / step;
    let k = ratio.round();
    if k < 1.0 || (k * step - amplitude).abs() > STEP_MULTIPLE_RTOL * amplitude {
        return Err(format!(
            "must be a whole multiple of the step {step} (got {amplitude} = {ratio:.6} steps)"
        ));
    }
    if k > MAX_STEPS_PER_AMPLITUDE {
        return Err(format!(
            "needs {k} steps per amplitude; at most 1e8 are allowed"
        ));
    }
    Ok(k as usize)
}

/// One task of a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Task {
    /// Stable id within its job (expansion order, see `sweep::job`).
    pub id: u64,
    /// The driving protocol.
    pub protocol: Protocol,
    /// Correlation length ξ (AQRD only).
    pub xi: Option<f64>,
    /// γmax (AQS) or ũmax/L (AQRD).
    pub amplitude: f64,
    /// Seed index: fixes the initial state (and the field noise).
    pub seed: u64,
    /// The job's base seed (§10: streams derive from (job seed, seed index, stream)).
    pub job_seed: u64,
}

impl Task {
    /// The task's step Δ: Δγ (AQS) or Δũ/L (AQRD) ([`Protocol::step`]).
    pub fn step(&self, config: &Config) -> f64 {
        self.protocol.step(config)
    }

    /// The task's steps per amplitude K = A/Δ ([`Protocol::steps_per_amplitude`]).
    pub fn steps_per_amplitude(&self, config: &Config) -> Result<usize, String> {
        self.protocol.steps_per_amplitude(config, self.amplitude)
    }

    /// A short label of the task for logs and listings: "task 7 (aqrd ξ=2 A=0.01 seed 3)".
    pub fn label(&self) -> String {
        match self.xi {
            Some(xi) => format!(
                "task {} ({} ξ={} A={} seed {})",
                self.id, self.protocol, xi, self.amplitude, self.seed
            ),
            None => format!(
                "task {} ({} A={} seed {})",
                self.id, self.protocol, self.amplitude, self.seed
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn amplitudes_that_are_whole_steps_are_accepted() {
        assert_eq!(whole_steps(0.0175, 1e-4), Ok(175));
        assert_eq!(whole_steps(0.1, 1e-4), Ok(1000));
        assert_eq!(whole_steps(0.0025, 1e-4), Ok(25));
        assert!(whole_steps(0.00015, 1e-4).is_err());
        assert!(whole_steps(0.0, 1e-4).is_err());
        assert!(whole_steps(f64::NAN, 1e-4).is_err());
        assert!(whole_steps(0.01 + 3e-8, 1e-4).is_err());
    }

    /// Each protocol reads its own step key, and K is the amplitude in those steps.
    #[test]
    fn each_protocol_steps_by_its_own_key() {
        let mut c = Config::default();
        c.drive.strain_step = 1e-4;
        c.drive.displacement_step = 5e-4;
        assert_eq!(Protocol::Aqs.steps_per_amplitude(&c, 0.01), Ok(100));
        assert_eq!(Protocol::Aqrd.steps_per_amplitude(&c, 0.01), Ok(20));
        assert_eq!(
            Protocol::Aqrd.step_in_words(&c, "x.toml"),
            "the step is [drive] displacement_step = 0.0005 in x.toml"
        );
        assert_eq!(Protocol::Aqs.step_key(), "[drive] strain_step");
    }
}
