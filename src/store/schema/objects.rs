//! The file's self-description: every group and dataset ([`objects`]) and root attribute
//! ([`ROOT_ATTRIBUTES`]) with its content, units and code names — the source of the attributes
//! every file carries, of their check by every reader, and of docs/file-format.md
//! ([`file_format_markdown`]).

use super::*;

/// The names of the `/tasks/protocol` codes, `PROTOCOL_NAMES[code]` (the dataset's `names`).
pub const PROTOCOL_NAMES: &[&str] = &["aqs", "aqrd"];
/// The names of the `/tasks/status` codes, `STATUS_NAMES[code]` (the dataset's `names`).
pub const STATUS_NAMES: &[&str] = &["pending", "running", "done", "failed"];

/// The reduced units a `units` attribute names (docs/physics.md §1), with what each measures.
/// A dimensionless quantity (a strain, a ratio, a count, an index, a code) has no `units`.
pub const UNITS: &[(&str, &str)] = &[
    ("d", "length: the diameter of the small particles (§1)"),
    ("d^2", "squared length (the MSDs)"),
    ("E", "energy: the pair energy scale, the unit of U (§1, §2)"),
    ("E/d", "force"),
    (
        "E/d^2",
        "energy per area (2D): stresses, pressures, moduli, loop areas (§1)",
    ),
    ("s", "seconds of wall-clock time"),
];

/// A group or a dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectKind {
    /// An HDF5 group.
    Group,
    /// An HDF5 dataset.
    Dataset,
}

/// One group or dataset of the file, as the file describes it: its `description`, `units` and
/// `names` attributes are these fields (written by `SweepFile::create`, checked by
/// `validate`), and docs/file-format.md is rendered from them ([`file_format_markdown`]).
#[derive(Debug, Clone, Copy)]
pub struct SchemaObject {
    /// The group it is in ("" for the root and the root's members).
    pub parent: &'static str,
    /// Its name in that group ("" for the root group).
    pub name: &'static str,
    /// Group or dataset.
    pub kind: ObjectKind,
    /// The element type as the documentation names it ("" for a group).
    pub dtype: &'static str,
    /// The shape in the layout's symbols: rows, T, N, K, P ("" for a group).
    pub shape: &'static str,
    /// The `description` attribute.
    pub description: &'static str,
    /// The `units` attribute ([`UNITS`]); None: dimensionless, no attribute.
    pub units: Option<&'static str>,
    /// The `names` attribute of a code dataset: `names[code]` is the code's name.
    pub names: Option<&'static [&'static str]>,
}

impl SchemaObject {
    /// Its HDF5 path without the leading `/` ("" for the root group).
    pub fn path(&self) -> String {
        if self.parent.is_empty() {
            self.name.to_string()
        } else {
            format!("{}/{}", self.parent, self.name)
        }
    }

    /// Its path as shown: "/tasks/status", "/" for the root group.
    pub fn shown(&self) -> String {
        format!("/{}", self.path())
    }
}

const fn group(name: &'static str, description: &'static str) -> SchemaObject {
    SchemaObject {
        parent: "",
        name,
        kind: ObjectKind::Group,
        dtype: "",
        shape: "",
        description,
        units: None,
        names: None,
    }
}

const fn dataset(
    parent: &'static str,
    name: &'static str,
    dtype: &'static str,
    shape: &'static str,
    description: &'static str,
    units: Option<&'static str>,
) -> SchemaObject {
    SchemaObject {
        parent,
        name,
        kind: ObjectKind::Dataset,
        dtype,
        shape,
        description,
        units,
        names: None,
    }
}

/// A u8 code dataset of the task table with its code names.
const fn codes(
    name: &'static str,
    description: &'static str,
    names: &'static [&'static str],
) -> SchemaObject {
    SchemaObject {
        names: Some(names),
        ..dataset("tasks", name, "u8", "[rows]", description, None)
    }
}

/// The root group's `description` (a root attribute, covered by `attribute_checksums`).
pub const ROOT_DESCRIPTION: &str = "A memsweep sweep file: the tasks of a job (or of one shard of it) and their results, one row per task. Every group and dataset has a `description`; a quantity with a unit has `units` (reduced units of docs/physics.md §1: d the small particles' diameter, E the pair energy scale; no `units`: dimensionless); a code dataset has `names` (names[code]). §N is a section of docs/physics.md; the layout is docs/file-format.md.";

