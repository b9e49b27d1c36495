//! `simulate(&Config, &Task) -> Result<TaskResult, SimError>`: the whole physics of one task,
//! pure and deterministic (no MPI, no files, no clock). Builds the initial state from the seed
//! (§4), the pattern (AQRD, §7), runs the ramp and T cycles (§8) and measures (§9). What a task
//! and its protocol are (step, K, driving mode) is `task`'s; this module owns the result.

use crate::config::Config;
use crate::drive::field::WhiteNoise;
use crate::drive::step::{minimization_error, step_error, Mode};
use crate::drive::{Driver, Pattern, Schedule, StepRecord};
use crate::error::{SimError, Termination};
use crate::measure::drops::{stress_drops, StressDrop};
use crate::measure::loops::{measure_cycle, LoopMeasures};
use crate::measure::memory::{lock, msd_per_cycle, msd_two_cycles, Lock};
use crate::measure::moduli::{linear_response, LinearResponse, SolveOptions};
use crate::minimize::Fire;
use crate::model::structure::rattlers;
use crate::model::{ForceField, Packing};
use crate::rng::{stream, Stream};
use crate::task::{Protocol, Task};
use serde::{Deserialize, Serialize};
use std::sync::atomic::AtomicBool;

/// State variables of one configuration.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StateSummary {
    /// U/N (E).
    pub energy_per_particle: f64,
    /// Pressure p (§6; E/d²).
    pub pressure: f64,
    /// Shear stress σ (§6; E/d²), whatever the protocol.
    pub shear_stress: f64,
    /// Number of contacts (pairs with ε > 0).
    pub contacts: usize,
    /// Number of rattlers (§2).
    pub rattlers: usize,
    /// max_i |F_i| of the configuration (full force, not projected).
    pub max_force: f64,
}

/// Per-step records (row 0 is the initial state, then one row per step).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Curve {
    /// γ (AQS) or γ̃ (AQRD).
    pub strain: Vec<f64>,
    /// σ (AQS) or σ̃ (AQRD).
    pub stress: Vec<f64>,
    /// Energy U of the relaxed state (E).
    pub energy: Vec<f64>,
    /// Work done by the drive in each step, W = U(affine state) − U(previous step) (0 in row 0;
    /// docs/physics.md §12, `drive::step`).
    pub work: Vec<f64>,
    /// Force evaluations of each step's relaxation (clamped to u32).
    pub iterations: Vec<u32>,
}

impl Curve {
    /// The f64 column of a name in [`crate::store::schema::CURVE_F64`].
    pub fn column(&self, name: &str) -> &[f64] {
        match name {
            "strain" => &self.strain,
            "stress" => &self.stress,
            "energy" => &self.energy,
            "work" => &self.work,
            _ => panic!("no curve column {name}"),
        }
    }

    fn push(&mut self, r: &StepRecord) {
        self.strain.push(r.strain);
        self.stress.push(r.stress);
        self.energy.push(r.energy);
        self.work.push(r.work);
        self.iterations
            .push(r.iterations.min(u32::MAX as u64) as u32);
    }
}

