//! Erosion keeps the moving part at least `d` inside its surface at every vertex (issue
//! "Geometric truth under any placement", item 3): on voxel shapes - steps where faces with
//! opposite normals meet at one vertex, cubes of one part meeting along an edge or at a
//! corner - whatever the winding the file stored, with faces stored twice, under rotation,
//! and on the IKEA LACK fixture (open, double-sided, T-junctions).
//!
//! The truth is independent of the code under test: for voxel shapes, the distance from a
//! point to the outside is the distance to the nearest empty cell (a box); for the LACK
//! meshes, point-triangle distances in f64 and ray parity written here.

use dsm_frontend::model::{MeshFormat, Placement};
use dsm_frontend::source::FsProvider;
use dsm_geometry::assemble::{MeshCache, MeshSpec};
use dsm_geometry::mesh::{Mesh, V3, rotation};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

type Cell = [i32; 3];

/// Voxel edge, mm, and the erosion distance (half the default tolerance).
const SIDE: f64 = 10.0;
const D: f64 = 0.05;

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The boundary of a set of cells, one vertex per grid point, wound outwards: two cells
/// meeting at an edge or a corner share those vertices, as voxel exports do.
fn voxel_mesh(cells: &BTreeSet<Cell>) -> Mesh {
    let mut index: BTreeMap<Cell, u32> = BTreeMap::new();
    let mut vertices = vec![];
    let mut triangles = vec![];
    let mut vertex = |p: Cell| {
        *index.entry(p).or_insert_with(|| {
            vertices.push(V3::new(p[0] as f64, p[1] as f64, p[2] as f64) * SIDE);
            vertices.len() as u32 - 1
        })
    };
    for c in cells {
        for axis in 0..3 {
            for sign in [-1, 1] {
                let mut n = *c;
                n[axis] += sign;
                if cells.contains(&n) {
                    continue;
                }
                // The face's corners, counter-clockwise seen from outside.
                let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                let mut base = *c;
                if sign > 0 {
                    base[axis] += 1;
                }
                let corner = |du: i32, dv: i32| {
                    let mut p = base;
                    p[u] += du;
                    p[v] += dv;
                    p
                };
                let mut quad = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
                if sign < 0 {
                    quad.reverse();
                }
                let q = quad.map(&mut vertex);
                triangles.push([q[0], q[1], q[2]]);
                triangles.push([q[0], q[2], q[3]]);
            }
        }
    }
    Mesh {
        vertices,
        triangles,
    }
}

/// Distance from `p` (mm) to the outside of the cells: to the nearest empty cell's box.
fn depth_in_cells(cells: &BTreeSet<Cell>, p: &V3) -> f64 {
    let g = p / SIDE;
    let inside = cells
        .iter()
        .any(|c| (0..3).all(|k| g[k] >= c[k] as f64 - 1e-9 && g[k] <= c[k] as f64 + 1.0 + 1e-9));
    if !inside {
        return -1.0;
    }
    let mut best = f64::INFINITY;
    let (lo, hi) = (-2, 6);
    for x in lo..hi {
        for y in lo..hi {
            for z in lo..hi {
                if cells.contains(&[x, y, z]) {
                    continue;
                }
                let c = [x, y, z];
                let gap: f64 = (0..3)
                    .map(|k| {
                        let (a, b) = (c[k] as f64 * SIDE, (c[k] + 1) as f64 * SIDE);
                        (a - p[k]).max(p[k] - b).max(0.0).powi(2)
                    })
                    .sum();
                best = best.min(gap.sqrt());
            }
        }
    }
    best
}

/// Every eroded vertex at least `D` inside the cells (round-off aside); the worst one.
fn check_voxels(
    what: &str,
    cells: &BTreeSet<Cell>,
    eroded: &Mesh,
    back: &nalgebra::Rotation3<f64>,
    shift: &V3,
) {
    for (k, v) in eroded.vertices.iter().enumerate() {
        let p = back * (v - shift);
        let depth = depth_in_cells(cells, &p);
        assert!(
            depth >= D - 1e-7,
            "{what}: eroded vertex {k} at {p:?} is {depth:.6} mm inside (want >= {D}); cells {cells:?}"
        );
    }
}

