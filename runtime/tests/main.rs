//! All of this crate's integration tests in one binary (one link of the dependency tree
//! instead of one per file); each file is a module.

mod common;
mod execution;
mod pbvi;
mod pomdp;
mod sarsop;
mod solve;
mod validation;
