//! Any bytes through the whole front end: parse, resolve, check, render, format.
#![no_main]

use dsm_frontend::source::MemProvider;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let provider = MemProvider::default()
        .with("fuzz.dsm", text)
        .with("cells.dsm", include_str!("../../examples/cells.dsm"));
    let checked = dsm_frontend::check(std::path::Path::new("fuzz.dsm"), &provider);
    let _ = dsm_frontend::diagnostic::render(&checked.diagnostics(), &checked.db, false);
    if let Ok(ast) = dsm_grammar::parse(text) {
        let once = dsm_grammar::format::format(&ast, text);
        let again = dsm_grammar::parse(&once).expect("formatted text parses");
        assert_eq!(dsm_grammar::format::format(&again, &once), once, "format is idempotent");
    }
});
