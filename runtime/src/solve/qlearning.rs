//! `belief-qlearning`: tabular Q-learning over beliefs. Each episode draws the hidden
//! conditions from the scenario's priors once and keeps them, and the agent's state is the
//! graph state plus what the filter has established (the assignments still consistent with
//! the outcomes). It learns the belief problem - with enough episodes the exact planner's
//! optimum - not the paper's expectation-MDP (that is `expectation.rs`, `qlearning`).
//! Seeded: the same seed gives the same table.

use super::deterministic::plan;
use super::{Evaluation, SolveError, Stats, give_up, outcome_time};
use crate::model::graph::{Action, ActionKind, Graph, Outcome, Terminal};
use crate::model::knowledge::Knowledge;
use crate::model::limits::{MAX_ENUMERATED_VARS, step_limit};
use std::collections::BTreeMap;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Config {
    pub episodes: usize,
    pub gamma: f64,
    /// The initial learning rate of every Q entry, multiplied by `decay` at each visit of it
    /// (floor 0.01).
    pub alpha: f64,
    pub decay: f64,
    pub seed: u64,
}

impl Default for Config {
    /// The paper's settings: gamma 0.99, learning rate 0.7 with decay, 5,000 episodes.
    fn default() -> Self {
        Config {
            episodes: 5000,
            gamma: 0.99,
            alpha: 0.7,
            decay: 0.99,
            seed: 1,
        }
    }
}

type Key = (usize, Knowledge);

/// The actions worth trying in a belief: the paper's preq with delta = 0 under what the
/// filter knows - some chance of removing a part (or reaching a terminal) - plus giving up.
/// Giving up is offered as the graph's `give_up` mode says (`give_up::allowed`).
fn available(g: &Graph, s: usize, k: &Knowledge, priors: &[f64]) -> Vec<usize> {
    let n = g.hidden.len();
    let removed = &g.states[s].removed;
    let mut out: Vec<usize> = vec![];
    for ai in give_up::last(g, s) {
        let a = &g.actions[ai];
        let ok = if a.kind == ActionKind::GiveUp {
            give_up::allowed(g, s, k, priors, !out.is_empty())
        } else {
            progress_possible(g, a, k, priors, n, removed)
        };
        if ok {
            out.push(ai);
        }
    }
    out
}

/// Some outcome of `a` that changes the parts (or ends the episode) is possible under `k`.
fn progress_possible(
    g: &Graph,
    a: &Action,
    k: &Knowledge,
    priors: &[f64],
    n: usize,
    removed: &[usize],
) -> bool {
    let Some(kk) = k.extended(&Knowledge::action_vars(a)) else {
        return false;
    };
    a.outcomes.iter().any(|o| {
        let progress = g.states[o.next].terminal.is_some() || g.states[o.next].removed != *removed;
        progress && kk.observe(o, priors, n).0 > 0.0
    })
}

pub struct QPolicy {
    /// Per belief: (action, Q value, visits).
    pub q: BTreeMap<Key, Vec<(usize, f64, u32)>>,
    pub evaluation: Evaluation,
}

fn sample_truth(rng: &mut fastrand::Rng, priors: &[f64]) -> Vec<bool> {
    priors.iter().map(|&p| rng.f64() < p).collect()
}

/// The outcome the world produces for action `a` under `truth`.
fn sample_outcome<'g>(
    rng: &mut fastrand::Rng,
    a: &'g Action,
    truth: &[bool],
) -> Option<&'g Outcome> {
    let mut x = rng.f64();
    for o in &a.outcomes {
        let p = o.probability(truth);
        if x < p {
            return Some(o);
        }
        x -= p;
    }
    a.outcomes.iter().rfind(|o| o.probability(truth) > 0.0)
}

/// What the filter knows after seeing outcome `o` of `a` from knowledge `k`.
pub(crate) fn learn(g: &Graph, k: &Knowledge, a: &Action, o: &Outcome) -> Knowledge {
    let n = g.hidden.len();
    k.extended(&Knowledge::action_vars(a))
        .unwrap_or_else(|| k.clone())
        .restricted(n, |h| o.probability(h) > 0.0)
        .relevant(g, o.next)
}

