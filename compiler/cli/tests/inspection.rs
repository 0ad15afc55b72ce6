//! Inspection as an action (`mode: inspection`): the exact planner reads a screw before
//! trying it only when the reading is worth its time, and the runtime asks the cell for
//! the reading and updates its belief (`examples/inspecting_cell.dsm`).

use crate::common;

use common::compile;
use dsm_runtime::model::graph::ActionKind;
use dsm_runtime::model::observation::Observation;
use dsm_runtime::planner::{self, Exact};
use dsm_runtime::policy::{PolicyFile, Rule};
use dsm_runtime::protocol::request_message;
use dsm_runtime::session::{Request, Session};
use std::path::Path;

fn exact(product: &str, system: &str, scenario: &str) -> PolicyFile {
    let g = compile(product, system);
    planner::solve(&Exact, &g, Some(scenario)).expect("solves")
}

fn inspections_taken(file: &PolicyFile) -> usize {
    let Rule::Exact { decisions, .. } = &file.rule else {
        panic!("an exact rule");
    };
    decisions
        .iter()
        .filter_map(|d| d.action)
        .filter(|&a| file.graph.actions[a].kind == ActionKind::Inspect)
        .count()
}

#[test]
fn a_cheap_accurate_inspection_of_the_doubtful_screw_is_taken_first() {
    // Scenario III: screw2 stuck with prior 0.3. Probing it (4 s) tells which lid to open:
    // stuck, the small lid (scenario IV's plan, 149 s); free, the large one (scenario I's,
    // 116 s). 0.3 (4 + 149) + 0.7 (4 + 116) = 129.9 s, where trying screw2 takes 133.4 s.
    let probing = exact("inspecting_cell", "probing", "III");
    let g = &probing.graph;
    let first = dsm_runtime::policy::Progress::new(&probing);
    let action = probing.executor().act(&first).expect("an action");
    assert_eq!(action.label(g), "inspect screw2 (torque_probe)");
    let small = exact("motor_two_lids", "A", "IV").evaluation.expected_time;
    let large = exact("motor_two_lids", "A", "I").evaluation.expected_time;
    let by_hand = 0.3 * (4.0 + small) + 0.7 * (4.0 + large);
    let e = probing.evaluation;
    assert!(
        (e.expected_time - by_hand).abs() < 1e-9,
        "{e:?} vs {by_hand}"
    );
    let trying = exact("motor_two_lids", "A", "III").evaluation;
    assert!(
        e.expected_time < trying.expected_time - 3.0,
        "{e:?} vs {trying:?}"
    );
    // The runtime playing every hidden assignment reproduces it, with no lookup missed.
    let exec = probing.executor();
    let (time, reward, success) = common::played_expectation(&exec, &probing.priors);
    assert!((time - e.expected_time).abs() < 1e-9);
    assert!((reward - e.total_reward).abs() < 1e-9);
    assert!((success - e.success_probability).abs() < 1e-12);
    assert_eq!(exec.misses.load(std::sync::atomic::Ordering::Relaxed), 0);
}

#[test]
fn an_inspection_dearer_than_what_it_tells_is_never_taken() {
    // The X-ray takes 60 s: never worth it, so the policy is the one without inspections.
    for scenario in ["II", "III", "IV"] {
        let xray = exact("inspecting_cell", "xraying", scenario);
        assert_eq!(inspections_taken(&xray), 0, "{scenario}");
        let plain = exact("motor_two_lids", "A", scenario).evaluation;
        assert!((xray.evaluation.total_reward - plain.total_reward).abs() < 1e-9);
    }
    // Nor is the probe where nothing is in doubt (scenario I: no screw can be stuck).
    assert_eq!(
        inspections_taken(&exact("inspecting_cell", "probing", "I")),
        0
    );
}

#[test]
fn the_runtime_asks_the_cell_for_the_reading_and_acts_on_it() {
    let file = exact("inspecting_cell", "probing", "III");
    let g = &file.graph;
    let stuck2 = g
        .hidden
        .iter()
        .position(|h| h.name == "screw2_stuck")
        .expect("screw2_stuck");
    for (report, then, belief) in [
        (Observation::Detected, "remove screw3 (screwdriver)", 1.0),
        (Observation::Clear, "remove screw1 (screwdriver)", 0.0),
    ] {
        let mut s =
            Session::new(&file, Path::new("probing.policy.json"), "", None).expect("a session");
        let Request::Action { step, action } = s.next() else {
            panic!("an action first");
        };
        // What the cell is asked: an inspection, by the probe, of screw2.
        let asked = request_message(&s);
        assert_eq!(asked["kind"], "inspect", "{asked}");
        assert_eq!(asked["tool"], "torque_probe", "{asked}");
        assert_eq!(asked["part"], "screw2", "{asked}");
        assert_eq!(action.label(g), "inspect screw2 (torque_probe)");
        s.report_observation(step, report)
            .expect("a possible report");
        assert!((s.progress.belief.marginal(stuck2) - belief).abs() < 1e-12);
        let Request::Action { action, .. } = s.next() else {
            panic!("an action next");
        };
        assert_eq!(action.label(g), then, "after {}", report.name());
    }
}

#[test]
fn an_inspection_that_errs_is_refused_by_the_exact_planner_and_solved_by_sarsop() {
    use dsm_runtime::planner::Sarsop;
    let mut g = compile("inspecting_cell", "probing");
    for a in g
        .actions
        .iter_mut()
        .filter(|a| a.kind == ActionKind::Inspect)
    {
        // Misses a stuck screw 1 time in 10: "detected" 0.9 when stuck, "clear" 0.1 when
        // stuck and always when free.
        let var = a.outcomes[0].cases[0].vars.clone();
        let case = |table: &str, p| dsm_runtime::model::graph::Case {
            vars: var.clone(),
            table: table.into(),
            p,
        };
        a.outcomes[0].cases = vec![case("01", 0.9)];
        a.outcomes[1].cases = vec![case("01", 0.1), case("10", 1.0)];
    }
    g.observers.inspections[0].p_tp = 0.9;
    g.validate().expect("a valid graph");
    let e = planner::solve(&Exact, &g, Some("III"))
        .map(|_| ())
        .expect_err("refused");
    assert!(e.to_string().contains("inspection"), "{e}");
    assert!(e.to_string().contains("--planner sarsop"), "{e}");
    let s = planner::solve(
        &Sarsop {
            gamma: 0.99,
            config: dsm_runtime::solve::sarsop::Config::product(),
        },
        &g,
        Some("III"),
    )
    .expect("sarsop solves");
    let first = s
        .executor()
        .act(&dsm_runtime::policy::Progress::new(&s))
        .expect("an action");
    assert_eq!(first.label(&s.graph), "inspect screw2 (torque_probe)");
}

#[test]
fn the_start_state_offers_an_inspection_of_each_screw() {
    // The graph the probe changes, at its start state: the removals as in system A, then
    // one inspection per screw (4 s, back to the same state, "detected" exactly when stuck),
    // then giving up.
    let g = compile("inspecting_cell", "probing");
    let text = dsm_runtime::export::text(&g);
    let start: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("s2 "))
        .take_while(|l| l.starts_with("s2 ") || l.starts_with("  "))
        .collect();
    insta::assert_snapshot!("probing_start_state", start.join("\n"));
}
