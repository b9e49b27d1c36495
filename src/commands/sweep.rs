//! `memsweep sweep [JOB] [-o OUT.h5] [--shard i/K]`: runs a job's tasks over MPI into one file
//! (default `<job name>.h5`), resuming an existing file of the same job (only unfinished tasks
//! run). Rank 0 says what happens on stderr (`sweep::progress`: a progress bar on a terminal;
//! otherwise, as in a batch job's log, one line per event, each with a UTC time stamp).
//!
//! This file holds the command line and the MPI choreography: every rank loads the job, rank 0
//! decides about the output (`sweep::output`) and tells the others, the file is created
//! collectively, and the scheduler (`sweep::scheduler`) runs the rows.

use super::{utc_now, CommandError, CLI};
use crate::error::{InputError, SimError};
use crate::simulate::{simulate_with, RunOptions, TaskResult};
use crate::store::{Layout, Status, SweepFile};
use crate::sweep::job::{load_job, LoadedJob};
use crate::sweep::output::{self, Action, Decision, Policy};
use crate::sweep::progress::{log, Progress};
use crate::sweep::scheduler::{self, Compute, MasterOptions, Outcome, Plan, Report, Store};
use crate::task::Task;
use mpi::topology::Communicator;
use mpi::traits::*;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

/// Arguments of `memsweep sweep`.
#[derive(Debug, Clone, clap::Args)]
pub struct SweepArgs {
    /// Job file (jobs/*.toml); default: the embedded jobs/quick.toml.
    pub job: Option<PathBuf>,
    /// Output HDF5 file (created, or resumed if it holds this job). Default: `<job name>.h5` in
    /// the current directory — the job's `name`, or else its file name without `.toml`
    /// (`quick.h5` for the embedded quick job).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Run only the tasks with id ≡ i (mod K), for job arrays: i/K.
    #[arg(long)]
    pub shard: Option<String>,
    /// If the output holds another job (or is unreadable): move it aside and start afresh.
    #[arg(long)]
    pub force: bool,
    /// Also rerun tasks that failed.
    #[arg(long)]
    pub retry_failed: bool,
    /// Rerun the rows whose data does not match their checksums (`memsweep status` lists
    /// them); without it a file with damaged rows is not resumed.
    #[arg(long)]
    pub rerun_damaged: bool,
    /// Seconds in-flight tasks may continue after SIGTERM/SIGINT before they are abandoned.
    #[arg(long, default_value_t = 0.0)]
    pub grace: f64,
    /// Rank 0 only schedules (by default it also runs tasks on a thread).
    #[arg(long)]
    pub dedicated_master: bool,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

impl SweepArgs {
    /// The output file, once [`with_output`] has resolved the default.
    fn out(&self) -> &Path {
        self.output
            .as_deref()
            .expect("the output is resolved (with_output) before it is used")
    }

