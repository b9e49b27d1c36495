//! The file layout (format "memsweep-sweep", version 5: version 4 had no `description`,
//! `units` and `names` attributes and no root `schema`; version 3 no `/tasks/checksum` and no
//! `attribute_checksums`; version 2 no `summary/events`, `summary/steps_substepped` and
//! `summary/factorizations`; version 1 no `/curves/work`, `summary/steps_redone` and
//! `summary/steps_continued`), how the file describes itself, and the checksums that make a
//! damaged row or attribute visible.
//!
//! ```text
//! /                      root attributes: ROOT_ATTRIBUTES (provenance, format, sizes, flags,
//!                        schema, description; attribute_checksums)
//! /tasks/<field>         one row per task of this file
//! /tasks/checksum        [rows, P]     one digest per part of the row (checksum_parts)
//! /summary/<field>       one row per task: FLOAT_FIELDS (f64), INT_FIELDS (u64)
//! /msd, /msd2            [rows, T]     MSD(t, t−1) and MSD(t, t−2), t = 1..T (§9)
//! /curves/{strain,stress,energy,work,iterations}
//!                        flat; task r owns [curve_offset[r], curve_offset[r] + curve_length[r])
//!                        = 1 + K + 4KT points (row 0 is the initial state)
//! /drops/{step,strain,size}
//!                        flat; task r owns drop_capacity[r] = 4K slots from drop_offset[r], of
//!                        which summary/stress_drops_last_cycle are used
//! /snapshots/{initial,positions,radius}
//!                        [rows, N, 2], [rows, T+1, N, 2], [rows, N]
//! ```
//!
//! **Self-description.** [`objects`] lists every group and dataset with its shape, content,
//! units and code names: the single source of the attributes every file carries (`description`
//! on every group and dataset, `units` where the quantity has a unit — reduced units of
//! docs/physics.md §1, [`UNITS`]; none where it is dimensionless — and `names` on the code
//! datasets, `names[code]`), of their check by every reader (`validate`) and of
//! docs/file-format.md ([`file_format_markdown`]). [`ROOT_ATTRIBUTES`] does the same for the
//! root attributes; the root's `description` and `schema` are root attributes, covered by
//! `attribute_checksums` like the others. Status codes: [`STATUS_NAMES`]; protocol codes:
//! [`PROTOCOL_NAMES`].
//!
//! **Row checksums.** `/tasks/checksum[r]` holds one 64-bit digest per part of row r, in the
//! order of [`checksum_parts`]: `tasks` (every `/tasks` column of the row: the task, its slots,
//! status, attempts, wall time and error), then every dataset the row owns data in — each
//! `/summary` column, `msd`, `msd2`, each curve column (its slot), each drop column (the used
//! slots), each snapshot dataset (its row). A digest is the first 8 bytes (little-endian) of
//! SHA-256 over a domain tag, the part's name, the task's parameters (protocol, ξ, amplitude,
//! seed, job seed, K, as stored) and the part's values as little-endian bytes ([`part_digest`];
//! `tasks` hashes its columns instead of the parameters). A done row carries every digest, a
//! failed row the `tasks` digest (its data parts are 0), a pending row none (all 0); a running
//! row's digests are not used. The digests are written after the row's data and before its
//! status, so a row is never done without them.
//!
//! **Attribute checksums.** `attribute_checksums` lists, one line `name digest` (16 hex digits)
//! each, the digest of every other root attribute's value ([`attribute_digest`]).
//!
//! We chose our own digests over HDF5's Fletcher32 filter: that filter needs chunked datasets,
//! parallel HDF5 writes filtered datasets only collectively while each rank writes its own
//! tasks independently, a chunk would mix rows written by different ranks, and it would not
//! cover the task table, a row's identity or the attributes. The file's HDF5 metadata (object
//! headers, superblock) is written in the HDF5 1.10 format, whose own checksums cover it.

use crate::simulate::TaskResult;
use crate::task::{Protocol, Task};
use sha2::{Digest, Sha256};

