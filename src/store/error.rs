//! Why a sweep file could not be used ([`StoreError`]), and what a failed write or an unusable
//! path says: no space left (naming the device and what was needed, [`write_error`]),
//! permission denied, a read-only file system, another I/O error; a failed read of a file
//! opened for reading is a damaged file.

use std::path::{Path, PathBuf};

/// Why a file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The file is not what it must be (not HDF5, truncated, damaged, another job, not
    /// writable, …): exit code 2.
    #[error("{path}: {message}")]
    Input {
        /// The file, as shown.
        path: String,
        /// What is wrong with it, shown after the path.
        message: String,
    },
    /// A write found no space left on the device: resumable once there is room (exit code 3).
    #[error("{path}: {message}")]
    NoSpace {
        /// The file being written.
        path: String,
        /// The device, what the write needed and what is free.
        message: String,
    },
    /// Another I/O or library error while reading or writing.
    #[error("{path}: HDF5 error: {message}")]
    Io {
        /// The file.
        path: String,
        /// The HDF5 error (for a write, after what was being written).
        message: String,
    },
}

pub(super) type Result<T> = std::result::Result<T, StoreError>;

pub(super) fn io_err(path: &Path) -> impl Fn(hdf5::Error) -> StoreError + '_ {
    move |e| StoreError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// The refusal of a file opened for reading whose `what` cannot be read: it is damaged (or the
/// device fails).
pub(super) fn damaged(path: &Path, what: &str, e: &hdf5::Error) -> StoreError {
    StoreError::Input {
        path: path.display().to_string(),
        message: format!("is damaged: {what} cannot be read ({})", error_detail(e)),
    }
}

/// Every frame of an HDF5 error stack with its detail, joined: where the cause (an errno, an
/// MPI error string) is said.
pub(super) fn error_detail(e: &hdf5::Error) -> String {
    match e.stack() {
        Some(stack) if !stack.is_empty() => {
            let mut parts: Vec<String> = Vec::new();
            for f in stack.iter() {
                let d = f.detail().unwrap_or_else(|| f.desc().to_string());
                if !parts.contains(&d) {
                    parts.push(d);
                }
            }
            parts.join("; ")
        }
        _ => e.to_string(),
    }
}

/// The file system holding `path`: (its device or source, its mount point), from
/// /proc/self/mountinfo (None where that cannot be read).
pub fn mount_of(path: &Path) -> Option<(String, PathBuf)> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let dir = std::fs::canonicalize(dir).ok()?;
    let info = std::fs::read_to_string("/proc/self/mountinfo").ok()?;
    let mut best: Option<(String, PathBuf)> = None;
    for line in info.lines() {
        let fields: Vec<&str> = line.split(' ').collect();
        let Some(sep) = fields.iter().position(|&f| f == "-") else {
            continue;
        };
        let (Some(mnt), Some(source)) = (fields.get(4), fields.get(sep + 2)) else {
            continue;
        };
        // Octal escapes (\040 for a space) as the kernel writes them.
        let mnt = PathBuf::from(mnt.replace("\\040", " "));
        if dir.starts_with(&mnt)
            && best
                .as_ref()
                .is_none_or(|(_, b)| mnt.as_os_str().len() >= b.as_os_str().len())
        {
            best = Some((source.to_string(), mnt));
        }
    }
    best
}

/// Free bytes for an unprivileged writer on the file system holding `path`'s directory.
pub fn free_bytes(path: &Path) -> Option<u64> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let st = rustix::fs::statvfs(dir).ok()?;
    Some(st.f_bavail.saturating_mul(st.f_frsize))
}

/// What a failed write of `path` means (module doc): no space left on its device — the error
/// says so (ENOSPC, MPI_ERR_NO_SPACE), or less than `needed` bytes are free — is
/// [`StoreError::NoSpace`], naming the device, its mount point, what `what` needed and what is
/// free; permission denied or a read-only file system is [`StoreError::Input`]; anything else
/// [`StoreError::Io`].
pub fn write_error(path: &Path, e: &hdf5::Error, what: &str, needed: u64) -> StoreError {
    let detail = error_detail(e);
    let shown = path.display().to_string();
    let lower = detail.to_lowercase();
    let free = free_bytes(path);
    let said_no_space = lower.contains("no space left")
        || lower.contains("errno = 28,")
        || lower.contains("mpi_err_no_space")
        || lower.contains("disk quota exceeded")
        || lower.contains("errno = 122,");
    if said_no_space || free.is_some_and(|f| f < needed) {
        let device = match mount_of(path) {
            Some((source, mnt)) => format!("{source} (mounted at {})", mnt.display()),
            None => "its device".to_string(),
        };
        return StoreError::NoSpace {
            path: shown,
            message: format!(
                "no space left on {device}: writing {what} needs {needed} bytes ({}), {} free",
                indicatif::HumanBytes(needed),
                free.map_or("an unknown amount".to_string(), |f| format!(
                    "{f} bytes ({})",
                    indicatif::HumanBytes(f)
                ))
            ),
        };
    }
    for (marks, why) in [
        (
            &["permission denied", "errno = 13,"][..],
            "permission denied",
        ),
        (
            &["read-only file system", "errno = 30,"][..],
            "read-only file system",
        ),
    ] {
        if marks.iter().any(|m| lower.contains(m)) {
            return StoreError::Input {
                path: shown.clone(),
                message: format!("cannot write {shown}: {why} (while writing {what})"),
            };
        }
    }
    StoreError::Io {
        path: shown,
        message: format!("writing {what}: {detail}"),
    }
}

/// Refuses a path that does not exist or is not a regular file (`shown` names it).
pub(super) fn check_regular_file(path: &Path, shown: &str) -> Result<()> {
    match std::fs::metadata(path) {
        Err(_) => Err(StoreError::Input {
            path: shown.to_string(),
            message: "no such file".into(),
        }),
        Ok(m) if !m.is_file() => Err(StoreError::Input {
            path: shown.to_string(),
            message: "is not a regular file".into(),
        }),
        Ok(_) => Ok(()),
    }
}

/// Refuses a file that cannot be opened for writing, saying why (permission denied, a read-only
/// file system) instead of letting HDF5's open fail with a message about the format.
pub fn check_writable(path: &Path) -> Result<()> {
    match std::fs::OpenOptions::new().write(true).open(path) {
        Ok(_) => Ok(()),
        Err(e) => {
            let why = match e.raw_os_error() {
                Some(libc::EACCES) | Some(libc::EPERM) => "permission denied".to_string(),
                Some(libc::EROFS) => "read-only file system".to_string(),
                _ => e.to_string(),
            };
            Err(StoreError::Input {
                path: path.display().to_string(),
                message: format!(
                    "cannot write {}: {why}; nothing was changed",
                    path.display()
                ),
            })
        }
    }
}
