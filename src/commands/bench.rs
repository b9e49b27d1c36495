//! `memsweep bench [--config C] [--relaxation R] [--json]`: the hot loops measured on the
//! standard state — the seed-0 inherent state of the config (N = 2048, φ = 0.95 for
//! configs/paper.toml) — at the benchmark tolerance (default ftol = 1e-13):
//! * `ns_per_particle_force`: one force + energy + virial evaluation, per particle, averaged over
//!   the first definition's AQS steps (neighbor-list rebuilds amortized in);
//! * per step definition (`branch` and `fire`, docs/physics.md §12, or the one of
//!   `--relaxation`): `steps` AQS steps of Δγ from the inherent state and `steps` AQRD steps of
//!   Δũ along a ξ = 3.5 pattern, each with its ms per step, force evaluations and Hessian
//!   products per step, steps continued, events, redone steps and factorizations;
//! * `seconds_exact_moduli`: μ_AQS, μ_AQRD, κ, 𝔉 of the inherent state by CG;
//! * `scheduler_tasks_per_second`: the master handing out trivial tasks to one worker under
//!   `mpirun -n 2` (when mpirun is available, else the single-rank path with its local worker
//!   thread). Two ranks because this is a round-trip measurement: with more ranks than cores
//!   the polling ranks preempt each other and the figure measures the OS scheduler instead.

use super::CommandError;
use crate::config::{Config, Relaxation};
use crate::drive::step::step_error;
use crate::drive::{Driver, Pattern};
use crate::measure::moduli::{linear_response, SolveOptions};
use crate::model::{Packing, Potential};
use crate::simulate::{initial_state, task_pattern};
use crate::task::{Protocol, Task};
use serde_json::json;
use std::path::Path;
use std::time::Instant;

/// Arguments of `memsweep bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// Config of the standard state: a preset or a file (default: the paper preset, N = 2048).
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Force tolerance of the benchmark minimizations.
    #[arg(long, default_value_t = 1e-13)]
    pub ftol: f64,
    /// Quasistatic steps per protocol.
    #[arg(long, default_value_t = 200)]
    pub steps: usize,
    /// The step definitions to time: both (branch first), or only `branch` or `fire`.
    #[arg(long)]
    pub relaxation: Option<Relaxation>,
    /// Trivial tasks for the scheduler throughput.
    #[arg(long, default_value_t = 20000)]
    pub scheduler_tasks: usize,
    /// One line of JSON.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of the internal `memsweep bench-scheduler` (run under mpirun by `bench`).
#[derive(Debug, Clone, clap::Args)]
pub struct BenchSchedulerArgs {
    // Trivial tasks the master hands out. No doc comment: clap would print it in
    // `memsweep bench-scheduler --help`.
    #[allow(missing_docs)]
    #[arg(long, default_value_t = 20000)]
    pub tasks: usize,
}

/// `memsweep bench`: measures and prints (text or one line of JSON).
pub fn cli(args: &BenchArgs) -> Result<(), CommandError> {
    bench(args).map(|r| print(&r, args.json))
}

/// The measured figures.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchReport {
    /// The git commit the binary was built from ([`crate::GIT_COMMIT`]).
    pub commit: String,
    /// Particles N of the standard state.
    pub n: usize,
    /// Force tolerance of the minimizations.
    pub ftol: f64,
    /// Quasistatic steps per protocol and step definition.
    pub steps: usize,
    /// One force + energy + virial evaluation in the first definition's AQS steps, in ns per
    /// particle (neighbor-list rebuilds amortized in).
    pub ns_per_particle_force: f64,
    /// The same on the inherent state with the neighbor list built once, in ns per particle.
    pub ns_per_particle_force_static: f64,
    /// One entry per step definition timed, in the order run.
    pub definitions: Vec<DefinitionBench>,
    /// Seconds for the exact moduli (μ_AQS, μ_AQRD, κ, 𝔉) of the inherent state by CG.
    pub seconds_exact_moduli: f64,
    /// CG iterations of those moduli.
    pub cg_iterations_moduli: usize,
    /// Trivial tasks the master hands out per second.
    pub scheduler_tasks_per_second: f64,
    /// Ranks of that measurement: 2 under `mpirun`, else 1 (the local worker thread).
    pub scheduler_ranks: usize,
    /// Seconds to quench the standard state.
    pub quench_seconds: f64,
}

