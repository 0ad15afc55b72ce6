//! The exact planner on a graph made as its search needs it: the same policy as on the
//! whole graph, from a fraction of the states.

use crate::common;

use dsm_runtime::model::graph::Graph;
use dsm_runtime::model::space::{Space, Whole, best_case};
use dsm_runtime::planner::{self, Exact};
use dsm_runtime::policy::{PolicyFile, Rule};
use dsm_runtime::solve::exact;

/// A policy's decisions in words, independent of how states are numbered: per branch of
/// the start readings, the removed parts, what is known, and the action's label.
fn decisions(file: &PolicyFile) -> Vec<String> {
    let g = &file.graph;
    let Rule::Exact { decisions, .. } = &file.rule else {
        panic!("not an exact rule");
    };
    let mut out: Vec<String> = decisions
        .iter()
        .map(|d| {
            let removed: Vec<&str> = g.states[d.state]
                .removed
                .iter()
                .map(|&p| g.parts[p].name.as_str())
                .collect();
            let action = d.action.map(|a| g.action_label(&g.actions[a]));
            format!(
                "branch {} | {removed:?} tool {:?} | {:?} {} {:?} -> {action:?}",
                d.branch, g.states[d.state].tool, d.known_vars, d.feasible, d.fixed
            )
        })
        .collect();
    out.sort();
    out
}

#[test]
fn on_demand_gives_the_whole_graphs_policy_from_fewer_states() {
    for product in ["motor_one_lid", "motor_two_lids", "angle_grinder"] {
        for system in ["A", "B"] {
            let whole = common::compile(product, system);
            for s in &whole.scenarios {
                let what = format!("{product}/{system}/{}", s.name);
                let full = planner::solve(&Exact, &whole, Some(&s.name)).expect("solves");
                let lazy = common::solve_on_demand(product, system, Some(&s.name));
                let (a, b) = (full.evaluation, lazy.file.evaluation);
                assert!(
                    (a.total_reward - b.total_reward).abs() < 1e-9
                        && (a.expected_time - b.expected_time).abs() < 1e-9
                        && (a.success_probability - b.success_probability).abs() < 1e-12,
                    "{what}: whole {a:?}, on demand {b:?}"
                );
                assert_eq!(decisions(&full), decisions(&lazy.file), "{what}");
                assert!(
                    lazy.states_expanded <= lazy.states_made
                        && lazy.states_made <= whole.states.len(),
                    "{what}: {} expanded, {} made, {} in the whole graph",
                    lazy.states_expanded,
                    lazy.states_made,
                    whole.states.len()
                );
            }
        }
    }
}

#[test]
fn the_search_expands_a_fraction_of_the_two_lid_motor() {
    // The two-lid motor on B: 572 reachable states; the bounds skip most of them.
    let whole = common::compile("motor_two_lids", "B");
    let lazy = common::solve_on_demand("motor_two_lids", "B", Some("III"));
    assert!(
        lazy.states_expanded * 3 < whole.states.len(),
        "{} of {} states expanded",
        lazy.states_expanded,
        whole.states.len()
    );
}

/// The best-case bound is admissible: never below the exact value of the start belief, in
/// every scenario and with nothing hidden (it takes the cheapest outcome of every action,
/// a missing part's too, so it is not the value even then).
fn check_bound(g: &Graph) {
    let bound = best_case(g);
    for s in &g.scenarios {
        let v = exact::solve(g, &s.priors)
            .expect("solves")
            .evaluation
            .total_reward;
        assert!(
            bound[g.start] >= v - 1e-9,
            "{} {}: bound {} below the value {v}",
            g.product,
            s.name,
            bound[g.start]
        );
    }
    let nothing: Vec<f64> = vec![0.0; g.hidden.len()];
    let v = exact::solve(g, &nothing)
        .expect("solves")
        .evaluation
        .total_reward;
    assert!(
        bound[g.start] >= v - 1e-9,
        "{}: {} vs {v}",
        g.product,
        bound[g.start]
    );
    let whole = Whole::new(g);
    let k = dsm_runtime::model::knowledge::Knowledge::default();
    assert_eq!(whole.value_bound(g.goal, &k, &g.scenarios[0].priors), 0.0);
}

#[test]
fn the_best_case_bound_never_undercuts_the_optimum() {
    for product in ["motor_one_lid", "motor_two_lids", "angle_grinder"] {
        check_bound(&common::compile(product, "A"));
    }
}