    /// What `--force` and `--rerun-damaged` say about an existing output.
    fn policy(&self) -> Policy {
        Policy {
            force: self.force,
            rerun_damaged: self.rerun_damaged,
        }
    }
}

/// `args` with the output resolved: `-o` if given, else [`default_output`] of the job.
fn with_output(args: &SweepArgs, job: &LoadedJob) -> Result<SweepArgs, InputError> {
    let output = match &args.output {
        Some(o) => o.clone(),
        None => default_output(job)?,
    };
    Ok(SweepArgs {
        output: Some(output),
        ..args.clone()
    })
}

/// The output of a sweep without `-o`: `<job name>.h5` in the current directory. A name that is
/// not a plain file name (a `/`, a leading `.`) is refused, naming the job file and the key.
pub fn default_output(job: &LoadedJob) -> Result<PathBuf, InputError> {
    let name = &job.name;
    if name.contains('/') || name.contains('\0') || name.starts_with('.') {
        return Err(InputError::new(
            job.source.clone(),
            "name",
            format!(
                "is '{name}', which cannot name the default output file '{name}.h5': without -o \
                 the name must be a plain file name (no '/', not starting with '.'); give the \
                 output with -o"
            ),
        ));
    }
    Ok(PathBuf::from(format!("{name}.h5")))
}

/// What a finished (or stopped) sweep did.
#[derive(Debug, Clone, Default)]
pub struct SweepSummary {
    /// Rows of the output file.
    pub rows: usize,
    /// Tasks done by this run (counted on rank 0; 0 on the other ranks, as below).
    pub done_now: usize,
    /// Tasks failed in this run.
    pub failed_now: usize,
    /// Rows finished before this run and not run again: done, or failed without
    /// `--retry-failed`.
    pub finished_before: usize,
    /// Tasks left unfinished: abandoned on a stop request or never handed out.
    pub remaining: usize,
}

/// Parses "i/K".
pub fn parse_shard(s: &str) -> Result<(u64, u64), InputError> {
    let bad = || {
        InputError::new(
            CLI,
            "--shard",
            format!("must be i/K with 0 ≤ i < K, e.g. 0/4 (got '{s}')"),
        )
    };
    let (a, b) = s.split_once('/').ok_or_else(bad)?;
    let i: u64 = a.trim().parse().map_err(|_| bad())?;
    let k: u64 = b.trim().parse().map_err(|_| bad())?;
    if k == 0 || i >= k {
        return Err(bad());
    }
    Ok((i, k))
}

/// Rank 0's decision about the output (`sweep::output::decide`), once the largest task is known
/// to fit in memory and the output's location to be writable.
fn decide(
    args: &SweepArgs,
    job: &LoadedJob,
    shard: Option<(u64, u64)>,
    layout: &Layout,
) -> Result<Decision, CommandError> {
    let out = args.out();
    let k_max = layout.k.iter().copied().max().unwrap_or(0);
    super::check_task_memory(&job.source, &job.config, k_max, super::available_memory())?;
    super::check_output_location(out)?;
    Ok(output::decide(out, args.policy(), job, shard, layout)?)
}

/// The pure part: simulate one row.
struct SweepCompute {
    config: crate::config::Config,
    tasks: Vec<Task>,
}

enum TaskOutput {
    Ok(Box<TaskResult>),
    Failed(String),
    Interrupted,
}

impl Compute for SweepCompute {
    type Output = TaskOutput;
    fn compute(&self, row: usize, abort: &AtomicBool, check: &dyn Fn()) -> TaskOutput {
        let task = self.tasks[row];
        let progress = |_: usize, _: usize| check();
        let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            simulate_with(
                &self.config,
                &task,
                RunOptions {
                    stop: Some(abort),
                    progress: Some(&progress),
                    initial: None,
                },
            )
        }));
        match run {
            Ok(Ok(r)) => TaskOutput::Ok(Box::new(r)),
            Ok(Err(SimError::Interrupted)) => TaskOutput::Interrupted,
            Ok(Err(e)) => TaskOutput::Failed(e.to_string()),
            Err(p) => {
                let msg = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                TaskOutput::Failed(format!("internal error (panic): {msg}"))
            }
        }
    }
}

struct SweepStore<'a> {
    file: &'a SweepFile,
}

impl Store<TaskOutput> for SweepStore<'_> {
    fn start(&mut self, row: usize, attempt: u32) {
        // Best effort: a failed mark only loses the "running" hint.
        let _ = self.file.mark_running(row, attempt);
    }
    fn store(&mut self, row: usize, attempt: u32, out: TaskOutput, wall: f64) -> Outcome {
        let written = match &out {
            TaskOutput::Ok(r) => self.file.write_result(row, r, wall, attempt),
            TaskOutput::Failed(m) => self.file.write_failure(row, m, wall, attempt),
            TaskOutput::Interrupted => {
                // Abandoned: back to pending (best effort; "running" would also resume).
                let _ = self.file.mark_pending(row);
                return Outcome::Interrupted;
            }
        };
        match (written, out) {
            (Err(e @ crate::store::StoreError::NoSpace { .. }), _) => {
                Outcome::NoSpace(e.to_string())
            }
            (Err(e), _) => Outcome::Fatal(format!("task row {row}: {e}")),
            (Ok(()), TaskOutput::Ok(_)) => Outcome::Done,
            (Ok(()), TaskOutput::Failed(m)) => Outcome::Failed(m),
            (Ok(()), TaskOutput::Interrupted) => Outcome::Interrupted,
        }
    }
}

