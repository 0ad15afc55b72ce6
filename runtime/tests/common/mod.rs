//! Graphs small enough to reason about by hand, and the classic benchmark models written
//! for the project (tests/fixtures/pomdp, with their origin in SOURCE.md).
#![allow(dead_code)]

/// A classic model of tests/fixtures/pomdp.
pub fn bench(name: &str) -> String {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures/pomdp")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A graph small enough to flatten by hand: one target `cap` that may be stuck.
pub fn cap_graph() -> dsm_runtime::model::graph::Graph {
    use dsm_runtime::model::graph::*;
    let case = |table: &str| Case {
        vars: vec![0],
        table: table.into(),
        p: 1.0,
    };
    let state = |id, tool, terminal, actions| State {
        id,
        removed: vec![],
        destroyed: vec![],
        tool,
        terminal,
        actions,
    };
    let remove = |id, state, moved_r, failed_r| Action {
        id,
        state,
        kind: ActionKind::Remove,
        part: Some(0),
        tool: Some(0),
        time_s: 2.0,
        motion: None,
        outcomes: vec![
            Outcome {
                result: ActionResult::Moved,
                next: 0,
                reward: moved_r,
                cases: vec![case("10")],
                relabel: Default::default(),
            },
            Outcome {
                result: ActionResult::NotMoved,
                next: 3,
                reward: failed_r,
                cases: vec![case("01")],
                relabel: Default::default(),
            },
        ],
    };
    let give_up = |id, state| Action::give_up(id, state, 1, 100.0);
    Graph {
        format: FORMAT.into(),
        version: VERSION,
        product: "cap".into(),
        system: "A".into(),
        sources: vec![],
        parts: vec![PartInfo {
            name: "cap".into(),
            value_s: 100.0,
            target: true,
            keep: false,
            in_plan: true,
        }],
        tools: vec!["gripper".into()],
        hidden: vec![Hidden {
            name: "cap_stuck".into(),
            kind: "stuck".into(),
            part: 0,
            with: None,
            prior: 0.25,
        }],
        scenarios: vec![],
        observers: Observers {
            feedback: Some(Feedback {
                observer: "pose".into(),
                p_tp: 1.0,
                p_fp: 0.0,
            }),
            direct: vec![],
            inspections: vec![],
        },
        failure_penalty: 100.0,
        give_up: Default::default(),
        start: 2,
        goal: 0,
        failure: 1,
        states: vec![
            state(0, None, Some(Terminal::Goal), vec![]),
            state(1, None, Some(Terminal::Failure), vec![]),
            state(2, None, None, vec![0, 1]),
            state(3, Some(0), None, vec![2, 3]),
        ],
        actions: vec![
            remove(0, 2, -12.0, -5.0),
            give_up(1, 2),
            remove(2, 3, -7.0, -2.0),
            give_up(3, 3),
        ],
        symmetry: vec![],
    }
}

/// [`cap_graph`] with a gripper that moves a free cap only with probability `s`: a
/// failure is then either bad luck or a stuck cap, and each one makes "stuck" likelier.
pub fn slipping_cap_graph(s: f64) -> dsm_runtime::model::graph::Graph {
    use dsm_runtime::model::graph::*;
    let mut g = cap_graph();
    for a in g
        .actions
        .iter_mut()
        .filter(|a| a.kind == ActionKind::Remove)
    {
        a.outcomes[0].cases[0].p = s;
        a.outcomes[1].cases.insert(
            0,
            Case {
                vars: vec![0],
                table: "10".into(),
                p: 1.0 - s,
            },
        );
    }
    g
}
