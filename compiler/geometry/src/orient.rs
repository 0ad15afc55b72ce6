//! Every triangle facing out of the solid, whatever winding the file stored.
//!
//! Erosion moves each face inwards along its normal, so a face wound the wrong way would
//! grow the part instead, and a face stored twice (once per side, as some exporters write
//! thin or "double-sided" geometry) pins its vertices in place: the two normals cancel. Real
//! files do both - the IKEA fixture stores every face twice, and its faces meet at
//! T-junctions, so the mesh is neither closed nor consistently wound. Winding is therefore
//! decided from the geometry, not from the file:
//!
//! 1. a triangle stored more than once (the same three vertices, either winding) is kept
//!    once;
//! 2. a vertex lying on another triangle's edge (a T-junction: the edge runs past it) splits
//!    that triangle, so that neighbours share their edges;
//! 3. triangles joined by an edge that exactly two of them use are wound alike, which splits
//!    the surface into patches (a closed, clean mesh is one patch per shell);
//! 4. each patch faces the side that a ray leaving it crosses the surface an even number of
//!    times on (the outside), by an area-weighted vote over its largest triangles, so one
//!    ray through an edge cannot flip a patch. Parity needs no winding, and it gets cavities
//!    right (a cavity's walls face into the cavity).

use crate::mesh::{Mesh, V3};
use std::collections::{BTreeMap, BTreeSet};

/// Triangles per patch that vote on its side.
const VOTERS: usize = 24;

/// Fixed, generic ray directions (no mesh is aligned with them): each voter uses the one
/// most normal to it.
const RAYS: [[f64; 3]; 3] = [
    [0.581, 0.329, 0.745],
    [-0.613, 0.701, 0.364],
    [0.263, -0.539, 0.799],
];

impl Mesh {
    /// The mesh with duplicate triangles dropped and every patch wound outwards (see the
    /// module doc). Vertices are kept as they are; a closed, outward mesh comes back
    /// unchanged.
    pub fn oriented(&self) -> Mesh {
        if let Some(shells) = closed_shells(&self.triangles) {
            return self.with_shells_outwards(&shells);
        }
        let joined = without_t_junctions(&Mesh {
            vertices: self.vertices.clone(),
            triangles: distinct(&self.triangles),
        });
        // Closed and wound alike everywhere (CAD tessellations): one sign for the whole
        // mesh, the signed volume's, is what parity would find, without casting a ray.
        if joined.topology().is_closed() {
            return if joined.volume() < 0.0 {
                joined.flipped()
            } else {
                joined
            };
        }
        joined.outwards()
    }

    /// Each shell turned by the sign of its own volume (a shell encloses what its faces
    /// face, so the sign says which way they face).
    fn with_shells_outwards(&self, shells: &[Vec<usize>]) -> Mesh {
        let mut triangles = self.triangles.clone();
        for shell in shells {
            let volume: f64 = shell
                .iter()
                .map(|&t| {
                    let [a, b, c] = triangles[t].map(|i| self.vertices[i as usize]);
                    a.dot(&b.cross(&c))
                })
                .sum();
            if volume < 0.0 {
                shell.iter().for_each(|&t| triangles[t].swap(1, 2));
            }
        }
        Mesh {
            vertices: self.vertices.clone(),
            triangles,
        }
    }

    /// Every patch turned to face out (step 4 of the module doc).
    fn outwards(&self) -> Mesh {
        let triangles = self.triangles.clone();
        let patches = patches(&triangles);
        let casters: Vec<Caster> = RAYS
            .iter()
            .map(|g| Caster::new(self, &triangles, &V3::from(*g).normalize()))
            .collect();
        let mut flip = vec![false; triangles.len()];
        for patch in &patches {
            // A patch wound as in the file, except where `inverted` says.
            let inverted = |t: usize| patch.flipped.get(&t).copied().unwrap_or(false);
            let mut voters: Vec<(usize, f64)> = patch
                .members
                .iter()
                .map(|&t| (t, area(self, triangles[t])))
                .collect();
            voters.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            let mut inside = 0.0;
            let mut outside = 0.0;
            for &(t, a) in voters.iter().take(VOTERS) {
                let mut n = self.normal(triangles[t]);
                if inverted(t) {
                    n = -n;
                }
                let Some(odd) = facing_inside(self, &casters, &triangles, t, &n) else {
                    continue;
                };
                if odd {
                    inside += a;
                } else {
                    outside += a;
                }
            }
            let turn = inside > outside;
            for &t in &patch.members {
                flip[t] = inverted(t) != turn;
            }
        }
        let triangles = triangles
            .iter()
            .zip(&flip)
            .map(|(t, &f)| if f { [t[0], t[2], t[1]] } else { *t })
            .collect();
        Mesh {
            vertices: self.vertices.clone(),
            triangles,
        }
    }
}

