//! psi under any placement (issue "Geometric truth under any placement", items 7 and 8).
//!
//! Rotating and translating a whole assembly changes nothing physical, so psi must not change
//! either: every direction psi takes from the geometry (the axes of the frame the assembly
//! came in, cylinder axes, contact normals) must come back rotated, with the same verdict for
//! every ordered pair, and the liaison graph and the interferences must stay the same. In every
//! analysis psi_ij(d) == psi_ji(-d) (i moving along d relative to j is j moving along -d
//! relative to i). And the burr puzzle's published disassembly must replay, plain and rotated.
//!
//! Data: `tests/fixtures/cad/*` and AS1's STL exports (`tests/fixtures/step/as1/stl`;
//! vendored, see each SOURCE.md) and the example products' meshes. Every check counts its
//! mismatches and reports a short summary at the end, so one run shows the whole picture.

use dsm_frontend::model::{MeshFormat, Placement};
use dsm_frontend::source::{FsProvider, MemProvider};
use dsm_geometry::assemble::{MeshCache, MeshSpec};
use dsm_geometry::directions::Origin;
use dsm_geometry::mesh::{V3, rotation};
use dsm_geometry::psi::{Analysis, Options, Solid, analyze};
use nalgebra::Rotation3;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const OPTS: Options = Options {
    sampled: 256,
    tolerance_mm: 0.1,
};

/// Rotated and then moved by about a metre: far enough from the origin that f32 rounding in
/// the collision library is a few 1e-5 mm, well below the tolerance.
const SHIFT_MM: [f64; 3] = [870.0, -640.0, 1130.0];
const SEEDS: [u64; 3] = [0x5EED_0001, 0x5EED_0002, 0x5EED_0003];
/// A rotated derived direction must be found within this distance (unit vectors): contact
/// normals are area-weighted means over faces whose OBJ coordinates carry ~1e-6 noise, and
/// slides are cross products of two such normals.
const SAME_DIRECTION: f64 = 1e-4;
/// Closer than this (the direction set's own merging distance, 1e-3 rad) it is reported as
/// moved rather than missing, and its verdicts are still compared.
const NEAR_DIRECTION: f64 = 1e-3;

/// The burr OBJ has 1 voxel = 1.0: 10 mm, so the 0.1 mm tolerance is 1 % of a voxel.
const BURR_MM_PER_VOXEL: f64 = 10.0;
/// ASAP's beams are inch-sized parts written in cm (SOURCE.md).
const ASAP_TO_MM: f64 = 10.0;
/// The LACK coffee table (90 x 55 x 45 cm) from its unit-normalised OBJs (SOURCE.md).
const LACK_TO_MM: f64 = 573.7;
/// The STEFAN chair (90 cm tall) from its unit-normalised OBJs (SOURCE.md).
const STEFAN_TO_MM: f64 = 647.2;

// ---------------------------------------------------------------------------------------
// Placements.

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn unit(state: &mut u64) -> f64 {
    (splitmix64(state) >> 11) as f64 / (1u64 << 53) as f64
}

/// A seeded rotation (three angles about x, y, z, as `Placement` takes them) and SHIFT_MM.
fn seeded(seed: u64) -> Placement {
    let mut s = seed;
    let rx = unit(&mut s) * 360.0 - 180.0;
    let ry = unit(&mut s) * 180.0 - 90.0;
    let rz = unit(&mut s) * 360.0 - 180.0;
    Placement {
        translation_mm: SHIFT_MM,
        rotation_deg: [rx, ry, rz],
    }
}

/// `outer` applied after `inner`, as one placement (same Euler convention as `rotation`).
fn compose(outer: &Placement, inner: &Placement) -> Placement {
    let r = rotation(outer) * rotation(inner);
    let t = rotation(outer) * V3::from(inner.translation_mm) + V3::from(outer.translation_mm);
    let (rx, ry, rz) = r.euler_angles();
    let p = Placement {
        translation_mm: [t.x, t.y, t.z],
        rotation_deg: [rx.to_degrees(), ry.to_degrees(), rz.to_degrees()],
    };
    assert!(
        (rotation(&p).matrix() - r.matrix()).abs().max() < 1e-12,
        "Euler convention of the composed placement"
    );
    p
}

fn fmt(v: &V3) -> String {
    format!("[{:+.4}, {:+.4}, {:+.4}]", v.x, v.y, v.z)
}

// ---------------------------------------------------------------------------------------
// Loading.

fn fixture(dir: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/cad")
        .join(dir);
    assert!(p.is_dir(), "fixture missing: {}", p.display());
    p
}

/// Every OBJ of a fixture folder in name order, scaled to mm and placed by `placement`, the
/// way a spec's `mesh:` with `at:`/rotation loads it.
fn fixture_solids(dir: &str, scale_to_mm: f64, placement: &Placement) -> Vec<Solid> {
    fixture_solids_moved(dir, scale_to_mm, placement, &BTreeMap::new())
}

