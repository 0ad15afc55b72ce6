//! The free-direction relation psi_ij(d) of the paper (Sec. IV.1): 1 when part i can
//! translate along d to infinity without colliding with part j.
//!
//! Method: both parts are eroded by half the contact tolerance (every face moved inwards by
//! `tolerance / 2`, see `Mesh::eroded`) and one is shape-cast with parry against the other
//! along d. Touching faces then block motion into each other (the eroded parts meet after
//! `tolerance`) but not along or away from each other, and coaxial fits whose tessellation
//! interferes by less than the tolerance come out free along their axis. Eroding both
//! halves makes the relation symmetric by construction: the pair is analysed once, and
//! psi_ji(-d) is psi_ij(d) (the direction set holds every direction's opposite).
//!
//! parry casts in f32 and can report an impact where a part slides along a face at the
//! tolerance gap, at angles the axes do not line up with; every impact it reports is
//! confirmed by an exact f64 test (`sweep::collides`) before a direction counts as blocked.
//! Meshes are analysed about the assembly's centre, so an assembly placed a metre from the
//! origin keeps its precision. Parts that still overlap after erosion, or sit inside each
//! other's solid, are interpenetrating: blocked in every direction, and reported with
//! their depth.

use crate::directions::{Directions, Origin};
use crate::mesh::{Mesh, V3};
use crate::sweep;
use parry3d::math::{Isometry, Point, Vector};
use parry3d::query::{PointQuery, RayCast, ShapeCastOptions};
use parry3d::shape::{TriMesh, TriMeshFlags};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A part ready for analysis: its mesh in the product frame (mm) and the axes of its
/// cylindrical features.
#[derive(Clone, Debug)]
pub struct Solid {
    pub name: String,
    pub mesh: Mesh,
    pub axes: Vec<V3>,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Options {
    /// Fibonacci directions on top of the axes and the derived ones.
    pub sampled: usize,
    /// Contact tolerance in mm: gaps and interferences below it count as touching.
    pub tolerance_mm: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            sampled: 2048,
            tolerance_mm: 0.1,
        }
    }
}

/// A set of directions, one bit each.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Bits(pub Vec<u64>);

impl Bits {
    pub fn new(n: usize, value: bool) -> Bits {
        let mut b = Bits(vec![if value { u64::MAX } else { 0 }; n.div_ceil(64)]);
        b.trim(n);
        b
    }
    fn trim(&mut self, n: usize) {
        if !n.is_multiple_of(64) {
            if let Some(last) = self.0.last_mut() {
                *last &= (1u64 << (n % 64)) - 1;
            }
        }
    }
    pub fn get(&self, k: usize) -> bool {
        self.0[k / 64] >> (k % 64) & 1 == 1
    }
    pub fn set(&mut self, k: usize, v: bool) {
        if v {
            self.0[k / 64] |= 1 << (k % 64);
        } else {
            self.0[k / 64] &= !(1 << (k % 64));
        }
    }
    pub fn and(&mut self, o: &Bits) {
        self.0.iter_mut().zip(&o.0).for_each(|(a, b)| *a &= b);
    }
    pub fn any(&self) -> bool {
        self.0.iter().any(|w| *w != 0)
    }
    /// Whether some direction of this set is not in `o`.
    pub fn any_outside(&self, o: &Bits) -> bool {
        self.0.iter().zip(&o.0).any(|(a, b)| a & !b != 0)
    }
    pub fn count(&self) -> usize {
        self.0.iter().map(|w| w.count_ones() as usize).sum()
    }
    /// The set of opposite directions: bit `k` becomes bit `k ^ 1` (the direction set keeps
    /// each direction next to its opposite).
    pub fn opposite(&self, n: usize) -> Bits {
        const EVEN: u64 = 0x5555_5555_5555_5555;
        let mut b = Bits(
            self.0
                .iter()
                .map(|w| ((w & EVEN) << 1) | ((w >> 1) & EVEN))
                .collect(),
        );
        b.trim(n);
        b
    }
    pub fn ones(&self) -> impl Iterator<Item = usize> + '_ {
        self.0.iter().enumerate().flat_map(|(w, bits)| {
            (0..64)
                .filter(move |b| bits >> b & 1 == 1)
                .map(move |b| w * 64 + b)
        })
    }
}

/// Two parts overlapping by more than the tolerance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interference {
    pub a: usize,
    pub b: usize,
    /// Deepest vertex of one part inside the other's solid, mm (0 when only surfaces cross).
    pub depth_mm: f64,
}

/// The result of analysing an assembly.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Analysis {
    pub names: Vec<String>,
    pub directions: Directions,
    pub tolerance_mm: f64,
    /// psi[i * n + j]: the directions along which i is free against j (all for i == j).
    pub psi: Vec<Bits>,
    /// The liaison graph: pairs (i < j) in contact or interpenetrating.
    pub contacts: Vec<(usize, usize)>,
    pub interferences: Vec<Interference>,
}

