//! The model (docs/physics.md §1–§3): particles in a Lees-Edwards box, the Hertzian pair law, the
//! neighbor lists and the force/energy/virial evaluation built on them.

pub mod forces;
pub mod hessian;
pub mod neighbors;
pub mod packing;
pub mod potential;
pub mod snapshot;
pub mod structure;
pub mod sums;
pub mod xyz;

pub use forces::{Contact, Evaluation, ForceField};
pub use neighbors::NeighborList;
pub use packing::{box_length, min_image, Packing, LARGE_RADIUS, SMALL_RADIUS};
pub use potential::Potential;
