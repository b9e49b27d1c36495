//! The row and attribute checksums (parent module doc): the parts of a row, their digests, and
//! the row as stored ([`TaskRow`], [`RowData`]).

use super::*;
use sha2::{Digest, Sha256};

/// The number of parts of [`checksum_parts`]: the columns of `/tasks/checksum`.
pub const fn checksum_part_count() -> usize {
    1 + FLOAT_FIELDS.len() + INT_FIELDS.len() + PER_CYCLE.len() + CURVE_F64.len() + 1 + 3 + 3
}

/// The parts of a row that `/tasks/checksum` holds a digest of, in its column order: `tasks`
/// (the row's `/tasks` columns), then the datasets the row owns data in (module doc).
pub fn checksum_parts() -> Vec<String> {
    let mut v = vec!["tasks".to_string()];
    v.extend(FLOAT_FIELDS.iter().map(|f| format!("summary/{}", f.name)));
    v.extend(INT_FIELDS.iter().map(|f| format!("summary/{}", f.name)));
    v.extend(PER_CYCLE.iter().map(|c| c.to_string()));
    v.extend(CURVE_F64.iter().map(|c| format!("curves/{c}")));
    v.push("curves/iterations".into());
    for c in ["drops/step", "drops/strain", "drops/size"] {
        v.push(c.into());
    }
    for c in [
        "snapshots/initial",
        "snapshots/positions",
        "snapshots/radius",
    ] {
        v.push(c.into());
    }
    v
}

/// The domain tag every digest starts with (a digest of another format never matches). Version
/// 5 only added attributes (the root's, covered by `attribute_checksums` by name, and those of
/// the groups and datasets, which no digest covers), so its digests are version 4's, tag
/// included.
const DIGEST_DOMAIN: &[u8] = b"memsweep-sweep 4\0";

/// The first 8 bytes (little-endian) of SHA-256 over the domain tag, `name`, a NUL, `identity`
/// and `chunks` in order.
pub fn part_digest(name: &str, identity: &[u8], chunks: &[&[u8]]) -> u64 {
    let mut h = Sha256::new();
    h.update(DIGEST_DOMAIN);
    h.update(name.as_bytes());
    h.update([0u8]);
    h.update(identity);
    for c in chunks {
        h.update(c);
    }
    let d = h.finalize();
    u64::from_le_bytes(d[..8].try_into().expect("SHA-256 has 32 bytes"))
}

/// The digest of a root attribute's value (a string's UTF-8 bytes, an integer's 8 little-endian
/// bytes).
pub fn attribute_digest(name: &str, value: &[u8]) -> u64 {
    part_digest(&format!("attribute {name}"), &[], &[value])
}

/// Little-endian bytes of f64 values, bit for bit (NaN payloads included).
pub fn f64_bytes(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_bits().to_le_bytes()).collect()
}

