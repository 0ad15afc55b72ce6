//! The Bayesian filter: what the robot believes about the product after the observations so
//! far. Exact for every observation model of the graph (ideal or noisy action feedback,
//! start readings), and factored: variables no action has touched keep independent
//! marginals; only the touched ones are tabulated jointly, per graph state the product may
//! be in (one state unless the feedback is noisy).

use crate::model::graph::{Graph, Outcome, Relabel};
use crate::model::key::ActionKey;
use crate::model::knowledge::{Knowledge, permute_priors};
use crate::model::limits::{MAX_FLAT_VARS, MAX_TABLE_VARS};
use crate::model::observation::Observation;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Why the filter refused an observation.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BeliefError {
    /// No state the product may be in explains the observation.
    #[error(
        "observation contradicts the model: `{observation}` after `{action}` is impossible in every state the product may be in (check the report, or the spec's conditions and observer rates)"
    )]
    Contradiction { action: String, observation: String },
    /// A start reading by an index the graph's direct-state observers do not have.
    #[error("no direct-state reading #{0}")]
    NoReading(usize),
    /// The report is explained by outcomes that rename twin parts differently (a graph
    /// compiled with symmetry, with noisy feedback).
    #[error(
        "`{action}` reported `{observation}` leaves twin parts named two ways; graphs compiled with symmetry need an ideal feedback observer"
    )]
    AmbiguousRenaming { action: String, observation: String },
    /// More touched variables than a joint table can hold.
    #[error("{0} hidden variables touched at once; the filter tabulates at most {MAX_TABLE_VARS}")]
    TooManyVariables(usize),
}

/// The robot's belief. Weights are probabilities: over every graph state with positive
/// mass, the weights of the joint assignments of `vars` sum to 1.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Belief {
    /// Marginals of the variables not in `vars` (independent; the start readings update them).
    pub base: Vec<f64>,
    /// Variables some action's outcome depended on, ascending.
    pub vars: Vec<usize>,
    /// Graph state -> weights over the assignments of `vars` (bit b of the index: `vars[b]`).
    pub mass: BTreeMap<usize, Vec<f64>>,
}

impl Belief {
    /// The belief before anything was seen: the start state, the scenario's priors.
    pub fn new(g: &Graph, priors: &[f64]) -> Belief {
        Belief {
            base: priors.to_vec(),
            vars: vec![],
            mass: BTreeMap::from([(g.start, vec![1.0])]),
        }
    }

    /// Bayes' rule on one start reading of direct-state observer `r`: `said` is whether it
    /// reported the variable true.
    pub fn read(&mut self, g: &Graph, r: usize, said: bool) -> Result<(), BeliefError> {
        let d = g.observers.direct.get(r).ok_or(BeliefError::NoReading(r))?;
        let like = |t: bool| d.likelihood(t, said);
        let v = d.variable;
        if let Some(b) = self.vars.iter().position(|&x| x == v) {
            for w in self.mass.values_mut() {
                for (k, x) in w.iter_mut().enumerate() {
                    *x *= like(k >> b & 1 == 1);
                }
            }
            return self.normalize(|| reading_label(g, r, said));
        }
        let q = self.base[v];
        let evidence = q * like(true) + (1.0 - q) * like(false);
        if evidence <= 0.0 {
            return Err(BeliefError::Contradiction {
                action: "the start inspection".into(),
                observation: reading_label(g, r, said),
            });
        }
        self.base[v] = q * like(true) / evidence;
        Ok(())
    }

    /// Bayes' rule after the cell did `action` and reported `z`. Where the product may be
    /// in a state that lacks the action, the attempt finds the part gone (`absent`) or
    /// blocked (`not_moved`) and the state stays.
    pub fn update(
        &mut self,
        g: &Graph,
        action: ActionKey,
        z: Observation,
    ) -> Result<(), BeliefError> {
        let touched: Vec<usize> = self
            .mass
            .keys()
            .filter_map(|&s| action.find(g, s))
            .flat_map(Knowledge::action_vars)
            .collect();
        self.extend(&touched)?;
        let n = g.hidden.len();
        let mut next: BTreeMap<usize, Vec<f64>> = BTreeMap::new();
        let size = 1usize << self.vars.len();
        // The renamings of the outcomes that carry mass (graphs compiled with symmetry).
        let mut renamings: Vec<&Relabel> = vec![];
        for (&s, w) in &self.mass {
            let Some(a) = action.find(g, s) else {
                let result = action.result_where_missing(g, s);
                let l = z.likelihood(g, action.kind, result);
                add(&mut next, s, size, w.iter().map(|x| x * l));
                continue;
            };
            for o in &a.outcomes {
                let l = z.likelihood(g, a.kind, o.result);
                if l == 0.0 {
                    continue;
                }
                let row: Vec<f64> = w
                    .iter()
                    .enumerate()
                    .map(|(k, x)| {
                        if *x == 0.0 {
                            0.0
                        } else {
                            x * l * o.probability(&self.assignment(k, n))
                        }
                    })
                    .collect();
                if row.iter().any(|&x| x > 0.0) && !renamings.contains(&&o.relabel) {
                    renamings.push(&o.relabel);
                }
                add(&mut next, o.next, size, row.into_iter());
            }
        }
        next.retain(|_, w| w.iter().any(|&x| x > 0.0));
        self.mass = next;
        self.settle();
        match renamings.as_slice() {
            [] => {}
            [r] if r.is_identity() => {}
            [r] => self.rename(&r.var_map(n)),
            _ => {
                return Err(BeliefError::AmbiguousRenaming {
                    action: action.label(g),
                    observation: z.name().into(),
                });
            }
        }
        self.normalize(|| z.name().to_string())
            .map_err(|_| BeliefError::Contradiction {
                action: action.label(g),
                observation: z.name().into(),
            })
    }