/// The root group, the task table and its group.
const TASK_OBJECTS: &[SchemaObject] = &[
    group("", ROOT_DESCRIPTION),
    group(
        "tasks",
        "The task table: one row per task of this file, its parameters, where its data lie in the flat datasets, its status and diagnostics.",
    ),
    dataset(
        "tasks",
        "id",
        "u64",
        "[rows]",
        "the task's id: its index in the job's task list (in a file combined of several jobs' files, its row)",
        None,
    ),
    codes(
        "protocol",
        "the driving protocol: 0 AQS (global shear, §6), 1 AQRD (random displacement field, §7)",
        PROTOCOL_NAMES,
    ),
    dataset(
        "tasks",
        "xi",
        "f64",
        "[rows]",
        "ξ, the correlation length of the AQRD driving field (§7); NaN for AQS",
        Some("d"),
    ),
    dataset(
        "tasks",
        "amplitude",
        "f64",
        "[rows]",
        "the amplitude as the job gives it: γmax (AQS) or ũmax/L (AQRD) (§8)",
        None,
    ),
    dataset(
        "tasks",
        "seed",
        "u64",
        "[rows]",
        "the seed index: with the job seed it fixes the initial packing and the field's noise (§10)",
        None,
    ),
    dataset(
        "tasks",
        "job_seed",
        "u64",
        "[rows]",
        "the job seed (§10)",
        None,
    ),
    dataset(
        "tasks",
        "steps_per_amplitude",
        "u64",
        "[rows]",
        "K = A/Δ, the steps from 0 to the amplitude A (§8)",
        None,
    ),
    dataset(
        "tasks",
        "curve_offset",
        "u64",
        "[rows]",
        "the first point of the row's curve in the /curves datasets",
        None,
    ),
    dataset(
        "tasks",
        "curve_length",
        "u64",
        "[rows]",
        "the points of the row's curve in the /curves datasets: 1 + K + 4KT (0 without `[record] curve`)",
        None,
    ),
    dataset(
        "tasks",
        "drop_offset",
        "u64",
        "[rows]",
        "the first slot of the row's stress drops in the /drops datasets",
        None,
    ),
    dataset(
        "tasks",
        "drop_capacity",
        "u64",
        "[rows]",
        "the slots of the row in the /drops datasets: 4K",
        None,
    ),
    codes(
        "status",
        "the row's status, written after its data: 0 pending, 1 running (started, not finished: run again on resume), 2 done, 3 failed (the error in /tasks/error; run again with --retry-failed)",
        STATUS_NAMES,
    ),
    dataset(
        "tasks",
        "attempts",
        "u32",
        "[rows]",
        "how many times the task was started (a diagnostic, not deterministic)",
        None,
    ),
    dataset(
        "tasks",
        "wall_seconds",
        "f64",
        "[rows]",
        "the wall time of the task's last run (a diagnostic, not deterministic; NaN until it ran)",
        Some("s"),
    ),
    dataset(
        "tasks",
        "error",
        "fixed UTF-8, 400 bytes",
        "[rows]",
        "the error of a failed task, UTF-8, truncated to 400 bytes; empty otherwise",
        None,
    ),
    dataset(
        "tasks",
        "checksum",
        "u64",
        "[rows, P]",
        "one 64-bit digest per part of the row (docs/reliability.md): the task columns, then each dataset the row owns data in; 0 where the row has no data",
        None,
    ),
];

/// The `/summary` group (its datasets are [`FLOAT_FIELDS`] and [`INT_FIELDS`]).
const SUMMARY_GROUP: SchemaObject = group(
    "summary",
    "One dataset per summary quantity, one value per task row (NaN or 0 until the row is done); AQRD rows store the tilde quantities (σ̃, γ̃, Ĩ) under the same names (§9).",
);

