//! What a sweep does with its output file, decided on rank 0 before any rank opens it: create it
//! (where the disk has room), resume it (the same job: only unfinished rows run; damaged rows
//! refuse the resume, or with `--rerun-damaged` are marked for their rerun), grow it (a smaller
//! job under the same config, `store::grow`), or refuse it — with `--force`, move it aside
//! (never delete) and create. Also how a new or grown file is put in place without replacing
//! anything. Telling the other ranks and creating the file collectively under MPI is the
//! command's (`commands::sweep`).

use crate::error::InputError;
use crate::store::lock::{LockError, WriterLock};
use crate::store::{Layout, StoreError, SweepFile};
use crate::sweep::job::LoadedJob;
use crate::sweep::progress::{log, utc_now};
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// Why the output could not be decided on, created, grown or put in place.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A user input error: the output cannot be resumed, has no room, or appeared meanwhile.
    #[error("{0}")]
    Input(#[from] InputError),
    /// The existing file could not be read or updated, or the grown one written.
    #[error("{0}")]
    Store(#[from] StoreError),
    /// The writer lock could not be extended to the grown file.
    #[error("{0}")]
    Lock(#[from] LockError),
    /// A file could not be moved aside or into place.
    #[error("{0}")]
    Other(String),
}

/// What the command line says about an existing output.
#[derive(Debug, Clone, Copy, Default)]
pub struct Policy {
    /// `--force`: move an output that cannot be resumed aside and start afresh.
    pub force: bool,
    /// `--rerun-damaged`: rerun the damaged rows instead of refusing the file.
    pub rerun_damaged: bool,
}

/// Decision of rank 0 about the output file (broadcast to the other ranks as its `u8` value).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Create a new file (after moving an old one aside with `--force`).
    Create = 0,
    /// Resume the file of this job: run its unfinished rows.
    Resume = 1,
    /// Rank 0 could not decide (its error says why): every rank stops.
    Refuse = 2,
    /// The file holds a smaller job under the same config: grow it (`store::grow`).
    Grow = 3,
}

/// Rank 0's decision and, for a growth, the damaged rows not to carry over (rerun instead).
pub struct Decision {
    /// What to do with the output.
    pub action: Action,
    /// Rows of the old file not carried over by a growth (damaged, to rerun); empty otherwise.
    pub skip: HashSet<usize>,
}

impl From<Action> for Decision {
    fn from(action: Action) -> Decision {
        Decision {
            action,
            skip: HashSet::new(),
        }
    }
}

/// Rank 0's decision about the output `out` of this job (or shard) with the file layout
/// `layout`: none there → create (if it fits); the same job → resume (damaged rows refused, or
/// with --rerun-damaged marked for their rerun); a smaller job under the same config → grow;
/// otherwise refuse, or with --force move it aside (never delete) and create.
pub fn decide(
    out: &Path,
    policy: Policy,
    job: &LoadedJob,
    shard: Option<(u64, u64)>,
    layout: &Layout,
) -> Result<Decision, OutputError> {
    let shown = out.display().to_string();
    if !out.exists() {
        return create_checked(out, layout).map(Decision::from);
    }
    let existing = SweepFile::open_unverified(out);
    let note_commit = || {
        if let Some(note) = existing
            .as_ref()
            .ok()
            .and_then(|f| commit_note(&shown, &f.provenance.git_commit, crate::GIT_COMMIT))
        {
            log(&format!("memsweep sweep: note: {note}"));
        }
    };
    let mismatch = match compare_existing(&existing, out, policy, job, shard, layout) {
        Existing::Same { repair, note } => {
            note_commit();
            if let Some(n) = note {
                log(&format!("memsweep sweep: warning: {n}"));
            }
            if !repair.is_empty() {
                let f = existing?;
                mark_damaged_for_rerun(out, f, &repair, layout)?;
            }
            return Ok(Action::Resume.into());
        }
        Existing::Growable { skip } => {
            note_commit();
            return Ok(Decision {
                action: Action::Grow,
                skip,
            });
        }
        Existing::Damaged(why) if !policy.force => {
            return Err(InputError::whole(
                shown,
                format!("cannot be resumed: {why}. Nothing was changed"),
            )
            .into())
        }
        Existing::Damaged(why) | Existing::Differs(why) => why,
    };
    drop(existing);
    if policy.force {
        let aside = move_aside(out, &shown, "replaced")?;
        log(&format!(
            "memsweep sweep: --force: {mismatch}; moved the old file to {} (nothing deleted)",
            aside.display()
        ));
        return create_checked(out, layout).map(Decision::from);
    }
    Err(InputError::whole(
        shown,
        format!("cannot be resumed: {mismatch}. Nothing was changed; use another -o, or --force to move the old file aside and start afresh"),
    )
    .into())
}

/// `--rerun-damaged`: marks the rows `rows` of `out` (damaged, or whose task parameters differ
/// from the job's) for their rerun — status running, the job's task parameters, no checksum —
/// and says which.
fn mark_damaged_for_rerun(
    out: &Path,
    f: SweepFile,
    rows: &[usize],
    layout: &Layout,
) -> Result<(), OutputError> {
    drop(f);
    let rw = SweepFile::open_rw(out, None)?;
    for &r in rows {
        rw.mark_for_rerun(r, layout)?;
    }
    rw.close()?;
    log(&format!(
        "memsweep sweep: --rerun-damaged: {} damaged row(s) of {} will run again: {}",
        rows.len(),
        out.display(),
        rows.iter()
            .map(|&r| layout.tasks[r].label())
            .collect::<Vec<_>>()
            .join(", ")
    ));
    Ok(())
}

/// The note printed when a sweep file started by one memsweep commit is resumed by another:
/// the tasks finished before keep the first binary's results, which can differ from this one's
/// where a fix or a change of defaults touched their trajectories (None if the commits agree).
pub fn commit_note(shown: &str, file_commit: &str, this_commit: &str) -> Option<String> {
    (file_commit != this_commit).then(|| {
        format!(
            "{shown} was started by memsweep {file_commit}, and this binary is {this_commit}: the \
             tasks finished before keep that binary's results (the file's git_commit stays \
             {file_commit}); if a fix between the two touches them, rerun them into a new file \
             (failed tasks: --retry-failed)"
        )
    })
}

/// `Action::Create`, if the filesystem of `out` has room for the file of `layout` (where the
/// free space is known).
fn create_checked(out: &Path, layout: &Layout) -> Result<Action, OutputError> {
    let shown = out.display().to_string();
    if let Some(free) = crate::store::error::free_bytes(out) {
        let need = layout.bytes();
        if need > free {
            let device = crate::store::error::mount_of(out)
                .map_or(String::new(), |(source, mnt)| {
                    format!(" on {source} (mounted at {})", mnt.display())
                });
            return Err(InputError::new(
                shown.clone(),
                "-o",
                format!("needs {need} bytes ({}) for this job, but only {free} bytes ({}) are free{device} (disable [record] snapshots, or shard the job)", indicatif::HumanBytes(need), indicatif::HumanBytes(free)),
            )
            .into());
        }
    }
    Ok(Action::Create)
}

/// What an existing output is to this job.
enum Existing {
    /// The same job, shard and tasks: resume it, after marking the rows `repair` for their
    /// rerun (--rerun-damaged); `note` is a warning to print (a job that differs only in what
    /// does not change its tasks, e.g. its name).
    Same {
        repair: Vec<usize>,
        note: Option<String>,
    },
    /// A smaller job under the same config that can grow into this one, without the damaged
    /// rows `skip` (--rerun-damaged).
    Growable { skip: HashSet<usize> },
    /// The file of this job, with damaged rows (and no --rerun-damaged); why, for the message.
    Damaged(String),
    /// Unreadable or something else; why, for the message.
    Differs(String),
}

/// The keys in which the job of the file (its `job_text`) and this job differ, "file → now".
fn job_key_differences(file_job_text: &str, job: &LoadedJob) -> Vec<String> {
    crate::config::toml_differences(file_job_text, &job.job_text)
}

/// Compares the existing output (`opened`) with this job, shard and layout; verifies its rows.
fn compare_existing(
    opened: &Result<SweepFile, StoreError>,
    out: &Path,
    policy: Policy,
    job: &LoadedJob,
    shard: Option<(u64, u64)>,
    layout: &Layout,
) -> Existing {
    let shown = out.display().to_string();
    let f = match opened {
        Err(StoreError::Input { message, .. }) => {
            return Existing::Differs(format!("it {message}"))
        }
        Err(e) => return Existing::Differs(e.to_string()),
        Ok(f) => f,
    };
    let p = &f.provenance;
    let want_shard = shard.map_or(String::new(), |(i, k)| format!("{i}/{k}"));
    let keys = || {
        let d = job_key_differences(&p.job_text, job);
        if d.is_empty() {
            String::new()
        } else {
            format!("; differing keys (file → now): {}", d.join(", "))
        }
    };
    let resumable_kind = p.kind == "sweep" || p.kind == "shard";
    if p.config_hash != job.config_hash() {
        let diff = crate::config::Config::differences(&p.config_text, &job.config.to_toml());
        return Existing::Differs(format!(
            "{shown} was written with another config (config hash {}…; now {}…){}",
            &p.config_hash[..12.min(p.config_hash.len())],
            &job.config_hash()[..12],
            if diff.is_empty() {
                String::new()
            } else {
                format!("; differing keys (file → now): {}", diff.join(", "))
            }
        ));
    }
    if p.shard != want_shard {
        return Existing::Differs(format!(
            "{shown} holds shard '{}' but this run is shard '{want_shard}'",
            p.shard
        ));
    }
    if !resumable_kind && p.job_hash != job.job_hash() {
        return Existing::Differs(format!(
            "{shown} belongs to another job ('{}', job hash {}…; this job '{}' has {}…)",
            p.job_name,
            &p.job_hash[..12.min(p.job_hash.len())],
            job.name,
            &job.job_hash()[..12]
        ));
    }
    if !resumable_kind {
        return Existing::Differs(format!(
            "{shown} is a '{}' file, not a sweep file to resume",
            p.kind
        ));
    }
    let damage = match f.damaged_rows() {
        Ok(d) => d,
        Err(e) => return Existing::Differs(e.to_string()),
    };
    let damaged: HashSet<usize> = damage.iter().map(|d| d.row).collect();
    let damage_text = |rows: usize, first: String| {
        format!(
            "{rows} row(s) of {shown} are damaged, the first {first}; `memsweep status {shown}` lists them, and --rerun-damaged reruns them"
        )
    };
    let same_tasks = f.layout.tasks.len() == layout.tasks.len();
    let differing: Vec<usize> = if same_tasks {
        (0..layout.rows())
            .filter(|&r| f.layout.tasks[r] != layout.tasks[r])
            .collect()
    } else {
        Vec::new()
    };
    let same_job = p.job_hash == job.job_hash();
    // Another job under the same config whose tasks are these (it differs in its name, or in
    // what else does not change a task): resumed as it is, with a warning.
    let same_task_list = same_tasks && differing.iter().all(|r| damaged.contains(r));
    if same_job || same_task_list {
        if !same_tasks {
            return Existing::Differs(format!("{shown} lists other tasks than this job"));
        }
        let mut repair: Vec<usize> = damaged.iter().copied().collect();
        for &r in &differing {
            if !damaged.contains(&r) {
                // An unfinished row whose parameters are not the job's: damaged too.
                repair.push(r);
            }
        }
        repair.sort_unstable();
        let note = (!same_job).then(|| {
            format!(
                "job '{}' ({}) differs from the job of {shown} ('{}') only in keys that do not change its tasks{}: resuming {shown}, which keeps its job name and job hash",
                job.name,
                job.source,
                p.job_name,
                keys()
            )
        });
        if repair.is_empty() {
            return Existing::Same { repair, note };
        }
        if !policy.rerun_damaged {
            let first = match damage.first() {
                Some(d) => d.describe(),
                None => format!(
                    "row {}: its task parameters differ from the job's (the row is unfinished)",
                    repair[0]
                ),
            };
            return Existing::Damaged(damage_text(repair.len(), first));
        }
        return Existing::Same { repair, note };
    }
    // The same config, another job: grow the file if no finished task is lost.
    let skip = if policy.rerun_damaged {
        damaged.clone()
    } else {
        HashSet::new()
    };
    if let (Some(d), false) = (damage.first(), policy.rerun_damaged) {
        return Existing::Damaged(damage_text(damage.len(), d.describe()));
    }
    match crate::store::grow::carried_rows(f, layout, &skip) {
        Ok(_) => Existing::Growable { skip },
        Err(why) => Existing::Differs(format!(
            "{shown} belongs to another job ('{}', job hash {}…; this job '{}' has {}…){} under the same config, and cannot grow into this one: {why}",
            p.job_name,
            &p.job_hash[..12.min(p.job_hash.len())],
            job.name,
            &job.job_hash()[..12],
            keys()
        )),
    }
}

/// Grows the output into the file of this (larger) job (`store::grow`), without the rows
/// `skip` (damaged, to rerun): the new file is written under a temporary name and locked
/// (`lock`), the old one moved aside (kept: nothing is deleted), the new one put in its place;
/// the caller then resumes it. Says what it did unless `quiet`.
pub fn grow(
    out: &Path,
    quiet: bool,
    job: &LoadedJob,
    shard: Option<(u64, u64)>,
    layout: &Layout,
    skip: &HashSet<usize>,
    lock: &mut WriterLock,
) -> Result<(), OutputError> {
    let shown = out.display().to_string();
    let old = SweepFile::open_unverified(out)?;
    let rows = crate::store::grow::carried_rows(&old, layout, skip)
        .map_err(|m| InputError::whole(shown.clone(), m))?;
    let tmp = crate::store::lock::partial_path(out);
    let _ = std::fs::remove_file(&tmp);
    let old_job = old.provenance.job_name.clone();
    let old_rows = old.layout.rows();
    let carried = crate::store::grow::grow(
        old,
        &rows,
        &tmp,
        layout.clone(),
        job.provenance(shard, utc_now()),
    )
    .map_err(OutputError::from)
    .and_then(|n| {
        lock.hold(&tmp)?;
        Ok(n)
    });
    let carried = match carried {
        Ok(n) => n,
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
    };
    let aside = move_aside(out, &shown, "before-growth")?;
    if let Err(e) = std::fs::rename(&tmp, out) {
        let _ = std::fs::rename(&aside, out);
        return Err(OutputError::Other(format!(
            "{shown}: cannot move the grown file into place: {e}"
        )));
    }
    if !quiet {
        log(&format!(
            "memsweep sweep: grew {shown} from job '{old_job}' ({old_rows} tasks) into job '{}' ({} tasks): {carried} finished task(s) carried over, {} to run{}; the old file is kept as {}",
            job.name,
            layout.rows(),
            layout.rows() - carried,
            if skip.is_empty() {
                String::new()
            } else {
                format!(" ({} damaged row(s) of the old file among them: --rerun-damaged)", skip.len())
            },
            aside.display()
        ));
    }
    Ok(())
}

/// Moves a newly created file into place without replacing anything there (a hard link, which
/// fails if `to` exists, then removing the temporary name; a rename where hard links are not
/// supported).
pub fn place(tmp: &Path, to: &Path) -> Result<(), OutputError> {
    let shown = to.display().to_string();
    match std::fs::hard_link(tmp, to) {
        Ok(()) => {
            let _ = std::fs::remove_file(tmp);
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            let _ = std::fs::remove_file(tmp);
            Err(InputError::new(
                shown,
                "-o",
                "appeared while the sweep was starting (another process?); nothing was overwritten",
            )
            .into())
        }
        Err(_) if !to.exists() => std::fs::rename(tmp, to).map_err(|e| {
            OutputError::Other(format!(
                "{shown}: cannot move the new file {} into place: {e}",
                tmp.display()
            ))
        }),
        Err(e) => Err(OutputError::Other(format!(
            "{shown}: cannot move the new file {} into place: {e}",
            tmp.display()
        ))),
    }
}

/// Renames `out` (shown as `shown`) to `<out>.<tag>-<UTC time>` beside it (nothing is deleted)
/// and returns the new path.
fn move_aside(out: &Path, shown: &str, tag: &str) -> Result<PathBuf, OutputError> {
    let aside = PathBuf::from(format!(
        "{}.{tag}-{}",
        out.display(),
        utc_now().replace(':', "")
    ));
    std::fs::rename(out, &aside)
        .map_err(|e| OutputError::Other(format!("{shown}: cannot move it aside: {e}")))?;
    Ok(aside)
}

#[cfg(test)]
mod tests {
    use super::commit_note;

    /// A resume by the same binary says nothing; by another it names both commits.
    #[test]
    fn a_resume_by_another_commit_is_noted() {
        assert!(commit_note("a.h5", "56044a2", "56044a2").is_none());
        let note = commit_note("a.h5", "56044a2", "1234567-dirty").expect("a note");
        assert!(
            note.contains("a.h5") && note.contains("56044a2") && note.contains("1234567-dirty")
        );
    }
}
