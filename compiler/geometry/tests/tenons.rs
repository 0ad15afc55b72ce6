//! Tenons in mortises (issue "Geometry, round three", item 1): a "free" verdict must mean
//! the part travels the whole way out, so the free set of a tight fit is exactly the cone
//! its clearance allows and never wider.
//!
//! The geometry is built here, as stacks of polygon layers (rectangles for square tenons,
//! 96-gons for round ones), so every wall, taper, fillet band and clearance is known
//! exactly. For a straight tenon of engagement depth `h` with a side gap `c` per side, the
//! tolerance semantics (both parts shrunk by tol/2: the gap grows to c + tol, the
//! engagement shrinks to h - tol) allow the beam to leave along `d` (d_z > 0) iff
//!     max(|d_x|, |d_y|) / d_z < (c + tol) / (h - tol)     (square tenon)
//!     hypot(d_x, d_y) / d_z < (c + tol) / (h - tol)        (round tenon)
//! A tapered tenon (half-angle a, in a mortise tapered alike) adds tan(a) to the bound:
//! its walls fall away from the mortise's as long as the tilt stays inside the taper.
//! Fillets on the tenon's top edges and the mortise's mouth only shorten the straight
//! walls, so they widen the cone by at most (c + tol)/(h - r - tol) - (c + tol)/(h - tol)
//! and never narrow it. Directions within a few per cent of the boundary are not judged
//! (the walls are exactly as close as the tolerance there).
//!
//! Every case is analysed as built and after a seeded rotation a metre from the origin,
//! in mm and built in cm (scaled by 10, as `units: cm` loads it).

use dsm_geometry::mesh::{Mesh, V3};
use dsm_geometry::psi::{Analysis, Options, Solid, analyze};
use nalgebra::{Rotation3, Unit};

const TOL: f64 = 0.1;
const OPTS: Options = Options {
    sampled: 1024,
    tolerance_mm: TOL,
};
/// Sides of a round tenon's polygon: its chord error at r = 3 mm is 1.6e-3 mm.
const ROUND_SIDES: usize = 96;
/// Fillet bands per quarter circle.
const FILLET_STEPS: usize = 6;

#[derive(Clone, Copy, Debug)]
enum Section {
    /// A square of this half-width.
    Square(f64),
    /// A circle of this radius.
    Round(f64),
}

impl Section {
    /// The outline grown by `grow` (negative shrinks), counter-clockwise seen from +z.
    fn outline(self, grow: f64) -> Vec<[f64; 2]> {
        match self {
            Section::Square(a) => {
                let s = a + grow;
                vec![[-s, -s], [s, -s], [s, s], [-s, s]]
            }
            Section::Round(r) => (0..ROUND_SIDES)
                .map(|k| {
                    let t = std::f64::consts::TAU * k as f64 / ROUND_SIDES as f64;
                    // Circumscribed: the polygon's sides touch the circle of radius r + grow.
                    let rr = (r + grow) / (std::f64::consts::PI / ROUND_SIDES as f64).cos();
                    [rr * t.cos(), rr * t.sin()]
                })
                .collect(),
        }
    }
}

/// A closed mesh grown face by face, each face turned to face `out`.
#[derive(Default)]
struct Builder {
    vertices: Vec<V3>,
    triangles: Vec<[u32; 3]>,
}

