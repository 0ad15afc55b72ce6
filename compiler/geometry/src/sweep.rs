//! An exact, f64 decision of whether one triangle mesh, translated along a direction to
//! infinity, ever overlaps another: the referee for parry's f32 shape casts.
//!
//! parry's continuous collision works in f32 and with convergence tolerances; when a part
//! slides along a face it is in contact with (the gap is exactly the erosion tolerance)
//! at an angle the axes do not line up with, its cast can report an impact that is not
//! there. Those verdicts were false "blocked" directions. This test has no such failure:
//!
//! Looking along `d`, a point of A meets a point of B after a translation `t > 0` exactly
//! when both project to the same point of the plane normal to `d` and B's point lies
//! further along `d`. For two surfaces that means: some triangle of A and some triangle of
//! B overlap in projection with positive area, and somewhere in that overlap B's triangle
//! is ahead of A's. Depth along `d` is affine over each projected triangle, so the largest
//! lead of B over A in a (convex) overlap is at one of its corners. Triangles parallel to
//! `d` project to segments and are skipped: a closed surface crossed by a line always
//! crosses it at a triangle the line is not parallel to (see `collides`).

use crate::mesh::{Mesh, V3};

/// A triangle seen along the sweep direction: 2D corners (counter-clockwise) and the
/// depth along `d` as an affine function of the 2D position.
#[derive(Clone, Copy)]
struct Flat {
    corners: [[f64; 2]; 3],
    /// depth = plane[0] * u + plane[1] * v + plane[2]
    plane: [f64; 3],
    lo: [f64; 2],
    hi: [f64; 2],
    min_depth: f64,
    max_depth: f64,
    /// How far round-off can move a depth read off this triangle: depth is extrapolated
    /// across the projection, which is thin for a triangle nearly parallel to `d`.
    err: f64,
}

/// An orthonormal frame (u, v, d).
fn frame(d: &V3) -> (V3, V3) {
    let helper = if d.x.abs() < 0.6 { V3::x() } else { V3::y() };
    let u = d.cross(&helper).normalize();
    let v = d.cross(&u);
    (u, v)
}

fn flatten(m: &Mesh, d: &V3, u: &V3, v: &V3, area_eps: f64, scale: f64) -> Vec<Option<Flat>> {
    m.triangles
        .iter()
        .map(|t| {
            let p = t.map(|k| m.vertices[k as usize]);
            let mut c = p.map(|q| [q.dot(u), q.dot(v)]);
            let mut w = p.map(|q| q.dot(d));
            let area2 = (c[1][0] - c[0][0]) * (c[2][1] - c[0][1])
                - (c[2][0] - c[0][0]) * (c[1][1] - c[0][1]);
            if area2.abs() <= area_eps {
                return None;
            }
            if area2 < 0.0 {
                c.swap(1, 2);
                w.swap(1, 2);
            }
            let plane = depth_plane(&c, &w)?;
            let normal = (p[1] - p[0]).cross(&(p[2] - p[0]));
            let cos = (normal.dot(d) / normal.norm()).abs();
            let err = 1e-11 * scale / cos.max(1e-300);
            let lo = [
                c[0][0].min(c[1][0]).min(c[2][0]),
                c[0][1].min(c[1][1]).min(c[2][1]),
            ];
            let hi = [
                c[0][0].max(c[1][0]).max(c[2][0]),
                c[0][1].max(c[1][1]).max(c[2][1]),
            ];
            Some(Flat {
                corners: c,
                plane,
                lo,
                hi,
                min_depth: w[0].min(w[1]).min(w[2]),
                max_depth: w[0].max(w[1]).max(w[2]),
                err,
            })
        })
        .collect()
}

/// The affine depth function through three projected corners.
fn depth_plane(c: &[[f64; 2]; 3], w: &[f64; 3]) -> Option<[f64; 3]> {
    let (du1, dv1, dw1) = (c[1][0] - c[0][0], c[1][1] - c[0][1], w[1] - w[0]);
    let (du2, dv2, dw2) = (c[2][0] - c[0][0], c[2][1] - c[0][1], w[2] - w[0]);
    let det = du1 * dv2 - du2 * dv1;
    if det == 0.0 {
        return None;
    }
    let a = (dw1 * dv2 - dw2 * dv1) / det;
    let b = (du1 * dw2 - du2 * dw1) / det;
    Some([a, b, w[0] - a * c[0][0] - b * c[0][1]])
}