fn broadcast_string(root: &mpi::topology::Process<'_>, s: &mut String) {
    let mut len = [s.len() as u64];
    root.broadcast_into(&mut len[..]);
    let mut buf = s.clone().into_bytes();
    buf.resize(len[0] as usize, 0);
    root.broadcast_into(&mut buf[..]);
    *s = String::from_utf8(buf).unwrap_or_default();
}

/// Runs `memsweep sweep` on every rank.
pub fn sweep(args: &SweepArgs) -> Result<SweepSummary, CommandError> {
    // Under Open MPI, if the launcher (mpirun or its daemon, our parent) dies, drain instead of
    // running on as an orphan that could write the file concurrently with a resumed sweep
    // (Linux: SIGTERM on parent death). Not for a singleton, whose parent is a shell that may
    // legitimately exit (nohup).
    #[cfg(target_os = "linux")]
    if std::env::var_os("OMPI_COMM_WORLD_SIZE").is_some() {
        // Best effort: if the kernel refuses, the sweep runs as it would without it.
        let _ =
            rustix::process::set_parent_process_death_signal(Some(rustix::process::Signal::TERM));
    }
    let (universe, _threading) = mpi::initialize_with_threading(mpi::Threading::Funneled)
        .ok_or_else(|| CommandError::Other("MPI was already initialized".into()))?;
    let world = universe.world();
    let rank = world.rank();
    // Only rank 0 reports an error; the others exit with its code, silently.
    sweep_ranks(args, &world).map_err(|e| match rank {
        0 => e,
        _ => CommandError::Reported(e.exit_code()),
    })
}

/// The sweep once MPI is up: every rank loads the job, rank 0 negotiates the output (lock,
/// create, resume or grow), then rank 0 schedules and runs tasks while the others work.
fn sweep_ranks(
    args: &SweepArgs,
    world: &mpi::topology::SimpleCommunicator,
) -> Result<SweepSummary, CommandError> {
    let rank = world.rank();
    let term = stop_flag();
    let Inputs { job, shard, layout } = load_inputs(args, rank)?;
    let args = &with_output(args, &job)?;
    let _lock = negotiate_output(args, world, &job, shard, &layout)?;
    let file = SweepFile::open_rw(args.out(), Some(world.as_raw()))?;
    let mut summary = SweepSummary {
        rows: file.layout.rows(),
        ..Default::default()
    };
    let run_result = if rank == 0 {
        run_master(args, world, &job, &file, &term, &mut summary)
    } else {
        let compute = SweepCompute {
            config: job.config.clone(),
            tasks: file.layout.tasks.clone(),
        };
        let grace = Duration::from_secs_f64(args.grace);
        scheduler::worker(
            world,
            &compute,
            &mut SweepStore { file: &file },
            &term,
            grace,
        );
        Ok(())
    };
    let closed = file.close();
    run_result?;
    closed?;
    if rank == 0 && !args.quiet {
        let failed = summary.failed_now;
        log(&format!(
            "memsweep sweep: finished: {} done, {} failed this run ({} finished before) → {}{}",
            summary.done_now,
            failed,
            summary.finished_before,
            args.out().display(),
            if failed > 0 {
                format!(
                    "; see `memsweep status {}` for the errors",
                    args.out().display()
                )
            } else {
                String::new()
            }
        ));
    }
    Ok(summary)
}

/// The stop request: set by SIGTERM, SIGINT or SIGUSR1 (the drain). A second Ctrl-C while
/// stopping exits at once. SIGTERM may legitimately arrive twice (mpirun forwards it, then its
/// daemon sends it again while tearing the job down), so it only ever requests the drain.
fn stop_flag() -> Arc<AtomicBool> {
    let term = Arc::new(AtomicBool::new(false));
    let _ = signal_hook::flag::register_conditional_shutdown(
        signal_hook::consts::SIGINT,
        130,
        Arc::clone(&term),
    );
    for sig in [
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGUSR1,
    ] {
        let _ = signal_hook::flag::register(sig, Arc::clone(&term));
    }
    term
}