mod checksum;
mod objects;
pub use checksum::*;
pub use objects::*;

/// The root attribute `format`: the format's name.
pub const FORMAT: &str = "memsweep-sweep";
/// The format version this memsweep writes and the newest it reads (module doc: what each
/// version added).
pub const FORMAT_VERSION: u32 = 5;
/// The f64 per-step curves (`/curves/<name>`, [`crate::simulate::Curve`]); `iterations` is u32.
pub const CURVE_F64: &[&str] = &["strain", "stress", "energy", "work"];
/// The [rows, T] per-cycle datasets: MSD(t, t−1) and MSD(t, t−2).
pub const PER_CYCLE: &[&str] = &["msd", "msd2"];
/// Bytes of the fixed-length UTF-8 error message per task (longer messages are truncated).
pub const ERROR_BYTES: usize = 400;

/// Per-task status, written after the task's data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Status {
    /// Not started.
    Pending = 0,
    /// Started, not finished: run again on resume.
    Running = 1,
    /// Finished: its data and digests are written.
    Done = 2,
    /// Failed: the error is in /tasks/error; run again with --retry-failed.
    Failed = 3,
}

impl Status {
    /// The status of a stored code; an unknown code reads as pending.
    pub fn from_code(c: u8) -> Status {
        match c {
            1 => Status::Running,
            2 => Status::Done,
            3 => Status::Failed,
            _ => Status::Pending,
        }
    }
    /// Its name, `STATUS_NAMES[code]`.
    pub fn name(self) -> &'static str {
        match self {
            Status::Pending => "pending",
            Status::Running => "running",
            Status::Done => "done",
            Status::Failed => "failed",
        }
    }
}

/// A float summary field: name (= the `--json` key), definition with its docs/physics.md
/// section (the dataset's `description`) and units (its `units`; None: dimensionless).
pub struct FloatField {
    /// The dataset's name under /summary, and the `--json` key.
    pub name: &'static str,
    /// The definition with its docs/physics.md section: the dataset's `description`.
    pub doc: &'static str,
    /// Reduced units ([`UNITS`]), None for a dimensionless quantity.
    pub units: Option<&'static str>,
    /// The value of a task's result.
    pub get: fn(&TaskResult) -> f64,
}

/// An integer summary field: a count (no units); name and definition as for [`FloatField`].
pub struct IntField {
    /// The dataset's name under /summary, and the `--json` key.
    pub name: &'static str,
    /// The definition with its docs/physics.md section: the dataset's `description`.
    pub doc: &'static str,
    /// The value of a task's result.
    pub get: fn(&TaskResult) -> u64,
}