/// The AQS and AQRD steps of one step definition.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DefinitionBench {
    /// `branch` or `fire`.
    pub relaxation: String,
    /// Whether the invariants of every step (docs/physics.md §12) were checked.
    pub check_invariants: bool,
    /// The max|F| below which an event's relaxation switched to the Newton polish (0: none).
    pub polish_below: f64,
    /// The AQS steps.
    pub aqs: ProtocolBench,
    /// The AQRD steps.
    pub aqrd: ProtocolBench,
}

/// A timed run of quasistatic steps of one protocol.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProtocolBench {
    /// Wall time per step, in ms.
    pub ms_per_step: f64,
    /// Force evaluations per step (FIRE iterations, corrector and polish evaluations).
    pub evaluations_per_step: f64,
    /// Hessian-vector products of the Newton polish per step.
    pub hessian_products_per_step: f64,
    /// Steps accepted from the continued branch, of them followed in sub-steps, and events
    /// (`branch`); events redone by plain FIRE.
    pub steps_continued: u64,
    /// Continued steps followed in sub-steps.
    pub steps_substepped: u64,
    /// Events: steps where the branch ended (`branch`).
    pub events: u64,
    /// Events redone by plain FIRE.
    pub steps_redone: u64,
    /// LDLᵀ factorizations (minimum checks, corrector, polish).
    pub factorizations: u64,
}

fn load(args: &BenchArgs) -> Result<Config, CommandError> {
    let mut c = match &args.config {
        Some(p) => Config::load_spec(p)?.0,
        None => Config::from_toml_str(
            include_str!("../../configs/paper.toml"),
            "configs/paper.toml (embedded)",
        )?,
    };
    c.minimizer.ftol = args.ftol;
    c.validate("bench")?;
    Ok(c)
}

/// Runs the benchmark.
pub fn bench(args: &BenchArgs) -> Result<BenchReport, CommandError> {
    let c = load(args)?;
    let say = |m: &str| {
        if !args.json {
            eprintln!("memsweep bench: {m}");
        }
    };
    say(&format!(
        "quench of the standard state (N = {}, seed 0, ftol {:.0e}) ...",
        c.system.n, c.minimizer.ftol
    ));
    let t0 = Instant::now();
    let (p0, _) = initial_state(&c, 0, 0, None)?;
    let quench_seconds = t0.elapsed().as_secs_f64();
    let n = p0.n();

    let ns_static = static_force_ns(&c, &p0);
    let pattern = bench_pattern(&c, &p0);
    let definitions: Vec<Relaxation> = match args.relaxation {
        Some(r) => vec![r],
        None => vec![Relaxation::Branch, Relaxation::Fire],
    };
    let mut runs = Vec::new();
    let mut ns_run = f64::NAN;
    for relaxation in definitions {
        let mut cd = c.clone();
        cd.minimizer.relaxation = relaxation;
        cd.minimizer.check_invariants |= relaxation == Relaxation::Branch;
        let name = relaxation.name();
        say(&format!("{} AQS steps ({name}) ...", args.steps));
        let mut d = aqs_driver(&cd, &p0);
        let (aqs, evaluations) = relax_and_step(&mut d, "bench AQS", args.steps)?;
        if runs.is_empty() {
            ns_run = run_force_ns(&mut d, evaluations);
        }
        say(&format!("{} AQRD steps ({name}) ...", args.steps));
        let mut d2 = aqrd_driver(&cd, &p0, &pattern);
        let (aqrd, _) = relax_and_step(&mut d2, "bench AQRD", args.steps)?;
        runs.push(DefinitionBench {
            relaxation: name.into(),
            check_invariants: d.relaxer().options().check_invariants,
            polish_below: d.relaxer().options().polish_below(),
            aqs,
            aqrd,
        });
    }

    // Exact moduli.
    say("exact moduli ...");
    let (moduli_s, cg_iterations_moduli) = time_moduli(&c, &p0, &pattern)?;

    say("scheduler ...");
    let (tps, ranks) = scheduler_throughput(args.scheduler_tasks)?;

    Ok(BenchReport {
        commit: crate::GIT_COMMIT.into(),
        n,
        ftol: c.minimizer.ftol,
        steps: args.steps,
        ns_per_particle_force: ns_run,
        ns_per_particle_force_static: ns_static,
        definitions: runs,
        seconds_exact_moduli: moduli_s,
        cg_iterations_moduli,
        scheduler_tasks_per_second: tps,
        scheduler_ranks: ranks,
        quench_seconds,
    })
}

