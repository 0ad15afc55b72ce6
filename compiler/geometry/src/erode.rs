//! Shrinking a part by a distance `d`: every face plane moves `d` inwards, and every vertex
//! moves as little as it can while staying at least `d` behind each face around it.
//!
//! A vertex whose faces have normals `n_1 .. n_k` moves to `v - d m`, where `m` is the
//! shortest vector with `n_i . m >= 1` for every `i` (the worst face holds, no face is
//! pushed further than it must). By duality that is `m = p / |p|^2` for `p` the point of the
//! normals' convex hull nearest the origin (Wolfe's algorithm below): a box corner gets the
//! classic mitre `(1, 1, 1)`, a vertex of a tessellated cylinder the bisector of its two
//! extreme facets, and holes grow while corners stay sharp.
//!
//! No such `m` exists when the origin lies in that hull - faces with opposite normals meet
//! at the vertex: a step of a voxel shape, two cubes of one part meeting at an edge or a
//! corner. Such a vertex is split: its faces are taken in order around it (the fan, across
//! edges two faces share) and cut into arcs that each have an `m`, one copy of the vertex per
//! arc; faces that meet only at the vertex or across an edge that more than two faces use
//! are separate fans from the start (the shapes they bound erode apart, as they should).
//! Where two arcs of one fan part, the crack between the copies is closed with new
//! triangles, so a closed surface stays closed.
//!
//! A vertex sharper than `MAX_MITRE` allows (a wedge under about 19 degrees) moves
//! `MAX_MITRE * d` along its `m`: it stays inside the part, its faces less than `d` behind.
//! The input must face outwards (`Mesh::oriented`).

use crate::mesh::{Mesh, V3};
use crate::orient::Parity;
use crate::sweep::{Grid3, bounds};
use std::collections::BTreeMap;

/// The longest vertex move, in units of `d`: 1 / sin(9.6 deg), a wedge of 19 degrees.
pub const MAX_MITRE: f64 = 6.0;

/// Below this, the normals' hull holds the origin: no single move keeps every face behind.
const HULL_EPS: f64 = 1e-9;

impl Mesh {
    /// The mesh moved inwards by `d` (see the module doc); valid for `d` below half the
    /// thinnest wall. The mesh must be wound outwards.
    pub fn eroded(&self, d: f64) -> Mesh {
        let normals: Vec<V3> = self.triangles.iter().map(|t| self.normal(*t)).collect();
        let edges = EdgeMap::new(self);
        let mut corners: Vec<Vec<(usize, usize)>> = vec![vec![]; self.vertices.len()];
        for (t, tri) in self.triangles.iter().enumerate() {
            for (k, &v) in tri.iter().enumerate() {
                corners[v as usize].push((t, k));
            }
        }
        // The new vertex of every triangle corner.
        let mut copy = vec![[u32::MAX; 3]; self.triangles.len()];
        let mut vertices: Vec<V3> = vec![];
        // Ray parity, for the rare vertices whose copies might land outside (built once).
        let parity = std::cell::OnceCell::new();
        let near = Near::new(self);
        for (v, list) in corners.iter().enumerate() {
            let here = v as u32;
            let sectors: Vec<Sector> = list
                .iter()
                .map(|&(t, k)| Sector::new(self, t, k, normals[t]))
                .collect();
            let inside = |q: &V3| {
                parity
                    .get_or_init(|| Parity::new(self))
                    .inside(&(self.vertices[v] + q * d))
            };
            let fans = fans(&self.triangles, &edges, here, list);
            let several = fans.len() > 1;
            for fan in &fans {
                let local = Local {
                    normals: &normals,
                    sectors: &sectors,
                    inside: &inside,
                };
                for (arc, m) in arcs(fan, &local, several) {
                    let m = near.settled(self, v, &arc, &normals, m, d);
                    vertices.push(self.vertices[v] - m * d);
                    let id = vertices.len() as u32 - 1;
                    for &t in &arc {
                        let k = self.triangles[t]
                            .iter()
                            .position(|&x| x == here)
                            .unwrap_or(0);
                        copy[t][k] = id;
                    }
                }
            }
        }
        let mut triangles = copy.clone();
        triangles.extend(crack_fill(&self.triangles, &edges, &copy));
        Mesh {
            vertices,
            triangles,
        }
    }
}