/// The same, with some parts first translated in their own frame (`offsets`, in mm).
fn fixture_solids_moved(
    dir: &str,
    scale_to_mm: f64,
    placement: &Placement,
    offsets: &BTreeMap<String, V3>,
) -> Vec<Solid> {
    folder_solids(
        &fixture(dir),
        MeshFormat::Obj,
        scale_to_mm,
        placement,
        offsets,
    )
}

/// AS1's STL exports (`tests/fixtures/step/as1/stl`, mm), placed by `placement`.
fn as1_stl_solids(placement: &Placement) -> Vec<Solid> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/step/as1/stl");
    folder_solids(&dir, MeshFormat::Stl, 1.0, placement, &BTreeMap::new())
}

/// Every mesh file of `format` in `dir`, in name order, each part named by its file stem,
/// scaled to mm, first translated by its `offsets` entry in its own frame, then placed by
/// `placement` - the way a spec's `mesh:` with `at:`/rotation loads it.
fn folder_solids(
    dir: &Path,
    format: MeshFormat,
    scale_to_mm: f64,
    placement: &Placement,
    offsets: &BTreeMap<String, V3>,
) -> Vec<Solid> {
    let files = mesh_files(dir, format);
    load_files(&files, &FsProvider, format, scale_to_mm, |name| {
        let local = Placement {
            translation_mm: offsets.get(name).map_or([0.0; 3], |o| [o.x, o.y, o.z]),
            rotation_deg: [0.0; 3],
        };
        compose(placement, &local)
    })
}

/// The mesh files of `format` in `dir`, in name order.
fn mesh_files(dir: &Path, format: MeshFormat) -> Vec<PathBuf> {
    let ext = match format {
        MeshFormat::Obj => "obj",
        MeshFormat::Stl => "stl",
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("readable folder")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == ext))
        .collect();
    files.sort();
    files
}

/// Each file a part named by its stem, read through `provider`, scaled to mm and placed
/// by `placement_of(name)`, as a spec's `mesh:` loads it.
fn load_files(
    files: &[PathBuf],
    provider: &dyn dsm_frontend::source::Provider,
    format: MeshFormat,
    scale_to_mm: f64,
    placement_of: impl Fn(&str) -> Placement,
) -> Vec<Solid> {
    let mut cache = MeshCache::new(provider);
    files
        .iter()
        .map(|f| {
            let name = f
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let placed = placement_of(&name);
            let spec = MeshSpec {
                name: name.clone(),
                path: f,
                format,
                object: None,
                scale_to_mm,
                placement: &placed,
                at: None,
            };
            cache
                .solid(&spec, &mut vec![])
                .unwrap_or_else(|e| panic!("{}: {}", f.display(), e.diagnostic().message))
        })
        .collect()
}

/// Every OBJ of a fixture folder as CAD would export it already placed: each vertex turned
/// and moved by `placement` in the file, written with 9 decimals (the way a rotated
/// export rounds it), then loaded unplaced. Unlike `fixture_solids`, where the placement
/// is applied after welding, every step of loading (welding, dropping slivers) sees the
/// rounded, rotated coordinates.
fn exported_solids(dir: &str, scale_to_mm: f64, placement: &Placement) -> Vec<Solid> {
    let files = mesh_files(&fixture(dir), MeshFormat::Obj);
    let r = rotation(placement);
    let shift = V3::from(placement.translation_mm) / scale_to_mm;
    let turned = |line: &str| -> String {
        let Some(rest) = line.strip_prefix("v ") else {
            return line.to_string();
        };
        let c: Vec<f64> = rest
            .split_whitespace()
            .map(|x| x.parse().expect("OBJ coordinate"))
            .collect();
        let v = r * V3::new(c[0], c[1], c[2]) + shift;
        format!("v {:.9} {:.9} {:.9}", v.x, v.y, v.z)
    };
    let provider = files.iter().fold(MemProvider::default(), |m, f| {
        let text = std::fs::read_to_string(f).expect("readable OBJ");
        let out: Vec<String> = text.lines().map(turned).collect();
        m.with(f.clone(), out.join("\n"))
    });
    load_files(&files, &provider, MeshFormat::Obj, scale_to_mm, |_| {
        Placement::default()
    })
}

fn example_paths() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples");
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("examples/")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "dsm"))
        .collect();
    v.sort();
    v
}

/// A product's solids through the front end and `assemble::solids`, with every part's
/// placement composed with `outer` (the whole product turned and moved). `None` for a file
/// that declares no product with parts (a cell library).
fn example_solids(path: &Path, outer: &Placement) -> Option<Vec<Solid>> {
    let checked = dsm_frontend::check(path, &FsProvider);
    let mut model = checked.model.unwrap_or_else(|| {
        panic!(
            "{} checks: {:?}",
            path.display(),
            checked
                .errors
                .iter()
                .map(|e| e.diagnostic().message)
                .collect::<Vec<_>>()
        )
    });
    if model.product.is_none() || model.parts.is_empty() {
        return None;
    }
    for part in &mut model.parts {
        part.placement = compose(outer, &part.placement);
    }
    let (solids, problems) = dsm_geometry::assemble::solids(
        &model,
        &FsProvider,
        dsm_geometry::psi::Options::default().tolerance_mm,
    );
    let errors: Vec<String> = problems
        .iter()
        .filter(|p| p.is_error())
        .map(|p| p.diagnostic().message)
        .collect();
    assert!(errors.is_empty(), "{}: {errors:?}", path.display());
    Some(solids)
}