fn area(m: &Mesh, t: [u32; 3]) -> f64 {
    let [a, b, c] = t.map(|k| m.vertices[k as usize]);
    (b - a).cross(&(c - a)).norm() / 2.0
}

/// The triangles with each vertex set once (first occurrence kept).
fn distinct(triangles: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let mut seen = BTreeSet::new();
    triangles
        .iter()
        .filter(|t| {
            let mut key = **t;
            key.sort_unstable();
            seen.insert(key)
        })
        .copied()
        .collect()
}

/// Open edges times candidate vertices beyond which T-junctions are left alone (a triangle
/// soup has every edge open; welding, not this, is its repair).
const MAX_T_JUNCTION_WORK: usize = 4_000_000;

/// The mesh with every triangle whose edge runs past a vertex of another open edge split
/// there (its corners and those vertices fanned from its centroid, on its plane).
fn without_t_junctions(m: &Mesh) -> Mesh {
    let mut uses: BTreeMap<(u32, u32), usize> = BTreeMap::new();
    for t in &m.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *uses.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let open: Vec<(u32, u32)> = uses
        .iter()
        .filter(|(_, n)| **n == 1)
        .map(|(e, _)| *e)
        .collect();
    let ends: Vec<u32> = open
        .iter()
        .flat_map(|&(a, b)| [a, b])
        .collect::<BTreeSet<u32>>()
        .into_iter()
        .collect();
    if open.is_empty() || open.len() * ends.len() > MAX_T_JUNCTION_WORK {
        return m.clone();
    }
    let (lo, hi) = m.aabb();
    let eps = (hi - lo).norm() * 1e-6;
    // Open edge -> the vertices on it, by position along it.
    let mut on_edge: BTreeMap<(u32, u32), Vec<(f64, u32)>> = BTreeMap::new();
    for &(a, b) in &open {
        let (pa, pb) = (m.vertices[a as usize], m.vertices[b as usize]);
        let len = (pb - pa).norm();
        if len <= 2.0 * eps {
            continue;
        }
        let dir = (pb - pa) / len;
        for &w in &ends {
            let q = m.vertices[w as usize] - pa;
            let along = q.dot(&dir);
            if w != a
                && w != b
                && along > eps
                && along < len - eps
                && (q - dir * along).norm() < eps
            {
                on_edge.entry((a, b)).or_default().push((along, w));
            }
        }
    }
    if on_edge.is_empty() {
        return m.clone();
    }
    let mut vertices = m.vertices.clone();
    let mut triangles = vec![];
    for t in &m.triangles {
        let mut ring: Vec<u32> = vec![];
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            ring.push(a);
            if let Some(list) = on_edge.get(&(a.min(b), a.max(b))) {
                let mut list = list.clone();
                list.sort_by(|x, y| x.0.total_cmp(&y.0));
                if a > b {
                    list.reverse();
                }
                ring.extend(list.iter().map(|x| x.1));
            }
        }
        if ring.len() == 3 {
            triangles.push(*t);
            continue;
        }
        let [p, q, r] = t.map(|k| m.vertices[k as usize]);
        vertices.push((p + q + r) / 3.0);
        let c = vertices.len() as u32 - 1;
        for i in 0..ring.len() {
            triangles.push([c, ring[i], ring[(i + 1) % ring.len()]]);
        }
    }
    Mesh {
        vertices,
        triangles,
    }
}