/// An estimate from above of the volume eroding a closed, outward-wound mesh by `d`
/// removes, without eroding it: the first- and second-order terms of the erosion's own
/// volume, the faces' slab (area times `d`) and the mitre each concave edge adds
/// (`L d^2 tan(theta / 2)` for normals `theta` apart, capped as the erosion caps its
/// mitres; an edge of a triangle without a normal counts at the cap). Left out: the vertex
/// terms, of third order in `d`, and faces that a vertex's mitre moves further than `d`
/// (faces not among the tightest there, a small share on real meshes). Callers keep a
/// factor of two in hand for these, and a test checks over every fixture mesh that the
/// erosion never removes more than twice this. The thin-part warning erodes only the parts this does not clear.
/// Meshes that are not closed and manifold get infinity.
pub fn removal_bound(m: &Mesh, d: f64) -> f64 {
    // Every edge use as ((a, b) with a < b, triangle), sorted: an edge's uses are one run.
    let mut uses: Vec<((u32, u32), usize)> = Vec::with_capacity(3 * m.triangles.len());
    for (t, tri) in m.triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            uses.push(((a.min(b), a.max(b)), t));
        }
    }
    uses.sort_unstable();
    let normals: Vec<V3> = m.triangles.iter().map(|t| m.normal(*t)).collect();
    let area: f64 = m
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| m.vertices[i as usize]);
            (b - a).cross(&(c - a)).norm() / 2.0
        })
        .sum();
    let mut bound = area * d;
    for run in uses.chunk_by(|x, y| x.0 == y.0) {
        let &[((a, b), t1), (_, t2)] = run else {
            return f64::INFINITY;
        };
        let third = |t: usize| {
            let tri = m.triangles[t];
            tri.into_iter().find(|&v| v != a && v != b)
        };
        let Some(c2) = third(t2) else {
            return f64::INFINITY;
        };
        let (pa, pb) = (m.vertices[a as usize], m.vertices[b as usize]);
        if normals[t1] == V3::zeros() || normals[t2] == V3::zeros() {
            bound += (pb - pa).norm() * d * d * MAX_MITRE;
            continue;
        }
        // Concave: the neighbour's far corner lies in front of this face's plane.
        if normals[t1].dot(&(m.vertices[c2 as usize] - pa)) <= 0.0 {
            continue;
        }
        let half = normals[t1].dot(&normals[t2]).clamp(-1.0, 1.0).acos() / 2.0;
        bound += (pb - pa).norm() * d * d * half.tan().min(MAX_MITRE);
    }
    bound
}

/// Each mesh eroded by `d`, the distinct ones in parallel: a mesh that an earlier one moves
/// onto rigidly ([`Mesh::motion_onto`], a part repeated in an assembly) gets that one's
/// erosion moved the same way instead of its own. Erosion commutes with rigid motions, so
/// the two differ by round-off. The meshes must be wound outwards.
pub fn eroded_all(meshes: &[Mesh], d: f64) -> Vec<Mesh> {
    use rayon::prelude::*;
    // Each mesh's original (an earlier mesh it is a moved copy of) and the motion.
    let mut originals: Vec<usize> = vec![];
    let mut source: Vec<Option<(usize, nalgebra::Matrix3<f64>, V3)>> = vec![];
    for m in meshes {
        let (lo, hi) = m.aabb();
        let eps = 1e-9 * (hi - lo).norm().max(1.0);
        let found = originals
            .iter()
            .find_map(|&o| meshes[o].motion_onto(m, eps).map(|(r, t)| (o, r, t)));
        if found.is_none() {
            originals.push(source.len());
        }
        source.push(found);
    }
    let own: Vec<Option<Mesh>> = meshes
        .par_iter()
        .zip(&source)
        .map(|(m, s)| s.is_none().then(|| m.eroded(d)))
        .collect();
    let copies: Vec<Option<Mesh>> = source
        .iter()
        .map(|s| {
            let (o, r, t) = s.as_ref()?;
            let e = own[*o].as_ref()?;
            Some(Mesh {
                vertices: e.vertices.iter().map(|v| r * v + t).collect(),
                triangles: e.triangles.clone(),
            })
        })
        .collect();
    own.into_iter()
        .zip(copies)
        .map(|(own, copy)| own.or(copy).unwrap_or_default())
        .collect()
}