// ---------------------------------------------------------------------------------------
// Analyses, computed once per assembly and shared by the tests.

struct Run {
    /// "as is", or the seed and the placement.
    label: String,
    /// What the run's placement does to directions (identity as is).
    rot: Rotation3<f64>,
    analysis: Analysis,
}

struct Runs {
    name: String,
    base: Run,
    rotated: Vec<Run>,
}

impl Runs {
    fn all(&self) -> impl Iterator<Item = &Run> {
        std::iter::once(&self.base).chain(&self.rotated)
    }
}

/// The ASAP beams (48k triangles) take 5-10 s an analysis once rotated (under 1 s as is) in
/// the debug profile; the covariance checks never look at sampled directions, so fewer keep
/// the file within its time budget.
const OPTS_HEAVY: Options = Options {
    sampled: 64,
    ..OPTS
};

fn build(name: &str, load: impl Fn(&Placement) -> Vec<Solid>) -> Runs {
    build_with(name, OPTS, load)
}

fn build_with(name: &str, opts: Options, load: impl Fn(&Placement) -> Vec<Solid>) -> Runs {
    let run = |label: String, p: &Placement| Run {
        label,
        rot: rotation(p),
        analysis: analyze(&load(p), opts, &|| {}).unwrap_or_else(|e| panic!("{name} ({p:?}): {e}")),
    };
    Runs {
        name: name.to_string(),
        base: run("as is".into(), &Placement::default()),
        rotated: SEEDS
            .iter()
            .map(|&seed| {
                let p = seeded(seed);
                let [a, b, c] = p.rotation_deg;
                run(
                    format!("seed {seed:#x} (rot [{a:.1}, {b:.1}, {c:.1}] deg + shift)"),
                    &p,
                )
            })
            .collect(),
    }
}

fn burr_runs() -> &'static Runs {
    static R: OnceLock<Runs> = OnceLock::new();
    R.get_or_init(|| {
        build("burr6_puzzle0", |p| {
            fixture_solids("burr6_puzzle0", BURR_MM_PER_VOXEL, p)
        })
    })
}

fn asap_runs() -> &'static Runs {
    static R: OnceLock<Runs> = OnceLock::new();
    R.get_or_init(|| {
        build_with("asap_beam_assembly", OPTS_HEAVY, |p| {
            fixture_solids("asap_beam_assembly", ASAP_TO_MM, p)
        })
    })
}

fn lack_runs() -> &'static Runs {
    static R: OnceLock<Runs> = OnceLock::new();
    R.get_or_init(|| {
        build("ikea_table_lack", |p| {
            fixture_solids("ikea_table_lack", LACK_TO_MM, p)
        })
    })
}

fn lack_exported_runs() -> &'static Runs {
    static R: OnceLock<Runs> = OnceLock::new();
    R.get_or_init(|| {
        build("ikea_table_lack exported rotated", |p| {
            exported_solids("ikea_table_lack", LACK_TO_MM, p)
        })
    })
}

fn stefan_runs() -> &'static Runs {
    static R: OnceLock<Runs> = OnceLock::new();
    R.get_or_init(|| {
        build("ikea_chair_stefan", |p| {
            fixture_solids("ikea_chair_stefan", STEFAN_TO_MM, p)
        })
    })
}

fn stefan_exported_runs() -> &'static Runs {
    static R: OnceLock<Runs> = OnceLock::new();
    R.get_or_init(|| {
        build("ikea_chair_stefan exported rotated", |p| {
            exported_solids("ikea_chair_stefan", STEFAN_TO_MM, p)
        })
    })
}

fn as1_runs() -> &'static Runs {
    static R: OnceLock<Runs> = OnceLock::new();
    R.get_or_init(|| build_with("as1_stl", OPTS_HEAVY, as1_stl_solids))
}

fn example_runs() -> &'static [Runs] {
    static R: OnceLock<Vec<Runs>> = OnceLock::new();
    R.get_or_init(|| {
        let runs: Vec<Runs> = example_paths()
            .iter()
            .filter(|path| example_solids(path, &Placement::default()).is_some())
            .map(|path| {
                let name = path
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default();
                build(&format!("examples/{name}"), |p| {
                    example_solids(path, p).expect("a product")
                })
            })
            .collect();
        assert!(
            runs.len() >= 3,
            "the example products with meshes: {}",
            runs.len()
        );
        runs
    })
}

// ---------------------------------------------------------------------------------------
// Counting mismatches.

#[derive(Default)]
struct Tally {
    counts: BTreeMap<String, usize>,
    examples: Vec<String>,
    checked: usize,
}

const MAX_COUNT_LINES: usize = 10;
const MAX_EXAMPLES: usize = 8;

impl Tally {
    fn ok(&mut self) {
        self.checked += 1;
    }

