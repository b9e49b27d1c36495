//! Merging files (`memsweep merge`). [`merge`]: the shard files of one job — checks they are
//! shards of one job (same job and config hashes; otherwise the message names the keys that
//! differ, the name and the job seed included), each once, together complete and every task
//! finished, then copies every row into one new file, rows in task-id order: the file an
//! unsharded sweep writes. [`combine`] (`memsweep merge --combine`): files of one config whose
//! tasks are disjoint (studies run as separate jobs, e.g. one per protocol), finished, into one
//! file with the tasks numbered by row. Every copied row is verified against its checksums as
//! it is read (`SweepFile::copy_row_from`), and the new file gets checksums of its own.

use super::file::{RawComm, SweepFile};
use super::schema::{Layout, Provenance, Status};
use super::verify::RowTable;
use super::StoreError;
use crate::task::Task;
use std::path::Path;

fn input(path: &Path, message: String) -> StoreError {
    StoreError::Input {
        path: path.display().to_string(),
        message,
    }
}

/// Merges the shard files `shards` of one job into a new file `output` (which must not exist).
/// Files that are not shards, or shards of different jobs or configs, are refused, naming the
/// file and what differs; so is a shard with unfinished tasks.
pub fn merge(shards: &[&Path], output: &Path, created: String) -> Result<usize, StoreError> {
    if shards.is_empty() {
        return Err(input(output, "merge needs at least one shard file".into()));
    }
    let files: Vec<SweepFile> = shards
        .iter()
        .map(|p| SweepFile::open_unverified(p))
        .collect::<Result<_, _>>()?;
    let first = &files[0];
    let p0 = &first.provenance;
    check_shard_set(&files, output)?;
    let owner = task_owners(&files, p0.job_tasks as usize, output)?;
    let tasks = owner
        .iter()
        .map(|&(f, r)| files[f].layout.tasks[r])
        .collect();
    let layout = merged_layout(&files, &owner, tasks);
    let prov = merged_provenance(p0, created);
    write_rows(&files, &in_order(&owner), output, layout, prov)
}

/// Checks that `files` are the shards 0..K of one job and config, each once and each
/// finished.
fn check_shard_set(files: &[SweepFile], output: &Path) -> Result<(), StoreError> {
    let first = &files[0];
    if first.provenance.kind != "shard" {
        return Err(not_a_shard(first));
    }
    let (_, k0) = parse_shard(&first.path, &first.provenance.shard)?;
    let mut seen = vec![false; k0 as usize];
    for f in files {
        let i = check_shard(f, first, k0)?;
        if seen[i as usize] {
            return Err(input(&f.path, format!("shard {i}/{k0} is given twice")));
        }
        seen[i as usize] = true;
        check_finished(f, "finish (resume) the shard before merging")?;
    }
    if let Some(missing) = seen.iter().position(|&s| !s) {
        return Err(input(
            output,
            format!("shard {missing}/{k0} is missing from the inputs"),
        ));
    }
    Ok(())
}

/// The refusal of a file that is not a shard.
fn not_a_shard(f: &SweepFile) -> StoreError {
    input(
        &f.path,
        format!(
            "is a '{}' file, not a shard (written by sweep --shard i/K): merge takes the shards of one job; `memsweep merge --combine` combines finished files of one config whose tasks are disjoint",
            f.provenance.kind
        ),
    )
}

/// What differs between the jobs and configs of `f` and `first`: the keys (`first` → `f`), or
/// the hashes where the texts show no key.
fn job_differences(f: &SweepFile, first: &SweepFile) -> String {
    let (p, p0) = (&f.provenance, &first.provenance);
    let mut diff = crate::config::toml_differences(&p0.job_text, &p.job_text);
    if p.config_hash != p0.config_hash {
        diff.extend(
            crate::config::Config::differences(&p0.config_text, &p.config_text)
                .into_iter()
                .map(|d| format!("config {d}")),
        );
        if diff.is_empty() {
            diff.push(format!(
                "config hash {}… → {}…",
                &p0.config_hash[..12.min(p0.config_hash.len())],
                &p.config_hash[..12.min(p.config_hash.len())]
            ));
        }
    }
    if diff.is_empty() {
        diff.push(format!(
            "job hash {}… → {}…",
            &p0.job_hash[..12.min(p0.job_hash.len())],
            &p.job_hash[..12.min(p.job_hash.len())]
        ));
    }
    diff.join(", ")
}

