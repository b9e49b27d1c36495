//! Observables (docs/physics.md §9): contact structure and rattlers, exact and finite-difference
//! moduli, κ and the pattern variance 𝔉, loop measures (σmax, γ₀, I), memory (MSD) and stress
//! drops.

pub mod drops;
pub mod fd;
pub mod loops;
pub mod memory;
pub mod moduli;
/// Contact structure and rattlers live with the model; re-exported here for the observables.
pub mod structure {
    pub use crate::model::structure::*;
}
