//! Tool reach: whether a tool's envelope (`reach:` in a tool, docs/model.md), placed at a
//! part for an action along a direction, is free of the other parts.
//!
//! Placement. For an action on part i that pulls it along `d` (the tool approaches along
//! `-d`), the envelope's axis is parallel to `d` through the centroid of i's outline seen
//! along `d` (the area centroid of the convex hull of its vertices projected on the plane
//! across `d`: the same point whatever the placement). Its tip is at i's face towards the
//! tool (the plane through i's farthest vertex along `d`), and it extends `length` away
//! from i along `d`. A cylinder is round about the axis; a box has its `width` across the
//! outline's narrowest extent (where parallel fingers close) and its `depth` across the
//! other way. The tool moves along its own axis, so the last `length` of its travel sweeps
//! exactly this volume; where the robot carries it from before that is not modelled.
//!
//! A part is in the way when it comes into the envelope by more than the contact tolerance
//! (the envelope is tested shrunk by the tolerance on every side, as psi counts gaps and
//! interferences below it as touching): when one of its triangles meets the shrunk
//! envelope (parry's f32 intersection test in a frame at the envelope's tip, so the
//! numbers stay small wherever the product sits), or when the envelope lies wholly inside
//! it (ray parity in f64). The part acted on is never in its own way.

use crate::mesh::{Mesh, V3};
use crate::orient::Parity;
use crate::psi::Solid;
use dsm_frontend::model::Envelope;
use parry3d::math::{Isometry, Point, Vector};
use parry3d::shape::{Cuboid, Cylinder, Triangle};

/// An envelope placed for one action: a frame at its tip and its extent in that frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placed {
    /// On the axis, at the part's face towards the tool.
    pub tip: V3,
    /// Along the axis, away from the part (the pull direction).
    pub axis: V3,
    /// Across the axis: the box's `width` lies along `across`, its `depth` along `axis x across`.
    pub across: V3,
    pub envelope: Envelope,
}

impl Placed {
    fn other(&self) -> V3 {
        self.axis.cross(&self.across)
    }

    /// A point in the envelope's frame: (along `across`, along the axis, along the third).
    fn local(&self, p: &V3) -> V3 {
        let r = p - self.tip;
        V3::new(r.dot(&self.across), r.dot(&self.axis), r.dot(&self.other()))
    }
}

/// The envelope placed for an action on a part (its mesh in the product frame) pulled
/// along `d`.
pub fn place(part: &Mesh, d: &V3, envelope: Envelope) -> Placed {
    let axis = d.normalize();
    let u = axis
        .cross(&if axis.x.abs() < 0.9 { V3::x() } else { V3::y() })
        .normalize();
    let w = axis.cross(&u);
    let outline = crate::hull::convex_hull(
        part.vertices
            .iter()
            .map(|p| (p.dot(&u), p.dot(&w)))
            .collect(),
    );
    let (cu, cw) = centroid(&outline);
    let top = part
        .vertices
        .iter()
        .map(|p| p.dot(&axis))
        .fold(f64::NEG_INFINITY, f64::max);
    let top = if top.is_finite() { top } else { 0.0 };
    // The narrowest extent of the outline: across one of its edges (rotating calipers).
    let across = narrowest(&outline)
        .map(|(a, b)| (u * a + w * b).normalize())
        .unwrap_or(u);
    Placed {
        tip: u * cu + w * cw + axis * top,
        axis,
        across,
        envelope,
    }
}

/// The parts other than `part` that are in the way of `envelope` placed for an action on
/// `part` along `d`, ascending; `tolerance` is the contact tolerance (mm).
pub fn obstacles(
    solids: &[Solid],
    part: usize,
    d: &V3,
    envelope: Envelope,
    tolerance: f64,
) -> Vec<usize> {
    let Some(acted) = solids.get(part) else {
        return vec![];
    };
    let placed = place(&acted.mesh, d, envelope);
    (0..solids.len())
        .filter(|&j| j != part && in_the_way(&placed, &solids[j].mesh, tolerance))
        .collect()
}

