//! The belief filter, the executor, the simulator, sessions with journals and the protocol,
//! on graphs small enough to compute by hand.

use crate::common;

use common::cap_graph;
use dsm_runtime::belief::{Belief, BeliefError};
use dsm_runtime::model::graph::{Case, Feedback, Graph};
use dsm_runtime::model::key::ActionKey;
use dsm_runtime::model::observation::Observation;
use dsm_runtime::planner::{self, Deterministic, Exact, Planner, QLearning};
use dsm_runtime::policy::PolicyFile;
use dsm_runtime::protocol;
use dsm_runtime::session::Session;
use dsm_runtime::simulate;

/// The cap, but unscrewing a sound cap succeeds only with probability 0.9.
fn flaky_cap() -> Graph {
    let mut g = cap_graph();
    for a in [0, 2] {
        let o = &mut g.actions[a].outcomes;
        o[0].cases = vec![Case {
            vars: vec![0],
            table: "10".into(),
            p: 0.9,
        }];
        o[1].cases = vec![
            Case {
                vars: vec![0],
                table: "10".into(),
                p: 0.1,
            },
            Case {
                vars: vec![0],
                table: "01".into(),
                p: 1.0,
            },
        ];
    }
    g.validate().expect("a valid graph");
    g
}

fn attempt(g: &Graph) -> ActionKey {
    ActionKey::of(&g.actions[0])
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

#[test]
fn a_failed_attempt_gives_the_hand_computed_posterior() {
    // P(stuck) = 0.3; a sound cap fails with 0.1: P(stuck | failed) = 0.3 / (0.3 + 0.07).
    let g = flaky_cap();
    let mut b = Belief::new(&g, &[0.3]);
    let key = attempt(&g);
    assert!(close(b.predict(&g, key, Observation::NotMoved), 0.37));
    assert!(close(b.predict(&g, key, Observation::Moved), 0.63));
    b.update(&g, key, Observation::NotMoved).expect("possible");
    assert!(close(b.marginal(0), 0.3 / 0.37), "{}", b.marginal(0));
    assert_eq!(b.likeliest_state(), Some(3));
    // A second failure: 0.3 / (0.3 + 0.7 * 0.01).
    b.update(&g, ActionKey::of(&g.actions[2]), Observation::NotMoved)
        .expect("possible");
    assert!(close(b.marginal(0), 0.3 / 0.307));
    let total: f64 = b.mass.values().flatten().sum();
    assert!(close(total, 1.0));
}

#[test]
fn noisy_feedback_splits_the_belief_over_graph_states() {
    // The pose check reports "not moved" for a stuck cap with 0.9, for a moved one with 0.2.
    let mut g = cap_graph();
    g.observers.feedback = Some(Feedback {
        observer: "pose".into(),
        p_tp: 0.9,
        p_fp: 0.2,
    });
    let mut b = Belief::new(&g, &[0.3]);
    b.update(&g, attempt(&g), Observation::NotMoved)
        .expect("possible");
    // Moved but misreported: 0.7 * 0.2; stuck and reported: 0.3 * 0.9.
    let evidence = 0.7 * 0.2 + 0.3 * 0.9;
    assert!(close(b.state_probability(g.goal), 0.14 / evidence));
    assert!(close(b.state_probability(3), 0.27 / evidence));
    assert!(close(b.marginal(0), 0.27 / evidence));
    assert_eq!(b.likeliest_state(), Some(3));
}

#[test]
fn an_impossible_report_is_a_clear_error_not_a_nan() {
    let g = cap_graph();
    let mut b = Belief::new(&g, &[0.0]);
    let before = b.clone();
    let err = b
        .update(&g, attempt(&g), Observation::NotMoved)
        .expect_err("a sound cap always comes off");
    assert!(matches!(err, BeliefError::Contradiction { .. }));
    let text = err.to_string();
    assert!(
        text.starts_with(
            "observation contradicts the model: `not_moved` after `remove cap (gripper)`"
        ),
        "{text}"
    );
    // A report the feedback cannot give at all.
    assert!(b.update(&g, attempt(&g), Observation::Destroyed).is_err());
    assert_eq!(b.base, before.base);
}

#[test]
fn predictions_over_all_reports_sum_to_one() {
    for g in [cap_graph(), flaky_cap()] {
        for q in [0.0, 0.3, 1.0] {
            let b = Belief::new(&g, &[q]);
            let total: f64 = Observation::ALL
                .iter()
                .map(|&z| b.predict(&g, attempt(&g), z))
                .sum();
            assert!(close(total, 1.0), "q = {q}: {total}");
        }
    }
}

fn policy(g: &Graph, planner: &dyn Planner, prior: f64) -> PolicyFile {
    let mut g = g.clone();
    g.hidden[0].prior = prior;
    planner::solve(planner, &g, None).expect("solves")
}

#[test]
fn simulation_matches_the_exact_evaluation_and_ignores_the_thread_count() {
    let file = policy(&flaky_cap(), &Deterministic, 0.25);
    let exec = file.executor();
    let cfg = simulate::Config {
        episodes: 20_000,
        seed: 7,
        truth: None,
    };
    let run = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("a pool")
            .install(|| simulate::run(&exec, &cfg))
    };
    let one = run(1);
    assert_eq!(one, run(2));
    let e = file.evaluation;
    let stderr = e.std_time / (cfg.episodes as f64).sqrt();
    assert!(
        (one.mean_time - e.expected_time).abs() < 4.0 * stderr,
        "simulated {} vs exact {}",
        one.mean_time,
        e.expected_time
    );
    assert!((one.success_rate - e.success_probability).abs() < 0.02);
}

