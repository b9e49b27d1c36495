//! Creating a sweep file's objects: the root attributes, the descriptions of every group and
//! dataset, the task table, the summaries, the flat curve and drop datasets and the snapshots
//! (layout in `schema`), and the attribute helpers they and the readers share.

use super::file::RawComm;
use super::schema::*;
use super::validate::TASK_U64;
use hdf5::types::{FixedUnicode, VarLenUnicode};
use hdf5::{Dataset, File, FileBuilder, H5Type, Location};
use std::str::FromStr;

pub(super) fn vlen(value: &str) -> hdf5::Result<VarLenUnicode> {
    VarLenUnicode::from_str(value).map_err(|e| hdf5::Error::from(e.to_string().as_str()))
}

pub(super) fn write_str_attr(loc: &Location, name: &str, value: &str) -> hdf5::Result<()> {
    loc.new_attr::<VarLenUnicode>()
        .shape(())
        .create(name)?
        .write_scalar(&vlen(value)?)
}

/// Writes a 1-D string array attribute.
pub(super) fn write_str_array_attr(
    loc: &Location,
    name: &str,
    values: &[&str],
) -> hdf5::Result<()> {
    let v = values
        .iter()
        .map(|s| vlen(s))
        .collect::<hdf5::Result<Vec<_>>>()?;
    loc.new_attr::<VarLenUnicode>()
        .shape(v.len())
        .create(name)?
        .write_raw(&v)
}

pub(super) fn read_str_attr(file: &File, name: &str) -> hdf5::Result<String> {
    Ok(
        String::from_utf8_lossy(file.attr(name)?.read_scalar::<VarLenUnicode>()?.as_bytes())
            .into_owned(),
    )
}

pub(super) fn write_u64_attr(file: &File, name: &str, value: u64) -> hdf5::Result<()> {
    file.new_attr::<u64>()
        .shape(())
        .create(name)?
        .write_scalar(&value)
}

pub(super) fn read_u64_attr(file: &File, name: &str) -> hdf5::Result<u64> {
    file.attr(name)?.read_scalar::<u64>()
}

/// Truncates a message to the fixed error width at a char boundary.
pub fn error_text(message: &str) -> FixedUnicode<ERROR_BYTES> {
    let mut end = message.len().min(ERROR_BYTES);
    while !message.is_char_boundary(end) {
        end -= 1;
    }
    FixedUnicode::<ERROR_BYTES>::from_str(&message[..end]).unwrap_or_default()
}

/// File options: the MPI-IO driver on `comm` when given, HDF5's defaults otherwise.
pub(super) fn file_options(comm: Option<RawComm>) -> FileBuilder {
    let mut builder = File::with_options();
    if let Some(c) = comm {
        builder.with_fapl(|p| p.mpio(c, None));
    }
    builder
}

/// Writes the root attributes (`ROOT_ATTRIBUTES`): the provenance, the format, the schema and
/// the root's description, and the layout's sizes and flags, then `attribute_checksums`
/// (schema module doc).
pub(super) fn write_root_attrs(
    file: &File,
    layout: &Layout,
    provenance: &Provenance,
) -> hdf5::Result<()> {
    let mut sums = String::new();
    let schema = schema_attribute();
    for (k, v) in [
        ("format", FORMAT),
        ("schema", &schema),
        ("description", ROOT_DESCRIPTION),
        ("kind", &provenance.kind),
        ("memsweep_version", &provenance.memsweep_version),
        ("git_commit", &provenance.git_commit),
        ("created", &provenance.created),
        ("job_name", &provenance.job_name),
        ("job_text", &provenance.job_text),
        ("config_text", &provenance.config_text),
        ("job_hash", &provenance.job_hash),
        ("config_hash", &provenance.config_hash),
        ("shard", &provenance.shard),
        ("warnings", &provenance.warnings),
    ] {
        write_str_attr(file, k, v)?;
        sums += &format!("{k} {:016x}\n", attribute_digest(k, v.as_bytes()));
    }
    for (k, v) in [
        ("format_version", FORMAT_VERSION as u64),
        ("job_tasks", provenance.job_tasks),
        ("cycles", layout.cycles as u64),
        ("n", layout.n as u64),
        ("record_curve", layout.record_curve as u64),
        ("record_snapshots", layout.record_snapshots as u64),
    ] {
        write_u64_attr(file, k, v)?;
        sums += &format!("{k} {:016x}\n", attribute_digest(k, &v.to_le_bytes()));
    }
    write_str_attr(file, "attribute_checksums", &sums)
}

/// Writes the descriptive attributes of every group and dataset but the root (whose
/// `description` is a root attribute): `description`, `units` where the quantity has a unit and
/// `names` on the code datasets (`schema::objects`).
pub(super) fn write_descriptions(file: &File) -> hdf5::Result<()> {
    for o in objects() {
        if o.name.is_empty() {
            continue;
        }
        let path = o.path();
        match o.kind {
            ObjectKind::Group => {
                let g = file.group(&path)?;
                describe(&g, &o)?
            }
            ObjectKind::Dataset => {
                let d = file.dataset(&path)?;
                describe(&d, &o)?
            }
        }
    }
    Ok(())
}

