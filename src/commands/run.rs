//! `memsweep run`: one task end to end — config, optional initial state, progress bar, the
//! summary (human or `--json`), and a one-task sweep file with curve, snapshots and provenance.

use super::initial::{check_initial_fits, initial_from_args};
use super::{available_memory, check_output, check_task_memory, utc_now, CommandError, CLI};
use crate::config::Config;
use crate::drive::Schedule;
use crate::error::InputError;
use crate::model::Packing;
use crate::simulate::{simulate_with, RunOptions, TaskResult};
use crate::store::schema::{sha256_hex, FLOAT_FIELDS, INT_FIELDS};
use crate::store::{Layout, Provenance, SweepFile};
use crate::task::{Protocol, Task};
use serde_json::{json, Map, Value};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

/// The protocol as the command line names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ProtocolArg {
    // `aqs`: global shear. `aqrd`: random displacement field. No doc comments: clap would print
    // them as a list of possible values in `memsweep run --help`.
    #[allow(missing_docs)]
    Aqs,
    #[allow(missing_docs)]
    Aqrd,
}

impl From<ProtocolArg> for Protocol {
    fn from(p: ProtocolArg) -> Protocol {
        match p {
            ProtocolArg::Aqs => Protocol::Aqs,
            ProtocolArg::Aqrd => Protocol::Aqrd,
        }
    }
}

/// Arguments of `memsweep run`.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// A preset (paper: the study, N = 2048; small: N = 256) or a config file.
    #[arg(long, default_value = "small")]
    pub config: PathBuf,
    /// aqs (global shear) or aqrd (random displacement field).
    #[arg(long, value_enum)]
    pub protocol: ProtocolArg,
    /// γmax (AQS) or ũmax/L (AQRD); a whole number of steps.
    #[arg(long)]
    pub amplitude: f64,
    /// Correlation length ξ (AQRD).
    #[arg(long)]
    pub xi: Option<f64>,
    /// Seed index (fixes the initial state and the field noise).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Base seed of the random streams (§10).
    #[arg(long, default_value_t = 0)]
    pub job_seed: u64,
    /// Number of cycles T (overrides [drive] cycles).
    // The doc is the --help text (clap): its brackets name a TOML table, not a link.
    #[allow(rustdoc::broken_intra_doc_links)]
    #[arg(long)]
    pub cycles: Option<usize>,
    /// Start from this configuration: a memsweep .h5 file or the plain-text format.
    #[arg(long)]
    pub initial: Option<PathBuf>,
    /// With an .h5 --initial: "initial" (default) or a snapshot index t.
    #[arg(long)]
    pub initial_snapshot: Option<String>,
    /// With an .h5 --initial: the row (task) to take it from (default 0).
    #[arg(long)]
    pub initial_row: Option<usize>,
    /// Output HDF5 file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Replace an existing output.
    #[arg(long)]
    pub force: bool,
    /// Print the summary as one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Loads the config and applies `--cycles`.
pub fn load_config(path: &Path, cycles: Option<usize>) -> Result<(Config, String), InputError> {
    let (mut config, text, _) = Config::load_spec(path)?;
    if let Some(c) = cycles {
        config.drive.cycles = c;
        config
            .validate(CLI)
            .map_err(|e| InputError::new(CLI, "--cycles", e.message))?;
    }
    Ok((config, text))
}

/// The task of a `run`, validated against the config.
pub fn task_from_args(args: &RunArgs, config: &Config) -> Result<Task, InputError> {
    let protocol = Protocol::from(args.protocol);
    protocol
        .steps_per_amplitude(config, args.amplitude)
        .map_err(|m| {
            let source = args.config.display().to_string();
            InputError::new(
                CLI,
                "--amplitude",
                format!("{m}; {}", protocol.step_in_words(config, &source)),
            )
        })?;
    match (protocol, args.xi) {
        (Protocol::Aqrd, None) => {
            return Err(InputError::new(
                CLI,
                "--xi",
                "is required for --protocol aqrd (correlation length ξ > 0)",
            ))
        }
        (Protocol::Aqrd, Some(x)) if !(x.is_finite() && x > 0.0 && x <= 1e4) => {
            return Err(InputError::new(
                CLI,
                "--xi",
                format!("must be a finite number in (0, 1e4] (got {x})"),
            ))
        }
        (Protocol::Aqs, Some(_)) => {
            return Err(InputError::new(
                CLI,
                "--xi",
                "only applies to --protocol aqrd",
            ))
        }
        _ => {}
    }
    Ok(Task {
        id: 0,
        protocol,
        xi: args.xi,
        amplitude: args.amplitude,
        seed: args.seed,
        job_seed: args.job_seed,
    })
}