    fn fail(&mut self, kind: String, detail: impl FnOnce() -> String) {
        self.checked += 1;
        let n = self.counts.entry(kind.clone()).or_default();
        *n += 1;
        // The first example of each kind, up to the limit.
        if *n == 1 && self.examples.len() < MAX_EXAMPLES {
            self.examples.push(format!("{kind}: {}", detail()));
        }
    }

    fn check(
        &mut self,
        good: bool,
        kind: impl FnOnce() -> String,
        detail: impl FnOnce() -> String,
    ) {
        if good {
            self.ok();
        } else {
            self.fail(kind(), detail);
        }
    }

    fn assert_clean(&self, what: &str) {
        assert!(self.checked > 0, "{what}: nothing was checked");
        if self.counts.is_empty() {
            return;
        }
        let total: usize = self.counts.values().sum();
        let mut lines = vec![format!(
            "{what}: {total} mismatches in {} checks",
            self.checked
        )];
        let mut kinds: Vec<(&String, &usize)> = self.counts.iter().collect();
        kinds.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
        for (k, n) in kinds.iter().take(MAX_COUNT_LINES) {
            lines.push(format!("  {n:5} x {k}"));
        }
        if kinds.len() > MAX_COUNT_LINES {
            lines.push(format!(
                "  ... and {} more kinds",
                kinds.len() - MAX_COUNT_LINES
            ));
        }
        lines.push("first of each kind:".into());
        lines.extend(self.examples.iter().map(|e| format!("  {e}")));
        panic!("{}", lines.join("\n"));
    }
}

/// The direction of `a` nearest to `v`, and its distance.
fn nearest(a: &Analysis, v: &V3) -> (usize, f64) {
    (0..a.directions.len())
        .map(|k| (k, (a.directions.get(k) - v).norm()))
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .expect("a direction set is never empty")
}

fn find(a: &Analysis, v: &V3, eps: f64) -> Option<usize> {
    let (k, dist) = nearest(a, v);
    (dist < eps).then_some(k)
}

/// `Axis` -> "axis", `Contact` -> "contact"; any origin the direction set grows keeps working.
fn origin_name(o: Origin) -> String {
    format!("{o:?}").to_lowercase()
}

fn free_word(b: bool) -> &'static str {
    if b { "free" } else { "blocked" }
}

// ---------------------------------------------------------------------------------------
// a. Rotation covariance.

fn check_covariance(runs: &Runs, t: &mut Tally) {
    let base = &runs.base.analysis;
    let n = base.len();
    for run in &runs.rotated {
        let rot = &run.analysis;
        let tag = format!("{} {}", runs.name, run.label);
        assert_eq!(rot.names, base.names, "{tag}: part order");
        t.check(
            rot.contacts == base.contacts,
            || format!("{}: liaison graph changed", runs.name),
            || {
                format!(
                    "{tag}: as is {:?}, rotated {:?}",
                    base.contacts, rot.contacts
                )
            },
        );
        let pairs = |a: &Analysis| -> Vec<(usize, usize)> {
            let mut v: Vec<_> = a.interferences.iter().map(|x| (x.a, x.b)).collect();
            v.sort();
            v
        };
        t.check(
            pairs(rot) == pairs(base),
            || format!("{}: interference pairs changed", runs.name),
            || format!("{tag}: as is {:?}, rotated {:?}", pairs(base), pairs(rot)),
        );
        // Every direction of the original but the sampled ones (the axes of its frame, and
        // everything derived from the geometry) comes back rotated, with the same verdicts.
        for k in 0..base.directions.len() {
            let origin = base.directions.origins[k];
            if origin == Origin::Sampled {
                continue;
            }
            let d = base.directions.get(k);
            let rd = run.rot * d;
            let (k2, dist) = nearest(rot, &rd);
            // The axes of the input frame are in every set but mean nothing to the
            // geometry (a round motor has no x axis): rotated, they are looked for but not
            // required. Geometry-derived directions must come back (and the reverse check
            // below holds every derived direction of the rotated run to the original).
            if origin == Origin::Axis && dist >= NEAR_DIRECTION {
                t.ok();
                continue;
            }
            if dist >= SAME_DIRECTION {
                // Off by less than the set's own merging distance: the same direction found
                // a little differently (verdicts still compared below); beyond it: missing.
                let how = if dist < NEAR_DIRECTION {
                    "moved"
                } else {
                    "missing"
                };
                t.fail(
                    format!(
                        "{}: direction set is not rotation-covariant ({} of the original {how})",
                        runs.name,
                        origin_name(origin)
                    ),
                    || {
                        format!(
                            "{tag}: d = {} rotated {} not found; nearest {} ({}) at {dist:.2e}",
                            fmt(&d),
                            fmt(&rd),
                            fmt(&rot.directions.get(k2)),
                            origin_name(rot.directions.origins[k2])
                        )
                    },
                );
                if dist >= NEAR_DIRECTION {
                    continue;
                }
            } else {
                t.ok();
            }
            for i in 0..n {
                for j in (0..n).filter(|&j| j != i) {
                    let (was, now) = (base.pair(i, j).get(k), rot.pair(i, j).get(k2));
                    t.check(
                        was == now,
                        || {
                            format!(
                                "{}: psi verdict changed under rotation ({})",
                                runs.name,
                                origin_name(origin)
                            )
                        },
                        || {
                            format!(
                                "{tag}: {} vs {} along {} -> {}: as is {}, rotated {}",
                                base.names[i],
                                base.names[j],
                                fmt(&d),
                                fmt(&rd),
                                free_word(was),
                                free_word(now)
                            )
                        },
                    );
                }
            }
        }
        // And the other way: a direction the rotated analysis derived from the geometry is a
        // rotated direction of the original (the world axes of the rotated frame are not).
        for k2 in 0..rot.directions.len() {
            let origin = rot.directions.origins[k2];
            if matches!(origin, Origin::Axis | Origin::Sampled) {
                continue;
            }
            let back = run.rot.inverse() * rot.directions.get(k2);
            let dist = nearest(base, &back).1;
            t.check(
                dist < SAME_DIRECTION,
                || {
                    let how = if dist < NEAR_DIRECTION { "moved" } else { "extra" };
                    format!(
                        "{}: direction set is not rotation-covariant ({} {how} after rotation)",
                        runs.name,
                        origin_name(origin)
                    )
                },
                || {
                    format!(
                        "{tag}: rotated {} = R * {} has no counterpart as is (nearest at {dist:.2e})",
                        fmt(&rot.directions.get(k2)),
                        fmt(&back)
                    )
                },
            );
        }
    }
}