/// The per-cycle, flat and snapshot datasets and their groups.
const DATA_OBJECTS: &[SchemaObject] = &[
    dataset(
        "",
        "msd",
        "f64",
        "[rows, T]",
        "MSD(t, t−1) = (1/N) Σᵢ |rᵢ(t) − rᵢ(t−1)|² between consecutive snapshots, minimum image, t = 1..T (§9)",
        Some("d^2"),
    ),
    dataset(
        "",
        "msd2",
        "f64",
        "[rows, T]",
        "MSD(t, t−2), t = 1..T (NaN at t = 1): zero also for a period-2 orbit (§9)",
        Some("d^2"),
    ),
    group(
        "curves",
        "Per-step curves, flat: task row r owns the points [curve_offset[r], curve_offset[r] + curve_length[r]), 1 + K + 4KT of them: its initial state, then the ramp 0 → +A and T cycles +A → −A → +A (§8). Empty without `[record] curve`.",
    ),
    dataset(
        "curves",
        "strain",
        "f64",
        "[Σ (1 + K + 4KT)]",
        "per step: the strain, γ (AQS) or γ̃ (AQRD) (§6, §7)",
        None,
    ),
    dataset(
        "curves",
        "stress",
        "f64",
        "[Σ (1 + K + 4KT)]",
        "per step: the stress, σ (AQS) or σ̃ (AQRD) (§6, §7)",
        Some("E/d^2"),
    ),
    dataset(
        "curves",
        "energy",
        "f64",
        "[Σ (1 + K + 4KT)]",
        "per step: the energy U of the relaxed state (§2)",
        Some("E"),
    ),
    dataset(
        "curves",
        "work",
        "f64",
        "[Σ (1 + K + 4KT)]",
        "per step: the work W done by the drive, U of the affinely driven state minus U of the previous step (0 at the initial state); U(k) − U(k−1) ≤ W(k) holds at every step (§12)",
        Some("E"),
    ),
    dataset(
        "curves",
        "iterations",
        "u32",
        "[Σ (1 + K + 4KT)]",
        "per step: the force evaluations of its relaxation (§5, §12)",
        None,
    ),
    group(
        "drops",
        "The stress drops of each task's last cycle (§9), flat: task row r owns drop_capacity[r] = 4K slots from drop_offset[r], of which the first summary/stress_drops_last_cycle[r] are used.",
    ),
    dataset(
        "drops",
        "step",
        "u32",
        "[Σ 4K]",
        "the drop's step index within the last cycle's path (§9)",
        None,
    ),
    dataset(
        "drops",
        "strain",
        "f64",
        "[Σ 4K]",
        "the strain of the drop's step, γ or γ̃ (§9)",
        None,
    ),
    dataset(
        "drops",
        "size",
        "f64",
        "[Σ 4K]",
        "the drop's size |Δσ| (|Δσ̃| for AQRD) (§9)",
        Some("E/d^2"),
    ),
    group(
        "snapshots",
        "Particle configurations of each task row (no rows without `[record] snapshots`).",
    ),
    dataset(
        "snapshots",
        "initial",
        "f64",
        "[rows, N, 2]",
        "the initial (inherent) state (§4): real positions x, y, wrapped into the box",
        Some("d"),
    ),
    dataset(
        "snapshots",
        "positions",
        "f64",
        "[rows, T+1, N, 2]",
        "the positions at +A after the ramp (0) and after each cycle (1..T) (§8); AQS snapshots are at strain +γmax, in the Lees-Edwards frame (§3)",
        Some("d"),
    ),
    dataset(
        "snapshots",
        "radius",
        "f64",
        "[rows, N]",
        "the particles' radii (§1)",
        Some("d"),
    ),
];

/// Every group and dataset of the file, the root group first, in the order of the
/// documentation: the single list that the attributes, their check and docs/file-format.md
/// come from.
pub fn objects() -> Vec<SchemaObject> {
    let mut v = TASK_OBJECTS.to_vec();
    v.push(SUMMARY_GROUP);
    v.extend(
        FLOAT_FIELDS
            .iter()
            .map(|f| dataset("summary", f.name, "f64", "[rows]", f.doc, f.units)),
    );
    v.extend(
        INT_FIELDS
            .iter()
            .map(|f| dataset("summary", f.name, "u64", "[rows]", f.doc, None)),
    );
    v.extend_from_slice(DATA_OBJECTS);
    v
}

