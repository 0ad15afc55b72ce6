//! The VS Code extension against the npm tools that check it: `vscode-tmgrammar-test` and
//! `vscode-tmgrammar-snap` (the TextMate grammar's scopes) and `vsce` (the `.vsix`).
//!
//! What those tools said is recorded in `tests/reference/` (tests/reference/README.md: the
//! versions and the command that regenerates it), and the first tests here compare it with
//! what dsm computes, with Rust alone: every token the language server classifies
//! (`semantic_tokens`) in the example specs must have a TextMate scope of the same class in
//! the grammar's recorded snapshot of that file, and the recorded `.vsix` listing must hold
//! every file the extension's package.json names.
//!
//! The live checks run the tools themselves; they are ignored by default (`.ci/run` runs
//! them with `--include-ignored`) and fail, saying what to install, when Node, npm or the
//! extension's npm packages are missing: a check that cannot run is not a pass. With
//! `DSM_UPDATE_REFERENCE=1` they rewrite the recorded output.

use crate::common::{Rooted, dsm_files, root};
use dsm_frontend::highlight::TokenKind;
use dsm_frontend::ide::Analysis;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

const INSTALL: &str = "the editor tests cannot run: install Node.js and npm, then run `npm ci` in editors/vscode (as .ci/run does)";

fn extension() -> PathBuf {
    root().join("editors/vscode")
}

fn reference() -> PathBuf {
    root().join("tests/reference")
}

fn updating() -> bool {
    std::env::var_os("DSM_UPDATE_REFERENCE").is_some()
}

/// The recorded scopes of one file: per line, the columns of each token (in bytes) and its
/// scopes, outermost first, as `vscode-tmgrammar-snap` writes them (`>` a source line, `#`
/// carets under a token and its scopes).
struct Snapshot {
    lines: Vec<String>,
    tokens: Vec<Vec<(usize, usize, Vec<String>)>>,
}

fn parse_snapshot(text: &str) -> Snapshot {
    let mut s = Snapshot {
        lines: vec![],
        tokens: vec![],
    };
    for line in text.lines() {
        if let Some(src) = line.strip_prefix('>') {
            s.lines.push(src.to_string());
            s.tokens.push(vec![]);
        } else if let Some(marks) = line.strip_prefix('#') {
            let start = marks.find('^').expect("carets");
            let end = start
                + marks[start..]
                    .find(|c| c != '^')
                    .unwrap_or(marks.len() - start);
            let scopes = marks[end..].split_whitespace().map(String::from).collect();
            s.tokens
                .last_mut()
                .expect("a source line first")
                .push((start, end, scopes));
        }
    }
    s
}

/// The TextMate scopes a language server token may have: the grammar's class of the same
/// thing. The grammar cannot tell a name from a word of the language (`kind: lid`): both are
/// references there, which the server's tokens exist to refine.
fn scopes_for(kind: TokenKind, declaration: bool) -> &'static [&'static str] {
    match kind {
        TokenKind::Keyword => &["keyword.control.", "storage.type.declaration."],
        TokenKind::Name(_) if declaration => &["entity.name.type."],
        TokenKind::Name(_) => &["variable.other.reference.", "variable.other.property."],
        TokenKind::Property | TokenKind::Parameter => &["variable.other.property."],
        TokenKind::String => &["string.quoted.double."],
        TokenKind::Number => &["constant.numeric."],
        TokenKind::Unit => &["keyword.other.unit."],
        TokenKind::Word => &["variable.other.reference.", "constant.language."],
        TokenKind::Call => &["entity.name.function."],
        TokenKind::Comment => &["comment.line."],
    }
}

/// The examples whose grammar snapshots are recorded, by file name.
fn examples() -> Vec<PathBuf> {
    dsm_files("examples")
}

fn snapshot_path(example: &Path) -> PathBuf {
    let name = example.file_name().expect("a file").to_string_lossy();
    reference().join(format!("textmate/{name}.snap"))
}

