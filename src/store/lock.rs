//! One writer per result file, and the temporary files writers leave behind.
//!
//! **The lock.** Every command that writes a result file (`run`, `sweep` and a shard — rank 0
//! for an MPI job — and `merge`) holds an exclusive advisory lock on a sidecar file `OUT.lock`
//! for its whole run: `flock(2)` through `std::fs::File::try_lock`. The sidecar records the
//! holder's host, PID, start time and command. A second writer is refused (exit 2) with that
//! record; readers (`status`, `report`) never take it and are never blocked. The kernel
//! releases the lock when its holder dies, however it dies, so a lock that can be taken while
//! the sidecar still names another holder is stale: it is taken over with a message. The
//! sidecar is removed when the writer finishes.
//!
//! **The lock on the output itself.** A writer also holds a lock on the output file (on the
//! temporary file it creates, before moving it into place): an open-file-description record
//! lock (`fcntl(F_OFD_SETLK)`, shared) on one byte far beyond any data, so that it never meets
//! HDF5's own `flock` or MPI-IO's byte-range locks. Before taking it, a writer asks the kernel
//! (`F_OFD_GETLK`) whether another process holds one: then it refuses, as for a held sidecar.
//! So a second writer is refused even if the sidecar was removed by hand while the first runs;
//! the sidecar still orders writers among themselves (two writers that both find the sidecar
//! gone can race only if they start within the same instant). Readers take neither lock.
//!
//! Guarantees: on a local file system, exactly one writer at a time. On network file systems
//! the lock is as strong as the file system's advisory locking: Linux NFS (v4, and v3 with
//! lockd) maps flock to POSIX locks that all clients see; Lustre needs the `flock` mount option
//! (with `localflock` or none, the lock only excludes writers on the same node); some FUSE file
//! systems ignore it. Use one output per job array element (`--shard`), as the SLURM scripts
//! do, and the question does not arise.
//!
//! **Orphans.** A new file is created as `.OUT.partial-PID` and moved into place complete; a kill
//! during the creation leaves that temporary file. `status` lists them; a writer that holds the
//! lock removes those whose PID is not a running process on this host, and says so.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// The sidecar lock path of an output.
pub fn lock_path(output: &Path) -> PathBuf {
    let name = output
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "out.h5".into());
    output.with_file_name(format!("{name}.lock"))
}

/// This machine's host name (from the kernel; "unknown" if it cannot be read).
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

/// Whether `pid` is a running process on this host.
pub fn pid_alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// The exclusive lock of one output, held until dropped (then the sidecar is removed): the
/// sidecar's lock and the locks on the output files it holds ([`WriterLock::hold`]).
#[derive(Debug)]
pub struct WriterLock {
    file: File,
    path: PathBuf,
    /// Open descriptions of the output (or of its temporary file) with the record lock.
    held: Vec<File>,
}

/// The byte of the output that the writer's record lock covers (module doc).
const OUTPUT_LOCK_BYTE: i64 = 1 << 62;

/// A `struct flock` for the writer's byte of `kind` (F_RDLCK, F_WRLCK).
#[cfg(target_os = "linux")]
fn output_flock(kind: libc::c_int) -> libc::flock {
    // SAFETY: `flock` is a plain C struct; all-zero is a valid value (l_pid must be 0 for OFD
    // locks).
    let mut fl: libc::flock = unsafe { std::mem::zeroed() };
    fl.l_type = kind as libc::c_short;
    fl.l_whence = libc::SEEK_SET as libc::c_short;
    fl.l_start = OUTPUT_LOCK_BYTE;
    fl.l_len = 1;
    fl
}

