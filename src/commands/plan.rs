//! `memsweep plan JOB [--json]`: task count, total quasistatic steps and the estimated
//! core-hours, from a cost per step measured on this machine (`--measure`), the whole-task costs
//! of an earlier sweep file of the same N (`--calibrate FILE.h5`), or the recorded one.
//!
//! The numbers are gathered once ([`PlanReport`]) and printed as text, or with `--json` as one
//! JSON object on stdout (for scripts, e.g. `slurm/submit-array.sh`), with the same numbers:
//!
//! | key | value |
//! |---|---|
//! | `job`, `source` | the job's name and where it was read from |
//! | `tasks`, `tasks_aqs`, `tasks_aqrd` | task counts |
//! | `n`, `cycles` | N and T |
//! | `steps` | Σ quasistatic steps over the tasks |
//! | `longest_task_steps` | the most steps of a task |
//! | `longest_task_hours` | the longest estimated time of a task, in hours on one core (a shard's walltime must hold it) |
//! | `cost_per_step_ms` | `{aqs, aqrd}`: the mean cost of a step of each protocol in ms (0 for a protocol without tasks) |
//! | `cost_source` | where the costs come from (recorded, measured here, calibrated on a file) |
//! | `core_hours` | the estimate, Σ over tasks of steps × cost per step |
//! | `core_hours_note` | what the estimate includes besides the steps |
//! | `output_bytes` | the size of the sweep file |
//! | `memory_per_task_bytes` | the lower bound of the largest task's peak memory |
//! | `memory_available_bytes` | `MemAvailable` of this machine (null where unknown) |
//! | `warnings` | the job's physics warnings, as text |

use super::CommandError;
use crate::config::Relaxation;
use crate::error::InputError;
use crate::sweep::job::LoadedJob;
use crate::task::Protocol;
use std::fmt::Write as _;

/// Recorded cost of one AQS step per particle under `relaxation = "fire"` (plain FIRE, invariant
/// checks on), in microseconds on one core: whole tasks of the calibration job
/// `bench/calibration/fire-job.toml` at N = 2048 (quench and moduli included), divided by their
/// steps and N; BENCHMARKS.md ("What the study costs") gives the machine and how to measure it
/// again. Scaled linearly in N, which underestimates larger N (the cost grows faster:
/// docs/performance.md, "What a task costs"). Used without `--measure` or `--calibrate`.
pub const RECORDED_US_PER_PARTICLE_AQS_STEP_FIRE: f64 = 17.05;
/// The same for one AQRD step (the calibration job's AQRD tasks).
pub const RECORDED_US_PER_PARTICLE_AQRD_STEP_FIRE: f64 = 19.88;
/// The same under `relaxation = "branch"` (the study's default): the same tasks in
/// `bench/calibration/branch-job.toml`.
pub const RECORDED_US_PER_PARTICLE_AQS_STEP_BRANCH: f64 = 6.75;
/// The same for one AQRD step under `relaxation = "branch"`.
pub const RECORDED_US_PER_PARTICLE_AQRD_STEP_BRANCH: f64 = 5.42;

/// Cost of one quasistatic step at a job's N, per protocol, in milliseconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepCost {
    /// One AQS step, in ms.
    pub aqs_ms: f64,
    /// One AQRD step, in ms.
    pub aqrd_ms: f64,
}

impl StepCost {
    /// The recorded costs of `config`'s step definition, scaled linearly to its N.
    pub fn recorded(config: &crate::Config) -> StepCost {
        let ms = |us: f64| us * config.system.n as f64 / 1000.0;
        let (aqs, aqrd) = recorded_us(config.minimizer.relaxation);
        StepCost {
            aqs_ms: ms(aqs),
            aqrd_ms: ms(aqrd),
        }
    }

    /// The cost of a step of task `t`.
    fn of(&self, t: &crate::task::Task) -> f64 {
        match t.protocol {
            Protocol::Aqs => self.aqs_ms,
            Protocol::Aqrd => self.aqrd_ms,
        }
    }
}

