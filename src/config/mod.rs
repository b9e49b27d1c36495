//! Typed, validated simulation configuration (`configs/*.toml`): how to simulate. What to simulate
//! (protocols × ξ × amplitudes × seeds) is a job (`sweep::job`).
//!
//! Every struct is `deny_unknown_fields`; after parsing, [`Config::validate`] checks every value
//! against its allowed range and returns an [`InputError`] naming file, key and range.
//! Omitted keys take the study's values (docs/physics.md §11), so `configs/paper.toml` only spells
//! them out for the reader.
//!
//! This file holds the schema, its defaults, the presets and the validation; how a TOML text
//! is read into it with errors that name the file, key and position, how messages write
//! numbers, and the differences between two TOML texts are `toml_errors`'s.

mod toml_errors;

pub use toml_errors::{from_toml, num, toml_differences};

use crate::error::InputError;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The presets built into the binary: (name, the file they come from, its text with comments).
/// `--config paper|small` (and `config = "paper"` in a job) use them from any folder;
/// `memsweep config show NAME` prints one to start a new config from.
pub const PRESETS: &[(&str, &str, &str)] = &[
    (
        "paper",
        "configs/paper.toml",
        include_str!("../../configs/paper.toml"),
    ),
    (
        "paper-fire",
        "configs/paper-fire.toml",
        include_str!("../../configs/paper-fire.toml"),
    ),
    (
        "small",
        "configs/small.toml",
        include_str!("../../configs/small.toml"),
    ),
];

/// The preset of a name: (its file, its text).
pub fn preset(name: &str) -> Option<(&'static str, &'static str)> {
    PRESETS
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|(_, f, t)| (*f, *t))
}

/// Largest N accepted; beyond this the neighbor list and snapshots of one task no longer fit a
/// typical node's memory per rank (≈ 1 KiB per particle in the working set).
pub const MAX_PARTICLES: usize = 4_000_000;

/// The whole simulation configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// `[system]`: N, φ and the potential exponent (§1–§2).
    #[serde(default)]
    pub system: System,
    /// `[neighbors]`: the Verlet list.
    #[serde(default)]
    pub neighbors: Neighbors,
    /// `[minimizer]`: FIRE 2.0, the convergence criterion and the step definition (§5, §12).
    #[serde(default)]
    pub minimizer: Minimizer,
    /// `[quench]`: the minimization to the initial state (§4).
    #[serde(default)]
    pub quench: Quench,
    /// `[drive]`: step sizes, cycles and the field grid (§6–§8).
    #[serde(default)]
    pub drive: Drive,
    /// `[moduli]`: the linear-response moduli (§9).
    #[serde(default)]
    pub moduli: Moduli,
    /// `[record]`: what a task stores besides its summaries.
    #[serde(default)]
    pub record: Record,
}

/// §1–§2: system size, packing fraction and potential exponent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct System {
    /// Number of particles N (even, ≥ 4; 50:50 bidisperse).
    pub n: usize,
    /// Packing fraction φ ∈ (0, 1).
    pub phi: f64,
    /// Potential exponent α > 1 (2.5 Hertz, 2 harmonic).
    pub alpha: f64,
}

impl Default for System {
    fn default() -> Self {
        System {
            n: 2048,
            phi: 0.95,
            alpha: 2.5,
        }
    }
}

/// Verlet list parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Neighbors {
    /// Verlet skin (units of the small diameter). Larger: fewer rebuilds, longer lists.
    pub skin: f64,
}

impl Default for Neighbors {
    fn default() -> Self {
        Neighbors { skin: 0.25 }
    }
}

