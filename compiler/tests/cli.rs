//! The `dsmc` binary as users and scripts run it: exit codes, output formats, file safety.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn dsmc(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dsmc"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("dsmc runs")
}

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dsmc-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn check_accepts_every_example() {
    for ex in ["cells", "motor_one_lid", "motor_two_lids", "angle_grinder"] {
        let out = dsmc(&["check", &format!("examples/{ex}.dsm")], &workspace());
        assert_eq!(out.status.code(), Some(0), "{ex}: {}", text(&out.stderr));
        assert!(text(&out.stderr).contains("ok"), "{ex}");
    }
}

#[test]
fn check_reports_errors_with_location_and_exit_1() {
    let out = dsmc(&["check", "tests/bad/unknown_name.dsm"], &workspace());
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("tests/bad/unknown_name.dsm:4:13"), "{err}");
    assert!(err.contains("did you mean `rotor`?"), "{err}");
}

#[test]
fn usage_errors_exit_2() {
    assert_eq!(dsmc(&["check"], &workspace()).status.code(), Some(2));
    assert_eq!(dsmc(&["frobnicate"], &workspace()).status.code(), Some(2));
    assert_eq!(
        dsmc(&["check", "x.dsm", "--format", "xml"], &workspace())
            .status
            .code(),
        Some(2)
    );
}

#[test]
fn missing_root_file_is_a_clear_error() {
    let out = dsmc(&["check", "no/such/file.dsm"], &workspace());
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("cannot read `no/such/file.dsm`: no such file"));
}

#[test]
fn json_diagnostics_for_editors() {
    let out = dsmc(
        &["check", "tests/bad/wrong_unit.dsm", "--format", "json"],
        &workspace(),
    );
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(v["errors"], 2);
    let first = &v["diagnostics"][0];
    assert_eq!(first["code"], "wrong-unit");
    assert_eq!(first["file"], "tests/bad/wrong_unit.dsm");
    assert_eq!(
        (first["line"].as_u64(), first["column"].as_u64()),
        (Some(3), Some(16))
    );
    let ok = dsmc(
        &["check", "examples/cells.dsm", "--format", "json"],
        &workspace(),
    );
    let v: serde_json::Value = serde_json::from_slice(&ok.stdout).expect("JSON on stdout");
    assert_eq!(
        (
            v["errors"].as_u64(),
            v["diagnostics"].as_array().map(Vec::len)
        ),
        (Some(0), Some(0))
    );
}

#[test]
fn fmt_rewrites_and_check_mode_reports() {
    let dir = scratch("fmt");
    let file = dir.join("messy.dsm");
    std::fs::write(&file, "part a { shape: box(size:[1,2,3]mm) }\n").expect("write");
    let out = dsmc(&["fmt", "--check", "messy.dsm"], &dir);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("not formatted"));
    assert_eq!(dsmc(&["fmt", "messy.dsm"], &dir).status.code(), Some(0));
    let formatted = std::fs::read_to_string(&file).expect("read");
    assert_eq!(formatted, "part a {\n  shape: box(size: [1, 2, 3] mm)\n}\n");
    assert_eq!(
        dsmc(&["fmt", "--check", "messy.dsm"], &dir).status.code(),
        Some(0)
    );
    let leftovers: Vec<_> = std::fs::read_dir(&dir).expect("dir").collect();
    assert_eq!(leftovers.len(), 1, "no temporary file may remain");
}

#[test]
fn fmt_never_touches_a_file_with_syntax_errors() {
    let dir = scratch("fmt-bad");
    let file = dir.join("broken.dsm");
    let original = "part a {\n  shape box(size: [1, 2, 3] mm)\n}\n";
    std::fs::write(&file, original).expect("write");
    let out = dsmc(&["fmt", "broken.dsm"], &dir);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("broken.dsm:2:9"),
        "{}",
        text(&out.stderr)
    );
    assert_eq!(std::fs::read_to_string(&file).expect("read"), original);
}

#[test]
fn broken_inputs_through_the_binary_never_panic() {
    let dir = scratch("broken");
    let inputs = [
        "",
        "{",
        "part",
        "part a {",
        "part a { shape: box(",
        "\u{0}\u{1}",
        "product p { targets: [a, ] }",
        "import \"broken.dsm\"",
        "part a { at: [1e999, 0, 0] mm }",
        "tool t { motion: pull separates: [] time: 1 s }",
    ];
    for (i, input) in inputs.iter().enumerate() {
        std::fs::write(dir.join("broken.dsm"), input).expect("write");
        let out = dsmc(&["check", "broken.dsm"], &dir);
        let err = text(&out.stderr);
        assert!(matches!(out.status.code(), Some(0 | 1)), "input {i}: {err}");
        assert!(!err.contains("panicked"), "input {i} panicked: {err}");
    }
}
