//! psi on small public CAD assemblies: what their design implies. The burr puzzle is
//! vendored in tests/fixtures/cad (MIT), AS1 in tests/fixtures/step/as1 (licence
//! unverified, see its SOURCE.md).

use dsm_frontend::model::{MeshFormat, Placement};
use dsm_frontend::source::FsProvider;
use dsm_geometry::assemble::{MeshCache, MeshSpec};
use dsm_geometry::mesh::V3;
use dsm_geometry::psi::{Analysis, Options, analyze};
use std::path::{Path, PathBuf};

fn as1(rel: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/step/as1")
        .join(rel);
    assert!(p.exists(), "test data missing: {}", p.display());
    p
}

/// A vendored fixture assembly (tests/fixtures/cad).
fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/cad")
        .join(rel)
}

fn load(dir: &Path, ext: &str, opts: Options) -> Analysis {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("readable folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == ext))
        .collect();
    files.sort();
    let mut cache = MeshCache::new(&FsProvider);
    let placement = Placement::default();
    let format = if ext == "stl" {
        MeshFormat::Stl
    } else {
        MeshFormat::Obj
    };
    let solids: Vec<_> = files
        .iter()
        .map(|f| {
            let name = f
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let spec = MeshSpec {
                name,
                path: f,
                format,
                object: None,
                scale_to_mm: 1.0,
                placement: &placement,
                at: None,
            };
            cache.solid(&spec, &mut vec![]).expect("loads")
        })
        .collect();
    analyze(&solids, opts, &|| {}).expect("analysis")
}

fn only_along(a: &Analysis, i: usize, present: &[bool], axis: V3) -> bool {
    let free = a.removable(i, present);
    free.any()
        && free
            .ones()
            .all(|k| a.directions.get(k).dot(&axis) > 1f64.to_radians().cos())
}

// Tessellated coaxial fits interfere by up to ~0.2 mm (SOURCE.md): a 0.3 mm tolerance.
const AS1: Options = Options {
    sampled: 256,
    tolerance_mm: 0.3,
};

#[test]
fn as1_comes_apart_in_the_order_its_design_implies() {
    let a = load(&as1("stl"), "stl", AS1);
    check_as1(&a);
}

/// The STEP file's 18 instances, named like the STL exports (`04_bolt`) through the
/// occurrence paths of part_names.json.
fn as1_from_step() -> Vec<dsm_geometry::psi::Solid> {
    let text = std::fs::read_to_string(as1("as1-oc-214.stp")).expect("step");
    let parts = dsm_geometry::step::read(&text, dsm_geometry::step::chord_mm(AS1.tolerance_mm))
        .expect("reads");
    let names: serde_json::Value =
        serde_json::from_slice(&std::fs::read(as1("stl/part_names.json")).expect("names"))
            .expect("json");
    let names = names.as_object().expect("object");
    assert_eq!(parts.len(), 18, "every instance");
    parts
        .into_iter()
        .map(|p| {
            // The JSON path alternates occurrence and product names after the root.
            let stem = names
                .iter()
                .find(|(_, path)| {
                    let c: Vec<&str> = path.as_str().unwrap_or("").split('/').collect();
                    let occurrences: Vec<&str> = c.iter().skip(1).step_by(2).copied().collect();
                    format!("{}/{}", c[0], occurrences.join("/")) == p.path
                })
                .map(|(f, _)| f.trim_end_matches(".stl").to_string())
                .unwrap_or_else(|| panic!("{} ({}) in part_names.json", p.name, p.path));
            let (lo, hi) = p.mesh.aabb();
            dsm_geometry::psi::Solid {
                name: stem,
                mesh: p.mesh.weld(((hi - lo).norm() * 1e-7).max(1e-9)),
                axes: p.axes,
            }
        })
        .collect()
}

#[test]
fn the_step_assembly_places_every_instance_where_the_stl_exports_are() {
    let solids = as1_from_step();
    let stl = load(&as1("stl"), "stl", AS1);
    let mut rows = vec![];
    for s in &solids {
        let (lo, hi) = s.mesh.aabb();
        // The STL exports (gmsh, 8 mm elements) cut corners off round parts: centres agree
        // closely, extents within the exports' chord.
        let mut cache = MeshCache::new(&FsProvider);
        let path = as1(&format!("stl/{}.stl", s.name));
        let placement = Placement::default();
        let spec = MeshSpec {
            name: s.name.clone(),
            path: &path,
            format: MeshFormat::Stl,
            object: None,
            scale_to_mm: 1.0,
            placement: &placement,
            at: None,
        };
        let reference = cache.solid(&spec, &mut vec![]).expect("stl");
        let (rlo, rhi) = reference.mesh.aabb();
        let centre = ((lo + hi) - (rlo + rhi)).norm() / 2.0;
        assert!(centre < 0.5, "{}: centres {centre} mm apart", s.name);
        assert!(
            ((hi - lo) - (rhi - rlo)).abs().max() < 2.0,
            "{}: extents",
            s.name
        );
        let axes: Vec<String> = s
            .axes
            .iter()
            .map(|a| format!("[{:.0}, {:.0}, {:.0}]", a.x.abs(), a.y.abs(), a.z.abs()))
            .collect();
        rows.push(format!(
            "{:<14} [{:7.1} {:7.1} {:7.1}] .. [{:7.1} {:7.1} {:7.1}]  axes {}",
            s.name,
            lo.x,
            lo.y,
            lo.z,
            hi.x,
            hi.y,
            hi.z,
            axes.join(" ")
        ));
    }
    assert_eq!(stl.len(), solids.len());
    rows.sort();
    insta::assert_snapshot!("as1_step_parts", rows.join("\n"));
}

#[test]
fn the_step_assembly_comes_apart_like_its_stl_exports() {
    let a = analyze(&as1_from_step(), AS1, &|| {}).expect("analysis");
    check_as1(&a);
}

#[test]
fn step_errors_name_the_entity_and_its_line() {
    use dsm_geometry::step::read;
    let err = read("ISO-10303-21;\nnot step at all", 0.1).expect_err("refused");
    assert!(
        err.to_string().starts_with("not a readable STEP file"),
        "{err}"
    );
    // A placement written as a CARTESIAN_TRANSFORMATION_OPERATOR is not supported.
    let text = std::fs::read_to_string(as1("as1-oc-214.stp")).expect("step");
    let broken = text.replacen(
        "#749 = ITEM_DEFINED_TRANSFORMATION('','',#11,#45);",
        "#749 = CARTESIAN_TRANSFORMATION_OPERATOR_3D('','',$,#12,$,#13,1.,#14);",
        1,
    );
    assert_ne!(broken, text);
    let err = read(&broken, 0.1).expect_err("refused").to_string();
    assert!(
        err.contains("entity #749 (line 932)") && err.contains("ITEM_DEFINED_TRANSFORMATION"),
        "{err}"
    );
    // An assembly whose parts are placed by MAPPED_ITEM says so, with the entity.
    let mapped = text.replacen(
        "#10 = SHAPE_REPRESENTATION('',(#11,#15,#19,#23,#27),#31);",
        "#10 = SHAPE_REPRESENTATION('',(#11,#9999),#31);\n#9999 = MAPPED_ITEM('',#15,#11);",
        1,
    );
    assert_ne!(mapped, text);
    let err = read(&mapped, 0.1).expect_err("refused").to_string();
    assert!(
        err.contains("entity #9999") && err.contains("MAPPED_ITEM"),
        "{err}"
    );
    let no_solids = "ISO-10303-21;\nHEADER;\nFILE_DESCRIPTION((''),'2;1');\nFILE_NAME('','',(''),(''),'','','');\nFILE_SCHEMA(('AUTOMOTIVE_DESIGN'));\nENDSEC;\nDATA;\n#1 = CARTESIAN_POINT('',(0.,0.,0.));\nENDSEC;\nEND-ISO-10303-21;\n";
    assert!(
        read(no_solids, 0.1)
            .expect_err("refused")
            .to_string()
            .contains("no solid")
    );
}

/// What AS1's design implies, on any loading of it whose parts are named like the STLs.
fn check_as1(a: &Analysis) {
    assert!(a.interferences.is_empty(), "{:?}", a.interferences);
    let idx = |n: &str| a.index(n).unwrap_or_else(|| panic!("part {n}"));
    let all = vec![true; a.len()];
    let without = |gone: &[&str]| -> Vec<bool> {
        a.names
            .iter()
            .map(|n| !gone.contains(&n.as_str()))
            .collect()
    };
    let (x, z) = (V3::x(), V3::z());

    let bolt_nut = [
        ("04_bolt", "05_nut"),
        ("06_bolt", "07_nut"),
        ("08_bolt", "09_nut"),
        ("12_bolt", "13_nut"),
        ("14_bolt", "15_nut"),
        ("16_bolt", "17_nut"),
    ];
    let nuts: Vec<&str> = bolt_nut.iter().map(|b| b.1).collect();
    for nut in &nuts {
        assert!(
            only_along(a, idx(nut), &all, -z),
            "{nut} leaves along -z first"
        );
    }
    // Bolts leave along +z once the nuts are off; the two under the rod need the rod out too.
    let rod_and_nuts: Vec<&str> = nuts
        .iter()
        .copied()
        .chain(["01_nut", "02_nut", "03_rod"])
        .collect();
    for (bolt, _) in bolt_nut {
        assert!(
            only_along(a, idx(bolt), &without(&rod_and_nuts), z),
            "{bolt} leaves along +z once nuts and rod are out"
        );
        let under_rod = a.blockers(idx(bolt), 4).contains(&idx("03_rod"));
        assert_eq!(
            under_rod,
            ["04_bolt", "12_bolt"].contains(&bolt),
            "{bolt}: which bolts sit under the rod"
        );
        if !under_rod {
            assert!(
                only_along(a, idx(bolt), &without(&nuts), z),
                "{bolt} leaves along +z once its nut is off"
            );
        }
    }
    // The rod's nuts leave along the rod's axis (x), then the rod.
    assert!(only_along(a, idx("01_nut"), &all, x) || only_along(a, idx("01_nut"), &all, -x));
    assert!(only_along(a, idx("02_nut"), &all, x) || only_along(a, idx("02_nut"), &all, -x));
    let rod_free = a.removable(idx("03_rod"), &without(&["01_nut", "02_nut"]));
    assert!(
        rod_free.get(0) || rod_free.get(1),
        "the rod leaves along its axis"
    );
    assert!(
        rod_free
            .ones()
            .all(|k| a.directions.get(k).dot(&x).abs() > 1f64.to_radians().cos())
    );
    // A bracket is held until its bolts are out.
    for (bracket, bolts) in [
        ("10_l-bracket", ["04_bolt", "06_bolt", "08_bolt"]),
        ("18_l-bracket", ["12_bolt", "14_bolt", "16_bolt"]),
    ] {
        let rod_out = ["01_nut", "02_nut", "03_rod"];
        assert!(
            !a.removable(idx(bracket), &without(&rod_out)).any(),
            "{bracket} is held by its bolts"
        );
        let gone: Vec<&str> = rod_out.iter().chain(&bolts).copied().collect();
        assert!(
            a.removable(idx(bracket), &without(&gone)).get(4),
            "{bracket} lifts off along +z once its bolts are out"
        );
    }
}

#[test]
fn burr_puzzle_first_recorded_move_is_free() {
    let truth: serde_json::Value = serde_json::from_slice(
        &std::fs::read(fixture("burr6_puzzle0/ground_truth.json")).expect("ground truth"),
    )
    .expect("json");
    let first = &truth["disassembly"][0];
    let piece = first["pieces"][0].as_u64().expect("piece") as usize;
    let dir: Vec<f64> = first["direction"]
        .as_array()
        .expect("direction")
        .iter()
        .map(|v| v.as_f64().unwrap_or(0.0))
        .collect();
    let a = load(
        &fixture("burr6_puzzle0"),
        "obj",
        Options {
            sampled: 256,
            tolerance_mm: 0.05,
        },
    );
    let i = a.index(&format!("piece{piece}")).expect("piece");
    let d = V3::new(dir[0], dir[1], dir[2]);
    let k = (0..6)
        .find(|&k| a.directions.get(k).dot(&d) > 0.999)
        .expect("an axis direction");
    let all = vec![true; a.len()];
    assert!(
        a.removable(i, &all).get(k),
        "piece{piece} must be free along {dir:?} at the start"
    );
    // Nothing else can move at the start of this puzzle.
    for j in (0..a.len()).filter(|&j| j != i) {
        assert!(
            !a.removable(j, &all).any(),
            "{} should be locked at the start",
            a.names[j]
        );
    }
}

/// A spec beside the STEP file, held in memory (the STEP file itself is read from disk).
fn step_spec(text: &str) -> (dsm_frontend::Checked, dsm_frontend::source::World) {
    let spec = as1("as1-oc-214.stp").with_file_name("in_memory.dsm");
    let mut provider = dsm_frontend::source::World::disk()
        .with_assemblies(Box::new(dsm_geometry::step::StepReader));
    provider.set_buffer(spec.clone(), text.to_string());
    (dsm_frontend::check(&spec, &provider), provider)
}

#[test]
fn a_spec_takes_its_parts_from_a_step_assembly_by_name() {
    let (checked, provider) = step_spec(
        "assembly \"as1-oc-214.stp\"\n\
         product as1 {\n  targets: [rod]\n}\n\
         part rod {\n  kind: rod\n  value: 100 s\n}\n\
         part spare_nut {\n  step: \"as1-oc-214.stp\"\n  instance: \"nut_3\"\n  at: [0, 0, -50] mm\n}\n\
         tool gripper {\n  motion: pull\n  separates: any\n  time: 5 s\n}\n",
    );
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
    // Declared parts first (rod keeps its properties), then every other instance.
    assert_eq!(names[..2], ["rod", "spare_nut"]);
    assert_eq!(names.len(), 19, "{names:?}");
    for n in [
        "plate",
        "l_bracket_1",
        "l_bracket_2",
        "bolt_1",
        "bolt_6",
        "nut_1",
        "nut_8",
    ] {
        assert!(names.contains(&n), "{n} in {names:?}");
    }
    assert_eq!(model.parts[0].kind.as_deref(), Some("rod"));
    assert_eq!(model.parts[0].value_s, 100.0);
    // The geometry comes through the assembly's placements: the rod leaves along its axis
    // once the two nuts on it are off.
    let (a, _, solids) =
        dsm_geometry::analyze_model(&model, &provider, AS1, None, &|| {}).expect("analysis");
    let (lo, hi) = solids[1].mesh.aabb();
    assert!(
        (hi.z + 50.0).abs() < 0.5 && (lo.z + 53.0).abs() < 0.5,
        "`at` moves the instance: {lo:?} {hi:?}"
    );
    let idx = |n: &str| names.iter().position(|x| *x == n).expect("part");
    let mut present = vec![true; names.len()];
    present[idx("nut_1")] = false;
    present[idx("nut_2")] = false;
    present[idx("spare_nut")] = false;
    let free = a.removable(idx("rod"), &present);
    assert!(free.any() && free.ones().all(|k| a.directions.get(k).x.abs() > 0.999));
}

#[test]
fn step_instances_that_do_not_exist_are_named_with_the_alternatives() {
    let (checked, _) = step_spec(
        "product as1 {\n  targets: [bolt_9]\n}\n\
         part bolt_9 {\n  step: \"as1-oc-214.stp\"\n}\n",
    );
    assert!(checked.model.is_none());
    let d = checked.diagnostics();
    let msg = format!("{} {}", d[0].message, d[0].hint.clone().unwrap_or_default());
    assert!(
        msg.contains("`bolt_9`") && msg.contains("bolt_6") && msg.contains("nut_8"),
        "{msg}"
    );
    let (checked, _) = step_spec("assembly \"missing.step\"\n");
    assert!(checked.model.is_none());
    assert!(
        checked.diagnostics()[0].code.contains("missing"),
        "{:?}",
        checked.diagnostics()[0]
    );
}
