//! Growing a study: a job that extends the job of an existing file under the same config (more
//! seeds, amplitudes or ξ values) gets a new file laid out for the larger job, with every
//! finished row of the old file copied into the row of the same task. A task's identity is its
//! parameters (protocol, ξ, amplitude, seed, job seed), not its row or id; a task's result
//! depends only on them and the config (§10), so the grown file, once its new tasks are run,
//! equals a fresh sweep of the larger job dataset for dataset (tested). Every carried row is
//! verified against its checksums as it is copied. The old file is moved aside, never deleted.

use super::merge::write_rows;
use super::schema::{Layout, Provenance, Status};
use super::{StoreError, SweepFile};
use crate::task::Task;
use std::path::Path;

/// A task's identity: its parameters, bit for bit.
pub fn identity(t: &Task) -> (u8, u64, u64, u64, u64) {
    (
        super::schema::protocol_code(t.protocol),
        t.xi.map_or(u64::MAX, f64::to_bits),
        t.amplitude.to_bits(),
        t.seed,
        t.job_seed,
    )
}

/// The rows of `old` that hold work (done or failed) and their rows in `new`, except the rows
/// in `skip` (damaged rows to rerun); an error naming how many finished tasks the new job lacks
/// (growing must not drop finished work).
pub fn carried_rows(
    old: &SweepFile,
    new: &Layout,
    skip: &std::collections::HashSet<usize>,
) -> Result<Vec<(usize, usize)>, String> {
    let index: std::collections::HashMap<_, usize> = new
        .tasks
        .iter()
        .enumerate()
        .map(|(r, t)| (identity(t), r))
        .collect();
    let status = old.statuses().map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    let mut missing = Vec::new();
    for (r, t) in old.layout.tasks.iter().enumerate() {
        if !matches!(status[r], Status::Done | Status::Failed) || skip.contains(&r) {
            continue;
        }
        match index.get(&identity(t)) {
            Some(&nr) if new.k[nr] == old.layout.k[r] => out.push((r, nr)),
            _ => missing.push(format!("{} of the file", t.label())),
        }
    }
    if !missing.is_empty() {
        return Err(format!(
            "{} finished task(s) of the file are not tasks of this job (e.g. {}): growing would drop them",
            missing.len(),
            missing[0]
        ));
    }
    Ok(out)
}

/// Writes the grown file at `tmp`: the layout of the larger job, the finished rows of `old`
/// copied into theirs. Returns the number of rows carried over.
pub fn grow(
    old: SweepFile,
    rows: &[(usize, usize)],
    tmp: &Path,
    layout: Layout,
    provenance: Provenance,
) -> Result<usize, StoreError> {
    let pairs: Vec<(usize, usize, usize)> = rows.iter().map(|&(r, nr)| (0, r, nr)).collect();
    write_rows(&[old], &pairs, tmp, layout, provenance)
}
