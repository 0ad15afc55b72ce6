//! A bound-guided point-based POMDP solver of the SARSOP class (Kurniawati, Hsu and Lee
//! 2008; HSVI2, Smith and Simmons 2005): a lower bound of alpha vectors and an upper bound
//! of sawtooth points, both backed up along trials that follow the upper bound's greedy
//! action and the observation of largest weighted gap, from the start belief down to where
//! the gap no longer matters at that depth. Alpha vectors best at no sampled belief are
//! pruned. The search stops at a target gap or a budget of backups (work, not wall-clock,
//! so that a model gives the same policy on any machine).
//!
//! **Structure** (the mixed-observability idea of Ong et al. 2010, as far as a flat model
//! lets it show): the states are split into equal blocks, and a model declares that a
//! belief's support stays in the blocks it can tell apart. A dsm graph flattens to blocks of
//! one graph state x every assignment of the static hidden variables; with ideal feedback the
//! graph state is observed, so every belief lies inside one block of 2^hidden states. An
//! alpha vector is stored only over the blocks of the belief it was backed up at, the lower
//! bound's floor Rmin / (1 - gamma) elsewhere (a valid lower bound for any plan), and both
//! bounds look only at the vectors and points of a belief's own blocks. A `.pomdp` file is
//! one block: the plain algorithm.

use super::SolveError;
use crate::model::limits::MAX_SOLVER_PAIRS;
use crate::pomdp::Pomdp;
use std::collections::HashSet;

#[derive(Clone, Copy, Debug)]
pub struct Config {
    /// Stop when upper - lower at the start belief is at most this.
    pub target_gap: f64,
    /// ... or at most this fraction of the larger bound's magnitude (0: absolute only).
    pub relative_gap: f64,
    /// Backups (one lower and one upper bound update at one belief) at most.
    pub max_backups: usize,
    /// Beliefs one trial descends at most.
    pub max_depth: usize,
    /// States per block (see the module doc); 0: the whole model is one block.
    pub block: usize,
}

impl Config {
    /// On a product's flat model: values are seconds in the hundreds, so a gap of 1e-4 of
    /// the value (a few hundredths of a second) is as good as closed.
    pub fn product() -> Config {
        Config {
            relative_gap: 1e-4,
            ..Config::default()
        }
    }
}

impl Default for Config {
    fn default() -> Self {
        Config {
            target_gap: 1e-3,
            relative_gap: 0.0,
            max_backups: 200_000,
            max_depth: 2_000,
            block: 0,
        }
    }
}

/// A lower-bound vector: the value of a conditional plan starting with `action`, over the
/// states of `blocks` (sorted); the floor elsewhere.
#[derive(Clone, Debug, PartialEq)]
pub struct Alpha {
    pub action: usize,
    pub blocks: Vec<usize>,
    /// `blocks.len() * block` values, block by block.
    pub values: Vec<f64>,
    /// The plan's next vector per observation (an index into the same set; `None`: the
    /// floor). Pruning keeps these, so that acting by the best vector at every step is
    /// worth at least the lower bound.
    pub next: Vec<Option<usize>>,
}

/// What the solver found at the start belief.
#[derive(Clone, Debug)]
pub struct Solution {
    pub alphas: Vec<Alpha>,
    /// States per block.
    pub block: usize,
    /// The lower bound outside an alpha vector's blocks.
    pub floor: f64,
    pub lower: f64,
    pub upper: f64,
    pub backups: usize,
    pub trials: usize,
    /// Sawtooth points of the upper bound (besides the corners).
    pub points: usize,
    /// Alpha vectors removed by pruning over the whole run.
    pub pruned: usize,
    /// Whether the target gap was reached (else the backup budget ran out).
    pub converged: bool,
}

impl Solution {
    pub fn gap(&self) -> f64 {
        self.upper - self.lower
    }

