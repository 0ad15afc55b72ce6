//! `dsmc fmt` keeps meaning and is idempotent, on every example and bad input that parses.

use crate::common;

use common::{dsm_files, root, shape_of};

fn formattable() -> Vec<(String, String)> {
    let mut out = vec![];
    for dir in ["examples", "tests/bad", "tests/fmt"] {
        for path in dsm_files(dir) {
            let text = std::fs::read_to_string(root().join(&path)).expect("readable");
            if dsm_grammar::parse(&text).is_ok() {
                out.push((path.display().to_string(), text));
            }
        }
    }
    assert!(
        out.len() > 20,
        "expected the examples and test inputs, found {}",
        out.len()
    );
    out
}

#[test]
fn formatting_preserves_the_tree_and_is_idempotent() {
    for (name, text) in formattable() {
        let ast = dsm_grammar::parse(&text).expect("parses");
        let once = dsm_grammar::format::format(&ast, &text);
        let ast2 = dsm_grammar::parse(&once)
            .unwrap_or_else(|e| panic!("{name}: formatted text does not parse: {e:?}\n{once}"));
        assert_eq!(
            shape_of(&ast),
            shape_of(&ast2),
            "{name}: formatting changed the tree"
        );
        let comments = |a: &dsm_grammar::ast::SourceFile| {
            a.comments
                .iter()
                .map(|c| c.text.clone())
                .collect::<Vec<_>>()
        };
        assert_eq!(
            comments(&ast),
            comments(&ast2),
            "{name}: formatting lost or reordered comments"
        );
        let twice = dsm_grammar::format::format(&ast2, &once);
        assert_eq!(once, twice, "{name}: formatting is not idempotent");
    }
}

#[test]
fn examples_are_in_canonical_form() {
    for path in dsm_files("examples") {
        let text = std::fs::read_to_string(root().join(&path)).expect("readable");
        let ast = dsm_grammar::parse(&text).expect("examples parse");
        assert_eq!(
            dsm_grammar::format::format(&ast, &text),
            text,
            "{} is not formatted",
            path.display()
        );
    }
}

#[test]
fn messy_input_formats_as_snapshotted() {
    insta::glob!("fmt/*.dsm", |path| {
        let text = std::fs::read_to_string(path).expect("readable");
        let ast = dsm_grammar::parse(&text).expect("fmt inputs parse");
        insta::assert_snapshot!(dsm_grammar::format::format(&ast, &text));
    });
}
