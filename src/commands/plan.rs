//! `memsweep plan JOB`: task count, total quasistatic steps and the estimated core-hours, from
//! a cost per step measured on this machine (`--measure`) or the recorded one.

use super::CommandError;
use crate::simulate::Protocol;
use crate::sweep::job::LoadedJob;
use std::fmt::Write as _;

/// Recorded cost of one AQS step per particle, in microseconds, on one core of the reference
/// machine (2-core Debian 12 VM; `configs/paper.toml`: N = 2048, φ = 0.95, ftol = 1e-12, warm
/// start + Newton polish below 1e-9). Source: `memsweep plan jobs/paper.toml --measure` at
/// commit e882a76, three runs: 23.5, 23.7, 25.4 ms per step (BENCHMARKS.md). AQRD steps cost
/// about 0.7× as much (`memsweep bench`), so the estimate errs high. Used without `--measure`.
pub const RECORDED_US_PER_PARTICLE_STEP: f64 = 12.0;

/// What `plan` prints.
pub struct PlanReport {
    pub tasks: usize,
    pub steps: u64,
    pub core_hours: f64,
    pub ms_per_step: f64,
    pub text: String,
}

/// Builds the plan; `ms_per_step` is the cost of one step at this job's N (measured or scaled).
pub fn plan(
    job: &LoadedJob,
    ms_per_step: Option<f64>,
    source: &str,
) -> Result<PlanReport, CommandError> {
    let n = job.config.system.n;
    let (ms, how) = match ms_per_step {
        Some(m) => (m, source.to_string()),
        None => (
            RECORDED_US_PER_PARTICLE_STEP * n as f64 / 1000.0,
            format!("recorded {RECORDED_US_PER_PARTICLE_STEP} µs per particle per step, scaled linearly to N = {n}; run with --measure for this machine"),
        ),
    };
    let steps = job.total_steps();
    let core_hours = steps as f64 * ms / 1000.0 / 3600.0;
    let mut s = String::new();
    let aqs = job
        .tasks
        .iter()
        .filter(|t| t.protocol == Protocol::Aqs)
        .count();
    let _ = writeln!(
        s,
        "job '{}' ({}): {} tasks ({} AQS, {} AQRD), N = {}, T = {} cycles",
        job.name,
        job.source,
        job.tasks.len(),
        aqs,
        job.tasks.len() - aqs,
        n,
        job.config.drive.cycles
    );
    let _ = writeln!(
        s,
        "  quasistatic steps: {} ({:.2} M), longest task {} steps",
        steps,
        steps as f64 / 1e6,
        (0..job.tasks.len())
            .map(|i| job.steps(i))
            .max()
            .unwrap_or(0)
    );
    let _ = writeln!(s, "  cost per step: {ms:.2} ms ({how})");
    let _ = writeln!(
        s,
        "  estimated: {core_hours:.1} core-hours (+ one quench and two moduli per task)"
    );
    let _ = writeln!(
        s,
        "  output: {:.2} GB",
        crate::commands::sweep::layout_for(job, None).bytes() as f64 / 1e9
    );
    let k_max = job.k.iter().copied().max().unwrap_or(0);
    let mem = job.config.task_memory_bytes(k_max).total();
    let here = match crate::commands::available_memory() {
        Some(a) if mem > a => format!(
            "; more than the {} available on this machine: `memsweep sweep` refuses it here",
            crate::commands::human_bytes(a)
        ),
        _ => String::new(),
    };
    let _ = writeln!(
        s,
        "  memory per task: at least {} (largest task){here}",
        crate::commands::human_bytes(mem)
    );
    Ok(PlanReport {
        tasks: job.tasks.len(),
        steps,
        core_hours,
        ms_per_step: ms,
        text: s,
    })
}

/// Measures ms per AQS step at the job's config on this machine: the seed-0 inherent state, then
/// 50 steps of Δγ from γ = 0 (after 10 warm-up steps). Returns (ms per step, description).
pub fn measure(job: &LoadedJob) -> Result<(f64, String), CommandError> {
    use crate::drive::step::{minimization_error, Mode};
    use crate::drive::Driver;
    use crate::minimize::{Fire, FireParams};
    use crate::model::{ForceField, Potential};
    let c = &job.config;
    eprintln!(
        "memsweep plan: measuring the cost per step at N = {} (quench + 60 AQS steps) ...",
        c.system.n
    );
    let (p, _) = crate::simulate::initial_state(c, job.job.job_seed, 0, None)?;
    let ff = ForceField::new(Potential::from_alpha(c.system.alpha), c.neighbors.skin);
    let fire = Fire::new(FireParams::from_config(&c.minimizer));
    let mut d = Driver::new(
        p,
        ff,
        fire,
        Mode::Aqs {
            strain_step: c.drive.strain_step,
            strain_offset: 0.0,
        },
    );
    let mut t0 = std::time::Instant::now();
    let mut iters = 0u64;
    for s in 1..=60i64 {
        if s == 11 {
            t0 = std::time::Instant::now();
            iters = 0;
        }
        let r = d.step_to(s, None).map_err(|st| {
            minimization_error("the measurement", s as usize, &st, c.minimizer.ftol)
        })?;
        iters += r.iterations;
    }
    let ms = t0.elapsed().as_secs_f64() * 1000.0 / 50.0;
    Ok((
        ms,
        format!(
            "measured here: 50 AQS steps at N = {}, {:.0} FIRE iterations per step",
            c.system.n,
            iters as f64 / 50.0
        ),
    ))
}