    /// The action of the best alpha vector at a dense belief over the flat states.
    pub fn action(&self, b: &[f64]) -> Option<usize> {
        let sparse: Belief = b
            .iter()
            .enumerate()
            .filter(|(_, p)| **p > 0.0)
            .map(|(s, &p)| (s, p))
            .collect();
        self.alphas
            .iter()
            .map(|a| (a.action, value_at(a, &sparse, self.block, self.floor)))
            .fold(None, |best: Option<(usize, f64)>, (a, v)| match best {
                Some((_, bv)) if bv >= v => best,
                _ => Some((a, v)),
            })
            .map(|x| x.0)
    }
}

/// alpha . b, with the floor outside the vector's blocks.
pub fn value_at(alpha: &Alpha, b: &[(usize, f64)], block: usize, floor: f64) -> f64 {
    // A belief is sorted by state: one search per block it touches, then a plain dot.
    let mut total = 0.0;
    let mut rest = b;
    while let Some(&(s0, _)) = rest.first() {
        let k = s0 / block;
        let run = rest.iter().take_while(|x| x.0 / block == k).count();
        let (here, later) = rest.split_at(run);
        total += match alpha.blocks.binary_search(&k) {
            Ok(j) => {
                let values = &alpha.values[j * block..(j + 1) * block];
                here.iter()
                    .map(|&(s, p)| p * values[s - k * block])
                    .sum::<f64>()
            }
            Err(_) => floor * here.iter().map(|x| x.1).sum::<f64>(),
        };
        rest = later;
    }
    total
}

fn entry(alpha: &Alpha, s: usize, block: usize, floor: f64) -> f64 {
    match alpha.blocks.binary_search(&(s / block)) {
        Ok(i) => alpha.values[i * block + s % block],
        Err(_) => floor,
    }
}

/// A belief: (state, probability) sorted by state, every probability positive.
type Belief = Vec<(usize, f64)>;

/// The model in the solver's terms: sparse successors, expected rewards, observation rows.
struct Flat<'m> {
    m: &'m Pomdp,
    ns: usize,
    na: usize,
    no: usize,
    block: usize,
    /// succ[a * ns + s]: (s', T(s, a, s')).
    succ: Vec<Vec<(usize, f64)>>,
    /// r[a * ns + s]: R(s, a).
    r: Vec<f64>,
    gamma: f64,
}

impl Flat<'_> {
    fn obs(&self, a: usize, s2: usize, o: usize) -> f64 {
        if self.m.observations.is_empty() {
            1.0
        } else {
            self.m.o[a][s2][o]
        }
    }

    fn reward(&self, b: &Belief, a: usize) -> f64 {
        b.iter().map(|&(s, p)| p * self.r[a * self.ns + s]).sum()
    }

    /// For each observation, its probability after `a` at `b` and the next belief (`None`
    /// when it cannot happen).
    fn successors(
        &self,
        b: &Belief,
        a: usize,
        scratch: &mut Scratch,
    ) -> Vec<Option<(f64, Belief)>> {
        scratch.clear();
        for &(s, p) in b {
            for &(s2, t) in &self.succ[a * self.ns + s] {
                scratch.add(s2, p * t);
            }
        }
        let predicted = scratch.take();
        (0..self.no)
            .map(|o| {
                let next: Belief = predicted
                    .iter()
                    .map(|&(s2, p)| (s2, p * self.obs(a, s2, o)))
                    .filter(|x| x.1 > 0.0)
                    .collect();
                let total: f64 = next.iter().map(|x| x.1).sum();
                (total > 1e-300).then(|| {
                    let b = next.into_iter().map(|(s, p)| (s, p / total)).collect();
                    (total, b)
                })
            })
            .collect()
    }

    fn blocks_of(&self, b: &[(usize, f64)]) -> Vec<usize> {
        let mut out: Vec<usize> = b.iter().map(|x| x.0 / self.block).collect();
        out.dedup();
        out
    }
}

/// A dense accumulator over the states with the list of the ones touched, so that sparse
/// sums cost what they touch and come out in state order (deterministic).
struct Scratch {
    dense: Vec<f64>,
    touched: Vec<usize>,
}