/// A staircase: four cells joined face to face whose middle vertex has faces facing +y
/// and -y; the old mitre gave it no offset along y.
fn staircase() -> BTreeSet<Cell> {
    BTreeSet::from([[0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 1]])
}

#[test]
fn a_step_where_opposite_normals_meet_is_eroded_on_both_sides() {
    let cells = staircase();
    let m = voxel_mesh(&cells);
    assert!(m.topology().is_closed(), "{:?}", m.topology());
    let e = m.oriented().eroded(D);
    check_voxels(
        "staircase",
        &cells,
        &e,
        &nalgebra::Rotation3::identity(),
        &V3::zeros(),
    );
    // Still a closed surface: the copies of the split vertex are joined by new faces.
    assert!(e.topology().is_closed(), "{:?}", e.topology());
    // The faces at the step moved by D exactly: the volume lost is the surface times D to
    // first order (the part's area is 18 faces of 100 mm^2).
    let lost = m.volume() - e.volume();
    assert!((lost - 18.0 * 100.0 * D).abs() < 1.0, "{lost}");
}

#[test]
fn cubes_meeting_at_an_edge_or_a_corner_erode_apart() {
    for cells in [
        BTreeSet::from([[0, 0, 0], [1, 1, 0]]),
        BTreeSet::from([[0, 0, 0], [1, 1, 1]]),
        BTreeSet::from([[0, 0, 0], [1, 0, 0], [1, 1, 1], [0, 1, 1]]),
    ] {
        let m = voxel_mesh(&cells);
        let e = m.oriented().eroded(D);
        check_voxels(
            "edge/corner",
            &cells,
            &e,
            &nalgebra::Rotation3::identity(),
            &V3::zeros(),
        );
    }
}

/// Random face-connected pieces of up to 12 cells in a 4 x 4 x 4 block: steps, edge and
/// corner contacts of one piece, tunnels; stored with random winding and some faces twice,
/// under a seeded rotation and a 1 m shift.
#[test]
fn random_voxel_pieces_keep_every_vertex_the_distance_inside() {
    let mut state = 0xE20D_E000u64;
    for piece in 0..120 {
        let size = 2 + (splitmix64(&mut state) % 11) as usize;
        let mut cells = BTreeSet::from([[1, 1, 1]]);
        while cells.len() < size {
            let list: Vec<Cell> = cells.iter().copied().collect();
            let c = list[(splitmix64(&mut state) % list.len() as u64) as usize];
            let axis = (splitmix64(&mut state) % 3) as usize;
            let mut n = c;
            n[axis] += if splitmix64(&mut state).is_multiple_of(2) {
                1
            } else {
                -1
            };
            if (0..3).all(|k| (0..4).contains(&n[k])) {
                cells.insert(n);
            }
        }
        let clean = voxel_mesh(&cells);
        // The file's winding scrambled, and a third of the faces stored twice.
        let mut scrambled = clean.clone();
        let extra: Vec<[u32; 3]> = scrambled
            .triangles
            .iter_mut()
            .filter_map(|t| {
                let r = splitmix64(&mut state);
                if r.is_multiple_of(2) {
                    t.swap(1, 2);
                }
                r.is_multiple_of(3).then(|| [t[0], t[2], t[1]])
            })
            .collect();
        scrambled.triangles.extend(extra);
        let p = Placement {
            translation_mm: [870.0, -640.0, 1130.0],
            rotation_deg: [
                (splitmix64(&mut state) % 360) as f64 - 180.0 + 0.37,
                (splitmix64(&mut state) % 180) as f64 - 90.0 + 0.11,
                (splitmix64(&mut state) % 360) as f64 - 180.0 + 0.73,
            ],
        };
        let back = rotation(&p).inverse();
        let shift = V3::from(p.translation_mm);
        for (what, mesh, placed) in [
            ("clean", &clean, false),
            ("scrambled", &scrambled, false),
            ("scrambled and placed", &scrambled, true),
        ] {
            let m = if placed {
                mesh.clone().placed(&p)
            } else {
                mesh.clone()
            };
            let e = m.oriented().eroded(D);
            let (b, s) = if placed {
                (back, shift)
            } else {
                (nalgebra::Rotation3::identity(), V3::zeros())
            };
            check_voxels(&format!("piece {piece} {what}"), &cells, &e, &b, &s);
            // Shrunk, never grown: the eroded volume is the clean one's, less the skin.
            let (v0, v1) = (clean.volume(), e.volume());
            assert!(v1 > 0.0 && v1 < v0, "piece {piece} {what}: {v0} -> {v1}");
        }
    }
}

