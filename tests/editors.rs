//! The VS Code extension's tests: the TextMate grammar against annotated `.dsm` files
//! (`vscode-tmgrammar-test`, failing on a wrong scope) and the `.vsix` build. They need
//! the npm tooling that `.ci/run` installs (`npm ci` in editors/vscode); without it they
//! are skipped with a message.

use std::path::Path;
use std::process::Command;

fn npm(args: &[&str]) -> Option<std::process::Output> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../editors/vscode");
    if !dir.join("node_modules/.bin/vscode-tmgrammar-test").exists() {
        eprintln!("skipped: run `npm ci` in editors/vscode (needs Node.js and the npm registry)");
        return None;
    }
    Command::new("npm")
        .args(args)
        .current_dir(&dir)
        .output()
        .ok()
}

#[test]
fn the_textmate_grammar_gives_every_token_its_scope() {
    let Some(out) = npm(&["test", "--silent"]) else {
        return;
    };
    assert!(
        out.status.success(),
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_extension_packages_into_a_vsix() {
    let Some(out) = npm(&["run", "package", "--silent"]) else {
        return;
    };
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
