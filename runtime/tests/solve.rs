//! Planners on a model whose optimum is computed by hand.

use crate::common;

use common::cap_graph;
use dsm_runtime::solve::{deterministic, exact};

#[test]
fn the_exact_planner_finds_the_hand_computed_optimum() {
    // Try the cap (12 s; 5 s when stuck, P = 0.25), give up (-100) if it is stuck:
    // value 0.75 * -12 + 0.25 * (-5 - 100) = -35.25; time 0.75 * 12 + 0.25 * 5 = 10.25.
    let g = cap_graph();
    let p = exact::solve(&g, &[0.25]).expect("solves");
    assert!(
        (p.evaluation.total_reward + 35.25).abs() < 1e-12,
        "{:?}",
        p.evaluation
    );
    assert!((p.evaluation.expected_time - 10.25).abs() < 1e-12);
    assert!((p.evaluation.success_probability - 0.75).abs() < 1e-12);
    let std = (0.75f64 * 144.0 + 0.25 * 25.0 - 10.25f64.powi(2)).sqrt();
    assert!((p.evaluation.std_time - std).abs() < 1e-9);
    assert_eq!(p.first_actions, vec![(1.0, Some(0))]);
    // Certainly stuck: attempting costs 5 s and the cap is lost anyway; give up at once.
    let sure = exact::solve(&g, &[1.0]).expect("solves");
    assert_eq!(
        (sure.evaluation.total_reward, sure.first_actions[0].1),
        (-100.0, Some(1))
    );
}

#[test]
fn the_deterministic_baseline_tries_then_replans() {
    let g = cap_graph();
    let d = deterministic::solve(&g, &[0.25]).expect("solves");
    // It tries the cap (nominally free); when stuck it learns so, finds no plan, gives up.
    assert!(
        (d.evaluation.total_reward + 35.25).abs() < 1e-12,
        "{:?}",
        d.evaluation
    );
    assert_eq!(d.first_action, Some(0));
}

#[test]
fn noisy_feedback_is_refused_with_a_reason() {
    let mut g = cap_graph();
    if let Some(f) = g.observers.feedback.as_mut() {
        f.p_fp = 0.1;
    }
    let e = exact::solve(&g, &[0.25]).err().expect("refused");
    assert!(e.to_string().contains("noisy"), "{e}");
}

/// The cap's best value when each attempt frees a free cap with probability `s`: the best
/// of "try m times, then give up" (the belief only moves toward stuck, so the optimum is
/// one of these), summed attempt by attempt. F(j) = P(the first j attempts fail).
fn best_threshold_value(q: f64, s: f64) -> (f64, usize) {
    let fail = |j: i32| q + (1.0 - q) * (1.0 - s).powi(j);
    let mut best = (-100.0, 0);
    let mut v = 0.0;
    for m in 1..200 {
        let (moved, failed) = if m == 1 { (-12.0, -5.0) } else { (-7.0, -2.0) };
        v += (fail(m - 1) - fail(m)) * moved + fail(m) * failed;
        let total = v - 100.0 * fail(m);
        if total > best.0 + 1e-12 {
            best = (total, m as usize);
        }
    }
    best
}

#[test]
fn a_gripper_that_slips_is_retried_while_a_free_cap_stays_likely() {
    // Prior 0.25 stuck; a free cap comes off 9 times in 10. After one failure P(stuck) =
    // 0.25 / 0.325 = 0.77, and retrying (2 s) still beats giving up (100): the planner
    // retries as long as the hand-computed threshold policy does, and no longer.
    let g = common::slipping_cap_graph(0.9);
    let p = exact::solve(&g, &[0.25]).expect("solves");
    let (value, tries) = best_threshold_value(0.25, 0.9);
    assert!(
        (p.evaluation.total_reward - value).abs() < 1e-9,
        "{} vs {value}",
        p.evaluation.total_reward
    );
    // One decision per belief on the way: the first try, then a retry after each failure
    // up to the threshold, then giving up.
    let retries: Vec<_> = p.decisions.iter().filter(|d| d.state == 3).collect();
    assert_eq!(retries.len(), tries, "{:?}", p.decisions);
    assert_eq!(
        retries.iter().filter(|d| d.action == Some(2)).count(),
        tries - 1
    );
    assert_eq!(retries.iter().filter(|d| d.action == Some(3)).count(), 1);
    // The belief after k failures: P(stuck) = 0.25 / (0.25 + 0.75 * 0.1^k).
    let mut stuck: Vec<f64> = retries.iter().map(|d| d.marginals[0]).collect();
    stuck.sort_by(f64::total_cmp);
    for (k, m) in stuck.iter().enumerate() {
        let expected = 0.25 / (0.25 + 0.75 * 0.1f64.powi(k as i32 + 1));
        assert!((m - expected).abs() < 1e-12, "{m} vs {expected}");
    }
    assert_eq!(p.error_bound, 0.0);
}