/// §5: FIRE 2.0 (Guénolé et al. 2020) parameters and the convergence criterion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Minimizer {
    /// Convergence: max_i |F_i| < ftol (projected force for AQRD).
    pub ftol: f64,
    /// Iteration budget of one minimization (one quasistatic step).
    pub max_iterations: u64,
    /// Initial time step.
    pub dt0: f64,
    /// Largest time step.
    pub dt_max: f64,
    /// Smallest time step the decrease may reach.
    pub dt_min: f64,
    /// Number of downhill steps before dt may grow (N_delay).
    pub n_delay: u32,
    /// Time-step growth factor (f_inc > 1).
    pub f_inc: f64,
    /// Time-step decrease factor on an uphill move (0 < f_dec < 1).
    pub f_dec: f64,
    /// Initial velocity-mixing parameter α₀.
    pub alpha0: f64,
    /// Mixing decay factor f_α.
    pub f_alpha: f64,
    /// Removed (it reused the last step's whole relaxation, mirrored at a reversal, and could
    /// undo a plastic event): kept only to give a clear error instead of "unknown key".
    #[serde(skip_serializing)]
    pub warm_start: Option<toml::Value>,
    /// What a quasistatic step is (docs/physics.md §12): `"branch"` (the default), the minimum
    /// continued from the last verified minimum while it exists, or `"fire"`, plain FIRE 2.0
    /// from the affinely driven state (the protocol of FIRE codes such as LAMMPS).
    pub relaxation: Relaxation,
    /// Removed (replaced by `relaxation`): kept only to give a clear error.
    #[serde(skip_serializing)]
    pub continuation: Option<toml::Value>,
    /// Removed (replaced by `relaxation`): kept only to give a clear error.
    #[serde(skip_serializing)]
    pub continuation_unchecked: Option<toml::Value>,
    /// The invariants of every step (docs/physics.md §12): the energy gained is at most the work
    /// done, and the accepted state is a minimum (Sylvester inertia of the Hessian's LDLᵀ
    /// factor). On by default; `"branch"` needs them to continue and keeps them on, so `false`
    /// is accepted only with `relaxation = "fire"` (plain FIRE as a FIRE code runs it, for
    /// timing against one).
    pub check_invariants: bool,
    /// Under `"branch"`, an event (a step where the branch ended) is relaxed by FIRE from the
    /// affinely driven state until max|F| < polish_below, where it is inside a basin, then by
    /// Newton to ftol (`minimize::newton`; 0 = FIRE to ftol). Plain FIRE (`"fire"`) has no
    /// polish and ignores it.
    pub polish_below: f64,
    /// Inexact-Newton forcing η of the polish: each Newton step's CG stops at the relative
    /// residual max(0.1 ftol/max|F|, η max|F|) (0 = off: the first term only).
    pub polish_forcing: f64,
    /// Precondition the polish's CG by the sparse LDLᵀ factor of the last minimum, refactored
    /// when it gets slow, instead of block-Jacobi.
    pub polish_factor: bool,
}

/// What a quasistatic step is (docs/physics.md §12).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Relaxation {
    /// The minimum continued from the verified minimum of the previous step while that minimum
    /// exists (the quasistatic limit Δs → 0 on the grid); where it has ended, an event: FIRE
    /// from the affinely driven state into a basin, then Newton to ftol.
    #[default]
    Branch,
    /// Plain FIRE 2.0 from the affinely driven state to ftol at every step.
    Fire,
}

impl Relaxation {
    /// The name as written in configs.
    pub fn name(self) -> &'static str {
        match self {
            Relaxation::Branch => "branch",
            Relaxation::Fire => "fire",
        }
    }
}

impl Default for Minimizer {
    fn default() -> Self {
        Minimizer {
            ftol: 1e-12,
            max_iterations: 200_000,
            dt0: 0.1,
            dt_max: 1.0,
            dt_min: 1e-4,
            n_delay: 5,
            f_inc: 1.1,
            f_dec: 0.5,
            alpha0: 0.1,
            f_alpha: 0.99,
            warm_start: None,
            relaxation: Relaxation::Branch,
            continuation: None,
            continuation_unchecked: None,
            check_invariants: true,
            polish_below: 1e-5,
            polish_forcing: 1e3,
            polish_factor: true,
        }
    }
}

/// §4: the quench of the random initial positions to the inherent state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Quench {
    /// Iteration budget of the quench from uniform random positions (slow: it starts far away).
    pub max_iterations: u64,
}

impl Default for Quench {
    fn default() -> Self {
        Quench {
            max_iterations: 5_000_000,
        }
    }
}

/// §6–§8: step sizes, number of cycles and the field grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Drive {
    /// AQS strain step Δγ.
    pub strain_step: f64,
    /// AQRD displacement step Δũ/L.
    pub displacement_step: f64,
    /// Number of cycles T after the ramp.
    pub cycles: usize,
    /// Field grid size M (0: M = round(L), the study's convention, §7).
    pub field_grid: usize,
}

impl Default for Drive {
    fn default() -> Self {
        Drive {
            strain_step: 1e-4,
            displacement_step: 1e-4,
            cycles: 10,
            field_grid: 0,
        }
    }
}

