//! The exact belief-space planner for ideal observations: every reachable belief is a
//! graph state plus the hidden-variable assignments still possible, so with outcomes the
//! hidden state decides the belief MDP is finite and acyclic (each step removes a part or
//! rules assignments out) and memoised recursion solves it to optimality.
//!
//! Tools that fail at random (p_success < 1) add two things. A failure that the hidden
//! state does not explain teaches nothing and returns to the same belief: a self-loop,
//! solved as the fixed point of retrying (`Stats::closed_loop`). A failure that a stuck
//! part explains better moves that variable's posterior, which the belief carries as its
//! prior (Bayes' rule on a likelihood of one variable is a change of its prior); repeated
//! failures make an infinite chain of beliefs converging to "stuck", cut where the less
//! likely value's posterior falls below [`CERTAIN_BELOW`]: the variable is then taken as
//! settled, and the mass so moved is reported (`collapsed`), so that the value is exact up
//! to a stated error bound.
//!
//! The search is depth-first branch and bound over a [`Space`]: at each belief, an action
//! whose bound (its rewards plus each outcome state's [`Space::value_bound`]) cannot beat
//! the best action found so far is skipped without expanding anything behind it. Values
//! in the memo stay exact (an action that is tried is solved to the end), and a skipped
//! action could not have been chosen (the choice needs a strictly better value), so the
//! policy is the one the exhaustive search finds; only the work shrinks. On a space that
//! builds states on demand this is what keeps memory to the states the search needs.
//!
//! **Anytime, with certified bounds.** With a budget ([`Options::max_expansions`]: beliefs
//! whose actions are all weighed, work rather than time, so the same on every machine) the
//! search stops weighing alternatives once the budget is spent. Every belief solved after
//! that takes the action with the best bound and is evaluated exactly through to the end
//! (a complete policy, so its value is a true lower bound on the optimum), and carries an
//! upper bound: the best of its solved action's upper bound and the bounds of the actions it
//! did not weigh. At the start belief the two give `ExactPolicy::upper`, an upper bound on
//! the optimal total reward, and the gap to the policy's own value. Without a budget, or
//! when the budget was not reached, the gap is 0 and the policy is the one the exhaustive
//! search finds.

use super::{
    Evaluation, Nondeterminism, SolveError, Stats, give_up, outcome_time, reading_branches,
};
use crate::model::graph::{ActionKind, Graph, Outcome, Terminal};
use crate::model::key::ActionKey;
use crate::model::knowledge::{Knowledge, permute_priors};
use crate::model::limits::{CERTAIN_BELOW, MAX_CHANCE_DEPTH, step_limit};
use crate::model::space::{Space, Whole};
use rayon::prelude::*;
use std::collections::BTreeMap;

/// How far the search may go.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Options {
    /// At most this many beliefs have all their actions weighed (`None`: no limit, the
    /// optimal policy). Past it, beliefs follow the action with the best bound (module doc).
    /// With several branches of start readings the budget is shared, in branch order.
    pub max_expansions: Option<usize>,
}

/// The optimal policy (or, with a budget that ran out, the best found) as a decision table
/// over the beliefs it reaches, and its value.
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
    /// Tools that fail at random: the probability mass the policy's value moved onto a
    /// settled value of a chance-learnt variable, and the bound it gives on the value
    /// (mass times the widest range a value can have); both 0 otherwise.
    pub collapsed: f64,
    pub error_bound: f64,
    /// An upper bound on the optimal expected total reward at the start: equal to
    /// `evaluation.total_reward` when `complete`, else above it by the gap left open.
    pub upper: f64,
    /// Whether the search weighed every action it had to (no budget ran out): the policy
    /// is optimal and `upper` is its value.
    pub complete: bool,
    /// Beliefs whose actions were all weighed (what `max_expansions` counts).
    pub expansions: usize,
    /// Beliefs solved past the budget by their best-bound action alone.
    pub completions: usize,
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
    /// Graphs with tools that fail at random: P(variable true) for every hidden variable in
    /// this belief (failures teach by degrees); the runtime takes the decision whose
    /// marginals are nearest its own belief's. Empty otherwise.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub marginals: Vec<f64>,
    pub action: Option<usize>,
}

