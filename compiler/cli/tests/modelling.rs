//! What the language lets a product say, and what the graph makes of it: cuts that help
//! only under a condition (issue "Real-product modelling, round two").

use dsm_frontend::source::MemProvider;
use dsm_geometry::mesh::Mesh;
use dsm_geometry::synthetic::{SynthPart, in_memory};
use dsm_pipeline::CompileOptions;
use dsm_runtime::model::graph::Graph;
use dsm_runtime::planner::{self, Exact};
use std::path::{Path, PathBuf};

fn part(name: &str, kind: &'static str, mesh: Mesh) -> SynthPart {
    SynthPart {
        name: name.into(),
        kind,
        on: None,
        mesh,
    }
}

/// A battery on a strip of tape on a clamped tray; the glue may hold the battery to the
/// tape. Nominally the battery lifts off (+z): nothing but the glue ever needs the knife.
fn glued_battery(glue: f64) -> (MemProvider, PathBuf) {
    let parts = [
        part(
            "tray",
            "base",
            Mesh::cuboid([0.0, 0.0, -5.0], [120.0, 60.0, 0.0]),
        ),
        part(
            "tape",
            "tape",
            Mesh::cuboid([20.0, 10.0, 0.0], [100.0, 50.0, 1.0]),
        ),
        part(
            "battery",
            "battery",
            Mesh::cuboid([10.0, 5.0, 1.0], [110.0, 55.0, 11.0]),
        ),
    ];
    let spec = format!(
        "product phone {{\n  targets: [battery]\n  fixed: [tray]\n  system: cell\n}}\n\n\
         part tray {{\n  mesh: \"m/tray.stl\"\n}}\n\n\
         part tape {{\n  mesh: \"m/tape.stl\"\n  value: 1 s\n}}\n\n\
         part battery {{\n  mesh: \"m/battery.stl\"\n  value: 1000 s\n}}\n\n\
         condition glued {{\n  effect: stuck(battery, with: tape)\n  prior: {glue}\n}}\n\n\
         tool gripper {{\n  motion: pull\n  separates: [battery]\n  time: 4 s\n}}\n\n\
         tool knife {{\n  motion: mill\n  separates: [tape]\n  time: 30 s\n}}\n\n\
         observer feel {{\n  mode: action_feedback\n  detects: stuck\n  p_tp: 1.0\n  p_fp: 0.0\n}}\n\n\
         system cell {{\n  tools: [gripper, knife]\n  observers: [feel]\n  t_change: 5 s\n  t_place: 2 s\n}}\n"
    );
    let path = PathBuf::from("phone.dsm");
    (in_memory(&parts, "m").with(path.clone(), spec), path)
}

fn options() -> CompileOptions {
    CompileOptions {
        cache_dir: None,
        ..CompileOptions::default()
    }
}

fn compile(world: &MemProvider, path: &Path) -> Graph {
    let checked = dsm_frontend::check(path, world);
    let model = checked.model.expect("the spec checks");
    dsm_pipeline::compile(&model, &checked.db, world, None, &options())
        .map(|(g, _, _)| g)
        .map_err(|e| format!("{e:?}"))
        .expect("the spec compiles")
}

