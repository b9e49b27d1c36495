//! Merging files (`memsweep merge`). Shard files of one job: checks they come from one job (same
//! job and config hashes, same K), are disjoint and together complete (every task of the job, all
//! finished), then copies every row into one new file, rows in task-id order — the file an
//! unsharded sweep writes. Any other files of the same config whose tasks are disjoint (studies
//! run as separate jobs, e.g. one per protocol): [`combine`].

use super::file::{RawComm, StoreError, SweepFile};
use super::schema::{Layout, Status, FLOAT_FIELDS, INT_FIELDS};
use ndarray::s;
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
    let (_, k0) = parse_shard(&first.path, &p0.shard)?;
    let mut seen = vec![false; k0 as usize];
    for f in &files {
        let p = &f.provenance;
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
        if seen[i as usize] {
            return Err(input(&f.path, format!("shard {i}/{k} is given twice")));
        }
        seen[i as usize] = true;
        let st = f.statuses()?;
        let unfinished = st
            .iter()
            .filter(|s| matches!(s, Status::Pending | Status::Running))
            .count();
        if unfinished > 0 {
            return Err(input(
                &f.path,
                format!(
                    "has {unfinished} unfinished tasks; finish (resume) the shard before merging"
                ),
            ));
        }
    }
    if let Some(missing) = seen.iter().position(|&s| !s) {
        return Err(input(
            output,
            format!("shard {missing}/{k0} is missing from the inputs"),
        ));
    }
    // Disjoint and complete: the union of ids is exactly 0..job_tasks.
    let mut owner: Vec<Option<(usize, usize)>> = vec![None; p0.job_tasks as usize];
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
    let owner: Vec<(usize, usize)> = owner.into_iter().map(|o| o.expect("checked")).collect();
    let l0 = &first.layout;
    let tasks = owner
        .iter()
        .map(|&(f, r)| files[f].layout.tasks[r])
        .collect();
    let ks = owner.iter().map(|&(f, r)| files[f].layout.k[r]).collect();
    let layout = Layout::new(
        tasks,
        ks,
        l0.cycles,
        l0.n,
        l0.record_curve,
        l0.record_snapshots,
    );
    let mut prov = p0.clone();
    prov.kind = "merged".into();
    prov.shard = String::new();
    prov.created = created;
    write_rows(&files, &in_order(&owner), output, layout, prov)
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
    prov: super::schema::Provenance,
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
    let p0 = &first.provenance;
    let l0 = &first.layout;
    let mut seen = std::collections::HashMap::new();
    for f in files {
        let p = &f.provenance;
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
    let ks = owner.iter().map(|&(f, r)| files[f].layout.k[r]).collect();
    let layout = Layout::new(
        tasks,
        ks,
        l0.cycles,
        l0.n,
        l0.record_curve,
        l0.record_snapshots,
    );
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
    let mut prov = p0.clone();
    prov.kind = "merged".into();
    prov.shard = String::new();
    prov.created = created;
    prov.job_name = files
        .iter()
        .map(|f| f.provenance.job_name.as_str())
        .collect::<Vec<_>>()
        .join(" + ");
    prov.job_hash = super::schema::sha256_hex(&job_text);
    prov.job_text = job_text;
    prov.job_tasks = owner.len() as u64;
    prov.warnings = warnings.join("\n");
    write_rows(files, &in_order(&owner), output, layout, prov)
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
    let io = |e: hdf5::Error| StoreError::Io {
        path: dst.path.display().to_string(),
        message: e.to_string(),
    };
    let (a, b) = (src.hdf5(), dst.hdf5());
    macro_rules! copy1 {
        ($name:expr, $t:ty) => {{
            let v = a
                .dataset($name)
                .and_then(|d| d.read_slice_1d::<$t, _>(sr..sr + 1))
                .map_err(io)?;
            b.dataset($name)
                .and_then(|d| d.write_slice(&v, dr..dr + 1))
                .map_err(io)?;
        }};
    }
    for f in FLOAT_FIELDS {
        copy1!(&format!("summary/{}", f.name), f64);
    }
    for f in INT_FIELDS {
        copy1!(&format!("summary/{}", f.name), u64);
    }
    for name in super::schema::PER_CYCLE {
        let v = a
            .dataset(name)
            .and_then(|d| d.read_slice_1d::<f64, _>(s![sr, ..]))
            .map_err(io)?;
        b.dataset(name)
            .and_then(|d| d.write_slice(&v, s![dr, ..]))
            .map_err(io)?;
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
        let name = name.as_str();
        let v = a
            .dataset(name)
            .and_then(|d| d.read_slice_1d::<f64, _>(so..so + len))
            .map_err(io)?;
        b.dataset(name)
            .and_then(|d| d.write_slice(&v, doff..doff + len))
            .map_err(io)?;
    }
    let v = a
        .dataset("curves/iterations")
        .and_then(|d| d.read_slice_1d::<u32, _>(so..so + len))
        .map_err(io)?;
    b.dataset("curves/iterations")
        .and_then(|d| d.write_slice(&v, doff..doff + len))
        .map_err(io)?;
    let (so, cap, doff) = (
        sl.drop_offset[sr] as usize,
        sl.drop_capacity[sr] as usize,
        dl.drop_offset[dr] as usize,
    );
    for name in ["drops/strain", "drops/size"] {
        let v = a
            .dataset(name)
            .and_then(|d| d.read_slice_1d::<f64, _>(so..so + cap))
            .map_err(io)?;
        b.dataset(name)
            .and_then(|d| d.write_slice(&v, doff..doff + cap))
            .map_err(io)?;
    }
    let v = a
        .dataset("drops/step")
        .and_then(|d| d.read_slice_1d::<u32, _>(so..so + cap))
        .map_err(io)?;
    b.dataset("drops/step")
        .and_then(|d| d.write_slice(&v, doff..doff + cap))
        .map_err(io)?;
    if sl.record_snapshots {
        let v = a
            .dataset("snapshots/initial")
            .and_then(|d| d.read_slice::<f64, _, ndarray::Ix2>(s![sr, .., ..]))
            .map_err(io)?;
        b.dataset("snapshots/initial")
            .and_then(|d| d.write_slice(&v, s![dr, .., ..]))
            .map_err(io)?;
        let v = a
            .dataset("snapshots/positions")
            .and_then(|d| d.read_slice::<f64, _, ndarray::Ix3>(s![sr, .., .., ..]))
            .map_err(io)?;
        b.dataset("snapshots/positions")
            .and_then(|d| d.write_slice(&v, s![dr, .., .., ..]))
            .map_err(io)?;
        let v = a
            .dataset("snapshots/radius")
            .and_then(|d| d.read_slice_1d::<f64, _>(s![sr, ..]))
            .map_err(io)?;
        b.dataset("snapshots/radius")
            .and_then(|d| d.write_slice(&v, s![dr, ..]))
            .map_err(io)?;
    }
    copy1!("tasks/wall_seconds", f64);
    copy1!("tasks/attempts", u32);
    copy1!(
        "tasks/error",
        hdf5::types::FixedUnicode<{ super::schema::ERROR_BYTES }>
    );
    copy1!("tasks/status", u8);
    Ok(())
}
