//! Welding a tessellation's positions: the merge truck-meshalgo's `put_together_same_attrs`
//! does, in linear time.
//!
//! truck triangulates each face of a B-rep apart, so a vertex on an edge is written once
//! per face. Its merge joins points closer than a tolerance (measured in the bounding box
//! normalised to [-1, 1] per axis) into components and replaces each by the member nearest
//! their centroid. It inserts every point into the 27 grid cells around it and compares
//! every pair of a cell, which on AS1 at the default chord was half of the tessellation
//! time. Here each point goes into its own cell (twice the tolerance wide) once and looks
//! into the 27 around it, which finds the same pairs; components come from a union-find.
//! The components are truck's; the member chosen may differ where members are about equally
//! near the centroid (truck sums and breaks ties in its search order, this in index order):
//! the two choices are then within the weld tolerance of each other. A unit test keeps
//! truck as the oracle on every shell of the STEP fixtures: the same triangles, positions
//! within 1e-12 mm.

use std::collections::HashMap;

/// For each position, the index of the position that stands for it after welding at `tol`
/// (relative to the bounding box, as truck's merge takes it).
pub fn representatives(positions: &[[f64; 3]], tol: f64) -> Vec<usize> {
    let normalised = normalise(positions);
    let mut sets = UnionFind::new(positions.len());
    // Cells twice the tolerance wide: two points closer than it are in neighbouring cells
    // however the divisions round.
    let cell = |p: &[f64; 3]| p.map(|x| (x / (2.0 * tol)).floor() as i64);
    let mut grid: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    for (i, p) in normalised.iter().enumerate() {
        grid.entry(cell(p)).or_default().push(i);
    }
    for (i, p) in normalised.iter().enumerate() {
        let [x, y, z] = cell(p);
        for key in neighbourhood(x, y, z) {
            for &j in grid.get(&key).map_or(&[][..], Vec::as_slice) {
                if j > i && distance2(p, &normalised[j]) < tol * tol {
                    sets.union(i, j);
                }
            }
        }
    }
    nearest_to_centroids(&normalised, &mut sets)
}

/// Positions in truck's frame for the merge: centred on the bounding box and divided by its
/// half-extent per axis (extents below 1 count as 1), with truck's own arithmetic.
fn normalise(positions: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let centre: [f64; 3] = std::array::from_fn(|k| lo[k] + (hi[k] - lo[k]) / 2.0);
    let extent: [f64; 3] = std::array::from_fn(|k| f64::max((hi[k] - lo[k]).abs(), 1.0));
    positions
        .iter()
        .map(|p| std::array::from_fn(|k| 2.0 * ((p[k] - centre[k]) / extent[k])))
        .collect()
}

fn neighbourhood(x: i64, y: i64, z: i64) -> impl Iterator<Item = [i64; 3]> {
    (-1..=1).flat_map(move |dx| {
        (-1..=1).flat_map(move |dy| (-1..=1).map(move |dz| [x + dx, y + dy, z + dz]))
    })
}

fn distance2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]) * (a[k] - b[k])).sum()
}

/// Each component's member nearest the centroid of its members (the first such in index
/// order, as truck's merge, whose components start at their smallest index).
fn nearest_to_centroids(points: &[[f64; 3]], sets: &mut UnionFind) -> Vec<usize> {
    let n = points.len();
    let mut members: Vec<Vec<usize>> = vec![vec![]; n];
    for i in 0..n {
        let root = sets.find(i);
        members[root].push(i);
    }
    let mut out = vec![0; n];
    for component in members.iter().filter(|m| !m.is_empty()) {
        let sum = component.iter().fold([0.0; 3], |s, &j| {
            std::array::from_fn(|k| s[k] + points[j][k])
        });
        let centre = sum.map(|s| s / component.len() as f64);
        let (mut best, mut at) = (f64::INFINITY, component[0]);
        for &i in component {
            let d = distance2(&points[i], &centre);
            if d < best {
                (best, at) = (d, i);
            }
        }
        for &i in component {
            out[i] = at;
        }
    }
    out
}

/// Disjoint sets with path halving; the smaller index becomes the root, so roots and the
/// order of members do not depend on the order of unions.
struct UnionFind {
    parent: Vec<usize>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n).collect(),
        }
    }

    fn find(&mut self, mut i: usize) -> usize {
        while self.parent[i] != i {
            self.parent[i] = self.parent[self.parent[i]];
            i = self.parent[i];
        }
        i
    }

    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.parent[hi] = lo;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_points_merge_into_the_one_nearest_their_centroid() {
        let p = [
            [0.0, 0.0, 0.0],
            [10.0, 0.0, 0.0],
            [1e-7, 0.0, 0.0],
            [10.0, 10.0, 0.0],
            [5e-8, 0.0, 0.0],
        ];
        // 0, 2 and 4 form one component (the chain 0-4-2); 4 is nearest their centroid.
        assert_eq!(representatives(&p, 1e-6), [4, 1, 4, 3, 4]);
    }

    /// Every pair closer than the tolerance, by brute force, against the grid: clusters of
    /// points jittered around grid-cell corners, where a pair straddles cells.
    #[test]
    fn the_grid_finds_every_close_pair() {
        let tol = 1e-3;
        let mut seed = 7u64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut p = vec![[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]];
        for c in 0..200 {
            let corner = [c as f64 * tol * 0.5, (c % 7) as f64 * tol, 0.0];
            for _ in 0..3 {
                p.push(corner.map(|x| x + (next() - 0.5) * tol));
            }
        }
        let q = normalise(&p);
        let mut sets = UnionFind::new(p.len());
        for i in 0..p.len() {
            for j in i + 1..p.len() {
                if distance2(&q[i], &q[j]) < tol * tol {
                    sets.union(i, j);
                }
            }
        }
        assert_eq!(
            representatives(&p, tol),
            nearest_to_centroids(&q, &mut sets)
        );
    }
}