#[test]
fn burr_puzzle_psi_is_rotation_covariant() {
    let mut t = Tally::default();
    check_covariance(burr_runs(), &mut t);
    t.assert_clean("burr6_puzzle0 under 3 seeded placements");
}

#[test]
fn asap_beams_psi_is_rotation_covariant() {
    let mut t = Tally::default();
    check_covariance(asap_runs(), &mut t);
    t.assert_clean("asap_beam_assembly under 3 seeded placements");
}

/// The LACK meshes are open, store every face twice (once per winding) and meet at
/// T-junctions: the test that erosion does not depend on the file's winding
/// (`Mesh::oriented`) and keeps touching faces a tolerance apart whatever the placement.
#[test]
fn lack_table_psi_is_rotation_covariant() {
    let mut t = Tally::default();
    check_covariance(lack_runs(), &mut t);
    t.assert_clean("ikea_table_lack under 3 seeded placements");
}

/// The same table exported already rotated: its slivers (T-junction triangles of no
/// height) then have a height of the rounding instead of 0, and must still be dropped as
/// slivers. Kept as near-triangles they reshaped the patches, erosion grew the tabletop
/// instead of shrinking it, and the top came out blocked by all five other parts.
#[test]
fn lack_table_psi_is_rotation_covariant_when_exported_rotated() {
    let mut t = Tally::default();
    check_covariance(lack_exported_runs(), &mut t);
    t.assert_clean("ikea_table_lack exported under 3 seeded placements");
}

/// The STEFAN chair: open, low-poly parts of several objects each, plain and exported
/// turned.
#[test]
fn stefan_chair_psi_is_rotation_covariant() {
    let mut t = Tally::default();
    check_covariance(stefan_runs(), &mut t);
    check_covariance(stefan_exported_runs(), &mut t);
    t.assert_clean("ikea_chair_stefan under 3 seeded placements, loaded and exported");
}

#[test]
fn stefan_chair_psi_is_self_consistent() {
    let mut t = Tally::default();
    check_antisymmetry(stefan_runs(), &mut t);
    t.assert_clean("ikea_chair_stefan, psi_ij(d) vs psi_ji(-d)");
}

#[test]
fn as1_stl_psi_is_rotation_covariant() {
    let mut t = Tally::default();
    check_covariance(as1_runs(), &mut t);
    t.assert_clean("as1 (STL exports) under 3 seeded placements");
}

#[test]
fn example_products_psi_is_rotation_covariant() {
    let mut t = Tally::default();
    for runs in example_runs() {
        check_covariance(runs, &mut t);
    }
    t.assert_clean("examples/*.dsm under 3 seeded placements");
}

// ---------------------------------------------------------------------------------------
// b. Self-consistency: psi_ij(d) == psi_ji(-d).

fn check_antisymmetry(runs: &Runs, t: &mut Tally) {
    for run in runs.all() {
        let a = &run.analysis;
        let n = a.len();
        for k in 0..a.directions.len() {
            let d = a.directions.get(k);
            let Some(neg) = find(a, &-d, 1e-9) else {
                continue;
            };
            let origin = a.directions.origins[k];
            for i in 0..n {
                for j in i + 1..n {
                    let (ij, ji) = (a.pair(i, j).get(k), a.pair(j, i).get(neg));
                    t.check(
                        ij == ji,
                        || {
                            format!(
                                "{} {}: psi_ij(d) != psi_ji(-d) ({})",
                                runs.name,
                                if run.rot == Rotation3::identity() {
                                    "as is"
                                } else {
                                    "rotated"
                                },
                                origin_name(origin)
                            )
                        },
                        || {
                            format!(
                                "{}: {} {} along {} but {} {} along -d",
                                run.label,
                                a.names[i],
                                free_word(ij),
                                fmt(&d),
                                a.names[j],
                                free_word(ji)
                            )
                        },
                    );
                }
            }
        }
    }
}