/// Float summaries. AQRD tasks store the tilde quantities (σ̃, γ̃, Ĩ) under the same names.
pub const FLOAT_FIELDS: &[FloatField] = &[
    FloatField {
        name: "box_l",
        doc: "box side L (§1)",
        units: Some("d"),
        get: |r| r.box_l,
    },
    FloatField {
        name: "strain_amplitude",
        doc: "γmax (AQS) or γ̃max = (ũmax/L)/√(N/3) (AQRD) (§7, §8)",
        units: None,
        get: |r| r.strain_amplitude,
    },
    FloatField {
        name: "sigma_max",
        doc: "σmax = ½[σ(+A) − σ(−A)] of the last cycle, σ(+A) at its end (§9)",
        units: Some("E/d^2"),
        get: |r| r.last_cycle.sigma_max,
    },
    FloatField {
        name: "sigma_center",
        doc: "loop centre σ_c = ½[σ(+A) + σ(−A)] of the last cycle (§9)",
        units: Some("E/d^2"),
        get: |r| r.last_cycle.sigma_center,
    },
    FloatField {
        name: "gamma_down",
        doc: "γ_d: first crossing of σ_c on the last cycle's branch +A → −A (linear interpolation; NaN if the branch never crosses, e.g. a loop still far from closed) (§9)",
        units: None,
        get: |r| r.last_cycle.gamma_down,
    },
    FloatField {
        name: "gamma_up",
        doc: "γ_u: first crossing of σ_c on the last cycle's branch −A → +A (linear interpolation; NaN if the branch never crosses) (§9)",
        units: None,
        get: |r| r.last_cycle.gamma_up,
    },
    FloatField {
        name: "gamma_0",
        doc: "γ₀ = ½(γ_d − γ_u) (§9)",
        units: None,
        get: |r| r.last_cycle.gamma_0,
    },
    FloatField {
        name: "loop_area",
        doc: "I = ∮σ dγ over the last cycle (trapezoid rule; > 0 dissipative) (§9)",
        units: Some("E/d^2"),
        get: |r| r.last_cycle.loop_area,
    },
    FloatField {
        name: "energy0_per_particle",
        doc: "U/N of the initial state (§2, §4)",
        units: Some("E"),
        get: |r| r.initial.energy_per_particle,
    },
    FloatField {
        name: "pressure0",
        doc: "pressure p of the initial state (§6)",
        units: Some("E/d^2"),
        get: |r| r.initial.pressure,
    },
    FloatField {
        name: "shear_stress0",
        doc: "residual shear stress σ of the initial state (§6)",
        units: Some("E/d^2"),
        get: |r| r.initial.shear_stress,
    },
    FloatField {
        name: "mu0",
        doc: "μ₀ of the task's protocol at the initial state: μ_AQS or μ_AQRD (§9)",
        units: Some("E/d^2"),
        get: |r| r.mu0(),
    },
    FloatField {
        name: "mu0_aqs",
        doc: "μ₀_AQS of the initial state (§9)",
        units: Some("E/d^2"),
        get: |r| r.response0.mu_aqs,
    },
    FloatField {
        name: "mu0_born",
        doc: "affine (Born) shear modulus of the initial state (§9)",
        units: Some("E/d^2"),
        get: |r| r.response0.mu_born,
    },
    FloatField {
        name: "kappa0",
        doc: "κ₀ = μ₀_AQRD/μ₀_AQS (AQRD; NaN for AQS) (§9)",
        units: None,
        get: |r| r.response0.kappa,
    },
    FloatField {
        name: "pattern_variance0",
        doc: "𝔉₀ of the task's driving pattern (AQS: the centred affine one) (§9)",
        units: None,
        get: |r| r.pattern_variance0(),
    },
    FloatField {
        name: "pattern_variance0_aqs",
        doc: "𝔉₀^AQS of the centred affine pattern (§9)",
        units: None,
        get: |r| r.response0.pattern_variance_aqs,
    },
    FloatField {
        name: "energy_end_per_particle",
        doc: "U/N at the last snapshot (§9)",
        units: Some("E"),
        get: |r| r.end.energy_per_particle,
    },
    FloatField {
        name: "pressure_end",
        doc: "pressure at the last snapshot (§6)",
        units: Some("E/d^2"),
        get: |r| r.end.pressure,
    },
    FloatField {
        name: "mu_end",
        doc: "μ of the task's protocol at the last snapshot (§9)",
        units: Some("E/d^2"),
        get: |r| r.mu_end(),
    },
    FloatField {
        name: "mu_end_aqs",
        doc: "μ_AQS at the last snapshot (§9)",
        units: Some("E/d^2"),
        get: |r| r.response_end.mu_aqs,
    },
    FloatField {
        name: "kappa_end",
        doc: "κ at the last snapshot (AQRD; NaN for AQS) (§9)",
        units: None,
        get: |r| r.response_end.kappa,
    },
    FloatField {
        name: "pattern_variance_end",
        doc: "𝔉 of the driving pattern at the last snapshot (§9)",
        units: None,
        get: |r| r.pattern_variance_end(),
    },
    FloatField {
        name: "pattern_variance_end_aqs",
        doc: "𝔉^AQS at the last snapshot (§9)",
        units: None,
        get: |r| r.response_end.pattern_variance_aqs,
    },
    FloatField {
        name: "lock_cycle",
        doc: "the first cycle t from which the snapshots repeat with the final period to the end, MSD(t', t' − p) < 1e-16 for all t' ≥ t; NaN if not in a limit cycle at the end (§9)",
        units: None,
        get: |r| r.lock.cycle,
    },
    FloatField {
        name: "max_residual_force",
        doc: "largest residual max|Fᵢ| over all steps (projected for AQRD) (§5)",
        units: Some("E/d"),
        get: |r| r.max_residual_force,
    },
];