/// Everything a task measures (§9). Deterministic: equal inputs give bit-identical values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskResult {
    /// The task that was run.
    pub task: Task,
    /// Number of particles N.
    pub n: usize,
    /// Box side L (d).
    pub box_l: f64,
    /// Number of cycles T after the ramp.
    pub cycles: usize,
    /// K = A/Δ.
    pub steps_per_amplitude: usize,
    /// The amplitude in strain units: γmax (AQS) or γ̃max (AQRD).
    pub strain_amplitude: f64,
    /// At the initial state (§4), before driving.
    pub initial: StateSummary,
    /// At the last snapshot (end of cycle T, +A).
    pub end: StateSummary,
    /// Linear response of the initial state (NaN entries where not computed).
    pub response0: LinearResponse,
    /// Linear response at the last snapshot.
    pub response_end: LinearResponse,
    /// Loop measures of the last cycle (σ̃, γ̃ for AQRD).
    pub last_cycle: LoopMeasures,
    /// MSD(t, t−1) for t = 1..T.
    pub msd: Vec<f64>,
    /// MSD(t, t−2) for t = 1..T (NaN for t = 1).
    pub msd2: Vec<f64>,
    /// When the packing locked into its limit cycle, and its period (§9).
    pub lock: Lock,
    /// Stress drops of the last cycle (step index counted from the cycle's start point).
    pub drops: Vec<StressDrop>,
    /// FIRE iterations of the quench to the initial state.
    pub quench_iterations: u64,
    /// FIRE iterations (force evaluations) of all driving steps.
    pub fire_iterations: u64,
    /// Hessian-vector products of the Newton polish over all driving steps (0 without polish).
    pub hessian_products: u64,
    /// Driving steps accepted from the continued branch (`relaxation = "branch"`, §12).
    pub steps_continued: u64,
    /// Of those, the steps whose branch was followed in sub-steps of the increment. Not stored
    /// in the sweep file; `memsweep run` prints it.
    pub steps_substepped: u64,
    /// Events: driving steps where the branch ended (`branch`), relaxed by FIRE from the affine
    /// state and the Newton polish (0 under `relaxation = "fire"`).
    pub events: u64,
    /// Events whose result violated an invariant (§12) and were redone by plain FIRE.
    pub steps_redone: u64,
    /// LDLᵀ factorizations of the Hessian over the task's driving steps (minimum checks, the
    /// corrector's and the polish's).
    pub factorizations: u64,
    /// Largest residual max|F| over all steps (projected for AQRD).
    pub max_residual_force: f64,
    /// Per-step curve (empty if `[record] curve = false`).
    pub curve: Curve,
    /// Real positions of the initial state, wrapped (empty if `[record] snapshots = false`).
    pub initial_positions: Vec<[f64; 2]>,
    /// Real positions, wrapped, at the end of the ramp (0) and of each cycle (1..T); at strain
    /// +γmax for AQS (empty if `[record] snapshots = false`).
    pub snapshots: Vec<Vec<[f64; 2]>>,
    /// Radii (empty if `[record] snapshots = false`).
    pub radius: Vec<f64>,
}

impl TaskResult {
    /// The task's quasistatic steps, K(1 + 4T) (`drive::cycle::task_steps`).
    pub fn steps(&self) -> usize {
        crate::drive::cycle::task_steps(self.steps_per_amplitude, self.cycles) as usize
    }

    /// μ₀ of the task's own protocol.
    pub fn mu0(&self) -> f64 {
        match self.task.protocol {
            Protocol::Aqs => self.response0.mu_aqs,
            Protocol::Aqrd => self.response0.mu_aqrd,
        }
    }
    /// μ at the last snapshot, of the task's protocol.
    pub fn mu_end(&self) -> f64 {
        match self.task.protocol {
            Protocol::Aqs => self.response_end.mu_aqs,
            Protocol::Aqrd => self.response_end.mu_aqrd,
        }
    }
    /// 𝔉 of the task's driving pattern at the initial state (the affine pattern for AQS).
    pub fn pattern_variance0(&self) -> f64 {
        match self.task.protocol {
            Protocol::Aqs => self.response0.pattern_variance_aqs,
            Protocol::Aqrd => self.response0.pattern_variance,
        }
    }
    /// 𝔉 of the task's driving pattern at the last snapshot.
    pub fn pattern_variance_end(&self) -> f64 {
        match self.task.protocol {
            Protocol::Aqs => self.response_end.pattern_variance_aqs,
            Protocol::Aqrd => self.response_end.pattern_variance,
        }
    }
}