/// Takes the writer's record lock on `file` (module doc): Ok(false) if another process holds
/// one.
#[cfg(target_os = "linux")]
fn lock_output_file(file: &File) -> std::io::Result<bool> {
    use std::os::fd::AsRawFd;
    let fd = file.as_raw_fd();
    let mut probe = output_flock(libc::F_WRLCK);
    // SAFETY: fcntl on a descriptor this function owns, with a valid `flock`.
    if unsafe { libc::fcntl(fd, libc::F_OFD_GETLK, &mut probe) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    if probe.l_type != libc::F_UNLCK as libc::c_short {
        return Ok(false);
    }
    let lock = output_flock(libc::F_RDLCK);
    // SAFETY: as above.
    if unsafe { libc::fcntl(fd, libc::F_OFD_SETLK, &lock) } != 0 {
        let e = std::io::Error::last_os_error();
        return match e.raw_os_error() {
            Some(libc::EAGAIN) | Some(libc::EACCES) => Ok(false),
            _ => Err(e),
        };
    }
    Ok(true)
}

/// Elsewhere the sidecar alone locks.
#[cfg(not(target_os = "linux"))]
fn lock_output_file(_file: &File) -> std::io::Result<bool> {
    Ok(true)
}

/// Why the lock was not taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another live writer holds it; the message names it.
    #[error("{output}: {message}")]
    Held {
        /// The output, or the file [`WriterLock::hold`] was asked to lock.
        output: String,
        /// Who holds the lock, and what to do.
        message: String,
    },
    /// The sidecar cannot be created or locked (permissions, file system).
    #[error("{0}")]
    Io(String),
}

impl WriterLock {
    /// Takes the lock of `output` for the command `command`, started at `started` (for the
    /// record). A stale record (its holder is gone) is reported on stderr and replaced.
    pub fn acquire(output: &Path, command: &str, started: &str) -> Result<WriterLock, LockError> {
        let path = lock_path(output);
        let shown = path.display().to_string();
        loop {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(|e| LockError::Io(format!("{shown}: cannot create the lock file: {e}")))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(TryLockError::WouldBlock) => {
                    let mut record = String::new();
                    let _ = file.read_to_string(&mut record);
                    return Err(LockError::Held {
                        output: output.display().to_string(),
                        message: format!(
                            "is being written by another memsweep ({}; lock file {shown}): nothing was changed; wait for it to finish or stop it (readers such as status and report may open the file meanwhile)",
                            describe(&record)
                        ),
                    });
                }
                Err(TryLockError::Error(e)) => {
                    return Err(LockError::Io(format!(
                        "{shown}: cannot lock (the file system may not support advisory locks): {e}"
                    )))
                }
            }
            // The previous holder may have removed the sidecar between our open and our lock:
            // then we hold a lock on an unlinked file; open the path again.
            let same = match (file.metadata(), std::fs::metadata(&path)) {
                (Ok(a), Ok(b)) => {
                    use std::os::unix::fs::MetadataExt;
                    a.ino() == b.ino() && a.dev() == b.dev()
                }
                _ => false,
            };
            if !same {
                continue;
            }
            let mut old = String::new();
            let _ = file.read_to_string(&mut old);
            if !old.trim().is_empty() {
                eprintln!(
                    "memsweep: taking over the lock of {} left by a writer that is no longer running ({})",
                    output.display(),
                    describe(&old)
                );
            }
            let record = format!(
                "host {}\npid {}\nstarted {started}\ncommand {command}\n",
                host_name(),
                std::process::id(),
            );
            file.set_len(0)
                .and_then(|_| file.rewind())
                .and_then(|_| file.write_all(record.as_bytes()))
                .and_then(|_| file.sync_all())
                .map_err(|e| {
                    LockError::Io(format!("{shown}: cannot write the lock record: {e}"))
                })?;
            return Ok(WriterLock {
                file,
                path,
                held: Vec::new(),
            });
        }
    }

    /// Also locks the file `file` (the output, or the temporary file that becomes it) for as
    /// long as this lock is held; refused if another writer holds that file's lock (module doc),
    /// which happens when the sidecar was removed while that writer runs.
    pub fn hold(&mut self, file: &Path) -> Result<(), LockError> {
        let shown = file.display().to_string();
        let f = OpenOptions::new()
            .read(true)
            .write(true)
            .open(file)
            .map_err(|e| LockError::Io(format!("{shown}: cannot open it to lock it: {e}")))?;
        match lock_output_file(&f) {
            Ok(true) => {
                self.held.push(f);
                Ok(())
            }
            Ok(false) => Err(LockError::Held {
                output: shown,
                message: format!(
                    "is being written by another memsweep, which holds the writer lock on the file itself (its lock file {} is missing: was it removed by hand?): nothing was changed; wait for it to finish or stop it",
                    self.path.display()
                ),
            }),
            Err(e) => Err(LockError::Io(format!(
                "{shown}: cannot lock (the file system may not support record locks): {e}"
            ))),
        }
    }
}