impl Scratch {
    fn new(ns: usize) -> Self {
        Scratch {
            dense: vec![0.0; ns],
            touched: vec![],
        }
    }
    fn clear(&mut self) {
        for &s in &self.touched {
            self.dense[s] = 0.0;
        }
        self.touched.clear();
    }
    fn add(&mut self, s: usize, p: f64) {
        if self.dense[s] == 0.0 {
            self.touched.push(s);
        }
        self.dense[s] += p;
    }
    fn take(&mut self) -> Belief {
        self.touched.sort_unstable();
        let out = self
            .touched
            .iter()
            .map(|&s| (s, self.dense[s]))
            .filter(|x| x.1 > 0.0)
            .collect();
        self.clear();
        out
    }
}

/// The lower bound: alpha vectors indexed by the blocks they cover.
struct Lower {
    alphas: Vec<Alpha>,
    by_block: Vec<Vec<usize>>,
    floor: f64,
    block: usize,
}

impl Lower {
    fn push(&mut self, alpha: Alpha) {
        let id = self.alphas.len();
        for &k in &alpha.blocks {
            self.by_block[k].push(id);
        }
        self.alphas.push(alpha);
    }

    /// The best vector at b (its index, `None`: the floor) and its value.
    fn best(&self, b: &[(usize, f64)], blocks: &[usize]) -> (Option<usize>, f64) {
        let mut best = (None, self.floor);
        for &k in blocks {
            for &id in &self.by_block[k] {
                let v = value_at(&self.alphas[id], b, self.block, self.floor);
                if v > best.1 || (v == best.1 && best.0.is_some_and(|x| id < x)) {
                    best = (Some(id), v);
                }
            }
        }
        best
    }

    fn entry(&self, id: Option<usize>, s: usize) -> f64 {
        id.map_or(self.floor, |id| {
            entry(&self.alphas[id], s, self.block, self.floor)
        })
    }

    /// For each vector, the vector that stands for it: itself, or one over the same blocks
    /// that is at least as large in every state (equal vectors: the first). Strict
    /// domination is acyclic and equal vectors go to the lowest index, so this is final.
    fn dominators(&self) -> Vec<usize> {
        let mut alias: Vec<usize> = (0..self.alphas.len()).collect();
        let mut groups: std::collections::BTreeMap<&[usize], Vec<usize>> = Default::default();
        for (id, a) in self.alphas.iter().enumerate() {
            groups.entry(&a.blocks).or_default().push(id);
        }
        let geq = |x: &Alpha, y: &Alpha| x.values.iter().zip(&y.values).all(|(u, v)| u >= v);
        for ids in groups.values() {
            // The undominated ones, found by comparing each with the others.
            let tops: Vec<usize> = ids
                .iter()
                .copied()
                .filter(|&i| {
                    !ids.iter().any(|&j| {
                        j != i
                            && geq(&self.alphas[j], &self.alphas[i])
                            && (j < i || !geq(&self.alphas[i], &self.alphas[j]))
                    })
                })
                .collect();
            for &i in ids {
                if let Some(&t) = tops
                    .iter()
                    .find(|&&t| t == i || geq(&self.alphas[t], &self.alphas[i]))
                {
                    alias[i] = t;
                }
            }
        }
        alias
    }

    /// Keeps the vectors best at some belief of `beliefs` and the plans they continue with;
    /// returns how many were removed.
    fn prune(&mut self, beliefs: &[Belief], blocks_of: impl Fn(&Belief) -> Vec<usize>) -> usize {
        // A vector another one over the same blocks dominates everywhere is never needed:
        // plans continue with the dominating one instead, which is worth at least as much.
        let alias = self.dominators();
        for a in &mut self.alphas {
            a.next.iter_mut().for_each(|n| *n = n.map(|n| alias[n]));
        }
        let mut used = vec![false; self.alphas.len()];
        let mut stack: Vec<usize> = beliefs
            .iter()
            .filter_map(|b| self.best(b, &blocks_of(b)).0.map(|id| alias[id]))
            .collect();
        while let Some(id) = stack.pop() {
            if !std::mem::replace(&mut used[id], true) {
                stack.extend(self.alphas[id].next.iter().flatten());
            }
        }
        let mut renumber = vec![None; used.len()];
        let mut k = 0;
        for (id, u) in used.iter().enumerate() {
            if *u {
                renumber[id] = Some(k);
                k += 1;
            }
        }
        let before = self.alphas.len();
        let kept: Vec<Alpha> = std::mem::take(&mut self.alphas)
            .into_iter()
            .zip(used)
            .filter_map(|(a, u)| u.then_some(a))
            .map(|mut a| {
                a.next = a.next.iter().map(|n| n.and_then(|n| renumber[n])).collect();
                a
            })
            .collect();
        self.by_block.iter_mut().for_each(Vec::clear);
        for a in kept {
            self.push(a);
        }
        before - self.alphas.len()
    }
}