impl Builder {
    fn add(&mut self, corners: &[V3], out: V3) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(corners);
        let n = (corners[1] - corners[0]).cross(&(corners[2] - corners[0]));
        let flip = n.dot(&out) < 0.0;
        for k in 1..corners.len() as u32 - 1 {
            let t = [base, base + k, base + k + 1];
            self.triangles
                .push(if flip { [t[0], t[2], t[1]] } else { t });
        }
    }

    /// The band between two layers of the same section kind, facing away from the axis
    /// (`outward`) or towards it; layers at one height face `flat` (+z or -z).
    fn band(&mut self, lo: (f64, &[[f64; 2]]), hi: (f64, &[[f64; 2]]), outward: bool, flat: f64) {
        let n = lo.1.len();
        for i in 0..n {
            let j = (i + 1) % n;
            let p = |z: f64, q: [f64; 2]| V3::new(q[0], q[1], z);
            let quad = [
                p(lo.0, lo.1[i]),
                p(lo.0, lo.1[j]),
                p(hi.0, hi.1[j]),
                p(hi.0, hi.1[i]),
            ];
            let mid = (quad[0] + quad[1] + quad[2] + quad[3]) / 4.0;
            let radial = V3::new(mid.x, mid.y, 0.0) * if outward { 1.0 } else { -1.0 };
            let out = if lo.0 == hi.0 { V3::z() * flat } else { radial };
            self.add(&quad, out);
        }
    }

    fn cap(&mut self, z: f64, outline: &[[f64; 2]], up: bool) {
        let corners: Vec<V3> = outline.iter().map(|q| V3::new(q[0], q[1], z)).collect();
        self.add(&corners, V3::z() * if up { 1.0 } else { -1.0 });
    }

    fn mesh(self) -> Mesh {
        // Corners are stored per face: weld them so the surface is one closed shell.
        Mesh {
            vertices: self.vertices,
            triangles: self.triangles,
        }
        .weld(1e-9)
    }
}

#[derive(Clone, Copy, Debug)]
struct Fit {
    section: Section,
    /// Side (or radial) clearance, mm.
    clearance: f64,
    /// Engagement depth, mm: the mortise's mouth at z = 0, the tenon's top at z = depth.
    depth: f64,
    /// The mortise goes through the beam (else the tenon's top touches its floor).
    through: bool,
    /// Radius of the fillets on the tenon's top edges and the mortise's mouth, mm.
    fillet: f64,
    /// Half-angle of the taper of both tenon and mortise, radians.
    taper: f64,
}

/// Layers (z, grow) of a tenon from its root (z = 0) to its top, shrinking with the taper
/// and rounding over the top by the fillet.
fn tenon_layers(f: &Fit) -> Vec<(f64, f64)> {
    let t = f.taper.tan();
    let shrink = |z: f64| -z * t;
    let straight = f.depth - f.fillet;
    let mut layers = vec![(0.0, 0.0)];
    if f.fillet > 0.0 {
        for k in 0..=FILLET_STEPS {
            let a = std::f64::consts::FRAC_PI_2 * k as f64 / FILLET_STEPS as f64;
            let z = straight + f.fillet * a.sin();
            layers.push((z, shrink(z) - f.fillet * (1.0 - a.cos())));
        }
    } else {
        layers.push((f.depth, shrink(f.depth)));
    }
    layers
}

/// The post: a body 20 units tall below z = 0 with outline `body`, the tenon on it.
fn post(f: &Fit, body: &[[f64; 2]]) -> Mesh {
    let mut b = Builder::default();
    let layers = tenon_layers(f);
    let outline = |grow: f64| f.section.outline(grow);
    b.cap(-20.0, body, false);
    b.band((-20.0, body), (0.0, body), true, 0.0);
    b.band((0.0, body), (0.0, &outline(layers[0].1)), true, 1.0);
    for w in layers.windows(2) {
        b.band(
            (w[0].0, &outline(w[0].1)),
            (w[1].0, &outline(w[1].1)),
            true,
            1.0,
        );
    }
    let (zt, gt) = *layers.last().expect("layers");
    b.cap(zt, &outline(gt), true);
    b.mesh()
}

/// The beam: a block from z = 0 to depth (+ 5 mm of floor when blind) around the mortise,
/// which is the tenon's outline grown by the clearance, its mouth rounded by the fillet.
fn beam(f: &Fit, body: &[[f64; 2]]) -> Mesh {
    let mut b = Builder::default();
    let top = if f.through { f.depth } else { f.depth + 5.0 };
    let t = f.taper.tan();
    let hole = |z: f64, extra: f64| f.section.outline(f.clearance - z * t + extra);
    // The mouth's layers: from the flat face at z = 0 round into the wall.
    let mut mouth: Vec<(f64, f64)> = vec![];
    if f.fillet > 0.0 {
        for k in 0..=FILLET_STEPS {
            let a = std::f64::consts::FRAC_PI_2 * k as f64 / FILLET_STEPS as f64;
            mouth.push((f.fillet * (1.0 - a.cos()), f.fillet * (1.0 - a.sin())));
        }
    } else {
        mouth.push((0.0, 0.0));
    }
    let mut walls: Vec<(f64, Vec<[f64; 2]>)> =
        mouth.iter().map(|&(z, e)| (z, hole(z, e))).collect();
    walls.push((f.depth, hole(f.depth, 0.0)));
    b.band((0.0, body), (top, body), true, 0.0);
    b.band((0.0, body), (0.0, &walls[0].1), false, -1.0);
    for w in walls.windows(2) {
        b.band((w[0].0, &w[0].1), (w[1].0, &w[1].1), false, 0.0);
    }
    let (zd, last) = walls.last().expect("walls");
    if f.through {
        b.band((*zd, last), (top, body), false, 1.0);
    } else {
        b.cap(*zd, last, false);
        b.cap(top, body, true);
    }
    b.mesh()
}