/// Integer summaries.
pub const INT_FIELDS: &[IntField] = &[
    IntField {
        name: "contacts0",
        doc: "contacts of the initial state (§2)",
        get: |r| r.initial.contacts as u64,
    },
    IntField {
        name: "rattlers0",
        doc: "rattlers of the initial state (§2)",
        get: |r| r.initial.rattlers as u64,
    },
    IntField {
        name: "contacts_end",
        doc: "contacts at the last snapshot (§2)",
        get: |r| r.end.contacts as u64,
    },
    IntField {
        name: "rattlers_end",
        doc: "rattlers at the last snapshot (§2)",
        get: |r| r.end.rattlers as u64,
    },
    IntField {
        name: "stress_drops_last_cycle",
        doc: "number of stress drops in the last cycle: steps where the stress moves against the drive by more than `[record] drop_threshold` (§9)",
        get: |r| r.drops.len() as u64,
    },
    IntField {
        name: "fire_iterations",
        doc: "force evaluations of all driving steps: FIRE iterations, Newton polish and branch continuation (§5, §12)",
        get: |r| r.fire_iterations,
    },
    IntField {
        name: "hessian_products",
        doc: "Hessian-vector products of the Newton polish over all driving steps (0 without `polish_below`) (§5)",
        get: |r| r.hessian_products,
    },
    IntField {
        name: "lock_period",
        doc: "period of the limit cycle in cycles: 1 (fixed point), 2 (period-2 orbit), 0 (not locked by the end) (§9)",
        get: |r| r.lock.period,
    },
    IntField {
        name: "steps_continued",
        doc: "driving steps accepted from the continued branch (`relaxation = \"branch\"`; 0 under \"fire\") (§12)",
        get: |r| r.steps_continued,
    },
    IntField {
        name: "steps_substepped",
        doc: "of the continued steps, those whose branch was followed in sub-steps of the increment (§12)",
        get: |r| r.steps_substepped,
    },
    IntField {
        name: "events",
        doc: "driving steps where the branch ended (`relaxation = \"branch\"`), relaxed by FIRE from the affinely driven state and the Newton polish (0 under \"fire\") (§12)",
        get: |r| r.events,
    },
    IntField {
        name: "steps_redone",
        doc: "events whose relaxed state violated an invariant (energy gained beyond the work done, or a saddle) and were redone by plain FIRE (§12)",
        get: |r| r.steps_redone,
    },
    IntField {
        name: "factorizations",
        doc: "LDLᵀ factorizations of the Hessian over all driving steps: minimum checks, the corrector's and the polish's (§12)",
        get: |r| r.factorizations,
    },
    IntField {
        name: "quench_iterations",
        doc: "FIRE iterations of the quench to the initial state (§4)",
        get: |r| r.quench_iterations,
    },
];

/// The oldest format version this memsweep reads. A version-4 file is a version-5 file without
/// the descriptive attributes (`description`, `units`, `names` and the root `schema`), and no
/// reader uses those, so version-4 files are read (and resumed: they stay version 4, since only
/// a new file gets the attributes); `merge` and growth write version-5 files from them.
pub const OLDEST_READ_VERSION: u32 = 4;

/// The root attribute `schema`: the format, its version and the page that documents it.
pub fn schema_attribute() -> String {
    format!("{FORMAT} {FORMAT_VERSION}, docs/file-format.md")
}