/// Whether a mesh comes into the placed envelope by more than `tolerance`.
pub fn in_the_way(placed: &Placed, mesh: &Mesh, tolerance: f64) -> bool {
    let length = placed.envelope.length_mm();
    // The envelope shrunk by the tolerance, as half extents across and along its axis.
    let (half_a, half_b) = match placed.envelope {
        Envelope::Cylinder { diameter_mm, .. } => {
            let r = shrink(diameter_mm / 2.0, tolerance);
            (r, r)
        }
        Envelope::Box {
            width_mm, depth_mm, ..
        } => (
            shrink(width_mm / 2.0, tolerance),
            shrink(depth_mm / 2.0, tolerance),
        ),
    };
    let (lo, hi) = (tolerance.min(length / 2.0), length);
    if hi <= lo {
        return false;
    }
    let mid = (lo + hi) / 2.0;
    let half_len = (hi - lo) / 2.0;
    let local: Vec<V3> = mesh.vertices.iter().map(|p| placed.local(p)).collect();
    let outside = |pts: &[V3]| {
        let beyond = |f: &dyn Fn(&V3) -> bool| pts.iter().all(f);
        beyond(&|p| p.x > half_a)
            || beyond(&|p| p.x < -half_a)
            || beyond(&|p| p.z > half_b)
            || beyond(&|p| p.z < -half_b)
            || beyond(&|p| p.y > hi)
            || beyond(&|p| p.y < lo)
    };
    if local.is_empty() || outside(&local) {
        return false;
    }
    let at = Isometry::translation(0.0, mid as f32, 0.0);
    let f = |p: &V3| Point::new(p.x as f32, p.y as f32, p.z as f32);
    let cylinder = Cylinder::new(half_len as f32, half_a as f32);
    let cuboid = Cuboid::new(Vector::new(half_a as f32, half_len as f32, half_b as f32));
    let id = Isometry::identity();
    let hit = mesh.triangles.iter().any(|t| {
        let corners = t.map(|k| local[k as usize]);
        if outside(&corners) {
            return false;
        }
        let tri = Triangle::new(f(&corners[0]), f(&corners[1]), f(&corners[2]));
        // An unsupported pair would be a parry gap: count it as in the way.
        match placed.envelope {
            Envelope::Cylinder { .. } => {
                parry3d::query::intersection_test(&at, &cylinder, &id, &tri).unwrap_or(true)
            }
            Envelope::Box { .. } => {
                parry3d::query::intersection_test(&at, &cuboid, &id, &tri).unwrap_or(true)
            }
        }
    });
    if hit {
        return true;
    }
    // No surface crosses it: the envelope is wholly inside the mesh or wholly outside.
    let centre = placed.tip + placed.axis * mid;
    let (mlo, mhi) = mesh.aabb();
    let within = (0..3).all(|k| centre[k] >= mlo[k] && centre[k] <= mhi[k]);
    within && Parity::new(mesh).inside(&centre)
}

/// A half extent less the tolerance, never below half of itself.
fn shrink(half: f64, tolerance: f64) -> f64 {
    (half - tolerance).max(half / 2.0)
}