/// A cut the nominal model never needs is offered where a condition may need it: the glued
/// battery is recovered with certainty. By hand, with q the glue's prior: mount the gripper
/// (5 s) and try the battery (4 s); it lifts and is placed (2 s) with 1 - q, 11 s; glued
/// (q), change to the knife (5 s), cut the tape (30 s, 2 s placing), change back (5 s) and
/// lift the battery (4 + 2 s): 57 s and the tape's 1 s of value. Cutting first takes
/// 5 + 30 + 2 + 5 + 4 + 2 = 48 s and the tape whatever the glue: the better plan once
/// 11 + 47 q > 49, q > 38/47.
#[test]
fn a_glued_target_is_cut_free_when_the_glue_holds() {
    for q in [0.0, 0.35, 0.8, 0.9, 1.0] {
        let (world, path) = glued_battery(q);
        let g = compile(&world, &path);
        let file = planner::solve(&Exact, &g, None).expect("solves");
        let e = &file.evaluation;
        let (time, reward) = if 11.0 + 47.0 * q <= 49.0 {
            ((1.0 - q) * 11.0 + q * 57.0, -((1.0 - q) * 11.0 + q * 58.0))
        } else {
            (48.0, -49.0)
        };
        assert!(
            (e.expected_time - time).abs() < 1e-9 && (e.total_reward - reward).abs() < 1e-9,
            "glue {q}: {} s, {}; by hand {time} s, {reward}",
            e.expected_time,
            e.total_reward
        );
        assert!(
            (e.success_probability - 1.0).abs() < 1e-12,
            "glue {q}: success {}",
            e.success_probability
        );
        let lazy = dsm_pipeline::solve_spec_on_demand(&world, &path, None, None, None, &options())
            .unwrap_or_else(|_| panic!("glue {q}: does not solve on demand"));
        assert!(
            (lazy.file.evaluation.total_reward - reward).abs() < 1e-9,
            "glue {q}: on demand {}",
            lazy.file.evaluation.total_reward
        );
    }
}

/// Conditions at prior 0 (or 1) in every scenario are constants: they enter no freedom
/// table and no action's cases, so they count against no limit; and a screw's `stuck`
/// cannot hold the cover more than the screw's head does, so it bears on the cover only
/// where the screw may be missing. A cover of 20 screws that may each be missing has 20
/// variables bearing on the cover, past the 16 a part may have; with 17 of them at prior 0
/// everywhere it solves, and no case names those 17.
#[test]
fn conditions_certain_in_every_scenario_are_constants() {
    use dsm_geometry::synthetic::{cover, cover_spec};
    let parts = cover(20);
    let with = |doubtful: usize| {
        // The screws' own stuck doubts at prior 0 too: constants, like the missing ones.
        let mut spec = cover_spec(&parts, "m");
        for k in 1..=20 {
            spec = spec.replacen(
                &format!("prior: {}\n", dsm_geometry::synthetic::cover_prior(k)),
                "prior: 0\n",
                1,
            );
        }
        for k in 1..=20 {
            let prior = if k <= doubtful { 0.1 } else { 0.0 };
            spec += &format!(
                "\ncondition screw{k}_missing {{\n  effect: missing(screw{k})\n  prior: {prior}\n}}\n"
            );
        }
        let path = PathBuf::from("cover.dsm");
        (in_memory(&parts, "m").with(path.clone(), spec), path)
    };
    let (world, path) = with(20);
    let checked = dsm_frontend::check(&path, &world);
    let model = checked.model.expect("checks");
    let refused = dsm_pipeline::compile(&model, &checked.db, &world, None, &options())
        .map(|_| ())
        .expect_err("20 doubtful screws are past the limit");
    let said = format!("{refused:?}");
    assert!(said.contains("at most 16"), "{said}");
    let (world, path) = with(3);
    // On demand, within a budget: the full graph of 20 screws is about 2^20 states, and
    // the search weighs their orders (they tie); what is checked here is the model.
    let budget = dsm_runtime::solve::exact::Options {
        max_expansions: Some(40),
    };
    let solved = dsm_pipeline::solve_spec_on_demand_with(
        &world,
        &path,
        None,
        None,
        None,
        &options(),
        budget,
    )
    .unwrap_or_else(|e| {
        panic!(
            "3 doubtful screws of 20: {}",
            match e {
                dsm_pipeline::SolveSpecError::Solve(e) => e.to_string(),
                _ => "does not check or compile".into(),
            }
        )
    });
    let g = &solved.file.graph;
    let constant: Vec<usize> = g
        .hidden
        .iter()
        .enumerate()
        .filter(|(_, h)| h.prior == 0.0)
        .map(|(v, _)| v)
        .collect();
    assert_eq!(constant.len(), 37, "17 missing and 20 stuck at prior 0");
    for a in &g.actions {
        for o in &a.outcomes {
            for c in &o.cases {
                assert!(
                    c.vars.iter().all(|v| !constant.contains(v)),
                    "{}: a case over a constant",
                    g.action_label(a)
                );
            }
        }
    }
    assert!((solved.file.evaluation.success_probability - 1.0).abs() < 1e-12);
}
