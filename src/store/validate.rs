//! The schema check every reader runs on open (`SweepFile::open_read`, `open_rw`): a file is
//! used only if each required attribute exists with its type, each required dataset exists with
//! its element type and shape (rows, T, N, curve and drop totals, snapshot rows), the offsets
//! and lengths of every task's curve and drop slots lie inside their datasets, and every code
//! (status, protocol) is in range. A file that fails is refused with [`StoreError::Input`]
//! naming the dataset or attribute, what was found and what was expected; nothing is read
//! beyond it and nothing is changed. After this check no reader can index out of bounds.

use super::file::StoreError;
use super::schema::{CURVE_F64, ERROR_BYTES, FLOAT_FIELDS, INT_FIELDS, PER_CYCLE};
use hdf5::types::{FixedUnicode, VarLenUnicode};
use hdf5::{File, H5Type};

/// Root attributes that must be strings.
pub const STRING_ATTRS: &[&str] = &[
    "format",
    "kind",
    "memsweep_version",
    "git_commit",
    "created",
    "job_name",
    "job_text",
    "config_text",
    "job_hash",
    "config_hash",
    "shard",
    "warnings",
];
/// Root attributes that must be unsigned 64-bit integers.
pub const U64_ATTRS: &[&str] = &[
    "format_version",
    "job_tasks",
    "cycles",
    "n",
    "record_curve",
    "record_snapshots",
];

/// The u64 columns of `/tasks`.
pub const TASK_U64: &[&str] = &[
    "id",
    "seed",
    "job_seed",
    "steps_per_amplitude",
    "curve_offset",
    "curve_length",
    "drop_offset",
    "drop_capacity",
];

fn refuse(path: &str, message: String) -> StoreError {
    StoreError::Input {
        path: path.to_string(),
        message,
    }
}

fn type_name<T: H5Type>() -> String {
    T::type_descriptor().to_string()
}

/// Checks a root attribute's presence and type.
fn attr<T: H5Type>(file: &File, path: &str, name: &str) -> Result<(), StoreError> {
    let a = file.attr(name).map_err(|_| {
        refuse(
            path,
            format!("is not a valid memsweep sweep file: attribute '{name}' is missing"),
        )
    })?;
    let ok = a.dtype().map(|t| t.is::<T>()).unwrap_or(false) && a.shape().is_empty();
    if !ok {
        let found = a
            .dtype()
            .and_then(|t| t.to_descriptor())
            .map_or("an unreadable type".to_string(), |d| d.to_string());
        return Err(refuse(
            path,
            format!(
                "is not a valid memsweep sweep file: attribute '{name}' is {found} of shape {:?}, expected a scalar {}",
                a.shape(),
                type_name::<T>()
            ),
        ));
    }
    Ok(())
}

/// Checks a dataset's presence, element type and shape.
fn dataset<T: H5Type>(
    file: &File,
    path: &str,
    name: &str,
    shape: &[usize],
) -> Result<(), StoreError> {
    let d = file.dataset(name).map_err(|_| {
        refuse(
            path,
            format!("is not a valid memsweep sweep file: dataset /{name} is missing"),
        )
    })?;
    if !d.dtype().map(|t| t.is::<T>()).unwrap_or(false) {
        let found = d
            .dtype()
            .and_then(|t| t.to_descriptor())
            .map_or("an unreadable type".to_string(), |t| t.to_string());
        return Err(refuse(
            path,
            format!(
                "is not a valid memsweep sweep file: dataset /{name} holds {found}, expected {}",
                type_name::<T>()
            ),
        ));
    }
    if d.shape() != shape {
        return Err(refuse(
            path,
            format!(
                "is not a valid memsweep sweep file: dataset /{name} has shape {:?}, expected {shape:?}",
                d.shape()
            ),
        ));
    }
    Ok(())
}

fn read_u64(file: &File, name: &str) -> u64 {
    file.attr(name)
        .and_then(|a| a.read_scalar::<u64>())
        .unwrap_or(0)
}

