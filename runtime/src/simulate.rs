//! Monte Carlo execution of a policy against a simulated product: hidden conditions drawn
//! from the policy's priors (or fixed), start readings and action feedback drawn from the
//! observer models, the policy run through the same filter and executor as on a robot.
//! Episode i uses its own seeded generator, so results do not depend on the thread count.

use crate::model::graph::{Action, ActionKind, ActionResult, Graph, Outcome, Terminal};
use crate::model::key::ActionKey;
use crate::model::limits::step_limit;
use crate::model::observation::Observation;
use crate::policy::{Executor, Progress};
use crate::solve::{DISCOUNT, Evaluation, outcome_time};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;

#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    pub episodes: usize,
    pub seed: u64,
    /// Fixed hidden conditions (one per variable); `None`: drawn from the priors.
    pub truth: Option<Vec<bool>>,
}

/// One simulated disassembly.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Episode {
    pub time_s: f64,
    pub reward: f64,
    pub discounted: f64,
    pub success: bool,
    pub destroyed_value: f64,
    /// What happened, in order: the action and the report.
    pub steps: Vec<(ActionKey, Observation)>,
    /// Step by step, for people (only from [`traced`]): the start readings, then each
    /// action with its report, time and the belief after it.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub trace: Vec<TraceStep>,
}

/// One line of a traced run, like the paper's hardware runs (Sec. VII).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TraceStep {
    /// `remove screw1 (screwdriver)`, or `camera reads screw1_missing` for a start reading.
    pub action: String,
    /// What the cell reported (`moved`, `not_moved`, ...), or the reading (`true`/`false`).
    pub observation: String,
    /// This step's time and the time so far, s.
    pub time_s: f64,
    pub elapsed_s: f64,
    /// P(condition) after the step, for the conditions of parts still present.
    pub belief: Vec<(String, f64)>,
}

fn belief_now(g: &Graph, progress: &Progress, state: usize) -> Vec<(String, f64)> {
    if g.states[state].terminal.is_some() {
        return vec![];
    }
    let removed = &g.states[state].removed;
    g.hidden
        .iter()
        .enumerate()
        .filter(|(_, h)| !removed.contains(&h.part))
        .map(|(v, h)| (h.name.clone(), progress.belief.marginal(v)))
        .collect()
}

/// The distribution of outcomes over many episodes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    pub episodes: usize,
    pub mean_time: f64,
    pub std_time: f64,
    pub min_time: f64,
    pub p10: f64,
    pub p50: f64,
    pub p90: f64,
    pub max_time: f64,
    pub success_rate: f64,
    /// Mean value (seconds) of the parts destroyed per episode.
    pub destroyed_value: f64,
    pub mean_reward: f64,
    pub mean_discounted: f64,
    /// How often each first action was chosen, by label.
    pub first_actions: BTreeMap<String, usize>,
}

impl Summary {
    pub fn evaluation(&self) -> Evaluation {
        Evaluation {
            total_reward: self.mean_reward,
            value: self.mean_discounted,
            expected_time: self.mean_time,
            std_time: self.std_time,
            success_probability: self.success_rate,
        }
    }
}