/// A belief up to renaming of twin parts: graph state, knowledge, twin priors (as bits).
type Key = (usize, Knowledge, Vec<u64>);

struct Solver<'s, S: Space> {
    space: &'s mut S,
    priors: Vec<f64>,
    /// Per belief (canonical naming): its value and the best action, in that naming.
    memo: BTreeMap<Key, Entry>,
    /// Beliefs on the recursion stack: reaching one again would be a cycle.
    open: std::collections::BTreeSet<Key>,
    n: usize,
    /// The variables each action's outcomes depend on, by action id (filled as actions
    /// appear).
    action_vars: Vec<Vec<usize>>,
    twins: Twins,
    /// States expanded, a measure of the work (and of memory on an on-demand space).
    expanded: std::collections::BTreeSet<usize>,
    /// Some outcome is left to chance: beliefs carry the priors failures taught, and the
    /// memo keys on all of them.
    chance: bool,
    /// Depth of the recursion: chance-learnt variables are settled beyond
    /// [`MAX_CHANCE_DEPTH`].
    depth: usize,
    /// Expansions left (`None`: no limit), and the counts of the two kinds of belief.
    budget: Option<usize>,
    expansions: usize,
    completions: usize,
}

/// A solved belief: its policy's sums, the action (canonical naming), an upper bound on the
/// optimal value there, and whether that bound is the policy's value (nothing left open).
#[derive(Clone, Copy, Debug)]
struct Entry {
    stats: Stats,
    action: Option<ActionKey>,
    upper: f64,
    complete: bool,
}

/// What [`Solver::value`] returns: an [`Entry`] with the action named for the caller.
#[derive(Clone, Copy, Debug)]
struct Valued {
    stats: Stats,
    action: Option<usize>,
    upper: f64,
    complete: bool,
}

