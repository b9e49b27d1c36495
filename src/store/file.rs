//! Reading and writing sweep files (layout in `schema`). Parallel (MPI-IO) when given a
//! communicator: creation, opening, flushing and closing are collective; each task's rows are
//! written independently by whichever rank ran it, status flag last.

use super::schema::*;
use crate::simulate::{Curve, Protocol, Task, TaskResult};
use hdf5::types::{FixedUnicode, VarLenUnicode};
use hdf5::{Dataset, File, FileBuilder, H5Type};
use ndarray::{s, ArrayView2, ArrayView3};
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// Why a file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The file is not what it must be (not HDF5, truncated, another job, …): a user error.
    #[error("{path}: {message}")]
    Input { path: String, message: String },
    /// An I/O or library error while reading or writing.
    #[error("{path}: HDF5 error: {message}")]
    Io { path: String, message: String },
}

type Result<T> = std::result::Result<T, StoreError>;

/// The MPI communicator handle HDF5's MPI-IO driver takes.
pub type RawComm = mpi::ffi::MPI_Comm;

use super::validate::TASK_U64;

/// An open sweep file.
pub struct SweepFile {
    pub path: PathBuf,
    file: File,
    pub layout: Layout,
    pub provenance: Provenance,
    float_ds: Vec<Dataset>,
    int_ds: Vec<Dataset>,
}

fn io_err(path: &Path) -> impl Fn(hdf5::Error) -> StoreError + '_ {
    move |e| StoreError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

fn write_str_attr(file: &File, name: &str, value: &str) -> hdf5::Result<()> {
    let v =
        VarLenUnicode::from_str(value).map_err(|e| hdf5::Error::from(e.to_string().as_str()))?;
    file.new_attr::<VarLenUnicode>()
        .shape(())
        .create(name)?
        .write_scalar(&v)
}

fn read_str_attr(file: &File, name: &str) -> hdf5::Result<String> {
    Ok(file
        .attr(name)?
        .read_scalar::<VarLenUnicode>()?
        .as_str()
        .to_string())
}

fn write_u64_attr(file: &File, name: &str, value: u64) -> hdf5::Result<()> {
    file.new_attr::<u64>()
        .shape(())
        .create(name)?
        .write_scalar(&value)
}

