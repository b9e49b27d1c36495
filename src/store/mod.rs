//! The HDF5 store: one file per sweep (or per shard, merged later; a `memsweep run` file is a
//! one-task sweep file). Every dataset is created up front (sizes follow from the job), the file
//! is flushed, then each task's rows are written independently as it finishes, its checksum row
//! next and its status flag last; every reader verifies the finished rows against their
//! checksums. See `schema` for the layout and the checksums, and docs/file-format.md and
//! docs/reliability.md for the documentation.

pub mod compare;
mod create;
pub mod error;
pub mod file;
pub mod grow;
pub mod lock;
pub mod merge;
mod open;
pub mod schema;
pub mod validate;
pub mod verify;

pub use error::StoreError;
pub use file::SweepFile;
pub use schema::{Layout, Provenance, Status};