// ---------------------------------------------------------------------------------------
// The LACK table: open, every face stored twice with both windings, T-junctions.

fn lack() -> Vec<(String, Mesh)> {
    let dir =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/cad/ikea_table_lack");
    let mut cache = MeshCache::new(&FsProvider);
    (0..6)
        .map(|i| {
            let name = format!("{i:02}");
            let path = dir.join(format!("{name}.obj"));
            let placement = Placement::default();
            let spec = MeshSpec {
                name: name.clone(),
                path: &path,
                format: MeshFormat::Obj,
                object: None,
                scale_to_mm: 573.7,
                placement: &placement,
                at: None,
            };
            let s = cache.solid(&spec, &mut vec![]).expect("LACK part");
            (name, s.mesh)
        })
        .collect()
}

fn point_triangle_distance(p: &V3, [a, b, c]: [V3; 3]) -> f64 {
    // Ericson, Real-Time Collision Detection, 5.1.5.
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.norm();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.norm();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return (p - (a + ab * (d1 / (d1 - d3)))).norm();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.norm();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return (p - (a + ac * (d2 / (d2 - d6)))).norm();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).norm();
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (p - (a + ab * v + ac * w)).norm()
}

/// Ray parity along a generic direction over the distinct triangles (Möller-Trumbore).
fn inside(m: &Mesh, p: &V3, dir: &V3) -> bool {
    let mut seen = BTreeSet::new();
    let mut count = 0;
    for t in &m.triangles {
        let mut key = *t;
        key.sort_unstable();
        if !seen.insert(key) {
            continue;
        }
        let [a, b, c] = t.map(|k| m.vertices[k as usize]);
        let (e1, e2) = (b - a, c - a);
        let h = dir.cross(&e2);
        let det = e1.dot(&h);
        if det.abs() < 1e-12 {
            continue;
        }
        let s = p - a;
        let u = s.dot(&h) / det;
        let q = s.cross(&e1);
        let v = dir.dot(&q) / det;
        let t = e2.dot(&q) / det;
        if u > 0.0 && v > 0.0 && u + v < 1.0 && t > 0.0 {
            count += 1;
        }
    }
    count % 2 == 1
}

#[test]
fn the_lack_table_erodes_inwards_at_every_vertex() {
    let dirs = [
        V3::new(0.571, 0.329, 0.752).normalize(),
        V3::new(-0.612, 0.707, 0.354).normalize(),
        V3::new(0.267, -0.535, 0.802).normalize(),
    ];
    for (name, mesh) in lack() {
        let o = mesh.oriented();
        let e = o.eroded(D);
        // The ends of edges one triangle uses: the rims of the mesh's holes.
        let mut uses: BTreeMap<(u32, u32), usize> = BTreeMap::new();
        for t in &o.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                *uses.entry((a.min(b), a.max(b))).or_default() += 1;
            }
        }
        let holes: Vec<V3> = uses
            .iter()
            .filter(|(_, n)| **n == 1)
            .flat_map(|((a, b), _)| [o.vertices[*a as usize], o.vertices[*b as usize]])
            .collect();
        for (k, v) in e.vertices.iter().enumerate() {
            let dist = mesh
                .triangles
                .iter()
                .map(|t| point_triangle_distance(v, t.map(|i| mesh.vertices[i as usize])))
                .fold(f64::INFINITY, f64::min);
            // Where the surface is closed around the vertex, it is inside too, by a majority
            // of rays (one may pass through a seam exactly); the shelf
            // has holes at its corners, where an open surface has no inside to speak of).
            let votes = dirs.iter().filter(|d| inside(&mesh, v, d)).count();
            let by_a_hole = holes.iter().any(|h| (h - v).norm() < 1.0);
            assert!(
                (votes >= 2 || by_a_hole) && dist >= D - 1e-6,
                "LACK {name}: eroded vertex {k} at {v:?}: {dist:.6} mm from the surface, inside by {votes} of 3 rays"
            );
        }
    }
}

