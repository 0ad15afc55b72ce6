//! Tool reach (issue 16, item 3): a tool's envelope (`reach:`) must be free of the parts
//! present for the tool to act. The product (`dsm_geometry::synthetic::pocket`): a block
//! screwed to a clamped base by a screw at the bottom of a 10 mm wide, 34 mm deep pocket.
//! A slim driver (6 mm across) unscrews it; a wide one (14 mm) cannot, so the plan mills
//! the screw out instead, or, without a mill, gives up - and `explain` names the block as
//! what is in the way. The same verdicts after a seeded rotation and a 1 m shift of every
//! mesh. Snapshots: the small graphs on `slim` and `wide` (`snapshots/reach__*.snap`).

use crate::common;

use dsm_builder::build::GraphOptions;
use dsm_frontend::source::MemProvider;
use dsm_geometry::synthetic::{ascii_stl, pocket, pocket_spec};
use dsm_runtime::model::graph::Graph;
use dsm_runtime::planner::{self, Exact};
use std::path::Path;
use std::process::Command;

const GEOMETRY: dsm_geometry::psi::Options = dsm_geometry::psi::Options {
    sampled: 512,
    tolerance_mm: 0.1,
};

fn provider(placement: &str) -> MemProvider {
    let mut p = MemProvider::default();
    for part in pocket() {
        p = p.with(
            format!("m/{}.stl", part.name),
            ascii_stl(&part.name, &part.mesh),
        );
    }
    p.with("pocket.dsm", pocket_spec("m", placement))
}

fn compile(placement: &str, system: &str) -> dsm_pipeline::Compiled {
    compile_with(&provider(placement), system)
}

/// The pocket spec (and whatever `provider` adds) compiled for `system`, at the tests'
/// geometry options, without a cache.
fn compile_with(provider: &MemProvider, system: &str) -> dsm_pipeline::Compiled {
    let options = dsm_pipeline::CompileOptions {
        geometry: GEOMETRY,
        graph: GraphOptions::default(),
        cache_dir: None,
    };
    match dsm_pipeline::compile_spec(provider, Path::new("pocket.dsm"), Some(system), &options) {
        Ok(c) => c,
        Err(f) => panic!(
            "{system}: {:?}",
            f.errors
                .iter()
                .map(|e| e.diagnostic().message)
                .collect::<Vec<_>>()
        ),
    }
}

