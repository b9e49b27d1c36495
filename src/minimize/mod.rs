//! Energy minimization (docs/physics.md §5): FIRE 2.0 with an optional constraint direction (the AQRD
//! pattern, §7), returning a typed termination and its statistics; the Newton polish; and the
//! branch continuation of elastic steps with the stability certificate of a state (§12).

pub mod branch;
pub mod fire;
pub mod newton;

pub use crate::error::Termination;
pub use branch::BranchFactor;
pub use fire::{Fire, FireParams, FireStats};
