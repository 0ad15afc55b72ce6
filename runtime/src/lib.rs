//! The dsm runtime: what ships to a robot cell without the geometry stack.
//!
//! It owns the compiled graph format ([`graph`]), its exports ([`export`]) and the
//! Cassandra `.pomdp` reader and writer ([`pomdp`]); planners, the belief filter and the
//! execution engine follow (issues 5-6). Its one rule: it never depends on the compiler.

pub mod belief;
pub mod export;
pub mod graph;
pub mod interactive;
pub mod policy;
pub mod pomdp;
pub mod protocol;
pub mod session;
pub mod simulate;
pub mod solve;
pub mod timeline;
