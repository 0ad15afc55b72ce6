//! The dsm runtime: what ships to a robot cell without the geometry stack.
//!
//! It will hold the compiled graph format, the planners, the belief filter and the
//! execution engine (issues 4-6). Its one rule: it never depends on the compiler.
