//! `memsweep status OUT.h5 [--json]`: counts by status per protocol and ξ, the failures with
//! their errors, and the damaged rows (those that do not match their checksums: every finished
//! row is verified; the command then exits with code 2). Serial read (no MPI); works while a
//! sweep is writing the file.
//!
//! The numbers are gathered once ([`StatusReport`]) and rendered as text, or with `--json` as one
//! JSON object on stdout (for scripts, e.g. `slurm/sweep.sbatch`), with the same numbers:
//!
//! | key | value |
//! |---|---|
//! | `file` | the file, as given |
//! | `kind`, `job_name`, `shard`, `created`, `memsweep_version`, `git_commit` | the file's provenance (`shard` "i/K" or null) |
//! | `tasks` | `{total, done, failed, running, pending}`: counts over the file's rows |
//! | `finished_fraction` | (done + failed) / total |
//! | `finished_core_hours` | Σ wall time of the done tasks, in hours |
//! | `steps` | `{continued, events, redone, factorizations}`: Σ over the done tasks (docs/physics.md §12) |
//! | `groups` | one object per (protocol, ξ), in the text's order: `protocol` ("aqs", "aqrd"), `xi` (null for AQS), the five counts of `tasks` and the four sums of `steps` of its done tasks |
//! | `failures` | one object per failed task: `id`, `task` (its label, as in the text), `attempt`, `error` |
//! | `damaged` | one object per row that does not match its checksums: `row`, `task`, `datasets`, `what` (the exit code is then 2, after the JSON) |
//! | `writer` | null, or `{holder, running, lock_file}`: the writer named by the lock file (`holder` "pid P on host H, since T"; `running` false for a stale lock) |
//! | `partial_files` | `{path, pid, running}` per leftover temporary file |

use super::CommandError;
use crate::store::verify::Damage;
use crate::store::{Status, StoreError, SweepFile};
use crate::task::Protocol;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Counts per status.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Rows with status `pending`.
    pub pending: usize,
    /// Rows with status `running`.
    pub running: usize,
    /// Rows with status `done`.
    pub done: usize,
    /// Rows with status `failed`.
    pub failed: usize,
    /// How the done tasks' steps were relaxed (Σ over them).
    pub steps: StepTotals,
}

/// Σ over done tasks of `summary/steps_continued`, `events`, `steps_redone` and
/// `factorizations` (docs/physics.md §12).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StepTotals {
    /// Σ `summary/steps_continued`: steps accepted on the continued branch.
    pub continued: u64,
    /// Σ `summary/events`: steps where the branch ended.
    pub events: u64,
    /// Σ `summary/steps_redone`: events redone by plain FIRE.
    pub redone: u64,
    /// Σ `summary/factorizations`: LDLᵀ factorizations.
    pub factorizations: u64,
}

impl StepTotals {
    fn add(&mut self, o: &StepTotals) {
        self.continued += o.continued;
        self.events += o.events;
        self.redone += o.redone;
        self.factorizations += o.factorizations;
    }
}

impl Counts {
    fn add(&mut self, s: Status) {
        match s {
            Status::Pending => self.pending += 1,
            Status::Running => self.running += 1,
            Status::Done => self.done += 1,
            Status::Failed => self.failed += 1,
        }
    }
    /// Rows of any status.
    pub fn total(&self) -> usize {
        self.pending + self.running + self.done + self.failed
    }
}

/// A failed task.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    /// The task's id.
    pub id: u64,
    /// Its label in logs (`Task::label`).
    pub label: String,
    /// The attempt that failed (1 for the first run; the `attempts` column).
    pub attempt: u32,
    /// The error it failed with.
    pub error: String,
}

/// The writer named by the output's lock file.
#[derive(Debug, Clone, PartialEq)]
pub struct Writer {
    /// "pid P on host H, since T".
    pub holder: String,
    /// Whether that process runs (on this host); false: a stale lock.
    pub running: bool,
    /// The lock file (`store::lock::lock_path`).
    pub lock_file: PathBuf,
}