/// The mesh as closed shells wound alike, when it is one: no triangle stored twice, and the
/// triangles joined through edges that exactly two of them run in opposite directions
/// form components each of which is closed on its own (every edge of a component is run
/// both ways within it). A clean CAD export is one shell per solid; a union of closed
/// solids that touch - boxes tiling a holed plate, voxel exports - is a shell per solid
/// although the mesh is neither closed nor manifold where they meet (at an edge, a corner,
/// part of a face). Such a mesh needs no parity: each shell's signed volume says its side.
/// `None` for anything else (open, doubled, or stitched from patches wound apart).
fn closed_shells(triangles: &[[u32; 3]]) -> Option<Vec<Vec<usize>>> {
    if distinct(triangles).len() != triangles.len() {
        return None;
    }
    // Every directed edge with its triangle, sorted: the uses of (a, b) are one run.
    let mut directed: Vec<(u32, u32, usize)> = triangles
        .iter()
        .enumerate()
        .flat_map(|(i, t)| (0..3).map(move |k| (t[k], t[(k + 1) % 3], i)))
        .collect();
    directed.sort_unstable();
    let uses = |a: u32, b: u32| {
        let from = directed.partition_point(|e| (e.0, e.1) < (a, b));
        let to = directed.partition_point(|e| (e.0, e.1) <= (a, b));
        &directed[from..to]
    };
    // Components through edges run once each way by two triangles (union-find).
    let mut parent: Vec<usize> = (0..triangles.len()).collect();
    fn root(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    for run in directed.chunk_by(|x, y| (x.0, x.1) == (y.0, y.1)) {
        let (a, b) = (run[0].0, run[0].1);
        if let ([(.., x)], [(.., y)]) = (run, uses(b, a)) {
            if a < b {
                let (rx, ry) = (root(&mut parent, *x), root(&mut parent, *y));
                parent[rx] = ry;
            }
        }
    }
    let shell_of: Vec<usize> = (0..triangles.len()).map(|t| root(&mut parent, t)).collect();
    // Closed on its own: within each shell, every edge is run as often each way.
    let mut runs: Vec<((u32, u32), usize, i64)> = directed
        .iter()
        .map(|&(a, b, t)| {
            (
                (a.min(b), a.max(b)),
                shell_of[t],
                if a < b { 1 } else { -1 },
            )
        })
        .collect();
    runs.sort_unstable();
    let balanced = runs
        .chunk_by(|x, y| (x.0, x.1) == (y.0, y.1))
        .all(|run| run.iter().map(|r| r.2).sum::<i64>() == 0);
    if !balanced {
        return None;
    }
    let mut shells: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (t, &r) in shell_of.iter().enumerate() {
        shells.entry(r).or_default().push(t);
    }
    Some(shells.into_values().collect())
}

/// Triangles wound alike across every edge two of them share, and which of them turn
/// against the file's winding to be so.
struct Patch {
    members: Vec<usize>,
    flipped: BTreeMap<usize, bool>,
}

fn patches(triangles: &[[u32; 3]]) -> Vec<Patch> {
    // Undirected edge -> (triangle, runs it from the smaller vertex to the larger).
    let mut edges: BTreeMap<(u32, u32), Vec<(usize, bool)>> = BTreeMap::new();
    for (i, t) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edges
                .entry((a.min(b), a.max(b)))
                .or_default()
                .push((i, a < b));
        }
    }
    let mut neighbours: Vec<Vec<(usize, bool)>> = vec![vec![]; triangles.len()];
    for uses in edges.values() {
        if let [(x, dx), (y, dy)] = uses[..] {
            // Wound alike when they run the shared edge in opposite directions.
            let same_run = dx == dy;
            neighbours[x].push((y, same_run));
            neighbours[y].push((x, same_run));
        }
    }
    let mut done = vec![false; triangles.len()];
    let mut out = vec![];
    for start in 0..triangles.len() {
        if done[start] {
            continue;
        }
        done[start] = true;
        let mut members = vec![start];
        let mut flipped = BTreeMap::from([(start, false)]);
        let mut queue = std::collections::VecDeque::from([start]);
        while let Some(t) = queue.pop_front() {
            let ft = flipped[&t];
            for &(u, same_run) in &neighbours[t] {
                if done[u] {
                    continue;
                }
                done[u] = true;
                flipped.insert(u, ft != same_run);
                members.push(u);
                queue.push_back(u);
            }
        }
        out.push(Patch { members, flipped });
    }
    out
}

/// Whether the side of triangle `t` that `n` points to is inside the surface: a ray from
/// its centroid into that side crosses the other triangles an odd number of times. `None`
/// when the triangle is degenerate.
fn facing_inside(
    m: &Mesh,
    casters: &[Caster],
    triangles: &[[u32; 3]],
    t: usize,
    n: &V3,
) -> Option<bool> {
    if *n == V3::zeros() {
        return None;
    }
    let caster = casters
        .iter()
        .max_by(|a, b| a.dir.dot(n).abs().total_cmp(&b.dir.dot(n).abs()))?;
    let [a, b, c] = triangles[t].map(|k| m.vertices[k as usize]);
    let centroid = (a + b + c) / 3.0;
    let ahead = caster.dir.dot(n) > 0.0;
    Some(caster.crossings(&centroid, ahead, t) % 2 == 1)
}

/// Whether points are inside a mesh, by ray parity along the three fixed directions (the
/// majority), whatever its winding.
pub(crate) struct Parity {
    casters: Vec<Caster>,
}

impl Parity {
    pub(crate) fn new(m: &Mesh) -> Parity {
        let triangles = distinct(&m.triangles);
        Parity {
            casters: RAYS
                .iter()
                .map(|g| Caster::new(m, &triangles, &V3::from(*g).normalize()))
                .collect(),
        }
    }

    pub(crate) fn inside(&self, p: &V3) -> bool {
        let odd = self
            .casters
            .iter()
            .filter(|c| c.crossings(p, true, usize::MAX) % 2 == 1)
            .count();
        odd * 2 > self.casters.len()
    }
}

/// A triangle seen along a direction: its corners in the plane (counter-clockwise) and its
/// depth as an affine function of them.
type Flat = ([[f64; 2]; 3], [f64; 3]);