#[test]
fn with_the_truth_fixed_the_exact_policy_gives_up_after_one_failure() {
    // Stuck cap: the exact policy tries once (P = 0.25 of stuck), sees it fail, gives up.
    let file = policy(&cap_graph(), &Exact, 0.25);
    let ep = simulate::episode(&file.executor(), 1, 0, Some(&[true]));
    let labels: Vec<String> = ep
        .steps
        .iter()
        .map(|(k, z)| format!("{} -> {}", k.label(&file.graph), z.name()))
        .collect();
    assert_eq!(
        labels,
        ["remove cap (gripper) -> not_moved", "give up -> none"]
    );
    assert!(!ep.success);
    assert!(close(ep.time_s, 5.0));
}

#[test]
fn policy_files_round_trip_and_refuse_foreign_files() {
    for p in [
        &Deterministic as &dyn Planner,
        &Exact,
        &QLearning(Default::default()),
    ] {
        let file = policy(&cap_graph(), p, 0.25);
        let back = PolicyFile::from_json(&file.to_json()).expect("reads back");
        assert_eq!(back, file);
    }
    assert!(
        PolicyFile::from_json("{\"format\": \"dsm-graph\"}")
            .unwrap_err()
            .to_string()
            .contains("dsmc solve")
    );
}

fn temp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("dsm-runtime-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

#[test]
fn a_resumed_journal_gives_back_the_exact_belief() {
    let file = policy(&flaky_cap(), &Deterministic, 0.3);
    let text = file.to_json();
    let journal = temp("resume.jsonl");
    let mut s = Session::new(&file, "cap.policy.json".as_ref(), &text, Some(&journal))
        .expect("journal created");
    s.report_observation(0, Observation::NotMoved)
        .expect("accepted");
    let belief = s.progress.belief.clone();
    let next = s.next();
    drop(s);
    // A crash mid-write leaves a torn line: it was never acknowledged and is dropped.
    let mut raw = std::fs::read_to_string(&journal).expect("journal");
    raw.push_str("{\"event\":\"action\",\"st");
    std::fs::write(&journal, raw).expect("tear");
    let mut r = Session::resume(&file, &text, &journal).expect("resumes");
    assert_eq!(r.progress.belief, belief);
    assert_eq!(r.next(), next);
    assert!(close(r.progress.belief.marginal(0), 0.3 / 0.37));
    r.report_observation(1, Observation::Moved)
        .expect("accepted");
    let lines = std::fs::read_to_string(&journal).expect("journal");
    assert_eq!(lines.lines().count(), 3, "{lines}");
    assert!(
        lines
            .lines()
            .all(|l| serde_json::from_str::<serde_json::Value>(l).is_ok())
    );
    // The same journal under another policy is refused (once the session using it ended:
    // until then it is locked).
    drop(r);
    let other = policy(&flaky_cap(), &Deterministic, 0.5);
    let err = Session::resume(&other, &other.to_json(), &journal)
        .err()
        .expect("refused");
    assert!(err.to_string().contains("another policy"), "{err}");
    // An existing journal is never overwritten by a new session.
    assert!(Session::new(&file, "x".as_ref(), &text, Some(&journal)).is_err());
}

#[test]
fn the_protocol_answers_bad_lines_and_carries_on() {
    let file = policy(&cap_graph(), &Exact, 0.25);
    let mut s = Session::new(&file, "cap.json".as_ref(), &file.to_json(), None).expect("session");
    let long = format!(
        "{{\"type\":\"status\",\"pad\":\"{}\"}}",
        "x".repeat(protocol::MAX_LINE)
    );
    let input = [
        "this is not json",
        "{\"type\":\"dance\"}",
        "{\"step\":0}",
        "{\"type\":\"observation\",\"step\":3,\"result\":\"moved\"}",
        "{\"type\":\"observation\",\"step\":0,\"result\":\"sideways\"}",
        "{\"type\":\"observation\",\"result\":\"moved\"}",
        &long,
        "{\"type\":\"belief\"}",
        "{\"type\":\"observation\",\"step\":0,\"result\":\"moved\"}",
    ]
    .join("\n")
        + "\n";
    let mut out = Vec::new();
    let end = protocol::serve(&mut s, &mut input.as_bytes(), &mut out).expect("io");
    assert_eq!(end, protocol::End::Finished);
    let replies: Vec<serde_json::Value> = String::from_utf8(out)
        .expect("utf-8")
        .lines()
        .map(|l| serde_json::from_str(l).expect("every reply is JSON"))
        .collect();
    let kinds: Vec<&str> = replies
        .iter()
        .map(|r| r["code"].as_str().or(r["type"].as_str()).unwrap_or("?"))
        .collect();
    assert_eq!(
        kinds,
        [
            "hello",
            "action",
            "bad_json",
            "unknown_type",
            "bad_message",
            "unexpected",
            "bad_value",
            "bad_message",
            "too_long",
            "belief",
            "done"
        ]
    );
    assert_eq!(replies[1]["label"], "remove cap (gripper)");
    assert_eq!(replies.last().expect("done")["success"], true);
}
