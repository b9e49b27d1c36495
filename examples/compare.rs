//! `cargo run --release --example compare -- A.h5 B.h5`: are two sweep files' results
//! bit-identical? The same check as the test suite's (`store::compare::differing_datasets`:
//! every result dataset and the task table, not the wall times, attempt counts or creation time,
//! nor the unused stress-drop slots). Used by `scripts/slurm-test.sh`.
//!
//! Prints `identical` or the differing datasets. Exit status: 0 identical, 1 different, 2 a
//! file cannot be read or the arguments are wrong.

use memsweep::store::compare::differing_datasets;
use std::path::Path;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [a, b] = args.as_slice() else {
        eprintln!("usage: compare A.h5 B.h5");
        return ExitCode::from(2);
    };
    match differing_datasets(Path::new(a), Path::new(b)) {
        Ok(d) if d.is_empty() => {
            println!("identical: {a} {b}");
            ExitCode::SUCCESS
        }
        Ok(d) => {
            println!("differ: {a} {b}: {}", d.join(", "));
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("compare: {e}");
            ExitCode::from(2)
        }
    }
}
