//! The paper's planner (Sec. VI), literally: tabular Q-learning on the **expectation-MDP**.
//! Its states are the graph states; an action's outcome probabilities are the hidden
//! conditions averaged over the scenario's priors (so a failed attempt on a screw that may
//! be stuck looks like bad luck that retrying may undo). At execution a Bayesian filter
//! tracks what the outcomes revealed and the agent acts on the most likely state: parts
//! the filter believes missing count as removed (psi_ij = 1 for all j, as the paper's
//! O_missing says), and the paper's preq with delta = 0 keeps only actions the filter
//! still gives a chance of removing their part (a screw found stuck is not tried again).
//! What this gives up against the belief-space planners is the point of the comparison:
//! the table cannot tell "screw1 was found stuck" from "nothing is known yet".

use super::deterministic::plan;
use super::qlearning::{Config, learn};
use super::{Evaluation, SolveError, Stats, give_up, outcome_time};
use crate::model::graph::{Action, ActionKind, ActionResult, Graph, Outcome, Terminal};
use crate::model::key::ActionKey;
use crate::model::knowledge::Knowledge;
use crate::model::limits::{MAX_ENUMERATED_VARS, step_limit};
use std::collections::BTreeMap;

/// Per action id, the probability of each of its outcomes with the hidden variables
/// averaged over `priors` (independent): the expectation-MDP's transition function.
pub fn marginals(g: &Graph, priors: &[f64]) -> Vec<Vec<f64>> {
    g.actions
        .iter()
        .map(|a| a.outcomes.iter().map(|o| marginal(o, priors)).collect())
        .collect()
}

/// P(outcome) under independent priors, enumerating only the variables its cases read.
fn marginal(o: &Outcome, priors: &[f64]) -> f64 {
    let mut vars: Vec<usize> = o.cases.iter().flat_map(|c| c.vars.clone()).collect();
    vars.sort_unstable();
    vars.dedup();
    let mut h = vec![false; priors.len()];
    let mut total = 0.0;
    for k in 0..1usize << vars.len() {
        let mut w = 1.0;
        for (b, &v) in vars.iter().enumerate() {
            h[v] = k >> b & 1 == 1;
            w *= if h[v] { priors[v] } else { 1.0 - priors[v] };
        }
        if w > 0.0 {
            total += w * o.probability(&h);
        }
    }
    total
}

/// Whether outcome `o` of an action taken in state `s` removes its part or ends the
/// episode: what preq asks of an action (finding a part absent removes nothing).
fn progresses(g: &Graph, s: usize, o: &Outcome) -> bool {
    o.result != ActionResult::Absent
        && (g.states[o.next].terminal.is_some() || g.states[o.next].removed != g.states[s].removed)
}

/// The expectation-MDP's actions in state `s`: preq with delta = 0 under the averaged
/// model, giving up as the graph's mode allows (with no belief: only where nothing else is
/// possible, for `never` and `unreachable`).
fn mdp_actions(g: &Graph, s: usize, p: &[Vec<f64>], priors: &[f64]) -> Vec<usize> {
    let mut out = vec![];
    for ai in give_up::last(g, s) {
        let a = &g.actions[ai];
        let ok = if a.kind == ActionKind::GiveUp {
            give_up::allowed(g, s, &Knowledge::default(), priors, !out.is_empty())
        } else {
            a.outcomes
                .iter()
                .zip(&p[ai])
                .any(|(o, &q)| q > 0.0 && (progresses(g, s, o) || o.result == ActionResult::Absent))
        };
        if ok {
            out.push(ai);
        }
    }
    out
}

/// Q*(s, a) of the expectation-MDP by value iteration (discount `gamma`), per non-terminal
/// state its actions in `mdp_actions` order: what Q-learning converges to, for tests.
pub fn value_iteration(g: &Graph, priors: &[f64], gamma: f64) -> Vec<Vec<(usize, f64)>> {
    let p = marginals(g, priors);
    let acts: Vec<Vec<usize>> = (0..g.states.len())
        .map(|s| match g.states[s].terminal {
            Some(_) => vec![],
            None => mdp_actions(g, s, &p, priors),
        })
        .collect();
    let mut v = vec![0.0f64; g.states.len()];
    let q_of = |v: &[f64], ai: usize| -> f64 {
        let a = &g.actions[ai];
        a.outcomes
            .iter()
            .zip(&p[ai])
            .map(|(o, &q)| q * (o.reward + gamma * v[o.next]))
            .sum()
    };
    for _ in 0..100_000 {
        let mut delta = 0.0f64;
        for s in 0..g.states.len() {
            if acts[s].is_empty() {
                continue;
            }
            let best = acts[s]
                .iter()
                .map(|&ai| q_of(&v, ai))
                .fold(f64::NEG_INFINITY, f64::max);
            delta = delta.max((best - v[s]).abs());
            v[s] = best;
        }
        if delta < 1e-10 {
            break;
        }
    }
    acts.iter()
        .map(|row| row.iter().map(|&ai| (ai, q_of(&v, ai))).collect())
        .collect()
}