/// Checks that `f` is a shard of the job and config of `first`, one of `k0` shards; returns
/// its index i (of "i/K").
fn check_shard(f: &SweepFile, first: &SweepFile, k0: u64) -> Result<u64, StoreError> {
    let (p, p0) = (&f.provenance, &first.provenance);
    if p.kind != "shard" {
        return Err(not_a_shard(f));
    }
    if p.job_hash != p0.job_hash || p.config_hash != p0.config_hash {
        return Err(input(
            &f.path,
            format!(
                "is a shard of another job than {} (job '{}' vs '{}'; differing keys, {} → this file: {}): merge takes the shards of one job; nothing was written",
                first.path.display(),
                p.job_name,
                p0.job_name,
                first.path.display(),
                job_differences(f, first)
            ),
        ));
    }
    let (i, k) = parse_shard(&f.path, &p.shard)?;
    if k != k0 {
        return Err(input(
            &f.path,
            format!(
                "is shard {i}/{k}, but {} is one of {k0} shards",
                first.path.display()
            ),
        ));
    }
    Ok(i)
}

/// Refuses a file with pending or running tasks; `hint` says what to do.
fn check_finished(f: &SweepFile, hint: &str) -> Result<(), StoreError> {
    let st = f.statuses()?;
    let count = |s: Status| st.iter().filter(|&&x| x == s).count();
    let (pending, running) = (count(Status::Pending), count(Status::Running));
    if pending + running > 0 {
        return Err(input(
            &f.path,
            format!(
                "has {} unfinished tasks ({pending} pending, {running} running); {hint}",
                pending + running
            ),
        ));
    }
    Ok(())
}

/// The (file, row) that holds each task id 0..`job_tasks`, checking that the shards are
/// disjoint and together complete: the union of ids is exactly 0..job_tasks.
fn task_owners(
    files: &[SweepFile],
    job_tasks: usize,
    output: &Path,
) -> Result<Vec<(usize, usize)>, StoreError> {
    let mut owner: Vec<Option<(usize, usize)>> = vec![None; job_tasks];
    for (fi, f) in files.iter().enumerate() {
        for (r, t) in f.layout.tasks.iter().enumerate() {
            let id = t.id as usize;
            if id >= owner.len() {
                return Err(input(
                    &f.path,
                    format!("holds task {id}, beyond the job's {} tasks", owner.len()),
                ));
            }
            if owner[id].is_some() {
                return Err(input(
                    &f.path,
                    format!("task {id} also appears in another shard"),
                ));
            }
            owner[id] = Some((fi, r));
        }
    }
    if let Some(id) = owner.iter().position(|o| o.is_none()) {
        return Err(input(
            output,
            format!("task {id} of the job is in none of the shards"),
        ));
    }
    Ok(owner.into_iter().map(|o| o.expect("checked")).collect())
}

/// The layout of a merged or combined file: `tasks`, one per (file, row) of `owner`, with
/// that row's K, and the cycles, N and recorded data of the first file (the same in all,
/// checked by the callers).
fn merged_layout(files: &[SweepFile], owner: &[(usize, usize)], tasks: Vec<Task>) -> Layout {
    let l0 = &files[0].layout;
    let ks = owner.iter().map(|&(f, r)| files[f].layout.k[r]).collect();
    Layout::new(
        tasks,
        ks,
        l0.cycles,
        l0.n,
        l0.record_curve,
        l0.record_snapshots,
    )
}

/// The provenance of a merged or combined file: `p0`'s, of kind "merged", no shard, created
/// at `created`.
fn merged_provenance(p0: &Provenance, created: String) -> Provenance {
    let mut prov = p0.clone();
    prov.kind = "merged".into();
    prov.shard = String::new();
    prov.created = created;
    prov
}

/// (file, its row, the new row) for rows copied in order.
fn in_order(owner: &[(usize, usize)]) -> Vec<(usize, usize, usize)> {
    owner
        .iter()
        .enumerate()
        .map(|(dst, &(f, r))| (f, r, dst))
        .collect()
}

/// Creates `output` with `layout` and `prov`, copies each (file, row) of `files` into its new
/// row (each verified as it is read), and closes it; removes it again if a copy fails.
/// Returns the rows copied.
pub(crate) fn write_rows(
    files: &[SweepFile],
    rows: &[(usize, usize, usize)],
    output: &Path,
    layout: Layout,
    prov: Provenance,
) -> Result<usize, StoreError> {
    let tables: Vec<RowTable> = files
        .iter()
        .map(|f| f.row_table())
        .collect::<Result<_, _>>()?;
    let out = SweepFile::create(output, layout, prov, None::<RawComm>, true)?;
    let result = (|| {
        for &(fi, src, dst) in rows {
            out.copy_row_from(dst, &files[fi], &tables[fi], src)?;
        }
        Ok(())
    })();
    match result.and_then(|()| out.close()) {
        Ok(()) => Ok(rows.len()),
        Err(e) => {
            let _ = std::fs::remove_file(output);
            Err(e)
        }
    }
}

