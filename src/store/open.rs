//! Opening an existing sweep file: telling a locked, unwritable or foreign file apart, checking
//! its format and version, and reading its provenance, layout and task table.

use super::create::*;
use super::error::*;
use super::file::RawComm;
use super::schema::*;
use crate::task::{Protocol, Task};
use hdf5::File;
use std::path::Path;

/// Opens an existing file (read-write when `rw`), telling a locked file, one that cannot be
/// written and one that is not HDF5 at all apart.
pub(super) fn open_hdf5(path: &Path, shown: &str, comm: Option<RawComm>, rw: bool) -> Result<File> {
    if rw {
        check_writable(path)?;
    }
    let builder = file_options(comm);
    let opened = if rw {
        builder.open_rw(path)
    } else {
        builder.open(path)
    };
    opened.map_err(|err| {
        let text = error_detail(&err);
        let message = if text.contains("unable to lock file") {
            "is locked by another process (HDF5 file locking); if no other program has it open, retry with HDF5_USE_FILE_LOCKING=FALSE".to_string()
        } else {
            format!("is not a readable HDF5 file (truncated, damaged, or not HDF5: {})", err.to_string().lines().next().unwrap_or("open failed"))
        };
        StoreError::Input { path: shown.to_string(), message }
    })
}

/// The refusal of an HDF5 file that is not memsweep's, saying `what` is wrong.
pub(super) fn not_ours(shown: &str, what: &str) -> StoreError {
    StoreError::Input {
        path: shown.to_string(),
        message: format!("is not a memsweep sweep file ({what})"),
    }
}

/// Checks the `format` and `format_version` attributes: versions `OLDEST_READ_VERSION` to
/// `FORMAT_VERSION` are read (`OLDEST_READ_VERSION`'s doc says why version 4 is).
pub(super) fn check_format(file: &File, shown: &str) -> Result<()> {
    let format =
        read_str_attr(file, "format").map_err(|_| not_ours(shown, "no 'format' attribute"))?;
    if format != FORMAT {
        return Err(not_ours(shown, &format!("format '{format}'")));
    }
    let version =
        read_u64_attr(file, "format_version").map_err(|_| not_ours(shown, "no format_version"))?;
    if !(OLDEST_READ_VERSION as u64..=FORMAT_VERSION as u64).contains(&version) {
        return Err(StoreError::Input {
            path: shown.to_string(),
            message: format!(
                "has format version {version}; this memsweep reads versions {OLDEST_READ_VERSION} to {FORMAT_VERSION}{}",
                if version < OLDEST_READ_VERSION as u64 {
                    " (files before version 4 have no row checksums)"
                } else {
                    " (written by a newer memsweep)"
                }
            ),
        });
    }
    Ok(())
}

/// Reads the provenance from the root attributes.
pub(super) fn read_provenance(file: &File) -> hdf5::Result<Provenance> {
    let s = |k: &str| read_str_attr(file, k);
    Ok(Provenance {
        kind: s("kind")?,
        job_name: s("job_name")?,
        job_text: s("job_text")?,
        config_text: s("config_text")?,
        job_hash: s("job_hash")?,
        config_hash: s("config_hash")?,
        memsweep_version: s("memsweep_version")?,
        git_commit: s("git_commit")?,
        created: s("created")?,
        shard: s("shard")?,
        warnings: s("warnings")?,
        job_tasks: read_u64_attr(file, "job_tasks")?,
    })
}

/// Reads the layout from the root attributes and the task table, and checks that the stored
/// slot offsets are the ones it gives. `e` reports HDF5 errors.
pub(super) fn read_layout(
    file: &File,
    shown: &str,
    e: &dyn Fn(hdf5::Error) -> StoreError,
) -> Result<Layout> {
    let cycles = read_u64_attr(file, "cycles").map_err(e)? as usize;
    let n = read_u64_attr(file, "n").map_err(e)? as usize;
    let record_curve = read_u64_attr(file, "record_curve").map_err(e)? != 0;
    let record_snapshots = read_u64_attr(file, "record_snapshots").map_err(e)? != 0;
    let u = |name: &str| read_task_u64(file, name).map_err(e);
    let (tasks, ks) = read_tasks(file, shown, e)?;
    let layout = Layout::new(
        tasks,
        ks.iter().map(|&k| k as usize).collect(),
        cycles,
        n,
        record_curve,
        record_snapshots,
    );
    if u("curve_offset")? != layout.curve_offset || u("drop_offset")? != layout.drop_offset {
        return Err(not_ours(shown, "inconsistent offsets"));
    }
    Ok(layout)
}

/// Reads the u64 column `/tasks/<name>`.
pub(super) fn read_task_u64(file: &File, name: &str) -> hdf5::Result<Vec<u64>> {
    file.dataset(&format!("tasks/{name}"))
        .and_then(|d| d.read_raw::<u64>())
}

/// Reads the tasks of the task table and their steps per amplitude K.
pub(super) fn read_tasks(
    file: &File,
    shown: &str,
    e: &dyn Fn(hdf5::Error) -> StoreError,
) -> Result<(Vec<Task>, Vec<u64>)> {
    let u = |name: &str| read_task_u64(file, name).map_err(e);
    let ids = u("id")?;
    let seeds = u("seed")?;
    let job_seeds = u("job_seed")?;
    let ks = u("steps_per_amplitude")?;
    let proto: Vec<u8> = file
        .dataset("tasks/protocol")
        .and_then(|d| d.read_raw())
        .map_err(e)?;
    let xi: Vec<f64> = file
        .dataset("tasks/xi")
        .and_then(|d| d.read_raw())
        .map_err(e)?;
    let amp: Vec<f64> = file
        .dataset("tasks/amplitude")
        .and_then(|d| d.read_raw())
        .map_err(e)?;
    let mut tasks = Vec::with_capacity(ids.len());
    for r in 0..ids.len() {
        let protocol =
            protocol_from_code(proto[r]).ok_or_else(|| not_ours(shown, "bad protocol code"))?;
        tasks.push(Task {
            id: ids[r],
            protocol,
            xi: if protocol == Protocol::Aqrd {
                Some(xi[r])
            } else {
                None
            },
            amplitude: amp[r],
            seed: seeds[r],
            job_seed: job_seeds[r],
        });
    }
    Ok((tasks, ks))
}