/// What a sweep runs: the job, its shard (i, K) if any, and the file layout of those tasks.
struct Inputs {
    job: LoadedJob,
    shard: Option<(u64, u64)>,
    layout: Layout,
}

/// The job, the shard and the file layout, validated (every rank: same files, same answer);
/// rank 0 prints the job's warnings.
fn load_inputs(args: &SweepArgs, rank: i32) -> Result<Inputs, CommandError> {
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    let job = load_job(args.job.as_deref())?;
    if rank == 0 {
        for w in job.warnings() {
            log(&format!("memsweep sweep: warning: {}: {w}", job.source));
        }
    }
    if !(args.grace.is_finite() && args.grace >= 0.0) {
        return Err(InputError::new(
            CLI,
            "--grace",
            format!("must be ≥ 0 seconds (got {})", args.grace),
        )
        .into());
    }
    let layout = job.layout(shard);
    if layout.rows() == 0 {
        return Err(InputError::new(
            CLI,
            "--shard",
            format!(
                "selects no task of the {} tasks of job '{}'",
                job.tasks.len(),
                job.name
            ),
        )
        .into());
    }
    Ok(Inputs { job, shard, layout })
}

/// Rank 0 takes the output's writer lock for the whole sweep (store::lock) and decides about
/// the output (`decide`); every rank follows: refuse, create (under a temporary name, moved into
/// place once complete, so that a kill during the creation never leaves a half-written file
/// that a resume would refuse), grow, or resume. Returns rank 0's lock (None elsewhere).
fn negotiate_output(
    args: &SweepArgs,
    world: &mpi::topology::SimpleCommunicator,
    job: &LoadedJob,
    shard: Option<(u64, u64)>,
    layout: &Layout,
) -> Result<Option<crate::store::lock::WriterLock>, CommandError> {
    let rank = world.rank();
    let root = world.process_at_rank(0);
    let mut decision = [Action::Refuse as u8];
    let mut err: Option<CommandError> = None;
    let mut lock: Option<crate::store::lock::WriterLock> = None;
    let mut skip = HashSet::new();
    if rank == 0 {
        let what = match &args.shard {
            Some(s) => format!("memsweep sweep --shard {s}"),
            None => "memsweep sweep".to_string(),
        };
        match super::check_output_location(args.out())
            .map_err(CommandError::from)
            .and_then(|_| super::lock_output(args.out(), &what))
            .and_then(|l| decide(args, job, shard, layout).map(|a| (l, a)))
        {
            Ok((l, d)) => {
                lock = Some(l);
                decision[0] = d.action as u8;
                skip = d.skip;
            }
            Err(e) => err = Some(e),
        }
    }
    root.broadcast_into(&mut decision[..]);
    if decision[0] == Action::Refuse as u8 {
        return Err(err.unwrap_or_else(|| {
            InputError::whole(args.out().display().to_string(), "refused by rank 0").into()
        }));
    }
    if decision[0] == Action::Create as u8 {
        let mut created = if rank == 0 { utc_now() } else { String::new() };
        broadcast_string(&root, &mut created);
        let mut tmp = if rank == 0 {
            let p = crate::store::lock::partial_path(args.out());
            let _ = std::fs::remove_file(&p);
            p.display().to_string()
        } else {
            String::new()
        };
        broadcast_string(&root, &mut tmp);
        let tmp = PathBuf::from(tmp);
        SweepFile::create(
            &tmp,
            layout.clone(),
            job.provenance(shard, created),
            Some(world.as_raw()),
            rank == 0,
        )?
        .close()?;
        on_rank0(
            world,
            "could not move the new file into place",
            args,
            || {
                if let Some(l) = lock.as_mut() {
                    l.hold(&tmp)?;
                }
                Ok(output::place(&tmp, args.out())?)
            },
        )?;
    }
    if decision[0] == Action::Grow as u8 {
        on_rank0(world, "could not grow the file", args, || {
            match lock.as_mut() {
                Some(l) => Ok(output::grow(
                    args.out(),
                    args.quiet,
                    job,
                    shard,
                    layout,
                    &skip,
                    l,
                )?),
                None => Err(CommandError::Other("rank 0 holds no lock".into())),
            }
        })?;
    }
    Ok(lock)
}