#[test]
fn the_textmate_grammar_agrees_with_the_language_server_on_the_examples() {
    let examples = examples();
    assert!(examples.len() >= 5, "{examples:?}");
    let provider = Rooted::new();
    let mut checked = 0;
    for example in examples {
        let shown = example.display();
        let path = snapshot_path(&example);
        let snap = parse_snapshot(&std::fs::read_to_string(&path).unwrap_or_else(|e| {
            panic!(
                "{}: {e} (record it: tests/reference/README.md)",
                path.display()
            )
        }));
        let text = std::fs::read_to_string(root().join(&example)).expect("example");
        assert_eq!(
            snap.lines,
            text.split('\n').collect::<Vec<_>>(),
            "{shown} changed since its TextMate snapshot was recorded: regenerate it (tests/reference/README.md)"
        );
        let analysis = Analysis::new(&example, &provider);
        let file = analysis.file(&example).expect("loaded");
        let tokens = analysis.semantic_tokens(file).expect("parses");
        let starts: Vec<usize> = std::iter::once(0)
            .chain(text.match_indices('\n').map(|(i, _)| i + 1))
            .collect();
        for t in tokens {
            let (start, end) = (t.span.start as usize, t.span.end as usize);
            let line = starts.partition_point(|&s| s <= start) - 1;
            let (from, to) = (start - starts[line], end - starts[line]);
            let word = &text[start..end];
            let want = scopes_for(t.kind, t.declaration);
            // Every recorded token the server's token overlaps has a scope of its class.
            let covering: Vec<&(usize, usize, Vec<String>)> = snap.tokens[line]
                .iter()
                .filter(|(s, e, _)| *s < to && *e > from)
                .collect();
            assert!(
                !covering.is_empty(),
                "{shown}:{}: no recorded scope for `{word}`",
                line + 1
            );
            for (s, e, scopes) in covering {
                assert!(
                    scopes
                        .iter()
                        .any(|sc| want.iter().any(|w| sc.starts_with(w))),
                    "{shown}:{}: the server calls `{word}` {:?}, the grammar scopes `{}` {scopes:?}",
                    line + 1,
                    t.kind,
                    &snap.lines[line][*s..*e]
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 500, "{checked} tokens compared");
}

/// The recorded `vsce ls`: the files `npm run package` puts in the `.vsix`.
fn packaged() -> Vec<String> {
    std::fs::read_to_string(reference().join("vsce-ls.txt"))
        .expect("tests/reference/vsce-ls.txt")
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(String::from)
        .collect()
}

#[test]
fn the_recorded_vsix_holds_every_file_the_extension_names() {
    let files = packaged();
    let package: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(extension().join("package.json")).expect("package.json"),
    )
    .expect("package.json is JSON");
    let own: BTreeSet<&str> = files
        .iter()
        .map(String::as_str)
        .filter(|f| !f.starts_with("node_modules/"))
        .collect();
    for f in &own {
        assert!(
            extension().join(f).is_file(),
            "the recorded .vsix holds {f}, which editors/vscode no longer has: regenerate tests/reference/vsce-ls.txt"
        );
    }
    let c = &package["contributes"];
    let mut named = vec![
        "package.json".to_string(),
        "LICENSE".to_string(),
        package["main"].as_str().expect("main").to_string(),
    ];
    named.extend(
        c["grammars"]
            .as_array()
            .into_iter()
            .flatten()
            .chain(c["languages"].as_array().into_iter().flatten())
            .filter_map(|x| x["path"].as_str().or(x["configuration"].as_str()))
            .map(String::from),
    );
    for n in &named {
        let n = n.trim_start_matches("./");
        assert!(own.contains(n), "the .vsix lacks {n}: {own:?}");
    }
    assert!(named.len() >= 5, "{named:?}");
    // The runtime dependencies ship inside it; the dev tools do not.
    for dep in package["dependencies"]
        .as_object()
        .expect("dependencies")
        .keys()
    {
        let prefix = format!("node_modules/{dep}/");
        assert!(
            files.iter().any(|f| f.starts_with(&prefix)),
            "the .vsix lacks {dep}"
        );
    }
    for dev in package["devDependencies"]
        .as_object()
        .expect("devDependencies")
        .keys()
    {
        let prefix = format!("node_modules/{dev}/");
        assert!(
            !files.iter().any(|f| f.starts_with(&prefix)),
            "the .vsix ships the dev tool {dev}"
        );
    }
    assert!(
        !files.iter().any(|f| f.starts_with("tests/")),
        "test files packed"
    );
}

fn npx(args: &[&str], dir: &Path) -> std::process::Output {
    assert!(
        extension()
            .join("node_modules/.bin/vscode-tmgrammar-test")
            .exists(),
        "{INSTALL}"
    );
    let out = Command::new("npm")
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap_or_else(|e| panic!("{INSTALL} (npm: {e})"));
    assert!(
        out.status.success(),
        "npm {args:?}: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
#[ignore = "needs node and npm: cd editors/vscode && npm ci"]
fn the_textmate_grammar_gives_every_token_its_scope() {
    npx(&["test", "--silent"], &extension());
}

/// The grammar's scopes of the examples today are the recorded ones (or are recorded).
#[test]
#[ignore = "needs node and npm: cd editors/vscode && npm ci"]
fn the_recorded_textmate_snapshots_are_the_grammar_s() {
    let dir = std::env::temp_dir().join(format!("dsm-tmsnap-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp");
    for e in examples() {
        std::fs::copy(root().join(&e), dir.join(e.file_name().expect("name"))).expect("copy");
    }
    let grammar = extension().join("syntaxes/dsm.tmLanguage.json");
    let glob = format!("{}/*.dsm", dir.display());
    let args = [
        "exec",
        "--",
        "vscode-tmgrammar-snap",
        "-u",
        "-s",
        "source.dsm",
        "-g",
        grammar.to_str().expect("utf-8 path"),
        &glob,
    ];
    npx(&args, &extension());
    for e in examples() {
        let name = e.file_name().expect("name").to_string_lossy().to_string();
        let live = std::fs::read_to_string(dir.join(format!("{name}.snap"))).expect("snapshot");
        let path = snapshot_path(&e);
        if updating() {
            std::fs::create_dir_all(path.parent().expect("dir")).expect("dir");
            std::fs::write(&path, &live).expect("records");
        } else {
            let recorded = std::fs::read_to_string(&path).unwrap_or_default();
            assert!(
                live == recorded,
                "{name}: the grammar's scopes differ from {}; if intended, regenerate (tests/reference/README.md) and review the diff",
                path.display()
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
#[ignore = "needs node and npm: cd editors/vscode && npm ci"]
fn the_extension_packages_into_a_vsix_as_recorded() {
    npx(&["run", "package", "--silent"], &extension());
    let vsix = extension().join("dsm.vsix");
    assert!(
        vsix.metadata().is_ok_and(|m| m.len() > 10_000),
        "dsm.vsix built"
    );
    let out = npx(&["exec", "--", "vsce", "ls"], &extension());
    // `vsce ls` lists in directory-reading order, which differs between file systems.
    let mut live: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(String::from)
        .collect();
    live.sort();
    if updating() {
        let header = "# `npx vsce ls` in editors/vscode: the files of the .vsix (tests/reference/README.md)\n";
        std::fs::write(
            reference().join("vsce-ls.txt"),
            format!("{header}{}\n", live.join("\n")),
        )
        .expect("records");
    } else {
        let mut recorded = packaged();
        recorded.sort();
        assert_eq!(
            live, recorded,
            "the .vsix's files differ from tests/reference/vsce-ls.txt; if intended, regenerate (tests/reference/README.md)"
        );
    }
}

/// The extension ships under the workspace's licence: package.json's `license` is the
/// root Cargo.toml's, and its LICENSE holds the text of each licence the expression names.
#[test]
fn the_extension_is_licensed_like_the_workspace() {
    let root = root();
    let read = |rel: &str| {
        std::fs::read_to_string(root.join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
    };
    let cargo = read("Cargo.toml");
    let license = cargo
        .lines()
        .find_map(|l| l.strip_prefix("license = "))
        .map(|v| v.trim().trim_matches('"').to_string())
        .expect("the workspace's licence");
    let package: serde_json::Value =
        serde_json::from_str(&read("editors/vscode/package.json")).expect("package.json");
    assert_eq!(package["license"], serde_json::json!(license));
    let text = read("editors/vscode/LICENSE");
    assert_eq!(
        license, "MIT OR Apache-2.0",
        "the texts below are these two"
    );
    assert!(text.contains("Permission is hereby granted, free of charge"));
    assert!(text.contains("Apache License\n                        Version 2.0, January 2004"));
    assert!(text.contains("END OF TERMS AND CONDITIONS"));
}
