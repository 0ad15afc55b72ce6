//! The compiled POMDP graphs of the paper's products, checked against what the paper says
//! and snapshotted whole (as text) for review.

use crate::common;

use common::{compile, compile_with};
use dsm_builder::build::GraphOptions;
use dsm_runtime::model::graph::{ActionKind, ActionResult, Graph};

fn state_with(g: &Graph, removed: &[&str]) -> usize {
    let mut want: Vec<usize> = removed
        .iter()
        .map(|n| g.parts.iter().position(|p| p.name == *n).expect("part"))
        .collect();
    want.sort_unstable();
    g.states
        .iter()
        .find(|s| s.terminal.is_none() && s.removed == want && s.destroyed.is_empty())
        .unwrap_or_else(|| panic!("no state with {removed:?} removed"))
        .id
}

/// The action with this label available in `state`.
fn action_at<'g>(
    g: &'g Graph,
    state: usize,
    label: &str,
) -> Option<&'g dsm_runtime::model::graph::Action> {
    g.states[state]
        .actions
        .iter()
        .map(|&a| &g.actions[a])
        .find(|a| g.action_label(a) == label)
}

fn actions_at(g: &Graph, state: usize) -> Vec<String> {
    g.states[state]
        .actions
        .iter()
        .map(|&a| g.action_label(&g.actions[a]))
        .collect()
}

#[test]
fn graphs_are_consistent_and_snapshotted() {
    for (product, system) in [
        ("motor_one_lid", "B"),
        ("motor_two_lids", "A"),
        ("angle_grinder", "A"),
    ] {
        let g = compile(product, system);
        g.validate()
            .expect("outcome probabilities sum to 1 under every assignment");
        insta::assert_snapshot!(format!("{product}_{system}"), dsm_runtime::export::text(&g));
    }
}

#[test]
fn the_two_lid_motor_has_both_lids_screw_sequences() {
    let g = compile("motor_two_lids", "A");
    let top = state_with(&g, &["screw1", "screw2"]);
    assert!(actions_at(&g, top).contains(&"remove large_lid (gripper)".to_string()));
    let bottom = state_with(&g, &["screw3", "screw4", "screw5"]);
    assert!(actions_at(&g, bottom).contains(&"remove small_lid (gripper)".to_string()));
    // Neither lid comes off with one of its screws in.
    assert!(
        !actions_at(&g, state_with(&g, &["screw1"]))
            .iter()
            .any(|a| a.contains("lid"))
    );
    assert!(
        !actions_at(&g, state_with(&g, &["screw3", "screw4"]))
            .iter()
            .any(|a| a.contains("lid"))
    );
    // Through either lid, the rotor.
    for lid in [
        vec!["screw1", "screw2", "large_lid"],
        vec!["screw3", "screw4", "screw5", "small_lid"],
    ] {
        let s = state_with(&g, &lid);
        let rotor = action_at(&g, s, "remove rotor (gripper)");
        assert_eq!(
            rotor.map(|a| a.outcomes[0].next),
            Some(g.goal),
            "rotor out through {lid:?}"
        );
    }
}

#[test]
fn system_a_has_no_milling_and_system_b_mills_the_lid() {
    for product in ["motor_two_lids", "angle_grinder"] {
        let g = compile(product, "A");
        assert!(
            g.actions.iter().all(|a| a.kind != ActionKind::Destroy),
            "{product} on A mills"
        );
    }
    let g = compile("motor_one_lid", "B");
    assert!(
        actions_at(&g, g.start).contains(&"destroy lid (mill)".to_string()),
        "mill the lid off directly"
    );
    let mill = g
        .actions
        .iter()
        .find(|a| g.action_label(a) == "destroy lid (mill)" && a.state == g.start)
        .expect("mill");
    // Milling: toolpath time + tool change + placing + the lid's value.
    let lid = g.parts.iter().find(|p| p.name == "lid").expect("lid");
    assert!((mill.outcomes[0].reward + mill.time_s + 20.0 + 8.0 + lid.value_s).abs() < 1e-9);
    assert!(
        mill.time_s > 10.0 && mill.time_s < 200.0,
        "toolpath over feed: {} s",
        mill.time_s
    );
    assert!(
        g.actions
            .iter()
            .all(|a| !(a.kind == ActionKind::Destroy && g.parts[a.part.unwrap_or(0)].target)),
        "targets are never milled"
    );
}