/// §9: exact linear-response moduli.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Moduli {
    /// Compute μ, κ and 𝔉 at the initial state and the last snapshot.
    pub enabled: bool,
    /// CG stops when ‖r‖ ≤ rtol ‖b‖.
    pub cg_rtol: f64,
    /// CG iteration budget.
    pub cg_max_iterations: usize,
}

impl Default for Moduli {
    fn default() -> Self {
        Moduli {
            enabled: true,
            cg_rtol: 1e-12,
            cg_max_iterations: 100_000,
        }
    }
}

/// What a task records besides its summaries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Record {
    /// Store positions at +A after the ramp and after each cycle (needed for MSD anyway; this
    /// only decides whether they are kept in the output).
    pub snapshots: bool,
    /// Store the per-step curve (strain, stress, energy, work, force evaluations).
    pub curve: bool,
    /// A step counts as a stress drop only if the stress moves against the drive by more than
    /// this (stress units). Omitted: [`crate::measure::drops::DEFAULT_RESOLUTIONS`] × the stress
    /// resolution of a state converged to ftol, ftol·√(N/3)/L (`measure::drops`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drop_threshold: Option<f64>,
}

impl Default for Record {
    fn default() -> Self {
        Record {
            snapshots: true,
            curve: true,
            drop_threshold: None,
        }
    }
}

fn err(source: &str, key: &str, message: String) -> InputError {
    InputError::new(source, key, message)
}

/// Checks `lo < v < hi` style ranges and finiteness with one message shape.
fn check_range(
    source: &str,
    key: &str,
    v: f64,
    lo: f64,
    hi: f64,
    open_lo: bool,
    open_hi: bool,
) -> Result<(), InputError> {
    let lo_ok = if open_lo { v > lo } else { v >= lo };
    let hi_ok = if open_hi { v < hi } else { v <= hi };
    if v.is_finite() && lo_ok && hi_ok {
        return Ok(());
    }
    let l = if open_lo { "(" } else { "[" };
    let h = if open_hi { ")" } else { "]" };
    Err(err(
        source,
        key,
        format!("must be in {l}{}, {}{h} (got {})", num(lo), num(hi), num(v)),
    ))
}

impl System {
    /// The `[system]` checks of [`Config::validate`]: N, φ and α.
    fn validate(&self, source: &str) -> Result<(), InputError> {
        let s = self;
        if s.n < 4 || !s.n.is_multiple_of(2) || s.n > MAX_PARTICLES {
            return Err(err(
                source,
                "[system] n",
                format!(
                    "must be an even integer in [4, {MAX_PARTICLES}] (got {})",
                    s.n
                ),
            ));
        }
        check_range(source, "[system] phi", s.phi, 0.0, 1.0, true, true)?;
        check_range(source, "[system] alpha", s.alpha, 1.0, 10.0, true, false)?;
        Ok(())
    }
}

impl Minimizer {
    /// The `[minimizer]` checks of [`Config::validate`]: FIRE, the removed `warm_start`, the
    /// polish.
    fn validate(&self, source: &str) -> Result<(), InputError> {
        let m = self;
        check_range(source, "[minimizer] ftol", m.ftol, 0.0, 1.0, true, true)?;
        if m.max_iterations == 0 {
            return Err(err(
                source,
                "[minimizer] max_iterations",
                "must be ≥ 1 (got 0)".into(),
            ));
        }
        self.validate_time_steps(source)?;
        check_range(source, "[minimizer] f_inc", m.f_inc, 1.0, 2.0, true, false)?;
        check_range(source, "[minimizer] f_dec", m.f_dec, 0.0, 1.0, true, true)?;
        check_range(source, "[minimizer] alpha0", m.alpha0, 0.0, 1.0, true, true)?;
        check_range(
            source,
            "[minimizer] f_alpha",
            m.f_alpha,
            0.0,
            1.0,
            true,
            false,
        )?;
        if m.warm_start.is_some() {
            return Err(err(
                source,
                "[minimizer] warm_start",
                "was removed: it restarted each step from the last step's relaxation and, at a \
                 reversal after a plastic event, undid the event; delete the key (the \
                 default relaxation = \"branch\" continues elastic steps, checked)"
                    .into(),
            ));
        }
        for (key, value) in [
            ("continuation", &m.continuation),
            ("continuation_unchecked", &m.continuation_unchecked),
        ] {
            if value.is_some() {
                return Err(err(
                    source,
                    &format!("[minimizer] {key}"),
                    "was replaced by `relaxation`: delete the key and write relaxation = \
                     \"branch\" (the default: the continued minimum, events by FIRE) or \
                     relaxation = \"fire\" (plain FIRE at every step)"
                        .into(),
                ));
            }
        }
        if !m.check_invariants && m.relaxation == Relaxation::Branch {
            return Err(err(
                source,
                "[minimizer] check_invariants",
                "can be false only with relaxation = \"fire\": the branch is continued only \
                 from verified minima"
                    .into(),
            ));
        }
        check_range(
            source,
            "[minimizer] polish_below",
            m.polish_below,
            0.0,
            1.0,
            false,
            true,
        )?;
        check_range(
            source,
            "[minimizer] polish_forcing",
            m.polish_forcing,
            0.0,
            1e12,
            false,
            false,
        )?;
        Ok(())
    }

