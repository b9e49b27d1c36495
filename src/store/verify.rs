//! Verifying the rows of a sweep file against their checksums (`schema` module doc): the
//! row table read once, each finished row's digests recomputed, the damaged rows listed
//! ([`SweepFile::damaged_rows`]) or the file refused ([`SweepFile::verify`]).

use super::error::*;
use super::file::SweepFile;
use super::schema::*;
use crate::simulate::Curve;
use crate::task::{Protocol, Task};
use hdf5::types::FixedUnicode;

/// A row whose stored digests do not match what it holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Damage {
    /// The row's index in the file.
    pub row: usize,
    /// The task as its (possibly damaged) task columns say, e.g. "task 3 (AQS A=0.001 seed 0)".
    pub task: String,
    /// The datasets whose digest does not match, e.g. "/summary/sigma_max".
    pub datasets: Vec<String>,
    /// What is wrong, e.g. "does not match its checksum".
    pub what: String,
}

impl Damage {
    /// One line: the row, the task, the datasets and what is wrong.
    pub fn describe(&self) -> String {
        format!(
            "row {}, {}: {} {}",
            self.row,
            self.task,
            self.datasets.join(", "),
            self.what
        )
    }
}

/// A short label of the task of stored task columns ([`Task::label`] where the protocol code is
/// known; the stored values as they are otherwise, since the columns may be damaged).
fn task_label(t: &TaskRow) -> String {
    match protocol_from_code(t.protocol) {
        Some(protocol) => Task {
            id: t.id,
            protocol,
            xi: (protocol == Protocol::Aqrd).then_some(t.xi),
            amplitude: t.amplitude,
            seed: t.seed,
            job_seed: t.job_seed,
        }
        .label(),
        None => format!(
            "task {} (protocol {} A={} seed {})",
            t.id, t.protocol, t.amplitude, t.seed
        ),
    }
}

/// The whole task table, the checksum rows and the summary and per-cycle datasets of a file,
/// read once for verifying or copying its rows.
pub struct RowTable {
    /// The task columns of every row.
    pub tasks: Vec<TaskRow>,
    /// [rows × P] row-major.
    sums: Vec<u64>,
    floats: Vec<Vec<f64>>,
    ints: Vec<Vec<u64>>,
    msd: Vec<f64>,
    msd2: Vec<f64>,
}

impl RowTable {
    fn sums(&self, r: usize) -> &[u64] {
        let p = checksum_part_count();
        &self.sums[r * p..(r + 1) * p]
    }
}

/// Rows of data read at once when verifying (a batch is cut at this many bytes).
const BATCH_BYTES: u64 = 64 << 20;

impl SweepFile {
    /// The task table, checksum rows and summaries, read once (see [`RowTable`]).
    pub fn row_table(&self) -> Result<RowTable> {
        let u = |name: &str| self.read_all::<u64>(&format!("tasks/{name}"));
        let (id, seed, job_seed, k) = (
            u("id")?,
            u("seed")?,
            u("job_seed")?,
            u("steps_per_amplitude")?,
        );
        let (co, cl, dof, dc) = (
            u("curve_offset")?,
            u("curve_length")?,
            u("drop_offset")?,
            u("drop_capacity")?,
        );
        let protocol: Vec<u8> = self.read_all("tasks/protocol")?;
        let xi: Vec<f64> = self.read_all("tasks/xi")?;
        let amplitude: Vec<f64> = self.read_all("tasks/amplitude")?;
        let status: Vec<u8> = self.read_all("tasks/status")?;
        let attempts = self.attempts()?;
        let wall = self.wall_seconds()?;
        let errors: Vec<FixedUnicode<ERROR_BYTES>> = self.read_all("tasks/error")?;
        let tasks = (0..id.len())
            .map(|r| TaskRow {
                id: id[r],
                protocol: protocol[r],
                xi: xi[r],
                amplitude: amplitude[r],
                seed: seed[r],
                job_seed: job_seed[r],
                k: k[r],
                curve_offset: co[r],
                curve_length: cl[r],
                drop_offset: dof[r],
                drop_capacity: dc[r],
                status: status[r],
                attempts: attempts[r],
                wall_seconds: wall[r],
                error: errors[r].as_bytes().to_vec(),
            })
            .collect();
        Ok(RowTable {
            tasks,
            sums: self.read_all("tasks/checksum")?,
            floats: FLOAT_FIELDS
                .iter()
                .map(|f| self.float_column(f.name))
                .collect::<Result<_>>()?,
            ints: INT_FIELDS
                .iter()
                .map(|f| self.int_column(f.name))
                .collect::<Result<_>>()?,
            msd: self.msd()?,
            msd2: self.msd2()?,
        })
    }