impl Valued {
    const fn terminal(stats: Stats) -> Valued {
        Valued {
            stats,
            action: None,
            upper: 0.0,
            complete: true,
        }
    }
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

/// Whether an action's outcome is left to chance under some assignment.
fn by_chance(a: &crate::model::graph::Action) -> bool {
    a.outcomes
        .iter()
        .flat_map(|o| &o.cases)
        .any(|c| c.p != 0.0 && c.p != 1.0)
}

/// Checks that an action's chances can be tracked: not on a graph compiled with symmetry,
/// whose renamings the chance-learnt priors would have to follow.
fn check_action(g: &Graph, a: &crate::model::graph::Action) -> Result<(), SolveError> {
    if a.kind == ActionKind::Inspect && by_chance(a) {
        return Err(SolveError::NotDeterministic(
            Nondeterminism::NoisyInspection(g.action_label(a)),
        ));
    }
    if !g.symmetry.is_empty() && by_chance(a) {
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
    upper: f64,
    complete: bool,
    expansions: usize,
    completions: usize,
    beliefs: usize,
    decisions: Vec<Decision>,
    expanded: std::collections::BTreeSet<usize>,
}

/// The optimal policy on a compiled graph. Branches of the start readings are independent
/// problems: solved in parallel, then combined in branch order (the result does not depend
/// on the thread count).
pub fn solve(g: &Graph, priors: &[f64]) -> Result<ExactPolicy, SolveError> {
    solve_with(g, priors, Options::default())
}

/// [`solve`] within a budget: with one, the branches are solved one after the other, each
/// with what the earlier ones left (the same result on any thread count).
pub fn solve_with(g: &Graph, priors: &[f64], options: Options) -> Result<ExactPolicy, SolveError> {
    check_observers(g)?;
    for a in &g.actions {
        check_action(g, a)?;
    }
    let whole = Whole::new(g);
    let twins = Twins::of(g);
    let branches = reading_branches(g, priors)?;
    let solved: Vec<BranchResult> = if options.max_expansions.is_some() {
        let mut space = Whole {
            graph: g,
            bound: whole.bound,
        };
        solve_branches(&mut space, &twins, branches, options)
    } else {
        branches
            .into_par_iter()
            .enumerate()
            .map(|(branch, (p, post, readings))| {
                let mut space = Whole {
                    graph: g,
                    bound: whole.bound.clone(),
                };
                solve_branch(&mut space, &twins, branch, (p, post, readings), None)
            })
            .collect()
    }
    .map_err(|e| match e {
        SearchError::Solve(e) => e,
        SearchError::Space(never) => match never {},
    })?;
    Ok(assemble(g, solved))
}

/// The optimal policy on a space that makes states on demand: the branches one after the
/// other on the one space, so that each reuses the states the others made.
pub fn solve_in<S: Space>(
    space: &mut S,
    priors: &[f64],
) -> Result<ExactPolicy, SearchError<S::Error>> {
    solve_in_with(space, priors, Options::default())
}

/// [`solve_in`] within a budget shared by the branches in order.
pub fn solve_in_with<S: Space>(
    space: &mut S,
    priors: &[f64],
    options: Options,
) -> Result<ExactPolicy, SearchError<S::Error>> {
    check_observers(space.graph())?;
    let twins = Twins::of(space.graph());
    let branches = reading_branches(space.graph(), priors)?;
    let solved = solve_branches(space, &twins, branches, options)?;
    Ok(assemble(space.graph(), solved))
}

/// The branches one after the other, the budget carried from each to the next.
fn solve_branches<S: Space>(
    space: &mut S,
    twins: &Twins,
    branches: Vec<super::ReadingBranch>,
    options: Options,
) -> Result<Vec<BranchResult>, SearchError<S::Error>> {
    let mut budget = options.max_expansions;
    let mut solved = vec![];
    for (branch, b) in branches.into_iter().enumerate() {
        let r = solve_branch(space, twins, branch, b, budget)?;
        budget = budget.map(|left| left.saturating_sub(r.expansions));
        solved.push(r);
    }
    Ok(solved)
}

fn solve_branch<S: Space>(
    space: &mut S,
    twins: &Twins,
    branch: usize,
    (p, post, readings): super::ReadingBranch,
    budget: Option<usize>,
) -> Result<BranchResult, SearchError<S::Error>> {
    let n = space.graph().hidden.len();
    let start = space.graph().start;
    let chance = space.graph().actions.iter().any(by_chance);
    let mut s = Solver {
        space,
        priors: post.clone(),
        memo: BTreeMap::new(),
        open: Default::default(),
        n,
        action_vars: vec![],
        twins: twins.clone(),
        expanded: Default::default(),
        chance,
        depth: 0,
        budget,
        expansions: 0,
        completions: 0,
    };
    let v = s.value(start, Knowledge::default(), post)?;
    let decisions = s.reachable(branch)?;
    Ok(BranchResult {
        p,
        readings,
        stats: v.stats,
        action: v.action,
        upper: v.upper,
        complete: v.complete,
        expansions: s.expansions,
        completions: s.completions,
        beliefs: s.memo.len(),
        decisions,
        expanded: s.expanded,
    })
}

fn assemble(g: &Graph, solved: Vec<BranchResult>) -> ExactPolicy {
    let mut total = Stats::default();
    let mut policy = ExactPolicy {
        evaluation: Evaluation::default(),
        first_actions: vec![],
        branch_readings: vec![],
        decisions: vec![],
        beliefs: 0,
        states_expanded: 0,
        collapsed: 0.0,
        error_bound: 0.0,
        upper: 0.0,
        complete: true,
        expansions: 0,
        completions: 0,
    };
    let mut expanded = std::collections::BTreeSet::new();
    for b in solved {
        policy.upper += b.p * b.upper;
        policy.complete &= b.complete;
        policy.expansions += b.expansions;
        policy.completions += b.completions;
        policy.branch_readings.push(b.readings);
        policy.beliefs += b.beliefs;
        total.mix(b.p, &b.stats);
        policy.first_actions.push((b.p, b.action));
        policy.decisions.extend(b.decisions);
        expanded.extend(b.expanded);
    }
    policy.evaluation = total.evaluation();
    if policy.complete {
        policy.upper = policy.evaluation.total_reward;
    }
    policy.states_expanded = expanded.len();
    policy.collapsed = total.collapsed;
    policy.error_bound = total.collapsed * value_range(g);
    policy
}

/// The widest range a policy's total reward can have in the cell: every step the runtime
/// allows at the costliest outcome, then the failure penalty. Where the planner took a
/// nearly certain value as certain, the true value differs by at most the mass moved
/// times this.
fn value_range(g: &Graph) -> f64 {
    let costliest = g
        .actions
        .iter()
        .flat_map(|a| &a.outcomes)
        .map(|o| -o.reward)
        .fold(0.0, f64::max);
    step_limit(g.parts.len()) as f64 * costliest + g.failure_penalty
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
    /// Mass of the outcome's posterior moved onto a settled value (chance-learnt).
    lost: f64,
    /// The outcome returns to the belief the action was taken in.
    looped: bool,
}

/// A belief after an outcome: P(outcome), the knowledge and priors after it, and the mass
/// moved onto a settled value.
struct After {
    p: f64,
    knowledge: Knowledge,
    priors: Vec<f64>,
    lost: f64,
}

impl<S: Space> Solver<'_, S> {
    fn g(&self) -> &Graph {
        self.space.graph()
    }

    /// The state's actions, made on demand (and checked to be trackable once).
    fn expand(&mut self, state: usize) -> Result<(), SearchError<S::Error>> {
        if !self.expanded.insert(state) {
            return Ok(());
        }
        self.space.expand(state).map_err(SearchError::Space)?;
        let g = self.space.graph();
        for &ai in &g.states[state].actions {
            check_action(g, &g.actions[ai])?;
            self.chance |= by_chance(&g.actions[ai]);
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
            let twin = self.prior_bits(&priors);
            if !seen.insert((state, k.clone(), twin)) {
                continue;
            }
            let action = self.value(state, k.clone(), priors.clone())?.action;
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
                marginals: if self.chance {
                    marginals(&k, &priors)
                } else {
                    vec![]
                },
                action,
            });
            let Some(ai) = action else { continue };
            let Some(kk) = k.extended(&self.action_vars[ai]) else {
                continue;
            };
            let outcomes = self.g().actions[ai].outcomes.clone();
            for o in outcomes.iter().rev() {
                let next = self.step(&kk, &self.g().actions[ai], o, &priors)?;
                if next.p > 0.0 {
                    stack.push((o.next, next.knowledge, next.priors));
                }
            }
        }
        Ok(out)
    }

    /// What identifies a belief's priors in the memo: every prior when failures can teach
    /// by degrees, else only the twins' (the others never change within a branch).
    fn prior_bits(&self, priors: &[f64]) -> Vec<u64> {
        if self.chance {
            priors.iter().map(|p| p.to_bits()).collect()
        } else {
            self.twins.prior_key(priors)
        }
    }

    /// P(outcome), the knowledge after it (renamed as the outcome says) and the priors in
    /// the new naming; a chance outcome also moves the prior of the variable it teaches
    /// about, settling it when nearly certain.
    fn step(
        &self,
        kk: &Knowledge,
        a: &crate::model::graph::Action,
        o: &Outcome,
        priors: &[f64],
    ) -> Result<After, SolveError> {
        let (p, mut after) = kk.observe(o, priors, self.n);
        let mut priors = priors.to_vec();
        let mut lost = 0.0;
        if self.chance
            && p > 0.0
            && let Some((v, l0, l1)) = self.taught(kk, o, &priors, a)?
        {
            let q = priors[v];
            let post = q * l1 / (q * l1 + (1.0 - q) * l0);
            let minority = post.min(1.0 - post);
            if minority < CERTAIN_BELOW || self.depth >= MAX_CHANCE_DEPTH {
                after = after.with_facts(&[(v, post > 0.5)]);
                lost = minority;
                priors[v] = self.priors[v];
            } else {
                priors[v] = post;
            }
        }
        if o.relabel.is_identity() {
            let knowledge = after.relevant(self.g(), o.next);
            if self.chance {
                self.forget(&knowledge, o.next, &mut priors);
            }
            return Ok(After {
                p,
                knowledge,
                priors,
                lost,
            });
        }
        // Rename first: the next state's removed parts are named the new way.
        let map = o.relabel.var_map(self.n);
        let knowledge = after.permuted(&map).relevant(self.g(), o.next);
        Ok(After {
            p,
            knowledge,
            priors: permute_priors(&priors, &map),
            lost,
        })
    }

    /// The variable whose weights outcome `o` changes by other than a common factor, with
    /// P(o | false) and P(o | true), among the entries of `kk` the outcome leaves possible;
    /// `None` when it changes none (it rules entries out at most). A likelihood over
    /// several variables that does not reduce to one is refused.
    fn taught(
        &self,
        kk: &Knowledge,
        o: &Outcome,
        priors: &[f64],
        a: &crate::model::graph::Action,
    ) -> Result<Option<(usize, f64, f64)>, SolveError> {
        let l = kk.likelihoods(o);
        let live: Vec<usize> = (0..l.len())
            .filter(|&k| kk.feasible[k] && l[k] > 0.0 && kk.weight(k, priors) > 0.0)
            .collect();
        let same = |x: f64, y: f64| (x - y).abs() <= 1e-12 * x.abs().max(y.abs());
        let Some(&first) = live.first() else {
            return Ok(None);
        };
        if live.iter().all(|&k| same(l[k], l[first])) {
            return Ok(None);
        }
        for (b, &v) in kk.vars.iter().enumerate() {
            let mut by_bit: [Option<f64>; 2] = [None, None];
            let explains = live.iter().all(|&k| {
                let slot = &mut by_bit[k >> b & 1];
                match *slot {
                    Some(x) => same(x, l[k]),
                    None => {
                        *slot = Some(l[k]);
                        true
                    }
                }
            });
            if let (true, [Some(l0), Some(l1)]) = (explains, by_bit) {
                return Ok(Some((v, l0, l1)));
            }
        }
        Err(SolveError::NotDeterministic(Nondeterminism::Entangled(
            self.g().action_label(a),
        )))
    }

    /// Priors of variables that no longer matter in state `s` return to the branch's, so
    /// that beliefs differing only in what failures taught about a part now gone are one.
    fn forget(&self, k: &Knowledge, s: usize, priors: &mut [f64]) {
        let removed = &self.g().states[s].removed;
        for (v, h) in self.g().hidden.iter().enumerate() {
            let gone = removed.contains(&h.part) || h.with.is_some_and(|w| removed.contains(&w));
            let known = k.vars.contains(&v) || k.fixed.iter().any(|f| f.0 == v);
            if gone && !known {
                priors[v] = self.priors[v];
            }
        }
    }

    /// The memo key of a belief, and the renaming that made it canonical.
    fn key(&self, state: usize, k: &Knowledge, priors: &[f64]) -> (Key, Vec<usize>, Vec<f64>) {
        if self.twins.classes.is_empty() {
            return (
                (state, k.clone(), self.prior_bits(priors)),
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

    /// The outcomes of action `ai` with positive probability from belief `here` (state,
    /// kk, priors), or `None` when the action cannot be part of an optimal plan: a certain
    /// outcome that removes nothing and teaches nothing (at most the tool changes) would
    /// only loop, and one that returns to another belief on the recursion stack is a
    /// cycle. An uncertain return to `here` itself is a retry, kept and marked `looped`.
    fn steps(
        &self,
        here: &Key,
        state: usize,
        ai: usize,
        kk: &Knowledge,
        pc: &[f64],
    ) -> Result<Option<Vec<Step>>, SolveError> {
        let g = self.g();
        let a = &g.actions[ai];
        let mut out = vec![];
        let mut looping = 0.0;
        for o in &a.outcomes {
            let next = self.step(kk, a, o, pc)?;
            if next.p <= 0.0 {
                continue;
            }
            let live = g.states[o.next].terminal.is_none();
            let same_parts = live && g.states[o.next].removed == g.states[state].removed;
            let key = live.then(|| self.key(o.next, &next.knowledge, &next.priors).0);
            let looped = key.as_ref() == Some(here);
            let certain = next.p >= 1.0 - 1e-12;
            let cycle = !looped && key.is_some_and(|k| self.open.contains(&k));
            if looped {
                looping += next.p;
            }
            // Every outcome back where it started: the action can only repeat.
            if (same_parts && next.knowledge == *kk && certain) || looping >= 1.0 - 1e-12 || cycle {
                return Ok(None);
            }
            out.push(Step {
                p: next.p,
                reward: o.reward,
                next: o.next,
                time: outcome_time(g, a.kind, a.part, o.result, o.reward),
                after: next.knowledge,
                priors: next.priors,
                lost: next.lost,
                looped,
            });
        }
        Ok(Some(out))
    }

    /// An optimistic bound on an action's value: its rewards plus each outcome state's
    /// bound, a retry closed as its fixed point.
    fn bound(&self, steps: &[Step]) -> f64 {
        let (mut sum, mut stay) = (0.0, 0.0);
        for s in steps {
            if s.looped {
                stay += s.p;
                sum += s.p * s.reward;
            } else {
                sum += s.p * (s.reward + self.space.value_bound(s.next, &s.after, &s.priors));
            }
        }
        sum / (1.0 - stay)
    }

    /// The value of a belief and the best action in the caller's naming.
    fn value(
        &mut self,
        state: usize,
        k: Knowledge,
        priors: Vec<f64>,
    ) -> Result<Valued, SearchError<S::Error>> {
        match self.g().states[state].terminal {
            Some(Terminal::Goal) => return Ok(Valued::terminal(Stats::GOAL)),
            Some(Terminal::Failure) => return Ok(Valued::terminal(Stats::FAILURE)),
            None => {}
        }
        let (key, parts, pc) = self.key(state, &k, &priors);
        // The canonical action, named back for the caller (inverse of the part map).
        let back = |g: &Graph, e: &Entry| Valued {
            stats: e.stats,
            action: e.action.and_then(|a| {
                let part = a
                    .part
                    .map(|p| parts.iter().position(|&q| q == p).unwrap_or(p));
                ActionKey { part, ..a }.find(g, state).map(|x| x.id)
            }),
            upper: e.upper,
            complete: e.complete,
        };
        if let Some(e) = self.memo.get(&key) {
            return Ok(back(self.g(), e));
        }
        self.expand(state)?;
        self.open.insert(key.clone());
        self.depth += 1;
        let result = self.choose(state, &key, &pc);
        self.depth -= 1;
        self.open.remove(&key);
        let result = result?;
        let valued = back(self.g(), &result);
        self.memo.insert(key, result);
        Ok(valued)
    }

    /// Takes one belief from the budget: `false` when none is left, and the belief follows
    /// its best-bound action alone.
    fn spend(&mut self) -> bool {
        match &mut self.budget {
            Some(0) => {
                self.completions += 1;
                false
            }
            Some(left) => {
                *left -= 1;
                self.expansions += 1;
                true
            }
            None => {
                self.expansions += 1;
                true
            }
        }
    }

    /// The best action at a belief (canonical naming) and its value: branch and bound over
    /// the state's actions (past the budget, the best-bound action alone).
    fn choose(
        &mut self,
        state: usize,
        key: &Key,
        pc: &[f64],
    ) -> Result<Entry, SearchError<S::Error>> {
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
            let Some(steps) = self.steps(key, state, ai, &kk, pc)? else {
                continue;
            };
            let bound = self.bound(&steps);
            candidates.push((pos, ai, steps, bound));
        }
        // An inspection is no progress: it never keeps giving up from being allowed.
        let alternative = candidates
            .iter()
            .any(|c| self.g().actions[c.1].kind != ActionKind::Inspect);
        for (pos, ai) in give_ups {
            if !give_up::allowed(self.g(), state, &kc, pc, alternative) {
                continue;
            }
            if let Some(steps) = self.steps(key, state, ai, &kc, pc)? {
                let bound = steps.iter().map(|s| s.p * s.reward).sum();
                candidates.push((pos, ai, steps, bound));
            }
        }
        // The most promising first, so that the best is found early and the bounds skip
        // the rest. The choice does not depend on this order: the highest value, and of
        // values within 1e-9 of it the action first in the state's list. A skipped action
        // could not have been chosen: its bound is below the best found by more than
        // 1e-9, or at most 1e-9 above it while it comes later in the list.
        candidates.sort_by(|x, y| y.3.total_cmp(&x.3).then(x.0.cmp(&y.0)));
        let weigh_all = self.spend();
        let mut solved: Vec<(usize, Stats, usize)> = vec![];
        let mut best: Option<(f64, usize)> = None;
        // The upper bound: the best of the solved actions' and the unweighed ones' bounds.
        let mut upper = f64::NEG_INFINITY;
        let mut complete = true;
        for (pos, ai, steps, bound) in candidates {
            if !weigh_all && !solved.is_empty() {
                upper = upper.max(bound);
                complete = false;
                continue;
            }
            if let Some((v, at)) = best
                && (bound < v - 1e-9 || (bound <= v + 1e-9 && pos > at))
            {
                upper = upper.max(bound);
                continue;
            }
            let mut stats = Stats::default();
            let mut stay = vec![];
            let mut high = 0.0;
            for s in steps {
                if s.looped {
                    stay.push((s.p, s.reward, s.time));
                    continue;
                }
                let next = self.value(s.next, s.after, s.priors)?;
                stats.add(s.p, s.reward, s.time, &next.stats);
                stats.collapse(s.p, s.lost);
                high += s.p * (s.reward + next.upper);
                complete &= next.complete;
            }
            if !stay.is_empty() {
                stats = stats.closed_loop(&stay);
                let p: f64 = stay.iter().map(|l| l.0).sum();
                let pr: f64 = stay.iter().map(|l| l.0 * l.1).sum();
                high = (high + pr) / (1.0 - p);
            }
            upper = upper.max(high);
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
        Ok(match best {
            None => Entry {
                stats: Stats::FAILURE,
                action: None,
                upper: Stats::FAILURE.value,
                complete: true,
            },
            Some((stats, a)) => Entry {
                stats,
                action: Some(ActionKey::of(&self.g().actions[a])),
                // Nothing left open: the bound is the value (the skipped actions' bounds
                // exceed it by at most the 1e-9 of the tie rule).
                upper: if complete {
                    stats.value
                } else {
                    upper.max(stats.value)
                },
                complete,
            },
        })
    }
}

/// P(variable true) for every hidden variable in a belief: the table's weighted entries,
/// settled values, and the priors of the rest. What the runtime matches its own belief
/// against when failures teach by degrees.
pub fn marginals(k: &Knowledge, priors: &[f64]) -> Vec<f64> {
    let weights: Vec<f64> = (0..k.feasible.len())
        .map(|j| {
            if k.feasible[j] {
                k.weight(j, priors)
            } else {
                0.0
            }
        })
        .collect();
    let total: f64 = weights.iter().sum();
    (0..priors.len())
        .map(|v| {
            if let Some(&(_, x)) = k.fixed.iter().find(|f| f.0 == v) {
                return if x { 1.0 } else { 0.0 };
            }
            match k.vars.iter().position(|&w| w == v) {
                Some(b) if total > 0.0 => {
                    weights
                        .iter()
                        .enumerate()
                        .filter(|(j, _)| j >> b & 1 == 1)
                        .map(|(_, w)| w)
                        .sum::<f64>()
                        / total
                }
                _ => priors[v],
            }
        })
        .collect()
}
