//! Merging files (`memsweep merge`). Shard files of one job: checks they come from one job (same
//! job and config hashes, same K), are disjoint and together complete (every task of the job, all
//! finished), then copies every row into one new file, rows in task-id order — the file an
//! unsharded sweep writes. Any other files of the same config whose tasks are disjoint (studies
//! run as separate jobs, e.g. one per protocol): [`combine`].

use super::file::{RawComm, StoreError, SweepFile};
use super::schema::{Layout, Provenance, Status, ERROR_BYTES, FLOAT_FIELDS, INT_FIELDS};
use crate::simulate::Task;
use hdf5::types::FixedUnicode;
use hdf5::{File, H5Type, Selection};
use ndarray::{s, Dimension, Ix1, Ix2, Ix3};
use std::path::Path;

fn input(path: &Path, message: String) -> StoreError {
    StoreError::Input {
        path: path.display().to_string(),
        message,
    }
}

/// Merges `shards` into a new file `output` (which must not exist): the shards of one job, or
/// else files of one config with disjoint tasks ([`combine`]).
pub fn merge(shards: &[&Path], output: &Path, created: String) -> Result<usize, StoreError> {
    if shards.is_empty() {
        return Err(input(output, "merge needs at least one shard file".into()));
    }
    let files: Vec<SweepFile> = shards
        .iter()
        .map(|p| SweepFile::open_read(p))
        .collect::<Result<_, _>>()?;
    let first = &files[0];
    let shards_of_one_job = files.iter().all(|f| {
        f.provenance.kind == "shard" && f.provenance.job_hash == first.provenance.job_hash
    });
    if !shards_of_one_job {
        return combine(&files, output, created);
    }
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
    let (_, k0) = parse_shard(&first.path, &first.provenance.shard)?;
    let mut seen = vec![false; k0 as usize];
    for f in files {
        let i = check_shard(f, first, k0)?;
        if seen[i as usize] {
            return Err(input(&f.path, format!("shard {i}/{k0} is given twice")));
        }
        seen[i as usize] = true;
        check_finished(f)?;
    }
    if let Some(missing) = seen.iter().position(|&s| !s) {
        return Err(input(
            output,
            format!("shard {missing}/{k0} is missing from the inputs"),
        ));
    }
    Ok(())
}

