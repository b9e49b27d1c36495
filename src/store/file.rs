//! Reading and writing sweep files (layout and checksums in `schema`). Parallel (MPI-IO) when
//! given a communicator: creation, opening, flushing and closing are collective; each task's rows
//! are written independently by whichever rank ran it: its data, its task columns, its checksum
//! row, its status flag last. Every reader verifies the rows it opens ([`SweepFile::open_read`]:
//! every finished row against its checksums); [`SweepFile::damaged_rows`] lists the rows that do
//! not match. A failed write says what happened ([`write_error`]): no space left (naming the
//! device and what was needed), permission denied, a read-only file system, or another I/O
//! error; a failed read of a file opened for reading is a damaged file.

use super::create::*;
use super::error::*;
use super::open::*;
use super::schema::*;
use super::verify::*;
use crate::simulate::{Curve, TaskResult};
use hdf5::types::FixedUnicode;
use hdf5::{Dataset, File, H5Type};
use ndarray::{s, ArrayView2, ArrayView3};
use std::path::{Path, PathBuf};

/// The MPI communicator handle HDF5's MPI-IO driver takes.
pub type RawComm = mpi::ffi::MPI_Comm;

/// An open sweep file.
pub struct SweepFile {
    /// The file's path.
    pub path: PathBuf,
    pub(super) file: File,
    /// Where each task's rows live.
    pub layout: Layout,
    /// The provenance root attributes.
    pub provenance: Provenance,
    pub(super) float_ds: Vec<Dataset>,
    pub(super) int_ds: Vec<Dataset>,
    /// Opened (or created) for writing: errors are write errors; otherwise a failed read means
    /// a damaged file.
    pub(super) writable: bool,
}

impl SweepFile {
    /// Creates a new file (fails if `path` exists: outputs are never overwritten here), in the
    /// HDF5 1.10 file format (checksummed metadata). With `comm` every rank of it must call this
    /// (collective); only the rank with `writer = true` writes the static task table.
    pub fn create(
        path: &Path,
        layout: Layout,
        provenance: Provenance,
        comm: Option<RawComm>,
        writer: bool,
    ) -> Result<SweepFile> {
        let need = layout.bytes();
        let we = |what: &'static str| move |e: hdf5::Error| write_error(path, &e, what, need);
        let mut builder = file_options(comm);
        builder.with_fapl(|p| p.libver_v110());
        let file = builder.create_excl(path).map_err(|err| {
            match write_error(path, &err, "the new file", need) {
                StoreError::Io { path, message } => StoreError::Io {
                    path,
                    message: format!("cannot create: {message}"),
                },
                other => other,
            }
        })?;
        // Attributes (collective: identical values on every rank).
        write_root_attrs(&file, &layout, &provenance).map_err(we("the file's attributes"))?;
        for g in ["tasks", "summary", "curves", "drops", "snapshots"] {
            file.create_group(g).map_err(we("the file's groups"))?;
        }
        create_task_table(&file, layout.rows()).map_err(we("the task table"))?;
        let (float_ds, int_ds) =
            create_summaries(&file, &layout).map_err(we("the summary datasets"))?;
        create_flat_and_snapshots(&file, &layout).map_err(we("the data sets"))?;
        write_descriptions(&file).map_err(we("the descriptive attributes"))?;

        let sf = SweepFile {
            path: path.to_path_buf(),
            file,
            layout,
            provenance,
            float_ds,
            int_ds,
            writable: true,
        };
        if writer {
            sf.write_task_table().map_err(we("the task table"))?;
        }
        sf.file.flush().map_err(we("the new file"))?;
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
        let e = |err: hdf5::Error| damaged(path, "the task table or attributes", &err);
        let provenance = read_provenance(&file).map_err(e)?;
        let layout = read_layout(&file, &shown, &e)?;
        let mut float_ds = Vec::new();
        for fld in FLOAT_FIELDS {
            float_ds.push(file.dataset(&format!("summary/{}", fld.name)).map_err(e)?);
        }
        let mut int_ds = Vec::new();
        for fld in INT_FIELDS {
            int_ds.push(file.dataset(&format!("summary/{}", fld.name)).map_err(e)?);
        }
        Ok(SweepFile {
            path: path.to_path_buf(),
            file,
            layout,
            provenance,
            float_ds,
            int_ds,
            writable: rw,
        })
    }

