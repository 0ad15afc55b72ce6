//! Cross-check against an established external solver: pomdp_py's POUCT (PyPI) on the flat
//! `.pomdp` export of the example products must choose the exact planner's first action and
//! estimate its discounted value within 15 %. Without Python and pomdp_py the test fails,
//! saying what to install (`.ci/run` installs it): a cross-check that cannot run is not a pass.

mod common;

use common::compile;
use dsm_runtime::planner::{self, Exact};
use std::path::Path;
use std::process::Command;

const INSTALL: &str = "the pomdp_py cross-check cannot run: install Python 3 and pomdp_py (`python3 -m pip install pomdp-py`, as .ci/run does)";

fn pouct(model: &Path) -> serde_json::Value {
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/reference/pomdp_py_pouct.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(model)
        .args(["--sims", "20000", "--seed", "1"])
        .output()
        .unwrap_or_else(|e| panic!("{INSTALL} (python3: {e})"));
    assert_ne!(out.status.code(), Some(3), "{INSTALL}");
    assert!(
        out.status.success(),
        "the reference solver failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON from the reference solver")
}

#[test]
fn pomdp_py_agrees_with_the_exact_planner_on_the_examples() {
    let dir = std::env::temp_dir().join(format!("dsm-reference-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp");
    // Products whose optimal first move is a clear choice (the twins of a lid are one).
    for (product, system, scenario, accept) in [
        ("motor_one_lid", "B", "V", vec!["destroy-lid-mill"]),
        (
            "motor_two_lids",
            "A",
            "IV",
            vec![
                "remove-screw3-screwdriver",
                "remove-screw4-screwdriver",
                "remove-screw5-screwdriver",
            ],
        ),
    ] {
        let g = compile(product, system);
        let m = dsm_runtime::pomdp::flatten(&g, Some(scenario), dsm_runtime::solve::DISCOUNT)
            .expect("flattens");
        let path = dir.join(format!("{product}.pomdp"));
        std::fs::write(&path, m.to_text()).expect("export");
        let reference = pouct(&path);
        let exact = planner::solve(&Exact, &g, Some(scenario)).expect("solves");
        let action = reference["action"].as_str().unwrap_or("");
        assert!(
            accept.contains(&action),
            "{product}: pomdp_py chose {action}"
        );
        let (v, e) = (
            reference["value"].as_f64().unwrap_or(f64::NAN),
            exact.evaluation.value,
        );
        assert!(
            ((v - e) / e).abs() < 0.15,
            "{product}: pomdp_py estimates {v}, the exact policy is worth {e}"
        );
    }
}
