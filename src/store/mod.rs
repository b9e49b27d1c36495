//! The HDF5 store: one file per sweep (or per shard, merged later; a `memsweep run` file is a
//! one-task sweep file). Every dataset is created up front (sizes follow from the job), the file
//! is flushed, then each task's rows are written independently as it finishes, its status flag
//! last. See `schema` for the layout and README.md ("Output files") for the documentation.

pub mod compare;
pub mod file;
pub mod grow;
pub mod lock;
pub mod merge;
pub mod schema;
pub mod validate;

pub use file::{StoreError, SweepFile};
pub use schema::{Layout, Provenance, Status};