    /// Opens for resuming (collective with `comm`). Rows are not verified here: the sweep
    /// verifies them on rank 0 before (`damaged_rows`).
    pub fn open_rw(path: &Path, comm: Option<RawComm>) -> Result<SweepFile> {
        Self::open_with(path, comm, true)
    }

    /// Opens read-only, serially (no MPI), and verifies every finished row against its
    /// checksums: a damaged row is refused ([`StoreError::Input`], naming the row, its task and
    /// the datasets). What `report`, `export`, `plan --calibrate`, `run --initial` and the
    /// comparisons read through.
    pub fn open_read(path: &Path) -> Result<SweepFile> {
        let f = Self::open_unverified(path)?;
        f.verify()?;
        Ok(f)
    }

    /// Opens read-only, serially, without verifying the rows: for `status` (which lists the
    /// damaged rows), the sweep's decision about an existing output and the copies of `merge`
    /// and growth (which verify each row they copy).
    pub fn open_unverified(path: &Path) -> Result<SweepFile> {
        Self::open_with(path, None, false)
    }

    /// The error of a failed read of `what`: a damaged file when opened for reading, an I/O
    /// error otherwise.
    pub(super) fn rerr<'a>(&'a self, what: &'a str) -> impl Fn(hdf5::Error) -> StoreError + 'a {
        move |e| {
            if self.writable {
                StoreError::Io {
                    path: self.path.display().to_string(),
                    message: format!("reading {what}: {}", error_detail(&e)),
                }
            } else {
                damaged(&self.path, what, &e)
            }
        }
    }

