//! Energy minimization (PHYSICS.md §5): FIRE 2.0 with an optional constraint direction (the AQRD
//! pattern, §7), returning a typed termination and its statistics.

pub mod fire;
pub mod newton;

pub use crate::error::Termination;
pub use fire::{Fire, FireParams, FireStats};
