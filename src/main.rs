//! The `memsweep` command line: parses arguments, dispatches to `memsweep::commands`, prints
//! errors. Exit codes: 0 success, 1 failure, 2 bad input, 3 interrupted (resumable).

use clap::{Parser, Subcommand, ValueEnum};
use memsweep::commands::{self, CommandError};
use memsweep::simulate::Protocol;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "memsweep",
    version,
    about = "Memory formation in dense persistent active matter: AQS/AQRD oscillatory sweeps"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum ProtocolArg {
    Aqs,
    Aqrd,
}

#[derive(Subcommand)]
enum Command {
    /// Run one task (ramp + T cycles) and write its HDF5 file.
    Run {
        /// A preset (paper: the study, N = 2048; small: N = 256) or a config file.
        #[arg(long, default_value = "small")]
        config: PathBuf,
        /// aqs (global shear) or aqrd (random displacement field).
        #[arg(long, value_enum)]
        protocol: ProtocolArg,
        /// γmax (AQS) or ũmax/L (AQRD); a whole number of steps.
        #[arg(long)]
        amplitude: f64,
        /// Correlation length ξ (AQRD).
        #[arg(long)]
        xi: Option<f64>,
        /// Seed index (fixes the initial state and the field noise).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Base seed of the random streams (§10).
        #[arg(long, default_value_t = 0)]
        job_seed: u64,
        /// Number of cycles T (overrides [drive] cycles).
        #[arg(long)]
        cycles: Option<usize>,
        /// Start from this configuration: a memsweep .h5 file or the plain-text format.
        #[arg(long)]
        initial: Option<PathBuf>,
        /// With an .h5 --initial: "initial" (default) or a snapshot index t.
        #[arg(long)]
        initial_snapshot: Option<String>,
        /// With an .h5 --initial: the row (task) to take it from (default 0).
        #[arg(long)]
        initial_row: Option<usize>,
        /// Output HDF5 file.
        #[arg(short, long)]
        output: PathBuf,
        /// Replace an existing output.
        #[arg(long)]
        force: bool,
        /// Print the summary as one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Run a job's tasks (MPI master/worker under mpirun/srun, or on one rank) into one HDF5
    /// file; rerunning the same command resumes it. Without JOB runs the embedded quick job.
    Sweep {
        /// Job file (jobs/*.toml); default: the embedded jobs/quick.toml.
        job: Option<PathBuf>,
        /// Output HDF5 file (created, or resumed if it holds this job).
        #[arg(short, long, default_value = "quick.h5")]
        output: PathBuf,
        /// Run only the tasks with id ≡ i (mod K), for job arrays: i/K.
        #[arg(long)]
        shard: Option<String>,
        /// If the output holds another job (or is unreadable): move it aside and start afresh.
        #[arg(long)]
        force: bool,
        /// Also rerun tasks that failed.
        #[arg(long)]
        retry_failed: bool,
        /// Seconds in-flight tasks may continue after SIGTERM/SIGINT before they are abandoned.
        #[arg(long, default_value_t = 0.0)]
        grace: f64,
        /// Rank 0 only schedules (by default it also runs tasks on a thread).
        #[arg(long)]
        dedicated_master: bool,
        /// No progress output.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Counts by status per protocol and ξ, and the failures (no MPI needed).
    Status {
        /// A sweep, shard, merged or run file.
        file: PathBuf,
    },
    /// Task count, total steps and estimated core-hours of a job.
    Plan {
        /// Job file; default: the embedded quick job.
        job: Option<PathBuf>,
        /// Measure the cost per step on this machine (a short run at the job's N).
        #[arg(long)]
        measure: bool,
    },
    /// Measure the hot loops (force, FIRE, AQS/AQRD steps, moduli, scheduler) on the standard state.
    Bench {
        /// Config of the standard state: a preset or a file (default: the paper preset, N = 2048).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Force tolerance of the benchmark minimizations.
        #[arg(long, default_value_t = 1e-13)]
        ftol: f64,
        /// Quasistatic steps per protocol.
        #[arg(long, default_value_t = 200)]
        steps: usize,
        /// Trivial tasks for the scheduler throughput.
        #[arg(long, default_value_t = 20000)]
        scheduler_tasks: usize,
        /// One line of JSON.
        #[arg(long)]
        json: bool,
    },
    /// (internal) Scheduler throughput with trivial tasks; run under mpirun by `bench`.
    #[command(hide = true)]
    BenchScheduler {
        #[arg(long, default_value_t = 20000)]
        tasks: usize,
    },
    /// Export a result file for other tools: a per-task CSV table and curves, or extended XYZ
    /// snapshots (OVITO, ASE) with the box tilt, radii and the AQRD pattern.
    Export {
        /// A sweep, shard, merged or run file.
        input: PathBuf,
        /// Task ids to export, e.g. 0,3,5-7 (default: every done task).
        #[arg(long)]
        tasks: Option<String>,
        /// csv (summary.csv and curves/task_ID.csv) or xyz (task_ID.xyz).
        #[arg(long, default_value = "csv")]
        format: String,
        /// Output directory (created if missing; only files in it are written).
        #[arg(short, long = "output", default_value = "export")]
        output_dir: PathBuf,
    },
    /// The built-in config presets.
    Config {
        #[command(subcommand)]
        action: ConfigAction,
    },
    /// Merge the shard files of one job into one file.
    Merge {
        /// Shard files (all K of them).
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Output file (must not exist).
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Seed averages with confidence intervals, κ₀(ξ), the conversion table and figures of a
    /// sweep file (done rows only; the file may still be being written).
    Report {
        /// The sweep HDF5 file(s): several files of one config with disjoint tasks are reported
        /// together.
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Output directory (created if missing; only files in it are written).
        #[arg(short, long = "output", default_value = "report")]
        output_dir: PathBuf,
    },
}

#[derive(Subcommand)]
enum ConfigAction {
    /// Print a preset with its comments (paper, small): a start for a config of your own.
    Show {
        /// paper or small.
        name: String,
    },
    /// List the presets.
    List,
}

fn main() {
    let cli = Cli::parse();
    let result: Result<(), CommandError> = match cli.command {
        Command::Run {
            config,
            protocol,
            amplitude,
            xi,
            seed,
            job_seed,
            cycles,
            initial,
            initial_snapshot,
            initial_row,
            output,
            force,
            json,
            quiet,
        } => commands::run::run(&commands::run::RunArgs {
            config,
            protocol: match protocol {
                ProtocolArg::Aqs => Protocol::Aqs,
                ProtocolArg::Aqrd => Protocol::Aqrd,
            },
            amplitude,
            xi,
            seed,
            job_seed,
            cycles,
            initial,
            initial_snapshot,
            initial_row,
            output,
            force,
            json,
            quiet,
        }),
        Command::Sweep {
            job,
            output,
            shard,
            force,
            retry_failed,
            grace,
            dedicated_master,
            quiet,
        } => commands::sweep::sweep(&commands::sweep::SweepArgs {
            job,
            output,
            shard,
            force,
            retry_failed,
            grace,
            quiet,
            dedicated_master,
        })
        .map(|_| ()),
        Command::Status { file } => commands::status::status(&file).map(|r| print!("{}", r.text)),
        Command::Plan { job, measure } => commands::sweep::load_job(job.as_deref())
            .map_err(CommandError::from)
            .and_then(|j| {
                let measured = if measure {
                    Some(commands::plan::measure(&j)?)
                } else {
                    None
                };
                let (cost, src) = measured.map_or((None, String::new()), |(m, s)| (Some(m), s));
                commands::plan::plan(&j, cost, &src)
            })
            .map(|r| print!("{}", r.text)),
        Command::Bench {
            config,
            ftol,
            steps,
            scheduler_tasks,
            json,
        } => {
            let a = commands::bench::BenchArgs {
                config,
                ftol,
                steps,
                json,
                scheduler_tasks,
            };
            commands::bench::bench(&a).map(|r| commands::bench::print(&r, json))
        }
        Command::BenchScheduler { tasks } => commands::bench::bench_scheduler(tasks),
        Command::Merge { inputs, output } => commands::merge::merge(&inputs, &output).map(|n| {
            println!(
                "merged {} tasks from {} shards into {}",
                n,
                inputs.len(),
                output.display()
            )
        }),
        Command::Export {
            input,
            tasks,
            format,
            output_dir,
        } => commands::export::export(&commands::export::ExportArgs {
            input,
            tasks,
            format,
            output_dir,
        })
        .map(|files| {
            for f in &files {
                println!("{}", f.display());
            }
            eprintln!("memsweep export: {} file(s) written", files.len());
        }),
        Command::Config { action } => match action {
            ConfigAction::Show { name } => match memsweep::config::preset(&name) {
                Some((_, text)) => {
                    print!("{text}");
                    Ok(())
                }
                None => Err(memsweep::InputError::new(
                    "command line",
                    "NAME",
                    format!(
                        "is not a preset (got '{name}'); the presets are: {}",
                        memsweep::config::PRESETS
                            .iter()
                            .map(|(n, _, _)| *n)
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
                .into()),
            },
            ConfigAction::List => {
                for (n, f, t) in memsweep::config::PRESETS {
                    // The first comment line: "# configs/x.toml — what it is".
                    let first = t.lines().next().unwrap_or("");
                    let what = first.split_once(" — ").map_or(first, |(_, w)| w);
                    println!("{n:<6} ({f}) {what}");
                }
                Ok(())
            }
        },
        Command::Report { inputs, output_dir } => {
            commands::report::run(&commands::report::ReportArgs {
                input: inputs[0].clone(),
                more: inputs[1..].to_vec(),
                output_dir,
            })
        }
    };
    if let Err(e) = result {
        if !commands::sweep::SUPPRESS_ERRORS.load(std::sync::atomic::Ordering::Relaxed) {
            eprintln!("memsweep: error: {e}");
        }
        std::process::exit(e.exit_code());
    }
}