/// The whole check (module doc). `path` names the file in messages. Called after the format
/// and version attributes were found to be memsweep's.
pub fn check(file: &File, path: &str) -> Result<(), StoreError> {
    for &a in STRING_ATTRS {
        attr::<VarLenUnicode>(file, path, a)?;
    }
    for &a in U64_ATTRS {
        attr::<u64>(file, path, a)?;
    }
    let t = read_u64(file, "cycles") as usize;
    let n = read_u64(file, "n") as usize;
    let record_snapshots = read_u64(file, "record_snapshots");
    for (name, v) in [
        ("record_curve", read_u64(file, "record_curve")),
        ("record_snapshots", record_snapshots),
    ] {
        if v > 1 {
            return Err(refuse(
                path,
                format!("is not a valid memsweep sweep file: attribute '{name}' is {v}, expected 0 or 1"),
            ));
        }
    }
    if t == 0 || n == 0 {
        return Err(refuse(
            path,
            format!("is not a valid memsweep sweep file: attributes cycles = {t} and n = {n}, expected ≥ 1"),
        ));
    }
    // The task table fixes the number of rows.
    let rows = file.dataset("tasks/id").map(|d| d.shape()).map_err(|_| {
        refuse(
            path,
            "is not a valid memsweep sweep file: dataset /tasks/id is missing".into(),
        )
    })?;
    let [rows] = rows[..] else {
        return Err(refuse(
            path,
            format!("is not a valid memsweep sweep file: dataset /tasks/id has shape {rows:?}, expected [rows]"),
        ));
    };
    for &c in TASK_U64 {
        dataset::<u64>(file, path, &format!("tasks/{c}"), &[rows])?;
    }
    dataset::<u8>(file, path, "tasks/protocol", &[rows])?;
    dataset::<f64>(file, path, "tasks/xi", &[rows])?;
    dataset::<f64>(file, path, "tasks/amplitude", &[rows])?;
    dataset::<u8>(file, path, "tasks/status", &[rows])?;
    dataset::<u32>(file, path, "tasks/attempts", &[rows])?;
    dataset::<f64>(file, path, "tasks/wall_seconds", &[rows])?;
    dataset::<FixedUnicode<ERROR_BYTES>>(file, path, "tasks/error", &[rows])?;
    let col = |name: &str| -> Result<Vec<u64>, StoreError> {
        file.dataset(&format!("tasks/{name}"))
            .and_then(|d| d.read_raw::<u64>())
            .map_err(|e| refuse(path, format!("dataset /tasks/{name} cannot be read: {e}")))
    };
    let codes = |name: &str| -> Result<Vec<u8>, StoreError> {
        file.dataset(&format!("tasks/{name}"))
            .and_then(|d| d.read_raw::<u8>())
            .map_err(|e| refuse(path, format!("dataset /tasks/{name} cannot be read: {e}")))
    };
    for (name, max, meaning) in [
        ("status", 3u8, "0 pending, 1 running, 2 done, 3 failed"),
        ("protocol", 1u8, "0 AQS, 1 AQRD"),
    ] {
        if let Some((r, &c)) = codes(name)?.iter().enumerate().find(|(_, &c)| c > max) {
            return Err(refuse(
                path,
                format!("is not a valid memsweep sweep file: /tasks/{name}[{r}] = {c}, expected {meaning}"),
            ));
        }
    }
    let k = col("steps_per_amplitude")?;
    if let Some(r) = k.iter().position(|&k| k == 0 || k > 100_000_000) {
        return Err(refuse(
            path,
            format!(
                "is not a valid memsweep sweep file: /tasks/steps_per_amplitude[{r}] = {}, expected 1 … 1e8",
                k[r]
            ),
        ));
    }
    for &f in FLOAT_FIELDS.iter().map(|f| &f.name) {
        dataset::<f64>(file, path, &format!("summary/{f}"), &[rows])?;
    }
    for &f in INT_FIELDS.iter().map(|f| &f.name) {
        dataset::<u64>(file, path, &format!("summary/{f}"), &[rows])?;
    }
    for name in PER_CYCLE {
        dataset::<f64>(file, path, name, &[rows, t])?;
    }
    // Curve and drop slots: every task's slot inside its dataset, slots in row order without
    // overlap (the layout the writer makes).
    let curve_len = file.dataset("curves/strain").map(|d| d.shape()).ok();
    let curve_total = match curve_len.as_deref() {
        Some([c]) => *c,
        _ => {
            return Err(refuse(
                path,
                "is not a valid memsweep sweep file: dataset /curves/strain is missing or not one-dimensional".into(),
            ))
        }
    };
    for &c in CURVE_F64 {
        dataset::<f64>(file, path, &format!("curves/{c}"), &[curve_total])?;
    }
    dataset::<u32>(file, path, "curves/iterations", &[curve_total])?;
    let drop_total = match file.dataset("drops/size").map(|d| d.shape()).ok().as_deref() {
        Some([d]) => *d,
        _ => {
            return Err(refuse(
                path,
                "is not a valid memsweep sweep file: dataset /drops/size is missing or not one-dimensional".into(),
            ))
        }
    };
    dataset::<u32>(file, path, "drops/step", &[drop_total])?;
    dataset::<f64>(file, path, "drops/strain", &[drop_total])?;
    dataset::<f64>(file, path, "drops/size", &[drop_total])?;
    let record_curve = read_u64(file, "record_curve") == 1;
    for (offset, length, total, what) in [
        ("curve_offset", "curve_length", curve_total, "curves"),
        ("drop_offset", "drop_capacity", drop_total, "drops"),
    ] {
        let (o, l) = (col(offset)?, col(length)?);
        let mut end = 0u64;
        for r in 0..rows {
            let want_len = if what == "curves" {
                if record_curve {
                    1 + k[r] * (1 + 4 * t as u64)
                } else {
                    0
                }
            } else {
                4 * k[r]
            };
            let bad = if l[r] != want_len {
                Some(format!(
                    "/tasks/{length}[{r}] = {}, expected {want_len} for K = {} and T = {t}",
                    l[r], k[r]
                ))
            } else if o[r] != end {
                Some(format!("/tasks/{offset}[{r}] = {}, expected {end}", o[r]))
            } else if o[r].checked_add(l[r]).is_none_or(|e| e > total as u64) {
                Some(format!(
                    "/tasks/{offset}[{r}] + {length} = {} + {} exceeds /{what}, of length {total}",
                    o[r], l[r]
                ))
            } else {
                None
            };
            if let Some(b) = bad {
                return Err(refuse(
                    path,
                    format!("is not a valid memsweep sweep file: {b}"),
                ));
            }
            end = o[r] + l[r];
        }
        if end != total as u64 {
            return Err(refuse(
                path,
                format!("is not a valid memsweep sweep file: /{what} has {total} entries, the task slots {end}"),
            ));
        }
    }
    let snap_rows = if record_snapshots == 1 { rows } else { 0 };
    dataset::<f64>(file, path, "snapshots/initial", &[snap_rows, n, 2])?;
    dataset::<f64>(file, path, "snapshots/positions", &[snap_rows, t + 1, n, 2])?;
    dataset::<f64>(file, path, "snapshots/radius", &[snap_rows, n])?;
    Ok(())
}
