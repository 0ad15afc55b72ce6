//! The project's own STEP AP214 fixture (tests/fixtures/step, made by tools/stepgen): a base
//! with a cavity, a battery in it, a lid, four screws through the lid into the base. What the
//! STEP reader makes of it, and what psi says about taking it apart.

use dsm_geometry::mesh::V3;
use dsm_geometry::psi::{Analysis, Options, Solid, analyze};
use dsm_geometry::step::{STEP_CHORD_MM, StepPart, part_names, read};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/step")
        .join(name)
}

fn text(name: &str) -> String {
    let p = fixture(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (regenerate with tools/stepgen/stepgen.py)",
            p.display()
        )
    })
}

fn lidbox() -> Vec<StepPart> {
    read(&text("lidbox.step"), STEP_CHORD_MM).expect("lidbox.step reads")
}

const NAMES: [&str; 7] = [
    "base", "battery", "lid", "screw_1", "screw_2", "screw_3", "screw_4",
];

/// The screw holes' centres, in the order the screws are placed.
const HOLES: [(f64, f64); 4] = [(35.0, 25.0), (-35.0, 25.0), (-35.0, -25.0), (35.0, -25.0)];

fn part<'a>(parts: &'a [StepPart], name: &str) -> &'a StepPart {
    parts
        .iter()
        .find(|p| p.name == name)
        .unwrap_or_else(|| panic!("no part {name}"))
}

fn assert_box(p: &StepPart, lo: [f64; 3], hi: [f64; 3], tol: f64) {
    let (a, b) = p.mesh.aabb();
    let ok = (0..3).all(|k| (a[k] - lo[k]).abs() <= tol && (b[k] - hi[k]).abs() <= tol);
    assert!(
        ok,
        "{}: box {a:?} .. {b:?}, expected {lo:?} .. {hi:?}",
        p.name
    );
}

#[test]
fn lidbox_has_the_expected_instances() {
    let parts = lidbox();
    let names: Vec<&str> = parts.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, NAMES);
    let listed = part_names(&text("lidbox.step")).expect("names");
    assert_eq!(listed, NAMES, "part_names agrees with read");
    // One screw product, four occurrences of it.
    for (k, p) in parts.iter().enumerate().skip(3) {
        assert_eq!(p.product, "screw");
        assert_eq!(p.path, format!("lidbox/screw:{}", k - 2));
    }
    assert_eq!(part(&parts, "lid").path, "lidbox/lid");
}

#[test]
fn lidbox_instances_are_placed_where_the_assembly_says() {
    let parts = lidbox();
    // Flat faces are exact; round ones lie within the chord tolerance of the true circle.
    let tol = 2.0 * STEP_CHORD_MM;
    assert_box(
        part(&parts, "base"),
        [-40.0, -30.0, 0.0],
        [40.0, 30.0, 30.0],
        1e-9,
    );
    assert_box(
        part(&parts, "lid"),
        [-40.0, -30.0, 30.0],
        [40.0, 30.0, 34.0],
        1e-9,
    );
    // The battery is 26 x 50 x 17 in its own frame, turned 90 degrees about z.
    assert_box(
        part(&parts, "battery"),
        [-25.0, -13.0, 5.0],
        [25.0, 13.0, 22.0],
        1e-9,
    );
    // The screws are modelled along their local x: placed, the head is on top, on the lid.
    for (k, (x, y)) in HOLES.iter().enumerate() {
        let s = part(&parts, &format!("screw_{}", k + 1));
        assert_box(
            s,
            [x - 2.75, y - 2.75, 20.0],
            [x + 2.75, y + 2.75, 37.0],
            tol,
        );
        assert!(!s.axes.is_empty(), "{}: exact axes from the B-rep", s.name);
        for a in &s.axes {
            assert!(a.z.abs() > 1.0 - 1e-9, "{}: axis {a:?} is vertical", s.name);
        }
    }
    // The lid's and the base's holes are vertical too.
    for n in ["lid", "base"] {
        let axes = &part(&parts, n).axes;
        assert_eq!(axes.len(), 1, "{n}: {axes:?}");
        assert!(axes[0].z.abs() > 1.0 - 1e-9);
    }
    assert!(part(&parts, "battery").axes.is_empty());
}

