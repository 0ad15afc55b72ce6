//! The paper's claims about its planners (Sec. VII), on the compiled example products.

use crate::common;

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
    // The doubt sits on screw2; the baseline tries screw1 first (declaration order), so
    // trying the doubtful screw first is a choice, and it pays.
    let g = compile("motor_two_lids", "A");
    for s in ["II", "III"] {
        assert_eq!(
            first_action(&g, s),
            "remove screw2 (screwdriver)",
            "{s}: moderate doubt, try it first"
        );
        let p = priors(&g, s);
        let d = deterministic::solve(&g, &p).expect("deterministic");
        assert_eq!(
            d.first_action.map(|a| g.action_label(&g.actions[a])),
            Some("remove screw1 (screwdriver)".into())
        );
        let e = exact::solve(&g, &p).expect("exact").evaluation;
        assert!(
            e.total_reward > d.evaluation.total_reward + 1.0,
            "{s}: {e:?} vs {:?}",
            d.evaluation
        );
    }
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

/// The states the expectation-MDP reaches from the start when `act` chooses.
fn mdp_reachable(g: &Graph, priors: &[f64], act: impl Fn(usize) -> Option<usize>) -> Vec<usize> {
    use dsm_runtime::solve::expectation::marginals;
    let p = marginals(g, priors);
    let (mut seen, mut stack) = (std::collections::BTreeSet::new(), vec![g.start]);
    while let Some(s) = stack.pop() {
        if g.states[s].terminal.is_some() || !seen.insert(s) {
            continue;
        }
        let Some(a) = act(s) else { continue };
        for (o, &q) in g.actions[a].outcomes.iter().zip(&p[a]) {
            if q > 0.0 {
                stack.push(o.next);
            }
        }
    }
    seen.into_iter().collect()
}

#[test]
fn the_paper_s_q_learning_learns_the_expectation_mdp_s_optimal_policy() {
    use dsm_runtime::solve::expectation::{solve, value_iteration};
    use dsm_runtime::solve::qlearning::Config;
    // The paper's settings (gamma 0.99, 5,000 episodes); the two-lid motor on system A has
    // 60 graph states.
    let g = compile("motor_two_lids", "A");
    for s in ["II", "IV"] {
        let p = priors(&g, s);
        let vi = value_iteration(&g, &p, 0.99);
        let best = |st: usize| -> Option<usize> {
            vi[st]
                .iter()
                .copied()
                .fold(None, |b: Option<(usize, f64)>, x| match b {
                    Some(b) if b.1 >= x.1 - 1e-12 => Some(b),
                    _ => Some(x),
                })
                .map(|x| x.0)
        };
        let learnt = solve(&g, &p, Config::default()).expect("learns");
        for st in mdp_reachable(&g, &p, best) {
            let (want, got) = (best(st), learnt.greedy_action(st));
            // Sampled estimates cannot order actions within a second of each other (screw1
            // and screw2 in II differ by 0.01 s); beyond that the choices must agree.
            let q = |a: Option<usize>| vi[st].iter().find(|x| Some(x.0) == a).map(|x| x.1);
            assert!(
                want == got || (q(want).zip(q(got))).is_some_and(|(a, b)| (a - b).abs() < 1.0),
                "{s}, state {}: value iteration {:?} ({:?}), Q-learning {:?} ({:?})",
                g.state_label(&g.states[st]),
                want.map(|a| g.action_label(&g.actions[a])),
                q(want),
                got.map(|a| g.action_label(&g.actions[a])),
                q(got),
            );
        }
    }
}

#[test]
fn the_paper_s_q_learning_mills_the_single_lid_one_scenario_after_the_exact_planner() {
    // The expectation-MDP cannot tell a screw found stuck from one not yet tried, so it keeps
    // unscrewing at stuck priors where the optimal policy already mills the lid off: on the
    // single-lid motor (system B) the exact planner mills from IV (prior 0.3), the paper's
    // method from V (0.5). (With the toolpath along the freed parts' outline - before
    // milling a stuck screw cost 7 s instead of 86 s - both switched one scenario earlier.)
    use dsm_runtime::model::knowledge::Knowledge;
    use dsm_runtime::solve::expectation::solve;
    use dsm_runtime::solve::qlearning::Config;
    let g = compile("motor_one_lid", "B");
    let learnt = |s: &str| {
        let p = priors(&g, s);
        let q = solve(&g, &p, Config::default()).expect("learns");
        let a = q
            .act(&g, g.start, &Knowledge::default(), &p)
            .expect("an action");
        (g.action_label(&g.actions[a]), q.evaluation)
    };
    for s in ["III", "IV"] {
        let (a, q) = learnt(s);
        assert!(
            a.starts_with("remove screw"),
            "{s}: keeps unscrewing, got {a}"
        );
        let e = exact::solve(&g, &priors(&g, s)).expect("exact").evaluation;
        assert!(
            q.total_reward <= e.total_reward + 1e-9,
            "{s}: {q:?} vs {e:?}"
        );
        if s == "IV" {
            assert_eq!(first_action(&g, s), "destroy lid (mill)");
            assert!(
                q.expected_time > e.expected_time + 50.0 && q.std_time > 10.0,
                "IV: the expectation-MDP's policy {q:?} against the optimum {e:?}"
            );
        }
    }
    // That is the expectation-MDP's own optimum, not a training artefact: by value iteration
    // unscrewing is worth -221.11 in IV against the mill's -221.66 (discounted), and the
    // mill is best in V. (The margin in IV is small: `dsmc bench planners` shows the learner
    // milling at 500-1,000 and 20,000 episodes, unscrewing at 2,000-10,000.)
    use dsm_runtime::solve::expectation::value_iteration;
    for (s, mills) in [("IV", false), ("V", true)] {
        let vi = value_iteration(&g, &priors(&g, s), 0.99);
        let best = vi[g.start]
            .iter()
            .copied()
            .fold(None, |b: Option<(usize, f64)>, x| match b {
                Some(b) if b.1 >= x.1 - 1e-12 => Some(b),
                _ => Some(x),
            })
            .expect("actions");
        let label = g.action_label(&g.actions[best.0]);
        assert_eq!(label == "destroy lid (mill)", mills, "{s}: {label}");
    }
    let (a, e) = learnt("V");
    assert_eq!(a, "destroy lid (mill)", "V");
    assert!(
        e.std_time < 1e-3 && (e.success_probability - 1.0).abs() < 1e-9,
        "V: {e:?}"
    );
}