#[test]
fn rewards_count_tool_changes_and_placing() {
    let g = compile("motor_two_lids", "A");
    let first = action_at(&g, g.start, "remove screw1 (screwdriver)").expect("first");
    let moved = first
        .outcomes
        .iter()
        .find(|o| o.result == ActionResult::Moved)
        .expect("moved");
    let failed = first
        .outcomes
        .iter()
        .find(|o| o.result == ActionResult::NotMoved)
        .expect("fails when stuck");
    // 25 s unscrewing + 15 s mounting the screwdriver + 8 s placing; a failure places nothing.
    assert_eq!((moved.reward, failed.reward), (-48.0, -40.0));
    let next = action_at(&g, moved.next, "remove screw2 (screwdriver)").expect("second");
    assert_eq!(
        next.outcomes[0].reward, -33.0,
        "no change when the tool is mounted"
    );
    let lid = g
        .actions
        .iter()
        .find(|a| {
            a.state == state_with(&g, &["screw1", "screw2"])
                && g.action_label(a) == "remove large_lid (gripper)"
        })
        .expect("lid");
    // 100 mm at 50 mm/s + 15 s change + 8 s place.
    assert_eq!(lid.outcomes[0].reward, -25.0);
    assert_eq!(
        lid.motion.as_ref().map(|m| (m.pull, m.distance_mm)),
        Some(([0.0, 0.0, 1.0], 100.0))
    );
}

#[test]
fn a_missing_screw_need_not_be_removed_and_is_found_absent() {
    let g = compile("angle_grinder", "A");
    let screw4_missing = g
        .hidden
        .iter()
        .position(|h| h.name == "screw4_missing")
        .expect("variable");
    let s = state_with(&g, &["screw1", "screw2", "screw3"]);
    let cover = action_at(&g, s, "remove cover (gripper)").expect("cover is tried");
    let mut h = vec![false; g.hidden.len()];
    assert_eq!(
        cover
            .outcomes
            .iter()
            .find(|o| o.result == ActionResult::Moved)
            .map(|o| o.probability(&h)),
        Some(0.0),
        "screw4 holds it"
    );
    h[screw4_missing] = true;
    assert_eq!(
        cover
            .outcomes
            .iter()
            .find(|o| o.result == ActionResult::Moved)
            .map(|o| o.probability(&h)),
        Some(1.0),
        "unless it is missing"
    );
    let unscrew = action_at(&g, s, "remove screw4 (screwdriver)").expect("screw4");
    let absent = unscrew
        .outcomes
        .iter()
        .find(|o| o.result == ActionResult::Absent)
        .expect("an attempt can find it absent");
    assert_eq!(absent.probability(&h), 1.0);
}

#[test]
fn preq_filters_by_success_probability() {
    let g = compile("motor_two_lids", "A");
    let a = action_at(&g, g.start, "remove screw1 (screwdriver)").expect("action");
    let v = g
        .hidden
        .iter()
        .position(|h| h.name == "screw1_stuck")
        .expect("var");
    let mut priors = vec![0.0; g.hidden.len()];
    priors[v] = 0.7;
    assert!(g.preq(a, &priors, 0.0) && g.preq(a, &priors, 0.29));
    assert!(
        !g.preq(a, &priors, 0.31),
        "success 0.3 does not pass delta 0.31"
    );
}

#[test]
fn a_graph_too_large_is_a_clear_error() {
    let e = compile_with(
        "motor_two_lids",
        "A",
        GraphOptions {
            max_states: 20,
            ..GraphOptions::default()
        },
    )
    .expect_err("capped");
    assert!(
        e.contains("motor_two_lids") && e.contains("--max-states") && e.contains("20"),
        "{e}"
    );
}