/// Post and beam of a fit, built in the file's unit (mm, or cm when `to_mm` is 10) and
/// scaled to mm as a spec's `units:` loads it.
fn solids(f: &Fit, to_mm: f64) -> Vec<Solid> {
    let g = Fit {
        clearance: f.clearance / to_mm,
        depth: f.depth / to_mm,
        fillet: f.fillet / to_mm,
        section: match f.section {
            Section::Square(a) => Section::Square(a / to_mm),
            Section::Round(r) => Section::Round(r / to_mm),
        },
        ..*f
    };
    let width = match g.section {
        Section::Square(a) | Section::Round(a) => a,
    };
    let body = g.section.outline(width + 4.0 / to_mm);
    let solid = |name: &str, mesh: Mesh| Solid {
        name: name.into(),
        mesh: mesh.scaled(to_mm),
        axes: vec![],
    };
    vec![
        solid("post", post(&g, &body)),
        solid("beam", beam(&g, &body)),
    ]
}

/// How far `d` (in the fit's own frame) tilts from the axis, in the measure the section's
/// cone is round in: tan of the tilt per axis for a square, overall for a round tenon.
/// Infinite where `d` does not point out of the mortise.
fn tilt(section: Section, d: &V3) -> f64 {
    if d.z <= 1e-12 {
        return f64::INFINITY;
    }
    match section {
        Section::Square(_) => d.x.abs().max(d.y.abs()) / d.z,
        Section::Round(_) => d.x.hypot(d.y) / d.z,
    }
}

/// The cone the fit allows: (below this tilt every direction is free, above that every
/// one is blocked). Equal without fillets; fillets shorten the straight walls by up to
/// two radii (the tenon's top and the mouth), which can only widen the cone.
fn cone(f: &Fit) -> (f64, f64) {
    let gap = f.clearance + TOL;
    let taper = f.taper.tan();
    let sure = taper + gap / (f.depth - TOL);
    let widest = taper + gap / (f.depth - 2.0 * f.fillet - TOL);
    (sure, widest)
}

/// Directions this close (relative) to either bound are not judged.
const MARGIN: f64 = 0.05;

fn seeded_rotation(seed: u64) -> Rotation3<f64> {
    let mut s = seed;
    let mut unit = || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let axis = V3::new(unit() - 0.5, unit() - 0.5, unit() - 0.5);
    let angle = unit() * std::f64::consts::PI;
    Rotation3::from_axis_angle(&Unit::new_normalize(axis), angle)
}