/// Writes the descriptive attributes of `o` on its object `loc`.
pub(super) fn describe(loc: &Location, o: &SchemaObject) -> hdf5::Result<()> {
    write_str_attr(loc, "description", o.description)?;
    if let Some(u) = o.units {
        write_str_attr(loc, "units", u)?;
    }
    if let Some(names) = o.names {
        write_str_array_attr(loc, "names", names)?;
    }
    Ok(())
}

/// Creates an f64 dataset: filled with `fill` (small tables: NaN summaries), or never filled
/// (`None`: the large datasets every task writes its own slot of).
pub(super) fn new_f64(
    file: &File,
    name: &str,
    shape: Vec<usize>,
    fill: Option<f64>,
) -> hdf5::Result<Dataset> {
    let b = file.new_dataset::<f64>();
    match fill {
        Some(v) => b.fill_value(v).shape(shape).create(name),
        None => b
            .fill_time(hdf5::plist::dataset_create::FillTime::Never)
            .shape(shape)
            .create(name),
    }
}

/// Creates a dataset of `T`: with HDF5's default fill (zero: status pending), or never filled.
pub(super) fn new_dataset<T: H5Type>(
    file: &File,
    name: &str,
    shape: Vec<usize>,
    fill_never: bool,
) -> hdf5::Result<Dataset> {
    let b = file.new_dataset::<T>();
    if fill_never {
        b.fill_time(hdf5::plist::dataset_create::FillTime::Never)
            .shape(shape)
            .create(name)
    } else {
        b.shape(shape).create(name)
    }
}

/// Creates the `/tasks` columns of `rows` rows, the checksum rows included (zero: none).
pub(super) fn create_task_table(file: &File, rows: usize) -> hdf5::Result<()> {
    for name in TASK_U64 {
        new_dataset::<u64>(file, &format!("tasks/{name}"), vec![rows], false)?;
    }
    new_dataset::<u8>(file, "tasks/protocol", vec![rows], false)?;
    new_f64(file, "tasks/xi", vec![rows], Some(f64::NAN))?;
    new_f64(file, "tasks/amplitude", vec![rows], Some(f64::NAN))?;
    new_dataset::<u8>(file, "tasks/status", vec![rows], false)?;
    new_dataset::<u32>(file, "tasks/attempts", vec![rows], false)?;
    new_f64(file, "tasks/wall_seconds", vec![rows], Some(f64::NAN))?;
    new_dataset::<FixedUnicode<ERROR_BYTES>>(file, "tasks/error", vec![rows], false)?;
    new_dataset::<u64>(
        file,
        "tasks/checksum",
        vec![rows, checksum_part_count()],
        false,
    )?;
    Ok(())
}

/// Creates the `/summary` columns and the [rows, T] per-cycle datasets; returns the float and
/// the integer summary datasets, in the order of `FLOAT_FIELDS` and `INT_FIELDS`.
pub(super) fn create_summaries(
    file: &File,
    layout: &Layout,
) -> hdf5::Result<(Vec<Dataset>, Vec<Dataset>)> {
    let rows = layout.rows();
    let mut float_ds = Vec::new();
    for fld in FLOAT_FIELDS {
        float_ds.push(new_f64(
            file,
            &format!("summary/{}", fld.name),
            vec![rows],
            Some(f64::NAN),
        )?);
    }
    let mut int_ds = Vec::new();
    for fld in INT_FIELDS {
        int_ds.push(new_dataset::<u64>(
            file,
            &format!("summary/{}", fld.name),
            vec![rows],
            false,
        )?);
    }
    for name in PER_CYCLE {
        new_f64(file, name, vec![rows, layout.cycles], Some(f64::NAN))?;
    }
    Ok((float_ds, int_ds))
}

/// Creates the flat `/curves` and `/drops` datasets and the snapshot datasets (no rows when
/// snapshots are not recorded).
pub(super) fn create_flat_and_snapshots(file: &File, layout: &Layout) -> hdf5::Result<()> {
    let (rows, t, n) = (layout.rows(), layout.cycles, layout.n);
    let ct = layout.curve_total() as usize;
    for name in CURVE_F64 {
        new_f64(file, &format!("curves/{name}"), vec![ct], None)?;
    }
    new_dataset::<u32>(file, "curves/iterations", vec![ct], true)?;
    let dt = layout.drops_total() as usize;
    new_dataset::<u32>(file, "drops/step", vec![dt], true)?;
    new_f64(file, "drops/strain", vec![dt], None)?;
    new_f64(file, "drops/size", vec![dt], None)?;
    let snap_rows = if layout.record_snapshots { rows } else { 0 };
    new_f64(file, "snapshots/initial", vec![snap_rows, n, 2], None)?;
    new_f64(
        file,
        "snapshots/positions",
        vec![snap_rows, t + 1, n, 2],
        None,
    )?;
    new_f64(file, "snapshots/radius", vec![snap_rows, n], None)?;
    Ok(())
}