/// The `--json` summary of a task (keys documented in README.md).
pub fn summary_json(r: &TaskResult, wall_seconds: f64) -> Value {
    let mut m = Map::new();
    m.insert("protocol".into(), json!(r.task.protocol.name()));
    m.insert("xi".into(), json!(r.task.xi));
    m.insert("amplitude".into(), json!(r.task.amplitude));
    m.insert("seed".into(), json!(r.task.seed));
    m.insert("job_seed".into(), json!(r.task.job_seed));
    m.insert("n".into(), json!(r.n));
    m.insert("box_l".into(), json!(r.box_l));
    m.insert("cycles".into(), json!(r.cycles));
    m.insert("steps".into(), json!(r.steps()));
    for f in FLOAT_FIELDS {
        m.insert(f.name.into(), json!((f.get)(r)));
    }
    for f in INT_FIELDS {
        m.insert(f.name.into(), json!((f.get)(r)));
    }
    m.insert("steps_substepped".into(), json!(r.steps_substepped));
    m.insert("msd".into(), json!(r.msd));
    m.insert("msd2".into(), json!(r.msd2));
    m.insert("wall_seconds".into(), json!(wall_seconds));
    Value::Object(m)
}

fn fmt(v: f64) -> String {
    if v.is_nan() {
        "n/a".into()
    } else {
        format!("{v:.4e}")
    }
}

/// Human-readable summary: the main numbers, then one closing line.
pub fn summary_text(r: &TaskResult, wall_seconds: f64, output: &Path) -> String {
    let tilde = if r.task.protocol == Protocol::Aqrd {
        "~"
    } else {
        ""
    };
    let what = match r.task.protocol {
        Protocol::Aqs => format!("AQS γmax = {}", r.task.amplitude),
        Protocol::Aqrd => format!(
            "AQRD ξ = {}, ũmax/L = {} (γ̃max = {:.4e})",
            r.task.xi.unwrap_or(f64::NAN),
            r.task.amplitude,
            r.strain_amplitude
        ),
    };
    let mut s = String::new();
    s += &format!(
        "{what}, seed {}, N = {}, T = {} cycles\n",
        r.task.seed, r.n, r.cycles
    );
    s += &format!(
        "  initial state : U/N = {}, p = {}, σ = {}, contacts = {}, rattlers = {}\n",
        fmt(r.initial.energy_per_particle),
        fmt(r.initial.pressure),
        fmt(r.initial.shear_stress),
        r.initial.contacts,
        r.initial.rattlers
    );
    s += &format!(
        "  moduli (t=0)  : μ0 = {}, μ0_AQS = {}, κ0 = {}, 𝔉0 = {}, 𝔉0_AQS = {}\n",
        fmt(r.mu0()),
        fmt(r.response0.mu_aqs),
        fmt(r.response0.kappa),
        fmt(r.pattern_variance0()),
        fmt(r.response0.pattern_variance_aqs)
    );
    s += &format!(
        "  last cycle    : σ{tilde}max = {}, γ{tilde}0 = {}, I{tilde} = {} (σ_c = {}, {} stress drops)\n",
        fmt(r.last_cycle.sigma_max), fmt(r.last_cycle.gamma_0), fmt(r.last_cycle.loop_area), fmt(r.last_cycle.sigma_center), r.drops.len()
    );
    let msd: Vec<String> = r.msd.iter().map(|&v| format!("{v:.3e}")).collect();
    s += &format!("  MSD(t,t-1)    : {}\n", msd.join(" "));
    s += &format!(
        "  limit cycle   : {}\n",
        match r.lock.period {
            0 =>
                "not reached by the end of the run (MSD(T,T-1) and MSD(T,T-2) ≥ 1e-16)".to_string(),
            p => format!(
                "period {p}, from cycle {} on (MSD(t,t-{p}) < 1e-16 from there)",
                r.lock.cycle
            ),
        }
    );
    s += &format!(
        "  end           : μ = {}, κ = {}, 𝔉 = {}, contacts = {}, rattlers = {}\n",
        fmt(r.mu_end()),
        fmt(r.response_end.kappa),
        fmt(r.pattern_variance_end()),
        r.end.contacts,
        r.end.rattlers
    );
    let steps = r.steps();
    s += &format!(
        "done: {steps} steps ({} continued on the branch, {} of them in sub-steps; {} events, {} redone by plain FIRE after an invariant violation), {} factorizations, {} force evaluations ({:.0}/step), max residual |F| = {:.1e}, {:.1} s → {}",
        r.steps_continued,
        r.steps_substepped,
        r.events,
        r.steps_redone,
        r.factorizations,
        r.fire_iterations,
        r.fire_iterations as f64 / steps as f64,
        r.max_residual_force,
        wall_seconds,
        output.display()
    );
    s
}