/// The triangles near a point, for keeping copies clear of faces that do not touch their
/// vertex: a vertex closer than `d` to a face it is not on (a sliver strip along an edge, a
/// T-junction) must move further than its own faces ask.
struct Near {
    grid: Grid3,
    triangles: Vec<[V3; 3]>,
}

/// Rounds of pushing a copy clear of the faces around it (a copy that needs more sits in a
/// wall thinner than the tolerance).
const SETTLE_ROUNDS: usize = 16;

impl Near {
    fn new(m: &Mesh) -> Near {
        let triangles: Vec<[V3; 3]> = m
            .triangles
            .iter()
            .map(|t| t.map(|k| m.vertices[k as usize]))
            .collect();
        let boxes: Vec<(V3, V3)> = triangles.iter().map(bounds).collect();
        Near {
            grid: Grid3::new(&boxes),
            triangles,
        }
    }

    /// `m` changed as little as cyclic projection does so that the copy `v - d m` is at
    /// least `d` from every face not at `v`, and still behind the faces of its arc.
    fn settled(&self, mesh: &Mesh, v: usize, arc: &[usize], normals: &[V3], m: V3, d: f64) -> V3 {
        let here = v as u32;
        let p = mesh.vertices[v];
        let mut m = m;
        for _ in 0..SETTLE_ROUNDS {
            let c = p - m * d;
            let reach = V3::repeat(d);
            let mut moved = false;
            let mut near: Vec<usize> = self
                .grid
                .candidates(&(c - reach), &(c + reach))
                .copied()
                .collect();
            near.sort_unstable();
            near.dedup();
            for t in near {
                if mesh.triangles[t].contains(&here) {
                    continue;
                }
                let q = closest_on_triangle(&c, &self.triangles[t]);
                let gap = (c - q).norm();
                if gap >= d * (1.0 - 1e-9) {
                    continue;
                }
                // Away from the face: from its nearest point, or along its inward normal.
                let w = if gap > d * 1e-9 {
                    (c - q) / gap
                } else {
                    -normals[t]
                };
                // w . (p - d m - q) >= d, i.e. (-w) . m >= 1 - w . (p - q) / d.
                let a = -w;
                let b = 1.0 - w.dot(&(p - q)) / d + 1e-9;
                let short = b - a.dot(&m);
                if short > 0.0 {
                    m += a * short;
                    moved = true;
                }
            }
            for &t in arc {
                let n = normals[t];
                let short = 1.0 - n.dot(&m);
                if n != V3::zeros() && short > 1e-12 {
                    m += n * short;
                    moved = true;
                }
            }
            if !moved {
                break;
            }
        }
        m
    }
}

/// The point of triangle `t` nearest `p` (Ericson, Real-Time Collision Detection, 5.1.5).
fn closest_on_triangle(p: &V3, [a, b, c]: &[V3; 3]) -> V3 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return *a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return *b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return *c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// Which triangle lies across each edge of each triangle.
struct EdgeMap {
    /// (from, to, triangle running from -> to) -> the triangle running to -> from that
    /// bounds the same solid across that edge.
    across: BTreeMap<(u32, u32, usize), usize>,
}