struct Prepared {
    /// Outward-facing, as the contact samples need.
    mesh: Mesh,
    /// The mesh eroded by half the tolerance: what moves and what is moved against.
    eroded: Mesh,
    moving: TriMesh,
    fixed: TriMesh,
    /// Bounding sphere (centre, radius) of the eroded shape: a sweep that misses it misses
    /// the part.
    moving_sphere: (V3, f64),
    /// The moving shape's box; erosion of a part thinner than the tolerance can poke out of
    /// the original, so the shortcuts bound what is actually cast.
    moving_lo: V3,
    moving_hi: V3,
    /// Vertices of the eroded shape, in an order that spreads over the part.
    moving_points: Vec<V3>,
    /// The eroded triangles on a grid, for the f64 overlap tests against this part.
    index: sweep::Indexed,
    /// The eroded vertices' extents along any direction (whether shadows lie apart).
    extent: crate::extent::Extent,
    closed: bool,
    /// The axes of the part's cylindrical features (unit vectors).
    axes: Vec<V3>,
    lo: V3,
    hi: V3,
}

fn to_parry(m: &Mesh, oriented: bool) -> Option<TriMesh> {
    let vertices = m
        .vertices
        .iter()
        .map(|v| Point::new(v.x as f32, v.y as f32, v.z as f32))
        .collect();
    let flags = if oriented {
        TriMeshFlags::ORIENTED | TriMeshFlags::HALF_EDGE_TOPOLOGY
    } else {
        TriMeshFlags::empty()
    };
    TriMesh::with_flags(vertices, m.triangles.clone(), flags)
        .or_else(|_| {
            TriMesh::with_flags(
                m.vertices
                    .iter()
                    .map(|v| Point::new(v.x as f32, v.y as f32, v.z as f32))
                    .collect(),
                m.triangles.clone(),
                TriMeshFlags::empty(),
            )
        })
        .ok()
}

/// `mesh` is the solid's mesh oriented, `eroded` its erosion by half the tolerance.
fn prepare(s: &Solid, mesh: Mesh, eroded: Mesh) -> Option<Prepared> {
    let closed = mesh.topology().is_closed();
    let (lo, hi) = mesh.aabb();
    let (moving_lo, moving_hi) = eroded.aabb();
    Some(Prepared {
        moving: to_parry(&eroded, false)?,
        fixed: to_parry(&mesh, closed)?,
        moving_sphere: bounding_sphere(&eroded),
        moving_lo,
        moving_hi,
        moving_points: spread(&eroded),
        index: sweep::Indexed::new(&eroded),
        extent: crate::extent::Extent::new(&eroded.vertices),
        eroded,
        mesh,
        closed,
        axes: s.axes.clone(),
        lo,
        hi,
    })
}

/// The vertices in a strided order, so the first few already cover the whole part.
fn spread(m: &Mesh) -> Vec<V3> {
    let n = m.vertices.len();
    let stride = (n as f64).sqrt().ceil().max(1.0) as usize;
    (0..stride)
        .flat_map(|s| (s..n).step_by(stride))
        .map(|i| m.vertices[i])
        .collect()
}

fn p(v: &V3) -> Point<f32> {
    Point::new(v.x as f32, v.y as f32, v.z as f32)
}

/// Why psi could not be computed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum PsiError {
    /// parry refused to build the part's triangle mesh (degenerate after erosion, say).
    #[error("part `{part}`: its mesh cannot be indexed")]
    Unindexable { index: usize, part: String },
}

/// Computes psi for every ordered pair of `solids` on a direction set derived from them.
/// `progress` is called once per pair (i < j) done. Results do not depend on thread count.
pub fn analyze(
    solids: &[Solid],
    opts: Options,
    progress: &(dyn Fn() + Sync),
) -> Result<Analysis, PsiError> {
    analyze_with(solids, opts, progress, true)
}

/// The same analysis with every shortcut off: each direction decided by a full shape cast.
/// Slow; it exists so tests can check that the shortcuts never change an answer.
pub fn analyze_unaccelerated(solids: &[Solid], opts: Options) -> Result<Analysis, PsiError> {
    analyze_with(solids, opts, &|| {}, false)
}

