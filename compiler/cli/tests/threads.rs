//! `on: P`: a nut threaded on a bolt holds it in every direction, whatever the unthreaded
//! meshes say, and comes off only by unscrewing. A bolt through a clamped plate with a nut
//! below it; the bolt (radius 3.9 mm in 4 mm holes) would slide out either way without the
//! thread.

use crate::common;

use dsm_frontend::source::MemProvider;
use dsm_runtime::model::graph::{ActionKind, Graph};
use dsm_runtime::planner::{self, Deterministic, Exact, Planner};
use std::path::Path;

const CELL: &str = r#"
tool gripper { motion: pull separates: any time: 2 s }
tool wrench { motion: unscrew separates: [kind(nut), kind(bolt)] time: 5 s }
observer feel {
  mode: action_feedback
  detects: stuck
  p_tp: 1.0
  p_fp: 0.0
}
system cell { tools: [gripper, wrench] observers: [feel] }
part plate { shape: tube(outer_radius: 40 mm, inner_radius: 4 mm, length: 10 mm) }
part bolt {
  shape: cylinder(radius: 3.9 mm, length: 40 mm)
  at: [0, 0, 4] mm
  kind: bolt
  value: 100 s
}
"#;

fn spec(nut: &str, extra: &str) -> String {
    format!(
        "product joint {{ targets: [bolt] fixed: [plate] system: cell }}\n{CELL}\npart nut {{\n  shape: tube(outer_radius: 8 mm, inner_radius: 4 mm, length: 6 mm)\n  at: [0, 0, -8] mm\n  kind: nut\n  {nut}\n}}\n{extra}"
    )
}

fn checked(src: &str) -> dsm_frontend::Checked {
    dsm_frontend::check(
        Path::new("joint.dsm"),
        &MemProvider::default().with("joint.dsm", src),
    )
}

fn compile(src: &str) -> Graph {
    common::compile_in_memory(&MemProvider::default().with("joint.dsm", src), "joint.dsm")
}

fn is(g: &Graph, a: &dsm_runtime::model::graph::Action, part: &str) -> bool {
    a.part.is_some_and(|p| g.parts[p].name == part)
}

/// The actions the start state offers, as `verb part (tool)`.
fn first_actions(g: &Graph) -> Vec<String> {
    g.states[g.start]
        .actions
        .iter()
        .filter(|&&a| g.actions[a].kind != ActionKind::GiveUp)
        .map(|&a| {
            let a = &g.actions[a];
            let (part, tool) = (a.part.unwrap_or(0), a.tool.unwrap_or(0));
            format!("{:?} {} ({})", a.kind, g.parts[part].name, g.tools[tool])
        })
        .collect()
}

fn plan(g: &Graph, p: &dyn Planner) -> Vec<String> {
    let file = planner::solve(p, g, None).expect("solves");
    let truth = vec![false; g.hidden.len()];
    let ep = dsm_runtime::simulate::episode(&file.executor(), 1, 0, Some(&truth));
    assert!(ep.success, "{:?}", ep.steps);
    ep.steps.iter().map(|(k, _)| k.label(g)).collect()
}

#[test]
fn without_the_thread_the_unthreaded_bolt_slides_out_through_its_nut() {
    let g = compile(&spec("", ""));
    assert!(
        first_actions(&g).contains(&"Remove bolt (gripper)".to_string()),
        "{:?}",
        first_actions(&g)
    );
}

#[test]
fn a_nut_on_a_bolt_comes_off_first_and_only_by_unscrewing() {
    let g = compile(&spec("on: bolt", ""));
    // The bolt cannot move while the nut is on; the gripper does not pull a nut off.
    assert_eq!(first_actions(&g), ["Remove nut (wrench)"]);
    for p in [&Exact as &dyn Planner, &Deterministic] {
        assert_eq!(
            plan(&g, p),
            ["remove nut (wrench)", "remove bolt (gripper)"],
            "{}",
            p.name()
        );
    }
    // The nut leaves along the bolt's axis, away from the plate.
    let nut = g
        .actions
        .iter()
        .find(|a| is(&g, a, "nut") && a.kind == ActionKind::Remove)
        .expect("nut action");
    assert_eq!(nut.motion.as_ref().map(|m| m.pull), Some([0.0, 0.0, -1.0]));
}

