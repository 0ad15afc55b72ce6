//! Test-only crate; the tests live beside this file.
