//! `memsweep merge out.*.h5 -o out.h5`: merges the shard files of one job (see `store::merge`).

use super::{check_output, utc_now, CommandError};
use std::path::{Path, PathBuf};

pub fn merge(inputs: &[PathBuf], output: &Path) -> Result<usize, CommandError> {
    check_output(output, None, "memsweep merge")?;
    let _lock = super::lock_output(output, "memsweep merge")?;
    let refs: Vec<&Path> = inputs.iter().map(|p| p.as_path()).collect();
    Ok(crate::store::merge::merge(&refs, output, utc_now())?)
}
