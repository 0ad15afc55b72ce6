//! Graphs compiled with symmetry (twin screws share states): the same optimum as the plain
//! graph, executed on the right physical parts, and the N-screw family solved at N = 20.

use crate::common;

use common::compile_with;
use dsm_builder::build::GraphOptions;
use dsm_runtime::model::graph::Graph;
use dsm_runtime::model::observation::Observation;
use dsm_runtime::planner::{self, Exact};
use dsm_runtime::session::{Request, Session};

fn symmetric() -> GraphOptions {
    GraphOptions {
        symmetry: true,
        ..GraphOptions::default()
    }
}

/// Declared priors that send the two-lid motor's policy to the small lid and make it take
/// the last twin (screw 5, the doubtful one there) first, so that renamings happen.
fn doubt_the_last_twin(g: &mut Graph) {
    for h in &mut g.hidden {
        h.prior = match h.name.as_str() {
            "screw1_stuck" | "screw2_stuck" => 0.6,
            "screw5_stuck" => 0.4,
            _ => 0.05,
        };
    }
}

fn pair(product: &str, system: &str) -> (Graph, Graph) {
    let plain = compile_with(product, system, GraphOptions::default()).expect("plain");
    let sym = compile_with(product, system, symmetric()).expect("symmetric");
    (plain, sym)
}

#[test]
fn symmetric_graphs_are_smaller_and_have_the_same_optimum() {
    for (product, system) in [
        ("motor_one_lid", "B"),
        ("motor_two_lids", "A"),
        ("motor_two_lids", "B"),
    ] {
        let (plain, sym) = pair(product, system);
        assert!(!sym.symmetry.is_empty(), "{product}: twin screws found");
        assert!(sym.states.len() < plain.states.len(), "{product}");
        for s in ["I", "II", "III", "IV", "V"] {
            let a = planner::solve(&Exact, &plain, Some(s))
                .expect("plain")
                .evaluation;
            let b = planner::solve(&Exact, &sym, Some(s))
                .expect("sym")
                .evaluation;
            for (x, y) in [
                (a.total_reward, b.total_reward),
                (a.expected_time, b.expected_time),
                (a.std_time, b.std_time),
                (a.success_probability, b.success_probability),
            ] {
                assert!(
                    (x - y).abs() < 1e-9,
                    "{product} {system} {s}: {a:?} vs {b:?}"
                );
            }
        }
        // Planners that do not follow renamings refuse, and say what to do.
        let err = planner::solve(&planner::Deterministic, &sym, Some("III")).expect_err("refused");
        assert!(err.to_string().contains("without --symmetry"), "{err}");
    }
}

#[test]
fn symmetric_policies_execute_exactly_what_was_evaluated() {
    let (_, mut sym) = pair("motor_two_lids", "A");
    // Declared priors that make the policy take the last twin first, so that renamings
    // happen on the way (scenarios II and IV take twins in order).
    doubt_the_last_twin(&mut sym);
    for scenario in [Some("II"), Some("IV"), None] {
        let file = planner::solve(&Exact, &sym, scenario).expect("solves");
        let exec = file.executor();
        let (time, _, success) = common::played_expectation(&exec, &file.priors);
        let e = file.evaluation;
        assert!(
            (time - e.expected_time).abs() < 1e-6,
            "{scenario:?}: {time} vs {e:?}"
        );
        assert!((success - e.success_probability).abs() < 1e-9);
        let misses = exec.misses.load(std::sync::atomic::Ordering::Relaxed);
        assert_eq!(misses, 0, "{scenario:?}");
    }
}