/// The recorded µs per particle per (AQS, AQRD) step of a step definition.
fn recorded_us(relaxation: Relaxation) -> (f64, f64) {
    match relaxation {
        Relaxation::Branch => (
            RECORDED_US_PER_PARTICLE_AQS_STEP_BRANCH,
            RECORDED_US_PER_PARTICLE_AQRD_STEP_BRANCH,
        ),
        Relaxation::Fire => (
            RECORDED_US_PER_PARTICLE_AQS_STEP_FIRE,
            RECORDED_US_PER_PARTICLE_AQRD_STEP_FIRE,
        ),
    }
}

/// Every number `plan` prints, and the text.
pub struct PlanReport {
    /// The job's name.
    pub job: String,
    /// Where the job was read from.
    pub source: String,
    /// Tasks of the job.
    pub tasks: usize,
    /// Of them AQS (the others are AQRD).
    pub tasks_aqs: usize,
    /// Particles N.
    pub n: usize,
    /// Cycles T.
    pub cycles: usize,
    /// Σ quasistatic steps over the tasks.
    pub steps: u64,
    /// The most steps of a task.
    pub longest_task_steps: u64,
    /// The longest estimated time of a task, in hours on one core.
    pub longest_task_hours: f64,
    /// The estimate: Σ over tasks of steps × cost per step, in hours on one core.
    pub core_hours: f64,
    /// Mean cost of a step per protocol (0 for a protocol without tasks).
    pub cost: StepCost,
    /// Where the costs come from (recorded, measured here, calibrated on a file), in words.
    pub cost_source: String,
    /// What the estimate includes besides the steps.
    pub core_hours_note: String,
    /// Size of the sweep file, in bytes.
    pub output_bytes: u64,
    /// Lower bound of the largest task's peak memory, in bytes.
    pub memory_per_task_bytes: u64,
    /// `MemAvailable` of this machine, in bytes (None where unknown).
    pub memory_available_bytes: Option<u64>,
    /// The job's physics warnings, as text.
    pub warnings: Vec<String>,
    /// The plan as printed without `--json`.
    pub text: String,
}

impl PlanReport {
    /// The plan as one JSON object (keys in the module doc).
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "job": self.job,
            "source": self.source,
            "tasks": self.tasks,
            "tasks_aqs": self.tasks_aqs,
            "tasks_aqrd": self.tasks - self.tasks_aqs,
            "n": self.n,
            "cycles": self.cycles,
            "steps": self.steps,
            "longest_task_steps": self.longest_task_steps,
            "longest_task_hours": self.longest_task_hours,
            "cost_per_step_ms": {"aqs": self.cost.aqs_ms, "aqrd": self.cost.aqrd_ms},
            "cost_source": self.cost_source,
            "core_hours": self.core_hours,
            "core_hours_note": self.core_hours_note,
            "output_bytes": self.output_bytes,
            "memory_per_task_bytes": self.memory_per_task_bytes,
            "memory_available_bytes": self.memory_available_bytes,
            "warnings": self.warnings,
        })
    }
}

/// Arguments of `memsweep plan`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlanArgs {
    /// Job file; default: the embedded quick job.
    pub job: Option<std::path::PathBuf>,
    /// Measure the cost per step on this machine (a short run at the job's N).
    #[arg(long, conflicts_with = "calibrate")]
    pub measure: bool,
    /// Price each task by the wall time per step of the finished tasks of an earlier sweep file
    /// of the job's N (whole tasks: quench, plastic events and moduli included), matched by
    /// protocol, ξ and amplitude.
    #[arg(long, value_name = "FILE.h5")]
    pub calibrate: Option<std::path::PathBuf>,
    /// Print one JSON object instead of the text, with the same numbers.
    ///
    /// Keys: job, source, tasks, tasks_aqs, tasks_aqrd, n, cycles, steps, longest_task_steps,
    /// longest_task_hours, cost_per_step_ms {aqs, aqrd}, cost_source, core_hours,
    /// core_hours_note, output_bytes, memory_per_task_bytes, memory_available_bytes (null where
    /// unknown), warnings `[text]`.
    #[arg(long)]
    pub json: bool,
}