/// A 64-bit mix (splitmix64) so that nearby seeds and episode numbers give unrelated streams.
fn mix(seed: u64, i: u64) -> u64 {
    let mut z = seed ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Draws one report from the observer model for a true result.
fn report(
    rng: &mut fastrand::Rng,
    g: &Graph,
    kind: ActionKind,
    result: ActionResult,
) -> Observation {
    let mut x = rng.f64();
    let mut last = Observation::None;
    for z in Observation::ALL {
        let l = z.likelihood(g, kind, result);
        if l <= 0.0 {
            continue;
        }
        last = z;
        if x < l {
            return z;
        }
        x -= l;
    }
    last
}

/// Episode `i` of a run with `seed`.
pub fn episode(exec: &Executor<'_>, seed: u64, i: u64, truth: Option<&[bool]>) -> Episode {
    played(exec, seed, i, truth, false)
}

/// Episode `i` of a run with `seed`, the same as [`episode`] gives, with its trace.
pub fn traced(exec: &Executor<'_>, seed: u64, i: u64, truth: Option<&[bool]>) -> Episode {
    played(exec, seed, i, truth, true)
}

fn played(exec: &Executor<'_>, seed: u64, i: u64, truth: Option<&[bool]>, trace: bool) -> Episode {
    let g = &exec.file.graph;
    let mut rng = fastrand::Rng::with_seed(mix(seed, i));
    let truth: Vec<bool> = match truth {
        Some(t) => t.to_vec(),
        None => exec.file.priors.iter().map(|&q| rng.f64() < q).collect(),
    };
    let mut progress = Progress::new(exec.file);
    let mut readings = vec![];
    for (r, d) in g.observers.direct.iter().enumerate() {
        let p = d.likelihood(truth[d.variable], true);
        let said = rng.f64() < p;
        if exec.read(&mut progress, r, said).is_err() {
            return continue_from(exec, progress, g.start, &truth, &mut rng, 0, false);
        }
        if trace {
            readings.push(TraceStep {
                action: format!("{} reads {}", d.observer, g.hidden[d.variable].name),
                observation: said.to_string(),
                time_s: 0.0,
                elapsed_s: 0.0,
                belief: vec![],
            });
        }
    }
    if let Some(last) = readings.last_mut() {
        last.belief = belief_now(g, &progress, g.start);
    }
    let mut ep = continue_from(
        exec,
        progress,
        g.start,
        &truth,
        &mut rng,
        step_limit(g.parts.len()) + 2,
        trace,
    );
    readings.append(&mut ep.trace);
    ep.trace = readings;
    ep
}

/// The expected remaining time (and success probability) of the policy from a belief,
/// by `samples` seeded continuations: the truth and the current state drawn from the
/// belief, the rest played out.
pub fn remaining(
    exec: &Executor<'_>,
    progress: &Progress,
    samples: usize,
    seed: u64,
) -> (f64, f64) {
    let g = &exec.file.graph;
    let mut rng = fastrand::Rng::with_seed(mix(seed, progress.steps as u64));
    let (mut time, mut success) = (0.0, 0.0);
    let limit = step_limit(g.parts.len()).saturating_sub(progress.steps) + 2;
    for _ in 0..samples.max(1) {
        let (state, truth) = progress.belief.sample(&mut rng, g.hidden.len());
        let ep = continue_from(
            exec,
            progress.clone(),
            state,
            &truth,
            &mut rng,
            limit,
            false,
        );
        time += ep.time_s;
        success += f64::from(u8::from(ep.success));
    }
    let n = samples.max(1) as f64;
    (time / n, success / n)
}

/// Plays the policy from `progress` with the product truly in `state` under `truth`, for at
/// most `limit` actions; with `trace`, records each step for people.
fn continue_from(
    exec: &Executor<'_>,
    mut progress: Progress,
    mut state: usize,
    truth: &[bool],
    rng: &mut fastrand::Rng,
    limit: usize,
    trace: bool,
) -> Episode {
    let g = &exec.file.graph;
    let mut ep = Episode {
        time_s: 0.0,
        reward: 0.0,
        discounted: 0.0,
        success: false,
        destroyed_value: 0.0,
        steps: vec![],
        trace: vec![],
    };
    let rng = &mut *rng;
    let mut truth = truth.to_vec();
    let mut discount = 1.0;
    for _ in 0..limit {
        if g.states[state].terminal.is_some() {
            break;
        }
        let Some(key) = exec.act(&progress) else {
            break;
        };
        let (result, reward, time) = match key.find(g, state) {
            Some(a) => {
                let o = draw(rng, a, &truth);
                let t = outcome_time(g, a.kind, a.part, o.result, o.reward);
                state = o.next;
                // The truth is about physical parts; the graph renamed its twins.
                if !o.relabel.is_identity() {
                    let map = o.relabel.var_map(truth.len());
                    let mut renamed = truth.clone();
                    for (v, &to) in map.iter().enumerate() {
                        renamed[to] = truth[v];
                    }
                    truth = renamed;
                }
                (o.result, o.reward, t)
            }
            // The belief was wrong about the state (noisy feedback): the attempt finds the
            // part gone or blocked, and takes its time.
            None => {
                let believed = progress
                    .state()
                    .and_then(|s| key.find(g, s))
                    .map_or(0.0, |a| a.time_s);
                (key.result_where_missing(g, state), -believed, believed)
            }
        };
        if key.kind == ActionKind::Destroy && result == ActionResult::Destroyed {
            ep.destroyed_value += key.part.map_or(0.0, |p| g.parts[p].value_s);
        }
        ep.time_s += time;
        ep.reward += reward;
        ep.discounted += discount * reward;
        discount *= DISCOUNT;
        let z = report(rng, g, key.kind, result);
        ep.steps.push((key, z));
        // The cell is told the physical part (twins are renamed as the graph goes).
        let physical = ActionKey {
            part: key.part.map(|p| progress.physical(p)),
            ..key
        };
        if exec.advance(&mut progress, key, z).is_err() {
            break;
        }
        if trace {
            ep.trace.push(TraceStep {
                action: physical.label(g),
                observation: z.name().into(),
                time_s: time,
                elapsed_s: ep.time_s,
                belief: belief_now(g, &progress, state),
            });
        }
    }
    ep.success = g.states[state].terminal == Some(Terminal::Goal);
    ep
}

fn draw<'g>(rng: &mut fastrand::Rng, a: &'g Action, truth: &[bool]) -> &'g Outcome {
    let mut x = rng.f64();
    for o in &a.outcomes {
        let p = o.probability(truth);
        if x < p {
            return o;
        }
        x -= p;
    }
    a.outcomes
        .iter()
        .rfind(|o| o.probability(truth) > 0.0)
        .unwrap_or(&a.outcomes[0])
}