/// Options that do not change a result: a stop flag (SIGTERM), a progress callback, and an
/// explicit initial configuration (`memsweep run --initial`).
#[derive(Default)]
pub struct RunOptions<'a> {
    /// Stops the task (as [`SimError::Interrupted`]) once set.
    pub stop: Option<&'a AtomicBool>,
    /// Called after every driving step with (steps done, total steps).
    pub progress: Option<&'a dyn Fn(usize, usize)>,
    /// A state to drive instead of the seed's quench (minimized first if max|F| ≥ ftol, §4).
    pub initial: Option<Packing>,
}

/// The inherent state of a seed (§4): uniform random positions from the packing stream, then
/// FIRE at fixed box to ftol. Returns the state and the quench's iterations.
pub fn initial_state(
    config: &Config,
    job_seed: u64,
    seed: u64,
    stop: Option<&AtomicBool>,
) -> Result<(Packing, u64), SimError> {
    let start = {
        let mut rng = stream(job_seed, seed, Stream::Packing);
        Packing::random(config.system.n, config.system.phi, &mut rng)
    };
    let mut ff = crate::input::force_field(config);
    quench(
        config,
        start,
        &mut ff,
        stop,
        "the quench to the initial state",
    )
}

/// Plain FIRE at fixed box from `start` to ftol with the quench's iteration budget (§4),
/// whatever the step definition, so that every protocol and definition starts from the same
/// state; checked to be a minimum when `check_invariants` is on (§12). Returns the state and
/// the iterations; `stage` names it in errors.
fn quench(
    config: &Config,
    start: Packing,
    ff: &mut ForceField,
    stop: Option<&AtomicBool>,
    stage: &str,
) -> Result<(Packing, u64), SimError> {
    let mut fire = Fire::new(crate::input::quench_params(config));
    let mut p = start;
    let stats = fire.minimize(&mut p, ff, None, stop);
    if stats.termination != Termination::Converged {
        return Err(minimization_error(stage, 0, &stats, config.minimizer.ftol));
    }
    if config.minimizer.check_invariants && !is_minimum(&p, ff) {
        return Err(SimError::Invariant {
            stage: stage.into(),
            step: 0,
            what: "the quenched state is not a minimum (a saddle or a singular Hessian)".into(),
        });
    }
    Ok((p, stats.iterations))
}

/// Whether `p` is a local minimum (Sylvester inertia of its Hessian, `minimize::stability`).
fn is_minimum(p: &Packing, ff: &mut ForceField) -> bool {
    crate::minimize::stability::stability(p, ff, None).is_some_and(|s| s.minimum)
}

/// The pattern of an AQRD task on its initial state (§7).
pub fn task_pattern(
    config: &Config,
    task: &Task,
    initial: &Packing,
    ff: &mut ForceField,
) -> Pattern {
    let xi = task.xi.expect("AQRD tasks carry ξ");
    let m = crate::drive::field::grid_size(config.drive.field_grid, initial.box_l);
    let mut rng = stream(task.job_seed, task.seed, Stream::FieldNoise);
    let noise = WhiteNoise::draw(m, &mut rng);
    let contacts = ff.contacts(initial);
    let rattler = rattlers(initial.n(), &contacts);
    let positions = initial.real_positions_wrapped();
    Pattern::generate(&noise, initial.box_l, xi, &positions, &rattler)
}

fn summarize_state(p: &Packing, ff: &mut ForceField) -> StateSummary {
    let mut fx = vec![0.0; p.n()];
    let mut fy = vec![0.0; p.n()];
    let ev = ff.compute(p, &mut fx, &mut fy);
    let contacts = ff.contacts(p);
    let r = rattlers(p.n(), &contacts);
    let max_force =
        crate::model::sums::sticky_max(fx.iter().zip(&fy).map(|(a, b)| a * a + b * b)).sqrt();
    StateSummary {
        energy_per_particle: ev.energy / p.n() as f64,
        pressure: ev.pressure(p.box_l),
        shear_stress: ev.shear_stress(p.box_l),
        contacts: ev.contacts,
        rattlers: r.iter().filter(|&&b| b).count(),
        max_force,
    }
}