/// `memsweep plan`: loads the job, measures if asked, prints the plan.
pub fn cli(args: &PlanArgs) -> Result<(), CommandError> {
    let job = crate::sweep::job::load_job(args.job.as_deref())?;
    let report = if let Some(file) = &args.calibrate {
        let cal = Calibration::from_file(file, job.config.system.n)?;
        plan_calibrated(&job, &cal)?
    } else if args.measure {
        let (m, s) = measure(&job)?;
        plan(&job, Some(m), &s)?
    } else {
        plan(&job, None, "")?
    };
    if args.json {
        println!("{}", report.json());
    } else {
        print!("{}", report.text);
    }
    Ok(())
}

/// The plan of a job: tasks, steps, estimated core-hours, output size and memory per task.
/// `cost` is the cost of one step at this job's N (measured), or None for the recorded one.
/// Core-hours = Σ over tasks of (steps × cost per step of its protocol).
pub fn plan(
    job: &LoadedJob,
    cost: Option<StepCost>,
    source: &str,
) -> Result<PlanReport, CommandError> {
    let n = job.config.system.n;
    let (cost, how) = match cost {
        Some(c) => (c, source.to_string()),
        None => {
            let r = job.config.minimizer.relaxation;
            let (aqs, aqrd) = recorded_us(r);
            let how = format!("recorded {aqs} / {aqrd} µs per particle per AQS / AQRD step with relaxation = \"{}\" (whole tasks of a calibration job at N = 2048 on the development VM), scaled linearly to N = {n}; run with --measure or --calibrate for this machine", r.name());
            (StepCost::recorded(&job.config), how)
        }
    };
    let ms: Vec<f64> = job.tasks.iter().map(|t| cost.of(t)).collect();
    Ok(plan_text(
        job,
        &ms,
        &how,
        "+ one quench and two moduli per task",
    ))
}

/// The plan priced by [`Calibration`]: each task at the wall time per step of its match.
pub fn plan_calibrated(job: &LoadedJob, cal: &Calibration) -> Result<PlanReport, CommandError> {
    let mut ms = Vec::with_capacity(job.tasks.len());
    let mut exact = 0usize;
    for t in &job.tasks {
        let (c, is_exact) = cal.ms_per_step(t).ok_or_else(|| {
            InputError::new(
                cal.path.clone(),
                "--calibrate",
                format!(
                    "has no finished {} task to price the job's {} tasks by; calibrate on a sweep that ran both protocols",
                    t.protocol.name().to_uppercase(),
                    t.protocol.name().to_uppercase()
                ),
            )
        })?;
        exact += usize::from(is_exact);
        ms.push(c);
    }
    let how = format!(
        "calibrated on {}: wall time per step of its {} finished tasks; {exact} of the job's {} tasks matched by protocol, ξ and amplitude, the others by the nearest amplitude of their ξ (log scale) or their protocol's mean",
        cal.path,
        cal.rows,
        job.tasks.len()
    );
    Ok(plan_text(
        job,
        &ms,
        &how,
        "whole tasks: quench and moduli included",
    ))
}