/// Every ordered verdict of the beam against the post that contradicts the cone: as
/// built, and turned by a seeded rotation and moved a metre away.
fn contradictions(f: &Fit, to_mm: f64, seed: u64) -> Vec<String> {
    let (sure, widest) = cone(f);
    let mut wrong = vec![];
    for rotated in [false, true] {
        let r = if rotated {
            seeded_rotation(seed)
        } else {
            Rotation3::identity()
        };
        let shift = if rotated {
            V3::new(870.0, -640.0, 1130.0)
        } else {
            V3::zeros()
        };
        let placed: Vec<Solid> = solids(f, to_mm)
            .into_iter()
            .map(|mut s| {
                s.mesh.vertices.iter_mut().for_each(|v| *v = r * *v + shift);
                s
            })
            .collect();
        let a: Analysis = analyze(&placed, OPTS, &|| {}).expect("analysis");
        if !a.interferences.is_empty() {
            wrong.push(format!("interference {:?}", a.interferences));
        }
        let mut free_count = 0;
        for k in 0..a.directions.len() {
            let d = r.inverse() * a.directions.get(k);
            let t = tilt(f.section, &d);
            let free = a.pair(1, 0).get(k);
            free_count += free as usize;
            let expect = if t < sure * (1.0 - MARGIN) {
                Some(true)
            } else if t > widest * (1.0 + MARGIN) {
                Some(false)
            } else {
                None
            };
            if expect.is_some_and(|e| e != free) {
                wrong.push(format!(
                    "{}: along [{:+.5}, {:+.5}, {:+.5}] (tilt {t:.5}, cone {sure:.5}..{widest:.5}) {}",
                    if rotated { "rotated" } else { "as built" },
                    d.x,
                    d.y,
                    d.z,
                    if free { "free, should be blocked" } else { "blocked, should be free" }
                ));
            }
        }
        if free_count == 0 {
            wrong.push("free in no direction".into());
        }
    }
    wrong
}

fn fits() -> Vec<(Fit, f64)> {
    let mut out = vec![];
    let depths = [(0.01, 30.0), (0.05, 12.7), (0.2, 5.0), (0.5, 2.0)];
    let mut case = 0;
    for section in [Section::Square(3.0), Section::Round(3.0)] {
        for through in [false, true] {
            for (clearance, depth) in depths {
                case += 1;
                // Fillets and units alternate over the cases, so each kind meets each.
                let fillet = if case % 2 == 0 {
                    (depth / 5.0_f64).min(0.5)
                } else {
                    0.0
                };
                let to_mm = if (case / 2) % 2 == 0 { 1.0 } else { 10.0 };
                let f = Fit {
                    section,
                    clearance,
                    depth,
                    through,
                    fillet,
                    taper: 0.0,
                };
                out.push((f, to_mm));
            }
        }
    }
    // The ASAP beam's joint (tests/fixtures/cad/asap_beam_assembly): a square tenon and
    // mortise both tapered 2.5 degrees, 0.016 mm apart, 12.7 mm deep, filleted, in cm.
    // The frustum's edges (the slides of its walls, 3.5 degrees off the axis) are free:
    // they run along two walls at once.
    out.push((
        Fit {
            section: Section::Square(3.0),
            clearance: 0.016,
            depth: 12.7,
            through: false,
            fillet: 0.8,
            taper: 2.5_f64.to_radians(),
        },
        10.0,
    ));
    out
}

#[test]
fn a_tenon_leaves_its_mortise_within_the_cone_its_clearance_allows() {
    let mut report = vec![];
    for (n, (f, to_mm)) in fits().into_iter().enumerate() {
        for w in contradictions(&f, to_mm, 0x7E40 + n as u64) {
            report.push(format!("{f:?} (unit {to_mm} mm): {w}"));
        }
    }
    assert!(
        report.is_empty(),
        "{} contradictions:\n{}",
        report.len(),
        report.join("\n")
    );
}

// ---------------------------------------------------------------------------------------
// The referee: an independent check of "free" verdicts by moving one mesh along the
// direction, step by step until the two are apart, and measuring how deep points of each
// surface (corners, and a grid on every triangle) lie inside the other solid (ray parity,
// point-triangle distance; f64, none of the analysis's code). A free direction is false
// when some step buries a point deeper than the tolerance: that is the overlap the
// tolerance does not absorb.

/// Points per triangle edge of the sampling grid.
const GRID: usize = 4;
/// Sampling slack on the referee's depth, mm.
const REFEREE_SLACK: f64 = 0.01;

fn samples(m: &Mesh) -> Vec<V3> {
    let mut out = vec![];
    for t in &m.triangles {
        let [a, b, c] = t.map(|k| m.vertices[k as usize]);
        for i in 0..=GRID {
            for j in 0..=GRID - i {
                let (u, v) = (i as f64 / GRID as f64, j as f64 / GRID as f64);
                out.push(a + (b - a) * u + (c - a) * v);
            }
        }
    }
    out
}