/// A plate tiled from boxes around two square through holes, as `dsmc bench scale` builds
/// its plates (`synthetic::holed_slab`): once an STL file shares their corners the boxes
/// meet at edges and parts of faces, so the mesh is neither closed nor manifold, yet every
/// box is a closed shell of its own. Each must be wound outwards by its own volume (here
/// every other box is stored inside out), and erosion must keep every vertex `D` inside
/// the plate and `D` clear of both holes. Parity votes got such a plate wrong (it grew
/// under erosion), which also made psi fall back on exact tests for every direction of a
/// nut under it.
#[test]
fn a_plate_tiled_from_boxes_erodes_inwards_whatever_the_winding_of_each_box() {
    let (lo, hi) = ([-40.0, -20.0, -8.0], [40.0, 20.0, 0.0]);
    let holes = [([-13.0, -3.0], [-7.0, 3.0]), ([7.0, -3.0], [13.0, 3.0])];
    let tiled = dsm_geometry::synthetic::holed_slab(lo, hi, 2, &holes);
    let mut mixed = tiled.clone();
    for (k, t) in mixed.triangles.iter_mut().enumerate() {
        // Mesh::cuboid has 12 triangles: every other box inside out.
        if (k / 12) % 2 == 1 {
            t.swap(1, 2);
        }
    }
    let stl = dsm_geometry::synthetic::ascii_stl("plate", &mixed);
    let shared = Mesh::from_stl(stl.as_bytes()).expect("reads").weld(1e-6);
    assert!(!shared.topology().is_closed(), "{:?}", shared.topology());
    let want = 80.0 * 40.0 * 8.0 - 2.0 * 36.0 * 8.0;
    let oriented = shared.oriented();
    assert!(
        (oriented.volume() - want).abs() < 1e-6,
        "{}",
        oriented.volume()
    );
    let eroded = oriented.eroded(D);
    for v in &eroded.vertices {
        let inside = (0..3)
            .map(|k| (v[k] - lo[k]).min(hi[k] - v[k]))
            .fold(f64::INFINITY, f64::min);
        assert!(inside >= D - 1e-6, "{v:?} is {inside} inside the plate");
        for (a, b) in &holes {
            let clear = (0..2)
                .map(|k| (a[k] - v[k]).max(v[k] - b[k]).max(0.0).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(clear >= D - 1e-6, "{v:?} is {clear} from a hole");
        }
    }
    assert!(eroded.volume() < want, "{}", eroded.volume());
}

/// A part repeated in an assembly is eroded once: a copy under a rigid motion is
/// recognised (a mirror image is not), and the erosion moved onto it is the copy's own
/// erosion up to round-off.
#[test]
fn a_moved_copy_gets_the_erosion_of_its_original() {
    let original = voxel_mesh(&staircase()).oriented();
    let motion = |m: &Mesh, p: &Placement| -> Mesh {
        let r = rotation(p);
        let t = V3::from(p.translation_mm);
        Mesh {
            vertices: m.vertices.iter().map(|v| r * v + t).collect(),
            triangles: m.triangles.clone(),
        }
    };
    let placement = Placement {
        translation_mm: [120.0, -35.0, 7.5],
        rotation_deg: [23.0, -71.0, 140.0],
    };
    let copy = motion(&original, &placement);
    let mut mirror = original.clone();
    mirror.vertices.iter_mut().for_each(|v| v.x = -v.x);
    assert!(original.motion_onto(&copy, 1e-9).is_some());
    assert!(original.motion_onto(&mirror, 1e-9).is_none());
    let eroded = dsm_geometry::erode::eroded_all(&[original.clone(), copy.clone()], D);
    assert_eq!(eroded[0], original.eroded(D));
    let own = copy.eroded(D);
    assert_eq!(eroded[1].triangles, own.triangles);
    let worst = eroded[1]
        .vertices
        .iter()
        .zip(&own.vertices)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "moved erosion {worst} mm from the copy's own");
}