impl EdgeMap {
    /// Pairs the triangles of every edge: the two of a manifold edge that run it opposite
    /// ways, and round an edge that more than two use (two parts of one solid meeting
    /// there), each with its neighbour on its inner side, by angle about the edge.
    fn new(m: &Mesh) -> EdgeMap {
        let mut uses: BTreeMap<(u32, u32), Vec<(usize, bool)>> = BTreeMap::new();
        for (t, tri) in m.triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                uses.entry((a.min(b), a.max(b)))
                    .or_default()
                    .push((t, a < b));
            }
        }
        let mut across = BTreeMap::new();
        for (&(a, b), list) in &uses {
            let forward = list.iter().filter(|x| x.1).count();
            if forward * 2 != list.len() {
                continue;
            }
            let mut link = |t1: usize, t2: usize| {
                // t1 runs a -> b, t2 runs b -> a.
                across.insert((a, b, t1), t2);
                across.insert((b, a, t2), t1);
            };
            if let [(x, fx), (y, _)] = list[..] {
                if fx {
                    link(x, y);
                } else {
                    link(y, x);
                }
                continue;
            }
            // Round the edge a -> b: a triangle running it has its outside turning
            // positively about the edge, so its partner is the next one turning negatively.
            let (pa, pb) = (m.vertices[a as usize], m.vertices[b as usize]);
            let Some(u) = (pb - pa).try_normalize(1e-300) else {
                continue;
            };
            let r = if u.x.abs() < 0.6 { V3::x() } else { V3::y() };
            let r = (r - u * u.dot(&r)).normalize();
            let s = u.cross(&r);
            let mut around: Vec<(f64, usize, bool)> = list
                .iter()
                .map(|&(t, fwd)| {
                    let tri = m.triangles[t];
                    let c = tri
                        .iter()
                        .find(|&&x| x != a && x != b)
                        .copied()
                        .unwrap_or(a);
                    let w = m.vertices[c as usize] - pa;
                    (w.dot(&s).atan2(w.dot(&r)), t, fwd)
                })
                .collect();
            around.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            let n = around.len();
            for i in 0..n {
                let (_, t, fwd) = around[i];
                let (_, p, pfwd) = around[(i + n - 1) % n];
                if fwd && !pfwd {
                    link(t, p);
                }
            }
        }
        EdgeMap { across }
    }

    /// The triangle across the edge `from -> to` of triangle `t` (which runs it so).
    fn partner(&self, from: u32, to: u32, t: usize) -> Option<usize> {
        self.across.get(&(from, to, t)).copied()
    }
}

/// The triangles around one vertex, in order across shared edges.
struct Fan {
    order: Vec<usize>,
    /// All the way round (the last triangle shares an edge with the first).
    closed: bool,
}

/// The fans of vertex `v`: its triangles (`list`, as (triangle, corner)) grouped and
/// ordered across manifold edges.
fn fans(triangles: &[[u32; 3]], edges: &EdgeMap, v: u32, list: &[(usize, usize)]) -> Vec<Fan> {
    let next_of = |t: usize| -> Option<usize> {
        let tri = triangles[t];
        let k = tri.iter().position(|&x| x == v)?;
        // Across t's edge v -> tri[k+1].
        edges.partner(v, tri[(k + 1) % 3], t)
    };
    let prev_of = |t: usize| -> Option<usize> {
        let tri = triangles[t];
        let k = tri.iter().position(|&x| x == v)?;
        edges.partner(tri[(k + 2) % 3], v, t)
    };
    let mut done: Vec<usize> = vec![];
    let mut out = vec![];
    for &(start, _) in list {
        if done.contains(&start) {
            continue;
        }
        // Back to the first triangle of an open fan (or once round a closed one).
        let mut first = start;
        while let Some(p) = prev_of(first) {
            if p == start || done.contains(&p) {
                break;
            }
            first = p;
        }
        let mut order = vec![first];
        let mut t = first;
        let mut closed = false;
        while let Some(n) = next_of(t) {
            if n == first {
                closed = true;
                break;
            }
            if order.contains(&n) || done.contains(&n) {
                break;
            }
            order.push(n);
            t = n;
        }
        done.extend(&order);
        out.push(Fan { order, closed });
    }
    out
}