/// The triangles seen along one direction: 2D shapes on a grid, with their depth, so a ray
/// along that direction meets only the few triangles over its point.
struct Caster {
    dir: V3,
    u: V3,
    v: V3,
    /// Per triangle: the projected corners (counter-clockwise) and the depth plane, or
    /// `None` when the triangle is seen edge-on.
    flat: Vec<Option<Flat>>,
    lo: [f64; 2],
    cell: [f64; 2],
    side: usize,
    cells: Vec<Vec<usize>>,
    eps: f64,
}

impl Caster {
    fn new(m: &Mesh, triangles: &[[u32; 3]], dir: &V3) -> Caster {
        let helper = if dir.x.abs() < 0.6 { V3::x() } else { V3::y() };
        let u = dir.cross(&helper).normalize();
        let v = dir.cross(&u);
        let scale = m.vertices.iter().fold(1.0f64, |s, p| s.max(p.amax()));
        let flat: Vec<_> = triangles
            .iter()
            .map(|t| {
                let p = t.map(|k| m.vertices[k as usize]);
                let mut c = p.map(|q| [q.dot(&u), q.dot(&v)]);
                let mut w = p.map(|q| q.dot(dir));
                let area2 = cross2(c[0], c[1], c[2]);
                if area2.abs() <= scale * scale * 1e-15 {
                    return None;
                }
                if area2 < 0.0 {
                    c.swap(1, 2);
                    w.swap(1, 2);
                }
                Some((c, plane(&c, &w)))
            })
            .collect();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for (c, _) in flat.iter().flatten() {
            for q in c {
                for k in 0..2 {
                    lo[k] = lo[k].min(q[k]);
                    hi[k] = hi[k].max(q[k]);
                }
            }
        }
        let side = (triangles.len() as f64).sqrt().ceil().clamp(1.0, 256.0) as usize;
        let cell = [0, 1].map(|k| ((hi[k] - lo[k]) / side as f64).max(1e-12));
        let mut caster = Caster {
            dir: *dir,
            u,
            v,
            flat,
            lo: if lo[0].is_finite() { lo } else { [0.0; 2] },
            cell,
            side,
            cells: vec![vec![]; side * side],
            eps: scale * 1e-12,
        };
        for i in 0..caster.flat.len() {
            let Some((c, _)) = caster.flat[i] else {
                continue;
            };
            let lo = [
                c[0][0].min(c[1][0]).min(c[2][0]),
                c[0][1].min(c[1][1]).min(c[2][1]),
            ];
            let hi = [
                c[0][0].max(c[1][0]).max(c[2][0]),
                c[0][1].max(c[1][1]).max(c[2][1]),
            ];
            for x in caster.at(0, lo[0])..=caster.at(0, hi[0]) {
                for y in caster.at(1, lo[1])..=caster.at(1, hi[1]) {
                    caster.cells[y * caster.side + x].push(i);
                }
            }
        }
        caster
    }

    fn at(&self, k: usize, x: f64) -> usize {
        (((x - self.lo[k]) / self.cell[k]).floor().max(0.0) as usize).min(self.side - 1)
    }

    /// How many triangles other than `skip` the ray from `o` along `dir` (or against it,
    /// `ahead` false) crosses.
    fn crossings(&self, o: &V3, ahead: bool, skip: usize) -> usize {
        let q = [o.dot(&self.u), o.dot(&self.v)];
        let depth = o.dot(&self.dir);
        let cell = self.at(1, q[1]) * self.side + self.at(0, q[0]);
        self.cells[cell]
            .iter()
            .filter(|&&i| i != skip)
            .filter_map(|&i| self.flat[i])
            .filter(|(c, pl)| {
                let inside = (0..3).all(|k| cross2(c[k], c[(k + 1) % 3], q) > 0.0);
                let w = pl[0] * q[0] + pl[1] * q[1] + pl[2];
                inside
                    && if ahead {
                        w > depth + self.eps
                    } else {
                        w < depth - self.eps
                    }
            })
            .count()
    }
}

fn cross2(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// Depth as an affine function of the projected position, through three corners.
fn plane(c: &[[f64; 2]; 3], w: &[f64; 3]) -> [f64; 3] {
    let (du1, dv1, dw1) = (c[1][0] - c[0][0], c[1][1] - c[0][1], w[1] - w[0]);
    let (du2, dv2, dw2) = (c[2][0] - c[0][0], c[2][1] - c[0][1], w[2] - w[0]);
    let det = du1 * dv2 - du2 * dv1;
    let a = (dw1 * dv2 - dw2 * dv1) / det;
    let b = (du1 * dw2 - du2 * dw1) / det;
    [a, b, w[0] - a * c[0][0] - b * c[0][1]]
}