impl Drop for WriterLock {
    fn drop(&mut self) {
        // Remove the sidecar while still holding the lock (a waiting writer re-checks the inode).
        let _ = std::fs::remove_file(&self.path);
        self.held.clear();
        let _ = self.file.unlock();
    }
}

/// The writer named by the lock file of `output`, if there is one: (its record as "pid P on host
/// H, since T", whether that process is running on this host). Reads only: never takes the lock.
pub fn holder(output: &Path) -> Option<(String, bool)> {
    let record = std::fs::read_to_string(lock_path(output)).ok()?;
    let field = |k: &str| {
        record
            .lines()
            .find_map(|l| l.strip_prefix(k).map(|v| v.trim().to_string()))
    };
    let alive = field("host ").as_deref() == Some(host_name().as_str())
        && field("pid ")
            .and_then(|p| p.parse().ok())
            .is_some_and(pid_alive);
    Some((describe(&record), alive))
}

/// "pid P on host H, since T" from a lock record.
fn describe(record: &str) -> String {
    let field = |k: &str| {
        record
            .lines()
            .find_map(|l| l.strip_prefix(k).map(|v| v.trim().to_string()))
            .unwrap_or_else(|| "?".into())
    };
    format!(
        "pid {} on host {}, since {}",
        field("pid "),
        field("host "),
        field("started ")
    )
}

/// A leftover temporary file of an output.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Orphan {
    /// The temporary file.
    pub path: PathBuf,
    /// The PID its name ends in: the process that created it.
    pub pid: u32,
    /// Its creator is a running process on this host.
    pub alive: bool,
}

/// The temporary sibling of `output` that this process creates it under, `.OUT.partial-PID`,
/// for an atomic write (moved into place complete).
pub fn partial_path(output: &Path) -> PathBuf {
    let name = output
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "out.h5".into());
    output.with_file_name(format!(".{name}.partial-{}", std::process::id()))
}

/// The temporary files `.OUT.partial-PID` next to `output`.
pub fn partial_files(output: &Path) -> Vec<Orphan> {
    let Some(name) = output.file_name().map(|n| n.to_string_lossy().to_string()) else {
        return Vec::new();
    };
    let dir = match output.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let prefix = format!(".{name}.partial-");
    let mut out: Vec<Orphan> = std::fs::read_dir(&dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let f = e.file_name().to_string_lossy().to_string();
            let pid: u32 = f.strip_prefix(&prefix)?.parse().ok()?;
            Some(Orphan {
                path: e.path(),
                pid,
                alive: pid_alive(pid),
            })
        })
        .collect();
    out.sort_by(|a, b| a.path.cmp(&b.path));
    out
}

/// Removes the orphans of `output` whose creator is not running on this host (call with the
/// output's lock held); says so on stderr. Returns the removed paths.
pub fn remove_dead_partials(output: &Path) -> Vec<PathBuf> {
    let mut removed = Vec::new();
    for o in partial_files(output) {
        if !o.alive && o.pid != std::process::id() && std::fs::remove_file(&o.path).is_ok() {
            eprintln!(
                "memsweep: removed {}, left by an earlier run (pid {}, no longer running) while it created {}",
                o.path.display(),
                o.pid,
                output.display()
            );
            removed.push(o.path);
        }
    }
    removed
}
