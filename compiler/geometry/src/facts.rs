//! What later stages ask of psi: can a part leave given the parts still present, along
//! which direction the gripper should pull, what touches what, and what blocks what.

use crate::mesh::V3;
use crate::psi::{Analysis, Bits};

impl Analysis {
    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Whether an analysis (read from a cache, say) fits these solids: same names, a full
    /// psi table of the right width, indices in range.
    pub fn is_consistent(&self, solids: &[crate::psi::Solid]) -> bool {
        let n = solids.len();
        let words = self.directions.len().div_ceil(64);
        self.names.iter().eq(solids.iter().map(|s| &s.name))
            && self.directions.is_symmetric()
            && self.psi.len() == n * n
            && self.psi.iter().all(|b| b.0.len() == words)
            && self.contacts.iter().all(|&(i, j)| i < n && j < n)
            && self.interferences.iter().all(|x| x.a < n && x.b < n)
    }

    pub fn pair(&self, i: usize, j: usize) -> &Bits {
        &self.psi[i * self.len() + j]
    }

    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// The directions along which `i` leaves every part in `present` (the paper's
    /// prod_j psi_ij; removed parts have psi = 1 and so do not count).
    pub fn removable(&self, i: usize, present: &[bool]) -> Bits {
        let mut free = Bits::new(self.directions.len(), true);
        for (j, &here) in present.iter().enumerate() {
            if here && j != i {
                free.and(self.pair(i, j));
            }
        }
        free
    }

    /// The pull direction for `i`: of its free directions, the one farthest from any
    /// blocked direction (most clearance for an imprecise robot). Within one sampling step of
    /// that best clearance an axis or geometry-derived direction is preferred, so a thin
    /// free band around a peg's axis pulls along the axis itself. `None`: it cannot leave.
    pub fn best_pull(&self, i: usize, present: &[bool]) -> Option<usize> {
        self.best_pull_among(&self.removable(i, present))
    }

    /// [`Analysis::best_pull`] of a part whose free directions are `free`: the choice
    /// depends on nothing else, so callers may keep it by `free`.
    pub fn best_pull_among(&self, free: &Bits) -> Option<usize> {
        let blocked: Vec<V3> = (0..self.directions.len())
            .filter(|&k| !free.get(k))
            .map(|k| self.directions.get(k))
            .collect();
        // The angle to the nearest blocked direction.
        let clearance = |k: usize| {
            let d = self.directions.get(k);
            blocked
                .iter()
                .map(|b| b.dot(&d))
                .fold(-1.0f64, f64::max)
                .clamp(-1.0, 1.0)
                .acos()
        };
        let scored: Vec<(usize, f64)> = free.ones().map(|k| (k, clearance(k))).collect();
        let best = scored.iter().map(|s| s.1).fold(f64::NEG_INFINITY, f64::max);
        let step = (4.0 * std::f64::consts::PI / self.directions.len().max(1) as f64).sqrt();
        let rank = |k: usize| self.directions.origins[k] as u8;
        scored
            .iter()
            .filter(|(_, c)| *c >= best - step)
            .min_by(|a, b| {
                rank(a.0)
                    .cmp(&rank(b.0))
                    .then(b.1.total_cmp(&a.1))
                    .then(a.0.cmp(&b.0))
            })
            .map(|(k, _)| *k)
    }

    /// The parts that block `i` along direction `k`.
    pub fn blockers(&self, i: usize, k: usize) -> Vec<usize> {
        (0..self.len())
            .filter(|&j| j != i && !self.pair(i, j).get(k))
            .collect()
    }
}
