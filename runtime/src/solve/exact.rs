//! The exact belief-space planner for deterministic outcomes and observations: every
//! reachable belief is a graph state plus the hidden-variable assignments still possible,
//! so the belief MDP is finite and acyclic (each step removes a part or rules assignments
//! out) and memoised recursion solves it to optimality.

use super::{
    Evaluation, Nondeterminism, SolveError, Stats, give_up, outcome_time, reading_branches,
};
use crate::model::graph::{ActionKind, Graph, Outcome, Terminal};
use crate::model::key::ActionKey;
use crate::model::knowledge::{Knowledge, permute_priors};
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
    /// Settled variables and their values (a failed attempt revealed a stuck screw).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fixed: Vec<(usize, bool)>,
    /// Graphs compiled with symmetry: the priors of the twin parts' variables in the current
    /// naming (they move with the renamings); empty otherwise.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub twin_priors: Vec<f64>,
    pub action: Option<usize>,
}

/// A belief up to renaming of twin parts: graph state, knowledge, twin priors (as bits).
type Key = (usize, Knowledge, Vec<u64>);

struct Solver<'g> {
    g: &'g Graph,
    priors: Vec<f64>,
    /// Per belief (canonical naming): its value and the best action, in that naming.
    memo: BTreeMap<Key, (Stats, Option<ActionKey>)>,
    /// Beliefs on the recursion stack: reaching one again would be a cycle.
    open: std::collections::BTreeSet<Key>,
    n: usize,
    /// The variables each action's outcomes depend on, by action id.
    action_vars: Vec<Vec<usize>>,
    twins: Twins,
}

/// The interchangeable parts of a graph compiled with symmetry, and their variables.
#[derive(Clone, Default)]
pub struct Twins {
    pub classes: Vec<Vec<usize>>,
    /// Per part of a class: its variables in a fixed order (by condition kind), so that
    /// twins' variables correspond position by position.
    pub vars: BTreeMap<usize, Vec<usize>>,
    /// Every variable of a twin part, ascending.
    pub all_vars: Vec<usize>,
}

impl Twins {
    pub fn of(g: &Graph) -> Twins {
        let mut t = Twins {
            classes: g.symmetry.clone(),
            ..Twins::default()
        };
        for &p in g.symmetry.iter().flatten() {
            let mut vs: Vec<usize> = (0..g.hidden.len())
                .filter(|&v| g.hidden[v].part == p)
                .collect();
            vs.sort_by(|&a, &b| g.hidden[a].kind.cmp(&g.hidden[b].kind).then(a.cmp(&b)));
            t.all_vars.extend(&vs);
            t.vars.insert(p, vs);
        }
        t.all_vars.sort_unstable();
        t
    }

    /// The priors of the twins' variables: part of a belief's identity under renaming.
    pub fn prior_key(&self, priors: &[f64]) -> Vec<u64> {
        self.all_vars.iter().map(|&v| priors[v].to_bits()).collect()
    }