fn depth(f: &Flat, p: [f64; 2]) -> f64 {
    f.plane[0] * p[0] + f.plane[1] * p[1] + f.plane[2]
}

/// The convex overlap of two counter-clockwise triangles (Sutherland-Hodgman).
fn overlap(a: &[[f64; 2]; 3], b: &[[f64; 2]; 3]) -> Vec<[f64; 2]> {
    let mut poly: Vec<[f64; 2]> = a.to_vec();
    for k in 0..3 {
        let (p, q) = (b[k], b[(k + 1) % 3]);
        let side = |x: [f64; 2]| (q[0] - p[0]) * (x[1] - p[1]) - (q[1] - p[1]) * (x[0] - p[0]);
        let mut out = Vec::with_capacity(poly.len() + 2);
        for i in 0..poly.len() {
            let (s, e) = (poly[i], poly[(i + 1) % poly.len()]);
            let (ss, se) = (side(s), side(e));
            if ss >= 0.0 {
                out.push(s);
            }
            if (ss >= 0.0) != (se >= 0.0) {
                let t = ss / (ss - se);
                out.push([s[0] + t * (e[0] - s[0]), s[1] + t * (e[1] - s[1])]);
            }
        }
        poly = out;
        if poly.len() < 3 {
            return vec![];
        }
    }
    poly
}

fn polygon_area(p: &[[f64; 2]]) -> f64 {
    let n = p.len();
    (0..n)
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        / 2.0
}

/// Whether `a`, translated by `t * d` for some `t > 0`, overlaps `b` by more than `eps`
/// (a length: a lead of B over A, in mm, below which surfaces only touch) plus the
/// round-off bound of the two triangles involved (large only for triangles within a hair
/// of parallel to `d`, whose depth is extrapolated across a sliver). `d` is a unit
/// vector; `hint`, a point near where parry saw the impact, orders the search so that a
/// real impact is confirmed after a few triangle pairs.
///
/// Why skipping triangles parallel to `d` loses nothing: if A would penetrate B, some line
/// along `d` passes through A's interior and later through B's; nearby lines do too, and a
/// generic one among them crosses both surfaces at triangles it is not parallel to, A's
/// (on leaving A) behind B's (on entering B). That pair overlaps in projection around the
/// line, with B ahead.
pub fn collides(a: &Mesh, b: &Mesh, d: &V3, eps: f64, hint: Option<V3>) -> bool {
    let (u, v) = frame(d);
    let scale = a
        .vertices
        .iter()
        .chain(&b.vertices)
        .fold(0.0f64, |s, p| s.max(p.amax()))
        .max(1.0);
    // Projected areas below this are round-off of triangles parallel to d.
    let area_eps = scale * scale * 1e-13;
    let fa = flatten(a, d, &u, &v, area_eps, scale);
    let fb: Vec<Flat> = flatten(b, d, &u, &v, area_eps, scale)
        .into_iter()
        .flatten()
        .collect();
    if fb.is_empty() {
        return false;
    }
    let grid = Grid::new(&fb);
    let mut order: Vec<usize> = (0..fa.len()).filter(|&i| fa[i].is_some()).collect();
    if let Some(h) = hint {
        let centre = |i: usize| {
            let t = a.triangles[i];
            (a.vertices[t[0] as usize] + a.vertices[t[1] as usize] + a.vertices[t[2] as usize])
                / 3.0
        };
        order.sort_by(|&x, &y| (centre(x) - h).norm().total_cmp(&(centre(y) - h).norm()));
    }
    let min_area = eps * eps * 1e-6;
    let mut seen = vec![u32::MAX; fb.len()];
    for (stamp, &i) in order.iter().enumerate() {
        let Some(ta) = &fa[i] else { continue };
        for &j in grid.candidates(ta.lo, ta.hi) {
            if seen[j] == stamp as u32 {
                continue;
            }
            seen[j] = stamp as u32;
            let tb = &fb[j];
            if tb.max_depth <= ta.min_depth + eps
                || tb.hi[0] < ta.lo[0]
                || tb.lo[0] > ta.hi[0]
                || tb.hi[1] < ta.lo[1]
                || tb.lo[1] > ta.hi[1]
            {
                continue;
            }
            let poly = overlap(&ta.corners, &tb.corners);
            if poly.len() < 3 || polygon_area(&poly) <= min_area {
                continue;
            }
            // A lead within round-off of either triangle's depth is touching, not overlap.
            let margin = eps + ta.err + tb.err;
            if poly.iter().any(|&p| depth(tb, p) - depth(ta, p) > margin) {
                return true;
            }
        }
    }
    false
}

