//! The exact belief-space planner for deterministic outcomes and observations: every
//! reachable belief is a graph state plus the hidden-variable assignments still possible,
//! so the belief MDP is finite and acyclic (each step removes a part or rules assignments
//! out) and memoised recursion solves it to optimality.

use super::knowledge::Knowledge;
use super::{Evaluation, SolveError, Stats, outcome_time, reading_branches};
use crate::graph::{Graph, Terminal};
use rayon::prelude::*;
use std::collections::BTreeMap;

/// The optimal policy as a decision table over the beliefs it reaches, and its value.
pub struct ExactPolicy {
    pub evaluation: Evaluation,
    /// Per branch of the initial readings: its probability and the chosen first action.
    pub first_actions: Vec<(f64, Option<usize>)>,
    /// Per branch: the readings (one per direct observer) that select it.
    pub branch_readings: Vec<Vec<bool>>,
    /// Every belief the policy can reach (per reading branch), with the action it takes.
    pub decisions: Vec<Decision>,
    /// Beliefs solved (memo entries), a measure of the work done.
    pub beliefs: usize,
}

/// In graph state `state`, knowing `knowledge`, take `action` (`None`: terminal).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Decision {
    pub branch: usize,
    pub state: usize,
    pub known_vars: Vec<usize>,
    /// Feasible assignments of `known_vars`, as `0`/`1` per table entry.
    pub feasible: String,
    pub action: Option<usize>,
}

type Key = (usize, Knowledge);

struct Solver<'g> {
    g: &'g Graph,
    priors: Vec<f64>,
    memo: BTreeMap<Key, (Stats, Option<usize>)>,
    /// Beliefs on the recursion stack: reaching one again would be a cycle.
    open: std::collections::BTreeSet<Key>,
    n: usize,
    /// The variables each action's outcomes depend on, by action id.
    action_vars: Vec<Vec<usize>>,
}

/// Checks that the graph's outcomes are decided by the hidden state alone.
fn check_deterministic(g: &Graph) -> Result<(), SolveError> {
    if let Some(f) = &g.observers.feedback {
        if f.p_tp != 1.0 || f.p_fp != 0.0 {
            return Err(SolveError::NotDeterministic(format!(
                "observer `{}` is noisy",
                f.observer
            )));
        }
    } else {
        return Err(SolveError::NotDeterministic(
            "the system has no action-feedback observer".into(),
        ));
    }
    for a in &g.actions {
        if a.outcomes
            .iter()
            .flat_map(|o| &o.cases)
            .any(|c| c.p != 0.0 && c.p != 1.0)
        {
            return Err(SolveError::NotDeterministic(format!(
                "`{}` succeeds only sometimes",
                g.action_label(a)
            )));
        }
    }
    Ok(())
}

pub fn solve(g: &Graph, priors: &[f64]) -> Result<ExactPolicy, SolveError> {
    check_deterministic(g)?;
    let mut total = Stats::default();
    let mut first_actions = vec![];
    let mut beliefs = 0;
    let mut decisions = vec![];
    let mut branch_readings = vec![];
    let action_vars: Vec<Vec<usize>> = g.actions.iter().map(Knowledge::action_vars).collect();
    // Branches of the start readings are independent problems: solved in parallel, then
    // combined in branch order (the result does not depend on the thread count).
    let branches = reading_branches(g, priors)?;
    let solved: Vec<_> = branches
        .into_par_iter()
        .enumerate()
        .map(|(branch, (p, post, readings))| {
            let mut s = Solver {
                g,
                priors: post,
                memo: BTreeMap::new(),
                open: Default::default(),
                n: g.hidden.len(),
                action_vars: action_vars.clone(),
            };
            let (stats, action) = s.value(g.start, Knowledge::default());
            (
                p,
                readings,
                stats,
                action,
                s.memo.len(),
                s.reachable(branch),
            )
        })
        .collect();
    for (p, readings, stats, action, memo, reachable) in solved {
        branch_readings.push(readings);
        beliefs += memo;
        total.add(p, 0.0, 0.0, &stats);
        first_actions.push((p, action));
        decisions.extend(reachable);
    }
    Ok(ExactPolicy {
        evaluation: total.evaluation(),
        first_actions,
        branch_readings,
        decisions,
        beliefs,
    })
}

impl Solver<'_> {
    /// The decisions of the solved policy, walking its outcomes from the start.
    fn reachable(&self, branch: usize) -> Vec<Decision> {
        let mut out = vec![];
        let mut seen = std::collections::BTreeSet::new();
        let mut stack = vec![(self.g.start, Knowledge::default())];
        while let Some((state, k)) = stack.pop() {
            let Some((_, action)) = self.memo.get(&(state, k.clone())).copied() else {
                continue;
            };
            if !seen.insert((state, k.clone())) {
                continue;
            }
            out.push(Decision {
                branch,
                state,
                known_vars: k.vars.clone(),
                feasible: k
                    .feasible
                    .iter()
                    .map(|&f| if f { '1' } else { '0' })
                    .collect(),
                action,
            });
            let Some(ai) = action else { continue };
            let a = &self.g.actions[ai];
            let Some(kk) = k.extended(&Knowledge::action_vars(a)) else {
                continue;
            };
            for o in a.outcomes.iter().rev() {
                let (p, after) = kk.observe(o, &self.priors, self.n);
                let after = after.relevant(self.g, o.next);
                if p > 0.0 && self.g.states[o.next].terminal.is_none() {
                    stack.push((o.next, after));
                }
            }
        }
        out
    }

    fn value(&mut self, state: usize, k: Knowledge) -> (Stats, Option<usize>) {
        match self.g.states[state].terminal {
            Some(Terminal::Goal) => return (Stats::GOAL, None),
            Some(Terminal::Failure) => return (Stats::FAILURE, None),
            None => {}
        }
        let key = (state, k.clone());
        if let Some(v) = self.memo.get(&key) {
            return *v;
        }
        self.open.insert(key.clone());
        let mut best: Option<(Stats, usize)> = None;
        for &ai in &self.g.states[state].actions {
            let a = &self.g.actions[ai];
            let Some(kk) = k.extended(&self.action_vars[ai]) else {
                continue;
            };
            let mut stats = Stats::default();
            let mut useless = false;
            for o in &a.outcomes {
                let (p, after) = kk.observe(o, &self.priors, self.n);
                let after = after.relevant(self.g, o.next);
                if p <= 0.0 {
                    continue;
                }
                // A certain outcome that removes nothing and teaches nothing (at most the tool
                // changes) cannot be part of an optimal plan; it would only loop.
                let same_parts = self.g.states[o.next].removed == self.g.states[state].removed
                    && self.g.states[o.next].terminal.is_none();
                let back = self.open.contains(&(o.next, after.clone()));
                if (same_parts && after == kk && p >= 1.0 - 1e-12) || back {
                    useless = true;
                    break;
                }
                let (next, _) = self.value(o.next, after);
                stats.add(
                    p,
                    o.reward,
                    outcome_time(self.g, a.kind, a.part, o.result, o.reward),
                    &next,
                );
            }
            if useless {
                continue;
            }
            if best.is_none_or(|(b, _)| stats.value > b.value + 1e-9) {
                best = Some((stats, ai));
            }
        }
        let result = best.map_or((Stats::FAILURE, None), |(s, a)| (s, Some(a)));
        self.open.remove(&key);
        self.memo.insert(key, result);
        result
    }
}