/// Linear response of a state; NaN entries where it is disabled or cannot be solved (a solver
/// that does not reach its tolerance must not cost the task's loop and memory data).
fn response(
    config: &Config,
    p: &Packing,
    ff: &mut ForceField,
    pattern: Option<&Pattern>,
) -> LinearResponse {
    solve_response(config, p, ff, pattern).unwrap_or_else(|_| LinearResponse::unavailable())
}

fn solve_response(
    config: &Config,
    p: &Packing,
    ff: &mut ForceField,
    pattern: Option<&Pattern>,
) -> Result<LinearResponse, SimError> {
    if !config.moduli.enabled {
        return Ok(LinearResponse::unavailable());
    }
    let contacts = ff.contacts(p);
    let opts = SolveOptions {
        rtol: config.moduli.cg_rtol,
        max_iterations: config.moduli.cg_max_iterations,
    };
    linear_response(
        ff.potential,
        p,
        &contacts,
        pattern.map(|c| (&c.cx[..], &c.cy[..])),
        opts,
    )
}

/// Runs one task (pure and deterministic).
pub fn simulate(config: &Config, task: &Task) -> Result<TaskResult, SimError> {
    simulate_with(config, task, RunOptions::default())
}

/// [`simulate`] with a stop flag, progress callback or explicit initial state.
pub fn simulate_with(
    config: &Config,
    task: &Task,
    opts: RunOptions<'_>,
) -> Result<TaskResult, SimError> {
    let RunOptions {
        stop,
        progress,
        initial: given,
    } = opts;
    let k = task_steps_per_amplitude(config, task)?;
    let schedule = Schedule::new(k, config.drive.cycles);
    let (start, mut driver) = prepare(config, task, given, stop)?;
    let run = drive(config, &mut driver, &schedule, stop, progress)?;
    let measures = measure_end(config, &schedule, &run, &start);
    Ok(finish(
        config, task, &schedule, start, &driver, run, measures,
    ))
}

/// The task's K = A/Δ (`Task::steps_per_amplitude`), after checking the task's inputs (a whole
/// number of steps per amplitude; ξ > 0 for AQRD).
fn task_steps_per_amplitude(config: &Config, task: &Task) -> Result<usize, SimError> {
    let k = task
        .steps_per_amplitude(config)
        .map_err(|m| SimError::Input(format!("task {}: amplitude {m}", task.id)))?;
    if task.protocol == Protocol::Aqrd && !task.xi.is_some_and(|x| x.is_finite() && x > 0.0) {
        return Err(SimError::Input(format!(
            "task {}: AQRD needs ξ > 0 (got {:?})",
            task.id, task.xi
        )));
    }
    Ok(k)
}

/// A task's initial state (§4) and what is measured on it before driving.
struct Start {
    initial: Packing,
    quench_iterations: u64,
    summary: StateSummary,
    /// The AQRD pattern (None for AQS).
    pattern: Option<Pattern>,
    response0: LinearResponse,
}

/// Sets a task up (§4): its initial state, the state's summary, the driving mode and pattern,
/// the initial linear response, and the driver that runs the ramp and cycles from it.
fn prepare(
    config: &Config,
    task: &Task,
    given: Option<Packing>,
    stop: Option<&AtomicBool>,
) -> Result<(Start, Driver), SimError> {
    // §4: the initial state (seeded quench, or a given configuration minimized if needed).
    let mut ff = crate::input::force_field(config);
    let (initial, quench_iterations) = match given {
        Some(p) => quench(
            config,
            p,
            &mut ff,
            stop,
            "the minimization of the given initial state",
        )?,
        None => initial_state(config, task.job_seed, task.seed, stop)?,
    };
    if task.protocol == Protocol::Aqrd && initial.strain != 0.0 {
        return Err(SimError::Input(format!(
            "task {}: AQRD runs in the unsheared periodic box (§3), but the initial state has γ = {}",
            task.id, initial.strain
        )));
    }
    let summary = summarize_state(&initial, &mut ff);
    let (mode, pattern) = driving_mode(config, task, &initial, &mut ff);
    let response0 = response(config, &initial, &mut ff, pattern.as_ref());
    let driver = crate::input::driver(config, initial.clone(), mode);
    let start = Start {
        initial,
        quench_iterations,
        summary,
        pattern,
        response0,
    };
    Ok((start, driver))
}