/// Whether `p` is inside the closed mesh `m`: the majority of three rays cross it an odd
/// number of times.
fn inside(m: &Mesh, p: &V3) -> bool {
    let rays = [
        V3::new(0.5773, 0.3141, 0.7536).normalize(),
        V3::new(-0.6133, 0.7017, 0.3621).normalize(),
        V3::new(0.2631, -0.5389, 0.8007).normalize(),
    ];
    let odd = rays
        .iter()
        .filter(|r| {
            m.triangles
                .iter()
                .filter(|t| {
                    let [a, b, c] = t.map(|k| m.vertices[k as usize]);
                    // Moller-Trumbore.
                    let (e1, e2) = (b - a, c - a);
                    let h = r.cross(&e2);
                    let det = e1.dot(&h);
                    if det.abs() < 1e-14 {
                        return false;
                    }
                    let s = p - a;
                    let u = s.dot(&h) / det;
                    let q = s.cross(&e1);
                    let v = r.dot(&q) / det;
                    let t = e2.dot(&q) / det;
                    u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 1e-12
                })
                .count()
                % 2
                == 1
        })
        .count();
    odd >= 2
}

fn distance_to_surface(m: &Mesh, p: &V3) -> f64 {
    m.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|k| m.vertices[k as usize]);
            let n = (b - a).cross(&(c - a));
            let nn = n.norm_squared();
            let w = p - a;
            let proj = p - n * (w.dot(&n) / nn);
            // Barycentric coordinates of the projection.
            let (v0, v1, v2) = (b - a, c - a, proj - a);
            let (d00, d01, d11) = (v0.dot(&v0), v0.dot(&v1), v1.dot(&v1));
            let (d20, d21) = (v2.dot(&v0), v2.dot(&v1));
            let den = d00 * d11 - d01 * d01;
            let (bv, bw) = ((d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den);
            if bv >= 0.0 && bw >= 0.0 && bv + bw <= 1.0 {
                return (p - proj).norm();
            }
            let seg = |x: V3, y: V3| {
                let e = y - x;
                let s = ((p - x).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
                (x + e * s - p).norm()
            };
            seg(a, b).min(seg(b, c)).min(seg(c, a))
        })
        .fold(f64::INFINITY, f64::min)
}

/// The deepest a point of either surface lies inside the other, `moving` translated by
/// `offset`; only points within the other's box count.
fn deepest(moving: &Mesh, fixed: &Mesh, offset: &V3, points: (&[V3], &[V3])) -> f64 {
    let moved = Mesh {
        vertices: moving.vertices.iter().map(|v| v + offset).collect(),
        triangles: moving.triangles.clone(),
    };
    let mut worst: f64 = 0.0;
    let mut probe = |ps: &mut dyn Iterator<Item = V3>, into: &Mesh| {
        let (lo, hi) = into.aabb();
        for p in ps {
            if (0..3).any(|k| p[k] < lo[k] || p[k] > hi[k]) || !inside(into, &p) {
                continue;
            }
            worst = worst.max(distance_to_surface(into, &p));
        }
    };
    probe(&mut points.0.iter().map(|p| p + offset), fixed);
    probe(&mut points.1.iter().copied(), &moved);
    worst
}

/// Every free direction of `moving` against `fixed` whose sweep buries a point deeper
/// than the tolerance, with the travel and depth; travels up to where the boxes part.
fn false_frees(a: &Analysis, moving: &Mesh, fixed: &Mesh, i: usize, j: usize) -> Vec<String> {
    let (pm, pf) = (samples(moving), samples(fixed));
    let (lo, hi) = fixed.aabb();
    let (mlo, mhi) = moving.aabb();
    let reach = (hi - lo).norm() + (mhi - mlo).norm();
    let mut out = vec![];
    for k in a.pair(i, j).ones() {
        let d = a.directions.get(k);
        let travels = [0.05, 0.2, 0.5, 1.0, 2.0, 3.0, 6.0, 10.0]
            .into_iter()
            .chain((1..=24).map(|s| reach * s as f64 / 24.0));
        for t in travels {
            let depth = deepest(moving, fixed, &(d * t), (&pm, &pf));
            if depth > TOL + REFEREE_SLACK {
                out.push(format!(
                    "{} free along [{:+.5}, {:+.5}, {:+.5}] but {depth:.4} mm deep after {t:.2} mm",
                    a.names[i], d.x, d.y, d.z
                ));
                break;
            }
        }
    }
    out
}

