//! Tool reach in the graph: which parts stand in the envelope of a tool that declares one
//! (`reach:`), for an action on a part along a direction (`dsm_geometry::envelope`, the
//! placement in docs/model.md). The builder leaves out an action whose envelope meets a
//! part present; `reach` names the parts in the way for explanations. Both use the one
//! choice of direction here and the one cache.
//!
//! The parts in the way are computed once per (tool, part, direction) against every
//! other part, whatever is present, and filtered by the parts present at each use: a
//! state's verdict is the cached list met with its set of parts.

use crate::eol::Eol;
use dsm_frontend::model::{Envelope, Model, Motion, Tool};
use dsm_geometry::psi::Solid;
use std::cell::RefCell;
use std::collections::BTreeMap;

pub(crate) struct Clearance<'a> {
    solids: &'a [Solid],
    /// (tool, part, direction) -> the other parts in the envelope, ascending.
    memo: RefCell<BTreeMap<(usize, usize, usize), Vec<usize>>>,
}

impl<'a> Clearance<'a> {
    pub(crate) fn new(solids: &'a [Solid]) -> Clearance<'a> {
        Clearance {
            solids,
            memo: RefCell::new(BTreeMap::new()),
        }
    }

    /// The free direction closest to one of part i's cylinder axes (either sense), if any
    /// lies within 1 degree of it; for a nut, the axes of the part it is threaded on. The
    /// direction an unscrewing tool takes a part out along when it is free there.
    pub(crate) fn axis_pull(&self, eol: &Eol<'_>, i: usize, present: &[bool]) -> Option<usize> {
        let a = eol.analysis;
        let free = a.removable(i, present);
        let axes = &self.solids.get(eol.threaded_on(i).unwrap_or(i))?.axes;
        free.ones()
            .filter_map(|k| {
                let d = a.directions.get(k);
                let best = axes
                    .iter()
                    .map(|x| x.normalize().dot(&d))
                    .map(f64::abs)
                    .fold(f64::NEG_INFINITY, f64::max);
                (best > 1.0f64.to_radians().cos()).then_some((k, best))
            })
            .max_by(|x, y| x.1.total_cmp(&y.1).then(y.0.cmp(&x.0)))
            .map(|(k, _)| k)
    }

    /// The direction a tool takes part i out along, given the builder's pull direction:
    /// an unscrewing tool along the part's own axis when that way is free.
    pub(crate) fn direction(
        &self,
        eol: &Eol<'_>,
        tool: &Tool,
        i: usize,
        present: &[bool],
        pull: usize,
    ) -> usize {
        if tool.motion == Motion::Unscrew {
            self.axis_pull(eol, i, present).unwrap_or(pull)
        } else {
            pull
        }
    }

    /// Every other part in the envelope of tool `t` for an action on part i along
    /// direction k (present or not), ascending.
    pub(crate) fn obstacles(
        &self,
        eol: &Eol<'_>,
        t: usize,
        envelope: Envelope,
        i: usize,
        k: usize,
    ) -> Vec<usize> {
        if let Some(hit) = self.memo.borrow().get(&(t, i, k)) {
            return hit.clone();
        }
        let a = eol.analysis;
        let d = a.directions.get(k);
        let hit = dsm_geometry::envelope::obstacles(self.solids, i, &d, envelope, a.tolerance_mm);
        self.memo.borrow_mut().insert((t, i, k), hit.clone());
        hit
    }

    /// The parts present in the way of tool `t` acting on part i along direction k; empty
    /// when the tool declares no envelope.
    pub(crate) fn in_the_way(
        &self,
        eol: &Eol<'_>,
        model: &Model,
        t: usize,
        i: usize,
        k: usize,
        present: &[bool],
    ) -> Vec<usize> {
        let Some(envelope) = model.tools[t].reach else {
            return vec![];
        };
        self.obstacles(eol, t, envelope, i, k)
            .into_iter()
            .filter(|&j| present[j])
            .collect()
    }
}