/// Checks that `f` is a shard of the job and config of `first`, one of `k0` shards; returns
/// its index i (of "i/K").
fn check_shard(f: &SweepFile, first: &SweepFile, k0: u64) -> Result<u64, StoreError> {
    let (p, p0) = (&f.provenance, &first.provenance);
    if p.kind != "shard" {
        return Err(input(
            &f.path,
            format!(
                "is a '{}' file, not a shard (written by --shard i/K)",
                p.kind
            ),
        ));
    }
    if p.job_hash != p0.job_hash || p.config_hash != p0.config_hash {
        return Err(input(
            &f.path,
            format!(
                "comes from another job or config than {} (job '{}' vs '{}')",
                first.path.display(),
                p.job_name,
                p0.job_name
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

/// Refuses a shard with pending or running tasks.
fn check_finished(f: &SweepFile) -> Result<(), StoreError> {
    let st = f.statuses()?;
    let unfinished = st
        .iter()
        .filter(|s| matches!(s, Status::Pending | Status::Running))
        .count();
    if unfinished > 0 {
        return Err(input(
            &f.path,
            format!("has {unfinished} unfinished tasks; finish (resume) the shard before merging"),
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
/// row, and closes it; removes it again if a copy fails. Returns the rows copied.
pub(crate) fn write_rows(
    files: &[SweepFile],
    rows: &[(usize, usize, usize)],
    output: &Path,
    layout: Layout,
    prov: Provenance,
) -> Result<usize, StoreError> {
    let out = SweepFile::create(output, layout, prov, None::<RawComm>, true)?;
    let result = (|| {
        for &(fi, src, dst) in rows {
            copy_row(&files[fi], src, &out, dst)?;
        }
        Ok(())
    })();
    match result {
        Ok(()) => {
            out.close()?;
            Ok(rows.len())
        }
        Err(e) => {
            drop(out);
            let _ = std::fs::remove_file(output);
            Err(e)
        }
    }
}

/// Combines files of one config whose tasks are disjoint (by their parameters: protocol, ξ,
/// amplitude, seed, job seed) into a new file `output`: every row of every file, in the order of
/// the files and their rows, with its status (unfinished rows stay unfinished), the tasks
/// numbered by row. The combined file is of kind "merged"; its job text records where each part
/// came from.
pub fn combine(files: &[SweepFile], output: &Path, created: String) -> Result<usize, StoreError> {
    let first = &files[0];
    let mut seen = std::collections::HashMap::new();
    for f in files {
        check_combinable(f, first)?;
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

/// Copies every dataset row of `src_row` in `src` to `dst_row` in `dst`, status last.
fn copy_row(src: &SweepFile, sr: usize, dst: &SweepFile, dr: usize) -> Result<(), StoreError> {
    copy_row_data(src, sr, dst, dr).map_err(|e: hdf5::Error| StoreError::Io {
        path: dst.path.display().to_string(),
        message: e.to_string(),
    })
}

/// [`copy_row`]: summaries and per-cycle rows, curve and drop slots, snapshots, then the task
/// columns the run wrote, status last.
fn copy_row_data(src: &SweepFile, sr: usize, dst: &SweepFile, dr: usize) -> hdf5::Result<()> {
    let (a, b) = (src.hdf5(), dst.hdf5());
    for f in FLOAT_FIELDS {
        copy_slice::<f64, Ix1, _>(a, b, &format!("summary/{}", f.name), sr..sr + 1, dr..dr + 1)?;
    }
    for f in INT_FIELDS {
        copy_slice::<u64, Ix1, _>(a, b, &format!("summary/{}", f.name), sr..sr + 1, dr..dr + 1)?;
    }
    for name in super::schema::PER_CYCLE {
        copy_slice::<f64, Ix1, _>(a, b, name, s![sr, ..], s![dr, ..])?;
    }
    let (sl, dl) = (&src.layout, &dst.layout);
    let (so, len, doff) = (
        sl.curve_offset[sr] as usize,
        sl.curve_length[sr] as usize,
        dl.curve_offset[dr] as usize,
    );
    for name in super::schema::CURVE_F64
        .iter()
        .map(|c| format!("curves/{c}"))
    {
        copy_slice::<f64, Ix1, _>(a, b, &name, so..so + len, doff..doff + len)?;
    }
    copy_slice::<u32, Ix1, _>(a, b, "curves/iterations", so..so + len, doff..doff + len)?;
    let (so, cap, doff) = (
        sl.drop_offset[sr] as usize,
        sl.drop_capacity[sr] as usize,
        dl.drop_offset[dr] as usize,
    );
    for name in ["drops/strain", "drops/size"] {
        copy_slice::<f64, Ix1, _>(a, b, name, so..so + cap, doff..doff + cap)?;
    }
    copy_slice::<u32, Ix1, _>(a, b, "drops/step", so..so + cap, doff..doff + cap)?;
    if sl.record_snapshots {
        copy_slice::<f64, Ix2, _>(a, b, "snapshots/initial", s![sr, .., ..], s![dr, .., ..])?;
        copy_slice::<f64, Ix3, _>(
            a,
            b,
            "snapshots/positions",
            s![sr, .., .., ..],
            s![dr, .., .., ..],
        )?;
        copy_slice::<f64, Ix1, _>(a, b, "snapshots/radius", s![sr, ..], s![dr, ..])?;
    }
    copy_slice::<f64, Ix1, _>(a, b, "tasks/wall_seconds", sr..sr + 1, dr..dr + 1)?;
    copy_slice::<u32, Ix1, _>(a, b, "tasks/attempts", sr..sr + 1, dr..dr + 1)?;
    copy_slice::<FixedUnicode<ERROR_BYTES>, Ix1, _>(a, b, "tasks/error", sr..sr + 1, dr..dr + 1)?;
    copy_slice::<u8, Ix1, _>(a, b, "tasks/status", sr..sr + 1, dr..dr + 1)
}

/// Copies the selection `from` of dataset `name` in `a` (elements of `T`, read as a `D`-array)
/// to the selection `to` of the same dataset in `b`.
fn copy_slice<T: H5Type, D: Dimension, S>(
    a: &File,
    b: &File,
    name: &str,
    from: S,
    to: S,
) -> hdf5::Result<()>
where
    S: TryInto<Selection>,
    hdf5::Error: From<S::Error>,
{
    let v = a
        .dataset(name)
        .and_then(|d| d.read_slice::<T, _, D>(from))?;
    b.dataset(name).and_then(|d| d.write_slice(&v, to))
}
