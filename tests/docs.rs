//! The documentation's examples are real: the complete example of docs/language.md checks,
//! with no file it names missing (its shell commands are run by
//! compiler/cli/tests/doc_commands.rs).

use crate::common;

use dsm_frontend::source::MemProvider;

#[test]
fn the_language_reference_example_checks_cleanly() {
    let doc =
        std::fs::read_to_string(common::root().join("docs/language.md")).expect("docs/language.md");
    let start = doc.find("```dsm\n").expect("a ```dsm block") + 7;
    let end = start + doc[start..].find("```").expect("closed block");
    let cells = std::fs::read_to_string(common::root().join("examples/cells.dsm")).expect("cells");
    let provider = MemProvider::default()
        .with("docs/motor.dsm", &doc[start..end])
        .with("docs/cells.dsm", cells);
    let checked = dsm_frontend::check(std::path::Path::new("docs/motor.dsm"), &provider);
    let rendered = dsm_frontend::diagnostic::render(&checked.diagnostics(), &checked.db, false);
    assert!(checked.errors.is_empty(), "{rendered}");
    let model = checked.model.expect("a model");
    assert_eq!(
        model.product.as_ref().map(|p| p.name.as_str()),
        Some("motor")
    );
    assert_eq!(
        model.priors(model.scenarios.iter().find(|s| s.name == "IV")),
        [0.3, 0.02]
    );
}