fn read_u64_attr(file: &File, name: &str) -> hdf5::Result<u64> {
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
fn file_options(comm: Option<RawComm>) -> FileBuilder {
    let mut builder = File::with_options();
    if let Some(c) = comm {
        builder.with_fapl(|p| p.mpio(c, None));
    }
    builder
}

/// Writes the root attributes: the provenance, the format and the layout's sizes and flags.
fn write_root_attrs(file: &File, layout: &Layout, provenance: &Provenance) -> hdf5::Result<()> {
    for (k, v) in [
        ("format", FORMAT),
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
    }
    Ok(())
}

/// Creates an f64 dataset: filled with `fill` (small tables: NaN summaries), or never filled
/// (`None`: the large datasets every task writes its own slot of).
fn new_f64(file: &File, name: &str, shape: Vec<usize>, fill: Option<f64>) -> hdf5::Result<Dataset> {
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
fn new_dataset<T: H5Type>(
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

/// Creates the `/tasks` columns of `rows` rows.
fn create_task_table(file: &File, rows: usize) -> hdf5::Result<()> {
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
    Ok(())
}

/// Creates the `/summary` columns and the [rows, T] per-cycle datasets; returns the float and
/// the integer summary datasets, in the order of `FLOAT_FIELDS` and `INT_FIELDS`.
fn create_summaries(file: &File, layout: &Layout) -> hdf5::Result<(Vec<Dataset>, Vec<Dataset>)> {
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
fn create_flat_and_snapshots(file: &File, layout: &Layout) -> hdf5::Result<()> {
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

/// Refuses a path that does not exist or is not a regular file (`shown` names it).
fn check_regular_file(path: &Path, shown: &str) -> Result<()> {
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

/// Opens an existing file (read-write when `rw`), telling a locked file from one that is not
/// HDF5 at all.
fn open_hdf5(path: &Path, shown: &str, comm: Option<RawComm>, rw: bool) -> Result<File> {
    let builder = file_options(comm);
    let opened = if rw {
        builder.open_rw(path)
    } else {
        builder.open(path)
    };
    opened.map_err(|err| {
        let text = err.to_string();
        let message = if text.contains("unable to lock file") {
            "is locked by another process (HDF5 file locking); if no other program has it open, retry with HDF5_USE_FILE_LOCKING=FALSE".to_string()
        } else {
            format!("is not a readable HDF5 file (truncated, or not HDF5: {})", text.lines().next().unwrap_or("open failed"))
        };
        StoreError::Input { path: shown.to_string(), message }
    })
}

/// The refusal of an HDF5 file that is not memsweep's, saying `what` is wrong.
fn not_ours(shown: &str, what: &str) -> StoreError {
    StoreError::Input {
        path: shown.to_string(),
        message: format!("is not a memsweep sweep file ({what})"),
    }
}

/// Checks the `format` and `format_version` attributes.
fn check_format(file: &File, shown: &str) -> Result<()> {
    let format =
        read_str_attr(file, "format").map_err(|_| not_ours(shown, "no 'format' attribute"))?;
    if format != FORMAT {
        return Err(not_ours(shown, &format!("format '{format}'")));
    }
    let version =
        read_u64_attr(file, "format_version").map_err(|_| not_ours(shown, "no format_version"))?;
    if version != FORMAT_VERSION as u64 {
        return Err(StoreError::Input {
            path: shown.to_string(),
            message: format!(
                "has format version {version}; this memsweep reads version {FORMAT_VERSION}"
            ),
        });
    }
    Ok(())
}

/// Reads the provenance from the root attributes.
fn read_provenance(file: &File) -> hdf5::Result<Provenance> {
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
fn read_layout(file: &File, shown: &str, e: &dyn Fn(hdf5::Error) -> StoreError) -> Result<Layout> {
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
fn read_task_u64(file: &File, name: &str) -> hdf5::Result<Vec<u64>> {
    file.dataset(&format!("tasks/{name}"))
        .and_then(|d| d.read_raw::<u64>())
}

/// Reads the tasks of the task table and their steps per amplitude K.
fn read_tasks(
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

impl SweepFile {
    /// Creates a new file (fails if `path` exists: outputs are never overwritten here). With
    /// `comm` every rank of it must call this (collective); only the rank with `writer = true`
    /// writes the static task table.
    pub fn create(
        path: &Path,
        layout: Layout,
        provenance: Provenance,
        comm: Option<RawComm>,
        writer: bool,
    ) -> Result<SweepFile> {
        let e = io_err(path);
        let file = file_options(comm)
            .create_excl(path)
            .map_err(|err| StoreError::Io {
                path: path.display().to_string(),
                message: format!("cannot create: {err}"),
            })?;
        // Attributes (collective: identical values on every rank).
        write_root_attrs(&file, &layout, &provenance).map_err(&e)?;
        for g in ["tasks", "summary", "curves", "drops", "snapshots"] {
            file.create_group(g).map_err(&e)?;
        }
        create_task_table(&file, layout.rows()).map_err(&e)?;
        let (float_ds, int_ds) = create_summaries(&file, &layout).map_err(&e)?;
        create_flat_and_snapshots(&file, &layout).map_err(&e)?;

        let sf = SweepFile {
            path: path.to_path_buf(),
            file,
            layout,
            provenance,
            float_ds,
            int_ds,
        };
        if writer {
            sf.write_task_table().map_err(&e)?;
        }
        sf.file.flush().map_err(&e)?;
        Ok(sf)
    }

    fn write_task_table(&self) -> hdf5::Result<()> {
        let l = &self.layout;
        let col = |f: &dyn Fn(usize) -> u64| -> Vec<u64> { (0..l.rows()).map(f).collect() };
        let cols: Vec<(&str, Vec<u64>)> = vec![
            ("id", col(&|r| l.tasks[r].id)),
            ("seed", col(&|r| l.tasks[r].seed)),
            ("job_seed", col(&|r| l.tasks[r].job_seed)),
            ("steps_per_amplitude", col(&|r| l.k[r] as u64)),
            ("curve_offset", l.curve_offset.clone()),
            ("curve_length", l.curve_length.clone()),
            ("drop_offset", l.drop_offset.clone()),
            ("drop_capacity", l.drop_capacity.clone()),
        ];
        for (name, v) in cols {
            self.file.dataset(&format!("tasks/{name}"))?.write_raw(&v)?;
        }
        let proto: Vec<u8> = l.tasks.iter().map(|t| protocol_code(t.protocol)).collect();
        self.file.dataset("tasks/protocol")?.write_raw(&proto)?;
        let xi: Vec<f64> = l.tasks.iter().map(|t| t.xi.unwrap_or(f64::NAN)).collect();
        self.file.dataset("tasks/xi")?.write_raw(&xi)?;
        let amp: Vec<f64> = l.tasks.iter().map(|t| t.amplitude).collect();
        self.file.dataset("tasks/amplitude")?.write_raw(&amp)?;
        Ok(())
    }

    fn open_with(path: &Path, comm: Option<RawComm>, rw: bool) -> Result<SweepFile> {
        let shown = path.display().to_string();
        check_regular_file(path, &shown)?;
        let file = open_hdf5(path, &shown, comm, rw)?;
        check_format(&file, &shown)?;
        super::validate::check(&file, &shown)?;
        let e = io_err(path);
        let provenance = read_provenance(&file).map_err(&e)?;
        let layout = read_layout(&file, &shown, &e)?;
        let mut float_ds = Vec::new();
        for fld in FLOAT_FIELDS {
            float_ds.push(file.dataset(&format!("summary/{}", fld.name)).map_err(&e)?);
        }
        let mut int_ds = Vec::new();
        for fld in INT_FIELDS {
            int_ds.push(file.dataset(&format!("summary/{}", fld.name)).map_err(&e)?);
        }
        Ok(SweepFile {
            path: path.to_path_buf(),
            file,
            layout,
            provenance,
            float_ds,
            int_ds,
        })
    }

    /// Opens for resuming (collective with `comm`).
    pub fn open_rw(path: &Path, comm: Option<RawComm>) -> Result<SweepFile> {
        Self::open_with(path, comm, true)
    }

    /// Opens read-only, serially (no MPI): `status`, `report`, `merge`, tests.
    pub fn open_read(path: &Path) -> Result<SweepFile> {
        Self::open_with(path, None, false)
    }

    fn e(&self) -> impl Fn(hdf5::Error) -> StoreError + '_ {
        io_err(&self.path)
    }

    /// Collective flush.
    pub fn flush(&self) -> Result<()> {
        self.file.flush().map_err(self.e())
    }

    /// Collective close.
    pub fn close(self) -> Result<()> {
        let path = self.path.clone();
        drop(self.float_ds);
        drop(self.int_ds);
        self.file.close().map_err(io_err(&path))
    }

    fn ds(&self, name: &str) -> Result<Dataset> {
        self.file.dataset(name).map_err(self.e())
    }

    /// Status of every row.
    pub fn statuses(&self) -> Result<Vec<Status>> {
        let v: Vec<u8> = self.ds("tasks/status")?.read_raw().map_err(self.e())?;
        Ok(v.into_iter().map(Status::from_code).collect())
    }

    /// Attempts of every row.
    pub fn attempts(&self) -> Result<Vec<u32>> {
        self.ds("tasks/attempts")?.read_raw().map_err(self.e())
    }

    /// Error messages of every row ("" where none).
    pub fn errors(&self) -> Result<Vec<String>> {
        let v: Vec<FixedUnicode<ERROR_BYTES>> =
            self.ds("tasks/error")?.read_raw().map_err(self.e())?;
        Ok(v.iter().map(|s| s.as_str().to_string()).collect())
    }

    /// Wall seconds of every row (NaN where not run).
    pub fn wall_seconds(&self) -> Result<Vec<f64>> {
        self.ds("tasks/wall_seconds")?.read_raw().map_err(self.e())
    }

    /// A float summary column by name.
    pub fn float_column(&self, name: &str) -> Result<Vec<f64>> {
        self.ds(&format!("summary/{name}"))?
            .read_raw()
            .map_err(self.e())
    }

    /// An integer summary column by name.
    pub fn int_column(&self, name: &str) -> Result<Vec<u64>> {
        self.ds(&format!("summary/{name}"))?
            .read_raw()
            .map_err(self.e())
    }

    /// MSD rows [rows × T], row-major.
    pub fn msd(&self) -> Result<Vec<f64>> {
        self.ds("msd")?.read_raw().map_err(self.e())
    }

    /// MSD(t, t−2), [rows, T] row-major.
    pub fn msd2(&self) -> Result<Vec<f64>> {
        self.ds("msd2")?.read_raw().map_err(self.e())
    }

    /// The curve of one row.
    pub fn curve(&self, row: usize) -> Result<Curve> {
        let (o, l) = (
            self.layout.curve_offset[row] as usize,
            self.layout.curve_length[row] as usize,
        );
        let rd = |name: &str| -> Result<Vec<f64>> {
            Ok(self
                .ds(&format!("curves/{name}"))?
                .read_slice_1d::<f64, _>(o..o + l)
                .map_err(self.e())?
                .to_vec())
        };
        Ok(Curve {
            strain: rd("strain")?,
            stress: rd("stress")?,
            energy: rd("energy")?,
            work: rd("work")?,
            iterations: self
                .ds("curves/iterations")?
                .read_slice_1d::<u32, _>(o..o + l)
                .map_err(self.e())?
                .to_vec(),
        })
    }

    /// Stress drops of the last cycle of one row: (step, strain, size).
    pub fn drops(&self, row: usize, count: usize) -> Result<(Vec<u32>, Vec<f64>, Vec<f64>)> {
        let o = self.layout.drop_offset[row] as usize;
        let count = count.min(self.layout.drop_capacity[row] as usize);
        Ok((
            self.ds("drops/step")?
                .read_slice_1d::<u32, _>(o..o + count)
                .map_err(self.e())?
                .to_vec(),
            self.ds("drops/strain")?
                .read_slice_1d::<f64, _>(o..o + count)
                .map_err(self.e())?
                .to_vec(),
            self.ds("drops/size")?
                .read_slice_1d::<f64, _>(o..o + count)
                .map_err(self.e())?
                .to_vec(),
        ))
    }

    /// Snapshot positions of one row: (initial [N×2], snapshots [(T+1)×N×2] flat, radius).
    pub fn snapshots(&self, row: usize) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        if !self.layout.record_snapshots {
            return Ok((Vec::new(), Vec::new(), Vec::new()));
        }
        let ini = self
            .ds("snapshots/initial")?
            .read_slice::<f64, _, ndarray::Ix2>(s![row, .., ..])
            .map_err(self.e())?;
        let pos = self
            .ds("snapshots/positions")?
            .read_slice::<f64, _, ndarray::Ix3>(s![row, .., .., ..])
            .map_err(self.e())?;
        let rad = self
            .ds("snapshots/radius")?
            .read_slice_1d::<f64, _>(s![row, ..])
            .map_err(self.e())?;
        Ok((
            ini.iter().cloned().collect(),
            pos.iter().cloned().collect(),
            rad.to_vec(),
        ))
    }

    /// Marks a row as started (status running, attempts = `attempt`).
    pub fn mark_running(&self, row: usize, attempt: u32) -> Result<()> {
        self.ds("tasks/attempts")?
            .write_slice(&[attempt][..], row..row + 1)
            .map_err(self.e())?;
        self.ds("tasks/status")?
            .write_slice(&[Status::Running as u8][..], row..row + 1)
            .map_err(self.e())
    }

    /// Marks an abandoned row as pending again.
    pub fn mark_pending(&self, row: usize) -> Result<()> {
        self.ds("tasks/status")?
            .write_slice(&[Status::Pending as u8][..], row..row + 1)
            .map_err(self.e())
    }

    /// Writes a finished task's rows, then its status (done).
    pub fn write_result(
        &self,
        row: usize,
        r: &TaskResult,
        wall_seconds: f64,
        attempt: u32,
    ) -> Result<()> {
        let l = &self.layout;
        if r.task.id != l.tasks[row].id
            || r.n != l.n
            || r.cycles != l.cycles
            || r.steps_per_amplitude != l.k[row]
        {
            return Err(StoreError::Io {
                path: self.path.display().to_string(),
                message: format!(
                    "result of task {} does not fit row {row} (task {})",
                    r.task.id, l.tasks[row].id
                ),
            });
        }
        self.write_summaries(row, r)?;
        if l.record_curve {
            self.write_curve(row, r)?;
        }
        self.write_drops(row, r)?;
        if l.record_snapshots && !r.snapshots.is_empty() {
            self.write_snapshots(row, r)?;
        }
        self.finish(row, Status::Done, "", wall_seconds, attempt)
    }

    /// Writes a result's summary fields and its MSD rows into `row`.
    fn write_summaries(&self, row: usize, r: &TaskResult) -> Result<()> {
        let e = self.e();
        for (fld, ds) in FLOAT_FIELDS.iter().zip(&self.float_ds) {
            ds.write_slice(&[(fld.get)(r)][..], row..row + 1)
                .map_err(&e)?;
        }
        for (fld, ds) in INT_FIELDS.iter().zip(&self.int_ds) {
            ds.write_slice(&[(fld.get)(r)][..], row..row + 1)
                .map_err(&e)?;
        }
        self.ds("msd")?
            .write_slice(&r.msd[..], s![row, ..])
            .map_err(&e)?;
        self.ds("msd2")?
            .write_slice(&r.msd2[..], s![row, ..])
            .map_err(&e)?;
        Ok(())
    }

    /// Writes a result's curve into the curve slot of `row` (refused if its length is not the
    /// slot's).
    fn write_curve(&self, row: usize, r: &TaskResult) -> Result<()> {
        let e = self.e();
        let l = &self.layout;
        let (o, len) = (l.curve_offset[row] as usize, l.curve_length[row] as usize);
        let c = &r.curve;
        if c.strain.len() != len {
            return Err(StoreError::Io {
                path: self.path.display().to_string(),
                message: format!(
                    "task {}: curve has {} points, layout expects {len}",
                    r.task.id,
                    c.strain.len()
                ),
            });
        }
        for name in CURVE_F64 {
            self.ds(&format!("curves/{name}"))?
                .write_slice(c.column(name), o..o + len)
                .map_err(&e)?;
        }
        self.ds("curves/iterations")?
            .write_slice(&c.iterations[..], o..o + len)
            .map_err(&e)?;
        Ok(())
    }

    /// Writes a result's stress drops (at most the slot's capacity) into the drop slot of `row`.
    fn write_drops(&self, row: usize, r: &TaskResult) -> Result<()> {
        let e = self.e();
        let l = &self.layout;
        let nd = r.drops.len().min(l.drop_capacity[row] as usize);
        if nd > 0 {
            let o = l.drop_offset[row] as usize;
            let steps: Vec<u32> = r.drops[..nd].iter().map(|d| d.step as u32).collect();
            let strains: Vec<f64> = r.drops[..nd].iter().map(|d| d.strain).collect();
            let sizes: Vec<f64> = r.drops[..nd].iter().map(|d| d.size).collect();
            self.ds("drops/step")?
                .write_slice(&steps[..], o..o + nd)
                .map_err(&e)?;
            self.ds("drops/strain")?
                .write_slice(&strains[..], o..o + nd)
                .map_err(&e)?;
            self.ds("drops/size")?
                .write_slice(&sizes[..], o..o + nd)
                .map_err(&e)?;
        }
        Ok(())
    }

    /// Writes a result's initial state, snapshots and radii into `row`.
    fn write_snapshots(&self, row: usize, r: &TaskResult) -> Result<()> {
        let e = self.e();
        let l = &self.layout;
        let n = l.n;
        let ini: Vec<f64> = r
            .initial_positions
            .iter()
            .flat_map(|p| [p[0], p[1]])
            .collect();
        let v = ArrayView2::from_shape((n, 2), &ini).map_err(|x| StoreError::Io {
            path: self.path.display().to_string(),
            message: x.to_string(),
        })?;
        self.ds("snapshots/initial")?
            .write_slice(v, s![row, .., ..])
            .map_err(&e)?;
        let pos: Vec<f64> = r
            .snapshots
            .iter()
            .flat_map(|s| s.iter().flat_map(|p| [p[0], p[1]]))
            .collect();
        let v = ArrayView3::from_shape((l.cycles + 1, n, 2), &pos).map_err(|x| StoreError::Io {
            path: self.path.display().to_string(),
            message: x.to_string(),
        })?;
        self.ds("snapshots/positions")?
            .write_slice(v, s![row, .., .., ..])
            .map_err(&e)?;
        self.ds("snapshots/radius")?
            .write_slice(&r.radius[..], s![row, ..])
            .map_err(&e)?;
        Ok(())
    }

    /// Records a failed task: its error, then status failed.
    pub fn write_failure(
        &self,
        row: usize,
        message: &str,
        wall_seconds: f64,
        attempt: u32,
    ) -> Result<()> {
        self.finish(row, Status::Failed, message, wall_seconds, attempt)
    }

    fn finish(
        &self,
        row: usize,
        status: Status,
        message: &str,
        wall_seconds: f64,
        attempt: u32,
    ) -> Result<()> {
        let e = self.e();
        self.ds("tasks/error")?
            .write_slice(&[error_text(message)][..], row..row + 1)
            .map_err(&e)?;
        self.ds("tasks/wall_seconds")?
            .write_slice(&[wall_seconds][..], row..row + 1)
            .map_err(&e)?;
        self.ds("tasks/attempts")?
            .write_slice(&[attempt][..], row..row + 1)
            .map_err(&e)?;
        self.ds("tasks/status")?
            .write_slice(&[status as u8][..], row..row + 1)
            .map_err(&e)
    }

    /// Raw access for merge and tests.
    pub fn hdf5(&self) -> &File {
        &self.file
    }
}