/// The plan's figures and text from the cost per step `ms[i]` of each task.
fn plan_text(job: &LoadedJob, ms: &[f64], how: &str, extra: &str) -> PlanReport {
    let task_ms: Vec<f64> = (0..job.tasks.len())
        .map(|i| job.steps(i) as f64 * ms[i])
        .collect();
    let core_hours = task_ms.iter().sum::<f64>() / 1000.0 / 3600.0;
    let mean_of = |p: Protocol| {
        let (mut t, mut st) = (0.0, 0u64);
        for i in (0..job.tasks.len()).filter(|&i| job.tasks[i].protocol == p) {
            t += task_ms[i];
            st += job.steps(i);
        }
        if st == 0 {
            0.0
        } else {
            t / st as f64
        }
    };
    let k_max = (0..job.tasks.len()).map(|i| job.k(i)).max().unwrap_or(0);
    let mut report = PlanReport {
        job: job.name.clone(),
        source: job.source.clone(),
        tasks: job.tasks.len(),
        tasks_aqs: job
            .tasks
            .iter()
            .filter(|t| t.protocol == Protocol::Aqs)
            .count(),
        n: job.config.system.n,
        cycles: job.config.drive.cycles,
        steps: job.total_steps(),
        longest_task_steps: (0..job.tasks.len())
            .map(|i| job.steps(i))
            .max()
            .unwrap_or(0),
        longest_task_hours: task_ms.iter().fold(0.0, |a: f64, &b| a.max(b)) / 1000.0 / 3600.0,
        core_hours,
        cost: StepCost {
            aqs_ms: mean_of(Protocol::Aqs),
            aqrd_ms: mean_of(Protocol::Aqrd),
        },
        cost_source: how.to_string(),
        core_hours_note: extra.to_string(),
        output_bytes: job.layout(None).bytes(),
        memory_per_task_bytes: crate::simulate::task_memory(&job.config, k_max).total(),
        memory_available_bytes: crate::commands::available_memory(),
        warnings: job.warnings(),
        text: String::new(),
    };
    report.text = render(&report);
    report
}

/// The text of a plan.
fn render(r: &PlanReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "job '{}' ({}): {} tasks ({} AQS, {} AQRD), N = {}, T = {} cycles",
        r.job,
        r.source,
        r.tasks,
        r.tasks_aqs,
        r.tasks - r.tasks_aqs,
        r.n,
        r.cycles
    );
    let _ = writeln!(
        s,
        "  quasistatic steps: {} ({:.2} M), longest task {} steps; the longest task takes about {:.2} hours on one core",
        r.steps,
        r.steps as f64 / 1e6,
        r.longest_task_steps,
        r.longest_task_hours
    );
    let _ = writeln!(
        s,
        "  cost per step: AQS {:.2} ms, AQRD {:.2} ms ({})",
        r.cost.aqs_ms, r.cost.aqrd_ms, r.cost_source
    );
    let _ = writeln!(
        s,
        "  estimated: {:.1} core-hours ({})",
        r.core_hours, r.core_hours_note
    );
    let _ = writeln!(s, "  output: {:.2} GB", r.output_bytes as f64 / 1e9);
    let here = match r.memory_available_bytes {
        Some(a) if r.memory_per_task_bytes > a => format!(
            "; more than the {} available on this machine: `memsweep sweep` refuses it here",
            crate::commands::human_bytes(a)
        ),
        _ => String::new(),
    };
    let _ = writeln!(
        s,
        "  memory per task: at least {} (largest task){here}",
        crate::commands::human_bytes(r.memory_per_task_bytes)
    );
    for w in &r.warnings {
        let _ = writeln!(s, "  warning: {w}");
    }
    s
}

/// Whole-task costs from an earlier sweep file: per (protocol, ξ, amplitude) group of its done
/// rows, Σ wall seconds and Σ quasistatic steps. A file of another N is refused (the cost per
/// step grows faster than N: docs/performance.md, "What a task costs").
pub struct Calibration {
    /// The file, as given.
    pub path: String,
    /// Done rows used.
    pub rows: usize,
    groups: Vec<CalibrationGroup>,
}

struct CalibrationGroup {
    protocol: Protocol,
    xi: Option<f64>,
    amplitude: f64,
    seconds: f64,
    steps: f64,
}