fn analyze_with(
    solids: &[Solid],
    opts: Options,
    progress: &(dyn Fn() + Sync),
    shortcuts: bool,
) -> Result<Analysis, PsiError> {
    let tol = opts.tolerance_mm;
    let solids = &recentred(solids);
    // Erosion moves faces along their normals: every face must face out, whatever the
    // file's winding (double-sided faces once, patches turned by ray parity). Repeated
    // parts are eroded once (`eroded_all`).
    let oriented: Vec<Mesh> = solids.par_iter().map(|s| s.mesh.oriented()).collect();
    let eroded = crate::erode::eroded_all(&oriented, tol / 2.0);
    let prepared: Vec<Prepared> = solids
        .par_iter()
        .zip(oriented)
        .zip(eroded)
        .enumerate()
        .map(|(index, ((s, mesh), eroded))| {
            prepare(s, mesh, eroded).ok_or_else(|| PsiError::Unindexable {
                index,
                part: s.name.clone(),
            })
        })
        .collect::<Result<_, _>>()?;
    let n = solids.len();
    let near = |i: usize, j: usize| {
        let (a, b) = (&prepared[i], &prepared[j]);
        (0..3).all(|k| a.lo[k] <= b.hi[k] + 2.0 * tol && b.lo[k] <= a.hi[k] + 2.0 * tol)
    };
    let pairs: Vec<(usize, usize)> = (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .filter(|&(i, j)| near(i, j))
        .collect();
    let touch: Vec<Touch> = pairs
        .par_iter()
        .map(|&(i, j)| touching(solids, &prepared, i, j, tol))
        .collect();

    let mut derived: Vec<(V3, Origin)> = solids
        .iter()
        .flat_map(|s| s.axes.iter().map(|a| (*a, Origin::Feature)))
        .collect();
    derived.extend(
        touch
            .iter()
            .flat_map(|t| t.normals.iter().map(|n| (*n, Origin::Contact))),
    );
    derived.extend(
        slides(n, &pairs, &touch)
            .into_iter()
            .map(|d| (d, Origin::Slide)),
    );
    let directions = Directions::build(&derived, opts.sampled);

    let mut samples: std::collections::BTreeMap<(usize, usize), Vec<Sample>> = Default::default();
    for (&(i, j), t) in pairs.iter().zip(&touch) {
        samples.insert((i, j), t.samples[0].clone());
    }
    let mut blocked_all = vec![false; n * n];
    let mut contacts = vec![];
    let mut interferences = vec![];
    for (&(i, j), t) in pairs.iter().zip(&touch) {
        if t.contact || t.interference.is_some() {
            contacts.push((i, j));
        }
        if let Some(depth_mm) = t.interference {
            interferences.push(Interference {
                a: i,
                b: j,
                depth_mm,
            });
            blocked_all[i * n + j] = true;
            blocked_all[j * n + i] = true;
        }
    }
    let (lo, hi) = prepared.iter().fold(
        (V3::repeat(f64::INFINITY), V3::repeat(f64::NEG_INFINITY)),
        |(lo, hi), q| (lo.inf(&q.lo), hi.sup(&q.hi)),
    );
    let reach = (hi - lo).norm() * 2.0 + 10.0 * tol + 1.0;
    // Each unordered pair once (i < j); j against i is the same motion seen from j.
    let upper: Vec<(usize, usize)> = (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .collect();
    let free: Vec<Bits> = upper
        .par_iter()
        .map(|&(i, j)| {
            let bits = if blocked_all[i * n + j] {
                Bits::new(directions.len(), false)
            } else {
                let samples = samples.get(&(i, j)).map_or(&[][..], Vec::as_slice);
                free_set(
                    &Pair {
                        a: &prepared[i],
                        b: &prepared[j],
                        samples,
                        shortcuts,
                    },
                    &directions,
                    reach,
                    tol,
                )
            };
            progress();
            bits
        })
        .collect();
    let mut psi = vec![Bits::new(directions.len(), true); n * n];
    for (&(i, j), bits) in upper.iter().zip(free) {
        psi[j * n + i] = bits.opposite(directions.len());
        psi[i * n + j] = bits;
    }
    Ok(Analysis {
        names: solids.iter().map(|s| s.name.clone()).collect(),
        directions,
        tolerance_mm: tol,
        psi,
        contacts,
        interferences,
    })
}

/// An ordered pair to decide: `a` moves (eroded), `b` stays.
struct Pair<'a> {
    a: &'a Prepared,
    b: &'a Prepared,
    samples: &'a [Sample],
    /// Off, every direction goes to the exact cast (for validation).
    shortcuts: bool,
}

/// The directions along which `a` can leave without hitting `b`.
fn free_set(pair: &Pair<'_>, dirs: &Directions, reach: f64, tol: f64) -> Bits {
    let (a, b) = (pair.a, pair.b);
    let mut bits = Bits::new(dirs.len(), true);
    let id = Isometry::identity();
    let opts = cast_options(reach);
    let mut hot = Hot::default();
    for k in 0..dirs.len() {
        let d = dirs.get(k);
        let vel = Vector::new(d.x as f32, d.y as f32, d.z as f32);
        let verdict = if pair.shortcuts {
            quick_verdict(pair, &mut hot, &d, reach, tol)
        } else {
            None
        };
        let free = verdict.unwrap_or_else(|| {
            // Along a cylinder axis of a closed pair, the exact test goes first: a pin
            // sliding out of its hole keeps its mantle at the tolerance gap over the whole
            // way, and parry's cast then tests every facet of the pin against every facet
            // of the hole (a tenth of a second a direction at 0.025 mm chord), where the
            // exact test skips the facets parallel to the motion (milliseconds). "Free" is
            // its verdict either way (below, a cast's unconfirmed impact goes to it); a
            // collision it finds is left to the cast, as everywhere else.
            if pair.shortcuts
                && along_axis(a, b, &d)
                && !sweep::collides(&a.eroded, &b.eroded, &d, EXACT_EPS_MM, None)
            {
                return true;
            }
            let hit = parry3d::query::cast_shapes(
                &id,
                &vel,
                &a.moving,
                &id,
                &Vector::zeros(),
                &b.moving,
                opts,
            );
            match hit {
                Ok(None) => true,
                // parry's f32 impact is a candidate. Overlapping a little further on
                // confirms it (static overlap tests are robust); a grazing report, where
                // the part only slides along a face at the tolerance gap, goes to the
                // exact test.
                Ok(Some(h)) if overlaps_after(a, b, &vel, h.time_of_impact + tol as f32) => {
                    let w = |q: Point<f32>| V3::new(q.x as f64, q.y as f64, q.z as f64);
                    hot.learn(a, b, &w(h.witness1), &w(h.witness2));
                    false
                }
                Ok(Some(h)) => {
                    let w = h.witness1;
                    let hint = V3::new(w.x as f64, w.y as f64, w.z as f64);
                    !sweep::collides(&a.eroded, &b.eroded, &d, EXACT_EPS_MM, Some(hint))
                }
                // Cannot happen for two meshes; the exact test decides alone.
                Err(_) => !sweep::collides(&a.eroded, &b.eroded, &d, EXACT_EPS_MM, None),
            }
        });
        bits.set(k, free);
    }
    bits
}

/// Directions within this angle of a cylinder axis count as along it (cos of 1 degree).
const AXIS_COS: f64 = 0.99985;

/// Whether `d` runs along a cylinder axis of either part of a pair of closed meshes (the
/// exact test's argument for skipping facets parallel to `d` needs closed surfaces).
fn along_axis(a: &Prepared, b: &Prepared, d: &V3) -> bool {
    a.closed
        && b.closed
        && a.axes
            .iter()
            .chain(&b.axes)
            .any(|x| x.dot(d).abs() > AXIS_COS)
}

/// Whether the moving shape, translated by `t` along `vel`, overlaps the other one.
fn overlaps_after(a: &Prepared, b: &Prepared, vel: &Vector<f32>, t: f32) -> bool {
    let moved = Isometry::translation(vel.x * t, vel.y * t, vel.z * t);
    let offset = V3::new(vel.x as f64, vel.y as f64, vel.z as f64) * t as f64;
    parry3d::query::intersection_test(&moved, &a.moving, &Isometry::identity(), &b.moving)
        .unwrap_or(false)
        && sweep::surfaces_cross_indexed(&a.eroded, &offset, &b.eroded, &b.index, EXACT_EPS_MM)
}

fn cast_options(reach: f64) -> ShapeCastOptions {
    ShapeCastOptions {
        max_time_of_impact: reach as f32,
        target_distance: 0.0,
        stop_at_penetration: true,
        compute_impact_geometry_on_penetration: false,
    }
}

/// The cheap tests, each sound on its own, most decisive first: `Some(free)` when one of
/// them decides the direction, `None` when only the exact cast can.
fn quick_verdict(pair: &Pair<'_>, hot: &mut Hot, d: &V3, reach: f64, tol: f64) -> Option<bool> {
    let (a, b) = (pair.a, pair.b);
    if !swept_boxes_meet(a, b, d) {
        return Some(true);
    }
    // Straight into a face the parts share.
    if pair.samples.iter().any(|s| d.dot(&s.normal) < -s.min_cos) {
        return Some(false);
    }
    // Bounding spheres that never meet: the parts cannot either. (Convex hulls would prune
    // more, but parry's convex-convex queries miss containment; spheres are exact.)
    if !swept_spheres_meet(a.moving_sphere, b.moving_sphere, d) {
        return Some(true);
    }
    // Where earlier directions met (a pin tilting in its hole meets the rim), then a vertex
    // of one part running into the other's surface: rays are cheap and usually find it
    // within the first few (spread) vertices. A vertex whose ray hits is remembered.
    if hot.blocks(a, b, d, reach, tol) {
        return Some(false);
    }
    let spread_a = a.moving_points.iter().take(MAX_RAYS);
    if let Some(o) = ray_hit(spread_a, d, b, reach, tol) {
        hot.remember(true, o);
        return Some(false);
    }
    let spread_b = b.moving_points.iter().take(MAX_RAYS);
    if let Some(o) = ray_hit(spread_b, &-d, a, reach, tol) {
        hot.remember(false, o);
        return Some(false);
    }
    // Shadows apart, or b wholly behind: a never meets b. On AS1 this replaces three
    // quarters of the (empty) casts between neighbouring bolts, if the cheaper ones.
    if apart_along(a, b, d) {
        return Some(true);
    }
    None
}

/// The first of the points `from` (vertices of the moving part's eroded shape) whose ray
/// along `dir` crosses `target`'s surface: then the part runs into it. Surface hits
/// only (`solid: false`), and not at the origin: a ray starting on or "inside" an open mesh
/// proves nothing; the exact cast decides those. parry's f32 ray may graze a face it runs
/// along at the tolerance gap, so each hit is confirmed in f64 on the triangle it reports.
fn ray_hit<'v>(
    from: impl IntoIterator<Item = &'v V3>,
    dir: &V3,
    target: &Prepared,
    reach: f64,
    tol: f64,
) -> Option<V3> {
    let v = Vector::new(dir.x as f32, dir.y as f32, dir.z as f32);
    // Rays that miss the target's box (grown past f32 round-off) cannot hit it.
    let (lo, hi) = (
        target.moving_lo - V3::repeat(tol),
        target.moving_hi + V3::repeat(tol),
    );
    from.into_iter().copied().find(|o| {
        if !ray_meets_box(o, dir, &lo, &hi) {
            return false;
        }
        let ray = parry3d::query::Ray::new(p(o), v);
        target
            .moving
            .cast_ray_and_get_normal(&Isometry::identity(), &ray, reach as f32, false)
            .filter(|h| h.time_of_impact > 1e-4)
            .is_some_and(|h| crosses_face(&target.eroded, h.feature, o, dir))
    })
}