/// Combines files of one config whose tasks are disjoint (by their parameters: protocol, ξ,
/// amplitude, seed, job seed) into a new file `output`: every row of every file, in the order of
/// the files and their rows, the tasks numbered by row. `merge --combine` takes finished files
/// only (`finished_only`: a file with pending or running rows is refused); `report` of several
/// files also combines unfinished ones (their unfinished rows stay unfinished). The combined
/// file is of kind "merged"; its job text records where each part came from.
pub fn combine(
    files: &[SweepFile],
    output: &Path,
    created: String,
    finished_only: bool,
) -> Result<usize, StoreError> {
    let first = &files[0];
    let mut seen = std::collections::HashMap::new();
    for f in files {
        check_combinable(f, first)?;
        if finished_only {
            check_finished(
                f,
                "combine takes finished files only: finish (resume) it first",
            )?;
        }
        for t in &f.layout.tasks {
            if let Some(other) = seen.insert(super::grow::identity(t), f.path.clone()) {
                return Err(input(
                    &f.path,
                    format!(
                        "holds a task that {} holds too ({} A={} seed {}): the files must be disjoint",
                        other.display(),
                        t.protocol,
                        t.amplitude,
                        t.seed
                    ),
                ));
            }
        }
    }
    let owner: Vec<(usize, usize)> = files
        .iter()
        .enumerate()
        .flat_map(|(fi, f)| (0..f.layout.rows()).map(move |r| (fi, r)))
        .collect();
    // No single job numbers the tasks of a combination: they are numbered by row (each part's
    // job text, with its own numbering, is kept in the combined job text).
    let tasks = owner
        .iter()
        .enumerate()
        .map(|(row, &(f, r))| {
            let mut t = files[f].layout.tasks[r];
            t.id = row as u64;
            t
        })
        .collect();
    let layout = merged_layout(files, &owner, tasks);
    let prov = combined_provenance(files, created, owner.len() as u64);
    write_rows(files, &in_order(&owner), output, layout, prov)
}

/// Checks that `f` was written with the config of `first` and records the same cycles and
/// data.
fn check_combinable(f: &SweepFile, first: &SweepFile) -> Result<(), StoreError> {
    let (p, p0) = (&f.provenance, &first.provenance);
    let l0 = &first.layout;
    if p.config_hash != p0.config_hash {
        let diff = crate::config::Config::differences(&p0.config_text, &p.config_text);
        return Err(input(
            &f.path,
            format!(
                "was written with another config than {} and cannot be merged with it{}",
                first.path.display(),
                if diff.is_empty() {
                    String::new()
                } else {
                    format!(" (differing keys: {})", diff.join(", "))
                }
            ),
        ));
    }
    if f.layout.cycles != l0.cycles
        || f.layout.record_curve != l0.record_curve
        || f.layout.record_snapshots != l0.record_snapshots
    {
        return Err(input(
            &f.path,
            format!(
                "records other cycles or data than {} (T = {} vs {}, curves {} vs {}, snapshots {} vs {})",
                first.path.display(),
                f.layout.cycles,
                l0.cycles,
                f.layout.record_curve,
                l0.record_curve,
                f.layout.record_snapshots,
                l0.record_snapshots
            ),
        ));
    }
    Ok(())
}

/// The provenance of a combination of `files` holding `job_tasks` rows: the job names joined,
/// a job text recording each part (and a hash of it), each part's warnings once.
fn combined_provenance(files: &[SweepFile], created: String, job_tasks: u64) -> Provenance {
    let mut job_text = String::new();
    let mut warnings: Vec<String> = Vec::new();
    for f in files {
        let p = &f.provenance;
        job_text += &format!(
            "# part: {} (job '{}', {} rows)\n{}\n",
            f.path.display(),
            p.job_name,
            f.layout.rows(),
            p.job_text
        );
        for w in p.warnings.lines().filter(|w| !w.is_empty()) {
            if !warnings.iter().any(|x| x == w) {
                warnings.push(w.to_string());
            }
        }
    }
    let mut prov = merged_provenance(&files[0].provenance, created);
    prov.job_name = files
        .iter()
        .map(|f| f.provenance.job_name.as_str())
        .collect::<Vec<_>>()
        .join(" + ");
    prov.job_hash = super::schema::sha256_hex(&job_text);
    prov.job_text = job_text;
    prov.job_tasks = job_tasks;
    prov.warnings = warnings.join("\n");
    prov
}

fn parse_shard(path: &Path, s: &str) -> Result<(u64, u64), StoreError> {
    let bad = || input(path, format!("has no valid shard attribute ('{s}')"));
    let (a, b) = s.split_once('/').ok_or_else(bad)?;
    let (i, k): (u64, u64) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
    if k == 0 || i >= k {
        return Err(bad());
    }
    Ok((i, k))
}