/// The driving mode of a task from its initial state (`Protocol::mode`), and its pattern (AQRD,
/// §7; None for AQS).
fn driving_mode(
    config: &Config,
    task: &Task,
    initial: &Packing,
    ff: &mut ForceField,
) -> (Mode, Option<Pattern>) {
    let pattern =
        (task.protocol == Protocol::Aqrd).then(|| task_pattern(config, task, initial, ff));
    let mode = task.protocol.mode(config, initial, pattern.clone());
    (mode, pattern)
}

/// What the ramp and cycles record (§8): the curve, the snapshots and the totals over all steps.
struct DriveRun {
    curve: Curve,
    snapshots: Vec<Packing>,
    fire_iterations: u64,
    hessian_products: u64,
    max_residual: f64,
}

/// Runs the ramp and cycles (§8): relaxes the initial state, then takes every step of the
/// schedule, recording each step and a snapshot at the end of the ramp and of each cycle.
fn drive(
    config: &Config,
    driver: &mut Driver,
    schedule: &Schedule,
    stop: Option<&AtomicBool>,
    progress: Option<&dyn Fn(usize, usize)>,
) -> Result<DriveRun, SimError> {
    let ftol = config.minimizer.ftol;
    let mut curve = Curve::default();
    let first = driver
        .relax(stop)
        .map_err(|s| step_error("the initial state", 0, &s, ftol))?;
    curve.push(&first);
    let mut snapshots: Vec<Packing> = Vec::with_capacity(schedule.cycles + 1);
    let mut fire_iterations = 0u64;
    let mut hessian_products = 0u64;
    let mut max_residual = first.max_force;
    let total = schedule.total_steps();
    for s in 1..=total {
        let rec = driver
            .step_to(schedule.position(s), stop)
            .map_err(|st| step_error("a driving step", s, &st, ftol))?;
        fire_iterations += rec.iterations;
        hessian_products += rec.hessian_products;
        max_residual = crate::model::sums::max_sticky(max_residual, rec.max_force);
        curve.push(&rec);
        if schedule.snapshot_index(s).is_some() {
            snapshots.push(driver.packing.clone());
        }
        if let Some(cb) = progress {
            cb(s, total);
        }
    }
    Ok(DriveRun {
        curve,
        snapshots,
        fire_iterations,
        hessian_products,
        max_residual,
    })
}

/// The measures of a driven task (§9).
struct EndMeasures {
    last_cycle: LoopMeasures,
    drops: Vec<StressDrop>,
    msd: Vec<f64>,
    msd2: Vec<f64>,
    lock: Lock,
    end: StateSummary,
    response_end: LinearResponse,
}

/// §9: the last cycle's loop and stress drops, the MSDs between snapshots and the lock, and the
/// state and linear response at the last snapshot.
fn measure_end(config: &Config, schedule: &Schedule, run: &DriveRun, start: &Start) -> EndMeasures {
    let (n, box_l) = (start.initial.n(), start.initial.box_l);
    let curve = &run.curve;
    let snapshots = &run.snapshots;
    let (a, b) = schedule.cycle_points(schedule.cycles);
    let last_cycle = measure_cycle(&curve.strain[a..=b], &curve.stress[a..=b]);
    let drop_threshold = config.record.drop_threshold.unwrap_or_else(|| {
        crate::measure::drops::default_threshold(config.minimizer.ftol, n, box_l)
    });
    let drops = stress_drops(&curve.strain[a..=b], &curve.stress[a..=b], drop_threshold);
    let msd = msd_per_cycle(snapshots);
    let msd2 = msd_two_cycles(snapshots);
    let lock = lock(&msd, &msd2);
    let last = snapshots.last().expect("at least one cycle").clone();
    let mut ff_end = crate::input::force_field(config);
    let end = summarize_state(&last, &mut ff_end);
    let response_end = response(config, &last, &mut ff_end, start.pattern.as_ref());
    EndMeasures {
        last_cycle,
        drops,
        msd,
        msd2,
        lock,
        end,
        response_end,
    }
}