/// A graph state by what it is: removed parts, destroyed parts, mounted tool.
type StateKey = (Vec<usize>, Vec<usize>, Option<usize>);

/// The learnt table: per graph state, (action, Q value, visits).
#[derive(Clone, Debug, Default)]
pub struct ExpectationPolicy {
    pub q: BTreeMap<usize, Vec<(usize, f64, u32)>>,
    pub evaluation: Evaluation,
    /// Graph states by (removed, destroyed, tool): where the most likely state is looked up.
    index: BTreeMap<StateKey, usize>,
}

/// The outcome the averaged model produces for action `ai`.
fn sample<'g>(rng: &mut fastrand::Rng, a: &'g Action, p: &[f64]) -> Option<&'g Outcome> {
    let mut x = rng.f64();
    for (o, &q) in a.outcomes.iter().zip(p) {
        if x < q {
            return Some(o);
        }
        x -= q;
    }
    a.outcomes
        .iter()
        .zip(p)
        .rfind(|(_, q)| **q > 0.0)
        .map(|x| x.0)
}

/// The best entry tried at least once (ties: the first, graph order).
fn greedy(row: &[(usize, f64, u32)], ok: impl Fn(usize) -> bool) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for &(a, q, visits) in row {
        if visits > 0 && ok(a) && best.is_none_or(|(_, b)| q > b + 1e-12) {
            best = Some((a, q));
        }
    }
    best.map(|b| b.0)
}

/// Trains the table on the expectation-MDP (gamma, a learning rate per entry decaying at
/// each visit, epsilon-greedy from 1 to 0.05) and evaluates its policy with the filter.
pub fn solve(g: &Graph, priors: &[f64], cfg: Config) -> Result<ExpectationPolicy, SolveError> {
    if g.has_relabels() {
        return Err(SolveError::Symmetric);
    }
    if g.hidden.len() > MAX_ENUMERATED_VARS {
        return Err(SolveError::TooManyVariables(g.hidden.len()));
    }
    let p = marginals(g, priors);
    let mut rng = fastrand::Rng::with_seed(cfg.seed);
    let mut q: BTreeMap<usize, Vec<(usize, f64, u32)>> = BTreeMap::new();
    let row = |s: usize| -> Vec<(usize, f64, u32)> {
        mdp_actions(g, s, &p, priors)
            .into_iter()
            .map(|a| (a, 0.0, 0))
            .collect()
    };
    let max_steps = step_limit(g.parts.len());
    for e in 0..cfg.episodes {
        let epsilon = (1.0 - e as f64 / cfg.episodes.max(1) as f64).max(0.05);
        let mut s = g.start;
        for _ in 0..max_steps {
            if g.states[s].terminal.is_some() {
                break;
            }
            let r = q.entry(s).or_insert_with(|| row(s)).clone();
            if r.is_empty() {
                break;
            }
            let pick = if rng.f64() < epsilon {
                rng.usize(0..r.len())
            } else {
                let best = greedy(&r, |_| true);
                best.and_then(|b| r.iter().position(|x| x.0 == b))
                    .unwrap_or(0)
            };
            let ai = r[pick].0;
            let Some(o) = sample(&mut rng, &g.actions[ai], &p[ai]) else {
                break;
            };
            let future = match g.states[o.next].terminal {
                Some(_) => 0.0,
                None => q
                    .entry(o.next)
                    .or_insert_with(|| row(o.next))
                    .iter()
                    .filter(|x| x.2 > 0)
                    .map(|x| x.1)
                    .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))
                    .unwrap_or(0.0),
            };
            let entry = &mut q.get_mut(&s).expect("row just inserted")[pick];
            let rate = (cfg.alpha * cfg.decay.powi(entry.2 as i32)).max(0.01);
            entry.1 += rate * (o.reward + cfg.gamma * future - entry.1);
            entry.2 += 1;
            s = o.next;
        }
    }
    let mut policy = ExpectationPolicy::new(g, q);
    if exactly_evaluable(g) {
        policy.evaluation = policy.evaluate(g, priors);
    }
    Ok(policy)
}

/// Exact evaluation follows the filter by consistency with the outcomes, which is the
/// Bayesian filter only when feedback and readings are ideal; otherwise the policy is
/// evaluated by simulation through the runtime (`planner::solve`).
pub fn exactly_evaluable(g: &Graph) -> bool {
    g.observers.feedback.as_ref().is_some_and(|f| f.is_ideal())
        && g.observers.direct.iter().all(|r| r.is_ideal())
}

impl ExpectationPolicy {
    pub fn new(g: &Graph, q: BTreeMap<usize, Vec<(usize, f64, u32)>>) -> ExpectationPolicy {
        let index = g
            .states
            .iter()
            .filter(|s| s.terminal.is_none())
            .map(|s| ((s.removed.clone(), s.destroyed.clone(), s.tool), s.id))
            .collect();
        ExpectationPolicy {
            q,
            evaluation: Evaluation::default(),
            index,
        }
    }

    /// The learnt greedy action of graph state `s` in the expectation-MDP (no filter).
    pub fn greedy_action(&self, s: usize) -> Option<usize> {
        self.q.get(&s).and_then(|row| greedy(row, |_| true))
    }