#[test]
fn a_slip_that_teaches_nothing_is_retried_as_a_fixed_point() {
    // Never stuck (prior 0): a failure is bad luck and the belief stays; retrying until
    // it works is worth -7 - 2 * 0.1 / 0.9 from state 3, so -10.8 + 0.1 * (-5 + that)
    // from the start, an expected 12.0222 s.
    let g = common::slipping_cap_graph(0.9);
    let p = exact::solve(&g, &[0.0]).expect("solves");
    let retry = -7.0 - 2.0 * 0.1 / 0.9;
    let value = 0.9 * -12.0 + 0.1 * (-5.0 + retry);
    assert!(
        (p.evaluation.total_reward - value).abs() < 1e-12,
        "{:?}",
        p.evaluation
    );
    assert!((p.evaluation.success_probability - 1.0).abs() < 1e-12);
    // Time: E[T] as the value; E[T^2] from the geometric number of retries.
    assert!((p.evaluation.expected_time + value).abs() < 1e-12);
}

#[test]
fn retrying_until_stuck_is_certain_states_its_error_bound() {
    // Giving up only once unreachable: the planner retries until P(free) < 1e-12 (12
    // failures at 0.1 each), takes the cap as stuck and gives up; the mass so moved
    // bounds the error and is reported.
    let mut g = common::slipping_cap_graph(0.9);
    g.give_up = dsm_runtime::model::graph::GiveUp::Unreachable;
    let p = exact::solve(&g, &[0.25]).expect("solves");
    let retries = p.decisions.iter().filter(|d| d.state == 3).count();
    let free_after = |k: i32| 0.75 * 0.1f64.powi(k) / (0.25 + 0.75 * 0.1f64.powi(k));
    let settles = (1..).find(|&k| free_after(k) < 1e-12).expect("settles");
    assert_eq!(retries, settles as usize);
    assert!(
        p.error_bound > 0.0 && p.error_bound < 1e-9,
        "{}",
        p.error_bound
    );
    assert!((p.evaluation.success_probability - 0.75).abs() < 1e-9);
}

#[test]
fn a_slip_whose_chance_depends_on_two_conditions_is_refused_with_a_reason() {
    // The cap may also be glued: a failure is then bad luck, stuck or glued, and what it
    // teaches is about the pair, which no prior per variable holds.
    use dsm_runtime::model::graph::{ActionKind, Case, Hidden};
    let mut g = common::slipping_cap_graph(0.9);
    g.hidden.push(Hidden {
        name: "cap_glued".into(),
        kind: "glued".into(),
        part: 0,
        with: None,
        prior: 0.5,
    });
    let both = |table: &str, p| Case {
        vars: vec![0, 1],
        table: table.into(),
        p,
    };
    for a in g
        .actions
        .iter_mut()
        .filter(|a| a.kind == ActionKind::Remove)
    {
        a.outcomes[0].cases = vec![both("1000", 0.9)];
        a.outcomes[1].cases = vec![both("1000", 0.1), both("0111", 1.0)];
    }
    let e = exact::solve(&g, &[0.25, 0.5]).err().expect("refused");
    assert!(e.to_string().contains("several hidden variables"), "{e}");
    assert!(e.to_string().contains("--planner sarsop"), "{e}");
}