/// Static force evaluation on the inherent state: ns per particle per force + energy + virial
/// evaluation, the neighbor list built once.
fn static_force_ns(c: &Config, p0: &Packing) -> f64 {
    let n = p0.n();
    let mut ff = crate::input::force_field(c);
    let (mut fx, mut fy) = (vec![0.0; n], vec![0.0; n]);
    ff.compute(p0, &mut fx, &mut fy);
    let reps = (20_000_000 / n).max(10);
    let t = Instant::now();
    for _ in 0..reps {
        std::hint::black_box(ff.compute(std::hint::black_box(p0), &mut fx, &mut fy));
    }
    t.elapsed().as_secs_f64() * 1e9 / (reps * n) as f64
}

/// Relaxes the driver's state, then times `steps` quasistatic steps from it; `stage` names the
/// run in a step's error. Returns the run's figures and its force evaluations.
fn relax_and_step(
    d: &mut Driver,
    stage: &str,
    steps: usize,
) -> Result<(ProtocolBench, u64), CommandError> {
    let ftol = d.relaxer().fire_params().ftol;
    d.relax(None)
        .map_err(|st| step_error(stage, 0, &st, ftol))?;
    let (mut iters, mut hp) = (0u64, 0u64);
    let evals_before = d.ff.evaluations();
    let factorizations_before = d.factorizations();
    let t = Instant::now();
    for s in 1..=steps as i64 {
        let r = d
            .step_to(s, None)
            .map_err(|st| step_error(stage, s as usize, &st, ftol))?;
        iters += r.iterations;
        hp += r.hessian_products;
    }
    let seconds = t.elapsed().as_secs_f64();
    let per = |v: u64| v as f64 / steps as f64;
    let run = ProtocolBench {
        ms_per_step: seconds * 1000.0 / steps as f64,
        evaluations_per_step: per(iters),
        hessian_products_per_step: per(hp),
        steps_continued: d.counts().continued,
        steps_substepped: d.counts().substepped,
        events: d.counts().events,
        steps_redone: d.counts().redone,
        factorizations: d.factorizations() - factorizations_before,
    };
    Ok((run, d.ff.evaluations() - evals_before))
}

/// Force time in the run, ns per particle per evaluation: re-times the evaluations at the final
/// state with the list as the run left it, plus the run's rebuilds (counted by the list), per
/// evaluation of the run (`evals`).
fn run_force_ns(d: &mut Driver, evals: u64) -> f64 {
    let builds = d.ff.list.builds();
    let p = d.packing.clone();
    let n = p.n();
    let (mut fx, mut fy) = (vec![0.0; n], vec![0.0; n]);
    let t = Instant::now();
    let k = 2000usize;
    for _ in 0..k {
        std::hint::black_box(d.ff.compute(std::hint::black_box(&p), &mut fx, &mut fy));
    }
    let per_eval = t.elapsed().as_secs_f64() / k as f64;
    // Amortize the rebuilds of the run: time one rebuild.
    let t = Instant::now();
    for _ in 0..20 {
        d.ff.list.build(&p);
    }
    let per_build = t.elapsed().as_secs_f64() / 20.0;
    (per_eval * evals as f64 + per_build * builds as f64) / evals as f64 * 1e9 / n as f64
}

/// The correlation length of the AQRD benchmark.
const BENCH_XI: f64 = 3.5;

/// The ξ = 3.5 displacement pattern of the AQRD benchmark (seed 0) on the inherent state.
fn bench_pattern(c: &Config, p0: &Packing) -> Pattern {
    let task = Task {
        id: 0,
        protocol: Protocol::Aqrd,
        xi: Some(BENCH_XI),
        amplitude: c.drive.displacement_step,
        seed: 0,
        job_seed: 0,
    };
    let mut ff2 = crate::input::force_field(c);
    task_pattern(c, &task, p0, &mut ff2)
}

/// The AQS driver of the benchmark: steps of Δγ from γ = 0 on the inherent state.
fn aqs_driver(c: &Config, p0: &Packing) -> Driver {
    crate::input::driver(c, p0.clone(), Protocol::Aqs.mode(c, p0, None))
}