    /// The time steps: dt0, dt_max ≥ dt0, dt_min ≤ dt0, and N_delay.
    fn validate_time_steps(&self, source: &str) -> Result<(), InputError> {
        let m = self;
        check_range(source, "[minimizer] dt0", m.dt0, 0.0, 10.0, true, false)?;
        check_range(
            source,
            "[minimizer] dt_max",
            m.dt_max,
            m.dt0,
            10.0,
            false,
            false,
        )
        .map_err(|e| InputError {
            message: format!("{} (dt_max must be ≥ dt0 = {})", e.message, m.dt0),
            ..e
        })?;
        check_range(
            source,
            "[minimizer] dt_min",
            m.dt_min,
            0.0,
            m.dt0,
            false,
            false,
        )
        .map_err(|e| InputError {
            message: format!("{} (dt_min must be ≤ dt0 = {})", e.message, m.dt0),
            ..e
        })?;
        if m.n_delay > 10_000 {
            return Err(err(
                source,
                "[minimizer] n_delay",
                format!("must be in [0, 10000] (got {})", m.n_delay),
            ));
        }
        Ok(())
    }
}

impl Drive {
    /// The `[drive]` checks of [`Config::validate`]: step sizes, cycles, field grid.
    fn validate(&self, source: &str) -> Result<(), InputError> {
        let d = self;
        check_range(
            source,
            "[drive] strain_step",
            d.strain_step,
            0.0,
            0.01,
            true,
            false,
        )?;
        check_range(
            source,
            "[drive] displacement_step",
            d.displacement_step,
            0.0,
            0.01,
            true,
            false,
        )?;
        if d.cycles == 0 || d.cycles > 10_000 {
            return Err(err(
                source,
                "[drive] cycles",
                format!("must be in [1, 10000] (got {})", d.cycles),
            ));
        }
        if d.field_grid != 0 && !(4..=4096).contains(&d.field_grid) {
            return Err(err(
                source,
                "[drive] field_grid",
                format!(
                    "must be 0 (M = round(L)) or in [4, 4096] (got {})",
                    d.field_grid
                ),
            ));
        }
        Ok(())
    }
}

impl Moduli {
    /// The `[moduli]` checks of [`Config::validate`]: CG tolerance and budget.
    fn validate(&self, source: &str) -> Result<(), InputError> {
        let mo = self;
        check_range(
            source,
            "[moduli] cg_rtol",
            mo.cg_rtol,
            0.0,
            1e-3,
            true,
            false,
        )?;
        if mo.cg_max_iterations == 0 {
            return Err(err(
                source,
                "[moduli] cg_max_iterations",
                "must be ≥ 1 (got 0)".into(),
            ));
        }
        Ok(())
    }
}

impl Config {
    /// Parses TOML text; `source` names it in errors (a path or "embedded ...").
    pub fn from_toml_str(text: &str, source: &str) -> Result<Config, InputError> {
        let config: Config = from_toml(source, text)?;
        config.validate(source)?;
        Ok(config)
    }

    /// A preset by name (`paper`, `small`: see [`PRESETS`]) or a config file: the config, its
    /// text, and how to name its source in messages ("configs/small.toml (preset small)" or the
    /// path). A file that happens to be called like a preset is given as `./small`.
    pub fn load_spec(spec: &Path) -> Result<(Config, String, String), InputError> {
        if let Some((file, text)) = spec.to_str().and_then(preset) {
            let source = format!("{file} (preset {})", spec.display());
            return Ok((
                Config::from_toml_str(text, &source)?,
                text.to_string(),
                source,
            ));
        }
        let (c, text) = Config::load(spec)?;
        Ok((c, text, spec.display().to_string()))
    }