    /// The most likely graph state: `s` with the parts the filter believes missing
    /// (probability above one half under `k` and `priors`) counted as removed, where the
    /// graph has that state; else `s`.
    fn likeliest(&self, g: &Graph, s: usize, k: &Knowledge, priors: &[f64]) -> usize {
        let st = &g.states[s];
        let mut removed = st.removed.clone();
        for (v, h) in g.hidden.iter().enumerate() {
            if h.kind == "missing"
                && !removed.contains(&h.part)
                && probability_true(k, priors, v) > 0.5
            {
                removed.push(h.part);
            }
        }
        removed.sort_unstable();
        if removed == st.removed {
            return s;
        }
        self.index
            .get(&(removed, st.destroyed.clone(), st.tool))
            .copied()
            .unwrap_or(s)
    }

    /// The action in graph state `s`, the filter knowing `k` (facts included) under
    /// `priors`: the greedy action of the most likely state's row among those preq
    /// (delta = 0) admits under the filter; where training never reached, the baseline.
    pub fn act(&self, g: &Graph, s: usize, k: &Knowledge, priors: &[f64]) -> Option<usize> {
        let n = g.hidden.len();
        let feasible = |a: &Action| -> bool {
            let Some(kk) = k.extended(&Knowledge::action_vars(a)) else {
                return false;
            };
            a.outcomes
                .iter()
                .any(|o| progresses(g, s, o) && kk.observe(o, priors, n).0 > 0.0)
        };
        let here = |ai: usize| ActionKey::of(&g.actions[ai]).find(g, s);
        let alternative = g.states[s]
            .actions
            .iter()
            .any(|&ai| g.actions[ai].kind != ActionKind::GiveUp && feasible(&g.actions[ai]));
        let ok = |ai: usize| match here(ai) {
            Some(a) if a.kind == ActionKind::GiveUp => {
                give_up::allowed(g, s, k, priors, alternative)
            }
            Some(a) => feasible(a),
            None => false,
        };
        let give_up_action = || {
            g.states[s]
                .actions
                .iter()
                .copied()
                .find(|&a| g.actions[a].kind == ActionKind::GiveUp)
        };
        // Nothing can reach the goal any more: every further action would be wasted.
        if give_up::unreachable(g, s, k, priors) {
            return give_up_action();
        }
        let ml = self.likeliest(g, s, k, priors);
        let chosen = self
            .q
            .get(&ml)
            .and_then(|row| greedy(row, ok))
            .and_then(|ai| here(ai).map(|a| a.id));
        chosen.or_else(|| {
            let assumed = k.most_nominal(n).unwrap_or_else(|| vec![false; n]);
            plan(g, s, &assumed).or_else(give_up_action)
        })
    }

    /// Exact evaluation: every hidden assignment played out with its prior probability.
    pub fn evaluate(&self, g: &Graph, priors: &[f64]) -> Evaluation {
        let mut total = Stats::default();
        for (p, truth) in super::assignments(priors) {
            let k = Knowledge::default().with_facts(&Knowledge::ideal_facts(g, &truth));
            total.mix(p, &self.play(g, g.start, &k, &truth, priors, 0));
        }
        total.evaluation()
    }

    fn play(
        &self,
        g: &Graph,
        s: usize,
        k: &Knowledge,
        truth: &[bool],
        priors: &[f64],
        depth: usize,
    ) -> Stats {
        match g.states[s].terminal {
            Some(Terminal::Goal) => return Stats::GOAL,
            Some(Terminal::Failure) => return Stats::FAILURE,
            None => {}
        }
        let chosen = if depth >= step_limit(g.parts.len()) {
            g.states[s]
                .actions
                .iter()
                .copied()
                .find(|&a| g.actions[a].kind == ActionKind::GiveUp)
        } else {
            self.act(g, s, k, priors)
        };
        let Some(ai) = chosen else {
            return Stats::FAILURE;
        };
        let a = &g.actions[ai];
        let mut stats = Stats::default();
        for o in &a.outcomes {
            let p = o.probability(truth);
            if p > 0.0 {
                let next = self.play(g, o.next, &learn(g, k, a, o), truth, priors, depth + 1);
                let t = outcome_time(g, a.kind, a.part, o.result, o.reward);
                stats.add(p, o.reward, t, &next);
            }
        }
        stats
    }
}

/// P(variable v is true) given the feasible assignments of `k`, weighted by the priors.
fn probability_true(k: &Knowledge, priors: &[f64], v: usize) -> f64 {
    if let Some(&(_, x)) = k.fixed.iter().find(|f| f.0 == v) {
        return if x { 1.0 } else { 0.0 };
    }
    let Some(b) = k.vars.iter().position(|&w| w == v) else {
        return priors[v];
    };
    let (mut total, mut hit) = (0.0, 0.0);
    for (j, &f) in k.feasible.iter().enumerate() {
        if f {
            let w = k.weight(j, priors);
            total += w;
            if j >> b & 1 == 1 {
                hit += w;
            }
        }
    }
    if total > 0.0 { hit / total } else { priors[v] }
}
