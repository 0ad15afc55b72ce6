//! Cross-check against an established external solver: pomdp_py's POUCT (PyPI) on the flat
//! `.pomdp` export of the example products must choose the exact planner's first action and
//! estimate its discounted value within 15 %.
//!
//! Two tests. The first always runs, with Rust alone: it compares the exact planner's first
//! action and value, computed here, with the figures pomdp_py gave on the same models,
//! recorded in `tests/reference/pomdp_py_pouct.json` (tests/reference/README.md says how and
//! with which versions); each record holds a hash of the `.pomdp` text it was computed on, so
//! a change of the export makes the test fail and ask for the figures to be regenerated
//! rather than compare against another model's. The second runs pomdp_py itself (ignored by
//! default; `.ci/run` runs it with `--include-ignored`) and fails, saying what to install,
//! when Python or pomdp_py is missing: a cross-check that cannot run is not a pass. With
//! `DSM_UPDATE_REFERENCE=1` it rewrites the recorded figures.

use crate::common::compile;
use dsm_runtime::model::graph::Graph;
use dsm_runtime::planner::{self, Exact};
use dsm_runtime::pomdp::flat_label;
use dsm_runtime::solve::exact;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::process::Command;

const INSTALL: &str = "the pomdp_py cross-check cannot run: install Python 3 and pomdp_py (`python3 -m pip install pomdp-py`, as .ci/run does)";

/// POUCT's simulations per decision and seed, as recorded.
const SIMS: &str = "20000";
const SEED: &str = "1";

/// A product whose optimal first move is a clear choice (the twins of a lid are one), the
/// cell and scenario, and the first actions that count as that choice.
struct Case {
    product: &'static str,
    system: &'static str,
    scenario: &'static str,
    accept: &'static [&'static str],
}

const CASES: [Case; 2] = [
    Case {
        product: "motor_one_lid",
        system: "B",
        scenario: "V",
        accept: &["destroy-lid-mill"],
    },
    Case {
        product: "motor_two_lids",
        system: "A",
        scenario: "IV",
        accept: &[
            "remove-screw3-screwdriver",
            "remove-screw4-screwdriver",
            "remove-screw5-screwdriver",
        ],
    },
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn recorded_path() -> PathBuf {
    root().join("tests/reference/pomdp_py_pouct.json")
}

/// FNV-1a, 64 bits: names the exported model a record was computed on.
fn fnv1a(text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// The case's graph and its flat export, as `.pomdp` text.
fn model(case: &Case) -> (Graph, String) {
    let g = compile(case.product, case.system);
    // What `export --format pomdp` writes: only the pairs the scenario reaches.
    let m = dsm_runtime::pomdp::flatten_as(
        &g,
        Some(case.scenario),
        dsm_runtime::solve::DISCOUNT,
        dsm_runtime::pomdp::Layout::Reachable,
    )
    .expect("flattens");
    (g, m.to_text())
}

/// pomdp_py's choice and value against the exact planner's, on the same graph.
fn agree(case: &Case, g: &Graph, action: &str, value: f64) {
    let product = case.product;
    let priors = g.priors(Some(case.scenario)).expect("scenario");
    let policy = exact::solve(g, &priors).expect("solves");
    for (p, a) in &policy.first_actions {
        let ours = a.map_or("none".to_string(), |a| flat_label(g, &g.actions[a]));
        assert!(
            case.accept.contains(&ours.as_str()),
            "{product}: the exact planner starts with {ours} (probability {p})"
        );
    }
    assert!(
        case.accept.contains(&action),
        "{product}: pomdp_py chose {action}, the exact planner one of {:?}",
        case.accept
    );
    let exact = planner::solve(&Exact, g, Some(case.scenario))
        .expect("solves")
        .evaluation
        .value;
    assert!(
        ((value - exact) / exact).abs() < 0.15,
        "{product}: pomdp_py estimates {value}, the exact policy is worth {exact}"
    );
}

#[test]
fn the_exact_planner_agrees_with_pomdp_py_s_recorded_figures() {
    let text =
        std::fs::read_to_string(recorded_path()).expect("tests/reference/pomdp_py_pouct.json");
    let recorded: Value = serde_json::from_str(&text).expect("recorded figures are JSON");
    let records = recorded["cases"].as_array().expect("cases");
    assert_eq!(records.len(), CASES.len(), "one record per case");
    for case in &CASES {
        let r = records
            .iter()
            .find(|r| r["product"] == case.product)
            .unwrap_or_else(|| panic!("no recorded figures for {}", case.product));
        assert_eq!(
            (r["system"].as_str(), r["scenario"].as_str()),
            (Some(case.system), Some(case.scenario)),
            "{}",
            case.product
        );
        let (g, pomdp) = model(case);
        assert_eq!(
            r["model_fnv1a"].as_str(),
            Some(fnv1a(&pomdp).as_str()),
            "{}: the flat export differs from the model pomdp_py's figures were recorded on; regenerate them (tests/reference/README.md) and review the diff",
            case.product
        );
        let action = r["action"].as_str().expect("action");
        let value = r["value"].as_f64().expect("value");
        agree(case, &g, action, value);
    }
}

fn pouct(model: &Path) -> Value {
    let script = root().join("tests/reference/pomdp_py_pouct.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(model)
        .args(["--sims", SIMS, "--seed", SEED])
        .env("PYTHONHASHSEED", "0")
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
#[ignore = "needs pomdp_py: pip install pomdp-py"]
fn pomdp_py_agrees_with_the_exact_planner_on_the_examples() {
    let dir = std::env::temp_dir().join(format!("dsm-reference-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp");
    let mut records = vec![];
    let mut versions = (String::new(), String::new());
    for case in &CASES {
        let (g, pomdp) = model(case);
        let path = dir.join(format!("{}.pomdp", case.product));
        std::fs::write(&path, &pomdp).expect("export");
        let reference = pouct(&path);
        let action = reference["action"].as_str().unwrap_or("");
        let value = reference["value"].as_f64().unwrap_or(f64::NAN);
        agree(case, &g, action, value);
        versions = (
            reference["pomdp_py"].as_str().unwrap_or("?").to_string(),
            reference["python"].as_str().unwrap_or("?").to_string(),
        );
        records.push(json!({
            "product": case.product,
            "system": case.system,
            "scenario": case.scenario,
            "model_fnv1a": fnv1a(&pomdp),
            "action": action,
            "value": value,
        }));
    }
    let _ = std::fs::remove_dir_all(&dir);
    if std::env::var_os("DSM_UPDATE_REFERENCE").is_some() {
        let file = json!({
            "tool": format!("pomdp_py {} (POUCT), Python {}", versions.0, versions.1),
            "command": format!("PYTHONHASHSEED=0 python3 tests/reference/pomdp_py_pouct.py MODEL.pomdp --sims {SIMS} --seed {SEED}"),
            "cases": records,
        });
        let text = serde_json::to_string_pretty(&file).expect("JSON") + "\n";
        std::fs::write(recorded_path(), text).expect("writes the recorded figures");
    }
}
