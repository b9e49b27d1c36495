//! `memsweep bench [--config C] [--json]`: the hot loops measured on the standard state — the
//! seed-0 inherent state of the config (N = 2048, φ = 0.95 for configs/paper.toml) — at the
//! benchmark tolerance (default ftol = 1e-13, the target setting):
//! * `ns_per_particle_force`: one force + energy + virial evaluation, per particle, averaged over
//!   the 200 AQS steps (neighbor-list rebuilds amortized in);
//! * `fire_iterations_per_aqs_step`, `ms_per_aqs_step`: 200 AQS steps of Δγ from the inherent
//!   state; `ms_per_aqrd_step`: 200 AQRD steps of Δũ along a ξ = 3.5 pattern;
//! * `seconds_exact_moduli`: μ_AQS, μ_AQRD, κ, 𝔉 of the inherent state by CG;
//! * `scheduler_tasks_per_second`: the master handing out trivial tasks to one worker under
//!   `mpirun -n 2` (when mpirun is available, else the single-rank path with its local worker
//!   thread). Two ranks because this is a round-trip measurement: with more ranks than cores
//!   the polling ranks preempt each other and the figure measures the OS scheduler instead.

use super::CommandError;
use crate::config::Config;
use crate::drive::step::{step_error, Mode};
use crate::drive::Driver;
use crate::measure::moduli::{linear_response, SolveOptions};
use crate::model::Potential;
use crate::simulate::{initial_state, task_pattern, Protocol, Task};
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
    pub commit: String,
    pub n: usize,
    pub ftol: f64,
    pub steps: usize,
    pub ns_per_particle_force: f64,
    pub ns_per_particle_force_static: f64,
    pub fire_iterations_per_aqs_step: f64,
    pub hessian_products_per_aqs_step: f64,
    pub hessian_products_per_aqrd_step: f64,
    pub continuation: bool,
    pub check_invariants: bool,
    /// Steps accepted by the branch continuation / redone after a violation, AQS and AQRD runs.
    pub steps_continued_aqs: u64,
    pub steps_redone_aqs: u64,
    pub steps_continued_aqrd: u64,
    pub steps_redone_aqrd: u64,
    pub polish_below: f64,
    pub polish_forcing: f64,
    pub polish_factor: bool,
    /// Sparse factorizations (polish, continuation and stability checks) in the AQS / AQRD runs.
    pub factorizations_aqs: u64,
    pub factorizations_aqrd: u64,
    pub ms_per_aqs_step: f64,
    pub fire_iterations_per_aqrd_step: f64,
    pub ms_per_aqrd_step: f64,
    pub seconds_exact_moduli: f64,
    pub cg_iterations_moduli: usize,
    pub scheduler_tasks_per_second: f64,
    pub scheduler_ranks: usize,
    pub quench_seconds: f64,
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
    let potential = Potential::from_alpha(c.system.alpha);
    let n = p0.n();

    // Static force evaluation on the inherent state.
    let mut ff = c.force_field();
    let (mut fx, mut fy) = (vec![0.0; n], vec![0.0; n]);
    ff.compute(&p0, &mut fx, &mut fy);
    let reps = (20_000_000 / n).max(10);
    let t = Instant::now();
    for _ in 0..reps {
        std::hint::black_box(ff.compute(std::hint::black_box(&p0), &mut fx, &mut fy));
    }
    let ns_static = t.elapsed().as_secs_f64() * 1e9 / (reps * n) as f64;

    // AQS steps.
    say(&format!("{} AQS steps ...", args.steps));
    let mut d = Driver::from_config(
        &c,
        p0.clone(),
        Mode::Aqs {
            strain_step: c.drive.strain_step,
            strain_offset: 0.0,
        },
    );
    d.relax(None)
        .map_err(|st| step_error("bench AQS", 0, &st, c.minimizer.ftol))?;
    let (mut iters, mut hp) = (0u64, 0u64);
    let evals_before = d.ff.evaluations();
    let t = Instant::now();
    for s in 1..=args.steps as i64 {
        let r = d
            .step_to(s, None)
            .map_err(|st| step_error("bench AQS", s as usize, &st, c.minimizer.ftol))?;
        iters += r.iterations;
        hp += r.hessian_products;
    }
    let aqs_s = t.elapsed().as_secs_f64();
    let factorizations_aqs = d.fire.factor_cache.factorizations;
    let evals = d.ff.evaluations() - evals_before;
    // Force time in the run: re-time the evaluations at the final state with the list as the run
    // left it, plus the run's rebuilds (counted by the list), per evaluation of the run.
    let builds = d.ff.list.builds();
    let ns_run = {
        let p = d.packing.clone();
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
    };

    // AQRD steps along a ξ = 3.5 pattern.
    say(&format!("{} AQRD steps ...", args.steps));
    let task = Task {
        id: 0,
        protocol: Protocol::Aqrd,
        xi: Some(3.5),
        amplitude: c.drive.displacement_step,
        seed: 0,
        job_seed: 0,
    };
    let mut ff2 = c.force_field();
    let pattern = task_pattern(&c, &task, &p0, &mut ff2);
    let mut d2 = Driver::from_config(
        &c,
        p0.clone(),
        Mode::Aqrd {
            pattern: pattern.clone(),
            step: c.drive.displacement_step * p0.box_l,
        },
    );
    d2.relax(None)
        .map_err(|st| step_error("bench AQRD", 0, &st, c.minimizer.ftol))?;
    let (mut iters2, mut hp2) = (0u64, 0u64);
    let t = Instant::now();
    for s in 1..=args.steps as i64 {
        let r = d2
            .step_to(s, None)
            .map_err(|st| step_error("bench AQRD", s as usize, &st, c.minimizer.ftol))?;
        iters2 += r.iterations;
        hp2 += r.hessian_products;
    }
    let aqrd_s = t.elapsed().as_secs_f64();

    // Exact moduli.
    say("exact moduli ...");
    let mut ff3 = c.force_field();
    let contacts = ff3.contacts(&p0);
    let t = Instant::now();
    let lr = linear_response(
        potential,
        &p0,
        &contacts,
        Some((&pattern.cx, &pattern.cy)),
        SolveOptions {
            rtol: c.moduli.cg_rtol,
            max_iterations: c.moduli.cg_max_iterations,
        },
    )?;
    let moduli_s = t.elapsed().as_secs_f64();

    say("scheduler ...");
    let (tps, ranks) = scheduler_throughput(args.scheduler_tasks)?;

    Ok(BenchReport {
        commit: crate::GIT_COMMIT.into(),
        n,
        ftol: c.minimizer.ftol,
        steps: args.steps,
        ns_per_particle_force: ns_run,
        ns_per_particle_force_static: ns_static,
        fire_iterations_per_aqs_step: iters as f64 / args.steps as f64,
        hessian_products_per_aqs_step: hp as f64 / args.steps as f64,
        hessian_products_per_aqrd_step: hp2 as f64 / args.steps as f64,
        continuation: c.minimizer.continuation,
        check_invariants: c.minimizer.check_invariants,
        steps_continued_aqs: d.counts.continued,
        steps_redone_aqs: d.counts.redone,
        steps_continued_aqrd: d2.counts.continued,
        steps_redone_aqrd: d2.counts.redone,
        polish_below: c.minimizer.polish_below,
        polish_forcing: c.minimizer.polish_forcing,
        polish_factor: c.minimizer.polish_factor,
        factorizations_aqs,
        factorizations_aqrd: d2.fire.factor_cache.factorizations,
        ms_per_aqs_step: aqs_s * 1000.0 / args.steps as f64,
        fire_iterations_per_aqrd_step: iters2 as f64 / args.steps as f64,
        ms_per_aqrd_step: aqrd_s * 1000.0 / args.steps as f64,
        seconds_exact_moduli: moduli_s,
        cg_iterations_moduli: lr.cg_iterations,
        scheduler_tasks_per_second: tps,
        scheduler_ranks: ranks,
        quench_seconds,
    })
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
    } else {
        println!(
            "memsweep bench @ {} (N = {}, ftol = {:.0e}, {} steps):\n  force + energy: {:.2} ns/particle (in the run, rebuilds amortized; static {:.2})\n  AQS step: {:.1} force evaluations (+{:.1} Hessian products), {:.2} ms; {} of {} steps by continuation, {} redone, {} factorizations\n  AQRD step: {:.1} force evaluations (+{:.1} Hessian products), {:.2} ms; {} of {} steps by continuation, {} redone, {} factorizations\n  exact moduli (μ_AQS, μ_AQRD): {:.3} s, {} CG iterations\n  scheduler: {:.0} tasks/s ({} ranks)",
            r.commit, r.n, r.ftol, r.steps, r.ns_per_particle_force, r.ns_per_particle_force_static, r.fire_iterations_per_aqs_step, r.hessian_products_per_aqs_step, r.ms_per_aqs_step, r.steps_continued_aqs, r.steps, r.steps_redone_aqs, r.factorizations_aqs, r.fire_iterations_per_aqrd_step, r.hessian_products_per_aqrd_step, r.ms_per_aqrd_step, r.steps_continued_aqrd, r.steps, r.steps_redone_aqrd, r.factorizations_aqrd, r.seconds_exact_moduli, r.cg_iterations_moduli, r.scheduler_tasks_per_second, r.scheduler_ranks
        );
    }
}