/// The status report of a file: every number `status` shows, and the text.
pub struct StatusReport {
    /// The file, as given.
    pub path: PathBuf,
    /// The file's provenance.
    pub provenance: crate::store::Provenance,
    /// Counts over all rows.
    pub total: Counts,
    /// (protocol, ξ as text) → counts.
    pub groups: BTreeMap<(Protocol, String), Counts>,
    /// The failed tasks, in row order.
    pub failures: Vec<Failure>,
    /// Rows that do not match their checksums.
    pub damaged: Vec<Damage>,
    /// Σ wall seconds of the done tasks / 3600.
    pub finished_core_hours: f64,
    /// The writer named by the lock file, if there is one.
    pub writer: Option<Writer>,
    /// Temporary files left beside the file by its writers.
    pub partial_files: Vec<crate::store::lock::Orphan>,
    /// The report as printed without `--json`.
    pub text: String,
}

/// Arguments of `memsweep status`.
#[derive(Debug, Clone, clap::Args)]
pub struct StatusArgs {
    /// A sweep, shard, merged or run file.
    pub file: std::path::PathBuf,
    /// Print one JSON object instead of the text, with the same numbers.
    ///
    /// Keys: file, kind, job_name, shard (null unless a shard), created, memsweep_version,
    /// git_commit; tasks {total, done, failed, running, pending}; finished_fraction;
    /// finished_core_hours; steps {continued, events, redone, factorizations} (Σ over done
    /// tasks); groups [{protocol, xi (null for AQS), total, done, failed, running, pending,
    /// steps {…}}] per (protocol, ξ); failures [{id, task, attempt, error}]; damaged [{row, task,
    /// datasets, what}]; writer (null or
    /// {holder, running, lock_file}); partial_files [{path, pid, running}].
    #[arg(long)]
    pub json: bool,
}

/// `memsweep status`: prints the report (text, or JSON with `--json`); a file with damaged rows
/// is an error (exit code 2) after the report that lists them.
pub fn cli(args: &StatusArgs) -> Result<(), CommandError> {
    let report = status(&args.file)?;
    if args.json {
        println!("{}", report.json());
    } else {
        print!("{}", report.text);
    }
    match report.damaged.first() {
        None => Ok(()),
        Some(first) => Err(StoreError::Input {
            path: args.file.display().to_string(),
            message: format!(
                "is damaged: {} row(s) do not match their checksums, the first {}; rerun them with `memsweep sweep JOB -o {} --rerun-damaged`",
                report.damaged.len(),
                first.describe(),
                args.file.display()
            ),
        }
        .into()),
    }
}

impl StatusReport {
    /// The report as one JSON object (keys in the module doc).
    pub fn json(&self) -> Value {
        let p = &self.provenance;
        let counts = |c: &Counts| {
            json!({
                "total": c.total(),
                "done": c.done,
                "failed": c.failed,
                "running": c.running,
                "pending": c.pending,
            })
        };
        let steps = |t: &StepTotals| {
            json!({
                "continued": t.continued,
                "events": t.events,
                "redone": t.redone,
                "factorizations": t.factorizations,
            })
        };
        let groups: Vec<Value> = self
            .groups
            .iter()
            .map(|((proto, xi), c)| {
                let mut g = counts(c);
                g["protocol"] = json!(proto.name());
                g["xi"] = json!(group_xi(xi));
                g["steps"] = steps(&c.steps);
                g
            })
            .collect();
        json!({
            "file": self.path.display().to_string(),
            "kind": p.kind,
            "job_name": p.job_name,
            "shard": (!p.shard.is_empty()).then_some(&p.shard),
            "created": p.created,
            "memsweep_version": p.memsweep_version,
            "git_commit": p.git_commit,
            "tasks": counts(&self.total),
            "finished_fraction": self.finished_fraction(),
            "finished_core_hours": self.finished_core_hours,
            "steps": steps(&self.total.steps),
            "groups": groups,
            "failures": self.failures.iter().map(|f| json!({
                "id": f.id,
                "task": f.label,
                "attempt": f.attempt,
                "error": f.error,
            })).collect::<Vec<_>>(),
            "damaged": self.damaged.iter().map(|d| json!({
                "row": d.row,
                "task": d.task,
                "datasets": d.datasets,
                "what": d.what,
            })).collect::<Vec<_>>(),
            "writer": self.writer.as_ref().map(|w| json!({
                "holder": w.holder,
                "running": w.running,
                "lock_file": w.lock_file.display().to_string(),
            })),
            "partial_files": self.partial_files.iter().map(|o| json!({
                "path": o.path.display().to_string(),
                "pid": o.pid,
                "running": o.alive,
            })).collect::<Vec<_>>(),
        })
    }