/// One triangle's corner at the vertex: its plane and the two edges leaving the vertex,
/// the wedge of the surface it covers near the vertex.
struct Sector {
    triangle: usize,
    normal: V3,
    e1: V3,
    e2: V3,
}

impl Sector {
    fn new(m: &Mesh, t: usize, k: usize, normal: V3) -> Sector {
        let tri = m.triangles[t];
        let v = m.vertices[tri[k] as usize];
        let edge = |i: usize| {
            (m.vertices[tri[(k + i) % 3] as usize] - v)
                .try_normalize(1e-300)
                .unwrap_or_else(V3::zeros)
        };
        Sector {
            triangle: t,
            normal,
            e1: edge(1),
            e2: edge(2),
        }
    }

    /// Distance from `q` (relative to the vertex) to the wedge, extended to infinity: near
    /// the vertex, the distance to the triangle.
    fn distance(&self, q: &V3) -> f64 {
        let h = q.dot(&self.normal);
        let qp = q - self.normal * h;
        let g = self.e1.dot(&self.e2);
        let (r1, r2) = (qp.dot(&self.e1), qp.dot(&self.e2));
        let det = 1.0 - g * g;
        if det > 1e-12 {
            let a = (r1 - g * r2) / det;
            let b = (r2 - g * r1) / det;
            if a >= 0.0 && b >= 0.0 {
                return h.abs();
            }
        }
        let ray = |e: &V3| {
            let t = q.dot(e).max(0.0);
            (q - e * t).norm()
        };
        ray(&self.e1).min(ray(&self.e2))
    }
}

/// Fans with more same-plane runs than this are not searched for a split (a vertex where
/// opposite normals meet has a handful).
const MAX_SEARCH: usize = 12;

/// What a vertex's copies are checked against: the faces' normals, the wedges of every
/// face at the vertex, and whether a point (relative to the vertex, in units of `d`) is
/// inside the part.
struct Local<'a> {
    normals: &'a [V3],
    sectors: &'a [Sector],
    inside: &'a dyn Fn(&V3) -> bool,
}

impl Local<'_> {
    /// Whether the copy at `-m` (units of `d`) is at least `d` from every face at the
    /// vertex that is not in `ts` (those it is behind by construction), and inside.
    fn clear(&self, ts: &[usize], m: &V3, check_inside: bool) -> bool {
        let q = -m;
        self.sectors
            .iter()
            .filter(|s| s.normal != V3::zeros() && !ts.contains(&s.triangle))
            .all(|s| s.distance(&q) >= 1.0 - 1e-9)
            && (!check_inside || (self.inside)(&q))
    }

    /// The mitre of `ts`, if its copy is clear.
    fn placed(&self, ts: &[usize], check_inside: bool) -> Option<V3> {
        let m = mitre(ts.iter().map(|&t| self.normals[t]))?;
        self.clear(ts, &m, check_inside).then_some(m)
    }

    /// The shortest clear move behind every face of `ts` along a fixed set of directions:
    /// for the vertices where no mitre is clear (two dents meeting at a corner).
    fn searched(&self, ts: &[usize]) -> Option<V3> {
        let normals: Vec<V3> = ts
            .iter()
            .map(|&t| self.normals[t])
            .filter(|n| *n != V3::zeros())
            .collect();
        search_directions()
            .into_iter()
            .filter_map(|u| {
                // Behind every face by at least 1 along u: m = -s u.
                let worst = normals
                    .iter()
                    .map(|n| n.dot(&u))
                    .fold(f64::NEG_INFINITY, f64::max);
                (worst < -1e-3).then(|| -u / -worst)
            })
            .filter(|m| m.norm() <= MAX_MITRE)
            .map(|m| {
                // Scaled a hair past 1 so round-off does not fail the distance test.
                m * (1.0 + 1e-9)
            })
            .filter(|m| self.clear(ts, m, true))
            .min_by(|a, b| a.norm().total_cmp(&b.norm()))
    }
}