    /// A canonical renaming of the present twins in state `s` for this belief: members
    /// sorted by (prior, what is known) onto the class's present labels. Returns the part
    /// map and the variable map (old label -> new label).
    pub fn canonical(
        &self,
        g: &Graph,
        s: usize,
        k: &Knowledge,
        priors: &[f64],
    ) -> (Vec<usize>, Vec<usize>) {
        let mut parts: Vec<usize> = (0..g.parts.len()).collect();
        let mut vars: Vec<usize> = (0..g.hidden.len()).collect();
        let removed = &g.states[s].removed;
        let status = |v: usize| -> (u64, u8) {
            if let Some(&(_, x)) = k.fixed.iter().find(|f| f.0 == v) {
                return (priors[v].to_bits(), 5 + u8::from(x));
            }
            let known = match k.vars.iter().position(|&w| w == v) {
                None => 0,
                Some(b) => {
                    let (mut f, mut t) = (false, false);
                    for (j, &ok) in k.feasible.iter().enumerate() {
                        if ok {
                            if j >> b & 1 == 1 {
                                t = true;
                            } else {
                                f = true;
                            }
                        }
                    }
                    1 + u8::from(f) + 2 * u8::from(t)
                }
            };
            (priors[v].to_bits(), known)
        };
        for class in &self.classes {
            let present: Vec<usize> = class
                .iter()
                .copied()
                .filter(|p| !removed.contains(p))
                .collect();
            let mut sorted = present.clone();
            sorted.sort_by_key(|p| {
                let sig: Vec<(u64, u8)> = self.vars[p].iter().map(|&v| status(v)).collect();
                (sig, *p)
            });
            for (&from, &to) in sorted.iter().zip(&present) {
                parts[from] = to;
                for (&vf, &vt) in self.vars[&from].iter().zip(&self.vars[&to]) {
                    vars[vf] = vt;
                }
            }
        }
        (parts, vars)
    }
}