#[test]
fn the_referee_finds_no_false_free_on_square_tenons() {
    let mut report = vec![];
    for (n, (f, to_mm)) in fits().into_iter().enumerate() {
        if !matches!(f.section, Section::Square(_)) {
            continue;
        }
        let r = seeded_rotation(0x7E40 + n as u64);
        let placed: Vec<Solid> = solids(&f, to_mm)
            .into_iter()
            .map(|mut s| {
                s.mesh.vertices.iter_mut().for_each(|v| *v = r * *v);
                s
            })
            .collect();
        let a = analyze(&placed, OPTS, &|| {}).expect("analysis");
        for w in false_frees(&a, &placed[1].mesh, &placed[0].mesh, 1, 0) {
            report.push(format!("{f:?}: {w}"));
        }
    }
    assert!(report.is_empty(), "{}", report.join("\n"));
}

/// The referee is not blind: a direction just outside a tight fit's cone, which the
/// analysis blocks, buries the mortise's wall in the tenon.
#[test]
fn the_referee_sees_a_tilt_past_the_clearance() {
    let f = fits()[1].0; // square, blind, 0.05 mm, 12.7 mm deep, filleted
    let s = solids(&f, 1.0);
    let (moving, fixed) = (&s[1].mesh, &s[0].mesh);
    let d = V3::new(0.05, 0.0, 1.0).normalize();
    let depth = deepest(
        moving,
        fixed,
        &(d * 6.0),
        (&samples(moving), &samples(fixed)),
    );
    assert!(depth > 2.0 * TOL, "{depth}");
}

/// The ASAP beam on its post (vendored fixture, MIT): the tenon and mortise are frusta
/// tapered 2.5 degrees a side (measured on the OBJ: the tenon's walls recede 0.0392 cm over
/// 0.898 cm), so the beam is free within the taper's square cone plus what the 0.016 mm
/// clearance and the tolerance add over the 12.7 mm engagement, and blocked beyond. The
/// four directions 3.5 degrees off +z, [+-0.0436, +-0.0436, 0.998], are the frustum's edges
/// (the slides of two walls): moving along one keeps both walls at their gap, which the
/// referee measured at under 0.001 mm of overlap over 0.5-10 mm of travel.
#[test]
fn the_asap_beam_is_free_within_its_tapered_tenon_cone_and_no_wider() {
    use dsm_frontend::model::{MeshFormat, Placement};
    use dsm_frontend::source::FsProvider;
    use dsm_geometry::assemble::{MeshCache, MeshSpec};
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/cad/asap_beam_assembly");
    let mut cache = MeshCache::new(&FsProvider);
    let placement = Placement::default();
    let mut part = |name: &str| {
        let path = dir.join(format!("{name}.obj"));
        let spec = MeshSpec {
            name: name.into(),
            path: &path,
            format: MeshFormat::Obj,
            object: None,
            scale_to_mm: 10.0,
            placement: &placement,
            at: None,
        };
        cache.solid(&spec, &mut vec![]).expect("ASAP part")
    };
    let solids = vec![part("0"), part("2")];
    let a = analyze(&solids, OPTS, &|| {}).expect("analysis");
    let taper = 2.5_f64.to_radians().tan();
    let widest = taper + (0.016 + TOL) / (12.7 - TOL);
    let free: Vec<V3> = a.pair(0, 1).ones().map(|k| a.directions.get(k)).collect();
    for d in &free {
        let t = tilt(Section::Square(0.0), d);
        assert!(
            t <= widest * (1.0 + MARGIN),
            "beam free along {d:?}, tilt {t:.4} > {widest:.4}"
        );
    }
    assert!(
        free.iter().any(|d| (d - V3::z()).norm() < 1e-9),
        "free along +z"
    );
    for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        let edge = V3::new(sx * taper, sy * taper, 1.0).normalize();
        assert!(
            free.iter().any(|d| (d - edge).norm() < 1e-3),
            "free along the frustum's edge {edge:?}: {free:?}"
        );
    }
}