/// Episodes `range` of a run, in order (parallel; identical for any thread count).
pub fn episodes(exec: &Executor<'_>, cfg: &Config, range: std::ops::Range<usize>) -> Vec<Episode> {
    range
        .into_par_iter()
        .map(|i| episode(exec, cfg.seed, i as u64, cfg.truth.as_deref()))
        .collect()
}

/// All episodes of a run, summarised.
pub fn run(exec: &Executor<'_>, cfg: &Config) -> Summary {
    summarize(&exec.file.graph, &episodes(exec, cfg, 0..cfg.episodes))
}

/// Nearest-rank quantile of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

pub fn summarize(g: &Graph, eps: &[Episode]) -> Summary {
    let n = eps.len().max(1) as f64;
    let mut times: Vec<f64> = eps.iter().map(|e| e.time_s).collect();
    let mean = times.iter().sum::<f64>() / n;
    let var = times.iter().map(|t| (t - mean) * (t - mean)).sum::<f64>() / n;
    times.sort_by(f64::total_cmp);
    let mut first_actions = BTreeMap::new();
    for e in eps {
        let label = e
            .steps
            .first()
            .map_or("(none)".to_string(), |(k, _)| k.label(g));
        *first_actions.entry(label).or_insert(0) += 1;
    }
    Summary {
        episodes: eps.len(),
        mean_time: mean,
        std_time: var.sqrt(),
        min_time: times.first().copied().unwrap_or(0.0),
        p10: quantile(&times, 0.1),
        p50: quantile(&times, 0.5),
        p90: quantile(&times, 0.9),
        max_time: times.last().copied().unwrap_or(0.0),
        success_rate: eps.iter().filter(|e| e.success).count() as f64 / n,
        destroyed_value: eps.iter().map(|e| e.destroyed_value).sum::<f64>() / n,
        mean_reward: eps.iter().map(|e| e.reward).sum::<f64>() / n,
        mean_discounted: eps.iter().map(|e| e.discounted).sum::<f64>() / n,
        first_actions,
    }
}