#[test]
fn graphs_are_byte_identical_whatever_the_thread_count() {
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool")
        .install(|| compile("motor_one_lid", "B").to_json());
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("pool")
        .install(|| compile("motor_one_lid", "B").to_json());
    assert_eq!(one, two);
    assert!(
        Graph::from_json(&one).is_ok(),
        "the written graph reads back"
    );
}

#[test]
fn exported_pomdp_reads_back_the_same() {
    let g = compile("motor_one_lid", "B");
    let flat = dsm_runtime::pomdp::flatten(&g, Some("IV"), 0.95).expect("flattens");
    flat.validate().expect("valid rows");
    let back = dsm_runtime::pomdp::parse(&flat.to_text()).expect("parses");
    assert_eq!(back, flat);
}

/// Serves the workspace but with `examples/cells.dsm` replaced: the same products with
/// another mill.
struct CellsOverlay(common::Rooted, String);

impl dsm_frontend::source::Provider for CellsOverlay {
    fn read(&self, path: &std::path::Path) -> std::io::Result<String> {
        if path.ends_with("cells.dsm") {
            return Ok(self.1.clone());
        }
        self.0.read(path)
    }
    fn exists(&self, path: &std::path::Path) -> bool {
        self.0.exists(path)
    }
    fn read_bytes(&self, path: &std::path::Path) -> std::io::Result<Vec<u8>> {
        self.0.read_bytes(path)
    }
}

/// The time of destroying `part` with the mill, the same in every state that offers it.
fn mill_time(g: &Graph, part: &str) -> f64 {
    let times: Vec<f64> = g
        .actions
        .iter()
        .filter(|a| g.action_label(a) == format!("destroy {part} (mill)"))
        .map(|a| a.time_s)
        .collect();
    assert!(!times.is_empty(), "{part} is milled somewhere");
    assert!(
        times.iter().all(|t| (t - times[0]).abs() < 1e-9),
        "{part}: {times:?}"
    );
    times[0]
}

#[test]
fn the_mill_follows_the_milled_part_where_it_holds_what_it_frees() {
    // The single-lid motor's meshes: screws with a 9 mm head (a 28.3 mm circle, 21.5 mm
    // long), a lid of radius 55 mm and 14 mm thickness, the rotor of radius 28 mm under it.
    // Milling a screw out to free the lid follows the screw's outline; milling the lid to
    // free the rotor follows the rotor's (the lid's section where it holds the rotor), not
    // the lid's 345 mm rim. The mill feeds at 4 mm/s, one pass without a `depth`.
    let g = compile("motor_one_lid", "B");
    let (screw, lid) = (mill_time(&g, "screw1") * 4.0, mill_time(&g, "lid") * 4.0);
    assert!((27.5..28.3).contains(&screw), "screw path {screw} mm");
    assert!((174.0..176.0).contains(&lid), "lid path {lid} mm");
    // With `depth: 5 mm` the screw takes ceil(21.5 / 5) = 5 passes, the lid ceil(14 / 5) = 3.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cells = std::fs::read_to_string(root.join("examples/cells.dsm")).expect("cells");
    let deeper = cells.replace("feed: 4 mm/s", "feed: 4 mm/s\n  depth: 5 mm");
    assert_ne!(deeper, cells, "the mill has a feed");
    let provider = CellsOverlay(common::Rooted::new(root), deeper);
    let checked = dsm_frontend::check(
        std::path::Path::new("examples/motor_one_lid.dsm"),
        &provider,
    );
    let model = checked.model.expect("checks");
    let (g, _, _) = dsm_pipeline::compile(
        &model,
        &checked.db,
        &provider,
        Some("B"),
        &dsm_pipeline::CompileOptions {
            geometry: dsm_geometry::psi::Options {
                sampled: 512,
                tolerance_mm: 0.1,
            },
            graph: Default::default(),
            cache_dir: None,
        },
    )
    .map_err(|e| {
        format!(
            "{:?}",
            e.iter().map(|e| e.diagnostic().message).collect::<Vec<_>>()
        )
    })
    .expect("compiles");
    assert!((mill_time(&g, "screw1") * 4.0 / 5.0 - screw).abs() < 1e-6);
    assert!((mill_time(&g, "lid") * 4.0 / 3.0 - lid).abs() < 1e-6);
}