/// Runs `f` on rank 0 and tells every rank whether it worked; rank 0 returns its error, the
/// others "rank 0 `what`".
fn on_rank0(
    world: &mpi::topology::SimpleCommunicator,
    what: &str,
    args: &SweepArgs,
    f: impl FnOnce() -> Result<(), CommandError>,
) -> Result<(), CommandError> {
    let mut ok = [1u8];
    let mut error = None;
    if world.rank() == 0 {
        if let Err(e) = f() {
            ok[0] = 0;
            error = Some(e);
        }
    }
    world.process_at_rank(0).broadcast_into(&mut ok[..]);
    match ok[0] {
        1 => Ok(()),
        _ => Err(error.unwrap_or_else(|| {
            CommandError::Other(format!("{}: rank 0 {what}", args.out().display()))
        })),
    }
}

/// The queue of rows to run: pending and running ones (and failed ones with --retry-failed),
/// longest task first, ties by row; with each row's next attempt number. Also the count of
/// rows finished before this run (retried failures not counted).
fn plan_queue(file: &SweepFile, args: &SweepArgs) -> Result<(Plan, usize), CommandError> {
    let statuses = file.statuses()?;
    let attempts = file.attempts()?;
    let mut queue: Vec<usize> = (0..statuses.len())
        .filter(|&r| {
            matches!(statuses[r], Status::Pending | Status::Running)
                || (args.retry_failed && statuses[r] == Status::Failed)
        })
        .collect();
    let cost = |r: usize| file.layout.steps(r);
    queue.sort_by(|&a, &b| cost(b).cmp(&cost(a)).then(a.cmp(&b)));
    let finished = statuses
        .iter()
        .filter(|s| match s {
            Status::Done => true,
            Status::Failed => !args.retry_failed,
            _ => false,
        })
        .count();
    let plan = Plan {
        queue,
        attempt: attempts.iter().map(|a| a + 1).collect(),
    };
    Ok((plan, finished))
}

/// Rank 0's part: the queue, the progress output and the scheduler's master loop; fills in the
/// summary and returns the run's own error (a fatal store error, or a stop request with tasks
/// left: `Interrupted`, exit code 3).
fn run_master(
    args: &SweepArgs,
    world: &mpi::topology::SimpleCommunicator,
    job: &LoadedJob,
    file: &SweepFile,
    term: &AtomicBool,
    summary: &mut SweepSummary,
) -> Result<(), CommandError> {
    let compute = Arc::new(SweepCompute {
        config: job.config.clone(),
        tasks: file.layout.tasks.clone(),
    });
    let (plan, finished_before) = plan_queue(file, args)?;
    summary.finished_before = finished_before;
    let steps = |r: usize| file.layout.steps(r);
    let to_run: u128 = plan.queue.iter().map(|&r| steps(r)).sum();
    let mut progress = Progress::new(
        summary.rows,
        summary.finished_before,
        to_run as u64,
        args.quiet,
    );
    if !args.quiet {
        announce(&progress, args, world, job, plan.queue.len(), summary.rows);
    }
    let tasks = file.layout.tasks.clone();
    let quiet = args.quiet;
    let mut on_report = |rep: &Report| {
        let label = tasks[rep.row].label();
        report_task(&mut progress, &label, steps(rep.row) as u64, rep, quiet)
    };
    let grace_s = args.grace;
    let resume = resume_command(args);
    let mut on_drain = |busy: usize| {
        // Said at once (even with --quiet): under mpirun a SIGTERM tears the job down a
        // second later.
        log(&format!("memsweep sweep: stop requested: handing out no more tasks, {busy} in flight (grace {grace_s} s); the file stays consistent. Resume with the same command: {resume}"));
    };
    let tally = scheduler::master(
        world,
        plan,
        compute,
        &mut SweepStore { file },
        MasterOptions {
            master_computes: !args.dedicated_master,
            term,
            grace: Duration::from_secs_f64(args.grace),
            on_report: &mut on_report,
            on_drain: &mut on_drain,
        },
    );
    progress.finish();
    settle(args, &tally, summary)
}