/// The vertices where the two parts of a pair were found meeting (by a ray, or by a cast's
/// witness points), most recent first: a direction near a blocked one is usually blocked at
/// the same place (a pin tilting in its hole meets the rim), and rays from there settle it
/// first, before the spread vertices or a cast.
#[derive(Default)]
struct Hot {
    a: Vec<V3>,
    b: Vec<V3>,
}

/// How many meeting places `Hot` remembers per side.
const HOT_POINTS: usize = 16;

impl Hot {
    fn blocks(&self, a: &Prepared, b: &Prepared, d: &V3, reach: f64, tol: f64) -> bool {
        ray_hit(&self.a, d, b, reach, tol).is_some()
            || ray_hit(&self.b, &-d, a, reach, tol).is_some()
    }

    /// Remembers a vertex of a (`of_a`) or of b where the parts met.
    fn remember(&mut self, of_a: bool, v: V3) {
        let list = if of_a { &mut self.a } else { &mut self.b };
        if let Some(k) = list.iter().position(|x| *x == v) {
            list.remove(k);
        }
        list.insert(0, v);
        list.truncate(HOT_POINTS);
    }

    /// Remembers the eroded vertices nearest a cast's two witness points.
    fn learn(&mut self, a: &Prepared, b: &Prepared, w1: &V3, w2: &V3) {
        for (of_a, mesh, w) in [(true, &a.eroded, w1), (false, &b.eroded, w2)] {
            let nearest = mesh
                .vertices
                .iter()
                .min_by(|x, y| (*x - w).norm_squared().total_cmp(&(*y - w).norm_squared()));
            if let Some(v) = nearest {
                self.remember(of_a, *v);
            }
        }
    }
}