/// The upper bound: corner values (one per state), the fast informed bound's vectors, and
/// sawtooth points indexed by the block of their first state.
struct Upper {
    corner: Vec<f64>,
    /// fib[a * ns + s].
    fib: Vec<f64>,
    points: Vec<Vec<(Belief, f64)>>,
    count: usize,
}

impl Upper {
    fn value(&self, f: &Flat, b: &[(usize, f64)], blocks: &[usize]) -> f64 {
        let cb: f64 = b.iter().map(|&(s, p)| p * self.corner[s]).sum();
        let mut saw = cb;
        for &k in blocks {
            for (bi, vi) in &self.points[k] {
                if let Some(ratio) = min_ratio(b, bi) {
                    let cbi: f64 = bi.iter().map(|&(s, p)| p * self.corner[s]).sum();
                    saw = saw.min(cb + ratio * (vi - cbi));
                }
            }
        }
        let fib = (0..f.na)
            .map(|a| {
                b.iter()
                    .map(|&(s, p)| p * self.fib[a * f.ns + s])
                    .sum::<f64>()
            })
            .fold(f64::NEG_INFINITY, f64::max);
        saw.min(fib)
    }

    /// Adds the point (b, v), dropping the points of its block that it makes redundant:
    /// those whose own value the new point's sawtooth already reaches (SARSOP's pruning of
    /// the upper bound, against the newcomer only, so that adding stays linear).
    fn add(&mut self, f: &Flat, b: Belief, v: f64) {
        if let [(s, _)] = b[..] {
            self.corner[s] = self.corner[s].min(v);
            return;
        }
        let Some(&(first, _)) = b.first() else { return };
        let cb: f64 = b.iter().map(|&(s, p)| p * self.corner[s]).sum();
        let corner = &self.corner;
        let points = &mut self.points[first / f.block];
        let before = points.len();
        points.retain(|(bj, vj)| {
            let cbj: f64 = bj.iter().map(|&(s, p)| p * corner[s]).sum();
            min_ratio(bj, &b).is_none_or(|ratio| cbj + ratio * (v - cb) > *vj + 1e-12)
        });
        self.count -= before - points.len();
        points.push((b, v));
        self.count += 1;
    }
}

/// min over the support of `bi` of b(s) / bi(s); `None` when `bi` reaches outside b's
/// support (the point then says nothing about b).
fn min_ratio(b: &[(usize, f64)], bi: &[(usize, f64)]) -> Option<f64> {
    let mut ratio = f64::INFINITY;
    let mut j = 0;
    for &(s, p) in bi {
        while j < b.len() && b[j].0 < s {
            j += 1;
        }
        if j == b.len() || b[j].0 != s {
            return None;
        }
        ratio = ratio.min(b[j].1 / p);
    }
    Some(ratio)
}

fn key(b: &Belief) -> Vec<(usize, u64)> {
    b.iter().map(|&(s, p)| (s, p.to_bits())).collect()
}

fn unkey(k: &[(usize, u64)]) -> Belief {
    k.iter().map(|&(s, p)| (s, f64::from_bits(p))).collect()
}