impl Calibration {
    /// Reads the done rows of `path`, which must hold N = `n`.
    pub fn from_file(path: &std::path::Path, n: usize) -> Result<Calibration, CommandError> {
        let name = path.display().to_string();
        let file = crate::store::SweepFile::open_read(path)?;
        if file.layout.n != n {
            return Err(InputError::new(
                name,
                "--calibrate",
                format!(
                    "holds N = {}, the job has N = {n}; calibrate on a sweep of the job's N",
                    file.layout.n
                ),
            )
            .into());
        }
        let (status, wall) = (file.statuses()?, file.wall_seconds()?);
        let mut groups: Vec<CalibrationGroup> = Vec::new();
        let mut rows = 0;
        for r in (0..status.len()).filter(|&r| status[r] == crate::store::Status::Done) {
            let t = &file.layout.tasks[r];
            if !wall[r].is_finite() {
                continue;
            }
            rows += 1;
            let same = |g: &CalibrationGroup| {
                g.protocol == t.protocol
                    && g.xi.map(f64::to_bits) == t.xi.map(f64::to_bits)
                    && g.amplitude.to_bits() == t.amplitude.to_bits()
            };
            let steps = file.layout.steps(r) as f64;
            match groups.iter_mut().find(|g| same(g)) {
                Some(g) => {
                    g.seconds += wall[r];
                    g.steps += steps;
                }
                None => groups.push(CalibrationGroup {
                    protocol: t.protocol,
                    xi: t.xi,
                    amplitude: t.amplitude,
                    seconds: wall[r],
                    steps,
                }),
            }
        }
        if rows == 0 {
            return Err(InputError::new(
                name,
                "--calibrate",
                "has no finished task to calibrate on",
            )
            .into());
        }
        Ok(Calibration {
            path: name,
            rows,
            groups,
        })
    }

    /// ms per step for task `t`, and whether it matched a group exactly: the group of the same
    /// protocol, ξ and amplitude; else, of the groups of its protocol and ξ, the one of the
    /// nearest amplitude on a log scale; else the mean over its protocol (Σ seconds / Σ steps).
    /// None if the file has no finished task of the protocol.
    pub fn ms_per_step(&self, t: &crate::task::Task) -> Option<(f64, bool)> {
        let ms = |g: &CalibrationGroup| 1000.0 * g.seconds / g.steps;
        let of_xi: Vec<&CalibrationGroup> = self
            .groups
            .iter()
            .filter(|g| {
                g.protocol == t.protocol && g.xi.map(f64::to_bits) == t.xi.map(f64::to_bits)
            })
            .collect();
        if let Some(g) = of_xi
            .iter()
            .find(|g| g.amplitude.to_bits() == t.amplitude.to_bits())
        {
            return Some((ms(g), true));
        }
        let dist = |g: &&&CalibrationGroup| (g.amplitude / t.amplitude).ln().abs();
        if let Some(g) = of_xi.iter().min_by(|a, b| dist(a).total_cmp(&dist(b))) {
            return Some((ms(g), false));
        }
        let (sec, st) = self
            .groups
            .iter()
            .filter(|g| g.protocol == t.protocol)
            .fold((0.0, 0.0), |(a, b), g| (a + g.seconds, b + g.steps));
        (st > 0.0).then(|| (1000.0 * sec / st, false))
    }
}

