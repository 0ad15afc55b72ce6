//! The dsm runtime: what ships to a robot cell without the geometry stack.
//!
//! Modules build on each other in one direction, lowest first: [`model`] (the graph
//! format, action keys, knowledge, observer models, limits); [`pomdp`] (flat models),
//! [`belief`] (the filter) and [`export`]; [`solve`] (the planning algorithms); [`policy`]
//! (policy files and their executor); [`simulate`] and [`explain`] (why a plan and a
//! policy are what they are); [`planner`] (one interface over the
//! planners, evaluating by simulation where needed); [`session`]; and [`protocol`],
//! [`interactive`] and [`timeline`] on top. Its one rule: it never depends on the compiler.

pub mod belief;
pub mod explain;
pub mod export;
pub mod interactive;
pub mod model;
pub mod planner;
pub mod policy;
pub mod pomdp;
pub mod protocol;
pub mod session;
pub mod simulate;
pub mod solve;
pub mod timeline;
