//! When a planner may give up: the graph's `give_up` mode (docs/model.md) applied to a
//! belief. One rule for every planner and for the runtime, so a policy executes what was
//! evaluated.

use super::deterministic::plan;
use crate::model::graph::{GiveUp, Graph};
use crate::model::knowledge::Knowledge;

/// Whether giving up may be chosen in graph state `s`, knowing `k` (facts and start
/// readings included, or as priors of 0 and 1), when `alternative` says whether some other
/// action can still make progress.
pub fn allowed(g: &Graph, s: usize, k: &Knowledge, priors: &[f64], alternative: bool) -> bool {
    match g.give_up {
        GiveUp::Economic => true,
        GiveUp::Never => !alternative,
        GiveUp::Unreachable => !alternative || unreachable(g, s, k, priors),
    }
}

/// The goal cannot be reached from this belief: the deterministic baseline finds no plan
/// under the most nominal assignment consistent with what is known (variables certain by
/// their priors - a camera reading - taken as they are). Conditions that block make it
/// only harder, so this is the test the paper's baseline gives up by.
pub fn unreachable(g: &Graph, s: usize, k: &Knowledge, priors: &[f64]) -> bool {
    let n = g.hidden.len();
    let Some(mut h) = k.pruned(priors).most_nominal(n) else {
        return true;
    };
    for (v, x) in h.iter_mut().enumerate() {
        let known = k.vars.contains(&v) || k.fixed.iter().any(|f| f.0 == v);
        if !known && priors.get(v).is_some_and(|&p| p >= 1.0) {
            *x = true;
        }
    }
    plan(g, s, &h).is_none()
}

/// The actions of state `s` with giving up last, so that a planner knows whether another
/// action can make progress when it comes to it (the builder lists it last anyway).
pub fn last(g: &Graph, s: usize) -> Vec<usize> {
    let (mut out, give_up): (Vec<usize>, Vec<usize>) = g.states[s]
        .actions
        .iter()
        .partition(|&&a| g.actions[a].kind != crate::model::graph::ActionKind::GiveUp);
    out.extend(give_up);
    out
}