/// The area centroid of a convex polygon; the mean of its points when it has no area.
fn centroid(poly: &[(f64, f64)]) -> (f64, f64) {
    if poly.is_empty() {
        return (0.0, 0.0);
    }
    let (mut a, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for k in 0..poly.len() {
        let (p, q) = (poly[k], poly[(k + 1) % poly.len()]);
        let c = p.0 * q.1 - q.0 * p.1;
        a += c;
        cx += (p.0 + q.0) * c;
        cy += (p.1 + q.1) * c;
    }
    if a.abs() > 1e-12 {
        (cx / (3.0 * a), cy / (3.0 * a))
    } else {
        let n = poly.len() as f64;
        (
            poly.iter().map(|p| p.0).sum::<f64>() / n,
            poly.iter().map(|p| p.1).sum::<f64>() / n,
        )
    }
}

/// The in-plane direction across which a convex polygon is narrowest: the normal of the
/// edge with the least width (the first such edge on a tie).
fn narrowest(poly: &[(f64, f64)]) -> Option<(f64, f64)> {
    if poly.len() < 3 {
        return None;
    }
    (0..poly.len())
        .filter_map(|k| {
            let (p, q) = (poly[k], poly[(k + 1) % poly.len()]);
            let (ex, ey) = (q.0 - p.0, q.1 - p.1);
            let len = (ex * ex + ey * ey).sqrt();
            (len > 1e-12).then(|| {
                let n = (-ey / len, ex / len);
                let along = |r: &(f64, f64)| r.0 * n.0 + r.1 * n.1;
                let lo = poly.iter().map(along).fold(f64::INFINITY, f64::min);
                let hi = poly.iter().map(along).fold(f64::NEG_INFINITY, f64::max);
                (hi - lo, n)
            })
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, n)| n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A block with a square pocket of half-width 5 mm down to z = 6, a square head at its
    /// bottom; slim and wide cylinders along +z.
    fn pocket() -> (Mesh, Mesh) {
        let walls = crate::synthetic::holed_slab(
            [-20.0, -20.0, 6.0],
            [20.0, 20.0, 40.0],
            2,
            &[([-5.0, -5.0], [5.0, 5.0])],
        );
        let floor = Mesh::cuboid([-20.0, -20.0, 0.0], [20.0, 20.0, 6.0]);
        let head = Mesh::cuboid([-4.0, -4.0, 6.0], [4.0, 4.0, 10.0]);
        (Mesh::concat([walls, floor]), head)
    }

    #[test]
    fn a_slim_cylinder_fits_the_pocket_and_a_wide_one_does_not() {
        let (block, head) = pocket();
        let d = V3::z();
        let cyl = |diameter_mm| Envelope::Cylinder {
            diameter_mm,
            length_mm: 150.0,
        };
        let slim = place(&head, &d, cyl(6.0));
        assert!(
            (slim.tip - V3::new(0.0, 0.0, 10.0)).norm() < 1e-9,
            "{slim:?}"
        );
        assert!(!in_the_way(&slim, &block, 0.1));
        // Exactly the pocket's width touches it: within the tolerance, not in the way.
        assert!(!in_the_way(&place(&head, &d, cyl(10.0)), &block, 0.1));
        assert!(in_the_way(&place(&head, &d, cyl(14.0)), &block, 0.1));
        // A box across the pocket: 9 mm fits, 12 mm does not.
        let boxed = |width_mm| Envelope::Box {
            width_mm,
            depth_mm: 9.0,
            length_mm: 100.0,
        };
        assert!(!in_the_way(&place(&head, &d, boxed(9.0)), &block, 0.1));
        assert!(in_the_way(&place(&head, &d, boxed(12.0)), &block, 0.1));
    }

    #[test]
    fn an_envelope_wholly_inside_a_part_is_in_its_way() {
        let slab = Mesh::cuboid([-50.0, -50.0, 20.0], [50.0, 50.0, 200.0]);
        let head = Mesh::cuboid([-4.0, -4.0, 6.0], [4.0, 4.0, 10.0]);
        let e = Envelope::Cylinder {
            diameter_mm: 6.0,
            length_mm: 50.0,
        };
        let placed = place(&head, &V3::z(), e);
        assert!(in_the_way(&placed, &slab, 0.1));
        // A part beyond the envelope's length is not.
        let far = Mesh::cuboid([-50.0, -50.0, 70.0], [50.0, 50.0, 80.0]);
        assert!(!in_the_way(&placed, &far, 0.1));
    }

    #[test]
    fn the_verdicts_hold_in_any_placement() {
        let (block, head) = pocket();
        let envelopes = [
            (6.0, 9.0, false),
            (14.0, 9.0, true),
            (9.0, 9.0, false),
            (12.0, 9.0, true),
        ];
        for (k, angles) in [
            [31.0, -47.0, 112.0],
            [-170.0, 64.5, -3.0],
            [90.0, 0.0, 45.0],
        ]
        .into_iter()
        .enumerate()
        {
            let p = dsm_frontend::model::Placement {
                translation_mm: [1000.0, -730.0, 640.0 + k as f64],
                rotation_deg: angles,
            };
            let d = crate::mesh::rotation(&p) * V3::z();
            let (block, head) = (block.clone().placed(&p), head.clone().placed(&p));
            for (size, depth, blocked) in envelopes {
                for e in [
                    Envelope::Cylinder {
                        diameter_mm: size,
                        length_mm: 150.0,
                    },
                    Envelope::Box {
                        width_mm: size,
                        depth_mm: depth,
                        length_mm: 150.0,
                    },
                ] {
                    // A box as wide as the cylinder: 14 x 9 does not fit the 10 mm pocket.
                    let placed = place(&head, &d, e);
                    assert_eq!(
                        in_the_way(&placed, &block, 0.1),
                        blocked,
                        "{e:?} at {angles:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_box_lies_across_the_narrowest_extent() {
        let bar = Mesh::cuboid([-30.0, -5.0, 0.0], [30.0, 5.0, 4.0]);
        let p = place(
            &bar,
            &V3::z(),
            Envelope::Box {
                width_mm: 12.0,
                depth_mm: 70.0,
                length_mm: 40.0,
            },
        );
        assert!(p.across.y.abs() > 0.999, "{p:?}");
    }
}
