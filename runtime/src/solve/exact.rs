//! The exact belief-space planner for deterministic outcomes and observations: every
//! reachable belief is a graph state plus the hidden-variable assignments still possible,
//! so the belief MDP is finite and acyclic (each step removes a part or rules assignments
//! out) and memoised recursion solves it to optimality.
//!
//! The search is depth-first branch and bound over a [`Space`]: at each belief, an action
//! whose bound (its rewards plus each outcome state's [`Space::value_bound`]) cannot beat
//! the best action found so far is skipped without expanding anything behind it. Values
//! in the memo stay exact (an action that is tried is solved to the end), and a skipped
//! action could not have been chosen (the choice needs a strictly better value), so the
//! policy is the one the exhaustive search finds; only the work shrinks. On a space that
//! builds states on demand this is what keeps memory to the states the search needs.

use super::{
    Evaluation, Nondeterminism, SolveError, Stats, give_up, outcome_time, reading_branches,
};
use crate::model::graph::{ActionKind, Graph, Outcome, Terminal};
use crate::model::key::ActionKey;
use crate::model::knowledge::{Knowledge, permute_priors};
use crate::model::space::{Space, Whole};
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
    /// Graph states whose actions the search looked at.
    pub states_expanded: usize,
}

/// Why the exact planner stopped: the model is outside what it solves, or the space could
/// not make a state it needed (the builder's error).
#[derive(Debug, PartialEq)]
pub enum SearchError<E> {
    Solve(SolveError),
    Space(E),
}

impl<E> From<SolveError> for SearchError<E> {
    fn from(e: SolveError) -> Self {
        SearchError::Solve(e)
    }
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

struct Solver<'s, S: Space> {
    space: &'s mut S,
    priors: Vec<f64>,
    /// Per belief (canonical naming): its value and the best action, in that naming.
    memo: BTreeMap<Key, (Stats, Option<ActionKey>)>,
    /// Beliefs on the recursion stack: reaching one again would be a cycle.
    open: std::collections::BTreeSet<Key>,
    n: usize,
    /// The variables each action's outcomes depend on, by action id (filled as actions
    /// appear).
    action_vars: Vec<Vec<usize>>,
    twins: Twins,
    /// States expanded, a measure of the work (and of memory on an on-demand space).
    expanded: std::collections::BTreeSet<usize>,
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

/// Checks that the observers decide what is seen by the hidden state alone.
fn check_observers(g: &Graph) -> Result<(), SolveError> {
    match &g.observers.feedback {
        Some(f) if !f.is_ideal() => Err(SolveError::NotDeterministic(
            Nondeterminism::NoisyObserver(f.observer.clone()),
        )),
        Some(_) => Ok(()),
        None => Err(SolveError::NotDeterministic(Nondeterminism::NoFeedback)),
    }
}

/// Checks that an action's outcomes are decided by the hidden state alone.
fn check_action(g: &Graph, a: &crate::model::graph::Action) -> Result<(), SolveError> {
    if a.outcomes
        .iter()
        .flat_map(|o| &o.cases)
        .any(|c| c.p != 0.0 && c.p != 1.0)
    {
        return Err(SolveError::NotDeterministic(Nondeterminism::Chance(
            g.action_label(a),
        )));
    }
    Ok(())
}

/// One solved branch of the start readings.
struct BranchResult {
    p: f64,
    readings: Vec<bool>,
    stats: Stats,
    action: Option<usize>,
    beliefs: usize,
    decisions: Vec<Decision>,
    expanded: std::collections::BTreeSet<usize>,
}

/// The optimal policy on a compiled graph. Branches of the start readings are independent
/// problems: solved in parallel, then combined in branch order (the result does not depend
/// on the thread count).
pub fn solve(g: &Graph, priors: &[f64]) -> Result<ExactPolicy, SolveError> {
    check_observers(g)?;
    for a in &g.actions {
        check_action(g, a)?;
    }
    let whole = Whole::new(g);
    let twins = Twins::of(g);
    let solved: Vec<BranchResult> = reading_branches(g, priors)?
        .into_par_iter()
        .enumerate()
        .map(|(branch, (p, post, readings))| {
            let mut space = Whole {
                graph: g,
                bound: whole.bound.clone(),
            };
            solve_branch(&mut space, &twins, branch, p, post, readings)
        })
        .collect::<Result<_, SearchError<std::convert::Infallible>>>()
        .map_err(|e| match e {
            SearchError::Solve(e) => e,
            SearchError::Space(never) => match never {},
        })?;
    Ok(assemble(solved))
}

/// The optimal policy on a space that makes states on demand: the branches one after the
/// other on the one space, so that each reuses the states the others made.
pub fn solve_in<S: Space>(
    space: &mut S,
    priors: &[f64],
) -> Result<ExactPolicy, SearchError<S::Error>> {
    check_observers(space.graph())?;
    let twins = Twins::of(space.graph());
    let branches = reading_branches(space.graph(), priors)?;
    let mut solved = vec![];
    for (branch, (p, post, readings)) in branches.into_iter().enumerate() {
        solved.push(solve_branch(space, &twins, branch, p, post, readings)?);
    }
    Ok(assemble(solved))
}

fn solve_branch<S: Space>(
    space: &mut S,
    twins: &Twins,
    branch: usize,
    p: f64,
    post: Vec<f64>,
    readings: Vec<bool>,
) -> Result<BranchResult, SearchError<S::Error>> {
    let n = space.graph().hidden.len();
    let start = space.graph().start;
    let mut s = Solver {
        space,
        priors: post.clone(),
        memo: BTreeMap::new(),
        open: Default::default(),
        n,
        action_vars: vec![],
        twins: twins.clone(),
        expanded: Default::default(),
    };
    let (stats, action) = s.value(start, Knowledge::default(), post)?;
    let decisions = s.reachable(branch)?;
    Ok(BranchResult {
        p,
        readings,
        stats,
        action,
        beliefs: s.memo.len(),
        decisions,
        expanded: s.expanded,
    })
}

fn assemble(solved: Vec<BranchResult>) -> ExactPolicy {
    let mut total = Stats::default();
    let mut policy = ExactPolicy {
        evaluation: Evaluation::default(),
        first_actions: vec![],
        branch_readings: vec![],
        decisions: vec![],
        beliefs: 0,
        states_expanded: 0,
    };
    let mut expanded = std::collections::BTreeSet::new();
    for b in solved {
        policy.branch_readings.push(b.readings);
        policy.beliefs += b.beliefs;
        total.mix(b.p, &b.stats);
        policy.first_actions.push((b.p, b.action));
        policy.decisions.extend(b.decisions);
        expanded.extend(b.expanded);
    }
    policy.evaluation = total.evaluation();
    policy.states_expanded = expanded.len();
    policy
}

/// An outcome of an action as the search weighs it: its probability, reward, next state,
/// time, and the knowledge and priors after it.
struct Step {
    p: f64,
    reward: f64,
    next: usize,
    time: f64,
    after: Knowledge,
    priors: Vec<f64>,
}

impl<S: Space> Solver<'_, S> {
    fn g(&self) -> &Graph {
        self.space.graph()
    }

