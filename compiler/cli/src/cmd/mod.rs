//! One module per subcommand, each owning its `Args` (parsed by clap as they are) and its
//! `run`; `common` holds what several of them share.

pub mod analyze;
pub mod assign;
pub mod bench;
pub mod check;
pub mod common;
pub mod compile;
pub mod experiment;
pub mod explain;
pub mod export;
pub mod fmt;
pub mod lsp;
pub mod psi;
pub mod run;
pub mod simulate;
pub mod solve;
