//! The schema check every reader runs on open (`SweepFile::open_read`, `open_rw`): a file is
//! used only if each required attribute exists with its type, each required dataset exists with
//! its element type and shape (rows, T, N, curve and drop totals, snapshot rows), the offsets
//! and lengths of every task's curve and drop slots lie inside their datasets, and every code
//! (status, protocol) is in range, every root attribute matches its digest in
//! `attribute_checksums`, and (format version 5) every group and dataset carries its
//! descriptive attributes: `description`, `units` and `names` as `schema::objects` gives them.
//! A file that fails is refused with [`StoreError::Input`] naming the
//! dataset or attribute, what was found and what was expected (a dataset or attribute that
//! exists but cannot be opened is reported as damaged, not as missing); nothing is read beyond
//! it and nothing is changed. After this check no reader can index out of bounds. The rows'
//! own checksums are verified by `SweepFile::open_read` (`file.rs`), after this check.

use super::schema::{
    attribute_digest, checksum_part_count, checksummed_attributes, objects, AttrType, ObjectKind,
    CURVE_F64, ERROR_BYTES, FLOAT_FIELDS, INT_FIELDS, PER_CYCLE, PROTOCOL_NAMES, STATUS_NAMES,
};
use super::StoreError;
use hdf5::types::{FixedUnicode, VarLenUnicode};
use hdf5::{File, H5Type, Location};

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
    let a = file.attr(name).map_err(|e| {
        let exists = file.attr_names().is_ok_and(|n| n.iter().any(|n| n == name));
        refuse(
            path,
            if exists {
                format!("is damaged: attribute '{name}' cannot be read ({e})")
            } else {
                format!("is not a valid memsweep sweep file: attribute '{name}' is missing")
            },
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
    let d = open_dataset(file, path, name)?;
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

/// Opens dataset `name`: refused as missing if there is no such link, as damaged if there is
/// one that cannot be opened.
fn open_dataset(file: &File, path: &str, name: &str) -> Result<hdf5::Dataset, StoreError> {
    file.dataset(name).map_err(|e| {
        refuse(
            path,
            if file.link_exists(name) {
                format!("is damaged: dataset /{name} cannot be opened ({e})")
            } else {
                format!("is not a valid memsweep sweep file: dataset /{name} is missing")
            },
        )
    })
}

fn read_u64(file: &File, name: &str) -> u64 {
    file.attr(name)
        .and_then(|a| a.read_scalar::<u64>())
        .unwrap_or(0)
}

/// The sizes the checks below measure datasets against: T (`cycles`), N (`n`) and the number
/// of task rows (the length of `/tasks/id`).
#[derive(Clone, Copy)]
struct Dims {
    t: usize,
    n: usize,
    rows: usize,
}

/// The whole check (module doc). `path` names the file in messages. Called after the format
/// and version attributes were found to be memsweep's.
pub fn check(file: &File, path: &str) -> Result<(), StoreError> {
    let version = read_u64(file, "format_version");
    let (t, n) = root_attrs(file, path, version)?;
    let rows = task_rows(file, path)?;
    let dims = Dims { t, n, rows };
    task_columns(file, path, rows)?;
    let k = task_codes(file, path)?;
    summaries(file, path, &dims)?;
    let curve_total = curve_datasets(file, path)?;
    let drop_total = drop_datasets(file, path)?;
    let record_curve = read_u64(file, "record_curve") == 1;
    for slots in [
        Slots {
            offset: "curve_offset",
            length: "curve_length",
            total: curve_total,
            what: "curves",
        },
        Slots {
            offset: "drop_offset",
            length: "drop_capacity",
            total: drop_total,
            what: "drops",
        },
    ] {
        check_slots(file, path, &slots, &k, &dims, record_curve)?;
    }
    snapshots(file, path, &dims)?;
    if version >= 5 {
        descriptions(file, path)?;
    }
    Ok(())
}

/// Checks the presence and types of the root attributes of a file of format version
/// `version`, the 0/1 flags and T, N ≥ 1; returns (T, N).
fn root_attrs(file: &File, path: &str, version: u64) -> Result<(usize, usize), StoreError> {
    for a in checksummed_attributes(version) {
        match a.ty {
            AttrType::Str => attr::<VarLenUnicode>(file, path, a.name)?,
            AttrType::U64 => attr::<u64>(file, path, a.name)?,
        }
    }
    attribute_checksums(file, path, version)?;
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
    Ok((t, n))
}

/// Checks every root attribute's value against its digest in `attribute_checksums` (one line
/// `name digest` per attribute; schema module doc).
fn attribute_checksums(file: &File, path: &str, version: u64) -> Result<(), StoreError> {
    attr::<VarLenUnicode>(file, path, "attribute_checksums")?;
    let read_str = |name: &str| -> Result<Vec<u8>, StoreError> {
        file.attr(name)
            .and_then(|a| a.read_scalar::<VarLenUnicode>())
            .map(|v| v.as_bytes().to_vec())
            .map_err(|e| {
                refuse(
                    path,
                    format!("is damaged: attribute '{name}' cannot be read ({e})"),
                )
            })
    };
    let listed = String::from_utf8_lossy(&read_str("attribute_checksums")?).into_owned();
    let digest_of = |name: &str| {
        listed.lines().find_map(|l| {
            let (n, d) = l.split_once(' ')?;
            (n == name).then(|| u64::from_str_radix(d.trim(), 16).ok())?
        })
    };
    let mut values: Vec<(&str, Vec<u8>)> = Vec::new();
    for a in checksummed_attributes(version) {
        values.push(match a.ty {
            AttrType::Str => (a.name, read_str(a.name)?),
            AttrType::U64 => (a.name, read_u64(file, a.name).to_le_bytes().to_vec()),
        });
    }
    for (name, value) in values {
        match digest_of(name) {
            Some(d) if d == attribute_digest(name, &value) => {}
            Some(_) => {
                return Err(refuse(
                    path,
                    format!("is damaged: attribute '{name}' does not match its checksum (attribute_checksums)"),
                ))
            }
            None => {
                return Err(refuse(
                    path,
                    format!("is damaged: attribute 'attribute_checksums' has no valid digest of '{name}'"),
                ))
            }
        }
    }
    Ok(())
}

/// The number of rows, fixed by the task table's `/tasks/id`.
fn task_rows(file: &File, path: &str) -> Result<usize, StoreError> {
    let rows = open_dataset(file, path, "tasks/id")?.shape();
    let [rows] = rows[..] else {
        return Err(refuse(
            path,
            format!("is not a valid memsweep sweep file: dataset /tasks/id has shape {rows:?}, expected [rows]"),
        ));
    };
    Ok(rows)
}

/// Checks every `/tasks` column's element type and its length `rows`.
fn task_columns(file: &File, path: &str, rows: usize) -> Result<(), StoreError> {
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
    dataset::<u64>(file, path, "tasks/checksum", &[rows, checksum_part_count()])?;
    Ok(())
}

/// Reads the u64 column `/tasks/<name>` (its type and shape already checked).
fn task_col(file: &File, path: &str, name: &str) -> Result<Vec<u64>, StoreError> {
    file.dataset(&format!("tasks/{name}"))
        .and_then(|d| d.read_raw::<u64>())
        .map_err(|e| refuse(path, format!("dataset /tasks/{name} cannot be read: {e}")))
}

/// Checks the status and protocol codes and the steps per amplitude K (1 … 1e8) of every
/// row; returns K per row.
fn task_codes(file: &File, path: &str) -> Result<Vec<u64>, StoreError> {
    let codes = |name: &str| -> Result<Vec<u8>, StoreError> {
        file.dataset(&format!("tasks/{name}"))
            .and_then(|d| d.read_raw::<u8>())
            .map_err(|e| refuse(path, format!("dataset /tasks/{name} cannot be read: {e}")))
    };
    for (name, names) in [("status", STATUS_NAMES), ("protocol", PROTOCOL_NAMES)] {
        let meaning = names
            .iter()
            .enumerate()
            .map(|(i, n)| format!("{i} {n}"))
            .collect::<Vec<_>>()
            .join(", ");
        let max = names.len() - 1;
        if let Some((r, &c)) = codes(name)?
            .iter()
            .enumerate()
            .find(|(_, &c)| c as usize > max)
        {
            return Err(refuse(
                path,
                format!("is not a valid memsweep sweep file: /tasks/{name}[{r}] = {c}, expected {meaning}"),
            ));
        }
    }
    let k = task_col(file, path, "steps_per_amplitude")?;
    if let Some(r) = k.iter().position(|&k| k == 0 || k > 100_000_000) {
        return Err(refuse(
            path,
            format!(
                "is not a valid memsweep sweep file: /tasks/steps_per_amplitude[{r}] = {}, expected 1 … 1e8",
                k[r]
            ),
        ));
    }
    Ok(k)
}

/// Checks the `/summary` columns and the [rows, T] per-cycle datasets.
fn summaries(file: &File, path: &str, dims: &Dims) -> Result<(), StoreError> {
    let rows = dims.rows;
    for &f in FLOAT_FIELDS.iter().map(|f| &f.name) {
        dataset::<f64>(file, path, &format!("summary/{f}"), &[rows])?;
    }
    for &f in INT_FIELDS.iter().map(|f| &f.name) {
        dataset::<u64>(file, path, &format!("summary/{f}"), &[rows])?;
    }
    for name in PER_CYCLE {
        dataset::<f64>(file, path, name, &[rows, dims.t])?;
    }
    Ok(())
}

/// Checks the `/curves` datasets, all of the length of `/curves/strain`; returns that length.
fn curve_datasets(file: &File, path: &str) -> Result<usize, StoreError> {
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
    Ok(curve_total)
}

/// Checks the `/drops` datasets, all of the length of `/drops/size`; returns that length.
fn drop_datasets(file: &File, path: &str) -> Result<usize, StoreError> {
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
    Ok(drop_total)
}

/// One flat dataset group's slot columns: `/tasks/<offset>` and `/tasks/<length>` index into
/// `/<what>`, of `total` entries.
#[derive(Clone, Copy)]
struct Slots {
    offset: &'static str,
    length: &'static str,
    total: usize,
    what: &'static str,
}

/// Curve and drop slots: every task's slot inside its dataset, slots in row order without
/// overlap (the layout the writer makes), each of the length K and T fix.
fn check_slots(
    file: &File,
    path: &str,
    slots: &Slots,
    k: &[u64],
    dims: &Dims,
    record_curve: bool,
) -> Result<(), StoreError> {
    let Slots {
        offset,
        length,
        total,
        what,
    } = *slots;
    let t = dims.t;
    let (o, l) = (task_col(file, path, offset)?, task_col(file, path, length)?);
    let mut end = 0u64;
    for r in 0..dims.rows {
        let want_len = if what == "curves" {
            if record_curve {
                // A damaged K cannot overflow: the u128 count saturates to a mismatch.
                u64::try_from(1 + crate::drive::cycle::task_steps(k[r] as usize, t))
                    .unwrap_or(u64::MAX)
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
    Ok(())
}

/// Checks the snapshot datasets: `rows` rows when snapshots are recorded, none otherwise.
fn snapshots(file: &File, path: &str, dims: &Dims) -> Result<(), StoreError> {
    let Dims { t, n, rows } = *dims;
    let snap_rows = if read_u64(file, "record_snapshots") == 1 {
        rows
    } else {
        0
    };
    dataset::<f64>(file, path, "snapshots/initial", &[snap_rows, n, 2])?;
    dataset::<f64>(file, path, "snapshots/positions", &[snap_rows, t + 1, n, 2])?;
    dataset::<f64>(file, path, "snapshots/radius", &[snap_rows, n])?;
    Ok(())
}

/// The descriptive attributes of format version 5 (`schema::objects`): every group and dataset
/// but the root (whose `description` is a checked root attribute) has a non-empty scalar string
/// `description`; `units` exactly where the schema gives units, and equal to them; `names`
/// exactly on the code datasets, equal to their code names.
fn descriptions(file: &File, path: &str) -> Result<(), StoreError> {
    for o in objects() {
        if o.name.is_empty() {
            continue;
        }
        let shown = o.shown();
        let (g, d);
        let loc: &Location = match o.kind {
            ObjectKind::Group => {
                g = file.group(&o.path()).map_err(|e| {
                    refuse(
                        path,
                        if file.link_exists(&o.path()) {
                            format!("is damaged: group {shown} cannot be opened ({e})")
                        } else {
                            format!("is not a valid memsweep sweep file: group {shown} is missing")
                        },
                    )
                })?;
                &g
            }
            ObjectKind::Dataset => {
                d = open_dataset(file, path, &o.path())?;
                &d
            }
        };
        let names = loc.attr_names().map_err(|e| {
            refuse(
                path,
                format!("is damaged: the attributes of {shown} cannot be listed ({e})"),
            )
        })?;
        let has = |n: &str| names.iter().any(|a| a == n);
        let invalid = |what: String| {
            refuse(
                path,
                format!("is not a valid memsweep sweep file (format version 5): {what}"),
            )
        };
        let description = string_attr(loc, path, &shown, "description", has("description"))?;
        if description.trim().is_empty() {
            return Err(invalid(format!(
                "attribute 'description' of {shown} is empty"
            )));
        }
        match (o.units, has("units")) {
            (Some(want), _) => {
                let got = string_attr(loc, path, &shown, "units", has("units"))?;
                if got != want {
                    return Err(invalid(format!(
                        "attribute 'units' of {shown} is '{got}', expected '{want}'"
                    )));
                }
            }
            (None, true) => {
                return Err(invalid(format!(
                    "{shown} is dimensionless but has an attribute 'units'"
                )))
            }
            (None, false) => {}
        }
        match (o.names, has("names")) {
            (Some(want), true) => {
                let unreadable = |e: hdf5::Error| {
                    refuse(
                        path,
                        format!("is damaged: attribute 'names' of {shown} cannot be read ({e})"),
                    )
                };
                let a = loc.attr("names").map_err(unreadable)?;
                if !a.dtype().is_ok_and(|t| t.is::<VarLenUnicode>()) || a.ndim() != 1 {
                    return Err(invalid(format!(
                        "attribute 'names' of {shown} is not a one-dimensional string array"
                    )));
                }
                let got: Vec<String> = a
                    .read_raw::<VarLenUnicode>()
                    .map_err(unreadable)?
                    .iter()
                    .map(|s| s.as_str().to_string())
                    .collect();
                if got != want {
                    return Err(invalid(format!(
                        "attribute 'names' of {shown} is {got:?}, expected the string array {want:?}"
                    )));
                }
            }
            (Some(_), false) => {
                return Err(invalid(format!(
                    "{shown} has no attribute 'names' (the names of its codes)"
                )))
            }
            (None, true) => {
                return Err(invalid(format!(
                    "{shown} holds no codes but has an attribute 'names'"
                )))
            }
            (None, false) => {}
        }
    }
    Ok(())
}

/// Reads the scalar string attribute `name` of `loc` (the object `shown`), refusing a missing
/// one (`exists` false), one of another type or shape, and an unreadable one.
fn string_attr(
    loc: &Location,
    path: &str,
    shown: &str,
    name: &str,
    exists: bool,
) -> Result<String, StoreError> {
    if !exists {
        return Err(refuse(
            path,
            format!("is not a valid memsweep sweep file (format version 5): {shown} has no attribute '{name}'"),
        ));
    }
    let damaged = |e: hdf5::Error| {
        refuse(
            path,
            format!("is damaged: attribute '{name}' of {shown} cannot be read ({e})"),
        )
    };
    let a = loc.attr(name).map_err(damaged)?;
    if !a.dtype().is_ok_and(|t| t.is::<VarLenUnicode>()) || !a.shape().is_empty() {
        let found = a
            .dtype()
            .and_then(|t| t.to_descriptor())
            .map_or("an unreadable type".to_string(), |d| d.to_string());
        return Err(refuse(
            path,
            format!(
                "is not a valid memsweep sweep file (format version 5): attribute '{name}' of {shown} is {found} of shape {:?}, expected a scalar string",
                a.shape()
            ),
        ));
    }
    Ok(a.read_scalar::<VarLenUnicode>()
        .map_err(damaged)?
        .as_str()
        .to_string())
}
