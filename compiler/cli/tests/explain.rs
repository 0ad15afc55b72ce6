//! `dsmc explain` and what goes with it: the chain of parts that holds an unreachable
//! target (and the compile warning that names it), the policy's decisions against their
//! best alternative with worths computed by hand, files without a product refused, traced
//! rollouts, and the messages of issue 17.
//!
//! The fixture `tests/fixtures/explain/motor_gripper.dsm` is the single-lid motor on a
//! cell with only a gripper (G), on A (screwdriver) and on B (also a mill), with screw1
//! 80 % likely rusted in scenario `rusty`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const FIXTURE: &str = "tests/fixtures/explain/motor_gripper.dsm";

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn dsmc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dsmc"))
        .args(args)
        .current_dir(workspace())
        .output()
        .expect("dsmc runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dsmc-explain-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn json(out: &Output) -> serde_json::Value {
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON")
}

#[test]
fn an_unreachable_target_is_explained_by_the_chain_that_holds_it() {
    let out = dsmc(&["explain", FIXTURE]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let t = text(&out.stdout);
    for line in [
        "rotor (target, worth 600.0 s):",
        "cannot be removed intact on system G.",
        "- rotor: blocked in every direction; least along +z by lid",
        "- lid: blocked in every direction; least along +z by screw1, screw2, screw3, screw4",
        "- screw1, screw2, screw3, screw4: no tool of system `G` separates it (kind `screw`); `screwdriver` (system A, B) would",
        "success 0.0 %",
    ] {
        assert!(t.contains(line), "missing {line:?} in:\n{t}");
    }
    let v = json(&dsmc(&["explain", FIXTURE, "--json"]));
    assert_eq!(v["targets"][0]["reachable"], false);
    assert_eq!(v["held"][0]["target"], "rotor");
    assert_eq!(
        v["decisions"]["decisions"][0]["chosen"]["action"],
        "give up"
    );
    assert!(v["decisions"]["decisions"][0]["alternative"].is_null());
}

#[test]
fn compile_warns_when_a_target_can_never_be_removed_on_the_system() {
    let dir = scratch("warn");
    let graph = dir.join("g.graph.json");
    let out = dsmc(&["compile", FIXTURE, "-o", graph.to_str().expect("path")]);
    assert_eq!(out.status.code(), Some(0), "a warning, not an error");
    let err = text(&out.stderr);
    assert!(
        err.contains("[target-never-removed] Warning: target `rotor` can never be removed on system `G`: rotor: blocked in every direction; least along +z by lid"),
        "{err}"
    );
    assert!(err.contains("`screwdriver` (system A, B) would"), "{err}");
    // `dsmc check` says the same for the product's own system (G), and still exits 0.
    let out = dsmc(&["check", FIXTURE]);
    assert_eq!(out.status.code(), Some(0));
    let err = text(&out.stderr);
    assert!(err.contains("[target-never-removed] Warning"), "{err}");
    assert!(err.contains("ok (1 warning(s))"), "{err}");
    // Where the system can reach it, no such warning.
    let out = dsmc(&[
        "compile",
        FIXTURE,
        "--system",
        "A",
        "-o",
        graph.to_str().expect("path"),
    ]);
    assert!(!text(&out.stderr).contains("target-never-removed"));
    // From the graph alone the chain is unknown, and explain says where to look.
    dsmc(&["compile", FIXTURE, "-o", graph.to_str().expect("path")]);
    let out = dsmc(&["explain", graph.to_str().expect("path")]);
    assert!(
        text(&out.stdout).contains("no state of the graph removes it (explain the spec"),
        "{}",
        text(&out.stdout)
    );
}

#[test]
fn milling_the_doubtful_screw_is_explained_in_seconds() {
    let v = json(&dsmc(&[
        "explain",
        FIXTURE,
        "--system",
        "B",
        "--scenario",
        "rusty",
        "--json",
    ]));
    let first = &v["decisions"]["decisions"][0];
    // screw1 is stuck with 80 %: the policy unscrews the other three and mills screw1 out
    // without trying it (toolpath: the screw's own outline, 28.2 mm at 4 mm/s). By hand:
    // 53 + 33 + 33 s for the three screws (the first with the tool change), 20 + 7.05 + 8 s
    // for the cut, 30 s for the lid, 10 s for the rotor: 194.05 s of work, and the milled
    // screw's 1 s of value.
    let f = |v: &serde_json::Value| v.as_f64().expect("a number");
    assert_eq!(first["chosen"]["action"], "remove screw2 (screwdriver)");
    let work = f(&first["chosen"]["worth"]["time_s"]);
    assert!((work - 194.05).abs() < 0.01, "{work}");
    assert!((f(&first["chosen"]["worth"]["destroyed_s"]) - 1.0).abs() < 1e-9);
    assert!((f(&first["chosen"]["worth"]["cost_s"]) - (work + 1.0)).abs() < 1e-6);
    // Another sound screw first is as good; the explanation says so.
    let alt = &first["alternative"];
    assert_eq!(alt["action"], "remove screw3 (screwdriver)");
    assert!((f(&alt["worth"]["cost_s"]) - (work + 1.0)).abs() < 1e-6);
    assert_eq!(first["optimal"], true);
    let t = text(&dsmc(&["explain", FIXTURE, "--system", "B", "--scenario", "rusty"]).stdout);
    assert!(
        t.contains("chosen: remove screw2 (screwdriver): 195.0 s expected (194.0 s of work, 1.0 s of value destroyed)"),
        "{t}"
    );
    assert!(
        t.contains("best alternative (as good): remove screw3 (screwdriver): 195.0 s expected"),
        "{t}"
    );
    // The cheapest way, nominally, and what waits for what.
    assert!(
        t.contains("lid waits for screw1, screw2, screw3, screw4"),
        "{t}"
    );
    assert!(t.contains("rotor waits for lid"), "{t}");
    assert!(
        t.contains("1. remove screw1 (screwdriver) along +z: 25.0 s"),
        "{t}"
    );
    assert!(
        t.contains("conditions on the way: screw1_stuck (prior 80.0 %)"),
        "{t}"
    );
}

#[test]
fn giving_up_is_explained_by_what_the_way_on_would_cost() {
    // Two-lid motor V on A: each screw is stuck with 80 %, the rotor is worth 600 s.
    let v = json(&dsmc(&[
        "explain",
        "examples/motor_two_lids.dsm",
        "--scenario",
        "V",
        "--json",
    ]));
    let first = &v["decisions"]["decisions"][0];
    assert_eq!(first["chosen"]["action"], "give up");
    assert!((first["chosen"]["worth"]["cost_s"].as_f64().unwrap() - 600.0).abs() < 1e-6);
    assert!(first["alternative"]["worth"]["cost_s"].as_f64().unwrap() > 600.0);
    // Branch points follow uncertain outcomes: on the one-lid motor in II the policy
    // unscrews; after screw1 is found stuck it goes on with screw2 (milling one screw out
    // later is cheap), and after two stuck screws it mills the lid.
    let v = json(&dsmc(&[
        "explain",
        "examples/motor_one_lid.dsm",
        "--scenario",
        "II",
        "--json",
    ]));
    let ds = v["decisions"]["decisions"].as_array().expect("decisions");
    let stuck = ds
        .iter()
        .find(|d| d["after"] == serde_json::json!(["remove screw1 (screwdriver): not_moved"]))
        .expect("a decision after screw1 stuck");
    assert_eq!(stuck["chosen"]["action"], "remove screw2 (screwdriver)");
    assert!((stuck["probability"].as_f64().unwrap() - 0.05).abs() < 1e-12);
    let two = ds
        .iter()
        .find(|d| {
            d["after"]
                == serde_json::json!([
                    "remove screw1 (screwdriver): not_moved",
                    "remove screw2 (screwdriver): not_moved"
                ])
        })
        .expect("a decision after two stuck screws");
    assert_eq!(two["chosen"]["action"], "destroy lid (mill)");
    assert!((two["probability"].as_f64().unwrap() - 0.0025).abs() < 1e-12);
}

#[test]
fn commands_that_plan_refuse_a_file_without_a_product() {
    let dir = scratch("library");
    let o = dir.join("x.graph.json");
    for args in [
        vec![
            "compile",
            "examples/cells.dsm",
            "--system",
            "A",
            "-o",
            o.to_str().expect("p"),
        ],
        vec!["solve", "examples/cells.dsm", "--system", "A"],
        vec!["experiment", "examples/cells.dsm", "--systems", "A"],
        vec!["explain", "examples/cells.dsm", "--system", "A"],
        vec!["bench", "planners", "examples/cells.dsm"],
    ] {
        let out = dsmc(&args);
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = text(&out.stderr);
        assert!(
            err.contains("`examples/cells.dsm` declares no product"),
            "{args:?}: {err}"
        );
    }
    assert!(!o.exists(), "no graph written for a library");
}

/// A glob such as `examples/*.dsm` takes in the library `cells.dsm`: `bench` skips it with a
/// note and goes on to the others (here a file that does not exist, so that the stage
/// stops at once with its own error instead of timing anything).
#[test]
fn bench_skips_a_library_among_several_specs_with_a_note() {
    let out = dsmc(&[
        "bench",
        "planners",
        "examples/cells.dsm",
        "examples/no_such_product.dsm",
    ]);
    let err = text(&out.stderr);
    assert!(
        err.contains(
            "note: skipping examples/cells.dsm: it declares no product (a library of tools and systems)"
        ),
        "{err}"
    );
    assert!(
        !err.contains("`examples/cells.dsm` declares no product"),
        "skipped, not refused: {err}"
    );
    assert!(
        err.contains("no_such_product.dsm"),
        "the next spec is taken: {err}"
    );
    assert_eq!(out.status.code(), Some(1), "the missing spec fails: {err}");
}

#[test]
fn a_traced_rollout_shows_each_step_with_its_time_and_belief() {
    let dir = scratch("trace");
    let policy = dir.join("m.policy.json");
    let p = policy.to_str().expect("path");
    let out = dsmc(&[
        "solve",
        "examples/motor_one_lid.dsm",
        "--scenario",
        "II",
        "-o",
        p,
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let out = dsmc(&[
        "simulate",
        p,
        "--truth",
        "screw1_stuck",
        "--episodes",
        "1",
        "--trace",
    ]);
    let t = text(&out.stdout);
    for line in [
        "episode 1: success after 219.0 s, destroyed value 1.0 s",
        "45.0 s  remove screw1 (screwdriver) -> not_moved (45.0 s)  [screw1_stuck 100 %, screw2_stuck 5 %",
        "78.0 s  remove screw2 (screwdriver) -> moved (33.0 s)",
        "179.0 s  destroy screw1 (mill) -> destroyed (35.0 s)",
        "219.0 s  remove rotor (gripper) -> moved (10.0 s)",
    ] {
        assert!(t.contains(line), "missing {line:?} in:\n{t}");
    }
    let v = json(&dsmc(&[
        "simulate",
        p,
        "--truth",
        "none",
        "--episodes",
        "1",
        "--trace",
        "--json",
    ]));
    let steps = v["traces"][0]["steps"].as_array().expect("steps");
    assert_eq!(steps.len(), 6, "four screws, the lid, the rotor");
    assert_eq!(steps[0]["action"], "remove screw1 (screwdriver)");
    assert_eq!(steps[5]["elapsed_s"], 192.0);
}

#[test]
fn interactive_runs_echo_piped_answers_and_hint_them_per_step() {
    let dir = scratch("interactive");
    let policy = dir.join("m.policy.json");
    let p = policy.to_str().expect("path");
    dsmc(&[
        "solve",
        "examples/motor_one_lid.dsm",
        "--scenario",
        "II",
        "-o",
        p,
    ]);
    let mut child = Command::new(env!("CARGO_BIN_EXE_dsmc"))
        .args(["run", p, "--interactive"])
        .current_dir(workspace())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run");
    use std::io::Write;
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(b"n\nm\nm\nm\nd\nm\n")
        .expect("answers");
    let out = child.wait_with_output().expect("ends");
    let t = text(&out.stdout);
    assert!(
        t.contains("step 0: remove screw1 (screwdriver), screwdriver along +z [m/n]\n> n\n"),
        "{t}"
    );
    assert!(
        t.contains("step 4: destroy screw1 (mill), cut approaching along"),
        "{t}"
    );
    assert!(t.contains("[d]\n> d\n"), "{t}");
    assert!(t.contains("pull along +z for 100.0 mm [m/n]\n> m\n"), "{t}");
    assert!(!t.contains("for 0.0 mm"), "{t}");
}

#[test]
fn wrong_names_on_the_command_line_list_the_right_ones() {
    let out = dsmc(&[
        "experiment",
        "examples/motor_one_lid.dsm",
        "--systems",
        "A,Q",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains(
            "--systems: examples/motor_one_lid.dsm declares no system `Q` (systems: A, B)"
        ),
        "{}",
        text(&out.stderr)
    );
    let dir = scratch("export");
    let graph = dir.join("g.graph.json");
    let g = graph.to_str().expect("path");
    dsmc(&["compile", "examples/motor_one_lid.dsm", "-o", g]);
    let out = dsmc(&["export", g, "--format", "pomdp", "--scenario", "XX"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("has no scenario `XX` (scenarios: I, II, III, IV, V)"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn the_worth_of_the_chosen_first_action_is_the_exact_policys_evaluation() {
    // Explanations recompute worths on their own; at the start, for the optimal policy,
    // they must agree with the exact planner's evaluation.
    for (spec, system) in [
        ("examples/motor_one_lid.dsm", "B"),
        ("examples/motor_two_lids.dsm", "A"),
    ] {
        for scenario in ["I", "II", "III", "IV", "V"] {
            let v = json(&dsmc(&[
                "explain",
                spec,
                "--system",
                system,
                "--scenario",
                scenario,
                "--json",
            ]));
            let first = &v["decisions"]["decisions"][0];
            let w = &first["chosen"]["worth"];
            let e = &v["evaluation"];
            let close = |a: &serde_json::Value, b: &serde_json::Value| {
                (a.as_f64().expect("number") - b.as_f64().expect("number")).abs() < 1e-6
            };
            assert!(
                close(&w["time_s"], &e["expected_time"]),
                "{spec} {scenario}: {w} {e}"
            );
            assert!(
                close(&w["success"], &e["success_probability"]),
                "{spec} {scenario}"
            );
            assert_eq!(first["optimal"], true, "{spec} {scenario}");
        }
    }
}

/// A condition the scenario rules out is not "on the way": scenario I of the single-lid
/// motor sets every screw's prior to 0, scenario II to 5 %.
#[test]
fn conditions_at_prior_zero_are_not_on_the_way() {
    let args = |s| {
        [
            "explain",
            "examples/motor_one_lid.dsm",
            "--system",
            "A",
            "--scenario",
            s,
        ]
    };
    let nominal = text(&dsmc(&args("I")).stdout);
    assert!(nominal.contains("the cheapest way"), "{nominal}");
    assert!(!nominal.contains("conditions on the way"), "{nominal}");
    let doubtful = text(&dsmc(&args("II")).stdout);
    assert!(
        doubtful.contains("conditions on the way: screw1_stuck (prior 5.0 %)"),
        "{doubtful}"
    );
}