/// The exact policy's steps with nothing going wrong, and whether it reaches the goal.
fn plan(g: &Graph) -> (Vec<String>, bool) {
    let file = planner::solve(&Exact, g, Some("nominal")).expect("solves");
    let truth = vec![false; g.hidden.len()];
    let ep = dsm_runtime::simulate::episode(&file.executor(), 1, 0, Some(&truth));
    let steps = ep.steps.iter().map(|(k, _)| k.label(g)).collect();
    (steps, ep.success)
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// `rotate:` and `at:` lines for every part: a seeded rotation and a shift of about 1 m.
fn seeded_placement(seed: u64) -> String {
    let mut s = seed;
    let mut unit = || (splitmix64(&mut s) >> 11) as f64 / (1u64 << 53) as f64;
    let r: Vec<f64> = (0..3).map(|_| unit() * 360.0 - 180.0).collect();
    let t: Vec<f64> = (0..3).map(|_| 600.0 + unit() * 400.0).collect();
    format!(
        "  rotate: [{:.3}, {:.3}, {:.3}] deg\n  at: [{:.3}, {:.3}, {:.3}] mm\n",
        r[0], r[1], r[2], t[0], t[1], t[2]
    )
}

const SEEDS: [u64; 2] = [0x5EED_0001, 0x5EED_0002];

#[test]
fn a_slim_driver_unscrews_the_screw_at_the_bottom_of_the_pocket() {
    for placement in std::iter::once(String::new()).chain(SEEDS.map(seeded_placement)) {
        let c = compile(&placement, "slim");
        let (steps, success) = plan(&c.graph);
        assert!(success, "{placement}: {steps:?}");
        assert_eq!(
            steps,
            ["remove screw (slim_driver)", "remove block (gripper)"],
            "{placement}"
        );
        assert!(c.out_of_reach.is_empty(), "{:?}", c.out_of_reach);
    }
}

#[test]
fn a_wide_driver_does_not_fit_so_the_plan_mills_the_screw_out() {
    for placement in std::iter::once(String::new()).chain(SEEDS.map(seeded_placement)) {
        let c = compile(&placement, "wide");
        let g = &c.graph;
        // No state offers the wide driver on the screw.
        let driver = g.tools.iter().position(|t| t == "wide_driver");
        assert!(
            !g.actions.iter().any(|a| a.tool == driver),
            "{placement}: the wide driver acts"
        );
        let (steps, success) = plan(g);
        assert!(success, "{placement}: {steps:?}");
        assert_eq!(
            steps,
            ["destroy screw (mill)", "remove block (gripper)"],
            "{placement}"
        );
        assert_eq!(c.out_of_reach.len(), 1, "{:?}", c.out_of_reach);
        assert!(
            c.out_of_reach[0].starts_with("`wide_driver` cannot reach `screw` along ")
                && c.out_of_reach[0].ends_with(": `block` is in the way"),
            "{:?}",
            c.out_of_reach
        );
        if placement.is_empty() {
            assert_eq!(
                c.out_of_reach[0],
                "`wide_driver` cannot reach `screw` along +z: `block` is in the way"
            );
        }
    }
}

#[test]
fn without_a_mill_the_wide_driver_gives_up_and_the_warning_names_the_block() {
    for placement in std::iter::once(String::new()).chain(SEEDS.map(seeded_placement)) {
        let c = compile(&placement, "wide_only");
        let (steps, success) = plan(&c.graph);
        assert!(!success, "{placement}: {steps:?}");
        assert_eq!(steps, ["give up"], "{placement}");
        let reasons: Vec<String> = c
            .warnings
            .iter()
            .filter_map(|w| match w {
                dsm_frontend::error::CheckError::TargetNeverRemoved { reasons, .. } => {
                    Some(reasons.join("\n"))
                }
                _ => None,
            })
            .collect();
        assert_eq!(reasons.len(), 1, "{placement}: {:?}", c.warnings);
        assert!(
            reasons[0].contains(
                "screw: free to leave, but out of reach: `wide_driver` cannot reach it along "
            ) && reasons[0].contains("(block in the way)"),
            "{placement}: {}",
            reasons[0]
        );
    }
}

/// The graphs reach changes, small enough to read: on `slim` the driver's unscrewing is
/// there; on `wide` it is not (only the mill and the gripper act).
#[test]
fn the_graphs_with_a_slim_and_a_wide_driver() {
    for system in ["slim", "wide"] {
        let g = compile("", system).graph;
        let text = dsm_runtime::export::text(&g);
        insta::assert_snapshot!(format!("pocket_{system}"), text);
    }
}

/// `dsmc explain` on the spec, from files: the tool out of reach and what is in the way.
#[test]
fn explain_says_which_tool_cannot_reach_which_part() {
    let dir = std::env::temp_dir().join(format!("dsmc-reach-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("m")).expect("temp dir");
    for part in pocket() {
        std::fs::write(
            dir.join(format!("m/{}.stl", part.name)),
            ascii_stl(&part.name, &part.mesh),
        )
        .expect("mesh");
    }
    std::fs::write(dir.join("pocket.dsm"), pocket_spec("m", "")).expect("spec");
    let run = |system: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_dsmc"))
            .args([
                "explain",
                "pocket.dsm",
                "--system",
                system,
                "--directions",
                "512",
            ])
            .current_dir(&dir)
            .output()
            .expect("dsmc runs");
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let wide = run("wide");
    for line in [
        "out of reach (tool envelopes):",
        "  - `wide_driver` cannot reach `screw` along +z: `block` is in the way",
        "1. destroy screw (mill)",
    ] {
        assert!(wide.contains(line), "missing {line:?} in:\n{wide}");
    }
    let wide_only = run("wide_only");
    assert!(
        wide_only.contains(
            "- screw: free to leave, but out of reach: `wide_driver` cannot reach it along +z (block in the way)"
        ),
        "{wide_only}"
    );
    let slim = run("slim");
    assert!(!slim.contains("out of reach"), "{slim}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The graph on demand (the exact planner's search) makes the same actions as the full
/// build: the same optimum on every system, plain and rotated.
#[test]
fn the_graph_on_demand_agrees_with_the_full_build() {
    let options = dsm_pipeline::CompileOptions {
        geometry: GEOMETRY,
        graph: GraphOptions::default(),
        cache_dir: None,
    };
    for placement in [String::new(), seeded_placement(SEEDS[0])] {
        for system in ["slim", "wide", "wide_only"] {
            let full = compile(&placement, system).graph;
            let whole = planner::solve(&Exact, &full, Some("nominal")).expect("solves");
            let lazy = match dsm_pipeline::solve_spec_on_demand(
                &provider(&placement),
                Path::new("pocket.dsm"),
                Some(system),
                Some("nominal"),
                None,
                &options,
            ) {
                Ok(s) => s,
                Err(_) => panic!("{system}: does not solve on demand"),
            };
            let (a, b) = (whole.evaluation, lazy.file.evaluation);
            assert!(
                (a.expected_time - b.expected_time).abs() < 1e-9
                    && (a.success_probability - b.success_probability).abs() < 1e-9,
                "{system} {placement}: full {a:?}, on demand {b:?}"
            );
        }
    }
}

/// A part the plan would leave in place that stands in an envelope joins the plan: a shelf
/// over the pocket's edge (4.2 mm from the axis, clear of the 8 mm head's way out, so psi
/// never asks for it) is in the way of a 10 mm driver, not of the 6 mm one.
#[test]
fn a_part_in_the_envelope_joins_the_plan_and_comes_off_first() {
    let shelf = dsm_geometry::mesh::Mesh::cuboid([4.2, -20.0, 45.0], [20.0, 20.0, 50.0]);
    let spec = pocket_spec("m", "")
        + "\npart shelf {\n  mesh: \"m/shelf.stl\"\n  kind: bracket\n  value: 1 s\n}\n\n\
           tool mid_driver {\n  motion: unscrew\n  separates: kind(screw)\n  time: 10 s\n  reach: cylinder(diameter: 10 mm, length: 150 mm)\n}\n\n\
           system mid {\n  tools: [gripper, mid_driver]\n  observers: [feel]\n  t_change: 5 s\n  t_place: 2 s\n}\n";
    let provider = provider("")
        .with("m/shelf.stl", ascii_stl("shelf", &shelf))
        .with("pocket.dsm", spec);
    let compiled = |system: &str| compile_with(&provider, system).graph;
    let slim = compiled("slim");
    assert_eq!(common::in_plan(&slim), ["block", "screw"]);
    assert_eq!(
        plan(&slim).0,
        ["remove screw (slim_driver)", "remove block (gripper)"]
    );
    let mid = compiled("mid");
    assert_eq!(common::in_plan(&mid), ["block", "screw", "shelf"]);
    let (steps, success) = plan(&mid);
    assert!(success, "{steps:?}");
    assert_eq!(
        steps,
        [
            "remove shelf (gripper)",
            "remove screw (mid_driver)",
            "remove block (gripper)"
        ]
    );
}

/// `tests/fixtures/reach/` (the docs' example) is this product on disk: the spec and meshes
/// `synthetic::pocket` makes. Rewrite it with `DSM_UPDATE_FIXTURES=1`.
#[test]
fn the_fixture_on_disk_is_the_synthetic_pocket() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/reach");
    let mut files = vec![("pocket.dsm".to_string(), pocket_spec("meshes", ""))];
    for part in pocket() {
        files.push((
            format!("meshes/{}.stl", part.name),
            ascii_stl(&part.name, &part.mesh),
        ));
    }
    for (name, text) in files {
        let path = dir.join(&name);
        if std::env::var_os("DSM_UPDATE_FIXTURES").is_some() {
            std::fs::create_dir_all(path.parent().expect("a folder")).expect("folder");
            std::fs::write(&path, &text).expect("write");
        }
        let on_disk = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            on_disk == text,
            "{} differs from synthetic::pocket; rewrite it with DSM_UPDATE_FIXTURES=1",
            path.display()
        );
    }
}
