//! The grammar's decisions that users rely on, one test each.

use dsm_grammar::ast::{AxisDir, DeclKind, Item, ValueKind};
use dsm_grammar::parse;

fn first_value(src: &str) -> ValueKind {
    let file = parse(src).unwrap_or_else(|e| panic!("{src}: {e:?}"));
    match &file.items[0] {
        Item::Decl(d) => d.props[0].value.kind.clone(),
        Item::Import(_) | Item::Assembly(_) => panic!("expected a declaration"),
    }
}

fn unit_of(v: &ValueKind) -> Option<&str> {
    match v {
        ValueKind::Number { unit, .. } | ValueKind::List { unit, .. } => {
            unit.as_ref().map(|u| u.text.as_str())
        }
        _ => None,
    }
}

#[test]
fn a_unit_binds_to_its_number_on_the_same_line_only() {
    let v = first_value("tool t { time: 25 s }");
    assert_eq!(unit_of(&v), Some("s"));
    let file = parse("tool t {\n  p_success: 1.0\n  time: 25 s\n}").expect("parses");
    let Item::Decl(d) = &file.items[0] else {
        panic!()
    };
    assert_eq!(
        d.props.len(),
        2,
        "`time` on the next line is a key, not the unit of 1.0"
    );
    assert_eq!(unit_of(&d.props[0].value.kind), None);
    // On one line, a following `key:` is still a key.
    let file = parse("tool t { p_success: 1.0 time: 25 s }").expect("parses");
    let Item::Decl(d) = &file.items[0] else {
        panic!()
    };
    assert_eq!(d.props.len(), 2);
}

#[test]
fn compound_units_and_units_after_lists() {
    assert_eq!(
        unit_of(&first_value("tool t { speed: 50 mm/s }")),
        Some("mm/s")
    );
    assert_eq!(
        unit_of(&first_value("part p { at: [1, 2, 3] mm }")),
        Some("mm")
    );
    assert_eq!(unit_of(&first_value("part p { at: [1, 2, 3]\n }")), None);
}

#[test]
fn numbers_keep_their_text() {
    let ValueKind::Number { value, text, .. } =
        first_value("p q { x: -1.50e-3 }".replace("p q", "part q").as_str())
    else {
        panic!()
    };
    assert_eq!((value, text.as_str()), (-1.5e-3, "-1.50e-3"));
}

#[test]
fn directions_are_not_negative_numbers() {
    assert_eq!(
        first_value("part p { d: -z }"),
        ValueKind::Direction(AxisDir::NegZ)
    );
    assert!(matches!(
        first_value("part p { d: -2 }"),
        ValueKind::Number { .. }
    ));
    // `+xy` is no direction: it fails to parse rather than silently meaning +x.
    assert!(parse("part p { d: +xy }").is_err());
}

#[test]
fn strings_unescape() {
    assert_eq!(
        first_value(r#"product p { title: "a \"b\" \\ c" }"#),
        ValueKind::String("a \"b\" \\ c".into())
    );
}

#[test]
fn keywords_need_a_boundary() {
    // `parts` is not the keyword `part` followed by `s`.
    assert!(parse("parts x {}").is_err());
    let file = parse("part parts { kind: part }").expect("keywords are fine as names and values");
    let Item::Decl(d) = &file.items[0] else {
        panic!()
    };
    assert_eq!((d.kind, d.name.name.as_str()), (DeclKind::Part, "parts"));
}

#[test]
fn calls_take_positional_and_named_arguments() {
    let ValueKind::Call { callee, args } =
        first_value("condition c { effect: loosened(lid, with: housing, add: [+z]) }")
    else {
        panic!()
    };
    assert_eq!(callee.name, "loosened");
    let names: Vec<Option<&str>> = args
        .iter()
        .map(|a| a.name.as_ref().map(|n| n.name.as_str()))
        .collect();
    assert_eq!(names, [None, Some("with"), Some("add")]);
}

#[test]
fn comments_are_kept_for_the_formatter() {
    let file = parse("// a\npart p { // b\n  kind: x // c\n}\n// d").expect("parses");
    let texts: Vec<&str> = file.comments.iter().map(|c| c.text.as_str()).collect();
    assert_eq!(texts, ["// a", "// b", "// c", "// d"]);
}

#[test]
fn syntax_errors_say_what_was_expected() {
    let e = parse("part a {\n  shape box(size: [1, 2, 3] mm)\n}").expect_err("missing colon");
    assert_eq!(e.message, "expected `:`, found `box`");
    assert_eq!(&"part a {\n  shape box"[e.span.range()], "box");
    let e = parse("prat a {}").expect_err("misspelt keyword");
    assert_eq!(e.hint.as_deref(), Some("did you mean `part`?"));
}

#[test]
fn deep_nesting_is_an_error_not_a_crash() {
    let deep = format!(
        "part a {{ tags: {}{} }}",
        "[".repeat(100_000),
        "]".repeat(100_000)
    );
    assert!(parse(&deep).is_err());
}
