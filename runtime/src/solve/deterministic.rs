//! The paper's deterministic baseline: plan the fastest sequence on the nominal model (no
//! EOL condition), and when an observation contradicts it (a part did not move, a part is
//! missing) add the fact and replan. Evaluated exactly: every assignment of the hidden
//! variables is played out with its prior probability.

use super::{Evaluation, SolveError, Stats, outcome_time};
use crate::model::graph::{ActionKind, Graph, Terminal};
use crate::model::knowledge::Knowledge;
use crate::model::limits::{MAX_ENUMERATED_VARS, step_limit};
use crate::model::space::Cheapest;
use std::collections::{BTreeMap, BinaryHeap};

pub struct DeterministicPolicy {
    pub evaluation: Evaluation,
    /// The first action planned on the nominal model.
    pub first_action: Option<usize>,
}

/// The first action of the cheapest path to the goal when the hidden state is `h`
/// (Dijkstra on time plus destroyed value; outcomes taken as `h` decides them).
pub fn plan(g: &Graph, from: usize, h: &[bool]) -> Option<usize> {
    // Costs to the goal, by a backwards-free forward search that records the first action.
    let mut dist: BTreeMap<usize, f64> = BTreeMap::new();
    let mut first: BTreeMap<usize, Option<usize>> = BTreeMap::new();
    let mut heap = BinaryHeap::new();
    dist.insert(from, 0.0);
    first.insert(from, None);
    heap.push(Cheapest(0.0, from));
    while let Some(Cheapest(d, s)) = heap.pop() {
        if dist.get(&s).is_some_and(|&x| d > x) {
            continue;
        }
        if g.states[s].terminal == Some(Terminal::Goal) {
            return first[&s];
        }
        for &ai in &g.states[s].actions {
            let a = &g.actions[ai];
            // The outcome the assumed state makes certain; ties go to the likelier one.
            let Some(o) = a
                .outcomes
                .iter()
                .filter(|o| o.probability(h) > 0.0)
                .max_by(|x, y| x.probability(h).total_cmp(&y.probability(h)))
            else {
                continue;
            };
            if o.next == s || g.states[o.next].terminal == Some(Terminal::Failure) {
                continue;
            }
            let nd = d - o.reward;
            if dist.get(&o.next).is_none_or(|&x| nd < x - 1e-12) {
                dist.insert(o.next, nd);
                first.insert(o.next, first[&s].or(Some(ai)));
                heap.push(Cheapest(nd, o.next));
            }
        }
    }
    None
}

/// Plays the replanning policy under the true assignment `truth`, branching only on
/// outcome chance (p_success < 1); `k` is what the planner has learnt.
fn play(g: &Graph, state: usize, k: &Knowledge, truth: &[bool], depth: usize) -> Stats {
    match g.states[state].terminal {
        Some(Terminal::Goal) => return Stats::GOAL,
        Some(Terminal::Failure) => return Stats::FAILURE,
        None => {}
    }
    let n = g.hidden.len();
    let assumed = k.most_nominal(n).unwrap_or_else(|| vec![false; n]);
    let give_up = g.states[state]
        .actions
        .iter()
        .copied()
        .find(|&a| g.actions[a].kind == ActionKind::GiveUp);
    let chosen = if depth >= step_limit(g.parts.len()) {
        give_up
    } else {
        plan(g, state, &assumed).or(give_up)
    };
    let Some(ai) = chosen else {
        return Stats::FAILURE;
    };
    let a = &g.actions[ai];
    let Some(kk) = k.extended(&Knowledge::action_vars(a)) else {
        return Stats::FAILURE;
    };
    let mut stats = Stats::default();
    for o in &a.outcomes {
        let p = o.probability(truth);
        if p <= 0.0 {
            continue;
        }
        // What the observation teaches: the assignments under which this outcome can happen.
        let learnt = kk.restricted(n, |h| o.probability(h) > 0.0);
        let next = play(g, o.next, &learnt, truth, depth + 1);
        stats.add(
            p,
            o.reward,
            outcome_time(g, a.kind, a.part, o.result, o.reward),
            &next,
        );
    }
    stats
}

pub fn solve(g: &Graph, priors: &[f64]) -> Result<DeterministicPolicy, SolveError> {
    let n = g.hidden.len();
    if g.has_relabels() {
        return Err(SolveError::Symmetric);
    }
    if n > MAX_ENUMERATED_VARS {
        return Err(SolveError::TooManyVariables(n));
    }
    let mut total = Stats::default();
    for (p, truth) in super::assignments(priors) {
        // Ideal start readings are facts; the rest of the nominal model is assumed.
        let k = Knowledge::default().with_facts(&Knowledge::ideal_facts(g, &truth));
        let stats = play(g, g.start, &k, &truth, 0);
        total.mix(p, &stats);
    }
    let nominal = vec![false; n];
    Ok(DeterministicPolicy {
        evaluation: total.evaluation(),
        first_action: plan(g, g.start, &nominal),
    })
}