#[test]
fn lidbox_solids_are_closed_with_the_volumes_of_their_design() {
    let parts = lidbox();
    let hole = PI * 1.7f64.powi(2);
    let screw = PI * 1.5f64.powi(2) * 14.0 + PI * 2.75f64.powi(2) * 3.0;
    let expected = [
        (
            "base",
            80.0 * 60.0 * 30.0 - 60.0 * 40.0 * 25.0 - 4.0 * hole * 12.0,
        ),
        ("battery", 26.0 * 50.0 * 17.0),
        ("lid", 80.0 * 60.0 * 4.0 - 4.0 * hole * 4.0),
        ("screw_1", screw),
        ("screw_4", screw),
    ];
    for (n, v) in expected {
        let p = part(&parts, n);
        let (lo, hi) = p.mesh.aabb();
        let mesh = p.mesh.weld(((hi - lo).norm() * 1e-7).max(1e-9));
        let t = mesh.topology();
        assert!(t.is_closed(), "{n}: {t:?}");
        // Outward-facing (positive); round faces lose their chord segments (the screw's
        // 1.5 mm shank at a 0.025 mm chord: about 2 %), hole walls add them.
        let got = mesh.volume();
        assert!(
            (got - v).abs() / v < 0.025,
            "{n}: volume {got:.1} mm3, designed {v:.1}"
        );
    }
}

fn solids(parts: Vec<StepPart>) -> Vec<Solid> {
    parts
        .into_iter()
        .map(|p| {
            let (lo, hi) = p.mesh.aabb();
            Solid {
                name: p.name,
                mesh: p.mesh.weld(((hi - lo).norm() * 1e-7).max(1e-9)),
                axes: p.axes,
            }
        })
        .collect()
}

const OPTS: Options = Options {
    sampled: 256,
    tolerance_mm: 0.1,
};

fn only_along(a: &Analysis, i: usize, present: &[bool], axis: V3) -> bool {
    let free = a.removable(i, present);
    free.any()
        && free
            .ones()
            .all(|k| a.directions.get(k).dot(&axis) > 1f64.to_radians().cos())
}

#[test]
fn lidbox_comes_apart_screws_then_lid_then_battery() {
    let a = analyze(&solids(lidbox()), OPTS, &|| {}).expect("analysis");
    assert!(a.interferences.is_empty(), "{:?}", a.interferences);
    let idx = |n: &str| a.index(n).unwrap_or_else(|| panic!("part {n}"));
    let without = |gone: &[&str]| -> Vec<bool> {
        a.names
            .iter()
            .map(|n| !gone.contains(&n.as_str()))
            .collect()
    };
    let all = without(&[]);
    let z = V3::z();
    const PLUS_Z: usize = 4;
    let screws = ["screw_1", "screw_2", "screw_3", "screw_4"];
    for s in screws {
        assert!(only_along(&a, idx(s), &all, z), "{s} leaves along +z only");
    }
    // The lid is held by the screws (heads on top, shanks in its holes) and the base.
    assert!(
        !a.removable(idx("lid"), &all).any(),
        "lid held by the screws"
    );
    assert!(
        !a.removable(idx("lid"), &without(&screws[..3])).any(),
        "one screw still holds the lid"
    );
    assert!(
        a.removable(idx("lid"), &without(&screws)).get(PLUS_Z),
        "the lid lifts off once the screws are out"
    );
    // The battery sits in the cavity under the lid.
    assert!(
        !a.removable(idx("battery"), &without(&screws)).any(),
        "battery held under the lid"
    );
    let open: Vec<&str> = screws.iter().copied().chain(["lid"]).collect();
    let battery = a.removable(idx("battery"), &without(&open));
    assert!(battery.get(PLUS_Z), "the battery lifts out of the open box");
    assert!(
        battery.ones().all(|k| a.directions.get(k).z > 0.0),
        "the cavity holds the battery sideways"
    );
    // The base could only drop away downwards: the screws hold it sideways.
    assert!(
        only_along(&a, idx("base"), &all, -z),
        "the base leaves along -z only"
    );
    // Contacts: screws touch the lid (heads); the lid the base (rim); battery the base (floor).
    let touching = |p: &str, q: &str| {
        let (i, j) = (idx(p).min(idx(q)), idx(p).max(idx(q)));
        a.contacts.contains(&(i, j))
    };
    assert!(touching("screw_1", "lid") && touching("lid", "base"));
    assert!(touching("battery", "base") && !touching("battery", "lid"));
}