/// A uniform grid over B's projected triangles, so each of A's triangles meets only the
/// few of B's that can overlap it.
struct Grid {
    lo: [f64; 2],
    cell: [f64; 2],
    dims: [usize; 2],
    cells: Vec<Vec<usize>>,
}

impl Grid {
    fn new(tris: &[Flat]) -> Grid {
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for t in tris {
            for k in 0..2 {
                lo[k] = lo[k].min(t.lo[k]);
                hi[k] = hi[k].max(t.hi[k]);
            }
        }
        let side = (tris.len() as f64).sqrt().ceil().clamp(1.0, 256.0) as usize;
        let dims = [side, side];
        let cell = [
            ((hi[0] - lo[0]) / side as f64).max(1e-12),
            ((hi[1] - lo[1]) / side as f64).max(1e-12),
        ];
        let mut g = Grid {
            lo,
            cell,
            dims,
            cells: vec![vec![]; side * side],
        };
        for (i, t) in tris.iter().enumerate() {
            let (x0, x1, y0, y1) = g.range(t.lo, t.hi);
            for x in x0..=x1 {
                for y in y0..=y1 {
                    g.cells[y * dims[0] + x].push(i);
                }
            }
        }
        g
    }

    fn index(&self, k: usize, x: f64) -> usize {
        (((x - self.lo[k]) / self.cell[k]).floor().max(0.0) as usize).min(self.dims[k] - 1)
    }

    fn range(&self, lo: [f64; 2], hi: [f64; 2]) -> (usize, usize, usize, usize) {
        (
            self.index(0, lo[0]),
            self.index(0, hi[0]),
            self.index(1, lo[1]),
            self.index(1, hi[1]),
        )
    }