    /// The stored data of the rows `rows` (consecutive; their slots are contiguous).
    fn row_data(&self, table: &RowTable, rows: std::ops::Range<usize>) -> Result<Vec<RowData>> {
        let l = &self.layout;
        let (a, b) = (rows.start, rows.end);
        let t = l.cycles;
        let (c0, c1) = (
            l.curve_offset[a] as usize,
            (l.curve_offset[b - 1] + l.curve_length[b - 1]) as usize,
        );
        let curve = if l.record_curve {
            self.curve_range(c0..c1)?
        } else {
            Curve::default()
        };
        let (d0, d1) = (
            l.drop_offset[a] as usize,
            (l.drop_offset[b - 1] + l.drop_capacity[b - 1]) as usize,
        );
        let drop_step = self.read_range::<u32>("drops/step", d0..d1)?;
        let drop_strain = self.read_range::<f64>("drops/strain", d0..d1)?;
        let drop_size = self.read_range::<f64>("drops/size", d0..d1)?;
        let (ini, pos, rad) = self.snapshot_rows(a..b)?;
        let n = l.n;
        let stress_drops = INT_FIELDS
            .iter()
            .position(|f| f.name == "stress_drops_last_cycle")
            .expect("a schema field");
        let mut out = Vec::with_capacity(b - a);
        for r in a..b {
            let (co, cl) = (l.curve_offset[r] as usize - c0, l.curve_length[r] as usize);
            let cut = |v: &[f64]| v[co..co + cl].to_vec();
            let row_curve = if l.record_curve {
                Curve {
                    strain: cut(&curve.strain),
                    stress: cut(&curve.stress),
                    energy: cut(&curve.energy),
                    work: cut(&curve.work),
                    iterations: curve.iterations[co..co + cl].to_vec(),
                }
            } else {
                Curve::default()
            };
            let d = l.drop_offset[r] as usize - d0;
            let nd = (table.ints[stress_drops][r] as usize).min(l.drop_capacity[r] as usize);
            let snap = |v: &[f64], per: usize| {
                if l.record_snapshots {
                    v[(r - a) * per..(r - a + 1) * per].to_vec()
                } else {
                    Vec::new()
                }
            };
            out.push(RowData {
                floats: table.floats.iter().map(|c| c[r]).collect(),
                ints: table.ints.iter().map(|c| c[r]).collect(),
                msd: table.msd[r * t..(r + 1) * t].to_vec(),
                msd2: table.msd2[r * t..(r + 1) * t].to_vec(),
                curve: row_curve,
                drop_step: drop_step[d..d + nd].to_vec(),
                drop_strain: drop_strain[d..d + nd].to_vec(),
                drop_size: drop_size[d..d + nd].to_vec(),
                initial: snap(&ini, 2 * n),
                positions: snap(&pos, 2 * n * (t + 1)),
                radius: snap(&rad, n),
            });
        }
        Ok(out)
    }