/// Whether `a`, moving along `d`, can never meet `b` because their shadows on the plane
/// normal to `d` lie on either side of a line (tried across the line between the bounding
/// spheres' centres, along each cylinder axis's shadow - two bolts side by side - and then
/// by `shadows_apart`) or because all of `b` lies behind all of `a` along `d`. Exact on the
/// eroded vertices (`extent`; each shape lies in its vertices' convex hull), in f64, with a
/// margin.
fn apart_along(a: &Prepared, b: &Prepared, d: &V3) -> bool {
    let (a_lo, _, _, _) = a.extent.along(d);
    let (_, _, b_hi, _) = b.extent.along(d);
    if b_hi < a_lo - EXACT_EPS_MM {
        return true;
    }
    let w = b.moving_sphere.0 - a.moving_sphere.0;
    let across = std::iter::once(w - d * w.dot(d))
        .chain(a.axes.iter().chain(&b.axes).take(4).map(|x| d.cross(x)));
    let mut lines = across.filter_map(|u| u.try_normalize(1e-9));
    lines.any(|u| separated(a, b, &u).is_ok()) || shadows_apart(a, b, d, -w)
}

/// Whether the parts' extents along `u` are apart by the margin; if not, the points of a
/// and of b that come nearest each other along `u` (a's least, b's greatest).
fn separated(a: &Prepared, b: &Prepared, u: &V3) -> Result<(), (V3, V3)> {
    let (a_lo, a_at, a_hi, _) = a.extent.along(u);
    let (b_lo, _, b_hi, b_at) = b.extent.along(u);
    if a_hi < b_lo - EXACT_EPS_MM || b_hi < a_lo - EXACT_EPS_MM {
        Ok(())
    } else {
        Err((a_at, b_at))
    }
}

/// Rounds of the search for a line between the shadows.
const SHADOW_ROUNDS: usize = 12;

/// Whether the shadows of `a` and `b` on the plane normal to `d` lie apart: Gilbert's
/// closest-point iteration on the shadow of `a - b` (its support points are the extreme
/// vertices the extents give), from `start`, checking each candidate line exactly. Bolts
/// side by side whose shadows interleave with the simple lines above are settled here.
fn shadows_apart(a: &Prepared, b: &Prepared, d: &V3, start: V3) -> bool {
    let flat = |z: V3| z - d * z.dot(d);
    let mut v = flat(start);
    for _ in 0..SHADOW_ROUNDS {
        let Some(u) = v.try_normalize(1e-9) else {
            return false;
        };
        // v is a point of the shadow of a - b; the one nearest the origin along u is the
        // support point w. Apart along u, or not yet: step to the segment's nearest point.
        let (a_at, b_at) = match separated(a, b, &u) {
            Ok(()) => return true,
            Err(points) => points,
        };
        let w = flat(a_at - b_at);
        let gap = v.dot(&(v - w));
        if gap <= 1e-9 * v.norm_squared() {
            return false;
        }
        let t = (gap / (v - w).norm_squared()).clamp(0.0, 1.0);
        v += (w - v) * t;
    }
    false
}

/// Vertices per part whose rays the shortcut casts for one direction: blocked directions are
/// found within the first few (spread over the part), free ones would cast them all.
const MAX_RAYS: usize = 96;