#[test]
fn burr_puzzle_psi_is_self_consistent() {
    let mut t = Tally::default();
    check_antisymmetry(burr_runs(), &mut t);
    t.assert_clean("burr6_puzzle0, psi_ij(d) vs psi_ji(-d)");
}

#[test]
fn asap_beams_psi_is_self_consistent() {
    let mut t = Tally::default();
    check_antisymmetry(asap_runs(), &mut t);
    t.assert_clean("asap_beam_assembly, psi_ij(d) vs psi_ji(-d)");
}

#[test]
fn lack_table_psi_is_self_consistent() {
    let mut t = Tally::default();
    check_antisymmetry(lack_runs(), &mut t);
    t.assert_clean("ikea_table_lack, psi_ij(d) vs psi_ji(-d)");
}

#[test]
fn as1_stl_psi_is_self_consistent() {
    let mut t = Tally::default();
    check_antisymmetry(as1_runs(), &mut t);
    t.assert_clean("as1 (STL exports), psi_ij(d) vs psi_ji(-d)");
}

#[test]
fn example_products_psi_is_self_consistent() {
    let mut t = Tally::default();
    for runs in example_runs() {
        check_antisymmetry(runs, &mut t);
    }
    t.assert_clean("examples/*.dsm, psi_ij(d) vs psi_ji(-d)");
}

// ---------------------------------------------------------------------------------------
// c. The burr puzzle's published disassembly.
//
// The test's own ground truth is the voxels: each piece's OBJ is read here (not through
// dsm-geometry) and filled by ray parity at the voxel centres. A move is then checked twice:
// in voxels (each of its `steps` is collision-free; does the group leave to infinity?) and in
// psi (a group that leaves to infinity must be free along the move's direction against every
// piece that stays). psi is about translating to infinity, so a partial slide (a move after
// which the group is still caught) is checked in voxels only and the group is moved for the
// later states. In this puzzle's data every move turns out to be a separation (SOURCE.md),
// but the replay does not rely on it.

type Voxel = [i32; 3];

/// The voxels of a unit-cube surface OBJ whose vertices sit at half-integers, and the volume
/// its surface encloses (to check the filling against).
fn voxels(obj: &Path) -> (Vec<Voxel>, f64) {
    let text = std::fs::read_to_string(obj).expect("readable OBJ");
    let mut vs: Vec<[f64; 3]> = vec![];
    let mut faces: Vec<Vec<usize>> = vec![];
    for line in text.lines() {
        let mut w = line.split_whitespace();
        match w.next() {
            Some("v") => {
                let c: Vec<f64> = w.take(3).map(|x| x.parse().expect("coordinate")).collect();
                vs.push([c[0], c[1], c[2]]);
            }
            Some("f") => faces.push(
                w.map(|x| {
                    x.split('/')
                        .next()
                        .and_then(|i| i.parse::<usize>().ok())
                        .expect("index")
                        - 1
                })
                .collect(),
            ),
            _ => {}
        }
    }
    // Vertices sit at half-integers, so voxel centres are the integers between them.
    let lo =
        |k: usize| (vs.iter().map(|v| v[k]).fold(f64::INFINITY, f64::min) + 0.5).round() as i32;
    let hi =
        |k: usize| (vs.iter().map(|v| v[k]).fold(f64::NEG_INFINITY, f64::max) - 0.5).round() as i32;
    // Faces perpendicular to x, fanned into triangles (y, z, x).
    let mut tris: Vec<[[f64; 2]; 3]> = vec![];
    let mut xs: Vec<f64> = vec![];
    for f in &faces {
        if f.iter().any(|&i| vs[i][0] != vs[f[0]][0]) {
            continue;
        }
        for k in 1..f.len() - 1 {
            tris.push([f[0], f[k], f[k + 1]].map(|i| [vs[i][1], vs[i][2]]));
            xs.push(vs[f[0]][0]);
        }
    }
    let side = |a: [f64; 2], b: [f64; 2], p: [f64; 2]| {
        (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
    };
    let mut out = vec![];
    for y in lo(1)..=hi(1) {
        for z in lo(2)..=hi(2) {
            // A ray along +x from just beside the centre, off every edge and diagonal.
            let p = [y as f64 + 0.013, z as f64 + 0.007];
            let hits: Vec<f64> = tris
                .iter()
                .zip(&xs)
                .filter(|([a, b, c], _)| {
                    let s = [side(*a, *b, p), side(*b, *c, p), side(*c, *a, p)];
                    s.iter().all(|v| *v > 0.0) || s.iter().all(|v| *v < 0.0)
                })
                .map(|(_, x)| *x)
                .collect();
            for x in lo(0)..=hi(0) {
                if hits.iter().filter(|h| **h > x as f64).count() % 2 == 1 {
                    out.push([x, y, z]);
                }
            }
        }
    }
    // Divergence theorem over the fanned faces (outward or inward: the sign does not matter).
    let volume: f64 = faces
        .iter()
        .flat_map(|f| (1..f.len() - 1).map(move |k| [f[0], f[k], f[k + 1]]))
        .map(|[a, b, c]| {
            let (a, b, c) = (V3::from(vs[a]), V3::from(vs[b]), V3::from(vs[c]));
            a.dot(&b.cross(&c)) / 6.0
        })
        .sum();
    (out, volume.abs())
}

struct Burr {
    /// Voxels of piece i, in assembled pose.
    pieces: Vec<Vec<Voxel>>,
    moves: Vec<Move>,
}

struct Move {
    pieces: Vec<usize>,
    dir: Voxel,
    steps: i32,
}

fn burr() -> Burr {
    let dir = fixture("burr6_puzzle0");
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("ground_truth.json")).expect("truth"))
            .expect("json");
    let moves = truth["disassembly"]
        .as_array()
        .expect("disassembly")
        .iter()
        .map(|m| Move {
            pieces: m["pieces"]
                .as_array()
                .expect("pieces")
                .iter()
                .map(|p| p.as_u64().expect("piece") as usize)
                .collect(),
            dir: {
                let d: Vec<i32> = m["direction"]
                    .as_array()
                    .expect("direction")
                    .iter()
                    .map(|v| v.as_i64().expect("integer axis") as i32)
                    .collect();
                [d[0], d[1], d[2]]
            },
            steps: m["steps"].as_i64().expect("steps") as i32,
        })
        .collect();
    let pieces: Vec<Vec<Voxel>> = (0..6)
        .map(|i| {
            let (v, volume) = voxels(&dir.join(format!("piece{i}.obj")));
            assert!(
                (v.len() as f64 - volume).abs() < 1e-9,
                "piece{i}: {} voxels filled, the surface encloses {volume}",
                v.len()
            );
            v
        })
        .collect();
    let total: usize = pieces.iter().map(Vec::len).sum();
    let mut all: Vec<Voxel> = pieces.iter().flatten().copied().collect();
    all.sort();
    all.dedup();
    assert_eq!(all.len(), total, "pieces overlap in voxels");
    Burr { pieces, moves }
}