/// Solves `m` from its start belief.
pub fn solve(m: &Pomdp, cfg: Config) -> Result<Solution, SolveError> {
    if m.discount.is_nan() || m.discount >= 1.0 || m.discount <= 0.0 {
        return Err(SolveError::Discount(m.discount));
    }
    tabulable(m.actions.len(), m.states.len())?;
    let f = flat(m, cfg.block);
    let mut scratch = Scratch::new(f.ns);
    let (mut lower, mut upper) = initial_bounds(&f);
    let b0: Belief = m
        .start
        .iter()
        .enumerate()
        .filter(|(_, p)| **p > 0.0)
        .map(|(s, &p)| (s, p))
        .collect();
    let b0_blocks = f.blocks_of(&b0);
    let gap_at = |lower: &Lower, upper: &Upper| {
        let l = lower.best(&b0, &b0_blocks).1;
        let u = upper.value(&f, &b0, &b0_blocks).max(l);
        (l, u)
    };
    let mut search = Search {
        f: &f,
        backups: 0,
        sampled: HashSet::new(),
        pruned: 0,
        last_prune: 64,
    };
    let mut trials = 0;
    let converged = loop {
        let (l, u) = gap_at(&lower, &upper);
        let target = cfg.target_gap.max(cfg.relative_gap * l.abs().max(u.abs()));
        if u - l <= target {
            break true;
        }
        if search.backups >= cfg.max_backups {
            break false;
        }
        // Each trial aims at half the present gap (never below the target): shallow trials
        // while the bounds are far apart, deep ones as they close.
        let eps = target.max(0.5 * (u - l));
        let before = search.backups;
        search.trial(&mut lower, &mut upper, &b0, eps, &cfg, &mut scratch);
        trials += 1;
        if search.backups == before {
            // The trial found nothing to refine at eps: back up the start belief itself.
            search.backup(&mut lower, &mut upper, &b0, &mut scratch);
        }
        search.maybe_prune(&mut lower, &b0);
    };
    let (l, u) = gap_at(&lower, &upper);
    search.prune(&mut lower, &b0);
    Ok(Solution {
        block: f.block,
        floor: lower.floor,
        lower: l,
        upper: u,
        backups: search.backups,
        trials,
        points: upper.count,
        pruned: search.pruned,
        converged,
        alphas: lower.alphas,
    })
}

/// Refuses, before allocating, a model whose (action, state) tables would not fit.
pub fn tabulable(actions: usize, states: usize) -> Result<(), SolveError> {
    let max = MAX_SOLVER_PAIRS;
    match actions.checked_mul(states) {
        Some(n) if n <= max => Ok(()),
        _ => Err(SolveError::TooLarge {
            actions,
            states,
            max,
        }),
    }
}

fn flat(m: &Pomdp, block: usize) -> Flat<'_> {
    let (ns, na) = (m.states.len(), m.actions.len());
    let block = if block == 0 || ns % block != 0 {
        ns.max(1)
    } else {
        block
    };
    let mut succ = Vec::with_capacity(na * ns);
    let mut r = Vec::with_capacity(na * ns);
    for a in 0..na {
        for s in 0..ns {
            succ.push(
                m.t[a][s]
                    .iter()
                    .filter(|x| *x.1 > 0.0)
                    .map(|(&s2, &p)| (s2, p))
                    .collect(),
            );
            r.push(m.reward(a, s));
        }
    }
    Flat {
        m,
        ns,
        na,
        no: m.observations.len().max(1),
        block,
        succ,
        r,
        gamma: m.discount,
    }
}

/// Work budget of the initial bounds' sweeps (sparse entries touched): the bounds are valid
/// after any number of sweeps, so a large model stops early with looser bounds.
const INITIAL_WORK: usize = 400_000_000;

/// Entries of the blind policies' dense vectors at most (8 bytes each).
const MAX_BLIND_ENTRIES: usize = 4_000_000;

