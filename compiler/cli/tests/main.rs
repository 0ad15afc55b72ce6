//! All of this crate's integration tests in one binary (one link of the dependency tree
//! instead of one per file); each file is a module.

mod cli;
mod common;
mod doc_commands;
mod experiment;
mod explain;
mod flat;
mod graph;
mod inspection;
mod lsp;
mod modelling;
mod on_demand;
mod planners;
mod reach;
mod reference;
mod runtime;
mod sarsop;
mod scale;
mod selection;
mod symmetry;
mod threads;
mod uncertainty;