/// The task's result from its start, run and measures, keeping the curve and positions only
/// where `[record]` asks for them.
fn finish(
    config: &Config,
    task: &Task,
    schedule: &Schedule,
    start: Start,
    driver: &Driver,
    run: DriveRun,
    m: EndMeasures,
) -> TaskResult {
    let k = schedule.k;
    let initial = start.initial;
    let record_snapshots = config.record.snapshots;
    TaskResult {
        task: *task,
        n: initial.n(),
        box_l: initial.box_l,
        cycles: schedule.cycles,
        steps_per_amplitude: k,
        strain_amplitude: driver.strain_of(k as i64) - driver.strain_of(0),
        initial: start.summary,
        end: m.end,
        response0: start.response0,
        response_end: m.response_end,
        last_cycle: m.last_cycle,
        msd: m.msd,
        msd2: m.msd2,
        lock: m.lock,
        drops: m.drops,
        quench_iterations: start.quench_iterations,
        fire_iterations: run.fire_iterations,
        hessian_products: run.hessian_products,
        steps_continued: driver.counts().continued,
        steps_substepped: driver.counts().substepped,
        events: driver.counts().events,
        steps_redone: driver.counts().redone,
        factorizations: driver.factorizations(),
        max_residual_force: run.max_residual,
        curve: if config.record.curve {
            run.curve
        } else {
            Curve::default()
        },
        initial_positions: if record_snapshots {
            initial.real_positions_wrapped()
        } else {
            Vec::new()
        },
        snapshots: if record_snapshots {
            run.snapshots
                .iter()
                .map(|p| p.real_positions_wrapped())
                .collect()
        } else {
            Vec::new()
        },
        radius: if record_snapshots {
            initial.radius.clone()
        } else {
            Vec::new()
        },
    }
}

/// Estimated peak memory of one task ([`task_memory`]), in bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TaskMemory {
    /// Packing, forces, FIRE state, neighbor and cell lists, field (≈ 1 KiB per particle).
    pub working_set: u64,
    /// The T + 1 snapshots (24 B per particle each; 56 B with `[record] snapshots`).
    pub snapshots: u64,
    /// The per-step curve (28 B per step).
    pub curve: u64,
}

impl TaskMemory {
    /// The sum of the three (saturating).
    pub fn total(&self) -> u64 {
        self.working_set
            .saturating_add(self.snapshots)
            .saturating_add(self.curve)
    }
}

/// A lower bound on the memory one task of K steps per amplitude holds at its peak, in
/// bytes: the working set (≈ 1 KiB per particle: packing, forces, FIRE state, neighbor and
/// cell lists, field), the T + 1 snapshots kept for the MSD (24 B per particle each), their
/// recorded copy and write buffer when `[record] snapshots` (32 B per particle each), and the
/// per-step curve, which is always kept for the last-cycle measures (28 B per step).
pub fn task_memory(config: &Config, k: usize) -> TaskMemory {
    let n = config.system.n as u128;
    let snaps = config.drive.cycles as u128 + 1;
    let steps = 1 + crate::drive::cycle::task_steps(k, config.drive.cycles);
    let per_snapshot = if config.record.snapshots { 24 + 32 } else { 24 };
    let clamp = |b: u128| b.min(u64::MAX as u128) as u64;
    TaskMemory {
        working_set: clamp(1024 * n),
        snapshots: clamp(per_snapshot * n * snaps),
        curve: clamp(28 * steps),
    }
}