/// The type of a root attribute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttrType {
    /// A scalar variable-length UTF-8 string.
    Str,
    /// A scalar u64.
    U64,
}

/// A root attribute: its name, type, content and since when files have it.
#[derive(Debug, Clone, Copy)]
pub struct RootAttribute {
    /// The attribute's name.
    pub name: &'static str,
    /// Its type.
    pub ty: AttrType,
    /// The first format version read ([`OLDEST_READ_VERSION`] or later) whose files have it.
    pub since: u32,
    /// What it holds, as docs/file-format.md says.
    pub description: &'static str,
}

const fn root_attr(
    name: &'static str,
    ty: AttrType,
    since: u32,
    description: &'static str,
) -> RootAttribute {
    RootAttribute {
        name,
        ty,
        since,
        description,
    }
}

/// Every root attribute, `attribute_checksums` last (it holds the digests of the others).
pub const ROOT_ATTRIBUTES: &[RootAttribute] = &[
    root_attr(
        "format",
        AttrType::Str,
        4,
        "the format's name, `memsweep-sweep`",
    ),
    root_attr(
        "format_version",
        AttrType::U64,
        4,
        "the format's version",
    ),
    root_attr(
        "schema",
        AttrType::Str,
        5,
        "the format, its version and the page that documents it, e.g. `memsweep-sweep 5, docs/file-format.md`",
    ),
    root_attr(
        "description",
        AttrType::Str,
        5,
        "what the file is and how it describes itself: the root group's description",
    ),
    root_attr(
        "kind",
        AttrType::Str,
        4,
        "what wrote the file: `run`, `sweep`, `shard` or `merged`",
    ),
    root_attr(
        "memsweep_version",
        AttrType::Str,
        4,
        "the version of the memsweep that created the file",
    ),
    root_attr(
        "git_commit",
        AttrType::Str,
        4,
        "the commit that memsweep was built from (`unknown` outside a git checkout; `-dirty` with uncommitted changes)",
    ),
    root_attr(
        "created",
        AttrType::Str,
        4,
        "the creation time, UTC, RFC 3339",
    ),
    root_attr("job_name", AttrType::Str, 4, "the job's name"),
    root_attr(
        "job_text",
        AttrType::Str,
        4,
        "the job's text (for a run file: the task and the `--initial` state)",
    ),
    root_attr(
        "config_text",
        AttrType::Str,
        4,
        "the effective config, every key",
    ),
    root_attr(
        "job_hash",
        AttrType::Str,
        4,
        "SHA-256 (hex) of the canonical job",
    ),
    root_attr(
        "config_hash",
        AttrType::Str,
        4,
        "SHA-256 (hex) of the canonical config",
    ),
    root_attr(
        "shard",
        AttrType::Str,
        4,
        "`i/K` for shard i of K, empty otherwise",
    ),
    root_attr(
        "warnings",
        AttrType::Str,
        4,
        "warnings about physically doubtful parameters (ξ ≥ L/2, α outside [2, 3]), one per line; empty if none",
    ),
    root_attr(
        "job_tasks",
        AttrType::U64,
        4,
        "the number of tasks of the whole job (this file may hold a shard of them)",
    ),
    root_attr(
        "cycles",
        AttrType::U64,
        4,
        "T, the cycles of every task (§8)",
    ),
    root_attr("n", AttrType::U64, 4, "N, the particles of a packing (§1)"),
    root_attr(
        "record_curve",
        AttrType::U64,
        4,
        "1 if the per-step curves are stored, else 0",
    ),
    root_attr(
        "record_snapshots",
        AttrType::U64,
        4,
        "1 if the snapshots are stored, else 0",
    ),
    root_attr(
        "attribute_checksums",
        AttrType::Str,
        4,
        "one line `name digest` (16 hex digits) per other root attribute: the digest of its value",
    ),
];

/// The root attributes a file of format version `version` has, `attribute_checksums` aside.
pub fn checksummed_attributes(version: u64) -> impl Iterator<Item = &'static RootAttribute> {
    ROOT_ATTRIBUTES
        .iter()
        .filter(move |a| a.name != "attribute_checksums" && a.since as u64 <= version)
}