    /// The keys whose values differ between two configs' TOML texts, as `"[section] key: a → b"`
    /// (keys present in one only show "(none)").
    pub fn differences(a: &str, b: &str) -> Vec<String> {
        toml_differences(a, b)
    }

    /// Reads and validates a config file.
    pub fn load(path: &Path) -> Result<(Config, String), InputError> {
        let source = path.display().to_string();
        let text = read_text(path)?;
        let config = Config::from_toml_str(&text, &source)?;
        Ok((config, text))
    }

    /// Checks every value against its allowed range.
    pub fn validate(&self, source: &str) -> Result<(), InputError> {
        self.system.validate(source)?;
        check_range(
            source,
            "[neighbors] skin",
            self.neighbors.skin,
            0.0,
            2.0,
            true,
            false,
        )?;
        self.minimizer.validate(source)?;
        if self.quench.max_iterations == 0 {
            return Err(err(
                source,
                "[quench] max_iterations",
                "must be ≥ 1 (got 0)".into(),
            ));
        }
        self.drive.validate(source)?;
        self.moduli.validate(source)?;
        if let Some(t) = self.record.drop_threshold {
            check_range(source, "[record] drop_threshold", t, 0.0, 1.0, false, false)?;
        }
        Ok(())
    }

    /// Canonical TOML of the effective configuration (every key spelled out), for provenance.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a Config always serializes")
    }
}

/// Reads a UTF-8 text file, with an error that names the file.
pub fn read_text(path: &Path) -> Result<String, InputError> {
    let source = path.display().to_string();
    match std::fs::read(path) {
        Ok(bytes) => {
            String::from_utf8(bytes).map_err(|_| InputError::whole(source, "is not UTF-8 text"))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            Err(InputError::whole(source, "no such file"))
        }
        Err(e) => Err(InputError::whole(source, format!("cannot be read: {e}"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `relaxation` names one of the two step definitions, "branch" by default; the keys it
    /// replaced are refused naming the new key, and the checks can be off only for plain FIRE.
    #[test]
    fn relaxation_key() {
        let c = Config::from_toml_str("", "x.toml").unwrap();
        assert_eq!(c.minimizer.relaxation, Relaxation::Branch);
        for (text, want) in [
            ("[minimizer]\nrelaxation = \"branch\"", Relaxation::Branch),
            ("[minimizer]\nrelaxation = \"fire\"", Relaxation::Fire),
        ] {
            let c = Config::from_toml_str(text, "x.toml").unwrap();
            assert_eq!(c.minimizer.relaxation, want);
            // The canonical text round-trips the choice.
            let again = Config::from_toml_str(&c.to_toml(), "canonical").unwrap();
            assert_eq!(again.minimizer.relaxation, want);
            assert!(c
                .to_toml()
                .contains(&format!("relaxation = \"{}\"", want.name())));
        }
        let (key, message) = config_error("[minimizer]\nrelaxation = \"newton\"");
        assert_eq!(key, "[minimizer] relaxation");
        assert!(
            message.contains("branch") && message.contains("fire"),
            "{message}"
        );
        for removed in ["continuation = true", "continuation_unchecked = false"] {
            let (key, message) = config_error(&format!("[minimizer]\n{removed}"));
            let name = removed.split(' ').next().unwrap();
            assert_eq!(key, format!("[minimizer] {name}"));
            assert!(message.contains("relaxation"), "{message}");
        }
        let (key, message) = config_error("[minimizer]\ncheck_invariants = false");
        assert_eq!(key, "[minimizer] check_invariants");
        assert!(message.contains("\"fire\""), "{message}");
        let fire = "[minimizer]\nrelaxation = \"fire\"\ncheck_invariants = false";
        assert!(
            !Config::from_toml_str(fire, "x.toml")
                .unwrap()
                .minimizer
                .check_invariants
        );
    }

    /// (key, message) of the error a config text gets.
    fn config_error(text: &str) -> (String, String) {
        let e = Config::from_toml_str(text, "x.toml").expect_err("refused");
        (e.key, e.message)
    }
}