// ---------------------------------------------------------------------------------------
// The bound the thin-part check uses to skip erosion.

/// Every closed mesh among the fixtures and examples, as a spec would load it.
fn closed_fixture_meshes() -> Vec<(String, Mesh)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut cache = MeshCache::new(&FsProvider);
    let mut out = vec![];
    for dir in [
        "examples/meshes/angle_grinder",
        "examples/meshes/motor_one_lid",
        "examples/meshes/motor_two_lids",
        "examples/meshes/lid_family",
        "tests/fixtures/step/as1/stl",
        "tests/fixtures/cad/burr6_puzzle0",
        "tests/fixtures/cad/asap_beam_assembly",
    ] {
        let mut files: Vec<_> = std::fs::read_dir(root.join(dir))
            .expect("fixture folder")
            .map(|e| e.expect("entry").path())
            .collect();
        files.sort();
        for path in files {
            let format = match path.extension().and_then(|e| e.to_str()) {
                Some("stl") => MeshFormat::Stl,
                Some("obj") => MeshFormat::Obj,
                _ => continue,
            };
            let placement = Placement::default();
            let spec = MeshSpec {
                name: path.display().to_string(),
                path: &path,
                format,
                object: None,
                scale_to_mm: 1.0,
                placement: &placement,
                at: None,
            };
            let s = cache.solid(&spec, &mut vec![]).expect("fixture mesh");
            // ASAP's beam 6 (24,606 triangles) takes seconds to erode: left out for time.
            if s.mesh.topology().is_closed() && s.mesh.triangles.len() < 10_000 {
                out.push((spec.name, s.mesh));
            }
        }
    }
    assert!(out.len() > 40, "{} closed meshes", out.len());
    out
}

/// The erosion never removes more than twice `removal_bound` (the factor the thin-part
/// check keeps in hand for the vertex terms), on every closed fixture mesh at 0.05 and
/// 0.3 mm, and on random voxel pieces. (Measured: at most 1.004 times the bound, on AS1's
/// bolts.)
#[test]
fn erosion_removes_at_most_twice_the_bound() {
    use dsm_geometry::erode::removal_bound;
    let mut meshes = closed_fixture_meshes();
    let mut state = 0xB0_0D5u64;
    for piece in 0..40 {
        let mut cells = BTreeSet::from([[1, 1, 1]]);
        while cells.len() < 2 + piece % 9 {
            let list: Vec<Cell> = cells.iter().copied().collect();
            let mut n = list[(splitmix64(&mut state) % list.len() as u64) as usize];
            n[(splitmix64(&mut state) % 3) as usize] += 1;
            cells.insert(n);
        }
        meshes.push((format!("voxel piece {piece}"), voxel_mesh(&cells)));
    }
    let mut worst = 0.0f64;
    for (name, mesh) in &meshes {
        let m = mesh.oriented();
        for d in [0.05, 0.3] {
            let removed = m.volume() - m.eroded(d).volume();
            let bound = removal_bound(&m, d);
            assert!(
                removed <= 2.0 * bound,
                "{name} at {d} mm: erosion removes {removed} mm^3, the bound is {bound}"
            );
            worst = worst.max(removed / bound);
        }
    }
    assert!(worst > 0.5, "the bound is not vacuous: worst ratio {worst}");
}