/// Little-endian bytes of u64 values.
pub fn u64_bytes(v: &[u64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Little-endian bytes of u32 values.
pub fn u32_bytes(v: &[u32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// The `/tasks` columns of one row, as stored: the `tasks` checksum part.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskRow {
    /// /tasks/id: the task's id, its index in the job's task list.
    pub id: u64,
    /// /tasks/protocol: the protocol code ([`protocol_code`]).
    pub protocol: u8,
    /// As stored (NaN for AQS).
    pub xi: f64,
    /// /tasks/amplitude: γmax (AQS) or ũmax/L (AQRD).
    pub amplitude: f64,
    /// /tasks/seed: the seed index.
    pub seed: u64,
    /// /tasks/job_seed: the job seed.
    pub job_seed: u64,
    /// /tasks/steps_per_amplitude: K, the steps from 0 to the amplitude.
    pub k: u64,
    /// /tasks/curve_offset: the first point of the row's curve in /curves.
    pub curve_offset: u64,
    /// /tasks/curve_length: the points of the row's curve, 1 + K + 4KT (0 without curves).
    pub curve_length: u64,
    /// /tasks/drop_offset: the first of the row's slots in /drops.
    pub drop_offset: u64,
    /// /tasks/drop_capacity: the row's slots in /drops, 4K.
    pub drop_capacity: u64,
    /// /tasks/status: the status code ([`Status`]).
    pub status: u8,
    /// /tasks/attempts: how many times the task was started.
    pub attempts: u32,
    /// /tasks/wall_seconds: the wall time of the task's last run (s; NaN until it ran).
    pub wall_seconds: f64,
    /// The error's bytes (trailing NULs dropped).
    pub error: Vec<u8>,
}

impl TaskRow {
    /// The task's parameters as bytes, bound into every data part's digest (not the id or the
    /// slots, which a merge or a growth renumbers).
    pub fn identity(&self) -> Vec<u8> {
        let mut b = vec![self.protocol];
        b.extend(f64_bytes(&[self.xi, self.amplitude]));
        b.extend(u64_bytes(&[self.seed, self.job_seed, self.k]));
        b
    }

    /// The digest of the `tasks` part: every column.
    pub fn digest(&self) -> u64 {
        let mut b = u64_bytes(&[
            self.id,
            self.seed,
            self.job_seed,
            self.k,
            self.curve_offset,
            self.curve_length,
            self.drop_offset,
            self.drop_capacity,
        ]);
        b.push(self.protocol);
        b.extend(f64_bytes(&[self.xi, self.amplitude, self.wall_seconds]));
        b.push(self.status);
        b.extend(self.attempts.to_le_bytes());
        b.extend(&self.error);
        part_digest("tasks", &[], &[&b])
    }

    /// The row's status, from its code ([`Status::from_code`]).
    pub fn status(&self) -> Status {
        Status::from_code(self.status)
    }
}

/// Everything one row owns outside `/tasks`, as stored: its summary values (in the order of
/// `FLOAT_FIELDS` and `INT_FIELDS`), MSD rows, curve slot, used drop slots and snapshot rows
/// (empty where the file records no curve or snapshots).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RowData {
    /// The [`FLOAT_FIELDS`] values, in their order.
    pub floats: Vec<f64>,
    /// The [`INT_FIELDS`] values, in their order.
    pub ints: Vec<u64>,
    /// The /msd row: MSD(t, t−1), t = 1..T (d^2).
    pub msd: Vec<f64>,
    /// The /msd2 row: MSD(t, t−2), t = 1..T (d^2).
    pub msd2: Vec<f64>,
    /// The row's slot of the /curves datasets.
    pub curve: crate::simulate::Curve,
    /// /drops/step of the used slots: each drop's step index within the last cycle's path.
    pub drop_step: Vec<u32>,
    /// /drops/strain of the used slots: the strain of each drop's step, γ or γ̃.
    pub drop_strain: Vec<f64>,
    /// /drops/size of the used slots: each drop's size |Δσ| (|Δσ̃| for AQRD; E/d^2).
    pub drop_size: Vec<f64>,
    /// [N × 2] row-major.
    pub initial: Vec<f64>,
    /// [(T + 1) × N × 2] row-major.
    pub positions: Vec<f64>,
    /// The particles' radii, one per particle (d).
    pub radius: Vec<f64>,
}

impl RowData {
    /// The stored form of a result for row `row` of `layout`: an error naming what does not
    /// fit the row's slots.
    pub fn of_result(r: &TaskResult, layout: &Layout, row: usize) -> Result<RowData, String> {
        let (n, t) = (layout.n, layout.cycles);
        let curve = if layout.record_curve {
            let len = layout.curve_length[row] as usize;
            if r.curve.strain.len() != len {
                return Err(format!(
                    "task {}: curve has {} points, layout expects {len}",
                    r.task.id,
                    r.curve.strain.len()
                ));
            }
            r.curve.clone()
        } else {
            crate::simulate::Curve::default()
        };
        let nd = r.drops.len().min(layout.drop_capacity[row] as usize);
        let (initial, positions, radius) = if layout.record_snapshots {
            let initial: Vec<f64> = r
                .initial_positions
                .iter()
                .flat_map(|p| [p[0], p[1]])
                .collect();
            let positions: Vec<f64> = r
                .snapshots
                .iter()
                .flat_map(|s| s.iter().flat_map(|p| [p[0], p[1]]))
                .collect();
            if initial.len() != 2 * n || positions.len() != (t + 1) * n * 2 || r.radius.len() != n {
                return Err(format!(
                    "task {}: snapshots of {} / {} values and {} radii do not fit N = {n}, T = {t}",
                    r.task.id,
                    initial.len(),
                    positions.len(),
                    r.radius.len()
                ));
            }
            (initial, positions, r.radius.clone())
        } else {
            (Vec::new(), Vec::new(), Vec::new())
        };
        if r.msd.len() != t || r.msd2.len() != t {
            return Err(format!(
                "task {}: {} MSD values, the file has T = {t}",
                r.task.id,
                r.msd.len()
            ));
        }
        Ok(RowData {
            floats: FLOAT_FIELDS.iter().map(|f| (f.get)(r)).collect(),
            ints: INT_FIELDS.iter().map(|f| (f.get)(r)).collect(),
            msd: r.msd.clone(),
            msd2: r.msd2.clone(),
            curve,
            drop_step: r.drops[..nd].iter().map(|d| d.step as u32).collect(),
            drop_strain: r.drops[..nd].iter().map(|d| d.strain).collect(),
            drop_size: r.drops[..nd].iter().map(|d| d.size).collect(),
            initial,
            positions,
            radius,
        })
    }

    /// The digests of the data parts (every part of [`checksum_parts`] after `tasks`), bound to
    /// the task of `task`.
    pub fn digests(&self, task: &TaskRow) -> Vec<u64> {
        let id = task.identity();
        let mut parts = checksum_parts().into_iter().skip(1);
        let mut out = Vec::new();
        let mut push = |bytes: &[u8]| {
            let name = parts.next().expect("one name per part");
            out.push(part_digest(&name, &id, &[bytes]));
        };
        for v in &self.floats {
            push(&v.to_bits().to_le_bytes());
        }
        for v in &self.ints {
            push(&v.to_le_bytes());
        }
        push(&f64_bytes(&self.msd));
        push(&f64_bytes(&self.msd2));
        for c in CURVE_F64 {
            push(&f64_bytes(self.curve.column(c)));
        }
        push(&u32_bytes(&self.curve.iterations));
        push(&u32_bytes(&self.drop_step));
        push(&f64_bytes(&self.drop_strain));
        push(&f64_bytes(&self.drop_size));
        push(&f64_bytes(&self.initial));
        push(&f64_bytes(&self.positions));
        push(&f64_bytes(&self.radius));
        out
    }
}

/// The checksum row of a row with task columns `task` and (for a done row) data `data`: the
/// `tasks` digest, then the data parts' (0 without data).
pub fn row_checksum(task: &TaskRow, data: Option<&RowData>) -> Vec<u64> {
    let mut v = vec![task.digest()];
    match data {
        Some(d) => v.extend(d.digests(task)),
        None => v.extend(std::iter::repeat_n(0, checksum_part_count() - 1)),
    }
    v
}