/// Checks that the graph's outcomes are decided by the hidden state alone.
fn check_deterministic(g: &Graph) -> Result<(), SolveError> {
    match &g.observers.feedback {
        Some(f) if !f.is_ideal() => {
            return Err(SolveError::NotDeterministic(Nondeterminism::NoisyObserver(
                f.observer.clone(),
            )));
        }
        Some(_) => {}
        None => return Err(SolveError::NotDeterministic(Nondeterminism::NoFeedback)),
    }
    for a in &g.actions {
        if a.outcomes
            .iter()
            .flat_map(|o| &o.cases)
            .any(|c| c.p != 0.0 && c.p != 1.0)
        {
            return Err(SolveError::NotDeterministic(Nondeterminism::Chance(
                g.action_label(a),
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
    let twins = Twins::of(g);
    // Branches of the start readings are independent problems: solved in parallel, then
    // combined in branch order (the result does not depend on the thread count).
    let branches = reading_branches(g, priors)?;
    let solved: Vec<_> = branches
        .into_par_iter()
        .enumerate()
        .map(|(branch, (p, post, readings))| {
            let mut s = Solver {
                g,
                priors: post.clone(),
                memo: BTreeMap::new(),
                open: Default::default(),
                n: g.hidden.len(),
                action_vars: action_vars.clone(),
                twins: twins.clone(),
            };
            let (stats, action) = s.value(g.start, Knowledge::default(), post);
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
        total.mix(p, &stats);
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
    /// The decisions of the solved policy, walking its outcomes from the start in the
    /// graph's own naming (the one the runtime follows).
    fn reachable(&mut self, branch: usize) -> Vec<Decision> {
        let mut out = vec![];
        let mut seen = std::collections::BTreeSet::new();
        let mut stack = vec![(self.g.start, Knowledge::default(), self.priors.clone())];
        while let Some((state, k, priors)) = stack.pop() {
            if self.g.states[state].terminal.is_some() {
                continue;
            }
            let twin = self.twins.prior_key(&priors);
            if !seen.insert((state, k.clone(), twin)) {
                continue;
            }
            let (_, action) = self.value(state, k.clone(), priors.clone());
            out.push(Decision {
                branch,
                state,
                known_vars: k.vars.clone(),
                feasible: k
                    .feasible
                    .iter()
                    .map(|&f| if f { '1' } else { '0' })
                    .collect(),
                fixed: k.fixed.clone(),
                twin_priors: self.twins.all_vars.iter().map(|&v| priors[v]).collect(),
                action,
            });
            let Some(ai) = action else { continue };
            let a = &self.g.actions[ai];
            let Some(kk) = k.extended(&self.action_vars[ai]) else {
                continue;
            };
            for o in a.outcomes.iter().rev() {
                let (p, after, next_priors) = self.step(&kk, o, &priors);
                if p > 0.0 {
                    stack.push((o.next, after, next_priors));
                }
            }
        }
        out
    }

    /// P(outcome), the knowledge after it (renamed as the outcome says) and the priors in
    /// the new naming.
    fn step(&self, kk: &Knowledge, o: &Outcome, priors: &[f64]) -> (f64, Knowledge, Vec<f64>) {
        let (p, after) = kk.observe(o, priors, self.n);
        if o.relabel.is_identity() {
            return (p, after.relevant(self.g, o.next), priors.to_vec());
        }
        // Rename first: the next state's removed parts are named the new way.
        let map = o.relabel.var_map(self.n);
        let after = after.permuted(&map).relevant(self.g, o.next);
        (p, after, permute_priors(priors, &map))
    }

    /// The memo key of a belief, and the renaming that made it canonical.
    fn key(&self, state: usize, k: &Knowledge, priors: &[f64]) -> (Key, Vec<usize>, Vec<f64>) {
        if self.twins.classes.is_empty() {
            return (
                (state, k.clone(), vec![]),
                (0..self.g.parts.len()).collect(),
                priors.to_vec(),
            );
        }
        let (parts, vars) = self.twins.canonical(self.g, state, k, priors);
        let kc = k.permuted(&vars);
        let pc = permute_priors(priors, &vars);
        let twin = self.twins.prior_key(&pc);
        ((state, kc, twin), parts, pc)
    }

    /// The value of a belief and the best action in the caller's naming.
    fn value(&mut self, state: usize, k: Knowledge, priors: Vec<f64>) -> (Stats, Option<usize>) {
        match self.g.states[state].terminal {
            Some(Terminal::Goal) => return (Stats::GOAL, None),
            Some(Terminal::Failure) => return (Stats::FAILURE, None),
            None => {}
        }
        let (key, parts, pc) = self.key(state, &k, &priors);
        // The canonical action, named back for the caller (inverse of the part map).
        let back = |g: &Graph, a: Option<ActionKey>| {
            a.and_then(|a| {
                let part = a
                    .part
                    .map(|p| parts.iter().position(|&q| q == p).unwrap_or(p));
                ActionKey { part, ..a }.find(g, state).map(|x| x.id)
            })
        };
        if let Some((stats, a)) = self.memo.get(&key).cloned() {
            return (stats, back(self.g, a));
        }
        self.open.insert(key.clone());
        let kc = key.1.clone();
        let mut best: Option<(Stats, usize)> = None;
        for ai in give_up::last(self.g, state) {
            let a = &self.g.actions[ai];
            if a.kind == ActionKind::GiveUp
                && !give_up::allowed(self.g, state, &kc, &pc, best.is_some())
            {
                continue;
            }
            let Some(kk) = kc.extended(&self.action_vars[ai]) else {
                continue;
            };
            let mut stats = Stats::default();
            let mut useless = false;
            for o in &a.outcomes {
                let (p, after, next_priors) = self.step(&kk, o, &pc);
                if p <= 0.0 {
                    continue;
                }
                // A certain outcome that removes nothing and teaches nothing (at most the tool
                // changes) cannot be part of an optimal plan; it would only loop.
                let same_parts = self.g.states[o.next].removed == self.g.states[state].removed
                    && self.g.states[o.next].terminal.is_none();
                let cycle = self.g.states[o.next].terminal.is_none()
                    && self
                        .open
                        .contains(&self.key(o.next, &after, &next_priors).0);
                if (same_parts && after == kk && p >= 1.0 - 1e-12) || cycle {
                    useless = true;
                    break;
                }
                let (next, _) = self.value(o.next, after, next_priors);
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
        let result = best.map_or((Stats::FAILURE, None), |(s, a)| {
            (s, Some(ActionKey::of(&self.g.actions[a])))
        });
        self.open.remove(&key);
        self.memo.insert(key, result);
        (result.0, back(self.g, result.1))
    }
}
