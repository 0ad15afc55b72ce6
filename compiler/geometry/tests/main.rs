//! All of this crate's integration tests in one binary (one link of the dependency tree
//! instead of one per file); each file is a module.

mod erosion;
mod placement;
mod psi;
mod real_cad;
mod step_fixture;
mod tenons;