    /// The error of a failed write of `what`, which needed `needed` bytes ([`write_error`]).
    pub(super) fn werr<'a>(
        &'a self,
        what: &'a str,
        needed: u64,
    ) -> impl Fn(hdf5::Error) -> StoreError + 'a {
        move |e| write_error(&self.path, &e, what, needed)
    }

    /// Collective flush.
    pub fn flush(&self) -> Result<()> {
        self.file.flush().map_err(self.werr("the file", 0))
    }

    /// Collective close.
    pub fn close(self) -> Result<()> {
        let path = self.path.clone();
        drop(self.float_ds);
        drop(self.int_ds);
        self.file
            .close()
            .map_err(|e| write_error(&path, &e, "the file's metadata", 0))
    }

    pub(super) fn ds(&self, name: &str) -> Result<Dataset> {
        self.file.dataset(name).map_err(|e| {
            if self.writable {
                io_err(&self.path)(e)
            } else {
                damaged(&self.path, &format!("/{name}"), &e)
            }
        })
    }

    /// Reads the whole dataset `name`.
    pub(super) fn read_all<T: H5Type>(&self, name: &str) -> Result<Vec<T>> {
        self.ds(name)?
            .read_raw()
            .map_err(self.rerr(&format!("/{name}")))
    }

    /// Status of every row.
    pub fn statuses(&self) -> Result<Vec<Status>> {
        let v: Vec<u8> = self.read_all("tasks/status")?;
        Ok(v.into_iter().map(Status::from_code).collect())
    }

    /// Attempts of every row.
    pub fn attempts(&self) -> Result<Vec<u32>> {
        self.read_all("tasks/attempts")
    }

    /// Error messages of every row ("" where none).
    pub fn errors(&self) -> Result<Vec<String>> {
        let v: Vec<FixedUnicode<ERROR_BYTES>> = self.read_all("tasks/error")?;
        Ok(v.iter()
            .map(|s| String::from_utf8_lossy(s.as_bytes()).into_owned())
            .collect())
    }

    /// Wall seconds of every row (NaN where not run).
    pub fn wall_seconds(&self) -> Result<Vec<f64>> {
        self.read_all("tasks/wall_seconds")
    }

    /// A float summary column by name.
    pub fn float_column(&self, name: &str) -> Result<Vec<f64>> {
        self.read_all(&format!("summary/{name}"))
    }

    /// An integer summary column by name.
    pub fn int_column(&self, name: &str) -> Result<Vec<u64>> {
        self.read_all(&format!("summary/{name}"))
    }

    /// MSD rows [rows × T], row-major.
    pub fn msd(&self) -> Result<Vec<f64>> {
        self.read_all("msd")
    }

    /// MSD(t, t−2), [rows, T] row-major.
    pub fn msd2(&self) -> Result<Vec<f64>> {
        self.read_all("msd2")
    }

    /// Reads the 1-D slice `range` of dataset `name`.
    pub(super) fn read_range<T: H5Type + Clone>(
        &self,
        name: &str,
        range: std::ops::Range<usize>,
    ) -> Result<Vec<T>> {
        Ok(self
            .ds(name)?
            .read_slice_1d::<T, _>(range)
            .map_err(self.rerr(&format!("/{name}")))?
            .to_vec())
    }

    /// The curve of one row.
    pub fn curve(&self, row: usize) -> Result<Curve> {
        let (o, l) = (
            self.layout.curve_offset[row] as usize,
            self.layout.curve_length[row] as usize,
        );
        self.curve_range(o..o + l)
    }

    /// The curve points `range` of the flat curve datasets.
    pub(super) fn curve_range(&self, range: std::ops::Range<usize>) -> Result<Curve> {
        let rd = |name: &str| self.read_range::<f64>(&format!("curves/{name}"), range.clone());
        Ok(Curve {
            strain: rd("strain")?,
            stress: rd("stress")?,
            energy: rd("energy")?,
            work: rd("work")?,
            iterations: self.read_range::<u32>("curves/iterations", range.clone())?,
        })
    }

    /// Stress drops of the last cycle of one row: (step, strain, size).
    pub fn drops(&self, row: usize, count: usize) -> Result<(Vec<u32>, Vec<f64>, Vec<f64>)> {
        let o = self.layout.drop_offset[row] as usize;
        let count = count.min(self.layout.drop_capacity[row] as usize);
        Ok((
            self.read_range::<u32>("drops/step", o..o + count)?,
            self.read_range::<f64>("drops/strain", o..o + count)?,
            self.read_range::<f64>("drops/size", o..o + count)?,
        ))
    }

    /// Snapshot positions of one row: (initial [N×2], snapshots [(T+1)×N×2] flat, radius).
    pub fn snapshots(&self, row: usize) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        let (ini, pos, rad) = self.snapshot_rows(row..row + 1)?;
        Ok((ini, pos, rad))
    }

    /// Snapshot datasets of the rows `rows`, flat and row-major (empty without snapshots).
    pub(super) fn snapshot_rows(
        &self,
        rows: std::ops::Range<usize>,
    ) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        if !self.layout.record_snapshots {
            return Ok((Vec::new(), Vec::new(), Vec::new()));
        }
        let ini = self
            .ds("snapshots/initial")?
            .read_slice::<f64, _, ndarray::Ix3>(s![rows.clone(), .., ..])
            .map_err(self.rerr("/snapshots/initial"))?;
        let pos = self
            .ds("snapshots/positions")?
            .read_slice::<f64, _, ndarray::Ix4>(s![rows.clone(), .., .., ..])
            .map_err(self.rerr("/snapshots/positions"))?;
        let rad = self
            .ds("snapshots/radius")?
            .read_slice::<f64, _, ndarray::Ix2>(s![rows, ..])
            .map_err(self.rerr("/snapshots/radius"))?;
        Ok((
            ini.iter().cloned().collect(),
            pos.iter().cloned().collect(),
            rad.iter().cloned().collect(),
        ))
    }

    /// Marks a row as started: status running first (so that a kill leaves it unfinished),
    /// then its attempts, then no checksum.
    pub fn mark_running(&self, row: usize, attempt: u32) -> Result<()> {
        self.write_status(row, Status::Running)?;
        self.ds("tasks/attempts")?
            .write_slice(&[attempt][..], row..row + 1)
            .map_err(self.werr("the task's attempts", 4))?;
        self.clear_checksum(row)
    }

    /// Marks an abandoned row as pending again (its checksum cleared first).
    pub fn mark_pending(&self, row: usize) -> Result<()> {
        self.clear_checksum(row)?;
        self.write_status(row, Status::Pending)
    }

    /// Prepares a damaged row for its rerun (`sweep --rerun-damaged`): status running, the task
    /// columns of `layout`'s row (the job's, which the damage may have changed), no checksum.
    pub fn mark_for_rerun(&self, row: usize, layout: &Layout) -> Result<()> {
        self.write_status(row, Status::Running)?;
        let t = &layout.tasks[row];
        let e = self.werr("the task's parameters", 41);
        for (name, v) in [
            ("tasks/id", t.id),
            ("tasks/seed", t.seed),
            ("tasks/job_seed", t.job_seed),
        ] {
            self.ds(name)?
                .write_slice(&[v][..], row..row + 1)
                .map_err(&e)?;
        }
        self.ds("tasks/protocol")?
            .write_slice(&[protocol_code(t.protocol)][..], row..row + 1)
            .map_err(&e)?;
        for (name, v) in [
            ("tasks/xi", t.xi.unwrap_or(f64::NAN)),
            ("tasks/amplitude", t.amplitude),
        ] {
            self.ds(name)?
                .write_slice(&[v][..], row..row + 1)
                .map_err(&e)?;
        }
        self.clear_checksum(row)
    }

    fn write_status(&self, row: usize, status: Status) -> Result<()> {
        self.ds("tasks/status")?
            .write_slice(&[status as u8][..], row..row + 1)
            .map_err(self.werr("the task's status", 1))
    }

    fn clear_checksum(&self, row: usize) -> Result<()> {
        let zeros = vec![0u64; checksum_part_count()];
        self.ds("tasks/checksum")?
            .write_slice(&zeros[..], s![row, ..])
            .map_err(self.werr("the task's checksum", 8 * zeros.len() as u64))
    }

    /// Writes a finished task's rows, then its checksum, then its status (done).
    pub fn write_result(
        &self,
        row: usize,
        r: &TaskResult,
        wall_seconds: f64,
        attempt: u32,
    ) -> Result<()> {
        let l = &self.layout;
        let misfit = |message: String| StoreError::Io {
            path: self.path.display().to_string(),
            message,
        };
        if r.task.id != l.tasks[row].id
            || r.n != l.n
            || r.cycles != l.cycles
            || r.steps_per_amplitude != l.k[row]
        {
            return Err(misfit(format!(
                "result of task {} does not fit row {row} (task {})",
                r.task.id, l.tasks[row].id
            )));
        }
        let data = RowData::of_result(r, l, row).map_err(misfit)?;
        self.write_row(row, Some(&data), Status::Done, "", wall_seconds, attempt)
    }

    /// Records a failed task: its error, its checksum, then status failed.
    pub fn write_failure(
        &self,
        row: usize,
        message: &str,
        wall_seconds: f64,
        attempt: u32,
    ) -> Result<()> {
        self.write_row(row, None, Status::Failed, message, wall_seconds, attempt)
    }

    /// Writes a row: its data (a done row), its error, wall time and attempts, its checksum
    /// row (a done or failed row), its status last.
    fn write_row(
        &self,
        row: usize,
        data: Option<&RowData>,
        status: Status,
        message: &str,
        wall_seconds: f64,
        attempt: u32,
    ) -> Result<()> {
        let what = format!(
            "the results of task {} (row {row})",
            self.layout.tasks[row].id
        );
        let needed = self.layout.row_bytes(row);
        let e = self.werr(&what, needed);
        if let Some(d) = data {
            self.write_data(row, d).map_err(&e)?;
        }
        let error = error_text(message);
        self.ds("tasks/error")?
            .write_slice(&[error][..], row..row + 1)
            .map_err(&e)?;
        self.ds("tasks/wall_seconds")?
            .write_slice(&[wall_seconds][..], row..row + 1)
            .map_err(&e)?;
        self.ds("tasks/attempts")?
            .write_slice(&[attempt][..], row..row + 1)
            .map_err(&e)?;
        if matches!(status, Status::Done | Status::Failed) {
            let task = self
                .layout
                .task_row(row, status, attempt, wall_seconds, error.as_bytes());
            let sums = row_checksum(&task, data);
            self.ds("tasks/checksum")?
                .write_slice(&sums[..], s![row, ..])
                .map_err(&e)?;
        }
        self.write_status(row, status)
    }

    /// Writes a row's data: summaries and MSD rows, curve slot, used drop slots, snapshots.
    fn write_data(&self, row: usize, d: &RowData) -> hdf5::Result<()> {
        let l = &self.layout;
        for (v, ds) in d.floats.iter().zip(&self.float_ds) {
            ds.write_slice(&[*v][..], row..row + 1)?;
        }
        for (v, ds) in d.ints.iter().zip(&self.int_ds) {
            ds.write_slice(&[*v][..], row..row + 1)?;
        }
        self.file
            .dataset("msd")?
            .write_slice(&d.msd[..], s![row, ..])?;
        self.file
            .dataset("msd2")?
            .write_slice(&d.msd2[..], s![row, ..])?;
        if l.record_curve {
            let (o, len) = (l.curve_offset[row] as usize, l.curve_length[row] as usize);
            for name in CURVE_F64 {
                self.file
                    .dataset(&format!("curves/{name}"))?
                    .write_slice(d.curve.column(name), o..o + len)?;
            }
            self.file
                .dataset("curves/iterations")?
                .write_slice(&d.curve.iterations[..], o..o + len)?;
        }
        let nd = d.drop_step.len();
        if nd > 0 {
            let o = l.drop_offset[row] as usize;
            self.file
                .dataset("drops/step")?
                .write_slice(&d.drop_step[..], o..o + nd)?;
            self.file
                .dataset("drops/strain")?
                .write_slice(&d.drop_strain[..], o..o + nd)?;
            self.file
                .dataset("drops/size")?
                .write_slice(&d.drop_size[..], o..o + nd)?;
        }
        if l.record_snapshots {
            let n = l.n;
            let v = ArrayView2::from_shape((n, 2), &d.initial).map_err(hdf5::Error::from)?;
            self.file
                .dataset("snapshots/initial")?
                .write_slice(v, s![row, .., ..])?;
            let v = ArrayView3::from_shape((l.cycles + 1, n, 2), &d.positions)
                .map_err(hdf5::Error::from)?;
            self.file
                .dataset("snapshots/positions")?
                .write_slice(v, s![row, .., .., ..])?;
            self.file
                .dataset("snapshots/radius")?
                .write_slice(&d.radius[..], s![row, ..])?;
        }
        Ok(())
    }

    /// Copies row `src_row` of `src` (whose [`RowTable`] is `table`) into row `dst_row` of this
    /// new file: a done row's data verified against its checksums, its error, wall time and
    /// attempts, a new checksum row for this file's task columns, its status last. A pending
    /// or running row keeps its status and attempts only.
    pub fn copy_row_from(
        &self,
        dst_row: usize,
        src: &SweepFile,
        table: &RowTable,
        src_row: usize,
    ) -> Result<()> {
        let t = &table.tasks[src_row];
        let data = src.verified_row(table, src_row)?;
        match t.status() {
            Status::Done | Status::Failed => self.write_row(
                dst_row,
                data.as_ref(),
                t.status(),
                &String::from_utf8_lossy(&t.error),
                t.wall_seconds,
                t.attempts,
            ),
            s => {
                self.ds("tasks/attempts")?
                    .write_slice(&[t.attempts][..], dst_row..dst_row + 1)
                    .map_err(self.werr("the task's attempts", 4))?;
                self.write_status(dst_row, s)
            }
        }
    }

    /// Raw access (the comparisons of `store::compare`, tests).
    pub fn hdf5(&self) -> &File {
        &self.file
    }
}