/// A markdown table cell: `|` escaped.
fn cell(text: &str) -> String {
    text.replace('|', "\\|")
}

/// The generated part of docs/file-format.md (between its `generated` markers): the version,
/// the units, the root attributes, every group and dataset and the summary datasets, from the
/// tables of this module, so that the page cannot drift from the file; `tests/docs.rs` checks
/// the page against it (and rewrites it with `MEMSWEEP_WRITE_DOCS=1`).
pub fn file_format_markdown() -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let read = if OLDEST_READ_VERSION + 1 == FORMAT_VERSION {
        format!("versions {OLDEST_READ_VERSION} and {FORMAT_VERSION}")
    } else {
        format!("versions {OLDEST_READ_VERSION} to {FORMAT_VERSION}")
    };
    let _ = writeln!(
        s,
        "This page describes format `{FORMAT}` version {FORMAT_VERSION}: the root attribute \
         `schema` of such a file is `{}`. memsweep reads {read}; version 4 lacks the \
         descriptive attributes (`schema`, `description`, `units`, `names`). An older file \
         (before version 4: no checksums) or a newer one is refused with the reason.\n",
        schema_attribute()
    );
    let _ = writeln!(
        s,
        "Shapes: rows = the tasks of the file, T = `cycles`, N = `n`, K = a task's \
         `steps_per_amplitude`, P = {} (the parts of a row's checksum).\n",
        checksum_part_count()
    );
    s += "### Units\n\n";
    s += "A quantity with a unit carries it in its `units` attribute, in the reduced units of \
          [physics.md](physics.md) §1; a dimensionless one (a strain, a ratio, a count, an \
          index, a code) has no `units`.\n\n";
    s += "| `units` | unit |\n|---|---|\n";
    for (u, what) in UNITS {
        let _ = writeln!(s, "| `{u}` | {} |", cell(what));
    }
    s += "\n### Root attributes\n\n";
    s += "| attribute | type | content |\n|---|---|---|\n";
    for a in ROOT_ATTRIBUTES {
        let ty = match a.ty {
            AttrType::Str => "string",
            AttrType::U64 => "u64",
        };
        let since = if a.since > OLDEST_READ_VERSION {
            format!(" (since version {})", a.since)
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "| `{}` | {ty} | {}{since} |",
            a.name,
            cell(a.description)
        );
    }
    let _ = writeln!(
        s,
        "\nThe root group's `description` is:\n\n> {}\n",
        ROOT_DESCRIPTION
    );
    s += "### Groups and datasets\n\n";
    s += "Each has the attribute `description` (the content below) and, where the units column \
          names one, `units`; a code dataset has `names`, a string array with `names[code]` the \
          name of the code.\n\n";
    s += "| path | type | shape | units | content |\n|---|---|---|---|---|\n";
    let all = objects();
    for o in all
        .iter()
        .filter(|o| o.parent != "summary" && !o.name.is_empty())
    {
        let ty = match o.kind {
            ObjectKind::Group => "group",
            ObjectKind::Dataset => o.dtype,
        };
        let mut content = cell(o.description);
        if let Some(names) = o.names {
            let list: Vec<String> = names
                .iter()
                .enumerate()
                .map(|(i, n)| format!("{i} `{n}`"))
                .collect();
            let _ = write!(content, "; `names`: {}", list.join(", "));
        }
        if o.name == "summary" {
            content += " See the summary datasets below.";
        }
        let _ = writeln!(
            s,
            "| `{}` | {ty} | {} | {} | {content} |",
            o.shown(),
            o.shape,
            o.units.map_or(String::new(), |u| format!("`{u}`")),
        );
    }
    s += "\n### Summary datasets\n\n";
    s += "`/summary/<name>`, [rows]: f64 for the quantities, u64 for the counts.\n\n";
    s += "| name | type | units | meaning (docs/physics.md) |\n|---|---|---|---|\n";
    for o in all.iter().filter(|o| o.parent == "summary") {
        let _ = writeln!(
            s,
            "| `{}` | {} | {} | {} |",
            o.name,
            o.dtype,
            o.units.map_or(String::new(), |u| format!("`{u}`")),
            cell(o.description)
        );
    }
    s
}
