//! What later stages ask of psi: can a part leave given the parts still present, along
//! which direction the gripper should pull, what touches what, and what blocks what.

use super::mesh::V3;
use super::psi::{Analysis, Bits};

impl Analysis {
    pub fn len(&self) -> usize {
        self.names.len()
    }

    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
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
    /// blocked direction (most clearance for an imprecise robot); ties go to the lower index,
    /// so axes win. `None` when the part cannot leave.
    pub fn best_pull(&self, i: usize, present: &[bool]) -> Option<usize> {
        let free = self.removable(i, present);
        let blocked: Vec<V3> = (0..self.directions.len())
            .filter(|&k| !free.get(k))
            .map(|k| self.directions.get(k))
            .collect();
        let mut best: Option<(usize, f64)> = None;
        for k in free.ones() {
            let d = self.directions.get(k);
            let clearance = blocked.iter().map(|b| b.dot(&d)).fold(-1.0, f64::max);
            // A smaller largest cosine is a larger angle to the nearest blocked direction.
            if best.is_none_or(|(_, c)| clearance < c - 1e-12) {
                best = Some((k, clearance));
            }
        }
        best.map(|(k, _)| k)
    }

    /// The parts that block `i` along direction `k`.
    pub fn blockers(&self, i: usize, k: usize) -> Vec<usize> {
        (0..self.len())
            .filter(|&j| j != i && !self.pair(i, j).get(k))
            .collect()
    }
}
