//! No input, however broken, makes the checker or the formatter panic: many mutated copies
//! of every example go through `check` (and `format`, when they parse), and every
//! diagnostic must point inside the text it names.

use crate::common;

use common::{Rooted, dsm_files, root};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Fragments that break things in interesting ways.
const TOKENS: &[&str] = &[
    "{",
    "}",
    "[",
    "]",
    "(",
    ")",
    ":",
    ",",
    "\"",
    "//",
    "\n",
    " ",
    "mm",
    "mm/s",
    "s",
    "deg",
    "-",
    "+z",
    "1e999",
    "-0",
    "0.5",
    "1.5",
    "part",
    "tool",
    "import",
    "any",
    "kind(",
    "stuck(",
    "with:",
    "é",
    "\u{1F600}",
    "\\",
    "\t",
    "\r\n",
    "product p { targets: [x] }",
    "import \"motor_one_lid.dsm\"",
];

fn mutate(rng: &mut fastrand::Rng, text: &str) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    for _ in 0..rng.usize(1..4) {
        let len = chars.len().max(1);
        let at = rng.usize(0..len).min(chars.len());
        match rng.u8(0..5) {
            0 => {
                let end = (at + rng.usize(1..40)).min(chars.len());
                chars.drain(at..end);
            }
            1 => {
                let tok = TOKENS[rng.usize(0..TOKENS.len())];
                chars.splice(at..at, tok.chars());
            }
            2 => {
                let end = (at + rng.usize(1..80)).min(chars.len());
                let copy: Vec<char> = chars[at..end].to_vec();
                let to = rng.usize(0..=chars.len());
                chars.splice(to..to, copy);
            }
            3 => chars.truncate(at),
            _ => {
                if at < chars.len() {
                    chars[at] = char::from(rng.u8(b' '..b'~'));
                }
            }
        }
    }
    chars.into_iter().collect()
}

fn check_one(path: &std::path::Path, text: String) -> Result<(), String> {
    let provider = Rooted {
        root: root(),
        overlay: Some((path.to_path_buf(), text.clone())),
    };
    let checked = dsm_frontend::check(path, &provider);
    let diags = checked.diagnostics();
    for d in &diags {
        for l in d.primary.iter().chain(&d.secondary) {
            let t = &checked.db.get(l.loc.file).text;
            let (s, e) = (l.loc.span.start as usize, l.loc.span.end as usize);
            if s > e || e > t.len() || !t.is_char_boundary(s) || !t.is_char_boundary(e) {
                return Err(format!(
                    "diagnostic `{}` has span {s}..{e} outside its text",
                    d.message
                ));
            }
        }
        if d.is_error() && d.primary.is_none() && d.code != "unreadable-file" {
            return Err(format!("diagnostic `{}` has no location", d.message));
        }
    }
    let _ = dsm_frontend::diagnostic::render(&diags, &checked.db, false);
    if checked.has_errors() == checked.model.is_some() {
        return Err("a model must come exactly when there is no error".into());
    }
    if let Ok(ast) = dsm_grammar::parse(&text) {
        let once = dsm_grammar::format::format(&ast, &text);
        let again = dsm_grammar::parse(&once)
            .map_err(|e| format!("formatted text does not parse: {e:?}"))?;
        if dsm_grammar::format::format(&again, &once) != once {
            return Err("formatting is not idempotent".into());
        }
    }
    Ok(())
}

#[test]
fn mutated_examples_never_panic() {
    let mut rng = fastrand::Rng::with_seed(0xD15A55E);
    let mut cases = 0;
    for path in dsm_files("examples") {
        let text = std::fs::read_to_string(root().join(&path)).expect("readable");
        for i in 0..400 {
            let mutated = mutate(&mut rng, &text);
            let outcome = catch_unwind(AssertUnwindSafe(|| check_one(&path, mutated.clone())));
            match outcome {
                Ok(Ok(())) => {}
                Ok(Err(msg)) => panic!(
                    "{} mutation {i}: {msg}\n--- input ---\n{mutated}",
                    path.display()
                ),
                Err(_) => panic!(
                    "{} mutation {i} panicked\n--- input ---\n{mutated}",
                    path.display()
                ),
            }
            cases += 1;
        }
    }
    assert!(cases >= 1600);
}