/// Bytes per curve point: strain, stress, energy, work (f64) and iterations (u32).
pub const CURVE_POINT_BYTES: u64 = 8 * 4 + 4;
/// Bytes per drop slot: step (u32), strain and size (f64).
pub const DROP_SLOT_BYTES: u64 = 4 + 8 + 8;

/// Where each task's rows live.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The task of each row.
    pub tasks: Vec<Task>,
    /// Steps per amplitude K of each task.
    pub k: Vec<usize>,
    /// T, the cycles of every task (§8).
    pub cycles: usize,
    /// N, the particles of a packing (§1).
    pub n: usize,
    /// Whether the per-step curves are stored (root attribute `record_curve`).
    pub record_curve: bool,
    /// Whether the snapshots are stored (root attribute `record_snapshots`).
    pub record_snapshots: bool,
    /// Per row: the first point of its curve in the /curves datasets.
    pub curve_offset: Vec<u64>,
    /// Per row: the points of its curve, 1 + K + 4KT (0 without `record_curve`).
    pub curve_length: Vec<u64>,
    /// Per row: the first of its slots in the /drops datasets.
    pub drop_offset: Vec<u64>,
    /// Per row: its slots in the /drops datasets, 4K.
    pub drop_capacity: Vec<u64>,
}

impl Layout {
    /// The layout of `tasks` with K of each in `k` (one per task): curve and drop slots back to
    /// back in row order.
    pub fn new(
        tasks: Vec<Task>,
        k: Vec<usize>,
        cycles: usize,
        n: usize,
        record_curve: bool,
        record_snapshots: bool,
    ) -> Layout {
        assert_eq!(tasks.len(), k.len());
        let mut curve_offset = Vec::with_capacity(k.len());
        let mut curve_length = Vec::with_capacity(k.len());
        let mut drop_offset = Vec::with_capacity(k.len());
        let mut drop_capacity = Vec::with_capacity(k.len());
        let (mut co, mut dof) = (0u64, 0u64);
        for &kk in &k {
            let len = if record_curve {
                1 + crate::drive::cycle::task_steps(kk, cycles) as u64
            } else {
                0
            };
            curve_offset.push(co);
            curve_length.push(len);
            co += len;
            let cap = 4 * kk as u64;
            drop_offset.push(dof);
            drop_capacity.push(cap);
            dof += cap;
        }
        Layout {
            tasks,
            k,
            cycles,
            n,
            record_curve,
            record_snapshots,
            curve_offset,
            curve_length,
            drop_offset,
            drop_capacity,
        }
    }

    /// The number of task rows.
    pub fn rows(&self) -> usize {
        self.tasks.len()
    }

    /// Quasistatic steps of row r's task (`drive::cycle::task_steps`).
    pub fn steps(&self, r: usize) -> u128 {
        crate::drive::cycle::task_steps(self.k[r], self.cycles)
    }

    /// Points of the /curves datasets: the sum of the curve lengths.
    pub fn curve_total(&self) -> u64 {
        self.curve_offset
            .last()
            .map_or(0, |o| o + self.curve_length.last().unwrap())
    }

    /// Slots of the /drops datasets: the sum of the drop capacities.
    pub fn drops_total(&self) -> u64 {
        self.drop_offset
            .last()
            .map_or(0, |o| o + self.drop_capacity.last().unwrap())
    }

    /// Bytes the file will occupy (datasets only), for the up-front disk check.
    pub fn bytes(&self) -> u64 {
        let rows = self.rows() as u64;
        let n = self.n as u64;
        let t = self.cycles as u64;
        let mut b = rows * (8 * 16 + ERROR_BYTES as u64 + 8 * checksum_part_count() as u64)
            + rows * 8 * (FLOAT_FIELDS.len() + INT_FIELDS.len()) as u64;
        b += rows * t * 8 * PER_CYCLE.len() as u64;
        b += self.curve_total() * CURVE_POINT_BYTES + self.drops_total() * DROP_SLOT_BYTES;
        if self.record_snapshots {
            b += rows * n * 8 * (2 + 2 * (t + 1) + 1);
        }
        b
    }