    /// Row r's damage, if any: its stored digests against the task columns and, for a done
    /// row, `data` (schema module doc: a pending row holds no digest, a running row is not
    /// checked).
    fn check_row(&self, table: &RowTable, r: usize, data: Option<&RowData>) -> Option<Damage> {
        let t = &table.tasks[r];
        let stored = table.sums(r);
        let parts = checksum_parts();
        let task = task_label(t);
        let damage = |datasets: Vec<String>, what: &str| Damage {
            row: r,
            task: task.clone(),
            datasets,
            what: what.to_string(),
        };
        match t.status() {
            Status::Running => None,
            Status::Pending => (stored.iter().any(|&s| s != 0)).then(|| {
                damage(
                    vec!["/tasks/status".into()],
                    "is 0 (pending), but the row holds the checksums of a finished row",
                )
            }),
            Status::Failed => (stored[0] != t.digest())
                .then(|| damage(vec!["/tasks".into()], "does not match its checksum")),
            Status::Done => {
                let want = row_checksum(t, data);
                let bad: Vec<String> = (0..parts.len())
                    .filter(|&i| stored[i] != want[i])
                    .map(|i| format!("/{}", parts[i]))
                    .collect();
                if bad.len() == parts.len() {
                    // Every data part is bound to the task's parameters: all of them failing
                    // with the task columns says that the parameters changed.
                    return Some(damage(
                        vec!["/tasks".into()],
                        "does not match its checksum, and no dataset of the row matches the task it names (its parameters in /tasks changed)",
                    ));
                }
                (!bad.is_empty()).then(|| damage(bad, "does not match its checksum"))
            }
        }
    }

    /// Every row that does not match its checksums (schema module doc), in row order. Reads
    /// every finished row's data once, in batches of consecutive done rows.
    pub fn damaged_rows(&self) -> Result<Vec<Damage>> {
        let table = self.row_table()?;
        let l = &self.layout;
        let mut out = Vec::new();
        let mut r = 0;
        while r < l.rows() {
            if table.tasks[r].status() != Status::Done {
                out.extend(self.check_row(&table, r, None));
                r += 1;
                continue;
            }
            let mut end = r + 1;
            let mut bytes = l.row_bytes(r);
            while end < l.rows()
                && table.tasks[end].status() == Status::Done
                && bytes + l.row_bytes(end) <= BATCH_BYTES
            {
                bytes += l.row_bytes(end);
                end += 1;
            }
            let data = self.row_data(&table, r..end)?;
            for (i, d) in data.iter().enumerate() {
                out.extend(self.check_row(&table, r + i, Some(d)));
            }
            r = end;
        }
        if !out.is_empty() {
            // A writer may have started a row's rerun (status first) between our reads of its
            // status and of its checksum: that row is not damaged.
            let now = self.statuses()?;
            out.retain(|d| now[d.row] == table.tasks[d.row].status());
        }
        Ok(out)
    }

    /// Refuses the file if any row is damaged: the error names the first, its task and
    /// datasets, and how many more there are.
    pub fn verify(&self) -> Result<()> {
        let damage = self.damaged_rows()?;
        let Some(first) = damage.first() else {
            return Ok(());
        };
        Err(StoreError::Input {
            path: self.path.display().to_string(),
            message: damaged_message(&damage, first),
        })
    }

    /// Row r's data, verified against its checksums (None unless done): what a copy reads.
    pub fn verified_row(&self, table: &RowTable, r: usize) -> Result<Option<RowData>> {
        let data = match table.tasks[r].status() {
            Status::Done => Some(self.row_data(table, r..r + 1)?.remove(0)),
            _ => None,
        };
        if let Some(d) = self.check_row(table, r, data.as_ref()) {
            return Err(StoreError::Input {
                path: self.path.display().to_string(),
                message: damaged_message(std::slice::from_ref(&d), &d),
            });
        }
        Ok(data)
    }
}

/// The refusal of a file with damaged rows (`first` of `damage`).
pub(super) fn damaged_message(damage: &[Damage], first: &Damage) -> String {
    format!(
        "is damaged: {}{} (its data or its digest in /tasks/checksum changed after it was written); nothing was read from it. `memsweep status` lists the damaged rows; `memsweep sweep JOB -o FILE --rerun-damaged` reruns them",
        first.describe(),
        match damage.len() {
            1 => String::new(),
            n => format!(" (and {} more row(s))", n - 1),
        }
    )
}
