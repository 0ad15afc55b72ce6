//! The paper's claims about its planners (Sec. VII), on the compiled example products.

mod common;

use common::compile;
use dsm_runtime::model::graph::Graph;
use dsm_runtime::solve::{deterministic, exact};

fn priors(g: &Graph, scenario: &str) -> Vec<f64> {
    g.priors(Some(scenario))
        .unwrap_or_else(|| panic!("scenario {scenario}"))
}

fn first_action(g: &Graph, scenario: &str) -> String {
    let p = exact::solve(g, &priors(g, scenario)).expect("solves");
    let a = p.first_actions[0].1.expect("an action");
    g.action_label(&g.actions[a])
}

#[test]
fn without_eol_conditions_every_planner_takes_the_same_time() {
    for (product, system) in [
        ("motor_one_lid", "B"),
        ("motor_two_lids", "A"),
        ("angle_grinder", "A"),
    ] {
        let g = compile(product, system);
        let p = priors(&g, "I");
        let e = exact::solve(&g, &p).expect("exact").evaluation;
        let d = deterministic::solve(&g, &p)
            .expect("deterministic")
            .evaluation;
        assert!(
            (e.total_reward - d.total_reward).abs() < 1e-9
                && (e.expected_time - d.expected_time).abs() < 1e-9,
            "{product}: {e:?} vs {d:?}"
        );
        assert_eq!((e.std_time, e.success_probability), (0.0, 1.0), "{product}");
    }
}

#[test]
fn the_exact_planner_is_never_worse_than_the_deterministic_one() {
    for (product, system) in [
        ("motor_one_lid", "B"),
        ("motor_two_lids", "A"),
        ("angle_grinder", "A"),
    ] {
        let g = compile(product, system);
        for s in ["I", "II", "III", "IV", "V"] {
            let p = priors(&g, s);
            let e = exact::solve(&g, &p).expect("exact").evaluation;
            let d = deterministic::solve(&g, &p)
                .expect("deterministic")
                .evaluation;
            assert!(
                e.total_reward >= d.total_reward - 1e-9,
                "{product} {s}: exact {e:?} below deterministic {d:?}"
            );
        }
    }
}

#[test]
fn at_high_uncertainty_the_single_lid_motor_mills_the_lid_with_zero_variance() {
    let g = compile("motor_one_lid", "B");
    assert!(
        first_action(&g, "I").starts_with("remove screw"),
        "brand new: unscrew"
    );
    assert_eq!(first_action(&g, "V"), "destroy lid (mill)");
    let e = exact::solve(&g, &priors(&g, "V"))
        .expect("exact")
        .evaluation;
    assert!(
        e.std_time < 1e-9 && (e.success_probability - 1.0).abs() < 1e-12,
        "{e:?}"
    );
}

#[test]
fn the_two_lid_motor_tries_the_doubtful_screw_then_commits_to_the_small_lid() {
    let g = compile("motor_two_lids", "A");
    assert_eq!(
        first_action(&g, "II"),
        "remove screw1 (screwdriver)",
        "moderate doubt: try it first"
    );
    let high = first_action(&g, "IV");
    assert!(
        [
            "remove screw3 (screwdriver)",
            "remove screw4 (screwdriver)",
            "remove screw5 (screwdriver)"
        ]
        .contains(&high.as_str()),
        "high doubt: small lid, got {high}"
    );
}

#[test]
fn without_milling_the_grinder_s_success_falls_with_the_stuck_prior() {
    let g = compile("angle_grinder", "A");
    let success: Vec<f64> = ["I", "II", "III", "IV", "V"]
        .iter()
        .map(|s| {
            exact::solve(&g, &priors(&g, s))
                .expect("exact")
                .evaluation
                .success_probability
        })
        .collect();
    assert_eq!(success[0], 1.0);
    assert!(success.windows(2).all(|w| w[1] < w[0]), "{success:?}");
}

#[test]
fn q_learning_is_seeded_and_never_beats_the_exact_planner() {
    use dsm_runtime::solve::qlearning::{Config, solve};
    let cfg = Config {
        episodes: 1500,
        ..Config::default()
    };
    for (product, system) in [("motor_one_lid", "B"), ("motor_two_lids", "A")] {
        let g = compile(product, system);
        for s in ["I", "III", "V"] {
            let p = priors(&g, s);
            let q = solve(&g, &p, cfg).expect("learns").evaluation;
            let e = exact::solve(&g, &p).expect("exact").evaluation;
            assert!(
                e.total_reward >= q.total_reward - 1e-9,
                "{product} {s}: Q-learning {q:?} above the optimum {e:?}"
            );
            if s == "I" {
                assert!(
                    (q.total_reward - e.total_reward).abs() < 1e-9,
                    "{product}: with nothing uncertain Q-learning finds the optimum"
                );
            }
        }
        let p = priors(&g, "III");
        assert_eq!(
            solve(&g, &p, cfg).expect("learns").evaluation,
            solve(&g, &p, cfg).expect("learns").evaluation,
            "same seed, same policy"
        );
    }
}