    /// Bytes of row r's results (summaries, MSDs, its curve and drop slots, its snapshots):
    /// what writing its result needs on disk.
    pub fn row_bytes(&self, r: usize) -> u64 {
        let (n, t) = (self.n as u64, self.cycles as u64);
        let mut b = 8 * (FLOAT_FIELDS.len() + INT_FIELDS.len()) as u64
            + 8 * t * PER_CYCLE.len() as u64
            + self.curve_length[r] * CURVE_POINT_BYTES
            + self.drop_capacity[r] * DROP_SLOT_BYTES
            + 8 * checksum_part_count() as u64;
        if self.record_snapshots {
            b += n * 8 * (2 + 2 * (t + 1) + 1);
        }
        b
    }

    /// The `/tasks` columns of row r as this layout writes them, with the given status,
    /// attempts, wall time and error.
    pub fn task_row(
        &self,
        r: usize,
        status: Status,
        attempts: u32,
        wall_seconds: f64,
        error: &[u8],
    ) -> TaskRow {
        let t = &self.tasks[r];
        TaskRow {
            id: t.id,
            protocol: protocol_code(t.protocol),
            xi: t.xi.unwrap_or(f64::NAN),
            amplitude: t.amplitude,
            seed: t.seed,
            job_seed: t.job_seed,
            k: self.k[r] as u64,
            curve_offset: self.curve_offset[r],
            curve_length: self.curve_length[r],
            drop_offset: self.drop_offset[r],
            drop_capacity: self.drop_capacity[r],
            status: status as u8,
            attempts,
            wall_seconds,
            error: error.to_vec(),
        }
    }
}

/// Provenance written as root attributes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Provenance {
    /// "run", "sweep", "shard" or "merged".
    pub kind: String,
    /// The job's name.
    pub job_name: String,
    /// The job's text (for a run file: the task and the `--initial` state).
    pub job_text: String,
    /// The effective config, every key.
    pub config_text: String,
    /// SHA-256 (hex) of the canonical job.
    pub job_hash: String,
    /// SHA-256 (hex) of the canonical config.
    pub config_hash: String,
    /// The version of the memsweep that created the file.
    pub memsweep_version: String,
    /// The commit memsweep was built from (`unknown` outside a git checkout; `-dirty` with
    /// uncommitted changes).
    pub git_commit: String,
    /// The creation time, UTC, RFC 3339.
    pub created: String,
    /// "i/K" for a shard file, "" otherwise.
    pub shard: String,
    /// Warnings about physically doubtful parameters (ξ ≥ L/2, α outside [2, 3]; see
    /// `Config::physics_warnings`), one per line; empty if none.
    pub warnings: String,
    /// Number of tasks of the whole job (this file may hold a shard of them).
    pub job_tasks: u64,
}

