//! The extent of a point set along a direction (the least and greatest `u . v` over its
//! points), exactly and without visiting every point: a tree of boxes over the points,
//! searched branch and bound. psi asks it for thousands of directions per pair (whether
//! two parts' shadows lie apart), where a scan of every vertex was a tenth of the analysis
//! on AS1.
//!
//! Exactness: a box's bound is `u . c` for the corner `c` that takes each coordinate's
//! extreme by the sign of `u`. Each product `u_k c_k` is at least `u_k v_k` for every point
//! in the box, and floating-point addition is monotone, so the bound computed in the same
//! order is at least every point's computed `u . v`: a pruned box cannot hold the extreme,
//! and the answer equals the scan's to the bit.

use crate::mesh::V3;

/// Points in a leaf.
const LEAF: usize = 16;

#[derive(Clone, Debug)]
pub struct Extent {
    /// Points reordered so that each node's points are one run.
    points: Vec<V3>,
    /// Nodes in depth-first order: box, run of points, and the index of the second child
    /// (0 for a leaf; the first child follows its parent).
    nodes: Vec<Node>,
}

#[derive(Clone, Debug)]
struct Node {
    lo: V3,
    hi: V3,
    start: usize,
    end: usize,
    second: usize,
}

impl Extent {
    pub fn new(points: &[V3]) -> Extent {
        let mut e = Extent {
            points: points.to_vec(),
            nodes: vec![],
        };
        if !points.is_empty() {
            e.build(0, points.len());
        }
        e
    }

    /// Builds the node of `points[start..end]` and its subtree; returns its index.
    fn build(&mut self, start: usize, end: usize) -> usize {
        let (lo, hi) = bounds(&self.points[start..end]);
        let at = self.nodes.len();
        self.nodes.push(Node {
            lo,
            hi,
            start,
            end,
            second: 0,
        });
        if end - start > LEAF {
            let axis = (hi - lo).imax();
            let mid = start + (end - start) / 2;
            self.points[start..end]
                .select_nth_unstable_by(mid - start, |a, b| a[axis].total_cmp(&b[axis]));
            self.build(start, mid);
            let second = self.build(mid, end);
            self.nodes[at].second = second;
        }
        at
    }

    /// The least and greatest `u . v` over the points (infinite for no points), equal to a
    /// scan of every point.
    pub fn along(&self, u: &V3) -> (f64, V3, f64, V3) {
        let (lo, at_lo) = self.extreme(&-u);
        let (hi, at_hi) = self.extreme(u);
        (-lo, at_lo, hi, at_hi)
    }

    /// The greatest `u . v` over the points and a point that has it.
    fn extreme(&self, u: &V3) -> (f64, V3) {
        let mut best = (f64::NEG_INFINITY, V3::zeros());
        let mut stack = vec![];
        if !self.nodes.is_empty() {
            stack.push(0);
        }
        while let Some(k) = stack.pop() {
            let n = &self.nodes[k];
            let corner = V3::new(
                if u.x >= 0.0 { n.hi.x } else { n.lo.x },
                if u.y >= 0.0 { n.hi.y } else { n.lo.y },
                if u.z >= 0.0 { n.hi.z } else { n.lo.z },
            );
            if dot(u, &corner) <= best.0 {
                continue;
            }
            if n.second == 0 {
                for v in &self.points[n.start..n.end] {
                    let x = dot(u, v);
                    if x > best.0 {
                        best = (x, *v);
                    }
                }
            } else {
                // The child nearer the direction first, so the other is pruned more often.
                let (first, second) = (k + 1, n.second);
                let toward = |c: usize| {
                    let c = &self.nodes[c];
                    dot(u, &(c.lo + c.hi))
                };
                if toward(first) >= toward(second) {
                    stack.extend([second, first]);
                } else {
                    stack.extend([first, second]);
                }
            }
        }
        best
    }
}

/// `u . v` in one fixed order, the same for points and box corners (see the module doc).
fn dot(u: &V3, v: &V3) -> f64 {
    u.x * v.x + u.y * v.y + u.z * v.z
}

fn bounds(points: &[V3]) -> (V3, V3) {
    points.iter().fold(
        (V3::repeat(f64::INFINITY), V3::repeat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.inf(p), hi.sup(p)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tree's extents equal a scan's, to the bit, over random clouds and directions
    /// (coordinates at assembly scale, some points repeated).
    #[test]
    fn extents_equal_a_scan() {
        let mut seed = 11u64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for n in [0, 1, 5, 17, 300, 4000] {
            let mut points: Vec<V3> = (0..n)
                .map(|_| V3::new(next() * 200.0 + 900.0, next() * 30.0, next() * 0.1))
                .collect();
            points.extend(points.clone().into_iter().take(n / 3));
            let e = Extent::new(&points);
            for _ in 0..200 {
                let u = V3::new(next(), next(), next());
                let scan = points
                    .iter()
                    .map(|v| dot(&u, v))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                        (lo.min(x), hi.max(x))
                    });
                let (lo, at_lo, hi, at_hi) = e.along(&u);
                assert_eq!((lo, hi), scan, "{n} points along {u:?}");
                if n > 0 {
                    assert_eq!((dot(&u, &at_lo), dot(&u, &at_hi)), scan);
                }
            }
        }
    }
}