/// Distance from `p` to the box `[lo, hi]` (0 inside).
fn box_gap(p: &V3, lo: &V3, hi: &V3) -> f64 {
    (0..3)
        .map(|k| (lo[k] - p[k]).max(p[k] - hi[k]).max(0.0).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Whether the ray from `o` along `d` meets the box `[lo, hi]` (slab test, f64).
fn ray_meets_box(o: &V3, d: &V3, lo: &V3, hi: &V3) -> bool {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        if d[k].abs() < 1e-15 {
            if o[k] < lo[k] || o[k] > hi[k] {
                return false;
            }
        } else {
            let (mut a, mut b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
            if a > b {
                std::mem::swap(&mut a, &mut b);
            }
            t0 = t0.max(a);
            t1 = t1.min(b);
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

fn bounding_sphere(m: &Mesh) -> (V3, f64) {
    let (lo, hi) = m.aabb();
    let c = (lo + hi) / 2.0;
    let r = m
        .vertices
        .iter()
        .map(|v| (v - c).norm())
        .fold(0.0, f64::max);
    (c, r)
}

/// Whether sphere a, moving along unit d from its place, ever touches sphere b.
fn swept_spheres_meet(a: (V3, f64), b: (V3, f64), d: &V3) -> bool {
    let w = b.0 - a.0;
    let along = w.dot(d);
    // The closest approach of the centres: at t = along when ahead, else now.
    let closest = if along > 0.0 {
        (w - d * along).norm()
    } else {
        w.norm()
    };
    closest <= a.1 + b.1
}

/// Whether a's bounding box, swept along d, meets b's (a cheap test before casting).
fn swept_boxes_meet(a: &Prepared, b: &Prepared, d: &V3) -> bool {
    // The ray from a's centre against b's box grown by a's half extents.
    let c = (a.moving_lo + a.moving_hi) / 2.0;
    let h = (a.moving_hi - a.moving_lo) / 2.0;
    let (lo, hi) = (b.moving_lo - h, b.moving_hi + h);
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for k in 0..3 {
        if d[k].abs() < 1e-15 {
            if c[k] < lo[k] || c[k] > hi[k] {
                return false;
            }
        } else {
            let (mut ta, mut tb) = ((lo[k] - c[k]) / d[k], (hi[k] - c[k]) / d[k]);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// Contact faces within this angle form one contact normal.
const GROUP_COS: f64 = 0.9994; // 2 degrees
/// A contact normal must carry this share of the pair's contact area.
const MIN_CONTACT_SHARE: f64 = 0.1;
const MAX_CONTACT_NORMALS: usize = 8;

struct Touch {
    contact: bool,
    interference: Option<f64>,
    normals: Vec<V3>,
    /// Face contacts of (i moving against j, j moving against i).
    samples: [Vec<Sample>; 2],
}

/// A face of the fixed part that a face of the moving part rests on: moving into it with
/// `d . normal < -min_cos` collides for certain, because the contact point is still over
/// the face when it has crossed the tolerance gap.
#[derive(Clone, Debug)]
struct Sample {
    /// Outward normal of the fixed face, towards the moving part.
    normal: V3,
    min_cos: f64,
}

/// Contact, interpenetration and contact normals of a nearby pair.
fn touching(solids: &[Solid], prep: &[Prepared], i: usize, j: usize, tol: f64) -> Touch {
    let id = Isometry::identity();
    // parry's f32 overlap report is confirmed in f64 on the eroded surfaces.
    let overlaps = |a: usize, b: usize| {
        parry3d::query::intersection_test(&id, &prep[a].moving, &id, &prep[b].moving)
            .unwrap_or(true)
            && sweep::surfaces_cross_indexed(
                &prep[a].eroded,
                &V3::zeros(),
                &prep[b].eroded,
                &prep[b].index,
                EXACT_EPS_MM,
            )
    };
    let depth = |a: usize, b: usize| -> f64 {
        if !prep[b].closed {
            return 0.0;
        }
        solids[a]
            .mesh
            .vertices
            .iter()
            .map(|v| {
                // Outside b's box (by more than f32 round-off) is outside b: no query.
                if box_gap(v, &prep[b].lo, &prep[b].hi) > tol {
                    return 0.0;
                }
                // `contains_point` uses the pseudo-normals; a boundary projection gives the depth.
                if !prep[b].fixed.contains_point(&id, &p(v)) {
                    return 0.0;
                }
                let proj = prep[b].fixed.project_point(&id, &p(v), false);
                (proj.point - p(v)).norm() as f64
            })
            .fold(0.0, f64::max)
    };
    let deepest = depth(i, j).max(depth(j, i));
    let interference = (overlaps(i, j) || deepest > tol).then_some(deepest);
    let mut normals = vec![];
    let mut contact = false;
    let mut samples: [Vec<Sample>; 2] = [vec![], vec![]];
    for (side, (a, b)) in [(i, j), (j, i)].into_iter().enumerate() {
        let m = &prep[a].mesh;
        // Whether a point lies within 2 tol of b. A point farther than 2 tol from b's box is
        // farther from b: most of a large part's points are skipped without a query (4 tol
        // covers f32 round-off); the search stops at 2 tol, which prunes the tree early.
        // A hair over 2 tol in f32, so that rounding never cuts the search short of it.
        let reach_2tol = (2.0 * tol * (1.0 + 1e-6)) as f32;
        let near_b = |q: &V3| {
            box_gap(q, &prep[b].lo, &prep[b].hi) <= 4.0 * tol
                && prep[b]
                    .fixed
                    .project_point_with_max_dist(&id, &p(q), false, reach_2tol)
                    .is_some_and(|proj| ((proj.point - p(q)).norm() as f64) < 2.0 * tol)
        };
        // Each vertex is asked once, not once per triangle round it.
        let mut vertex_near: Vec<Option<bool>> = vec![None; m.vertices.len()];
        // Contact faces grouped by normal, with their area.
        let mut groups: Vec<Group> = vec![];
        for t in &m.triangles {
            let [x, y, z] = t.map(|k| m.vertices[k as usize]);
            let near = t.iter().any(|&k| {
                *vertex_near[k as usize].get_or_insert_with(|| near_b(&m.vertices[k as usize]))
            }) || near_b(&((x + y + z) / 3.0));
            if !near {
                continue;
            }
            contact = true;
            let area = (y - x).cross(&(z - x)).norm() / 2.0;
            let touching = near_area([x, y, z], &near_b, tol, NEAR_AREA_DEPTH);
            let n = m.normal(*t);
            if n == V3::zeros() {
                continue;
            }
            // Face samples trust both meshes' normals to point outwards: closed meshes only.
            let oriented = prep[a].closed && prep[b].closed;
            if let Some(s) =
                face_sample(&prep[b], &((x + y + z) / 3.0), &n, tol).filter(|_| oriented)
            {
                add_sample(&mut samples[side], s);
            }
            // Grouped by the first face's normal; the group's direction is the area-weighted
            // mean, which does not depend on which face came first (nor on mesh noise).
            match groups.iter_mut().find(|g| g.first.dot(&n) > GROUP_COS) {
                Some(g) => {
                    g.sum += n * area;
                    g.area += area;
                    g.touching += touching;
                }
                None => groups.push(Group {
                    first: n,
                    sum: n * area,
                    area,
                    touching,
                }),
            }
        }
        normals.extend(
            contact_normals(groups)
                .into_iter()
                .take(MAX_CONTACT_NORMALS),
        );
    }
    Touch {
        contact,
        interference,
        normals,
        samples,
    }
}

/// Faces of one part near the other whose normals lie within `GROUP_COS` of `first`.
struct Group {
    first: V3,
    /// Normals weighted by area.
    sum: V3,
    /// The faces' area.
    area: f64,
    /// The part of it within the contact band (`near_area`).
    touching: f64,
}

/// The normals of the groups that carry a share of the contact: planar contacts matter;
/// the many small facets of a tessellated cylinder do not (its axis comes from the
/// feature detection instead). A group qualifies by its faces' area (faces flush with the
/// other part's faces count whole: their normals are the directions a part slides along
/// the contact) or by the area that really touches (a face resting on the other part
/// beside a tall wall flush with it, whose facets outweigh it when counted whole). The
/// first kind comes first, larger first, then the second.
fn contact_normals(groups: Vec<Group>) -> Vec<V3> {
    let area: f64 = groups.iter().map(|g| g.area).sum();
    let touching: f64 = groups.iter().map(|g| g.touching).sum();
    let (mut by_area, mut by_touch): (Vec<Group>, Vec<Group>) = groups
        .into_iter()
        .filter(|g| {
            g.area >= MIN_CONTACT_SHARE * area || g.touching >= MIN_CONTACT_SHARE * touching
        })
        .partition(|g| g.area >= MIN_CONTACT_SHARE * area);
    by_area.sort_by(|x, y| y.area.total_cmp(&x.area));
    by_touch.sort_by(|x, y| y.touching.total_cmp(&x.touching));
    by_area
        .into_iter()
        .chain(by_touch)
        .map(|g| g.sum.try_normalize(1e-300).unwrap_or(g.first))
        .collect()
}

/// Halvings of a triangle's edges at most when its contact area is measured.
const NEAR_AREA_DEPTH: u32 = 8;

/// The area of the triangle `[x, y, z]` that lies within the contact band (`near`), to
/// weigh contact normals by what actually touches: a tall side wall flush with the other
/// part's side touches it along one edge only, and counted whole its facets (a cylinder's
/// dozens, each its own normal) would outweigh the faces that really rest on each other
/// and push their normal under the share a contact normal needs. A triangle wholly in the
/// band counts whole; one partly in is split in four until its edges are a few
/// tolerances long (or `depth` halvings), the last pieces weighed by the share of their
/// corners and centre in the band; a piece with none in it counts nothing.
fn near_area(t: [V3; 3], near: &impl Fn(&V3) -> bool, tol: f64, depth: u32) -> f64 {
    let [x, y, z] = t;
    let area = (y - x).cross(&(z - x)).norm() / 2.0;
    let inside = [x, y, z, (x + y + z) / 3.0]
        .iter()
        .filter(|p| near(p))
        .count();
    let longest = (y - x).norm().max((z - y).norm()).max((x - z).norm());
    if inside == 4 {
        return area;
    }
    // A piece with no sample in the band is taken as outside it (the caller only asks
    // about triangles with a sample in it).
    if inside == 0 || depth == 0 || longest < 4.0 * tol {
        return area * inside as f64 / 4.0;
    }
    let (xy, yz, zx) = ((x + y) / 2.0, (y + z) / 2.0, (z + x) / 2.0);
    [[x, xy, zx], [xy, y, yz], [zx, yz, z], [xy, yz, zx]]
        .into_iter()
        .map(|q| near_area(q, near, tol, depth - 1))
        .sum()
}

/// The contact of the moving face at `point` (normal `n`) with the fixed face it lies on,
/// if that face is opposed to it and the point projects well inside it.
fn face_sample(fixed: &Prepared, point: &V3, n: &V3, tol: f64) -> Option<Sample> {
    let (proj, feature) = fixed.fixed.project_local_point_and_get_feature(&p(point));
    let parry3d::shape::FeatureId::Face(f) = feature else {
        return None;
    };
    let tri = fixed.mesh.triangles.get(f as usize)?;
    let normal = fixed.mesh.normal(*tri);
    if normal.dot(n) > -0.999 {
        return None;
    }
    let q = V3::new(
        proj.point.x as f64,
        proj.point.y as f64,
        proj.point.z as f64,
    );
    let gap = (q - point).norm() + tol;
    let [a, b, c] = tri.map(|k| fixed.mesh.vertices[k as usize]);
    // In-plane distance from q to the triangle's edges: how far it may slide and still hit.
    let room = [(a, b), (b, c), (c, a)]
        .iter()
        .map(|(u, v)| {
            let e = (v - u).normalize();
            let w = q - u;
            (w - e * w.dot(&e)).norm()
        })
        .fold(f64::INFINITY, f64::min);
    // Both faces are eroded by half the tolerance, which also pulls the fixed face's edges
    // in (by at most the mitre cap); the room left is smaller by that.
    let room = room - 2.0 * tol;
    // Moving at cosine c into the face, the point slides about gap / c before it hits.
    let min_cos = 1.5 * gap / room.max(1e-12);
    (min_cos < 0.95).then_some(Sample {
        normal,
        min_cos: min_cos.max(0.02),
    })
}

/// Keeps, per normal, the sample that blocks the widest cone.
fn add_sample(list: &mut Vec<Sample>, s: Sample) {
    match list
        .iter_mut()
        .find(|x| x.normal.dot(&s.normal) > GROUP_COS)
    {
        Some(x) => x.min_cos = x.min_cos.min(s.min_cos),
        None => list.push(s),
    }
}

/// A lead (mm) below which the exact test calls two eroded surfaces touching, not
/// overlapping: far below any tolerance, far above f64 round-off at assembly scale.
const EXACT_EPS_MM: f64 = 1e-7;

/// The solids moved so that the assembly's bounding box is centred on the origin: f32 casts
/// keep their precision wherever the CAD placed the product. psi is translation invariant.
fn recentred(solids: &[Solid]) -> Vec<Solid> {
    let (lo, hi) = solids.iter().fold(
        (V3::repeat(f64::INFINITY), V3::repeat(f64::NEG_INFINITY)),
        |(lo, hi), s| {
            let (a, b) = s.mesh.aabb();
            (lo.inf(&a), hi.sup(&b))
        },
    );
    let centre = if lo.iter().all(|c| c.is_finite()) {
        (lo + hi) / 2.0
    } else {
        V3::zeros()
    };
    solids
        .iter()
        .map(|s| {
            let mut mesh = s.mesh.clone();
            mesh.vertices.iter_mut().for_each(|v| *v -= centre);
            Solid {
                name: s.name.clone(),
                mesh,
                axes: s.axes.clone(),
            }
        })
        .collect()
}

/// The directions along two planar contacts of one part at once: cross products of the
/// contact normals a part has (with one neighbour or several). A part in a corner, a slot
/// or a channel slides only along those, whatever the assembly's placement.
fn slides(n: usize, pairs: &[(usize, usize)], touch: &[Touch]) -> Vec<V3> {
    let mut per_part: Vec<Vec<V3>> = vec![vec![]; n];
    for (&(i, j), t) in pairs.iter().zip(touch) {
        for part in [i, j] {
            for m in &t.normals {
                let list = &mut per_part[part];
                if !list.iter().any(|x| x.dot(m).abs() > GROUP_COS) {
                    list.push(*m);
                }
            }
        }
    }
    let mut out = vec![];
    for normals in &per_part {
        for (k, a) in normals.iter().enumerate() {
            for b in &normals[k + 1..] {
                if let Some(c) = a.cross(b).try_normalize(1e-6) {
                    out.push(c);
                }
            }
        }
    }
    out
}

/// Whether the ray from `o` along `d` crosses the reported face of `m` transversally, well
/// inside it and ahead of `o` (f64, so a face the ray only runs along never counts).
fn crosses_face(m: &Mesh, feature: parry3d::shape::FeatureId, o: &V3, d: &V3) -> bool {
    let parry3d::shape::FeatureId::Face(f) = feature else {
        return false;
    };
    // Oriented meshes number back faces after the front ones.
    let Some(t) = m.triangles.get(f as usize % m.triangles.len().max(1)) else {
        return false;
    };
    let [a, b, c] = t.map(|k| m.vertices[k as usize]);
    let (e1, e2) = (b - a, c - a);
    let h = d.cross(&e2);
    let det = e1.dot(&h);
    // Nearly parallel to the face: grazing, not crossing.
    if det.abs() <= 1e-9 * e1.norm() * e2.norm() {
        return false;
    }
    let s = o - a;
    let u = s.dot(&h) / det;
    let q = s.cross(&e1);
    let v = d.dot(&q) / det;
    let t = e2.dot(&q) / det;
    let inside = 1e-9;
    u > inside && v > inside && u + v < 1.0 - inside && t > 1e-4
}