/// The replay's state: voxel offset of every piece, and which are still there.
#[derive(Clone)]
struct State {
    offset: Vec<Voxel>,
    present: Vec<bool>,
}

impl Burr {
    fn occupied(&self, s: &State, group: &[usize], shift: Voxel) -> Vec<Voxel> {
        let mut v: Vec<Voxel> = group
            .iter()
            .flat_map(|&i| {
                self.pieces[i]
                    .iter()
                    .map(move |p| [0, 1, 2].map(|k| p[k] + s.offset[i][k] + shift[k]))
            })
            .collect();
        v.sort();
        v
    }

    /// Whether `group` moved by t * dir collides with the present pieces outside it, for
    /// some t in `ts`.
    fn collides(
        &self,
        s: &State,
        group: &[usize],
        dir: Voxel,
        ts: std::ops::RangeInclusive<i32>,
    ) -> bool {
        let others: Vec<usize> = (0..6)
            .filter(|i| s.present[*i] && !group.contains(i))
            .collect();
        let fixed = self.occupied(s, &others, [0; 3]);
        ts.into_iter().any(|t| {
            self.occupied(s, group, dir.map(|c| c * t))
                .iter()
                .any(|v| fixed.binary_search(v).is_ok())
        })
    }

    /// Free to infinity: no collision for any t >= 1 (12 voxels clear any piece of the core).
    fn leaves(&self, s: &State, group: &[usize], dir: Voxel) -> bool {
        !self.collides(s, group, dir, 1..=12)
    }
}

const AXES: [Voxel; 6] = [
    [1, 0, 0],
    [-1, 0, 0],
    [0, 1, 0],
    [0, -1, 0],
    [0, 0, 1],
    [0, 0, -1],
];

fn v3(d: Voxel) -> V3 {
    V3::new(d[0] as f64, d[1] as f64, d[2] as f64)
}

/// The analysis of `run`'s placement with pieces moved by `offset` (the run itself when
/// nothing has moved: psi is pairwise, so removed pieces are masked, not re-analysed).
fn burr_state_analysis<'a>(
    run: &'a Run,
    seed: Option<u64>,
    s: &State,
    fresh: &'a mut Option<Analysis>,
) -> &'a Analysis {
    if s.offset.iter().all(|o| *o == [0; 3]) {
        return &run.analysis;
    }
    let placement = seed.map(seeded).unwrap_or_default();
    let offsets: BTreeMap<String, V3> = (0..6)
        .map(|i| (format!("piece{i}"), v3(s.offset[i]) * BURR_MM_PER_VOXEL))
        .collect();
    // All six stay in the analysis (removed ones are masked by `present`), so indices hold.
    let all = fixture_solids_moved("burr6_puzzle0", BURR_MM_PER_VOXEL, &placement, &offsets);
    fresh.insert(analyze(&all, OPTS, &|| {}).expect("analysis"))
}