/// The lower bound of the blind policies ("always a", evaluated from the floor upwards) and
/// the upper bound of the fast informed bound (from Rmax / (1 - gamma) downwards).
fn initial_bounds(f: &Flat) -> (Lower, Upper) {
    let (ns, na, gamma) = (f.ns, f.na, f.gamma);
    let (rmin, rmax) =
        f.r.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
                (lo.min(x), hi.max(x))
            });
    let (rmin, rmax) = if na * ns == 0 {
        (0.0, 0.0)
    } else {
        (rmin, rmax)
    };
    let floor = rmin / (1.0 - gamma);
    let terminal: Vec<bool> = (0..ns)
        .map(|s| {
            (0..na).all(|a| {
                f.r[a * ns + s] == 0.0 && matches!(f.succ[a * ns + s][..], [(s2, _)] if s2 == s)
            })
        })
        .collect();
    let nnz: usize = f.succ.iter().map(Vec::len).sum::<usize>().max(1);
    let nblocks = ns / f.block;
    let mut lower = Lower {
        alphas: vec![],
        by_block: vec![vec![]; nblocks],
        floor,
        block: f.block,
    };
    let sweeps = (INITIAL_WORK / nnz).min(1000);
    // Dense vectors over every state: only while they stay small (the floor covers the rest).
    let blind = if na * ns <= MAX_BLIND_ENTRIES { na } else { 0 };
    for a in 0..blind {
        let mut v = vec![floor; ns];
        for (s, t) in terminal.iter().enumerate() {
            if *t {
                v[s] = 0.0;
            }
        }
        for _ in 0..sweeps {
            let mut change: f64 = 0.0;
            for s in (0..ns).rev() {
                if terminal[s] {
                    continue;
                }
                let x = f.r[a * ns + s]
                    + gamma
                        * f.succ[a * ns + s]
                            .iter()
                            .map(|&(s2, t)| t * v[s2])
                            .sum::<f64>();
                change = change.max((x - v[s]).abs());
                v[s] = x;
            }
            if change < 1e-10 * (1.0 + floor.abs()) {
                break;
            }
        }
        lower.push(Alpha {
            action: a,
            blocks: (0..nblocks).collect(),
            values: v,
            // "Always a" continues with itself.
            next: vec![Some(lower.alphas.len()); f.no],
        });
    }
    (lower, Upper::fast_informed(f, rmax, &terminal))
}

impl Upper {
    /// The fast informed bound (Hauskrecht 2000), swept in place (Gauss-Seidel, states in
    /// reverse order, which suits graphs numbered from the start): every sweep of this
    /// monotone operator from above stays an upper bound, so the work budget only costs
    /// tightness. Terminal states (zero-reward self-loops under every action) are 0.
    fn fast_informed(f: &Flat, rmax: f64, terminal: &[bool]) -> Upper {
        let (ns, na, no, gamma) = (f.ns, f.na, f.no, f.gamma);
        let top = rmax.max(0.0) / (1.0 - gamma);
        let mut q = vec![top; na * ns];
        let mut v = vec![top; ns];
        for (s, t) in terminal.iter().enumerate() {
            if *t {
                v[s] = 0.0;
                (0..na).for_each(|a| q[a * ns + s] = 0.0);
            }
        }
        let nnz: usize = f.succ.iter().map(Vec::len).sum::<usize>().max(1);
        let sweeps = (INITIAL_WORK / (nnz * no * na.max(1))).clamp(20, 5000);
        for _ in 0..sweeps {
            let mut change: f64 = 0.0;
            for s in (0..ns).rev() {
                if terminal[s] {
                    continue;
                }
                for a in 0..na {
                    let succ = &f.succ[a * ns + s];
                    let future: f64 = (0..no)
                        .map(|o| match succ[..] {
                            // One successor: the best next action is the best next value.
                            [(s2, t)] => t * f.obs(a, s2, o) * v[s2],
                            _ => (0..na)
                                .map(|a2| {
                                    succ.iter()
                                        .map(|&(s2, t)| t * f.obs(a, s2, o) * q[a2 * ns + s2])
                                        .sum::<f64>()
                                })
                                .fold(f64::NEG_INFINITY, f64::max),
                        })
                        .sum();
                    let x = (f.r[a * ns + s] + gamma * future).min(q[a * ns + s]);
                    change = change.max(q[a * ns + s] - x);
                    q[a * ns + s] = x;
                }
                v[s] = (0..na)
                    .map(|a| q[a * ns + s])
                    .fold(f64::NEG_INFINITY, f64::max);
            }
            if change < 1e-10 * (1.0 + top.abs()) {
                break;
            }
        }
        Upper {
            corner: v,
            fib: q,
            points: vec![vec![]; ns / f.block],
            count: 0,
        }
    }
}