    /// (done + failed) / total (0 for a file without rows).
    pub fn finished_fraction(&self) -> f64 {
        (self.total.done + self.total.failed) as f64 / self.total.total().max(1) as f64
    }
}

/// The ξ of a group key: None for AQS ("-"), else the number its text was written from (Rust's
/// shortest round-trip form, so exactly the task's ξ).
fn group_xi(text: &str) -> Option<f64> {
    text.parse().ok()
}

/// Reads `path` and builds its status report (counts, failures, writer and the printed text).
pub fn status(path: &Path) -> Result<StatusReport, CommandError> {
    let f = SweepFile::open_unverified(path)?;
    let damaged = f.damaged_rows()?;
    let st = f.statuses()?;
    let attempts = f.attempts()?;
    let errors = f.errors()?;
    let wall = f.wall_seconds()?;
    let column = |name| f.int_column(name);
    let (continued, events, redone, factorizations) = (
        column("steps_continued")?,
        column("events")?,
        column("steps_redone")?,
        column("factorizations")?,
    );
    let steps: Vec<StepTotals> = (0..st.len())
        .map(|r| StepTotals {
            continued: continued[r],
            events: events[r],
            redone: redone[r],
            factorizations: factorizations[r],
        })
        .collect();
    let (total, groups, failures) = count_tasks(&f.layout.tasks, &st, &attempts, &errors, &steps);
    // fold from +0.0: f64's `sum` of nothing is −0.0, printed "-0.00 core-hours".
    let done_wall: f64 = wall
        .iter()
        .zip(&st)
        .filter(|(_, s)| **s == Status::Done)
        .fold(0.0, |acc, (w, _)| acc + w);
    let writer = crate::store::lock::holder(path).map(|(holder, running)| Writer {
        holder,
        running,
        lock_file: crate::store::lock::lock_path(path),
    });
    let mut report = StatusReport {
        path: path.to_path_buf(),
        provenance: f.provenance.clone(),
        total,
        groups,
        failures,
        damaged,
        finished_core_hours: done_wall / 3600.0,
        writer,
        partial_files: crate::store::lock::partial_files(path),
        text: String::new(),
    };
    let mut s = String::new();
    write_header(&mut s, &report);
    write_groups(&mut s, &report);
    write_writers(&mut s, &report);
    write_failures(&mut s, &report);
    write_damaged(&mut s, &report);
    report.text = s;
    Ok(report)
}

type Groups = BTreeMap<(Protocol, String), Counts>;

/// Counts the tasks by status, overall and per (protocol, ξ), and lists the failures.
fn count_tasks(
    tasks: &[crate::task::Task],
    st: &[Status],
    attempts: &[u32],
    errors: &[String],
    steps: &[StepTotals],
) -> (Counts, Groups, Vec<Failure>) {
    let mut total = Counts::default();
    let mut groups = Groups::new();
    let mut failures = Vec::new();
    for (r, t) in tasks.iter().enumerate() {
        total.add(st[r]);
        let xi = t.xi.map_or("-".to_string(), |x| x.to_string());
        let g = groups.entry((t.protocol, xi)).or_default();
        g.add(st[r]);
        if st[r] == Status::Done {
            g.steps.add(&steps[r]);
            total.steps.add(&steps[r]);
        }
        if st[r] == Status::Failed {
            failures.push(Failure {
                id: t.id,
                label: t.label(),
                attempt: attempts[r],
                error: errors[r].clone(),
            });
        }
    }
    (total, groups, failures)
}

