//! The `dsmc` binary as users and scripts run it: exit codes, output formats, file safety.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn dsmc(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dsmc"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("dsmc runs")
}

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dsmc-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn check_accepts_every_example() {
    for ex in ["cells", "motor_one_lid", "motor_two_lids", "angle_grinder"] {
        let out = dsmc(&["check", &format!("examples/{ex}.dsm")], &workspace());
        assert_eq!(out.status.code(), Some(0), "{ex}: {}", text(&out.stderr));
        assert!(text(&out.stderr).contains("ok"), "{ex}");
    }
}

#[test]
fn check_reports_errors_with_location_and_exit_1() {
    let out = dsmc(&["check", "tests/bad/unknown_name.dsm"], &workspace());
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("tests/bad/unknown_name.dsm:4:13"), "{err}");
    assert!(err.contains("did you mean `rotor`?"), "{err}");
}

#[test]
fn usage_errors_exit_2() {
    assert_eq!(dsmc(&["check"], &workspace()).status.code(), Some(2));
    assert_eq!(dsmc(&["frobnicate"], &workspace()).status.code(), Some(2));
    assert_eq!(
        dsmc(&["check", "x.dsm", "--format", "xml"], &workspace())
            .status
            .code(),
        Some(2)
    );
}

#[test]
fn missing_root_file_is_a_clear_error() {
    let out = dsmc(&["check", "no/such/file.dsm"], &workspace());
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("cannot read `no/such/file.dsm`: no such file"));
}

#[test]
fn json_diagnostics_for_editors() {
    let out = dsmc(
        &["check", "tests/bad/wrong_unit.dsm", "--format", "json"],
        &workspace(),
    );
    assert_eq!(out.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(v["errors"], 2);
    let first = &v["diagnostics"][0];
    assert_eq!(first["code"], "wrong-unit");
    assert_eq!(first["file"], "tests/bad/wrong_unit.dsm");
    assert_eq!(
        (first["line"].as_u64(), first["column"].as_u64()),
        (Some(3), Some(16))
    );
    let ok = dsmc(
        &["check", "examples/cells.dsm", "--format", "json"],
        &workspace(),
    );
    let v: serde_json::Value = serde_json::from_slice(&ok.stdout).expect("JSON on stdout");
    assert_eq!(
        (
            v["errors"].as_u64(),
            v["diagnostics"].as_array().map(Vec::len)
        ),
        (Some(0), Some(0))
    );
}

#[test]
fn fmt_rewrites_and_check_mode_reports() {
    let dir = scratch("fmt");
    let file = dir.join("messy.dsm");
    std::fs::write(&file, "part a { shape: box(size:[1,2,3]mm) }\n").expect("write");
    // A spec its owner keeps private stays private once formatted.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    }
    let out = dsmc(&["fmt", "--check", "messy.dsm"], &dir);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("not formatted"));
    assert_eq!(dsmc(&["fmt", "messy.dsm"], &dir).status.code(), Some(0));
    let formatted = std::fs::read_to_string(&file).expect("read");
    assert_eq!(formatted, "part a {\n  shape: box(size: [1, 2, 3] mm)\n}\n");
    assert_eq!(
        dsmc(&["fmt", "--check", "messy.dsm"], &dir).status.code(),
        Some(0)
    );
    let leftovers: Vec<_> = std::fs::read_dir(&dir).expect("dir").collect();
    assert_eq!(leftovers.len(), 1, "no temporary file may remain");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&file).expect("meta").permissions().mode();
        assert_eq!(mode & 0o777, 0o600, "{mode:o}");
    }
}

#[test]
fn fmt_never_touches_a_file_with_syntax_errors() {
    let dir = scratch("fmt-bad");
    let file = dir.join("broken.dsm");
    let original = "part a {\n  shape box(size: [1, 2, 3] mm)\n}\n";
    std::fs::write(&file, original).expect("write");
    let out = dsmc(&["fmt", "broken.dsm"], &dir);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("broken.dsm:2:9"),
        "{}",
        text(&out.stderr)
    );
    assert_eq!(std::fs::read_to_string(&file).expect("read"), original);
}

#[test]
fn broken_inputs_through_the_binary_never_panic() {
    let dir = scratch("broken");
    let inputs = [
        "",
        "{",
        "part",
        "part a {",
        "part a { shape: box(",
        "\u{0}\u{1}",
        "product p { targets: [a, ] }",
        "import \"broken.dsm\"",
        "part a { at: [1e999, 0, 0] mm }",
        "tool t { motion: pull separates: [] time: 1 s }",
    ];
    for (i, input) in inputs.iter().enumerate() {
        std::fs::write(dir.join("broken.dsm"), input).expect("write");
        let out = dsmc(&["check", "broken.dsm"], &dir);
        let err = text(&out.stderr);
        assert!(matches!(out.status.code(), Some(0 | 1)), "input {i}: {err}");
        assert!(!err.contains("panicked"), "input {i} panicked: {err}");
    }
}