#[test]
fn a_missing_nut_frees_its_bolt_and_a_stuck_one_holds_it() {
    let g = compile(&spec(
        "on: bolt",
        "condition gone { effect: missing(nut) }\ncondition rusted { effect: stuck(nut) }\nscenario s { gone: 0.5 rusted: 0.5 }",
    ));
    let bolt = g
        .actions
        .iter()
        .find(|a| is(&g, a, "bolt") && a.kind == ActionKind::Remove && a.tool == Some(0))
        .expect("the bolt may be pulled when the nut is missing");
    // Pulled at the start, the bolt moves exactly when the nut is missing.
    let gone = g.hidden.iter().position(|h| h.name == "gone").expect("var");
    assert!(
        bolt.outcomes
            .iter()
            .all(|o| o.cases.iter().all(|c| c.vars.contains(&gone))),
        "{:?}",
        bolt.outcomes
    );
    let file = planner::solve(&Exact, &g, Some("s")).expect("solves");
    // Rusted and present: no way to the bolt (no mill in this cell).
    assert!(
        (file.evaluation.success_probability - 0.75).abs() < 1e-9,
        "{:?}",
        file.evaluation
    );
}

#[test]
fn threads_that_go_round_in_a_circle_are_errors() {
    let self_threaded = checked(&spec("on: nut", ""));
    assert!(self_threaded.model.is_none());
    let messages: Vec<String> = self_threaded
        .errors
        .iter()
        .map(|e| e.diagnostic().message)
        .collect();
    assert_eq!(messages, ["part `nut` is threaded on itself"]);

    let circle = spec(
        "on: washer",
        "part washer { shape: tube(outer_radius: 9 mm, inner_radius: 4 mm, length: 1 mm) at: [0, 0, -11.5] mm on: nut }",
    );
    let c = checked(&circle);
    let messages: Vec<String> = c.errors.iter().map(|e| e.diagnostic().message).collect();
    assert_eq!(
        messages,
        ["parts threaded on each other in a circle: `nut` -> `washer` -> `nut`"]
    );
    let unknown = checked(&spec("on: stud", ""));
    assert!(
        unknown
            .errors
            .iter()
            .any(|e| e.diagnostic().message.contains("stud")),
        "{:?}",
        unknown.errors
    );
}

#[test]
fn a_bolt_in_the_plan_brings_its_nut_and_other_joints_stay_in_place() {
    let other = "part bolt2 { shape: cylinder(radius: 3.9 mm, length: 40 mm) at: [20, 0, 4] mm kind: bolt }\npart nut2 { shape: tube(outer_radius: 8 mm, inner_radius: 4 mm, length: 6 mm) at: [20, 0, -8] mm kind: nut on: bolt2 }";
    // The second joint needs a second hole in the plate: a box plate with two tubes'
    // worth of holes is not a primitive, so the second bolt sits in the first plate's
    // outer region and the plate is replaced by two rings.
    let src = spec("on: bolt", other).replace(
        "part plate { shape: tube(outer_radius: 40 mm, inner_radius: 4 mm, length: 10 mm) }",
        "part plate { shape: tube(outer_radius: 10 mm, inner_radius: 4 mm, length: 10 mm) }\npart plate2 { shape: tube(outer_radius: 10 mm, inner_radius: 4 mm, length: 10 mm) at: [20, 0, 0] mm }",
    ).replace("fixed: [plate]", "fixed: [plate, plate2]");
    let g = compile(&src);
    let in_plan = common::in_plan(&g);
    assert_eq!(in_plan, ["bolt", "nut"]);
}

#[test]
fn hover_on_a_bolt_names_the_nut_that_holds_it() {
    let src = spec("on: bolt", "");
    let provider = MemProvider::default().with("joint.dsm", src.clone());
    let analysis = dsm_frontend::ide::Analysis::new(Path::new("joint.dsm"), &provider);
    let file = analysis.file(Path::new("joint.dsm")).expect("file");
    let at = |needle: &str| src.find(needle).expect("in spec") as u32 + 5;
    let bolt = analysis.hover(file, at("part bolt")).expect("hover");
    assert!(bolt.contains("held by `nut` (threaded on it)"), "{bolt}");
    let nut = analysis.hover(file, at("part nut")).expect("hover");
    assert!(nut.contains("threaded on `bolt`"), "{nut}");
}