/// The AQRD driver of the benchmark: steps of Δũ along `pattern` on the inherent state.
fn aqrd_driver(c: &Config, p0: &Packing, pattern: &Pattern) -> Driver {
    crate::input::driver(
        c,
        p0.clone(),
        Protocol::Aqrd.mode(c, p0, Some(pattern.clone())),
    )
}

/// Times the exact moduli (μ_AQS, μ_AQRD along `pattern`, κ, 𝔉) of the inherent state by CG;
/// returns the seconds and the CG iterations.
fn time_moduli(c: &Config, p0: &Packing, pattern: &Pattern) -> Result<(f64, usize), CommandError> {
    let potential = Potential::from_alpha(c.system.alpha);
    let mut ff3 = crate::input::force_field(c);
    let contacts = ff3.contacts(p0);
    let t = Instant::now();
    let lr = linear_response(
        potential,
        p0,
        &contacts,
        Some((&pattern.cx, &pattern.cy)),
        SolveOptions {
            rtol: c.moduli.cg_rtol,
            max_iterations: c.moduli.cg_max_iterations,
        },
    )?;
    let moduli_s = t.elapsed().as_secs_f64();
    Ok((moduli_s, lr.cg_iterations))
}

/// Runs `bench-scheduler` under `mpirun -n 2` if available, else in this process (1 rank).
fn scheduler_throughput(tasks: usize) -> Result<(f64, usize), CommandError> {
    let exe = std::env::current_exe()
        .map_err(|e| CommandError::Other(format!("cannot find own executable: {e}")))?;
    let out = std::process::Command::new("mpirun")
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .args(["--oversubscribe", "-n", "2"])
        .arg(&exe)
        .args(["bench-scheduler", "--tasks", &tasks.to_string()])
        .output();
    if let Ok(o) = out {
        if o.status.success() {
            let text = String::from_utf8_lossy(&o.stdout);
            if let Some(v) = text
                .lines()
                .find_map(|l| l.strip_prefix("tasks_per_second "))
                .and_then(|v| v.trim().parse().ok())
            {
                return Ok((v, 2));
            }
        }
    }
    Ok((
        crate::sweep::scheduler::throughput(tasks, Path::new(".")),
        1,
    ))
}

/// `memsweep bench-scheduler --tasks K` (run under mpirun by `bench`): prints the master's
/// throughput with trivial tasks.
pub fn bench_scheduler(tasks: usize) -> Result<(), CommandError> {
    let (universe, _) = mpi::initialize_with_threading(mpi::Threading::Funneled)
        .ok_or_else(|| CommandError::Other("MPI already initialized".into()))?;
    let world = universe.world();
    let tps = crate::sweep::scheduler::throughput_on(&world, tasks);
    if mpi::topology::Communicator::rank(&world) == 0 {
        println!("tasks_per_second {tps}");
    }
    Ok(())
}

/// Prints the report (one JSON line with `--json`).
pub fn print(r: &BenchReport, json_out: bool) {
    if json_out {
        println!("{}", json!(r));
        return;
    }
    println!(
        "memsweep bench @ {} (N = {}, ftol = {:.0e}, {} steps per protocol):\n  force + energy: {:.2} ns/particle (in the run, rebuilds amortized; static {:.2})",
        r.commit, r.n, r.ftol, r.steps, r.ns_per_particle_force, r.ns_per_particle_force_static
    );
    for d in &r.definitions {
        for (name, p) in [("AQS", &d.aqs), ("AQRD", &d.aqrd)] {
            println!(
                "  {name} step, relaxation = \"{}\": {:.2} ms; {:.1} force evaluations (+{:.1} Hessian products); {} continued ({} in sub-steps), {} events, {} redone; {} factorizations",
                d.relaxation, p.ms_per_step, p.evaluations_per_step, p.hessian_products_per_step, p.steps_continued, p.steps_substepped, p.events, p.steps_redone, p.factorizations
            );
        }
    }
    if let [b, f] = &r.definitions[..] {
        println!(
            "  fire / branch per step: AQS {:.2}×, AQRD {:.2}×",
            f.aqs.ms_per_step / b.aqs.ms_per_step,
            f.aqrd.ms_per_step / b.aqrd.ms_per_step
        );
    }
    println!(
        "  exact moduli (μ_AQS, μ_AQRD): {:.3} s, {} CG iterations\n  scheduler: {:.0} tasks/s ({} ranks)",
        r.seconds_exact_moduli, r.cg_iterations_moduli, r.scheduler_tasks_per_second, r.scheduler_ranks
    );
}
