//! The `.dsm` language's syntax: grammar, typed AST with owned spans, and formatter.
//!
//! Parsing returns either the whole tree or the first syntax error, located and explained
//! (pest has no error recovery; one good message beats many poor ones). The crate knows
//! nothing of files, names or units: that is the compiler's job.

pub mod ast;
pub mod format;
mod parse;
pub mod span;

pub use parse::{ParseError, parse};
pub use span::Span;
