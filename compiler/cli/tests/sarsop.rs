//! `dsmc solve --planner sarsop` on products the exact planner refuses: the N-screw lid in
//! a cell whose screwdriver slips and whose pose check misses, from the command line to a
//! policy file that `dsmc simulate` executes with its belief updates.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn dsmc(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_dsmc"))
        .args(args)
        .output()
        .expect("dsmc runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

/// Two screws stuck with prior 0.1, a screwdriver that succeeds 95 % of the time on a free
/// screw, a pose check that reports 5 % of the parts that came off as not moved.
fn noisy_lid(tag: &str) -> (PathBuf, PathBuf) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let meshes = std::fs::canonicalize(root.join("examples/meshes/lid_family")).expect("meshes");
    let dir = std::env::temp_dir().join(format!("dsm-sarsop-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp");
    let spec = dir.join("lid.dsm");
    let text = dsm_geometry::synthetic::lid_family_cell_spec(2, 0.1, &meshes, 0.95, 0.05);
    std::fs::write(&spec, text).expect("spec");
    (dir, spec)
}

#[test]
fn the_exact_planner_refuses_a_noisy_cell_and_names_sarsop() {
    let (_dir, spec) = noisy_lid("refuse");
    let (ok, _, err) = dsmc(&["solve", spec.to_str().expect("utf-8"), "--json"]);
    assert!(!ok);
    assert!(err.contains("`--planner sarsop`"), "{err}");
}

#[test]
fn sarsop_closes_its_gap_and_its_policy_runs_with_belief_updates() {
    let (dir, spec) = noisy_lid("solve");
    let policy = dir.join("policy.json");
    let (ok, out, err) = dsmc(&[
        "solve",
        spec.to_str().expect("utf-8"),
        "--planner",
        "sarsop",
        "--json",
        "-o",
        policy.to_str().expect("utf-8"),
    ]);
    assert!(ok, "{err}");
    let v: Value = serde_json::from_str(&out).expect("json");
    let (lower, upper, gap) = (
        v["lower"].as_f64().expect("lower"),
        v["upper"].as_f64().expect("upper"),
        v["gap"].as_f64().expect("gap"),
    );
    assert_eq!(v["planner"], "sarsop");
    assert_eq!(v["converged"], true);
    assert!(v["backups"].as_u64().expect("backups") > 0);
    assert!(lower <= upper && (upper - lower - gap).abs() < 1e-9);
    // The default stopping rule on a product: a gap of 1e-4 of the value.
    assert!(gap <= 1e-4 * lower.abs() + 1e-9, "gap {gap} at {lower}");
    // The simulated policy finishes every episode: it retries a screw the driver slipped on
    // and does not mistake a missed reading for a stuck screw for ever.
    assert_eq!(v["success_probability"], 1.0, "{out}");
    let (ok, out, err) = dsmc(&[
        "simulate",
        policy.to_str().expect("utf-8"),
        "--episodes",
        "300",
        "--json",
    ]);
    assert!(ok, "{err}");
    let s: Value = serde_json::from_str(&out).expect("json");
    assert_eq!(s["success_rate"], 1.0, "{out}");
}

#[test]
fn a_budget_of_backups_stops_sarsop_and_says_so() {
    let (_dir, spec) = noisy_lid("budget");
    let (ok, out, err) = dsmc(&[
        "solve",
        spec.to_str().expect("utf-8"),
        "--planner",
        "sarsop",
        "--max-backups",
        "5",
        "--json",
    ]);
    assert!(ok, "{err}");
    let v: Value = serde_json::from_str(&out).expect("json");
    assert_eq!(v["converged"], false);
    assert!(v["backups"].as_u64().expect("backups") <= 6);
    assert!(v["gap"].as_f64().expect("gap") > 0.0);
}
