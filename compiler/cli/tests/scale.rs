//! The synthetic family of `dsmc bench scale`: a plate with k L-brackets, each held by two
//! bolts with nuts, a rod through every upright with a nut at each end. Only the wanted
//! bracket's joint and the rod matter, whatever k.

use crate::common;

use dsm_geometry::synthetic::{bracket_row, bracket_row_spec, in_memory};
use dsm_runtime::model::graph::Graph;
use dsm_runtime::planner::{self, Exact};

fn compile(k: usize) -> Graph {
    let parts = bracket_row(k);
    let provider = in_memory(&parts, "m");
    let provider = provider.with("row.dsm", bracket_row_spec(&parts, "m", &[0.0, 0.4]));
    common::compile_in_memory(&provider, "row.dsm")
}

#[test]
fn only_the_wanted_brackets_joint_and_the_rod_enter_the_plan() {
    for k in [1, 2] {
        let g = compile(k);
        assert_eq!(g.parts.len(), 5 * k + 4);
        let in_plan = common::in_plan(&g);
        assert_eq!(
            in_plan,
            [
                "bracket_0",
                "bolt_0_0",
                "nut_0_0",
                "bolt_0_1",
                "nut_0_1",
                "rod",
                "rod_nut_a",
                "rod_nut_b"
            ],
            "k = {k}"
        );
    }
}

#[test]
fn with_sound_nuts_the_plan_unscrews_the_rod_nuts_pulls_the_rod_then_the_joint() {
    let g = compile(2);
    let file = planner::solve(&Exact, &g, Some("q0")).expect("solves");
    let truth = vec![false; g.hidden.len()];
    let ep = dsm_runtime::simulate::episode(&file.executor(), 1, 0, Some(&truth));
    assert!(ep.success, "{:?}", ep.steps);
    let steps: Vec<String> = ep.steps.iter().map(|(k, _)| k.label(&g)).collect();
    let at = |s: &str| {
        steps
            .iter()
            .position(|x| x == s)
            .unwrap_or_else(|| panic!("{s} in {steps:?}"))
    };
    // Nuts come off by the wrench, before what they hold; the rod over the bolt heads
    // before the bolts; the bracket last.
    assert!(at("remove rod_nut_a (wrench)") < at("remove rod (gripper)"));
    assert!(at("remove rod_nut_b (wrench)") < at("remove rod (gripper)"));
    let first = |prefix: &str| {
        steps
            .iter()
            .position(|x| x.starts_with(prefix))
            .unwrap_or_else(|| panic!("{prefix} in {steps:?}"))
    };
    for b in ["0_0", "0_1"] {
        assert!(at(&format!("remove nut_{b} (wrench)")) < first(&format!("remove bolt_{b} ")));
        assert!(at("remove rod (gripper)") < first(&format!("remove bolt_{b} ")));
    }
    assert_eq!(
        steps.last().map(String::as_str),
        Some("remove bracket_0 (gripper)")
    );
    assert_eq!(steps.len(), 8, "{steps:?}");
}
