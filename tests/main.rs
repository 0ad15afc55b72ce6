//! All of this crate's integration tests in one binary (one link of the dependency tree
//! instead of one per file); each file is a module.

mod architecture;
mod common;
mod docs;
mod editors;
mod format;
mod robustness;
mod snapshots;