pub fn solve(g: &Graph, priors: &[f64], cfg: Config) -> Result<QPolicy, SolveError> {
    let n = g.hidden.len();
    if g.has_relabels() {
        return Err(SolveError::Symmetric);
    }
    if n > MAX_ENUMERATED_VARS {
        return Err(SolveError::TooManyVariables(n));
    }
    let mut rng = fastrand::Rng::with_seed(cfg.seed);
    let mut q: BTreeMap<Key, Vec<(usize, f64, u32)>> = BTreeMap::new();
    let init = |s: usize, k: &Knowledge| -> Vec<(usize, f64, u32)> {
        available(g, s, k, priors)
            .into_iter()
            .map(|a| (a, 0.0, 0))
            .collect()
    };
    let max_steps = step_limit(g.parts.len());
    for e in 0..cfg.episodes {
        let epsilon = (1.0 - e as f64 / cfg.episodes.max(1) as f64).max(0.05);
        let truth = sample_truth(&mut rng, priors);
        // Ideal start readings are facts the filter starts from (the camera saw it).
        let (mut s, mut k) = (
            g.start,
            Knowledge::default().with_facts(&Knowledge::ideal_facts(g, &truth)),
        );
        for _ in 0..max_steps {
            if g.states[s].terminal.is_some() {
                break;
            }
            let row = q
                .entry((s, k.clone()))
                .or_insert_with(|| init(s, &k))
                .clone();
            if row.is_empty() {
                break;
            }
            let pick = if rng.f64() < epsilon {
                rng.usize(0..row.len())
            } else {
                greedy(&row)
            };
            let ai = row[pick].0;
            let a = &g.actions[ai];
            let Some(o) = sample_outcome(&mut rng, a, &truth) else {
                break;
            };
            let k2 = learn(g, &k, a, o);
            let future = match g.states[o.next].terminal {
                Some(_) => 0.0,
                None => {
                    let next = q
                        .entry((o.next, k2.clone()))
                        .or_insert_with(|| init(o.next, &k2));
                    // Unvisited entries are not evidence; an empty row means only giving up.
                    next.iter()
                        .filter(|x| x.2 > 0)
                        .map(|x| x.1)
                        .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))
                        .unwrap_or(0.0)
                }
            };
            let entry = &mut q.get_mut(&(s, k.clone())).expect("row just inserted")[pick];
            // The learning rate decays with the visits of this entry (a stochastic-
            // approximation schedule), so rarely seen beliefs still learn quickly.
            let rate = (cfg.alpha * cfg.decay.powi(entry.2 as i32)).max(0.01);
            entry.1 += rate * (o.reward + cfg.gamma * future - entry.1);
            entry.2 += 1;
            s = o.next;
            k = k2;
        }
    }
    let mut policy = QPolicy {
        q,
        evaluation: Evaluation::default(),
    };
    policy.evaluation = policy.evaluate(g, priors)?;
    Ok(policy)
}

/// The index of the best entry, preferring entries tried at least once (untried ones
/// keep their optimistic initial 0); ties go to the first (graph order).
fn greedy(row: &[(usize, f64, u32)]) -> usize {
    let mut best: Option<usize> = None;
    for (i, x) in row.iter().enumerate() {
        let better = match best {
            None => true,
            Some(b) => {
                (x.2 > 0, x.1) > (row[b].2 > 0, row[b].1 + 1e-12) && !(x.2 == 0 && row[b].2 > 0)
            }
        };
        if better {
            best = Some(i);
        }
    }
    best.unwrap_or(0)
}

impl QPolicy {
    /// The greedy action in a belief; where training never went, the deterministic
    /// baseline's plan under the most nominal consistent assignment.
    pub fn act(&self, g: &Graph, s: usize, k: &Knowledge) -> Option<usize> {
        match self.q.get(&(s, k.clone())) {
            Some(row) if row.iter().any(|x| x.2 > 0) => Some(row[greedy(row)].0),
            _ => {
                let assumed = k
                    .most_nominal(g.hidden.len())
                    .unwrap_or_else(|| vec![false; g.hidden.len()]);
                plan(g, s, &assumed).or_else(|| {
                    g.states[s]
                        .actions
                        .iter()
                        .copied()
                        .find(|&a| g.actions[a].kind == ActionKind::GiveUp)
                })
            }
        }
    }

    /// Exact evaluation: every hidden assignment played out with its prior probability.
    pub fn evaluate(&self, g: &Graph, priors: &[f64]) -> Result<Evaluation, SolveError> {
        let mut total = Stats::default();
        for (p, truth) in super::assignments(priors) {
            let k = Knowledge::default().with_facts(&Knowledge::ideal_facts(g, &truth));
            let stats = self.play(g, g.start, &k, &truth, 0);
            total.mix(p, &stats);
        }
        Ok(total.evaluation())
    }

    fn play(&self, g: &Graph, s: usize, k: &Knowledge, truth: &[bool], depth: usize) -> Stats {
        match g.states[s].terminal {
            Some(Terminal::Goal) => return Stats::GOAL,
            Some(Terminal::Failure) => return Stats::FAILURE,
            None => {}
        }
        let give_up = g.states[s]
            .actions
            .iter()
            .copied()
            .find(|&a| g.actions[a].kind == ActionKind::GiveUp);
        let chosen = if depth >= step_limit(g.parts.len()) {
            give_up
        } else {
            self.act(g, s, k)
        };
        let Some(ai) = chosen else {
            return Stats::FAILURE;
        };
        let a = &g.actions[ai];
        let mut stats = Stats::default();
        for o in &a.outcomes {
            let p = o.probability(truth);
            if p > 0.0 {
                let next = self.play(g, o.next, &learn(g, k, a, o), truth, depth + 1);
                stats.add(
                    p,
                    o.reward,
                    outcome_time(g, a.kind, a.part, o.result, o.reward),
                    &next,
                );
            }
        }
        stats
    }
}
