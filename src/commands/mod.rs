//! The subcommands behind the CLI (`main.rs` only parses and dispatches). Each returns a
//! [`CommandError`], whose exit code is 2 for bad input (a damaged or unwritable file
//! included), 3 for a run interrupted by a signal or a full disk (resumable) and 1 for anything
//! else.

pub mod bench;
pub mod config;
pub mod export;
pub mod initial;
pub mod merge;
pub mod plan;
pub mod report;
pub mod run;
pub mod status;
pub mod sweep;

use crate::error::{InputError, SimError};
use crate::store::StoreError;

/// Exit code for bad input (files, keys, ranges, arguments, existing outputs).
pub const EXIT_INPUT: i32 = 2;
/// Exit code for a run stopped by SIGTERM/SIGINT, or by a full disk (resumable).
pub const EXIT_INTERRUPTED: i32 = 3;

/// What a command can fail with.
#[derive(Debug, thiserror::Error)]
pub enum CommandError {
    /// Bad input (a file, key, range or argument): exit code 2.
    #[error("{0}")]
    Input(#[from] InputError),
    /// A store error: exit code 2 for a damaged or unwritable file, 3 for a full disk, else 1.
    #[error("{0}")]
    Store(#[from] StoreError),
    /// A task that could not produce a result: exit code 2 for bad input, 3 for an interrupted
    /// run, else 1.
    #[error("{0}")]
    Sim(#[from] SimError),
    /// Stopped by a signal; the message says how to resume.
    #[error("{0}")]
    Interrupted(String),
    /// Stopped by a full disk (the message names the device and how to resume): exit code 3.
    #[error("{0}")]
    NoSpace(String),
    /// Anything else: exit code 1.
    #[error("{0}")]
    Other(String),
    /// An error another process (rank 0 of the MPI job) reports: exit with this code, silently.
    #[error("exit code {0} (reported by rank 0)")]
    Reported(i32),
}

impl From<crate::store::lock::LockError> for CommandError {
    fn from(e: crate::store::lock::LockError) -> Self {
        match e {
            crate::store::lock::LockError::Held { output, message } => {
                InputError::whole(output, message).into()
            }
            crate::store::lock::LockError::Io(m) => CommandError::Other(m),
        }
    }
}

/// Takes the writer lock of `output` for `command` (`store::lock`) — the sidecar's and, if the
/// output exists, the lock on the file itself — then removes the temporary files that dead
/// earlier writers of it left behind.
pub fn lock_output(
    output: &std::path::Path,
    command: &str,
) -> Result<crate::store::lock::WriterLock, CommandError> {
    let mut lock = crate::store::lock::WriterLock::acquire(output, command, &utc_now())?;
    if output.is_file() {
        lock.hold(output)?;
    }
    crate::store::lock::remove_dead_partials(output);
    Ok(lock)
}

impl From<crate::sweep::output::OutputError> for CommandError {
    fn from(e: crate::sweep::output::OutputError) -> Self {
        use crate::sweep::output::OutputError;
        match e {
            OutputError::Input(e) => e.into(),
            OutputError::Store(e) => e.into(),
            OutputError::Lock(e) => e.into(),
            OutputError::Other(m) => CommandError::Other(m),
        }
    }
}

impl CommandError {
    /// The process's exit code: [`EXIT_INPUT`] for bad input, [`EXIT_INTERRUPTED`] for a signal
    /// or a full disk, the reported code for [`CommandError::Reported`], else 1.
    pub fn exit_code(&self) -> i32 {
        match self {
            CommandError::Input(_) => EXIT_INPUT,
            CommandError::Store(StoreError::Input { .. }) => EXIT_INPUT,
            CommandError::Store(StoreError::NoSpace { .. }) => EXIT_INTERRUPTED,
            CommandError::Sim(SimError::Input(_)) => EXIT_INPUT,
            CommandError::Interrupted(_)
            | CommandError::NoSpace(_)
            | CommandError::Sim(SimError::Interrupted) => EXIT_INTERRUPTED,
            CommandError::Reported(code) => *code,
            _ => 1,
        }
    }
}

pub use crate::sweep::progress::utc_now;

/// How errors name the command line as their source.
pub const CLI: &str = "command line";

/// Bytes in binary units ("12.30 MiB", "4.56 GiB"), as indicatif writes them.
pub fn human_bytes(b: u64) -> String {
    indicatif::HumanBytes(b).to_string()
}

/// Memory this machine can give a new process now: `MemAvailable` of /proc/meminfo (None where
/// there is no such file, e.g. not Linux).
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib.saturating_mul(1024))
}

/// Refuses a task that cannot fit in this machine's available memory even alone (it would be
/// killed hours later, when its snapshots and curve have grown). `source` is the file the
/// sizes come from, `k` the largest number of steps per amplitude of the tasks to run.
pub fn check_task_memory(
    source: &str,
    config: &crate::config::Config,
    k: usize,
    available: Option<u64>,
) -> Result<(), InputError> {
    let Some(avail) = available else {
        return Ok(());
    };
    let m = crate::simulate::task_memory(config, k);
    if m.total() <= avail {
        return Ok(());
    }
    Err(InputError::new(
        source,
        "[system] n, [drive] cycles",
        format!(
            "must let one task fit in memory: N = {}, T = {} cycles, K = {k} steps per amplitude need at least {} (working set {}, snapshots {}, curve {}), but this machine has {} available (MemAvailable); reduce N, the cycles or the amplitude, or set [record] snapshots = false",
            config.system.n,
            config.drive.cycles,
            human_bytes(m.total()),
            human_bytes(m.working_set),
            human_bytes(m.snapshots),
            human_bytes(m.curve),
            human_bytes(avail)
        ),
    ))
}

/// Refuses an output path that cannot be written: its directory is missing or cannot be
/// written (permission denied, a read-only file system: the writer's lock file and temporary
/// files go there), it is a directory itself, or it exists and cannot be written.
pub fn check_output_location(path: &std::path::Path) -> Result<(), InputError> {
    let shown = path.display().to_string();
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    if !parent.is_dir() {
        return Err(InputError::new(
            shown,
            "-o",
            format!(
                "cannot be written: directory '{}' does not exist",
                parent.display()
            ),
        ));
    }
    if path.is_dir() {
        return Err(InputError::new(
            shown,
            "-o",
            "is a directory; give a file name".to_string(),
        ));
    }
    if path.exists() {
        if let Err(crate::store::StoreError::Input { message, .. }) =
            crate::store::error::check_writable(path)
        {
            return Err(InputError::whole(shown, message));
        }
    }
    if let Err(e) = rustix::fs::access(parent, rustix::fs::Access::WRITE_OK) {
        let why = match e {
            rustix::io::Errno::ROFS => "read-only file system".to_string(),
            rustix::io::Errno::ACCESS | rustix::io::Errno::PERM => "permission denied".to_string(),
            e => e.to_string(),
        };
        return Err(InputError::whole(
            shown,
            format!(
                "cannot write in directory '{}' (where the output, its lock file and its temporary files go): {why}; nothing was changed",
                parent.display()
            ),
        ));
    }
    Ok(())
}

/// Refuses an existing output unless `force`, and an output that cannot be created
/// ([`check_output_location`]). `force` is None for a command without a `--force` flag
/// (`merge`), so that the message does not offer one.
pub fn check_output(
    path: &std::path::Path,
    force: Option<bool>,
    what: &str,
) -> Result<(), InputError> {
    check_output_location(path)?;
    let shown = path.display().to_string();
    if path.exists() && force != Some(true) {
        let unless = if force.is_some() {
            " without --force"
        } else {
            ""
        };
        return Err(InputError::new(
            shown,
            "-o",
            format!(
                "already exists; {what} never overwrites an output{unless} (nothing was changed)"
            ),
        ));
    }
    Ok(())
}
