//! Selective disassembly: parts that cannot matter for the targets stay in place, and the
//! optimum does not change.

use crate::common;

use dsm_builder::build::GraphOptions;
use dsm_runtime::model::graph::Graph;
use dsm_runtime::solve::exact;
use std::path::Path;

/// The exact optimum of every scenario (and of the declared priors).
fn optima(g: &Graph) -> Vec<(String, f64, f64)> {
    let mut scenarios: Vec<Option<String>> = vec![None];
    scenarios.extend(g.scenarios.iter().map(|s| Some(s.name.clone())));
    scenarios
        .into_iter()
        .map(|s| {
            let p = g.priors(s.as_deref()).expect("priors");
            let e = exact::solve(g, &p).expect("exact").evaluation;
            (s.unwrap_or_default(), e.total_reward, e.success_probability)
        })
        .collect()
}

fn assert_same_optima(what: &str, reduced: &Graph, full: &Graph) {
    for ((s, r, p), (_, fr, fp)) in optima(reduced).into_iter().zip(optima(full)) {
        assert!(
            (r - fr).abs() < 1e-9 && (p - fp).abs() < 1e-12,
            "{what} {s}: reduced {r} ({p}) vs full {fr} ({fp})"
        );
    }
}

fn all_parts() -> GraphOptions {
    GraphOptions {
        all_parts: true,
        ..GraphOptions::default()
    }
}

fn selective() -> GraphOptions {
    GraphOptions {
        all_parts: false,
        ..GraphOptions::default()
    }
}

#[test]
fn selection_keeps_the_optimum_of_every_example() {
    for product in ["motor_one_lid", "motor_two_lids", "angle_grinder"] {
        for system in ["A", "B"] {
            let reduced = common::compile_with(product, system, selective()).expect("compiles");
            let full = common::compile_with(product, system, all_parts()).expect("compiles");
            assert_same_optima(&format!("{product}/{system}"), &reduced, &full);
        }
    }
}

/// The two-box fixture through the front end, with or without the selection.
fn lidbox_x2(opts: GraphOptions) -> Graph {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let world = dsm_pipeline::disk_world();
    let spec = root.join("tests/fixtures/step/lidbox_x2.dsm");
    let options = dsm_pipeline::CompileOptions {
        geometry: dsm_geometry::psi::Options {
            sampled: 512,
            tolerance_mm: 0.1,
        },
        graph: opts,
        cache_dir: None,
    };
    match dsm_pipeline::compile_spec(&world, &spec, None, &options) {
        Ok(c) => c.graph,
        Err(f) => panic!(
            "lidbox_x2 compiles: {:?}",
            f.errors
                .iter()
                .map(|e| e.diagnostic().message)
                .collect::<Vec<_>>()
        ),
    }
}

#[test]
fn a_second_box_beside_the_target_stays_in_place() {
    let reduced = lidbox_x2(selective());
    let full = lidbox_x2(all_parts());
    let in_plan = common::in_plan(&reduced);
    assert_eq!(
        in_plan,
        [
            "battery_1",
            "screw_1",
            "screw_2",
            "screw_3",
            "screw_4",
            "lid_1"
        ]
    );
    // The full graph also orders the second box's 6 parts: many more states.
    assert!(
        reduced.states.len() * 5 < full.states.len(),
        "{} vs {}",
        reduced.states.len(),
        full.states.len()
    );
    assert_same_optima("lidbox_x2", &reduced, &full);
    // Nothing of the second box is ever acted on.
    for a in &reduced.actions {
        if let Some(part) = a.part {
            assert!(reduced.parts[part].in_plan, "{}", reduced.action_label(a));
        }
    }
}