/// The 26 lattice directions and 256 Fibonacci points: where a split vertex's copy may go.
fn search_directions() -> Vec<V3> {
    let mut out = vec![];
    for x in -1..=1 {
        for y in -1..=1 {
            for z in -1..=1 {
                if (x, y, z) != (0, 0, 0) {
                    out.push(V3::new(x as f64, y as f64, z as f64).normalize());
                }
            }
        }
    }
    let n = 256;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    for i in 0..n {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
        let r = (1.0 - z * z).sqrt();
        let a = golden * i as f64;
        out.push(V3::new(r * a.cos(), r * a.sin(), z));
    }
    out
}

/// The fan cut into runs of consecutive triangles, each with its move `m`: one run when
/// the whole fan has a mitre clear of the vertex's other faces (the usual vertex; `several`
/// fans at the vertex also check that it lands inside). Otherwise the fewest runs whose
/// every copy has a clear mitre, found by trying the cuts between same-plane runs of the
/// fan, fewest first; then every same-plane run alone, its copy searched for; and last,
/// greedy runs that only have a mitre (reported by the erosion test when it happens).
fn arcs(fan: &Fan, local: &Local<'_>, several: bool) -> Vec<(Vec<usize>, V3)> {
    let normals = local.normals;
    if let Some(m) = local.placed(&fan.order, several) {
        return vec![(fan.order.clone(), m)];
    }
    // Same-plane runs of the fan, the units a cut may fall between.
    let mut runs: Vec<Vec<usize>> = vec![];
    for &t in &fan.order {
        match runs.last_mut() {
            Some(r) if normals[r[0]].dot(&normals[t]) > 1.0 - 1e-12 => r.push(t),
            _ => runs.push(vec![t]),
        }
    }
    if fan.closed && runs.len() > 1 {
        let (first, last) = (runs[0][0], runs[runs.len() - 1][0]);
        if normals[first].dot(&normals[last]) > 1.0 - 1e-12 {
            let mut tail = runs.pop().unwrap_or_default();
            tail.append(&mut runs[0]);
            runs[0] = tail;
        }
    }
    let k = runs.len();
    let placed = |ts: &[usize]| local.placed(ts, true);
    if (2..=MAX_SEARCH).contains(&k) {
        // Bit i cuts between run i and run i + 1 (round a closed fan, k - 1 wraps).
        let bits = if fan.closed { k } else { k - 1 };
        let mut masks: Vec<u32> = (1..(1u32 << bits)).collect();
        masks.sort_by_key(|m| (m.count_ones(), *m));
        for mask in masks {
            if fan.closed && mask.count_ones() < 2 {
                continue;
            }
            if let Some(found) = split(&runs, mask, fan.closed, &placed) {
                return found;
            }
        }
    }
    let searched: Option<Vec<(Vec<usize>, V3)>> = runs
        .iter()
        .map(|r| local.searched(r).map(|m| (r.clone(), m)))
        .collect();
    // No clear copies: runs that each have a mitre, greedily.
    searched.unwrap_or_else(|| greedy(&fan.order, normals))
}

