//! The .pomdp reader on the classic benchmark models of tests/fixtures/pomdp.

use crate::common;

use common::{bench, cap_graph};
use dsm_runtime::pomdp::parse;

#[test]
fn classic_models_parse_with_their_sizes() {
    for (file, s, a, o, gamma) in [
        ("tiger.95.pomdp", 2, 3, 2, 0.95),
        ("tiger.aaai.pomdp", 2, 3, 2, 0.75),
        ("1d.pomdp", 4, 2, 2, 0.75),
    ] {
        let m = parse(&bench(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(
            (m.states.len(), m.actions.len(), m.observations.len()),
            (s, a, o),
            "{file}"
        );
        assert!(
            (m.discount - gamma).abs() < 1e-12,
            "{file}: discount {}",
            m.discount
        );
    }
}

#[test]
fn tiger_rewards_and_observations_read_right() {
    let m = parse(&bench("tiger.95.pomdp")).expect("tiger");
    let listen = m
        .actions
        .iter()
        .position(|a| a == "listen")
        .expect("listen");
    let open_left = m
        .actions
        .iter()
        .position(|a| a == "open-left")
        .expect("open-left");
    assert_eq!(m.reward(listen, 0), -1.0);
    assert_eq!(m.reward(open_left, 0), -100.0);
    assert_eq!(m.reward(open_left, 1), 10.0);
    assert_eq!(m.o[listen][0], [0.85, 0.15]);
    assert_eq!(m.start, [0.5, 0.5]);
}

#[test]
fn bad_files_get_a_line_number() {
    let e = parse("discount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nT: 0 : 0 : 5 1\n")
        .expect_err("bad state");
    assert_eq!(e.line, 5);
    assert!(e.kind.to_string().contains("unknown state `5`"), "{e}");
    let e = parse("discount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nT: 0\n0.5 0.5\n0.2 0.2\nO: 0 uniform\n").expect_err("row sum");
    assert!(e.to_string().contains("does not sum to 1"), "{e}");
}

/// The flat model of `cap_graph`, written by hand: states s<node>h<stuck>; start with
/// P(stuck) = 0.25; goal (s0) and failure (s1) absorb; observations from the end state.
const CAP_BY_HAND: &str = "
discount: 0.9
values: reward
states: s0h0 s0h1 s1h0 s1h1 s2h0 s2h1 s3h0 s3h1
actions: remove-cap-gripper give-up
observations: moved not-moved absent none
start: 0 0 0 0 0.75 0.25 0 0
T: * : s0h0 : s0h0 1
T: * : s0h1 : s0h1 1
T: * : s1h0 : s1h0 1
T: * : s1h1 : s1h1 1
T: remove-cap-gripper : s2h0 : s0h0 1
T: remove-cap-gripper : s2h1 : s3h1 1
T: remove-cap-gripper : s3h0 : s0h0 1
T: remove-cap-gripper : s3h1 : s3h1 1
T: give-up : s2h0 : s1h0 1
T: give-up : s2h1 : s1h1 1
T: give-up : s3h0 : s1h0 1
T: give-up : s3h1 : s1h1 1
O: remove-cap-gripper : s0h0 1 0 0 0
O: remove-cap-gripper : s0h1 1 0 0 0
O: remove-cap-gripper : s1h0 1 0 0 0
O: remove-cap-gripper : s1h1 1 0 0 0
O: remove-cap-gripper : s2h0 0 1 0 0
O: remove-cap-gripper : s2h1 0 1 0 0
O: remove-cap-gripper : s3h0 0 1 0 0
O: remove-cap-gripper : s3h1 0 1 0 0
O: give-up : * 0 0 0 1
R: remove-cap-gripper : s2h0 : s0h0 : * -12
R: remove-cap-gripper : s2h1 : s3h1 : * -5
R: remove-cap-gripper : s3h0 : s0h0 : * -7
R: remove-cap-gripper : s3h1 : s3h1 : * -2
R: give-up : s2h0 : s1h0 : * -100
R: give-up : s2h1 : s1h1 : * -100
R: give-up : s3h0 : s1h0 : * -100
R: give-up : s3h1 : s1h1 : * -100
";

#[test]
fn the_writer_matches_a_model_written_by_hand() {
    let g = cap_graph();
    g.validate().expect("a consistent graph");
    let flat = dsm_runtime::pomdp::flatten(&g, None, 0.9).expect("flattens");
    let by_hand = parse(CAP_BY_HAND).expect("the hand-written model parses");
    // Same transitions, observations, start and expected rewards.
    assert_eq!(flat.states, by_hand.states);
    assert_eq!(flat.actions, by_hand.actions);
    assert_eq!(flat.start, by_hand.start);
    assert_eq!(flat.t, by_hand.t);
    assert_eq!(flat.o, by_hand.o);
    for a in 0..2 {
        for s in 0..8 {
            assert_eq!(flat.reward(a, s), by_hand.reward(a, s), "R({a}, {s})");
        }
    }
    // And the written text reads back to the same model.
    assert_eq!(parse(&flat.to_text()).expect("parses"), flat);
}

#[test]
fn rewards_are_written_as_expected_values_and_read_back() {
    let g = cap_graph();
    let flat = dsm_runtime::pomdp::flatten(&g, None, 0.9).expect("flattens");
    let text = flat.to_text();
    // Every reward line is `R: a : s : * : * r`: no per-transition rows for SARSOP to densify.
    let rewards: Vec<&str> = text.lines().filter(|l| l.starts_with("R:")).collect();
    assert!(!rewards.is_empty());
    for l in &rewards {
        let fields: Vec<&str> = l.split(':').map(str::trim).collect();
        assert_eq!(fields.len(), 5, "{l}");
        assert!(fields[3] == "*" && fields[4].starts_with("* "), "{l}");
    }
    // One number per state: the attempt on the cap (action 0) in s2 when it is free (h0,
    // state 4 of the list): entries name actions and states by position.
    assert!(text.contains("R: 0 : 4 : * : * -12\n"), "{text}");
    // Defaults, then exceptions: the loops of actions a state does not offer are one
    // `identity`, the most common observation row one `*` line.
    assert!(
        text.contains("T: 1\nidentity\n") || text.contains("T: 0\nidentity\n"),
        "{text}"
    );
    assert!(text.lines().any(|l| l.starts_with("O: 0 : * ")), "{text}");
    let back = parse(&text).expect("parses");
    assert_eq!(back, flat);
    for a in 0..flat.actions.len() {
        for s in 0..flat.states.len() {
            assert_eq!(back.reward(a, s), flat.reward(a, s));
        }
    }
}

#[test]
fn an_expected_reward_line_is_overridden_by_later_lines_and_overrides_earlier_ones() {
    let text = "discount: 0.9\nvalues: reward\nstates: 3\nactions: 1\nobservations: 1\n\
        T: 0 : 0 : 1 0.5\nT: 0 : 0 : 2 0.5\nT: 0 : 1 : 1 1\nT: 0 : 2 : 2 1\nO: 0 : * : * 1\n\
        R: 0 : 1 : 1 : * 9\nR: 0 : 1 : * : * -3\nR: 0 : 0 : * : * -4\nR: 0 : 0 : 2 : * -6\n";
    let m = parse(text).expect("parses");
    // State 0: -4 towards state 1, -6 towards state 2 (the later line); state 1: -3 (the
    // earlier 9 is replaced); only next states T reaches are stored.
    assert_eq!(m.reward(0, 0), -5.0);
    assert_eq!(m.reward(0, 1), -3.0);
    assert_eq!(m.reward(0, 2), 0.0);
    assert_eq!(m.r[0][1].len(), 1);
}

#[test]
fn flattening_refuses_what_solvers_cannot_take() {
    let g = cap_graph();
    assert!(
        dsm_runtime::pomdp::flatten(&g, None, 1.0).is_err(),
        "discount must be below 1"
    );
    assert!(dsm_runtime::pomdp::flatten(&g, Some("nope"), 0.9).is_err());
}

/// `export --format pomdp` writes only what the scenario reaches: a condition at prior 0
/// or 1 is a constant (at most half the pairs of the cap's one variable stay, fewer where a
/// graph state is then out of reach), and every state it
/// keeps has the dense model's transitions, observations and rewards, under the same names
/// (pairs no assignment leads to, such as the goal of the stuck cap, go at any prior).
#[test]
fn the_reachable_export_is_the_dense_model_restricted() {
    use dsm_runtime::pomdp::{Layout, flatten_as};
    for prior in [0.0, 0.25, 1.0] {
        let mut g = cap_graph();
        g.hidden[0].prior = prior;
        let dense = flatten_as(&g, None, 0.9, Layout::Dense).expect("dense");
        let kept = flatten_as(&g, None, 0.9, Layout::Reachable).expect("reachable");
        let constant = prior == 0.0 || prior == 1.0;
        assert!(
            !kept.states.is_empty()
                && kept.states.len() < dense.states.len()
                && (!constant || kept.states.len() * 2 <= dense.states.len()),
            "prior {prior}: {} of {}",
            kept.states.len(),
            dense.states.len()
        );
        let at = |name: &str| {
            dense
                .states
                .iter()
                .position(|s| s == name)
                .expect("in dense")
        };
        for (s, name) in kept.states.iter().enumerate() {
            let d = at(name);
            assert_eq!(kept.start[s], dense.start[d], "start {name}");
            for a in 0..kept.actions.len() {
                let named = |m: &dsm_runtime::pomdp::Pomdp, row: usize| -> Vec<(String, f64)> {
                    m.t[a][row]
                        .iter()
                        .map(|(&s2, &p)| (m.states[s2].clone(), p))
                        .collect()
                };
                assert_eq!(named(&kept, s), named(&dense, d), "T {name}");
                assert_eq!(kept.o[a][s], dense.o[a][d], "O {name}");
                assert_eq!(kept.reward(a, s), dense.reward(a, d), "R {name}");
            }
        }
        assert_eq!(parse(&kept.to_text()).expect("parses"), kept);
    }
}