fn replay(b: &Burr, run: &Run, seed: Option<u64>, t: &mut Tally) {
    let a0 = &run.analysis;
    let names: Vec<String> = (0..6).map(|i| format!("piece{i}")).collect();
    assert_eq!(a0.names, names, "burr part order");
    let mut s = State {
        offset: vec![[0; 3]; 6],
        present: vec![true; 6],
    };
    let tag = if seed.is_some() { "rotated" } else { "as is" };
    for (m_index, m) in b.moves.iter().enumerate() {
        let mut fresh = None;
        let a = burr_state_analysis(run, seed, &s, &mut fresh);
        let dir_of = |d: Voxel| find(a, &(run.rot * v3(d)), SAME_DIRECTION);
        // Single pieces at this state: psi's verdict along each axis is the voxels'.
        for i in (0..6).filter(|i| s.present[*i]) {
            let free = a.removable(i, &s.present);
            for e in AXES {
                let truth = b.leaves(&s, &[i], e);
                match dir_of(e) {
                    None => t.fail(
                        format!("burr {tag}: axis missing from the direction set"),
                        || format!("{}: R * {:?} not a direction", run.label, e),
                    ),
                    Some(k) => t.check(
                        free.get(k) == truth,
                        || format!("burr {tag}: single-piece freedom differs from the voxels"),
                        || {
                            format!(
                                "{} before move {m_index}: piece{i} along {e:?}: voxels {}, psi {}",
                                run.label,
                                free_word(truth),
                                free_word(free.get(k))
                            )
                        },
                    ),
                }
            }
        }
        // The move itself.
        t.check(
            !b.collides(&s, &m.pieces, m.dir, 1..=m.steps),
            || "burr: a recorded move collides in voxels (fixture or reader broken)".into(),
            || {
                format!(
                    "move {m_index}: {:?} along {:?} x {}",
                    m.pieces, m.dir, m.steps
                )
            },
        );
        let leaves = b.leaves(&s, &m.pieces, m.dir);
        if leaves {
            let k = dir_of(m.dir);
            for &i in &m.pieces {
                for j in (0..6).filter(|j| s.present[*j] && !m.pieces.contains(j)) {
                    match k {
                        None => t.fail(
                            format!("burr {tag}: move direction missing from the direction set"),
                            || format!("{}: move {m_index} along {:?}", run.label, m.dir),
                        ),
                        Some(k) => t.check(
                            a.pair(i, j).get(k),
                            || format!("burr {tag}: a published move is blocked by psi"),
                            || {
                                format!(
                                    "{}: move {m_index} ({:?} along {:?}): piece{i} blocked by piece{j}",
                                    run.label, m.pieces, m.dir
                                )
                            },
                        ),
                    }
                }
            }
            for &i in &m.pieces {
                s.present[i] = false;
            }
        } else {
            // A partial slide: the voxels vouch for it; move the group on.
            for &i in &m.pieces {
                s.offset[i] = [0, 1, 2].map(|c| s.offset[i][c] + m.dir[c] * m.steps);
            }
        }
    }
}

#[test]
fn burr_puzzle_replays_its_published_disassembly() {
    let b = burr();
    let runs = burr_runs();
    let mut t = Tally::default();
    replay(&b, &runs.base, None, &mut t);
    for (run, seed) in runs.rotated.iter().zip(SEEDS) {
        replay(&b, run, Some(seed), &mut t);
    }
    t.assert_clean("burr6_puzzle0 disassembly replay, as is and under 3 placements");
}

/// An interlocked burr: at the start only the key piece (the first move's) can move; every
/// other piece is blocked along every direction of the set against the union of the rest.
#[test]
fn burr_puzzle_pieces_that_must_stay_do_not_leave() {
    let b = burr();
    let first = &b.moves[0];
    let start = State {
        offset: vec![[0; 3]; 6],
        present: vec![true; 6],
    };
    // What the voxels say, so the claim below is the data's, not an assumption.
    for i in (0..6).filter(|i| !first.pieces.contains(i)) {
        for e in AXES {
            assert!(
                b.collides(&start, &[i], e, 1..=1),
                "voxels: piece{i} can step along {e:?} at the start"
            );
        }
    }
    let runs = burr_runs();
    let mut t = Tally::default();
    for run in runs.all() {
        let a = &run.analysis;
        let all = vec![true; 6];
        for i in (0..6).filter(|i| !first.pieces.contains(i)) {
            let free = a.removable(i, &all);
            for k in 0..a.directions.len() {
                t.check(
                    !free.get(k),
                    || {
                        format!(
                            "burr: a locked piece leaves at the start ({})",
                            origin_name(a.directions.origins[k])
                        )
                    },
                    || {
                        format!(
                            "{}: piece{i} free along {}",
                            run.label,
                            fmt(&a.directions.get(k))
                        )
                    },
                );
            }
        }
    }
    t.assert_clean("burr6_puzzle0 at the start, pieces other than the key");
}