    /// The state's actions, made on demand (and checked to be deterministic once).
    fn expand(&mut self, state: usize) -> Result<(), SearchError<S::Error>> {
        if !self.expanded.insert(state) {
            return Ok(());
        }
        self.space.expand(state).map_err(SearchError::Space)?;
        let g = self.space.graph();
        for &ai in &g.states[state].actions {
            check_action(g, &g.actions[ai])?;
        }
        while self.action_vars.len() < g.actions.len() {
            self.action_vars
                .push(Knowledge::action_vars(&g.actions[self.action_vars.len()]));
        }
        Ok(())
    }

    /// The decisions of the solved policy, walking its outcomes from the start in the
    /// graph's own naming (the one the runtime follows).
    fn reachable(&mut self, branch: usize) -> Result<Vec<Decision>, SearchError<S::Error>> {
        let mut out = vec![];
        let mut seen = std::collections::BTreeSet::new();
        let mut stack = vec![(self.g().start, Knowledge::default(), self.priors.clone())];
        while let Some((state, k, priors)) = stack.pop() {
            if self.g().states[state].terminal.is_some() {
                continue;
            }
            let twin = self.twins.prior_key(&priors);
            if !seen.insert((state, k.clone(), twin)) {
                continue;
            }
            let (_, action) = self.value(state, k.clone(), priors.clone())?;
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
            let Some(kk) = k.extended(&self.action_vars[ai]) else {
                continue;
            };
            let outcomes = self.g().actions[ai].outcomes.clone();
            for o in outcomes.iter().rev() {
                let (p, after, next_priors) = self.step(&kk, o, &priors);
                if p > 0.0 {
                    stack.push((o.next, after, next_priors));
                }
            }
        }
        Ok(out)
    }

    /// P(outcome), the knowledge after it (renamed as the outcome says) and the priors in
    /// the new naming.
    fn step(&self, kk: &Knowledge, o: &Outcome, priors: &[f64]) -> (f64, Knowledge, Vec<f64>) {
        let (p, after) = kk.observe(o, priors, self.n);
        if o.relabel.is_identity() {
            return (p, after.relevant(self.g(), o.next), priors.to_vec());
        }
        // Rename first: the next state's removed parts are named the new way.
        let map = o.relabel.var_map(self.n);
        let after = after.permuted(&map).relevant(self.g(), o.next);
        (p, after, permute_priors(priors, &map))
    }

    /// The memo key of a belief, and the renaming that made it canonical.
    fn key(&self, state: usize, k: &Knowledge, priors: &[f64]) -> (Key, Vec<usize>, Vec<f64>) {
        if self.twins.classes.is_empty() {
            return (
                (state, k.clone(), vec![]),
                (0..self.g().parts.len()).collect(),
                priors.to_vec(),
            );
        }
        let (parts, vars) = self.twins.canonical(self.g(), state, k, priors);
        let kc = k.permuted(&vars);
        let pc = permute_priors(priors, &vars);
        let twin = self.twins.prior_key(&pc);
        ((state, kc, twin), parts, pc)
    }