/// The opening line of a sweep: the job, how many tasks run on how many ranks, the output.
fn announce(
    progress: &Progress,
    args: &SweepArgs,
    world: &mpi::topology::SimpleCommunicator,
    job: &LoadedJob,
    queued: usize,
    rows: usize,
) {
    progress.note(&format!(
        "memsweep sweep: job '{}' ({}), {} of {} tasks to run on {} rank(s){} → {}",
        job.name,
        job.source,
        queued,
        rows,
        world.size(),
        if args.dedicated_master && world.size() > 1 {
            " (rank 0 schedules only)"
        } else {
            ""
        },
        args.out().display()
    ));
}

/// The progress output for one report of the master: a finished or failed task of `steps`
/// steps, an abandoned one (unless `quiet`), or a store error.
fn report_task(progress: &mut Progress, label: &str, steps: u64, rep: &Report, quiet: bool) {
    match &rep.outcome {
        Outcome::Done => progress.finished(label, steps, rep.wall_seconds, None),
        Outcome::Failed(m) => progress.finished(label, steps, rep.wall_seconds, Some(m)),
        Outcome::Interrupted if !quiet => progress.note(&format!(
            "{label}: abandoned (stop request); it will run again on resume"
        )),
        Outcome::Interrupted | Outcome::NotStarted => {}
        Outcome::Fatal(m) | Outcome::NoSpace(m) => {
            progress.note(&format!("{label}: cannot store the result: {m}"))
        }
    }
}

/// Fills in the summary from the master's tally; returns the run's error: a fatal store error,
/// or a stop request with tasks left (`Interrupted`).
fn settle(
    args: &SweepArgs,
    tally: &scheduler::Tally,
    summary: &mut SweepSummary,
) -> Result<(), CommandError> {
    summary.done_now = tally.done;
    summary.failed_now = tally.failed;
    summary.remaining = tally.interrupted + tally.not_started;
    if let (Some(m), true) = (&tally.fatal, tally.no_space) {
        let unfinished = summary.rows - summary.finished_before - tally.done - tally.failed;
        return Err(CommandError::NoSpace(format!(
            "stopped: {m}; {} tasks finished now, {unfinished} left unfinished; every finished task is intact in {}. Free space, then resume with the same command: {}",
            tally.done + tally.failed,
            args.out().display(),
            resume_command(args)
        )));
    }
    if let Some(m) = &tally.fatal {
        return Err(CommandError::Other(format!("stopped: {m}")));
    }
    if tally.stopped_by_request && summary.remaining > 0 {
        let msg = format!(
            "stopped on request: {} tasks finished now, {} left unfinished; {} is consistent. Resume with the same command: {}",
            tally.done + tally.failed,
            summary.remaining,
            args.out().display(),
            resume_command(args)
        );
        // Said now, before the collective close: under `mpirun`, a SIGTERM also makes mpirun
        // tear the job down about a second later (the file is consistent either way, since
        // every finished task's rows and status are already written).
        log(&format!("memsweep sweep: {msg}"));
        return Err(CommandError::Interrupted(msg));
    }
    Ok(())
}

/// The command line that resumes this sweep.
pub fn resume_command(args: &SweepArgs) -> String {
    let mut s = String::from("memsweep sweep");
    if let Some(j) = &args.job {
        s += &format!(" {}", j.display());
    }
    s += &format!(" -o {}", args.out().display());
    if let Some(sh) = &args.shard {
        s += &format!(" --shard {sh}");
    }
    s
}