/// The file line (kind, job, shard, creation, version) and the overall counts line.
fn write_header(s: &mut String, report: &StatusReport) {
    let (p, total) = (&report.provenance, &report.total);
    let _ = writeln!(
        s,
        "{}: {} file of job '{}'{}, created {}, memsweep {} ({})",
        report.path.display(),
        p.kind,
        p.job_name,
        if p.shard.is_empty() {
            String::new()
        } else {
            format!(", shard {}", p.shard)
        },
        p.created,
        p.memsweep_version,
        p.git_commit
    );
    let _ = writeln!(
        s,
        "tasks: {} — done {}, failed {}, running {}, pending {} ({:.1}% finished; {:.2} core-hours in finished tasks)",
        total.total(),
        total.done,
        total.failed,
        total.running,
        total.pending,
        100.0 * report.finished_fraction(),
        report.finished_core_hours
    );
}

/// The table of counts per (protocol, ξ), with what the finished tasks' steps were.
fn write_groups(s: &mut String, report: &StatusReport) {
    let _ = writeln!(
        s,
        "{:<9}{:>8}{:>8}{:>8}{:>9}{:>9}{:>11}{:>9}{:>8}{:>9}",
        "protocol",
        "xi",
        "done",
        "failed",
        "running",
        "pending",
        "continued",
        "events",
        "redone",
        "factors"
    );
    for ((proto, xi), c) in &report.groups {
        let _ = writeln!(
            s,
            "{:<9}{:>8}{:>8}{:>8}{:>9}{:>9}{:>11}{:>9}{:>8}{:>9}",
            proto.name(),
            xi,
            c.done,
            c.failed,
            c.running,
            c.pending,
            c.steps.continued,
            c.steps.events,
            c.steps.redone,
            c.steps.factorizations
        );
    }
    let t = &report.total.steps;
    let _ = writeln!(
        s,
        "(steps of finished tasks, docs/physics.md §12: 'continued' on the branch, 'events' where \
         it ended (relaxed by FIRE), 'redone' events whose result broke an invariant and were \
         redone by plain FIRE, 'factors' LDLᵀ factorizations; in all {} / {} / {} / {}; under \
         relaxation = \"fire\" every step is plain FIRE and the first three are 0)",
        t.continued, t.events, t.redone, t.factorizations
    );
}

/// The writer holding the file's lock (or a stale lock) and leftover temporary files.
fn write_writers(s: &mut String, report: &StatusReport) {
    match &report.writer {
        Some(w) if w.running => {
            let _ = writeln!(
                s,
                "writer: {} (running; its lock file is {})",
                w.holder,
                w.lock_file.display()
            );
        }
        Some(w) => {
            let _ = writeln!(s, "stale lock file {} of a writer that is not running here ({}); the next writer takes it over", w.lock_file.display(), w.holder);
        }
        None => {}
    }
    let partials = &report.partial_files;
    if !partials.is_empty() {
        let _ = writeln!(s, "leftover temporary files (a new file is created under such a name and moved into place complete):");
        for o in partials {
            let _ = writeln!(
                s,
                "  {} (pid {}: {})",
                o.path.display(),
                o.pid,
                if o.alive {
                    "running: still being created"
                } else {
                    "not running: removed by the next writer of this output"
                }
            );
        }
    }
}

/// The note on 'running' tasks and the failures with their errors.
fn write_failures(s: &mut String, report: &StatusReport) {
    if report.total.running > 0 {
        let _ = writeln!(s, "('running' tasks are unfinished: if no sweep is writing this file now, they run again on resume)");
    }
    if !report.failures.is_empty() {
        let _ = writeln!(
            s,
            "failures ({}; rerun them with --retry-failed):",
            report.failures.len()
        );
        for f in &report.failures {
            let _ = writeln!(s, "  {}, attempt {}: {}", f.label, f.attempt, f.error);
        }
    }
}

/// The damaged rows: each with its task and the datasets that do not match their checksums.
fn write_damaged(s: &mut String, report: &StatusReport) {
    if report.damaged.is_empty() {
        let _ = writeln!(s, "checksums: every finished row matches");
        return;
    }
    let _ = writeln!(
        s,
        "damaged rows ({}: their data or their digests in /tasks/checksum changed after they were written; no other command reads this file until they are rerun with `memsweep sweep JOB -o FILE --rerun-damaged`):",
        report.damaged.len()
    );
    for d in &report.damaged {
        let _ = writeln!(s, "  {}", d.describe());
    }
}