    /// P(the cell reports z | belief, action): the filter's predictive distribution.
    pub fn predict(&self, g: &Graph, action: ActionKey, z: Observation) -> f64 {
        let n = g.hidden.len();
        let mut total = 0.0;
        for (&s, w) in &self.mass {
            let Some(a) = action.find(g, s) else {
                let result = action.result_where_missing(g, s);
                total += w.iter().sum::<f64>() * z.likelihood(g, action.kind, result);
                continue;
            };
            for o in &a.outcomes {
                let l = z.likelihood(g, a.kind, o.result);
                if l == 0.0 {
                    continue;
                }
                total += l * self.outcome_probability(w, o, n);
            }
        }
        total
    }

    /// P(outcome o | in state s with weights w), marginalising the variables outside `vars`.
    fn outcome_probability(&self, w: &[f64], o: &Outcome, n: usize) -> f64 {
        let extra: Vec<usize> = o
            .cases
            .iter()
            .flat_map(|c| c.vars.iter().copied())
            .filter(|v| !self.vars.contains(v))
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        let mut total = 0.0;
        for (k, &x) in w.iter().enumerate() {
            if x == 0.0 {
                continue;
            }
            let mut h = self.assignment(k, n);
            for e in 0..1usize << extra.len() {
                let mut p = x;
                for (b, &v) in extra.iter().enumerate() {
                    let t = e >> b & 1 == 1;
                    h[v] = t;
                    p *= if t { self.base[v] } else { 1.0 - self.base[v] };
                }
                total += p * o.probability(&h);
            }
        }
        total
    }

