//! `memsweep merge out.*.h5 -o out.h5`: merges the shard files of one job (see `store::merge`).

use super::{check_output, utc_now, CommandError};
use std::path::{Path, PathBuf};

/// Arguments of `memsweep merge`.
#[derive(Debug, Clone, clap::Args)]
pub struct MergeArgs {
    /// Shard files (all K of them).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output file (must not exist).
    #[arg(short, long)]
    pub output: PathBuf,
}

/// `memsweep merge`: merges and says how many tasks from how many files.
pub fn cli(args: &MergeArgs) -> Result<(), CommandError> {
    let n = merge(&args.inputs, &args.output)?;
    println!(
        "merged {} tasks from {} shards into {}",
        n,
        args.inputs.len(),
        args.output.display()
    );
    Ok(())
}

pub fn merge(inputs: &[PathBuf], output: &Path) -> Result<usize, CommandError> {
    check_output(output, None, "memsweep merge")?;
    let _lock = super::lock_output(output, "memsweep merge")?;
    let refs: Vec<&Path> = inputs.iter().map(|p| p.as_path()).collect();
    Ok(crate::store::merge::merge(&refs, output, utc_now())?)
}