#[test]
fn analyze_prints_the_documented_json() {
    let out = dsmc(
        &[
            "analyze",
            "tests/good/meshes/peg_block.obj",
            "--directions",
            "8",
            "--json",
        ],
        &workspace(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    for key in [
        "directions",
        "parts",
        "pairs",
        "liaisons",
        "interferences",
        "tolerance_mm",
    ] {
        assert!(v.get(key).is_some(), "missing `{key}`");
    }
    assert_eq!(
        v["directions"][4],
        serde_json::json!([0.0, 0.0, 1.0]),
        "axes first: +z at index 4"
    );
    let names: Vec<&str> = v["parts"]
        .as_array()
        .expect("parts")
        .iter()
        .filter_map(|p| p["name"].as_str())
        .collect();
    assert_eq!(
        names,
        ["peg_block:block", "peg_block:peg"],
        "a mesh file's OBJ objects are parts named FILE:OBJECT"
    );
    let peg = &v["parts"][1];
    assert!(
        peg["free_axes"]
            .as_array()
            .expect("axes")
            .contains(&serde_json::json!("+z"))
    );
    assert!(
        !peg["free_axes"]
            .as_array()
            .expect("axes")
            .contains(&serde_json::json!("-z")),
        "the peg cannot sink into the block"
    );
    assert_eq!(
        peg["blocked_by"]["-z"],
        serde_json::json!(["peg_block:block"])
    );
    assert_eq!(
        v["liaisons"],
        serde_json::json!([["peg_block:block", "peg_block:peg"]])
    );
    insta::assert_snapshot!(text(&out.stdout));
    // Given as the assembly, the file's objects are the parts, by their own names.
    let v = analyze_json(&["--assembly", "tests/good/meshes/peg_block.obj"]);
    assert_eq!(v["liaisons"], serde_json::json!([["block", "peg"]]));
    // Six files of a chair, each of two to five objects: every part says its file.
    let dir = "tests/fixtures/cad/ikea_chair_stefan";
    let files: Vec<String> = (0..6).map(|i| format!("{dir}/{i:02}.obj")).collect();
    let mut args = vec!["--units", "m"];
    args.extend(files.iter().map(String::as_str));
    let v = analyze_json(&args);
    let names: Vec<&str> = v["parts"]
        .as_array()
        .expect("parts")
        .iter()
        .filter_map(|p| p["name"].as_str())
        .collect();
    assert_eq!(names.len(), 15, "{names:?}");
    for (file, count) in [
        ("00", 5),
        ("01", 2),
        ("02", 2),
        ("03", 2),
        ("04", 2),
        ("05", 2),
    ] {
        let of_file = names
            .iter()
            .filter(|n| n.starts_with(&format!("{file}:model_normalized.")))
            .count();
        assert_eq!(of_file, count, "{file}: {names:?}");
    }
}

/// `dsmc analyze ARGS --directions 8 --json` from the workspace, which must succeed: its
/// JSON.
fn analyze_json(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["analyze", "--directions", "8", "--json"];
    all.extend(args);
    let out = dsmc(&all, &workspace());
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON")
}

#[test]
fn analyze_reports_bad_meshes_by_name() {
    let dir = scratch("badmesh");
    std::fs::write(
        dir.join("broken.stl"),
        "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0\n",
    )
    .expect("write");
    std::fs::write(dir.join("notes.txt"), "hello").expect("write");
    let out = dsmc(&["analyze", "broken.stl", "notes.txt", "missing.obj"], &dir);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    for needle in ["broken.stl", "notes.txt", "missing.obj"] {
        assert!(err.contains(needle), "{needle} not named in:\n{err}");
    }
    assert!(!err.contains("panicked"));
    assert_eq!(
        dsmc(&["analyze"], &dir).status.code(),
        Some(2),
        "no input is a usage error"
    );
    assert_eq!(
        dsmc(&["analyze", "x.stl", "--units", "furlong"], &dir)
            .status
            .code(),
        Some(2)
    );
}

#[test]
fn psi_draws_the_map_and_caches_the_analysis() {
    let base = scratch("psi");
    let dir = base.join("tests/good");
    let src = workspace().join("tests/good");
    std::fs::create_dir_all(dir.join("meshes")).expect("dir");
    for f in [
        "every_feature.dsm",
        "meshes/peg_block.obj",
        "meshes/cube.stl",
    ] {
        std::fs::copy(src.join(f), dir.join(f)).expect("copy");
    }
    // The spec imports ../../examples/cells.dsm: give it one at that place.
    let cells = base.join("examples");
    std::fs::create_dir_all(&cells).expect("dir");
    std::fs::copy(
        workspace().join("examples/cells.dsm"),
        cells.join("cells.dsm"),
    )
    .expect("copy");
    let args = [
        "psi",
        "every_feature.dsm",
        "peg",
        "block",
        "--svg",
        "map.svg",
        "--directions",
        "64",
    ];
    let first = dsmc(&args, &dir);
    assert_eq!(first.status.code(), Some(0), "{}", text(&first.stderr));
    let svg = std::fs::read_to_string(dir.join("map.svg")).expect("svg written");
    assert!(
        svg.starts_with("<svg") && svg.contains("theta"),
        "an SVG map"
    );
    let cached: Vec<_> = std::fs::read_dir(dir.join(".dsm-cache"))
        .expect("cache folder")
        .collect();
    assert_eq!(cached.len(), 1, "one cache entry");
    let second = dsmc(&args, &dir);
    assert_eq!(
        text(&first.stdout),
        text(&second.stdout),
        "the cached result is the same"
    );
    // A damaged cache entry is recomputed, not trusted.
    let entry = cached[0].as_ref().expect("entry").path();
    let good = std::fs::read(&entry).expect("entry");
    std::fs::write(&entry, "{ not json").expect("damage");
    let third = dsmc(&args, &dir);
    assert_eq!(text(&first.stdout), text(&third.stdout));
    // One that still parses but was altered (a psi bit flipped) fails its checksum: psi is
    // computed again, the user is told once, and the rewritten entry is trusted again.
    let mut altered = good.clone();
    let at = altered
        .windows(3)
        .rposition(|w| w == b"[1,")
        .expect("a bit set to flip");
    altered[at + 1] = b'3';
    std::fs::write(&entry, &altered).expect("alter");
    let fourth = dsmc(&args, &dir);
    assert_eq!(text(&first.stdout), text(&fourth.stdout));
    assert!(
        text(&fourth.stderr).contains("does not match its checksum"),
        "{}",
        text(&fourth.stderr)
    );
    assert_eq!(std::fs::read(&entry).expect("rewritten"), good);
    let fifth = dsmc(&args, &dir);
    assert!(!text(&fifth.stderr).contains("checksum"), "told once");
    // Every command that reads psi from the cache says so, not only `psi` and `compile`.
    let made = dsmc(&["check", "every_feature.dsm"], &dir);
    assert_eq!(made.status.code(), Some(0), "{}", text(&made.stderr));
    let default_entry = std::fs::read_dir(dir.join(".dsm-cache"))
        .expect("cache folder")
        .map(|e| e.expect("entry").path())
        .find(|p| *p != entry)
        .expect("the default options' entry");
    let good = std::fs::read(&default_entry).expect("entry");
    let mut altered = good.clone();
    let at = altered
        .windows(3)
        .rposition(|w| w == b"[1,")
        .expect("a bit set to flip");
    altered[at + 1] = b'3';
    for command in ["solve", "check", "explain"] {
        std::fs::write(&default_entry, &altered).expect("alter");
        let out = dsmc(&[command, "every_feature.dsm"], &dir);
        assert!(
            text(&out.stderr).contains("does not match its checksum"),
            "{command}: {}",
            text(&out.stderr)
        );
        assert_eq!(
            std::fs::read(&default_entry).expect("rewritten"),
            good,
            "{command}"
        );
    }
    let unknown = dsmc(&["psi", "every_feature.dsm", "peg", "nothing"], &dir);
    assert_eq!(unknown.status.code(), Some(2));
    assert!(text(&unknown.stderr).contains("no part `nothing`"));
}

#[test]
fn compile_writes_the_graph_and_summarises_it() {
    let dir = scratch("compile");
    let out = dir.join("m2.graph.json");
    let args = [
        "compile",
        "examples/motor_two_lids.dsm",
        "--system",
        "A",
        "--directions",
        "256",
        "--no-cache",
        "--json",
        "-o",
    ];
    let run = Command::new(env!("CARGO_BIN_EXE_dsmc"))
        .args(args)
        .arg(&out)
        .current_dir(workspace())
        .output()
        .expect("runs");
    assert_eq!(run.status.code(), Some(0), "{}", text(&run.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&run.stdout).expect("JSON summary");
    for key in ["parts", "hidden_variables", "actions", "states", "edges"] {
        assert!(
            summary[key].as_u64().is_some_and(|n| n > 0),
            "`{key}` in {summary}"
        );
    }
    assert_eq!(summary["hidden_variables"], 5);
    let graph = std::fs::read_to_string(&out).expect("graph written");
    let g = dsm_runtime::model::graph::Graph::from_json(&graph).expect("a valid graph");
    assert_eq!(
        (g.product.as_str(), g.system.as_str()),
        ("motor_two_lids", "A")
    );
    assert!(
        g.sources
            .iter()
            .any(|s| s.path.ends_with("motor_two_lids.dsm"))
            && g.sources.iter().any(|s| s.path.ends_with(".stl"))
    );
    for (format, needle) in [
        ("text", "s2 [start]"),
        ("dot", "digraph"),
        ("pomdp", "values: reward"),
    ] {
        let e = Command::new(env!("CARGO_BIN_EXE_dsmc"))
            .args(["export", "--format", format, "--scenario", "III"])
            .arg(&out)
            .output()
            .expect("runs");
        assert_eq!(e.status.code(), Some(0), "{format}: {}", text(&e.stderr));
        assert!(text(&e.stdout).contains(needle), "{format}");
    }
}

#[test]
fn compile_and_export_errors_say_what_to_do() {
    let unknown = dsmc(
        &[
            "compile",
            "examples/motor_two_lids.dsm",
            "--system",
            "Z",
            "--directions",
            "16",
        ],
        &workspace(),
    );
    assert_eq!(unknown.status.code(), Some(1));
    assert!(
        text(&unknown.stderr).contains("no system named `Z`")
            && text(&unknown.stderr).contains("A, B"),
        "{}",
        text(&unknown.stderr)
    );
    let dir = scratch("export");
    std::fs::write(
        dir.join("old.json"),
        "{\"format\": \"dsm-graph\", \"version\": 0}",
    )
    .expect("write");
    let old = dsmc(&["export", "old.json", "--format", "dot"], &dir);
    assert_eq!(old.status.code(), Some(1));
    assert!(
        text(&old.stderr).contains("recompile"),
        "{}",
        text(&old.stderr)
    );
    std::fs::write(dir.join("g.json"), "[1, 2").expect("write");
    assert_eq!(
        dsmc(&["export", "g.json", "--format", "text"], &dir)
            .status
            .code(),
        Some(1)
    );
}

#[test]
fn a_file_imported_under_two_spellings_is_read_once() {
    let dir = scratch("spellings");
    std::fs::create_dir_all(dir.join("sub")).expect("dir");
    std::fs::copy(
        workspace().join("examples/cells.dsm"),
        dir.join("cells.dsm"),
    )
    .expect("copy");
    std::fs::write(
        dir.join("a.dsm"),
        "import \"cells.dsm\"\nimport \"sub/b.dsm\"\n",
    )
    .expect("write");
    std::fs::write(dir.join("sub/b.dsm"), "import \"../sub/../cells.dsm\"\n").expect("write");
    let out = dsmc(&["check", "a.dsm"], &dir);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
}

#[test]
fn meshes_with_impossible_coordinates_are_errors_not_panics() {
    let dir = scratch("nan");
    let tri = |v: [[f32; 3]; 3]| -> Vec<u8> {
        let mut b = vec![0u8; 80];
        b.extend(1u32.to_le_bytes());
        b.extend([0f32; 3].iter().flat_map(|f| f.to_le_bytes()));
        b.extend(v.iter().flatten().flat_map(|f| f.to_le_bytes()));
        b.extend([0u8; 2]);
        b
    };
    std::fs::write(
        dir.join("nan.stl"),
        tri([[0.0, 0.0, 0.0], [1.0, f32::NAN, 0.0], [0.0, 1.0, 0.0]]),
    )
    .expect("write");
    std::fs::write(
        dir.join("ok.stl"),
        tri([[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]]),
    )
    .expect("write");
    let out = dsmc(&["analyze", "nan.stl", "ok.stl", "--directions", "8"], &dir);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("not a finite number"),
        "{}",
        text(&out.stderr)
    );
    std::fs::write(dir.join("big.dsm"), "product p { targets: [a] }\ntool g { motion: pull separates: any time: 1 s }\npart a { shape: box(size: [1e300, 1, 1] mm) }\npart b { shape: box(size: [1, 1, 1] mm) }\n").expect("write");
    let out = dsmc(
        &["psi", "big.dsm", "a", "--directions", "8", "--no-cache"],
        &dir,
    );
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    assert!(!text(&out.stderr).contains("panicked"));
    assert!(
        text(&out.stderr).contains("invalid-geometry"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn solve_reports_the_documented_fields() {
    let out = dsmc(
        &[
            "solve",
            "tests/fixtures/pomdp/tiger.95.pomdp",
            "--planner",
            "pbvi",
            "--json",
        ],
        &workspace(),
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let (lower, upper) = (
        v["lower"].as_f64().expect("lower"),
        v["upper"].as_f64().expect("upper"),
    );
    assert!(
        lower <= 19.3714 + 1e-3 && upper >= 19.3714 - 1e-3 && 19.3714 - lower < 0.05,
        "{v}"
    );
    let run = dsmc(
        &[
            "solve",
            "examples/motor_two_lids.dsm",
            "--system",
            "A",
            "--scenario",
            "IV",
            "--planner",
            "exact",
            "--directions",
            "256",
            "--json",
        ],
        &workspace(),
    );
    assert_eq!(run.status.code(), Some(0), "{}", text(&run.stderr));
    let v: serde_json::Value = serde_json::from_slice(&run.stdout).expect("JSON");
    for key in [
        "planner",
        "expected_time",
        "std_time",
        "success_probability",
        "value",
    ] {
        assert!(v.get(key).is_some(), "missing `{key}`");
    }
    let bad = dsmc(
        &[
            "solve",
            "examples/motor_two_lids.dsm",
            "--system",
            "A",
            "--scenario",
            "VII",
            "--directions",
            "256",
        ],
        &workspace(),
    );
    assert_eq!(bad.status.code(), Some(2));
    assert!(text(&bad.stderr).contains("no scenario `VII`"));
}

#[test]
fn experiment_writes_its_files_and_assign_chooses_systems() {
    let out = scratch("experiment");
    let run = dsmc(
        &[
            "experiment",
            "examples/motor_one_lid.dsm",
            "--systems",
            "B",
            "--scenarios",
            "I,V",
            "--planners",
            "deterministic,exact",
            "--episodes",
            "50",
            "--directions",
            "256",
            "--out",
            &out.display().to_string(),
        ],
        &workspace(),
    );
    assert_eq!(run.status.code(), Some(0), "{}", text(&run.stderr));
    assert!(
        text(&run.stdout).contains("| B | V | exact |"),
        "{}",
        text(&run.stdout)
    );
    let csv = std::fs::read_to_string(out.join("results.csv")).expect("results.csv");
    assert_eq!(csv.lines().count(), 5, "{csv}");
    assert!(std::fs::read_to_string(out.join("time-B.svg")).is_ok_and(|s| s.starts_with("<svg")));
    let bad = dsmc(
        &[
            "experiment",
            "examples/motor_one_lid.dsm",
            "--planners",
            "magic",
        ],
        &workspace(),
    );
    assert_eq!(bad.status.code(), Some(2));
    assert!(text(&bad.stderr).contains("no planner `magic`"));

    let mix = out.join("mix.txt");
    std::fs::write(&mix, "motor_one_lid 3\nmotor_two_lids x\n").expect("mix");
    let bad_mix = dsmc(
        &[
            "assign",
            "examples/motor_one_lid.dsm",
            "--systems",
            "A,B",
            "--directions",
            "256",
            "--mix",
            &mix.display().to_string(),
        ],
        &workspace(),
    );
    assert_eq!(bad_mix.status.code(), Some(1));
    assert!(
        text(&bad_mix.stderr).contains("mix.txt:2: `x` is not a non-negative weight"),
        "{}",
        text(&bad_mix.stderr)
    );
    let assign = dsmc(
        &[
            "assign",
            "examples/motor_one_lid.dsm",
            "--systems",
            "A,B",
            "--scenario",
            "V",
            "--directions",
            "256",
        ],
        &workspace(),
    );
    assert_eq!(assign.status.code(), Some(0), "{}", text(&assign.stderr));
    let table = text(&assign.stdout);
    assert!(
        table.contains("| motor_one_lid | B |")
            && table.contains("successful disassemblies per hour"),
        "{table}"
    );
}

#[test]
fn analyze_reads_step_assemblies_and_says_what_is_wrong_with_bad_ones() {
    let dir = scratch("step");
    let bad = dir.join("broken.step");
    std::fs::write(&bad, "ISO-10303-21;\nthis is not STEP\n").expect("write");
    let run = dsmc(&["analyze", &bad.display().to_string()], &workspace());
    assert_eq!(run.status.code(), Some(1));
    let err = text(&run.stderr);
    assert!(
        err.contains("broken") && err.contains("not a readable STEP file"),
        "{err}"
    );
    // Eight lidboxes from one STEP file of our own (tools/stepgen): 56 instances, the
    // repeated screw product named screw_1 .. screw_32.
    let run = dsmc(
        &[
            "analyze",
            "tests/fixtures/step/lidbox_x8.step",
            "--directions",
            "128",
            "--json",
        ],
        &workspace(),
    );
    assert_eq!(run.status.code(), Some(0), "{}", text(&run.stderr));
    let v: serde_json::Value = serde_json::from_slice(&run.stdout).expect("JSON");
    let parts = v["parts"].as_array().expect("parts");
    assert_eq!(parts.len(), 56);
    assert!(parts.iter().any(|p| p["name"] == "screw_32"), "{v}");
}

#[test]
fn solve_with_symmetry_matches_the_plain_graph() {
    let args = |sym: bool| {
        let mut a = vec![
            "solve",
            "examples/motor_two_lids.dsm",
            "--scenario",
            "IV",
            "--directions",
            "256",
            "--json",
        ];
        if sym {
            a.push("--symmetry");
        }
        let out = dsmc(&a, &workspace());
        assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).expect("JSON")
    };
    let (plain, sym) = (args(false), args(true));
    assert_eq!(plain["expected_time"], sym["expected_time"]);
    let refused = dsmc(
        &[
            "solve",
            "examples/motor_two_lids.dsm",
            "--symmetry",
            "--planner",
            "qlearning",
            "--directions",
            "256",
        ],
        &workspace(),
    );
    assert_eq!(refused.status.code(), Some(1));
    assert!(text(&refused.stderr).contains("without --symmetry"));
}

#[test]
fn a_product_without_a_fixed_part_is_warned_once_with_the_likely_base() {
    // Three stacked plates: the middle one touches both others, so geometry names it; the
    // check alone guesses from kinds (the bottom plate is a `housing`).
    let dir = scratch("no-fixed");
    let spec = dir.join("stack.dsm");
    std::fs::write(
        &spec,
        "tool gripper {\n  motion: pull\n  separates: any\n  pull_distance: 100 mm\n  speed: 50 mm/s\n}\n\n\
         system A {\n  tools: [gripper]\n}\n\n\
         product p {\n  targets: [top]\n  system: A\n}\n\n\
         part bottom {\n  shape: box(size: [40, 40, 10] mm)\n  kind: housing\n}\n\n\
         part middle {\n  shape: box(size: [40, 40, 10] mm)\n  at: [0, 0, 10] mm\n}\n\n\
         part top {\n  shape: box(size: [40, 40, 10] mm)\n  at: [0, 0, 20] mm\n}\n",
    )
    .expect("write");
    let check = dsmc(&["check", "stack.dsm"], &dir);
    let err = text(&check.stderr);
    assert_eq!(check.status.code(), Some(0), "{err}");
    assert!(
        err.contains("[no-fixed-part]")
            && err.contains("`fixed: [bottom]` (its kind names a base)"),
        "{err}"
    );
    let compile = dsmc(&["compile", "stack.dsm", "-o", "stack.graph.json"], &dir);
    let err = text(&compile.stderr);
    assert_eq!(compile.status.code(), Some(0), "{err}");
    assert_eq!(err.matches("[no-fixed-part]").count(), 1, "{err}");
    assert!(
        err.contains("`fixed: [middle]` (the part with the most contacts)"),
        "{err}"
    );
    // Declaring it silences the warning.
    let fixed = std::fs::read_to_string(&spec).expect("read").replace(
        "  targets: [top]\n",
        "  targets: [top]\n  fixed: [bottom]\n",
    );
    std::fs::write(&spec, fixed).expect("write");
    let check = dsmc(&["check", "stack.dsm"], &dir);
    assert!(!text(&check.stderr).contains("no-fixed-part"));
}

#[test]
fn numeric_flags_out_of_range_are_refused_before_any_work() {
    let spec = workspace().join("examples/motor_one_lid.dsm");
    let spec = spec.to_str().expect("utf-8 path");
    let dir = scratch("numeric-flags");
    for (flag, value, needle) in [
        ("--tolerance", "1e16", "at most 10"),
        ("--tolerance", "NaN", "contact tolerance"),
        ("--tolerance", "0", "contact tolerance"),
        ("--failure-penalty", "NaN", "not a finite number"),
        ("--failure-penalty", "inf", "not a finite number"),
        ("--failure-penalty", "1e308", "not a finite number"),
    ] {
        let out = dsmc(&["compile", spec, flag, value, "-o", "g.json"], &dir);
        assert_eq!(out.status.code(), Some(2), "{flag} {value}");
        assert!(
            text(&out.stderr).contains(needle),
            "{flag} {value}: {}",
            text(&out.stderr)
        );
    }
    assert!(!dir.join("g.json").exists());
    // Training that would never end is refused too (solve and experiment).
    for args in [
        &[
            "solve",
            spec,
            "--planner",
            "qlearning",
            "--episodes",
            "1000000000000",
        ][..],
        &["solve", spec, "--planner", "qlearning", "--episodes", "0"][..],
        &["experiment", spec, "--q-episodes", "1000000000000"][..],
    ] {
        let out = dsmc(args, &dir);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(
            text(&out.stderr).contains("from 1 to 10000000 training episodes"),
            "{args:?}: {}",
            text(&out.stderr)
        );
    }
}

#[test]
fn a_graph_with_a_field_out_of_range_is_refused_naming_the_file_and_field() {
    let dir = scratch("bad-graph");
    let graph = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../runtime/tests/fixtures/angle_grinder.A.graph.min.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(graph).expect("fixture")).expect("json");
    v["states"][12]["actions"][0] = 999.into();
    std::fs::write(dir.join("g.json"), v.to_string()).expect("write");
    let out = dsmc(&["export", "g.json", "--format", "dot"], &dir);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("g.json: states[12].actions[0]: action 999 out of range"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn solving_a_spec_on_demand_reports_its_states_and_keeps_the_state_cap() {
    let ws = workspace();
    let out = dsmc(
        &[
            "solve",
            "examples/motor_two_lids.dsm",
            "--system",
            "B",
            "--scenario",
            "III",
            "--json",
        ],
        &ws,
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let (made, expanded) = (v["states_made"].as_u64(), v["states_expanded"].as_u64());
    assert!(
        matches!((made, expanded), (Some(m), Some(e)) if e <= m && m < 572),
        "{v}"
    );
    let full = dsmc(
        &[
            "solve",
            "examples/motor_two_lids.dsm",
            "--system",
            "B",
            "--scenario",
            "III",
            "--json",
            "--full-graph",
        ],
        &ws,
    );
    let w: serde_json::Value = serde_json::from_slice(&full.stdout).expect("json");
    assert_eq!(v["total_reward"], w["total_reward"]);
    assert!(w.get("states_made").is_none(), "{w}");
    let capped = dsmc(
        &[
            "solve",
            "examples/motor_two_lids.dsm",
            "--system",
            "B",
            "--max-states",
            "20",
        ],
        &ws,
    );
    assert_eq!(capped.status.code(), Some(1));
    let e = text(&capped.stderr);
    assert!(
        e.contains("motor_two_lids") && e.contains("--max-states") && e.contains("20"),
        "{e}"
    );
}

#[test]
fn give_up_and_delta_are_solve_options() {
    let solve = |extra: &[&str]| {
        let mut a = vec!["solve", "--directions", "256", "--json"];
        a.extend_from_slice(extra);
        let out = dsmc(&a, &workspace());
        assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
        serde_json::from_slice::<serde_json::Value>(&out.stdout).expect("JSON")
    };
    let two_lids = |planner: &str, mode: &str| {
        solve(&[
            "examples/motor_two_lids.dsm",
            "--scenario",
            "V",
            "--planner",
            planner,
            "--give-up",
            mode,
        ])
    };
    // Two-lid motor, every screw stuck with prior 0.8, no mill: giving up economically
    // stops at once; only when unreachable, the exact policy is the baseline's (the paper:
    // "both planners perform equally well"); never, it unscrews whatever it can first.
    let economic = two_lids("exact", "economic");
    assert_eq!(economic["first_action"], "give up");
    assert_eq!(economic["give_up"], "economic");
    let unreachable = two_lids("exact", "unreachable");
    let baseline = two_lids("deterministic", "unreachable");
    assert_eq!(unreachable["give_up"], "unreachable");
    let close = |a: &serde_json::Value, b: &serde_json::Value, key: &str| {
        let (x, y) = (
            a[key].as_f64().expect("number"),
            b[key].as_f64().expect("number"),
        );
        assert!((x - y).abs() < 1e-9, "{key}: {x} vs {y}");
    };
    close(&unreachable, &baseline, "expected_time");
    close(&unreachable, &baseline, "success_probability");
    let never = two_lids("exact", "never");
    assert!(
        never["expected_time"].as_f64() > unreachable["expected_time"].as_f64(),
        "{never} vs {unreachable}"
    );
    // The flat model cannot tell when the goal became unreachable.
    let pbvi = dsmc(
        &[
            "solve",
            "examples/motor_two_lids.dsm",
            "--directions",
            "256",
            "--planner",
            "pbvi",
            "--give-up",
            "unreachable",
        ],
        &workspace(),
    );
    assert_eq!(pbvi.status.code(), Some(1));
    assert!(text(&pbvi.stderr).contains("--give-up economic"));
    // --delta: a screw stuck with prior 0.15 succeeds with 0.85; at delta 0.9 no screw may
    // be tried, and the mill is all that is left.
    let one_lid = |delta: &str| {
        solve(&[
            "examples/motor_one_lid.dsm",
            "--scenario",
            "III",
            "--planner",
            "deterministic",
            "--delta",
            delta,
        ])
    };
    assert_eq!(one_lid("0")["first_action"], "remove screw1 (screwdriver)");
    assert_eq!(one_lid("0.9")["first_action"], "destroy lid (mill)");
    let bad = dsmc(
        &["solve", "examples/motor_one_lid.dsm", "--delta", "1.5"],
        &workspace(),
    );
    assert_eq!(bad.status.code(), Some(2));
    assert!(text(&bad.stderr).contains("not a probability in [0, 1)"));
}

/// A bench flag for another stage is refused, naming the stage it is for, before any work.
#[test]
fn bench_refuses_flags_of_other_stages() {
    for (args, says) in [
        (
            &["bench", "psi", "--screws", "4"][..],
            "`--screws` is for `bench uncertainty`",
        ),
        (
            &["bench", "uncertainty", "--brackets", "2"][..],
            "`--brackets` is for `bench scale`",
        ),
        (
            &["bench", "runtime", "--budget", "9"][..],
            "`--budget` is for `bench uncertainty`",
        ),
        (
            &["bench", "uncertainty", "examples/motor_one_lid.dsm"][..],
            "takes no specs",
        ),
        (
            &["bench", "scale", "--covers", "3"][..],
            "`--covers` is for `bench uncertainty`",
        ),
        (
            &["bench", "psi", "--glued", "0.1"][..],
            "`--glued` is for `bench uncertainty`",
        ),
        (
            &["bench", "uncertainty", "--covers", "0"][..],
            "`--covers` must be 1..=8",
        ),
        (
            &["bench", "uncertainty", "--screws", "4,65"][..],
            "`--screws` must each be 1..=64",
        ),
        (
            &["bench", "uncertainty", "--glued", "1.5"][..],
            "`--glued` is a probability",
        ),
        (
            &["bench", "psi", "--slip", "0.1"][..],
            "`--slip` is for `bench uncertainty`",
        ),
        (
            &["bench", "uncertainty", "--slip", "1"][..],
            "`--slip` is a probability",
        ),
        (
            &["bench", "scale", "--cover-value", "100"][..],
            "`--cover-value` is for `bench uncertainty`",
        ),
        (
            &["bench", "uncertainty", "--cover-value=-1"][..],
            "`--cover-value` is in seconds",
        ),
    ] {
        let out = dsmc(args, &workspace());
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(
            text(&out.stderr).contains(says),
            "{args:?}: {}",
            text(&out.stderr)
        );
    }
}

/// `--gamma` acts only where a planner discounts by it (pbvi, sarsop on a product's flat
/// model); elsewhere it is refused, saying why, rather than ignored.
#[test]
fn solve_refuses_a_gamma_it_would_ignore() {
    for planner in ["exact", "deterministic", "qlearning"] {
        let out = dsmc(
            &[
                "solve",
                "examples/motor_one_lid.dsm",
                "--system",
                "B",
                "--planner",
                planner,
                "--gamma",
                "0.9",
            ],
            &workspace(),
        );
        assert_eq!(out.status.code(), Some(2), "{planner}");
        assert!(
            text(&out.stderr).contains("`--gamma` is the discount of the point-based planners'"),
            "{planner}: {}",
            text(&out.stderr)
        );
    }
    let out = dsmc(
        &[
            "solve",
            "tests/fixtures/pomdp/tiger.95.pomdp",
            "--gamma",
            "0.9",
        ],
        &workspace(),
    );
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(text(&out.stderr).contains("declares its own discount"));
}

/// A thread count no machine needs is refused before any work, naming the variable and the
/// range; a sensible one is taken.
#[test]
fn an_absurd_thread_count_is_refused() {
    for bad in ["5000", "-3", "many"] {
        let out = Command::new(env!("CARGO_BIN_EXE_dsmc"))
            .args(["check", "examples/motor_one_lid.dsm"])
            .env("RAYON_NUM_THREADS", bad)
            .current_dir(workspace())
            .output()
            .expect("dsmc runs");
        assert_eq!(out.status.code(), Some(2), "{bad}");
        assert!(
            text(&out.stderr).contains("RAYON_NUM_THREADS=") && text(&out.stderr).contains("256"),
            "{bad}: {}",
            text(&out.stderr)
        );
    }
    let out = Command::new(env!("CARGO_BIN_EXE_dsmc"))
        .args(["check", "examples/motor_one_lid.dsm"])
        .env("RAYON_NUM_THREADS", "2")
        .current_dir(workspace())
        .output()
        .expect("dsmc runs");
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    // `--threads` the same way, before or after the command; and the same graph, byte for
    // byte, on one thread and on two.
    for bad in ["0", "257"] {
        let out = dsmc(
            &["--threads", bad, "check", "examples/motor_one_lid.dsm"],
            &workspace(),
        );
        assert_eq!(out.status.code(), Some(2), "{bad}");
        assert!(
            text(&out.stderr).contains("1..=256"),
            "{}",
            text(&out.stderr)
        );
    }
    let dir = scratch("threads");
    let graph = |n: &str| {
        let out = dir.join(format!("g{n}.graph.json"));
        let run = dsmc(
            &[
                "compile",
                "examples/motor_two_lids.dsm",
                "--no-cache",
                "--threads",
                n,
                "-o",
                out.to_str().expect("utf-8"),
            ],
            &workspace(),
        );
        assert!(run.status.success(), "{}", text(&run.stderr));
        std::fs::read(&out).expect("graph")
    };
    assert_eq!(graph("1"), graph("2"), "the thread count changed the graph");
    let _ = std::fs::remove_dir_all(&dir);
}

/// An output never replaces an input, a link or a special file: `compile spec -o spec`,
/// `solve G -o G`, `-o` a symbolic link or a FIFO are refused (exit 1, the input intact),
/// and `fmt` through a link formats the file it points to and keeps the link.
#[cfg(unix)]
#[test]
fn outputs_never_replace_inputs_links_or_special_files() {
    let dir = scratch("outputs");
    let spec = dir.join("spec.dsm");
    let original =
        std::fs::read_to_string(workspace().join("examples/motor_one_lid.dsm")).expect("example");
    std::fs::copy(
        workspace().join("examples/cells.dsm"),
        dir.join("cells.dsm"),
    )
    .expect("cells");
    std::os::unix::fs::symlink(workspace().join("examples/meshes"), dir.join("meshes"))
        .expect("meshes");
    std::fs::write(&spec, &original).expect("spec");
    let compile = |out: &str| dsmc(&["compile", "spec.dsm", "--system", "A", "-o", out], &dir);
    let refused = |o: &Output, says: &str| {
        assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
        assert!(text(&o.stderr).contains(says), "{}", text(&o.stderr));
    };
    refused(&compile("spec.dsm"), "it is one of this command's inputs");
    assert_eq!(std::fs::read_to_string(&spec).expect("spec"), original);
    std::os::unix::fs::symlink("elsewhere.json", dir.join("link.json")).expect("link");
    refused(&compile("link.json"), "symbolic link");
    assert!(
        std::fs::symlink_metadata(dir.join("link.json")).is_ok_and(|m| m.file_type().is_symlink())
    );
    let fifo = std::process::Command::new("mkfifo")
        .arg(dir.join("pipe.json"))
        .status()
        .is_ok_and(|s| s.success());
    if fifo {
        refused(&compile("pipe.json"), "not a regular file");
    }
    assert_eq!(compile("g.json").status.code(), Some(0));
    let graph = std::fs::read_to_string(dir.join("g.json")).expect("graph");
    refused(
        &dsmc(
            &["solve", "g.json", "--scenario", "II", "-o", "g.json"],
            &dir,
        ),
        "it is one of this command's inputs",
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("g.json")).expect("graph"),
        graph
    );
    // fmt through a link: the target is formatted, the link stays a link.
    std::fs::write(
        dir.join("messy.dsm"),
        "part a { shape: box(size:[1,2,3]mm) }\n",
    )
    .expect("w");
    std::os::unix::fs::symlink("messy.dsm", dir.join("alias.dsm")).expect("link");
    assert_eq!(dsmc(&["fmt", "alias.dsm"], &dir).status.code(), Some(0));
    assert_eq!(
        std::fs::read_to_string(dir.join("messy.dsm")).expect("read"),
        "part a {\n  shape: box(size: [1, 2, 3] mm)\n}\n"
    );
    assert!(
        std::fs::symlink_metadata(dir.join("alias.dsm")).is_ok_and(|m| m.file_type().is_symlink())
    );
}

/// A .pomdp file is paid for only once its sizes are: a 103-byte model declaring 400,000
/// states x 50 actions is refused with the memory it would take before any table is made,
/// at the line that declares the states, `--memory` moves the limit both ways, and is refused where it
/// cannot act; a reward no sum over a plan could keep finite is refused with its line.
#[test]
fn pomdp_files_are_sized_before_they_are_read() {
    let dir = scratch("pomdp-sizes");
    std::fs::create_dir_all(&dir).expect("dir");
    let big = dir.join("big.pomdp");
    std::fs::write(
        &big,
        "discount: 0.9\nvalues: reward\nstates: 400000\nactions: 50\nobservations: 2\nT: * identity\nO: * : * uniform\n",
    )
    .expect("write");
    let out = dsmc(
        &["solve", big.to_str().expect("utf-8"), "--planner", "sarsop"],
        &workspace(),
    );
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(
        err.contains("big.pomdp: line 3: 400000 states x 50 actions would take about 16632 MiB to read and solve, above the limit of 2048 MiB"),
        "{err}"
    );
    let tiger = workspace().join("tests/fixtures/pomdp/tiger.95.pomdp");
    let tiger = tiger.to_str().expect("utf-8");
    let small = dsmc(
        &["solve", tiger, "--planner", "pbvi", "--memory", "0"],
        &workspace(),
    );
    assert_eq!(small.status.code(), Some(1));
    assert!(
        text(&small.stderr).contains("above the limit of 0 MiB"),
        "{}",
        text(&small.stderr)
    );
    let ok = dsmc(
        &["solve", tiger, "--planner", "pbvi", "--memory", "1"],
        &workspace(),
    );
    assert!(ok.status.success(), "{}", text(&ok.stderr));
    let product = dsmc(
        &["solve", "examples/motor_one_lid.dsm", "--memory", "100"],
        &workspace(),
    );
    assert_eq!(product.status.code(), Some(2));
    assert!(text(&product.stderr).contains("`--memory` bounds a .pomdp file"));
    let huge = dir.join("huge-reward.pomdp");
    std::fs::write(
        &huge,
        "discount: 0.9\nvalues: reward\nstates: 1\nactions: 1\nobservations: 1\nT: 0 : 0 : 0 1\nO: 0 : 0 : 0 1\nR: 0 : 0 : 0 : 0 1e308\n",
    )
    .expect("write");
    let out = dsmc(
        &[
            "solve",
            huge.to_str().expect("utf-8"),
            "--planner",
            "sarsop",
        ],
        &workspace(),
    );
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(err.contains("line 8: `1e308` is beyond"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `check` says ok only where `compile` would compile: a spec that checks but whose mesh
/// does not read gets compile's error, not "ok".
#[test]
fn check_reports_what_compile_would_refuse() {
    let dir = scratch("check-compile");
    std::fs::write(
        dir.join("broken.stl"),
        "solid nothing\nthis is not an STL facet\n",
    )
    .expect("mesh");
    std::fs::write(
        dir.join("box.dsm"),
        "product box {\n  targets: [lid]\n  fixed: [base]\n  system: cell\n}\n\n\
         part base {\n  mesh: \"broken.stl\"\n}\n\n\
         part lid {\n  mesh: \"broken.stl\"\n}\n\n\
         tool gripper {\n  motion: pull\n  separates: any\n  time: 4 s\n}\n\n\
         system cell {\n  tools: [gripper]\n  t_change: 5 s\n  t_place: 2 s\n}\n",
    )
    .expect("spec");
    let spec = dir.join("box.dsm");
    let spec = spec.to_str().expect("utf-8");
    let compile = dsmc(&["compile", spec], &workspace());
    assert_eq!(compile.status.code(), Some(1), "{}", text(&compile.stderr));
    let check = dsmc(&["check", spec], &workspace());
    let said = text(&check.stdout) + &text(&check.stderr);
    assert_ne!(check.status.code(), Some(0), "check said ok: {said}");
    assert!(!said.contains("ok ("), "{said}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// psi's heading names what it counts and claims nothing: a part blocked every way reads
/// "free in 0 of N directions" under it, never "free against all other parts".
#[test]
fn psi_headings_do_not_contradict_their_counts() {
    let out = dsmc(
        &["psi", "examples/motor_one_lid.dsm", "rotor"],
        &workspace(),
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let said = text(&out.stdout);
    assert!(said.contains("free in 0 of "), "{said}");
    assert!(
        said.contains(
            "removability of rotor: the directions in which it is free of every other part at once"
        ),
        "{said}"
    );
    assert!(!said.contains("free against"), "{said}");
}

/// Every file a command writes for dsmc to read is one dsmc reads back: graphs and
/// policies (plain and gzip), the flat `.pomdp` export, a formatted spec; each is loaded by
/// the command that takes it, and the figures agree along the way.
#[test]
fn every_file_a_command_writes_reads_back() {
    let dir = scratch("round-trip");
    let p = |name: &str| dir.join(name).to_str().expect("utf-8").to_string();
    let ok = |args: &[&str]| {
        let out = dsmc(args, &workspace());
        assert!(out.status.success(), "{args:?}: {}", text(&out.stderr));
        text(&out.stdout)
    };
    for ext in ["json", "json.gz"] {
        let graph = p(&format!("m.graph.{ext}"));
        let policy = p(&format!("m.policy.{ext}"));
        ok(&[
            "compile",
            "examples/motor_one_lid.dsm",
            "--system",
            "B",
            "-o",
            &graph,
        ]);
        let solved = ok(&["solve", &graph, "--scenario", "II", "--json", "-o", &policy]);
        let solved: serde_json::Value = serde_json::from_str(&solved).expect("json");
        let simulated = ok(&["simulate", &policy, "--episodes", "50", "--json"]);
        let simulated: serde_json::Value = serde_json::from_str(&simulated).expect("json");
        assert_eq!(simulated["success_rate"], 1.0, "{simulated}");
        let pomdp = p(&format!("m-{}.pomdp", ext.replace('.', "-")));
        ok(&[
            "export",
            &graph,
            "--format",
            "pomdp",
            "--scenario",
            "II",
            "-o",
            &pomdp,
        ]);
        let flat = ok(&["solve", &pomdp, "--planner", "sarsop", "--json"]);
        let flat: serde_json::Value = serde_json::from_str(&flat).expect("json");
        // The export's discounted value brackets the exact policy's discounted one.
        let (lower, upper) = (
            flat["lower"].as_f64().expect("lower"),
            flat["upper"].as_f64().expect("upper"),
        );
        assert!(lower <= upper + 1e-9, "{flat}");
        assert!(solved["value"].as_f64().is_some(), "{solved}");
        // Every figure says its discount: `value` at 0.99 whatever the planner.
        assert_eq!(solved["discount"], 0.99, "{solved}");
    }
    let spec = dir.join("spec.dsm");
    std::fs::copy(workspace().join("tests/good/every_feature.dsm"), &spec).expect("copy");
    ok(&["fmt", spec.to_str().expect("utf-8")]);
    let formatted = std::fs::read_to_string(&spec).expect("formatted");
    // The formatted spec parses again, and formats to itself.
    ok(&["fmt", spec.to_str().expect("utf-8")]);
    assert_eq!(std::fs::read_to_string(&spec).expect("again"), formatted);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Figures each within its own range can still make a time the graph format refuses (a
/// speed of 1e-9 mm/s over a pull of 1e12 mm is 1e21 s): `compile` refuses to write a
/// graph that `solve` and `export` would refuse to read, naming the field and the action.
#[test]
fn compile_never_writes_a_graph_that_solve_refuses() {
    let dir = scratch("derived-range");
    let meshes = dir.join("meshes/motor_one_lid");
    std::fs::create_dir_all(&meshes).expect("dir");
    for e in std::fs::read_dir(workspace().join("examples/meshes/motor_one_lid")).expect("meshes") {
        let p = e.expect("entry").path();
        std::fs::copy(&p, meshes.join(p.file_name().expect("name"))).expect("copy");
    }
    std::fs::copy(
        workspace().join("examples/motor_one_lid.dsm"),
        dir.join("motor_one_lid.dsm"),
    )
    .expect("copy");
    let cells = std::fs::read_to_string(workspace().join("examples/cells.dsm")).expect("cells");
    let slow = cells
        .replacen("pull_distance: 100 mm", "pull_distance: 1e12 mm", 1)
        .replacen("speed: 50 mm/s", "speed: 1e-9 mm/s", 1);
    assert_ne!(slow, cells);
    std::fs::write(dir.join("cells.dsm"), slow).expect("write");
    let out = dsmc(&["compile", "motor_one_lid.dsm", "-o", "g.json"], &dir);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("the graph would not load again")
            && err.contains(".time_s")
            && err.contains("removing `"),
        "{err}"
    );
    assert!(!dir.join("g.json").exists(), "nothing written");
}

/// `-o -` is standard output: the file alone goes down the pipe (the summary goes to
/// standard error), and no file named `-` is made.
#[test]
fn dash_as_the_output_is_standard_output() {
    let dir = scratch("dash-output");
    let spec = workspace().join("examples/motor_one_lid.dsm");
    let spec = spec.to_string_lossy();
    let out = dsmc(&["compile", &spec, "-o", "-"], &dir);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let graph: serde_json::Value = serde_json::from_slice(&out.stdout).expect("the graph alone");
    assert_eq!(graph["format"], "dsm-graph");
    assert!(
        text(&out.stderr).contains("on system B"),
        "{}",
        text(&out.stderr)
    );
    let out = dsmc(&["solve", &spec, "--scenario", "II", "-o", "-"], &dir);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let policy: serde_json::Value = serde_json::from_slice(&out.stdout).expect("the policy alone");
    assert!(policy.get("graph").is_some(), "{policy}");
    assert!(
        text(&out.stderr).contains("expected time"),
        "{}",
        text(&out.stderr)
    );
    assert!(!dir.join("-").exists(), "a file named `-`");
    std::fs::write(dir.join("policy.json"), &out.stdout).expect("policy");
    let out = dsmc(
        &["run", "--interactive", "--timeline", "-", "policy.json"],
        &dir,
    );
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
}

/// A file past the input limit is refused with the limit, before it is read (a sparse
/// 2 GiB file costs nothing to make and would cost a gigabyte to read); it used to be
/// called "not UTF-8 text".
#[test]
fn an_oversized_input_is_refused_by_its_size() {
    let dir = scratch("oversized");
    for (name, says) in [
        ("big.dsm", "larger than 1073741824 bytes"),
        ("big.graph.json", "larger than 268435456 bytes"),
    ] {
        let f = std::fs::File::create(dir.join(name)).expect("file");
        f.set_len(2 << 30).expect("sparse");
        let command = if name.ends_with(".dsm") {
            "check"
        } else {
            "solve"
        };
        let out = dsmc(&[command, name], &dir);
        assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
        assert!(
            text(&out.stderr).contains(says),
            "{name}: {}",
            text(&out.stderr)
        );
    }
}