/// Hex SHA-256 of a text.
pub fn sha256_hex(text: &str) -> String {
    let digest = Sha256::digest(text.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// The `/tasks/protocol` code of a protocol: 0 AQS, 1 AQRD ([`PROTOCOL_NAMES`]).
pub fn protocol_code(p: Protocol) -> u8 {
    match p {
        Protocol::Aqs => 0,
        Protocol::Aqrd => 1,
    }
}

/// The protocol of a `/tasks/protocol` code; None for an unknown code.
pub fn protocol_from_code(c: u8) -> Option<Protocol> {
    match c {
        0 => Some(Protocol::Aqs),
        1 => Some(Protocol::Aqrd),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task() -> TaskRow {
        TaskRow {
            id: 3,
            protocol: 1,
            xi: 2.0,
            amplitude: 0.01,
            seed: 4,
            job_seed: 5,
            k: 2,
            curve_offset: 0,
            curve_length: 19,
            drop_offset: 0,
            drop_capacity: 8,
            status: Status::Done as u8,
            attempts: 1,
            wall_seconds: 0.5,
            error: Vec::new(),
        }
    }

    fn data() -> RowData {
        let curve = crate::simulate::Curve {
            strain: vec![0.1; 19],
            stress: vec![0.2; 19],
            energy: vec![0.3; 19],
            work: vec![0.4; 19],
            iterations: vec![7; 19],
        };
        RowData {
            floats: (0..FLOAT_FIELDS.len()).map(|i| i as f64).collect(),
            ints: (0..INT_FIELDS.len() as u64).collect(),
            msd: vec![1e-20, 2e-20],
            msd2: vec![f64::NAN, 3e-20],
            curve,
            drop_step: vec![3],
            drop_strain: vec![0.05],
            drop_size: vec![1e-4],
            initial: vec![0.5; 8],
            positions: vec![0.25; 24],
            radius: vec![0.5; 4],
        }
    }

    /// The code names are the codes' own: `names[code]` is what `Status` and `Protocol` call
    /// the code, and the code past the last has no protocol.
    #[test]
    fn code_names_are_the_codes_names() {
        for (i, n) in STATUS_NAMES.iter().enumerate() {
            assert_eq!(Status::from_code(i as u8).name(), *n);
            assert_eq!(Status::from_code(i as u8) as usize, i);
        }
        for (i, n) in PROTOCOL_NAMES.iter().enumerate() {
            let p = protocol_from_code(i as u8).unwrap();
            assert_eq!((p.name(), protocol_code(p) as usize), (*n, i));
        }
        assert!(protocol_from_code(PROTOCOL_NAMES.len() as u8).is_none());
    }

    /// The object list: unique paths, the root first, every dataset in a listed group, units
    /// only from `UNITS`, descriptions non-empty, every summary field and every dataset a
    /// checksum part names listed, names only on u8 code datasets.
    #[test]
    fn the_object_list_covers_the_layout() {
        let all = objects();
        assert_eq!(all[0].shown(), "/");
        let paths: Vec<String> = all.iter().map(|o| o.path()).collect();
        let mut unique = paths.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), paths.len(), "duplicate paths");
        for o in &all {
            assert!(!o.description.trim().is_empty(), "{}", o.shown());
            if o.kind == ObjectKind::Dataset {
                assert!(
                    o.parent.is_empty()
                        || all
                            .iter()
                            .any(|g| g.kind == ObjectKind::Group && g.name == o.parent),
                    "{} is in no listed group",
                    o.shown()
                );
                assert!(!o.dtype.is_empty() && o.shape.starts_with('['));
            }
            if let Some(u) = o.units {
                assert!(
                    UNITS.iter().any(|(n, _)| *n == u),
                    "{}: units {u}",
                    o.shown()
                );
            }
            if o.names.is_some() {
                assert_eq!(o.dtype, "u8", "{}", o.shown());
            }
        }
        for part in checksum_parts().iter().skip(1) {
            assert!(paths.contains(part), "checksum part {part} is not listed");
        }
        for name in FLOAT_FIELDS
            .iter()
            .map(|f| f.name)
            .chain(INT_FIELDS.iter().map(|f| f.name))
        {
            assert!(paths.contains(&format!("summary/{name}")), "{name}");
        }
        let coded: Vec<String> = all
            .iter()
            .filter(|o| o.names.is_some())
            .map(|o| o.path())
            .collect();
        assert_eq!(coded, ["tasks/protocol", "tasks/status"]);
    }

    /// Root attributes: unique names, `attribute_checksums` last and not checksummed, `schema`
    /// and `description` only from version 5 on.
    #[test]
    fn the_root_attributes_by_version() {
        let names: Vec<&str> = ROOT_ATTRIBUTES.iter().map(|a| a.name).collect();
        let mut unique = names.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), names.len());
        assert_eq!(names.last(), Some(&"attribute_checksums"));
        let v4: Vec<&str> = checksummed_attributes(4).map(|a| a.name).collect();
        let v5: Vec<&str> = checksummed_attributes(5).map(|a| a.name).collect();
        assert_eq!(v5.len(), names.len() - 1);
        assert_eq!(v4.len(), v5.len() - 2);
        assert!(!v4.contains(&"schema") && !v4.contains(&"description"));
        assert!(v5.contains(&"schema") && v5.contains(&"description"));
        assert_eq!(
            schema_attribute(),
            format!("memsweep-sweep {FORMAT_VERSION}, docs/file-format.md")
        );
    }

    /// The generated page names every dataset (a summary one by its name), every root
    /// attribute and every unit, and escapes the `|` inside its cells.
    #[test]
    fn the_generated_page_lists_everything() {
        let md = file_format_markdown();
        for o in objects().iter().filter(|o| !o.name.is_empty()) {
            let shown = if o.parent == "summary" {
                format!("| `{}` |", o.name)
            } else {
                format!("| `{}` |", o.shown())
            };
            assert!(md.contains(&shown), "{shown}");
        }
        for a in ROOT_ATTRIBUTES {
            assert!(md.contains(&format!("| `{}` |", a.name)), "{}", a.name);
        }
        for (u, _) in UNITS {
            assert!(md.contains(&format!("| `{u}` |")), "{u}");
        }
        assert!(md.contains("\\|Δσ\\|"), "escaped |");
    }

    /// The column count is the number of parts, and the parts name the datasets in order.
    #[test]
    fn the_parts_are_the_checksum_columns() {
        let parts = checksum_parts();
        assert_eq!(parts.len(), checksum_part_count());
        assert_eq!(parts[0], "tasks");
        assert_eq!(parts[1], "summary/box_l");
        assert_eq!(parts.last().unwrap(), "snapshots/radius");
        assert_eq!(row_checksum(&task(), Some(&data())).len(), parts.len());
    }

    /// Changing one bit of one value changes exactly the digest of its part; changing the task's
    /// parameters changes every digest; the id and slots (which a merge renumbers) change only
    /// the `tasks` digest.
    #[test]
    fn each_part_digest_sees_its_own_values_only() {
        let (t, d) = (task(), data());
        let base = row_checksum(&t, Some(&d));
        let flip = |x: f64| f64::from_bits(x.to_bits() ^ 1);
        let changed = |m: &dyn Fn(&mut RowData)| {
            let mut e = d.clone();
            m(&mut e);
            let s = row_checksum(&t, Some(&e));
            (0..s.len())
                .filter(|&i| s[i] != base[i])
                .collect::<Vec<_>>()
        };
        let parts = checksum_parts();
        let at = |name: &str| parts.iter().position(|p| p == name).unwrap();
        assert_eq!(
            changed(&|e| e.floats[2] = flip(e.floats[2])),
            [at("summary/sigma_max")]
        );
        assert_eq!(changed(&|e| e.ints[0] ^= 1), [at("summary/contacts0")]);
        assert_eq!(changed(&|e| e.msd2[0] = flip(e.msd2[0])), [at("msd2")]);
        assert_eq!(
            changed(&|e| e.curve.stress[18] = flip(e.curve.stress[18])),
            [at("curves/stress")]
        );
        assert_eq!(
            changed(&|e| e.curve.iterations[0] ^= 1),
            [at("curves/iterations")]
        );
        assert_eq!(
            changed(&|e| e.drop_size[0] = flip(e.drop_size[0])),
            [at("drops/size")]
        );
        assert_eq!(
            changed(&|e| e.positions[23] = flip(e.positions[23])),
            [at("snapshots/positions")]
        );
        let mut moved = t.clone();
        moved.id = 9;
        moved.curve_offset = 19;
        let s = row_checksum(&moved, Some(&d));
        assert!(s[0] != base[0] && s[1..] == base[1..]);
        let mut other = t.clone();
        other.amplitude = flip(other.amplitude);
        let s = row_checksum(&other, Some(&d));
        assert!((0..s.len()).all(|i| s[i] != base[i]));
        let mut failed = t.clone();
        failed.status = Status::Failed as u8;
        assert_ne!(failed.digest(), t.digest());
    }
}
