//! The set of directions psi is evaluated on: the six axes, directions derived from the
//! geometry (cylinder axes, contact normals), and a near-uniform Fibonacci sampling.
//!
//! Free sets of real assemblies are often measure zero - a peg in a hole leaves along its
//! axis only - and a plain sampling misses them; the derived directions catch them.

use crate::mesh::V3;
use serde::{Deserialize, Serialize};

/// Where a direction came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Origin {
    Axis,
    /// The axis of a cylindrical feature (primitive, or detected on a mesh).
    Feature,
    /// The normal of a contact face between two parts.
    Contact,
    /// Along two planar contacts of one part at once (the cross product of their normals):
    /// the one way a part in a slot or a corner can slide, a free set of measure zero.
    Slide,
    Sampled,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Directions {
    pub vectors: Vec<[f64; 3]>,
    pub origins: Vec<Origin>,
}

/// Two directions closer than this (radians) are one.
const SAME: f64 = 1e-3;

pub const AXIS_NAMES: [&str; 6] = ["+x", "-x", "+y", "-y", "+z", "-z"];

impl Directions {
    /// Axes first (indices 0-5 are +x, -x, +y, -y, +z, -z), then `derived` (both signs, in
    /// a canonical order), then about `sampled` Fibonacci points; near-duplicates are
    /// dropped. The set is symmetric: direction `k ^ 1` is exactly `-d_k` (see
    /// [`Directions::opposite`]), so psi_ji(-d) can be read off psi_ij(d).
    pub fn build(derived: &[(V3, Origin)], sampled: usize) -> Directions {
        let mut d = Directions::default();
        for k in 0..3 {
            let mut v = [0.0; 3];
            v[k] = 1.0;
            d.push_pair(V3::from(v), Origin::Axis);
        }
        // One representative per line (first non-zero coordinate positive), so `n` and
        // `-n` are one entry, in a canonical order that does not depend on the order pairs
        // were analysed in.
        let mut extra: Vec<(V3, Origin)> = derived
            .iter()
            .filter_map(|(v, o)| v.try_normalize(1e-12).map(|n| (representative(n), *o)))
            .collect();
        extra.sort_by(|a, b| {
            (a.1 as u8)
                .cmp(&(b.1 as u8))
                .then(key(&a.0).cmp(&key(&b.0)))
        });
        for (v, o) in extra {
            d.push_pair(v, o);
        }
        // The upper half of a Fibonacci sphere of `sampled` points, with their antipodes.
        for v in fibonacci(sampled).into_iter().filter(|v| v.z > 0.0) {
            d.push_pair(v, Origin::Sampled);
        }
        d
    }

    /// Adds `v` and `-v` (at indices 2m and 2m + 1) unless `v` is already (nearly) there;
    /// the set being symmetric, `-v` then is too.
    fn push_pair(&mut self, v: V3, o: Origin) {
        let cos = SAME.cos();
        if self.vectors.iter().any(|w| V3::from(*w).dot(&v) > cos) {
            return;
        }
        for w in [v, -v] {
            self.vectors.push([w.x, w.y, w.z]);
            self.origins.push(o);
        }
    }

    /// The index of `-d_k`.
    pub fn opposite(&self, k: usize) -> usize {
        k ^ 1
    }

    /// Whether every direction's opposite is in the set at `k ^ 1` (true of every set
    /// [`Directions::build`] makes; checked on sets read from a cache).
    pub fn is_symmetric(&self) -> bool {
        self.vectors.len() == self.origins.len()
            && self.vectors.len().is_multiple_of(2)
            && self
                .vectors
                .chunks(2)
                .all(|p| p[0][0] == -p[1][0] && p[0][1] == -p[1][1] && p[0][2] == -p[1][2])
    }

    pub fn len(&self) -> usize {
        self.vectors.len()
    }

    pub fn is_empty(&self) -> bool {
        self.vectors.is_empty()
    }

    pub fn get(&self, k: usize) -> V3 {
        V3::from(self.vectors[k])
    }

    /// The axis name of direction `k`, if it is one.
    pub fn name(&self, k: usize) -> Option<&'static str> {
        AXIS_NAMES.get(k).copied()
    }

    /// Spherical coordinates (theta from +z, phi from +x in the xy plane), in degrees.
    pub fn spherical(&self, k: usize) -> (f64, f64) {
        let v = self.get(k);
        let theta = v.z.clamp(-1.0, 1.0).acos().to_degrees();
        let phi = v.y.atan2(v.x).to_degrees().rem_euclid(360.0);
        (theta, phi)
    }
}

/// `v` or `-v`, whichever has its first non-zero coordinate positive.
fn representative(v: V3) -> V3 {
    let first = [v.x, v.y, v.z]
        .into_iter()
        .find(|c| c.abs() > 1e-12)
        .unwrap_or(0.0);
    if first < 0.0 { -v } else { v }
}

fn key(v: &V3) -> (i64, i64, i64) {
    let q = |x: f64| (x * 1e9).round() as i64;
    (q(v.x), q(v.y), q(v.z))
}

/// `n` near-uniform points on the unit sphere (the golden-angle spiral).
pub fn fibonacci(n: usize) -> Vec<V3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let a = golden * i as f64;
            V3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_come_first_and_duplicates_are_dropped() {
        let d = Directions::build(
            &[
                (V3::new(0.0, 0.0, 2.0), Origin::Feature),
                (V3::new(1.0, 1.0, 0.0), Origin::Contact),
            ],
            100,
        );
        assert_eq!(&d.vectors[4], &[0.0, 0.0, 1.0]);
        assert_eq!(d.origins[..6], [Origin::Axis; 6]);
        // +-z already present as axes; +-(1,1,0)/sqrt2 added once each.
        assert_eq!(
            d.origins.iter().filter(|o| **o == Origin::Contact).count(),
            2
        );
        // About 100 sampled directions, in antipodal pairs.
        assert!((6 + 2 + 90..=6 + 2 + 100).contains(&d.len()), "{}", d.len());
        assert!(d.is_symmetric());
        for k in 0..d.len() {
            assert_eq!(d.get(d.opposite(k)), -d.get(k));
        }
    }

    #[test]
    fn fibonacci_points_are_unit_and_spread() {
        let p = fibonacci(500);
        assert!(p.iter().all(|v| (v.norm() - 1.0).abs() < 1e-12));
        let mean = p.iter().fold(V3::zeros(), |a, v| a + v) / 500.0;
        assert!(mean.norm() < 0.01);
    }
}
