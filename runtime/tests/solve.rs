//! Planners on a model whose optimum is computed by hand.

mod common;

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