#[test]
fn eight_lidboxes_side_by_side() {
    let text = text("lidbox_x8.step");
    assert!(text.len() < 600_000, "the benchmark file stays small");
    let names = part_names(&text).expect("names");
    assert_eq!(names.len(), 56);
    // Tree order: each box in turn, its screws numbered on across the boxes.
    let expected: Vec<String> = (0..8)
        .flat_map(|b| {
            let mut v = vec![
                format!("base_{}", b + 1),
                format!("battery_{}", b + 1),
                format!("lid_{}", b + 1),
            ];
            v.extend((1..=4).map(|s| format!("screw_{}", 4 * b + s)));
            v
        })
        .collect();
    assert_eq!(names, expected);
    let parts = read(&text, STEP_CHORD_MM).expect("reads");
    assert_eq!(parts.len(), 56);
    // Nested placements: the 8th box is 700 mm along x, its parts placed inside it.
    assert_box(
        part(&parts, "base_8"),
        [660.0, -30.0, 0.0],
        [740.0, 30.0, 30.0],
        1e-9,
    );
    assert_box(
        part(&parts, "battery_8"),
        [675.0, -13.0, 5.0],
        [725.0, 13.0, 22.0],
        1e-9,
    );
    assert_eq!(part(&parts, "screw_29").path, "lidbox_x8/lidbox:8/screw:1");
    let tol = 2.0 * STEP_CHORD_MM;
    assert_box(
        part(&parts, "screw_29"),
        [732.25, 22.25, 20.0],
        [737.75, 27.75, 37.0],
        tol,
    );
}

/// tests/fixtures/step/lidbox.dsm: its parts come from the STEP file by name, with the
/// assembly's geometry.
#[test]
fn the_lidbox_spec_takes_its_parts_from_the_step_file() {
    let spec = fixture("lidbox.dsm");
    let provider = dsm_frontend::source::World::disk()
        .with_assemblies(Box::new(dsm_geometry::step::StepReader));
    let checked = dsm_frontend::check(&spec, &provider);
    let model = checked.model.unwrap_or_else(|| {
        panic!(
            "{:?}",
            checked
                .errors
                .iter()
                .map(|e| e.diagnostic().message)
                .collect::<Vec<_>>()
        )
    });
    let names: Vec<&str> = model.parts.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, NAMES);
    let kinds: Vec<&str> = model
        .parts
        .iter()
        .map(|p| p.kind.as_deref().unwrap_or(""))
        .collect();
    assert_eq!(
        kinds,
        [
            "housing", "battery", "lid", "screw", "screw", "screw", "screw"
        ]
    );
    let (a, problems, solids) =
        dsm_geometry::analyze_model(&model, &provider, OPTS, None, &|| {}).expect("analysis");
    assert!(problems.is_empty(), "{problems:?}");
    assert!(a.interferences.is_empty(), "{:?}", a.interferences);
    assert_box_solid(&solids[1], [-25.0, -13.0, 5.0], [25.0, 13.0, 22.0]);
    let all = vec![true; a.len()];
    for s in 3..7 {
        assert!(only_along(&a, s, &all, V3::z()), "{} along +z", a.names[s]);
    }
}

fn assert_box_solid(s: &Solid, lo: [f64; 3], hi: [f64; 3]) {
    let (a, b) = s.mesh.aabb();
    assert!(
        (0..3).all(|k| (a[k] - lo[k]).abs() < 1e-9 && (b[k] - hi[k]).abs() < 1e-9),
        "{}: {a:?} .. {b:?}",
        s.name
    );
}

/// An assembly occurrence that places a product inside itself (here the screw in the
/// screw) is refused with the occurrence and its line; the tree walk used to push the
/// child for ever, until the allocator aborted at 3.8 GB (`analyze`, `check` and the
/// language server alike).
#[test]
fn an_assembly_that_contains_itself_is_refused_with_the_occurrence() {
    let text = text("lidbox.step");
    let end = text.rfind("ENDSEC;").expect("DATA section");
    let line = text[..end].lines().count() + 1;
    let looped = format!(
        "{}{}{}",
        &text[..end],
        "#5001 = NEXT_ASSEMBLY_USAGE_OCCURRENCE('99','loop','',#890,#890,$);\n\
         #5002 = PRODUCT_DEFINITION_SHAPE('Placement','Placement of an item',#5001);\n\
         #5003 = ITEM_DEFINED_TRANSFORMATION('','',#895,#1023);\n\
         #5004 = ( REPRESENTATION_RELATIONSHIP('','',#896,#1030) REPRESENTATION_RELATIONSHIP_WITH_TRANSFORMATION(#5003) SHAPE_REPRESENTATION_RELATIONSHIP() );\n\
         #5005 = CONTEXT_DEPENDENT_SHAPE_REPRESENTATION(#5004,#5002);\n",
        &text[end..]
    );
    let err = read(&looped, STEP_CHORD_MM)
        .expect_err("refused")
        .to_string();
    assert!(
        err.contains(&format!("entity #5001 (line {line})")) && err.contains("cycle"),
        "{err}"
    );
}