/// The trials' state: the model, the work done, the beliefs backed up (for pruning).
struct Search<'f, 'm> {
    f: &'f Flat<'m>,
    backups: usize,
    /// Beliefs backed up, and where their best plans lead (exact bits: a set, not a list).
    sampled: HashSet<Vec<(usize, u64)>>,
    pruned: usize,
    last_prune: usize,
}

impl Search<'_, '_> {
    /// One trial from `b0`: descend by the upper bound's action and the observation of the
    /// largest weighted excess gap while the gap exceeds eps / gamma^depth, then back up the
    /// beliefs passed, deepest first.
    fn trial(
        &mut self,
        lower: &mut Lower,
        upper: &mut Upper,
        b0: &Belief,
        eps: f64,
        cfg: &Config,
        scratch: &mut Scratch,
    ) {
        let f = self.f;
        let mut path = vec![];
        let mut b = b0.clone();
        let mut width = eps;
        while path.len() < cfg.max_depth && self.backups + path.len() < cfg.max_backups {
            let blocks = f.blocks_of(&b);
            let gap = upper.value(f, &b, &blocks) - lower.best(&b, &blocks).1;
            if gap <= width {
                break;
            }
            let (a, _) = self.greedy_upper(upper, &b, scratch);
            width /= f.gamma;
            let next = f
                .successors(&b, a, scratch)
                .into_iter()
                .flatten()
                .map(|(p, nb)| {
                    let nblocks = f.blocks_of(&nb);
                    let excess =
                        upper.value(f, &nb, &nblocks) - lower.best(&nb, &nblocks).1 - width;
                    (p * excess, nb)
                })
                .fold(None, |best: Option<(f64, Belief)>, (w, nb)| match best {
                    Some((bw, _)) if bw >= w => best,
                    _ => Some((w, nb)),
                });
            let Some((_, nb)) = next else { break };
            // The same belief again (an action that changes nothing): its fixed point is
            // in the upper bound's Q already (`q_upper`), descending into it would only
            // repeat the backups on the way back. Longer cycles are followed, as HSVI does:
            // the excess they must close grows with depth.
            if nb == b {
                path.push(b);
                break;
            }
            path.push(std::mem::replace(&mut b, nb));
        }
        for b in path.iter().rev() {
            self.backup(lower, upper, b, scratch);
        }
    }

    /// The upper bound's greedy action at b and its value.
    fn greedy_upper(&self, upper: &Upper, b: &Belief, scratch: &mut Scratch) -> (usize, f64) {
        let f = self.f;
        let mut best = (0, f64::NEG_INFINITY);
        for a in 0..f.na {
            let q = self.q_upper(upper, b, a, &f.successors(b, a, scratch));
            if q > best.1 {
                best = (a, q);
            }
        }
        best
    }

    /// The upper bound's Q value of `a` at b. A successor that is b itself (an attempt
    /// that changes nothing, a known-stuck screw tried again) is solved as the fixed point
    /// q = r + gamma (p_self q + rest) rather than iterated one backup at a time, which a
    /// discount near 1 would make take thousands. The fast informed bound caps it.
    fn q_upper(&self, upper: &Upper, b: &Belief, a: usize, succ: &[Option<(f64, Belief)>]) -> f64 {
        let f = self.f;
        let mut rest = f.reward(b, a);
        let mut p_self = 0.0;
        for (p, nb) in succ.iter().flatten() {
            if nb == b {
                p_self += p;
            } else {
                rest += f.gamma * p * upper.value(f, nb, &f.blocks_of(nb));
            }
        }
        let q = if p_self > 0.0 {
            rest / (1.0 - f.gamma * p_self)
        } else {
            rest
        };
        let fib: f64 = b.iter().map(|&(s, p)| p * upper.fib[a * f.ns + s]).sum();
        q.min(fib)
    }