/// Measures the cost per step of both protocols at the job's config on this machine, from the
/// seed-0 inherent state: 50 steps of Δγ from γ = 0 after 10 warm-up steps, and the same along
/// the pattern of the job's first ξ (ξ = 3.5 for a job without AQRD). Returns (cost,
/// description).
pub fn measure(job: &LoadedJob) -> Result<(StepCost, String), CommandError> {
    let c = &job.config;
    eprintln!(
        "memsweep plan: measuring the cost per step at N = {} (quench, then 60 AQS and 60 AQRD steps) ...",
        c.system.n
    );
    let (p, _) = crate::simulate::initial_state(c, job.job.job_seed, 0, None)?;
    // The seeded state is unsheared: the AQS steps run from γ = 0.
    let (aqs_ms, aqs_it) = time_steps(job, &p, Protocol::Aqs.mode(c, &p, None))?;
    let xi = job.tasks.iter().find_map(|t| t.xi).unwrap_or(3.5);
    let task = crate::task::Task {
        id: 0,
        protocol: Protocol::Aqrd,
        xi: Some(xi),
        amplitude: c.drive.displacement_step,
        seed: 0,
        job_seed: job.job.job_seed,
    };
    let pattern = crate::simulate::task_pattern(c, &task, &p, &mut crate::input::force_field(c));
    let (aqrd_ms, aqrd_it) = time_steps(job, &p, Protocol::Aqrd.mode(c, &p, Some(pattern)))?;
    let how = format!(
        "measured here: 50 steps each at N = {}, relaxation = \"{}\"; force evaluations per step: AQS {aqs_it:.0}, AQRD (ξ = {xi}) {aqrd_it:.0}; elastic steps from the inherent state, so plastic events are underrepresented: --calibrate on a finished sweep prices whole tasks",
        c.system.n,
        c.minimizer.relaxation.name()
    );
    Ok((StepCost { aqs_ms, aqrd_ms }, how))
}

