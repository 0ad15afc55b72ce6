//! The .pomdp reader on the classic benchmark models of ../shared/pomdp-bench.

use dsm_runtime::pomdp::parse;

fn bench(name: &str) -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/pomdp-bench")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|_| {
        panic!(
            "test data missing: {} (the shared/ folder beside the repository)",
            p.display()
        )
    })
}

#[test]
fn classic_models_parse_with_their_sizes() {
    for (file, s, a, o, gamma) in [
        ("tiger.95.POMDP", 2, 3, 2, 0.95),
        ("tiger.aaai.POMDP", 2, 3, 2, 0.75),
        ("1d.POMDP", 4, 2, 2, 0.75),
        ("parr95.95.POMDP", 7, 3, 6, 0.95),
        ("cheese.95.POMDP", 11, 4, 7, 0.95),
        ("shuttle.95.POMDP", 8, 3, 5, 0.95),
        ("4x3.95.POMDP", 11, 4, 6, 0.95),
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
    let m = parse(&bench("tiger.95.POMDP")).expect("tiger");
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
    assert!(e.message.contains("unknown state `5`"), "{}", e.message);
    let e = parse("discount: 0.9\nstates: 2\nactions: 1\nobservations: 1\nT: 0\n0.5 0.5\n0.2 0.2\nO: 0 uniform\n").expect_err("row sum");
    assert!(e.message.contains("does not sum to 1"), "{}", e.message);
}