    /// The point-based backup of both bounds at b. The upper bound's Q values come first:
    /// an action whose Q cannot reach the present lower bound at b cannot give a better
    /// vector there (its backup is worth at most its Q), so its lower-bound backup is skipped.
    fn backup(&mut self, lower: &mut Lower, upper: &mut Upper, b: &Belief, scratch: &mut Scratch) {
        let f = self.f;
        self.backups += 1;
        let blocks = f.blocks_of(b);
        let lb = lower.best(b, &blocks).1;
        let mut best: Option<(f64, Alpha)> = None;
        let mut best_upper = f64::NEG_INFINITY;
        let mut domain: Option<Vec<usize>> = None;
        for a in 0..f.na {
            let succ = f.successors(b, a, scratch);
            let q_upper = self.q_upper(upper, b, a, &succ);
            best_upper = best_upper.max(q_upper);
            if q_upper < lb.max(best.as_ref().map_or(f64::NEG_INFINITY, |x| x.0)) {
                continue;
            }
            let domain = domain.get_or_insert_with(|| {
                blocks
                    .iter()
                    .flat_map(|&k| k * f.block..(k + 1) * f.block)
                    .collect::<Vec<usize>>()
            });
            let alpha = self.alpha_backup(lower, &blocks, a, &succ, domain);
            let v = value_at(&alpha, b, f.block, lower.floor);
            if best.as_ref().is_none_or(|(bv, _)| v > *bv) {
                best = Some((v, alpha));
            }
        }
        if let Some((v, alpha)) = best
            && v > lb + 1e-12
        {
            lower.push(alpha);
        }
        let now = upper.value(f, b, &blocks);
        if best_upper < now - 1e-12 {
            upper.add(f, b.clone(), best_upper);
        }
        self.sampled.insert(key(b));
    }

    /// The vector of doing `a` at b, then the best vector at each next belief, over the
    /// states of b's blocks (`domain`). An observation b cannot produce continues with the
    /// floor.
    fn alpha_backup(
        &self,
        lower: &Lower,
        blocks: &[usize],
        a: usize,
        succ: &[Option<(f64, Belief)>],
        domain: &[usize],
    ) -> Alpha {
        let f = self.f;
        let chosen: Vec<Option<usize>> = succ
            .iter()
            .map(|s| {
                s.as_ref()
                    .and_then(|(_, nb)| lower.best(nb, &f.blocks_of(nb)).0)
            })
            .collect();
        let values: Vec<f64> = domain
            .iter()
            .map(|&s| {
                let future: f64 = f.succ[a * f.ns + s]
                    .iter()
                    .map(|&(s2, t)| {
                        t * (0..f.no)
                            .map(|o| f.obs(a, s2, o) * lower.entry(chosen[o], s2))
                            .sum::<f64>()
                    })
                    .sum();
                f.r[a * f.ns + s] + f.gamma * future
            })
            .collect();
        Alpha {
            action: a,
            blocks: blocks.to_vec(),
            values,
            next: chosen,
        }
    }

    /// SARSOP's pruning: once the vectors have doubled since the last pass, keep only those
    /// best at some belief backed up so far.
    fn maybe_prune(&mut self, lower: &mut Lower, b0: &Belief) {
        if lower.alphas.len() < 2 * self.last_prune {
            return;
        }
        self.prune(lower, b0);
        self.last_prune = lower.alphas.len().max(64);
    }

    fn prune(&mut self, lower: &mut Lower, b0: &Belief) {
        self.sampled.insert(key(b0));
        let beliefs: Vec<Belief> = self.sampled.iter().map(|k| unkey(k)).collect();
        let f = self.f;
        self.pruned += lower.prune(&beliefs, |b| f.blocks_of(b));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_model_too_large_to_tabulate_is_refused_before_allocating() {
        assert!(tabulable(10_000, 500_000).is_err());
        assert!(tabulable(usize::MAX, 2).is_err());
        assert!(tabulable(50, 400_000).is_ok());
        let msg = tabulable(10_000, 500_000).err().map(|e| e.to_string());
        assert!(msg.is_some_and(|m| m.contains("10000 actions x 500000 states")));
    }
}