/// The runs cut at `mask`'s bits, each with its move, if every part has one.
fn split(
    runs: &[Vec<usize>],
    mask: u32,
    closed: bool,
    placed: &dyn Fn(&[usize]) -> Option<V3>,
) -> Option<Vec<(Vec<usize>, V3)>> {
    let k = runs.len();
    // Start after a cut, so that no part wraps round a closed fan.
    let start = if closed {
        (0..k).find(|i| mask >> i & 1 == 1)? + 1
    } else {
        0
    };
    let mut parts: Vec<Vec<usize>> = vec![vec![]];
    for step in 0..k {
        let i = (start + step) % k;
        parts.last_mut()?.extend(&runs[i]);
        let cut = mask >> i & 1 == 1;
        if cut && step + 1 < k {
            parts.push(vec![]);
        }
    }
    parts
        .into_iter()
        .map(|p| placed(&p).map(|m| (p, m)))
        .collect()
}

/// Consecutive triangles while they have a mitre, then a new run.
fn greedy(order: &[usize], normals: &[V3]) -> Vec<(Vec<usize>, V3)> {
    let fits = |ts: &[usize]| mitre(ts.iter().map(|&t| normals[t]));
    let mut out: Vec<Vec<usize>> = vec![];
    let mut current: Vec<usize> = vec![];
    for &t in order {
        current.push(t);
        if fits(&current).is_none() {
            current.pop();
            out.push(std::mem::take(&mut current));
            current.push(t);
        }
    }
    out.push(current);
    out.into_iter()
        .filter(|a| !a.is_empty())
        .map(|a| {
            let m = fits(&a).unwrap_or_else(V3::zeros);
            (a, m)
        })
        .collect()
}

/// The shortest `m` with `n . m >= 1` for every (non-zero) normal, capped at `MAX_MITRE`;
/// `None` when the normals' convex hull holds the origin. No normal at all: no move.
pub fn mitre(normals: impl Iterator<Item = V3>) -> Option<V3> {
    let mut points: Vec<V3> = vec![];
    for n in normals.filter(|n| *n != V3::zeros()) {
        if !points.iter().any(|p| p.dot(&n) > 1.0 - 1e-12) {
            points.push(n);
        }
    }
    match points.len() {
        0 => return Some(V3::zeros()),
        // One plane (a vertex inside a flat face): straight back along its normal.
        1 => return Some(points[0]),
        _ => {}
    }
    let p = min_norm_point(&points);
    let len = p.norm();
    if len < HULL_EPS {
        return None;
    }
    let m = p / (len * len);
    let ml = m.norm();
    Some(if ml > MAX_MITRE {
        m * (MAX_MITRE / ml)
    } else {
        m
    })
}

/// The point of the convex hull of `points` nearest the origin (Wolfe, 1976): grow a
/// simplex towards the origin, and whenever its affine minimum leaves it, step back to its
/// boundary and drop the vertex that left.
fn min_norm_point(points: &[V3]) -> V3 {
    let first = points
        .iter()
        .min_by(|a, b| a.norm_squared().total_cmp(&b.norm_squared()))
        .copied()
        .unwrap_or_else(V3::zeros);
    let mut simplex: Vec<V3> = vec![first];
    let mut weights: Vec<f64> = vec![1.0];
    let mut x = first;
    for _ in 0..100 {
        let best = points
            .iter()
            .min_by(|a, b| x.dot(a).total_cmp(&x.dot(b)))
            .copied()
            .unwrap_or(x);
        // Optimal: no point lies further towards the origin than x's own plane.
        if x.dot(&best) >= x.norm_squared() - 1e-12 || simplex.len() >= 4 {
            return x;
        }
        if simplex.iter().any(|s| (s - best).norm() < 1e-15) {
            return x;
        }
        simplex.push(best);
        weights.push(0.0);
        loop {
            let Some(alpha) = affine_minimum(&simplex) else {
                return x;
            };
            if alpha.iter().all(|a| *a > 1e-12) {
                weights = alpha;
                break;
            }
            // Step from the current weights towards alpha until one weight reaches zero.
            let theta = weights
                .iter()
                .zip(&alpha)
                .filter(|(_, a)| **a <= 1e-12)
                .map(|(w, a)| w / (w - a))
                .fold(1.0f64, f64::min);
            let mut kept_s = vec![];
            let mut kept_w = vec![];
            for ((s, w), a) in simplex.iter().zip(&weights).zip(&alpha) {
                let w = theta * a + (1.0 - theta) * w;
                if w > 1e-12 {
                    kept_s.push(*s);
                    kept_w.push(w);
                }
            }
            if kept_s.is_empty() {
                return x;
            }
            simplex = kept_s;
            weights = kept_w;
            if simplex.len() == 1 {
                weights = vec![1.0];
                break;
            }
        }
        x = simplex
            .iter()
            .zip(&weights)
            .fold(V3::zeros(), |acc, (s, w)| acc + s * *w);
        if x.norm() < HULL_EPS {
            return x;
        }
    }
    x
}