    fn candidates(&self, lo: [f64; 2], hi: [f64; 2]) -> impl Iterator<Item = &usize> + '_ {
        let (x0, x1, y0, y1) = self.range(lo, hi);
        (y0..=y1).flat_map(move |y| (x0..=x1).flat_map(move |x| &self.cells[y * self.dims[0] + x]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::rotation;
    use dsm_frontend::model::Placement;

    fn turned(m: Mesh, deg: [f64; 3]) -> Mesh {
        m.placed(&Placement {
            translation_mm: [870.0, -640.0, 1130.0],
            rotation_deg: deg,
        })
    }

    #[test]
    fn a_box_sliding_past_another_at_a_gap_is_free_at_any_angle() {
        for deg in [
            [0.0; 3],
            [0.0, 0.0, 1.0],
            [31.0, -47.0, 112.0],
            [0.0, 0.0, 0.01],
        ] {
            let r = rotation(&Placement {
                translation_mm: [0.0; 3],
                rotation_deg: deg,
            });
            let fixed = turned(Mesh::cuboid([0.0; 3], [20.0, 20.0, 60.0]), deg);
            let moving = turned(Mesh::cuboid([20.1, 0.0, 0.0], [40.0, 20.0, 60.0]), deg);
            for d in [V3::z(), -V3::z(), V3::y(), -V3::y(), V3::x()] {
                assert!(
                    !collides(&moving, &fixed, &(r * d), 1e-9, None),
                    "{deg:?} {d:?}"
                );
            }
            // Into the fixed box, and slightly into it while sliding: blocked.
            assert!(collides(&moving, &fixed, &(r * -V3::x()), 1e-9, None));
            let slant = (V3::z() - V3::x() * 0.01).normalize();
            assert!(collides(&moving, &fixed, &(r * slant), 1e-9, None));
        }
    }

    #[test]
    fn a_ring_around_a_rod_leaves_along_the_rod_only() {
        // A square frame around a square rod, 0.05 clearance: free along the rod's axis.
        let rod = Mesh::cuboid([-1.0, -1.0, -10.0], [1.0, 1.0, 10.0]);
        let ring = Mesh::concat([
            Mesh::cuboid([-3.0, -3.0, -1.0], [-1.05, 3.0, 1.0]),
            Mesh::cuboid([1.05, -3.0, -1.0], [3.0, 3.0, 1.0]),
            Mesh::cuboid([-1.05, -3.0, -1.0], [1.05, -1.05, 1.0]),
            Mesh::cuboid([-1.05, 1.05, -1.0], [1.05, 3.0, 1.0]),
        ]);
        let deg = [12.0, 71.0, -33.0];
        let r = rotation(&Placement {
            translation_mm: [0.0; 3],
            rotation_deg: deg,
        });
        let (rod, ring) = (turned(rod, deg), turned(ring, deg));
        assert!(!collides(&ring, &rod, &(r * V3::z()), 1e-9, None));
        assert!(!collides(&ring, &rod, &(r * -V3::z()), 1e-9, None));
        assert!(collides(&ring, &rod, &(r * V3::x()), 1e-9, None));
        let off = (V3::z() + V3::y() * 0.01).normalize();
        assert!(collides(&ring, &rod, &(r * off), 1e-9, None));
    }
}

/// Whether the surfaces of `a` (translated by `offset`) and `b` cross: some pair of
/// triangles properly intersects, each reaching more than `eps` through the other's plane.
/// Touching and coplanar faces do not count, so an overlap bounded only by coplanar faces
/// (a box pushed straight into its neighbour) is not seen: callers use it to confirm
/// parry's static overlap reports - which in f32 can call eroded parts a tolerance apart
/// overlapping - and fall back to a sound test when it does not confirm.
pub fn surfaces_cross(a: &Mesh, offset: &V3, b: &Mesh, eps: f64) -> bool {
    surfaces_cross_indexed(a, offset, b, &Indexed::new(b), eps)
}

/// A mesh's triangles on a 3D grid, built once and reused for every overlap test against
/// it (psi asks one per confirmed impact).
pub struct Indexed {
    boxes: Vec<(V3, V3)>,
    grid: Grid3,
}

impl Indexed {
    pub fn new(mesh: &Mesh) -> Indexed {
        let boxes: Vec<(V3, V3)> = mesh
            .triangles
            .iter()
            .map(|t| bounds(&t.map(|k| mesh.vertices[k as usize])))
            .collect();
        let grid = Grid3::new(&boxes);
        Indexed { boxes, grid }
    }
}

/// [`surfaces_cross`] against a mesh indexed beforehand (`index` is `Indexed::new(b)`).
pub fn surfaces_cross_indexed(a: &Mesh, offset: &V3, b: &Mesh, index: &Indexed, eps: f64) -> bool {
    let tri = |m: &Mesh, t: &[u32; 3], o: &V3| t.map(|k| m.vertices[k as usize] + o);
    let mut seen = vec![u32::MAX; index.boxes.len()];
    for (stamp, ta) in a.triangles.iter().enumerate() {
        let pa = tri(a, ta, offset);
        let (lo, hi) = bounds(&pa);
        for &j in index.grid.candidates(&lo, &hi) {
            if seen[j] == stamp as u32 {
                continue;
            }
            seen[j] = stamp as u32;
            let (blo, bhi) = index.boxes[j];
            if (0..3).any(|k| bhi[k] < lo[k] - eps || blo[k] > hi[k] + eps) {
                continue;
            }
            if triangles_cross(&pa, &tri(b, &b.triangles[j], &V3::zeros()), eps) {
                return true;
            }
        }
    }
    false
}

pub(crate) fn bounds(p: &[V3; 3]) -> (V3, V3) {
    (p[0].inf(&p[1]).inf(&p[2]), p[0].sup(&p[1]).sup(&p[2]))
}

/// The interval where triangle `p` (signed plane distances `d`) meets the other plane's
/// line, as positions along `dir`; `None` unless it straddles the plane by more than eps.
fn straddle(p: &[V3; 3], d: [f64; 3], dir: &V3, eps: f64) -> Option<(f64, f64)> {
    let (min, max) = (d[0].min(d[1]).min(d[2]), d[0].max(d[1]).max(d[2]));
    if min > -eps || max < eps {
        return None;
    }
    let mut ts = vec![];
    for k in 0..3 {
        let (i, j) = (k, (k + 1) % 3);
        if (d[i] > 0.0) != (d[j] > 0.0) {
            let s = d[i] / (d[i] - d[j]);
            ts.push((p[i] + (p[j] - p[i]) * s).dot(dir));
        }
        if d[i] == 0.0 {
            ts.push(p[i].dot(dir));
        }
    }
    let lo = ts.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = ts.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (lo <= hi).then_some((lo, hi))
}

/// Möller's test, strict: both triangles pass through the other's plane by more than
/// `eps`, and their segments on the planes' common line overlap by more than `eps`.
fn triangles_cross(a: &[V3; 3], b: &[V3; 3], eps: f64) -> bool {
    let (Some(na), Some(nb)) = (
        (a[1] - a[0]).cross(&(a[2] - a[0])).try_normalize(1e-300),
        (b[1] - b[0]).cross(&(b[2] - b[0])).try_normalize(1e-300),
    ) else {
        return false;
    };
    let db = b.map(|p| (p - a[0]).dot(&na));
    let da = a.map(|p| (p - b[0]).dot(&nb));
    let Some(dir) = na.cross(&nb).try_normalize(1e-12) else {
        return false; // parallel or coplanar: touching at most
    };
    let (Some(ia), Some(ib)) = (straddle(a, da, &dir, eps), straddle(b, db, &dir, eps)) else {
        return false;
    };
    ia.0.max(ib.0) + eps < ia.1.min(ib.1)
}

/// A uniform 3D grid over triangle boxes.
pub(crate) struct Grid3 {
    lo: V3,
    cell: V3,
    dims: [usize; 3],
    cells: Vec<Vec<usize>>,
}

impl Grid3 {
    pub(crate) fn new(boxes: &[(V3, V3)]) -> Grid3 {
        let lo = boxes
            .iter()
            .fold(V3::repeat(f64::INFINITY), |a, b| a.inf(&b.0));
        let hi = boxes
            .iter()
            .fold(V3::repeat(f64::NEG_INFINITY), |a, b| a.sup(&b.1));
        let side = (boxes.len() as f64).cbrt().ceil().clamp(1.0, 64.0) as usize;
        let dims = [side; 3];
        let cell = if boxes.is_empty() {
            V3::repeat(1.0)
        } else {
            (hi - lo).map(|x| (x / side as f64).max(1e-12))
        };
        let mut g = Grid3 {
            lo: if boxes.is_empty() { V3::zeros() } else { lo },
            cell,
            dims,
            cells: vec![vec![]; side * side * side],
        };
        for (i, (a, b)) in boxes.iter().enumerate() {
            let (r0, r1) = (g.index(a), g.index(b));
            for x in r0[0]..=r1[0] {
                for y in r0[1]..=r1[1] {
                    for z in r0[2]..=r1[2] {
                        let c = g.flat([x, y, z]);
                        g.cells[c].push(i);
                    }
                }
            }
        }
        g
    }

    fn index(&self, p: &V3) -> [usize; 3] {
        [0, 1, 2].map(|k| {
            (((p[k] - self.lo[k]) / self.cell[k]).floor().max(0.0) as usize).min(self.dims[k] - 1)
        })
    }

    fn flat(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    pub(crate) fn candidates<'g>(
        &'g self,
        lo: &V3,
        hi: &V3,
    ) -> impl Iterator<Item = &'g usize> + 'g {
        let (r0, r1) = (self.index(lo), self.index(hi));
        (r0[2]..=r1[2]).flat_map(move |z| {
            (r0[1]..=r1[1]).flat_map(move |y| {
                (r0[0]..=r1[0]).flat_map(move |x| &self.cells[self.flat([x, y, z])])
            })
        })
    }
}

#[cfg(test)]
mod cross_tests {
    use super::*;

    #[test]
    fn crossing_touching_and_apart() {
        let a = Mesh::cuboid([0.0; 3], [10.0, 10.0, 10.0]);
        let b = Mesh::cuboid([5.0, 5.0, 5.0], [15.0, 15.0, 15.0]);
        assert!(surfaces_cross(&a, &V3::zeros(), &b, 1e-9));
        // Face to face, and a hair apart: not crossing.
        let c = Mesh::cuboid([10.0, 0.0, 0.0], [20.0, 10.0, 10.0]);
        assert!(!surfaces_cross(&a, &V3::zeros(), &c, 1e-9));
        assert!(!surfaces_cross(&a, &V3::new(-0.1, 0.0, 0.0), &c, 1e-9));
        // Pushed 0.1 into it, offset sideways so no faces are coplanar: crossing.
        assert!(surfaces_cross(&a, &V3::new(0.1, 0.3, 0.2), &c, 1e-9));
        // Pushed straight in, the overlap is bounded by coplanar faces only: the strict
        // test sees touching (callers fall back to the exact sweep or the depth check).
        assert!(!surfaces_cross(&a, &V3::new(0.1, 0.0, 0.0), &c, 1e-9));
    }
}
