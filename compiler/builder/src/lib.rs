//! The POMDP graph stage: from a checked product, its psi and one robot system to the
//! precomputed graph the runtime's solvers read (format in `dsm_runtime::model::graph`).
//!
//! [`eol`] turns the model's EOL operators (Table I of the paper) into conditions on
//! hidden variables, [`build`] explores the reachable states breadth-first ([`lazy`]: only
//! those a planner's search expands), [`symmetry`] keeps one state per order of
//! interchangeable twin parts, `clearance` checks a tool's envelope (`reach:`) against
//! the parts present, and [`reach`] says why a target stays out of reach on a system (and
//! which tool cannot reach which part). Errors are
//! [`build::BuildError`].

pub mod build;
pub(crate) mod clearance;
pub mod eol;
pub mod lazy;
pub mod reach;
pub mod symmetry;

pub use build::{BuildError, GraphOptions, build};
