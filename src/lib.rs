//! memsweep: oscillatory driving of dense bidisperse Hertzian disk packings, by global shear (AQS)
//! or by a frozen, spatially correlated random displacement field (AQRD), and the sweep machinery
//! that runs thousands of such tasks over MPI into one HDF5 file.
//!
//! The physics is specified in docs/physics.md (cited as §N in doc comments). Data flows one way:
//! `config` → `task` → `simulate` (built from `model`, `minimize`, `drive`, `measure`) →
//! `sweep`/`store` → `report`. Physics modules never import `sweep`, `store` or `mpi`.

// Numerical kernels index several parallel arrays (positions, forces, pattern) with one index;
// iterator chains over zipped slices would hide that structure.
#![allow(clippy::needless_range_loop)]

mod avx2;
pub mod commands;
pub mod config;
pub mod drive;
pub mod error;
pub mod input;
pub mod measure;
pub mod minimize;
pub mod model;
pub mod report;
pub mod rng;
pub mod simulate;
pub mod store;
pub mod sweep;
pub mod task;

pub use config::Config;
pub use error::{InputError, SimError};
pub use simulate::{simulate, TaskResult};
pub use task::{Protocol, Task};

/// The crate version, recorded as provenance in every output file.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The git commit the binary was built from (or "unknown" outside a git checkout), recorded as
/// provenance in every output file.
pub const GIT_COMMIT: &str = env!("MEMSWEEP_GIT_COMMIT");