/// The affine weights (summing to 1) of the point of the simplex's affine hull nearest the
/// origin; `None` when the simplex is degenerate. At most four points (3D), so the system
/// is at most 5 x 5 and lives on the stack; unused rows solve to zero.
fn affine_minimum(simplex: &[V3]) -> Option<Vec<f64>> {
    let k = simplex.len();
    if k > 4 {
        return None;
    }
    let mut a = nalgebra::Matrix5::<f64>::identity();
    let mut b = nalgebra::Vector5::<f64>::zeros();
    for i in 0..k {
        for j in 0..k {
            a[(i, j)] = simplex[i].dot(&simplex[j]);
        }
        a[(i, k)] = 1.0;
        a[(k, i)] = 1.0;
    }
    a[(k, k)] = 0.0;
    b[k] = 1.0;
    let sol = a.lu().solve(&b)?;
    let alpha: Vec<f64> = sol.iter().take(k).copied().collect();
    alpha.iter().all(|x| x.is_finite()).then_some(alpha)
}

/// Triangles closing the cracks where one vertex became several: across every manifold
/// edge whose two triangles got different copies of its ends, and round every vertex whose
/// copies are left in a cycle.
fn crack_fill(original: &[[u32; 3]], edges: &EdgeMap, copy: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let corner = |t: usize, v: u32| -> u32 {
        let k = original[t].iter().position(|&x| x == v).unwrap_or(0);
        copy[t][k]
    };
    let mut out = vec![];
    // Copy-to-copy edges the fill leaves open, per original vertex.
    let mut loose: BTreeMap<u32, Vec<(u32, u32)>> = BTreeMap::new();
    for (&(a, b, t1), &t2) in &edges.across {
        // Each pair once: from the triangle that runs its edge from the smaller vertex.
        if a > b {
            continue;
        }
        let (a1, b1) = (corner(t1, a), corner(t1, b));
        let (a2, b2) = (corner(t2, a), corner(t2, b));
        if a1 != a2 {
            out.push([b1, a1, a2]);
            loose.entry(a).or_default().push((a1, a2));
        }
        if b1 != b2 {
            out.push([b1, a2, b2]);
            loose.entry(b).or_default().push((b2, b1));
        }
    }
    // Round one vertex the loose edges c_i -> c_j chain; a closed chain of three or more
    // copies leaves a hole, capped by a fan (two copies close each other).
    for list in loose.values() {
        let mut pending = list.clone();
        pending.retain(|&(x, y)| {
            // Edges that cancel in pairs (x -> y and y -> x) need nothing.
            !list.contains(&(y, x))
        });
        while let Some(&(start, mut at)) = pending.first() {
            pending.remove(0);
            let mut cycle = vec![start, at];
            while let Some(i) = pending.iter().position(|&(x, _)| x == at) {
                at = pending.remove(i).1;
                if at == start {
                    break;
                }
                cycle.push(at);
            }
            if at != start || cycle.len() < 3 {
                continue;
            }
            for i in 1..cycle.len() - 1 {
                out.push([cycle[0], cycle[i + 1], cycle[i]]);
            }
        }
    }
    out
}