#[test]
fn a_cell_is_always_told_the_physical_screw() {
    // Doubtful large-lid screws (0.6) send the policy to the small lid (screws 3-5, twins);
    // screw 5 is the doubtful one there (0.4), so it is tried first - the last twin, which
    // makes the graph rename the others. The cell says screw 4 is stuck. Whatever renaming
    // the graph does, the session must name screws as they are on the product, try each at
    // most once, and recover through the large lid.
    let (_, mut sym) = pair("motor_two_lids", "A");
    doubt_the_last_twin(&mut sym);
    let file = planner::solve(&Exact, &sym, None).expect("solves");
    let text = file.to_json();
    let mut s = Session::new(&file, "m2.json".as_ref(), &text, None).expect("session");
    let mut asked = vec![];
    while let Request::Action { step, action } = s.next() {
        let label = s.physical_label(action);
        let z = if label.contains("screw4") {
            Observation::NotMoved
        } else if action.kind == dsm_runtime::model::graph::ActionKind::Destroy {
            Observation::Destroyed
        } else {
            Observation::Moved
        };
        asked.push(format!("{label} -> {}", z.name()));
        s.report_observation(step, z).expect("consistent");
        assert!(asked.len() < 30, "{asked:?}");
    }
    let report = s.report();
    assert!(report.success, "{asked:?}");
    assert_eq!(
        asked[0], "remove screw5 (screwdriver) -> moved",
        "{asked:?}"
    );
    assert!(
        asked.contains(&"remove screw4 (screwdriver) -> not_moved".to_string()),
        "the small lid's screws are tried, screw 4 among them: {asked:?}"
    );
    let screws: Vec<&String> = asked.iter().filter(|a| a.contains("screwdriver")).collect();
    // Each physical screw is asked for at most once, and screw 4 is the one that stuck.
    let mut names: Vec<&str> = screws
        .iter()
        .filter_map(|a| a.split_whitespace().nth(1))
        .collect();
    let count = names.len();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), count, "{asked:?}");
    assert!(
        asked
            .iter()
            .all(|a| !a.ends_with("not_moved") || a.contains("screw4")),
        "{asked:?}"
    );
    assert_eq!(report.steps.len(), asked.len());
    for (r, a) in report.steps.iter().zip(&asked) {
        assert!(a.starts_with(&r.what), "report {} vs asked {a}", r.what);
    }
}

fn lid_family(n: usize, opts: GraphOptions) -> Graph {
    use dsm_frontend::source::FsProvider;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let meshes = std::fs::canonicalize(root.join("examples/meshes/lid_family")).expect("meshes");
    let dir = std::env::temp_dir().join(format!("dsm-sym-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp");
    let spec = dir.join("lid.dsm");
    std::fs::write(
        &spec,
        dsm_geometry::synthetic::lid_family_spec(n, 0.2, &meshes),
    )
    .expect("spec");
    let checked = dsm_frontend::check(&spec, &FsProvider);
    let model = checked.model.expect("the family spec checks");
    let geometry = dsm_geometry::psi::Options {
        sampled: 512,
        tolerance_mm: 0.1,
    };
    dsm_pipeline::compile(
        &model,
        &checked.db,
        &FsProvider,
        None,
        &dsm_pipeline::CompileOptions {
            geometry,
            graph: opts,
            cache_dir: None,
        },
    )
    .map(|(g, _, _)| g)
    .expect("compiles")
}

#[test]
fn the_n_screw_family_is_solved_exactly_with_twenty_screws() {
    // Small N: the symmetric and the plain graph agree.
    let plain = lid_family(3, GraphOptions::default());
    let sym = lid_family(3, symmetric());
    let a = planner::solve(&Exact, &plain, None)
        .expect("plain")
        .evaluation;
    let b = planner::solve(&Exact, &sym, None).expect("sym").evaluation;
    assert!(
        (a.total_reward - b.total_reward).abs() < 1e-9,
        "{a:?} vs {b:?}"
    );
    // Twenty screws: 67 states instead of millions, and the policy mills the lid at once
    // (the chance that all 20 screws come out is 0.8^20).
    let g = lid_family(20, symmetric());
    assert_eq!(g.symmetry.len(), 1);
    assert_eq!(g.symmetry[0].len(), 20);
    assert!(g.states.len() < 100, "{} states", g.states.len());
    let file = planner::solve(&Exact, &g, None).expect("solves");
    let first = file
        .executor()
        .act(&dsm_runtime::policy::Progress::new(&file))
        .map(|k| k.label(&g));
    assert_eq!(first.as_deref(), Some("destroy lid (mill)"));
    assert!((file.evaluation.success_probability - 1.0).abs() < 1e-12);
    assert!(file.evaluation.std_time < 1e-9);
}
