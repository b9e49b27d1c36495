//! Sweeps: job files and their expansion into tasks (`job`), the MPI master/worker scheduler
//! with its local and shard modes (`scheduler`), and progress reporting (`progress`).

pub mod job;
pub mod progress;
pub mod scheduler;

pub use job::{Job, LoadedJob};
