//! The VS Code extension's tests: the TextMate grammar against annotated `.dsm` files
//! (`vscode-tmgrammar-test`, failing on a wrong scope) and the `.vsix` build. They need
//! the npm tooling that `.ci/run` installs (`npm ci` in editors/vscode); without it they
//! fail, saying what to install: a check that cannot run is not a pass.

use std::path::Path;
use std::process::Command;

fn npm(args: &[&str]) -> std::process::Output {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../editors/vscode");
    assert!(
        dir.join("node_modules/.bin/vscode-tmgrammar-test").exists(),
        "the editor tests cannot run: install Node.js and npm, then run `npm ci` in editors/vscode (as .ci/run does)"
    );
    Command::new("npm")
        .args(args)
        .current_dir(&dir)
        .output()
        .unwrap_or_else(|e| {
            panic!("the editor tests cannot run npm ({e}): install Node.js and npm")
        })
}

#[test]
fn the_textmate_grammar_gives_every_token_its_scope() {
    let out = npm(&["test", "--silent"]);
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_extension_packages_into_a_vsix() {
    let out = npm(&["run", "package", "--silent"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let vsix = Path::new(env!("CARGO_MANIFEST_DIR")).join("../editors/vscode/dsm.vsix");
    assert!(
        vsix.metadata().is_ok_and(|m| m.len() > 10_000),
        "dsm.vsix built"
    );
}

/// The extension ships under the workspace's licence: package.json's `license` is the
/// root Cargo.toml's, and its LICENSE holds the text of each licence the expression names.
#[test]
fn the_extension_is_licensed_like_the_workspace() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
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