    /// Draws a graph state and a full hidden assignment from the belief.
    pub fn sample(&self, rng: &mut fastrand::Rng, n: usize) -> (usize, Vec<bool>) {
        let mut x = rng.f64();
        let mut pick = None;
        'outer: for (&s, w) in &self.mass {
            for (k, &p) in w.iter().enumerate() {
                if p <= 0.0 {
                    continue;
                }
                pick = Some((s, k));
                if x < p {
                    break 'outer;
                }
                x -= p;
            }
        }
        let (s, k) = pick.unwrap_or((0, 0));
        let mut h = self.assignment(k, n);
        for (v, x) in h.iter_mut().enumerate() {
            if !self.vars.contains(&v) {
                *x = rng.f64() < self.base[v];
            }
        }
        (s, h)
    }

    /// P(hidden variable v is true).
    pub fn marginal(&self, v: usize) -> f64 {
        let Some(b) = self.vars.iter().position(|&x| x == v) else {
            return self.base.get(v).copied().unwrap_or(0.0);
        };
        self.mass
            .values()
            .flat_map(|w| w.iter().enumerate())
            .filter(|(k, _)| k >> b & 1 == 1)
            .map(|(_, x)| x)
            .sum()
    }

    /// P(the product is in graph state s).
    pub fn state_probability(&self, s: usize) -> f64 {
        self.mass.get(&s).map_or(0.0, |w| w.iter().sum())
    }

    /// The likeliest graph state (ties: the lowest id): what the paper's executor acts on.
    pub fn likeliest_state(&self) -> Option<usize> {
        self.mass
            .iter()
            .map(|(&s, w)| (s, w.iter().sum::<f64>()))
            .fold(None, |best: Option<(usize, f64)>, (s, p)| match best {
                Some((_, bp)) if bp >= p => best,
                _ => Some((s, p)),
            })
            .map(|(s, _)| s)
    }

    /// The probability of every full assignment in state s, indexed by the assignment's
    /// bits (variable v is bit v): what a flat-model policy reads. `None` beyond
    /// [`MAX_FLAT_VARS`] variables.
    pub fn flat(&self, s: usize, n: usize) -> Option<Vec<f64>> {
        if n > MAX_FLAT_VARS {
            return None;
        }
        let w = self.mass.get(&s)?;
        let mut out = vec![0.0; 1 << n];
        for (h, x) in out.iter_mut().enumerate() {
            let mut k = 0usize;
            let mut p = 1.0;
            for v in 0..n {
                let t = h >> v & 1 == 1;
                match self.vars.iter().position(|&u| u == v) {
                    Some(b) => k |= usize::from(t) << b,
                    None => p *= if t { self.base[v] } else { 1.0 - self.base[v] },
                }
            }
            *x = p * w[k];
        }
        Some(out)
    }

    fn assignment(&self, k: usize, n: usize) -> Vec<bool> {
        let mut h = vec![false; n];
        for (b, &v) in self.vars.iter().enumerate() {
            h[v] = k >> b & 1 == 1;
        }
        h
    }

    /// Variables the belief has settled (all mass on one value) leave the joint table for
    /// `base` (marginal 0 or 1): tables stay small however many screws were tried.
    fn settle(&mut self) {
        let mut b = 0;
        while b < self.vars.len() {
            let (mut zero, mut one) = (0.0, 0.0);
            for w in self.mass.values() {
                for (k, &x) in w.iter().enumerate() {
                    if k >> b & 1 == 1 {
                        one += x;
                    } else {
                        zero += x;
                    }
                }
            }
            if zero > 0.0 && one > 0.0 {
                b += 1;
                continue;
            }
            let value = one > 0.0;
            let v = self.vars.remove(b);
            self.base[v] = if value { 1.0 } else { 0.0 };
            let low = (1usize << b) - 1;
            for w in self.mass.values_mut() {
                *w = (0..w.len() / 2)
                    .map(|j| w[(j & low) | ((j & !low) << 1) | (usize::from(value) << b)])
                    .collect();
            }
        }
    }

    /// Renames variables (v is called `map[v]` afterwards): what a symmetric graph's
    /// outcome asks after twin parts were reordered.
    pub fn rename(&mut self, map: &[usize]) {
        self.base = permute_priors(&self.base, map);
        let renamed: Vec<usize> = self.vars.iter().map(|&v| map[v]).collect();
        let mut vars = renamed.clone();
        vars.sort_unstable();
        let pos: Vec<usize> = renamed
            .iter()
            .map(|v| vars.iter().position(|w| w == v).unwrap_or(0))
            .collect();
        for w in self.mass.values_mut() {
            let mut out = vec![0.0; w.len()];
            for (k, &x) in w.iter().enumerate() {
                let j = pos
                    .iter()
                    .enumerate()
                    .fold(0usize, |j, (b, &p)| j | ((k >> b & 1) << p));
                out[j] = x;
            }
            *w = out;
        }
        self.vars = vars;
    }

    /// Tabulates `extra` jointly too (their marginals move into the table).
    fn extend(&mut self, extra: &[usize]) -> Result<(), BeliefError> {
        let mut vars = self.vars.clone();
        vars.extend(extra.iter().copied());
        vars.sort_unstable();
        vars.dedup();
        if vars == self.vars {
            return Ok(());
        }
        if vars.len() > MAX_TABLE_VARS {
            return Err(BeliefError::TooManyVariables(vars.len()));
        }
        let old: Vec<Option<usize>> = vars
            .iter()
            .map(|v| self.vars.iter().position(|w| w == v))
            .collect();
        for w in self.mass.values_mut() {
            *w = (0..1usize << vars.len())
                .map(|k| {
                    let mut j = 0usize;
                    let mut p = 1.0;
                    for (b, (&v, pos)) in vars.iter().zip(&old).enumerate() {
                        let t = k >> b & 1 == 1;
                        match pos {
                            Some(pos) => j |= usize::from(t) << pos,
                            None => p *= if t { self.base[v] } else { 1.0 - self.base[v] },
                        }
                    }
                    p * w[j]
                })
                .collect();
        }
        self.vars = vars;
        Ok(())
    }

    fn normalize(&mut self, what: impl Fn() -> String) -> Result<(), BeliefError> {
        let total: f64 = self.mass.values().flat_map(|w| w.iter()).sum();
        if total.is_nan() || total <= 0.0 || !total.is_finite() {
            return Err(BeliefError::Contradiction {
                action: "the start inspection".into(),
                observation: what(),
            });
        }
        for w in self.mass.values_mut() {
            for x in w.iter_mut() {
                *x /= total;
            }
        }
        Ok(())
    }
}

fn add(
    next: &mut BTreeMap<usize, Vec<f64>>,
    s: usize,
    size: usize,
    row: impl Iterator<Item = f64>,
) {
    let w = next.entry(s).or_insert_with(|| vec![0.0; size]);
    for (x, y) in w.iter_mut().zip(row) {
        *x += y;
    }
}

fn reading_label(g: &Graph, r: usize, said: bool) -> String {
    let d = &g.observers.direct[r];
    format!(
        "{} reads {} {}",
        d.observer,
        g.hidden[d.variable].name,
        if said { "true" } else { "false" }
    )
}