/// ms and force evaluations per step over steps 11..=60 of `mode` from `p`.
fn time_steps(
    job: &LoadedJob,
    p: &crate::model::Packing,
    mode: crate::drive::step::Mode,
) -> Result<(f64, f64), CommandError> {
    use crate::drive::step::step_error;
    let c = &job.config;
    let mut d = crate::input::driver(c, p.clone(), mode);
    let mut t0 = std::time::Instant::now();
    let mut iters = 0u64;
    for s in 1..=60i64 {
        if s == 11 {
            t0 = std::time::Instant::now();
            iters = 0;
        }
        let r = d
            .step_to(s, None)
            .map_err(|st| step_error("the measurement", s as usize, &st, c.minimizer.ftol))?;
        iters += r.iterations;
    }
    Ok((
        t0.elapsed().as_secs_f64() * 1000.0 / 50.0,
        iters as f64 / 50.0,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// Core-hours are Σ steps × cost of the task's protocol: with one protocol priced at 1 ms
    /// and the other free, the estimate is that protocol's step count / 3.6e6, computed
    /// independently from the amplitudes: a task of amplitude A has K = A/Δ steps per quarter
    /// cycle and K(1 + 4T) steps (ramp + T cycles, docs/physics.md §8).
    #[test]
    fn core_hours_sum_each_protocols_steps_at_its_own_cost() {
        let j = LoadedJob::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("jobs/paper.toml"))
            .unwrap();
        let t = j.config.drive.cycles as f64;
        let steps_of = |p: Protocol| -> f64 {
            j.tasks
                .iter()
                .filter(|x| x.protocol == p)
                .map(|x| {
                    let d = match p {
                        Protocol::Aqs => j.config.drive.strain_step,
                        Protocol::Aqrd => j.config.drive.displacement_step,
                    };
                    (x.amplitude / d).round() * (1.0 + 4.0 * t)
                })
                .sum()
        };
        let only_aqs = StepCost {
            aqs_ms: 1.0,
            aqrd_ms: 0.0,
        };
        let only_aqrd = StepCost {
            aqs_ms: 0.0,
            aqrd_ms: 1.0,
        };
        let a = plan(&j, Some(only_aqs), "test").unwrap();
        let b = plan(&j, Some(only_aqrd), "test").unwrap();
        assert!((a.core_hours - steps_of(Protocol::Aqs) / 3.6e6).abs() < 1e-9);
        assert!((b.core_hours - steps_of(Protocol::Aqrd) / 3.6e6).abs() < 1e-9);
        assert_eq!(
            a.steps as f64,
            steps_of(Protocol::Aqs) + steps_of(Protocol::Aqrd)
        );
        assert!(
            a.text.contains("3270 tasks (480 AQS, 2790 AQRD)"),
            "{}",
            a.text
        );
    }

    /// `--json` carries the numbers the text shows; the longest task's hours are the most of
    /// any task's steps × its protocol's cost, computed here independently.
    #[test]
    fn json_has_the_numbers_of_the_text() {
        let j = LoadedJob::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("jobs/paper.toml"))
            .unwrap();
        let p = plan(&j, None, "").unwrap();
        let v = p.json();
        assert_eq!(
            (&v["tasks"], &v["tasks_aqs"], &v["tasks_aqrd"]),
            (&3270.into(), &480.into(), &2790.into())
        );
        assert_eq!((&v["n"], &v["cycles"]), (&2048.into(), &10.into()));
        let f = |k: &str| v[k].as_f64().unwrap();
        let (aqs, aqrd) = (
            v["cost_per_step_ms"]["aqs"].as_f64().unwrap(),
            v["cost_per_step_ms"]["aqrd"].as_f64().unwrap(),
        );
        for shown in [
            "3270 tasks (480 AQS, 2790 AQRD), N = 2048, T = 10 cycles".to_string(),
            format!("quasistatic steps: {} (", v["steps"]),
            format!("longest task {} steps", v["longest_task_steps"]),
            format!("about {:.2} hours on one core", f("longest_task_hours")),
            format!("AQS {aqs:.2} ms, AQRD {aqrd:.2} ms ({}", p.cost_source),
            format!("estimated: {:.1} core-hours", f("core_hours")),
            format!("output: {:.2} GB", f("output_bytes") / 1e9),
            format!(
                "at least {}",
                crate::commands::human_bytes(v["memory_per_task_bytes"].as_u64().unwrap())
            ),
        ] {
            assert!(p.text.contains(&shown), "'{shown}' not in\n{}", p.text);
        }
        let cost = StepCost::recorded(&j.config);
        let longest = (0..j.tasks.len())
            .map(|i| j.steps(i) as f64 * cost.of(&j.tasks[i]) / 3.6e6)
            .fold(0.0, f64::max);
        assert!((f("longest_task_hours") - longest).abs() <= 1e-12 * longest);
        assert_eq!(v["steps"], j.total_steps());
        assert!(v["warnings"].as_array().unwrap().is_empty());
    }

    /// The recorded costs follow the step definition: the branch's for the study preset,
    /// plain FIRE's under `relaxation = "fire"`, each scaled linearly to N.
    #[test]
    fn recorded_costs_follow_the_step_definition() {
        let j = LoadedJob::load(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("jobs/paper.toml"))
            .unwrap();
        let mut c = j.config.clone();
        let n = c.system.n as f64;
        assert_eq!(c.minimizer.relaxation, Relaxation::Branch);
        let branch = StepCost::recorded(&c);
        assert_eq!(
            branch.aqs_ms,
            RECORDED_US_PER_PARTICLE_AQS_STEP_BRANCH * n / 1000.0
        );
        assert_eq!(
            branch.aqrd_ms,
            RECORDED_US_PER_PARTICLE_AQRD_STEP_BRANCH * n / 1000.0
        );
        assert!(plan(&j, None, "")
            .unwrap()
            .text
            .contains("relaxation = \"branch\""));
        c.minimizer.relaxation = Relaxation::Fire;
        c.system.n *= 2;
        let fire = StepCost::recorded(&c);
        assert_eq!(
            fire.aqs_ms,
            RECORDED_US_PER_PARTICLE_AQS_STEP_FIRE * 2.0 * n / 1000.0
        );
        assert_eq!(
            fire.aqrd_ms,
            RECORDED_US_PER_PARTICLE_AQRD_STEP_FIRE * 2.0 * n / 1000.0
        );
    }
}
