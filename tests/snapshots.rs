//! Snapshot tests over every example and every bad input: a new file is a new test.
//!
//! Examples snapshot their resolved model (and must check clean); bad inputs snapshot the
//! diagnostics exactly as a user sees them, and as editors receive them (JSON).

use crate::common;
use dsm_frontend::diagnostic::{render, to_json};

use common::{Rooted, relative};
use std::path::Path;

fn check(path: &Path) -> dsm_frontend::Checked {
    dsm_frontend::check(&relative(path), &Rooted::new())
}

#[test]
fn examples_resolve_cleanly() {
    insta::glob!("..", "{examples,tests/good}/*.dsm", |path| {
        let checked = check(path);
        let rendered = render(&checked.diagnostics(), &checked.db, false);
        assert!(
            !checked.has_errors(),
            "{} does not check:\n{rendered}",
            path.display()
        );
        let model = checked
            .model
            .as_ref()
            .expect("a model when there are no errors");
        insta::assert_snapshot!(serde_json::to_string_pretty(model).expect("serialisable"));
    });
}

#[test]
fn bad_inputs_are_diagnosed() {
    insta::glob!("bad/*.dsm", |path| {
        let checked = check(path);
        let diags = checked.diagnostics();
        assert!(!diags.is_empty(), "{} gives no diagnostic", path.display());
        let json: Vec<_> = diags.iter().map(|d| to_json(d, &checked.db)).collect();
        let text = format!(
            "{}\n--- json ---\n{}",
            render(&diags, &checked.db, false),
            serde_json::to_string_pretty(&json).expect("serialisable")
        );
        insta::assert_snapshot!(text);
    });
}