    /// The outcomes of action `ai` with positive probability from (state, kk, priors), or
    /// `None` when the action cannot be part of an optimal plan: a certain outcome that
    /// removes nothing and teaches nothing (at most the tool changes) would only loop, and
    /// one that returns to a belief on the recursion stack is a cycle.
    fn steps(&self, state: usize, ai: usize, kk: &Knowledge, pc: &[f64]) -> Option<Vec<Step>> {
        let g = self.g();
        let a = &g.actions[ai];
        let mut out = vec![];
        for o in &a.outcomes {
            let (p, after, next_priors) = self.step(kk, o, pc);
            if p <= 0.0 {
                continue;
            }
            let live = g.states[o.next].terminal.is_none();
            let same_parts = live && g.states[o.next].removed == g.states[state].removed;
            let cycle = live
                && self
                    .open
                    .contains(&self.key(o.next, &after, &next_priors).0);
            if (same_parts && after == *kk && p >= 1.0 - 1e-12) || cycle {
                return None;
            }
            out.push(Step {
                p,
                reward: o.reward,
                next: o.next,
                time: outcome_time(g, a.kind, a.part, o.result, o.reward),
                after,
                priors: next_priors,
            });
        }
        Some(out)
    }

    /// The value of a belief and the best action in the caller's naming.
    fn value(
        &mut self,
        state: usize,
        k: Knowledge,
        priors: Vec<f64>,
    ) -> Result<(Stats, Option<usize>), SearchError<S::Error>> {
        match self.g().states[state].terminal {
            Some(Terminal::Goal) => return Ok((Stats::GOAL, None)),
            Some(Terminal::Failure) => return Ok((Stats::FAILURE, None)),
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
            return Ok((stats, back(self.g(), a)));
        }
        self.expand(state)?;
        self.open.insert(key.clone());
        let kc = key.1.clone();
        let actions = self.g().states[state].actions.clone();
        // Every action worth weighing, with its bound: the rewards plus each outcome
        // state's bound under the knowledge after it.
        let mut candidates = vec![];
        let mut give_ups = vec![];
        for (pos, &ai) in actions.iter().enumerate() {
            // Giving up is weighed last, when the graph's mode allows it (give_up.rs).
            if self.g().actions[ai].kind == ActionKind::GiveUp {
                give_ups.push((pos, ai));
                continue;
            }
            let Some(kk) = kc.extended(&self.action_vars[ai]) else {
                continue;
            };
            let Some(steps) = self.steps(state, ai, &kk, &pc) else {
                continue;
            };
            let bound: f64 = steps
                .iter()
                .map(|s| s.p * (s.reward + self.space.value_bound(s.next, &s.after, &s.priors)))
                .sum();
            candidates.push((pos, ai, steps, bound));
        }
        // The most promising first, so that the best is found early and the bounds skip
        // the rest. The choice does not depend on this order: the highest value, and of
        // values within 1e-9 of it the action first in the state's list. A skipped action
        // could not have been chosen: its bound is below the best found by more than
        // 1e-9, or at most 1e-9 above it while it comes later in the list.
        candidates.sort_by(|x, y| y.3.total_cmp(&x.3).then(x.0.cmp(&y.0)));
        let alternative = !candidates.is_empty();
        for (pos, ai) in give_ups {
            if !give_up::allowed(self.g(), state, &kc, &pc, alternative) {
                continue;
            }
            if let Some(steps) = self.steps(state, ai, &kc, &pc) {
                let bound = steps.iter().map(|s| s.p * s.reward).sum();
                candidates.push((pos, ai, steps, bound));
            }
        }
        let mut solved: Vec<(usize, Stats, usize)> = vec![];
        let mut best: Option<(f64, usize)> = None;
        for (pos, ai, steps, bound) in candidates {
            if let Some((v, at)) = best
                && (bound < v - 1e-9 || (bound <= v + 1e-9 && pos > at))
            {
                continue;
            }
            let mut stats = Stats::default();
            for s in steps {
                let (next, _) = self.value(s.next, s.after, s.priors)?;
                stats.add(s.p, s.reward, s.time, &next);
            }
            if best.is_none_or(|(v, at)| {
                stats.value > v + 1e-9 || (stats.value >= v - 1e-9 && pos < at)
            }) {
                best = Some((stats.value, pos));
            }
            solved.push((pos, stats, ai));
        }
        let top = solved
            .iter()
            .map(|x| x.1.value)
            .fold(f64::NEG_INFINITY, f64::max);
        let best = solved
            .into_iter()
            .filter(|x| x.1.value >= top - 1e-9)
            .min_by_key(|x| x.0)
            .map(|(_, stats, ai)| (stats, ai));
        let result = best.map_or((Stats::FAILURE, None), |(s, a)| {
            (s, Some(ActionKey::of(&self.g().actions[a])))
        });
        self.open.remove(&key);
        self.memo.insert(key, result);
        Ok((result.0, back(self.g(), result.1)))
    }
}