/// Runs `memsweep run`.
pub fn run(args: &RunArgs) -> Result<(), CommandError> {
    let (config, _text) = load_config(&args.config, args.cycles)?;
    let task = task_from_args(args, &config)?;
    for w in crate::input::physics_warnings(&config, task.xi.as_slice()) {
        eprintln!("memsweep run: warning: {w}");
    }
    let k = task
        .steps_per_amplitude(&config)
        .expect("validated by task_from_args");
    check_task_memory(
        &args.config.display().to_string(),
        &config,
        k,
        available_memory(),
    )?;
    check_output(&args.output, Some(args.force), "memsweep run")?;
    // One writer per output, for the whole run (store::lock).
    let mut lock = super::lock_output(&args.output, "memsweep run")?;
    let initial = initial_from_args(args)?;
    if let Some(p) = &initial {
        check_initial_fits(p, &config, args)?;
    }
    let (result, wall) = simulate_with_progress(args, &config, &task, k, initial)?;

    let provenance = run_provenance(args, &config, &task);
    let layout = Layout::new(
        vec![task],
        vec![k],
        config.drive.cycles,
        result.n,
        config.record.curve,
        config.record.snapshots,
    );
    write_run_file(args, layout, provenance, &result, wall, &mut lock)?;
    if args.json {
        println!("{}", summary_json(&result, wall));
    } else {
        println!("{}", summary_text(&result, wall, &args.output));
    }
    Ok(())
}

/// Simulates the task, with a progress bar (unless `--quiet` or `--json`) and SIGINT/SIGTERM
/// stopping it; returns the result and the wall time in seconds.
fn simulate_with_progress(
    args: &RunArgs,
    config: &Config,
    task: &Task,
    k: usize,
    initial: Option<Packing>,
) -> Result<(TaskResult, f64), CommandError> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let _ = signal_hook::flag::register(sig, Arc::clone(&stop));
    }
    let total = Schedule::new(k, config.drive.cycles).total_steps();
    let bar = progress_bar(args, task, total);
    if !args.quiet && !args.json {
        eprintln!(
            "memsweep run: preparing the initial state (N = {}) ...",
            config.system.n
        );
    }
    let start = Instant::now();
    let progress = |s: usize, _t: usize| bar.set_position(s as u64);
    let result = simulate_with(
        config,
        task,
        RunOptions {
            stop: Some(&stop),
            progress: Some(&progress),
            initial,
        },
    );
    bar.finish_and_clear();
    let result = match result {
        Ok(r) => r,
        Err(crate::error::SimError::Interrupted) => {
            return Err(CommandError::Interrupted(
                "memsweep run: interrupted; no output was written (rerun the same command)".into(),
            ))
        }
        Err(e) => return Err(e.into()),
    };
    let wall = start.elapsed().as_secs_f64();
    Ok((result, wall))
}

/// The progress bar of a run of `total` steps (hidden with `--quiet` or `--json`).
fn progress_bar(args: &RunArgs, task: &Task, total: usize) -> indicatif::ProgressBar {
    if args.quiet || args.json {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(total as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} {msg} [{bar:30}] {pos}/{len} steps, {per_sec}, ETA {eta}",
            )
            .unwrap()
            .progress_chars("=> "),
        );
        b.set_message(format!("{} {}", task.protocol, task.amplitude));
        b
    }
}

/// The provenance of a run's file: the canonical config and a job text naming the task and the
/// `--initial` state.
fn run_provenance(args: &RunArgs, config: &Config, task: &Task) -> Provenance {
    let canonical = config.to_toml();
    let job_text = format!(
        "# memsweep run\nprotocol = \"{}\"\namplitude = {}\nxi = {}\nseed = {}\njob_seed = {}\ninitial = \"{}\"\n",
        task.protocol,
        task.amplitude,
        task.xi.map_or("nan".to_string(), |x| x.to_string()),
        task.seed,
        task.job_seed,
        args.initial.as_ref().map_or(String::new(), |p| format!(
            "{}:{}:{}",
            p.display(),
            args.initial_row.unwrap_or(0),
            args.initial_snapshot.as_deref().unwrap_or("initial")
        )),
    );
    Provenance {
        kind: "run".into(),
        job_name: "run".into(),
        job_hash: sha256_hex(&job_text),
        config_hash: sha256_hex(&canonical),
        job_text,
        config_text: canonical,
        memsweep_version: crate::VERSION.into(),
        git_commit: crate::GIT_COMMIT.into(),
        created: utc_now(),
        shard: String::new(),
        warnings: crate::input::physics_warnings(config, task.xi.as_slice()).join("\n"),
        job_tasks: 1,
    }
}

/// Writes the one-task sweep file to a temporary sibling, locks it (`lock`), then moves it
/// onto `--output`.
fn write_run_file(
    args: &RunArgs,
    layout: Layout,
    provenance: Provenance,
    result: &TaskResult,
    wall: f64,
    lock: &mut crate::store::lock::WriterLock,
) -> Result<(), CommandError> {
    let tmp = crate::store::lock::partial_path(&args.output);
    let _ = std::fs::remove_file(&tmp);
    let written = (|| -> Result<(), CommandError> {
        let f = SweepFile::create(&tmp, layout, provenance, None, true)?;
        f.write_result(0, result, wall, 1)?;
        f.close()?;
        Ok(lock.hold(&tmp)?)
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    if args.force && args.output.exists() {
        eprintln!("memsweep run: --force: replacing {}", args.output.display());
    }
    std::fs::rename(&tmp, &args.output).map_err(|e| {
        CommandError::Other(format!(
            "{}: cannot move the finished file into place: {e}",
            args.output.display()
        ))
    })?;
    Ok(())
}
