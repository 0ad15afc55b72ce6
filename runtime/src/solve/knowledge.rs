//! What the robot knows about the hidden variables: the assignments still possible, over
//! the variables it has learnt something about, weighted by independent priors.

use crate::graph::{Action, Graph, Outcome};

/// The feasible assignments of the variables touched so far (ascending), as a table:
/// entry k has `vars[b]` true exactly for the set bits b of k. Untouched variables keep
/// their priors.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Knowledge {
    pub vars: Vec<usize>,
    pub feasible: Vec<bool>,
}

/// Touching more variables than this at once is refused rather than tabulated.
pub const MAX_TOUCHED: usize = 20;

impl Default for Knowledge {
    fn default() -> Self {
        Knowledge {
            vars: vec![],
            feasible: vec![true],
        }
    }
}

impl Knowledge {
    /// The same knowledge over `vars` plus `extra` (nothing learnt about the new ones).
    pub fn extended(&self, extra: &[usize]) -> Option<Knowledge> {
        if extra.iter().all(|v| self.vars.contains(v)) {
            return Some(self.clone());
        }
        let mut vars = self.vars.clone();
        vars.extend(extra.iter().copied().filter(|v| !self.vars.contains(v)));
        vars.sort_unstable();
        vars.dedup();
        if vars.len() > MAX_TOUCHED {
            return None;
        }
        let old: Vec<usize> = self
            .vars
            .iter()
            .map(|v| vars.iter().position(|w| w == v).unwrap_or(0))
            .collect();
        let feasible = (0..1usize << vars.len())
            .map(|k| {
                let j = old
                    .iter()
                    .enumerate()
                    .fold(0usize, |j, (b, &pos)| j | ((k >> pos & 1) << b));
                self.feasible[j]
            })
            .collect();
        Some(Knowledge { vars, feasible })
    }

    /// The full assignment (all variables, untouched false) of table entry k.
    pub fn assignment(&self, k: usize, n: usize) -> Vec<bool> {
        let mut h = vec![false; n];
        for (b, &v) in self.vars.iter().enumerate() {
            h[v] = k >> b & 1 == 1;
        }
        h
    }

    /// The prior weight of table entry k.
    pub fn weight(&self, k: usize, priors: &[f64]) -> f64 {
        self.vars
            .iter()
            .enumerate()
            .map(|(b, &v)| {
                if k >> b & 1 == 1 {
                    priors[v]
                } else {
                    1.0 - priors[v]
                }
            })
            .product()
    }

    /// The variables an action's outcomes depend on.
    pub fn action_vars(a: &Action) -> Vec<usize> {
        let mut v: Vec<usize> = a
            .outcomes
            .iter()
            .flat_map(|o| o.cases.iter().flat_map(|c| c.vars.iter().copied()))
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    /// P(outcome | knowledge) and the knowledge after seeing it (outcomes must be certain
    /// given the assignment: probabilities 0 or 1). `self` must already cover the action's
    /// variables.
    pub fn observe(&self, o: &Outcome, priors: &[f64], _n: usize) -> (f64, Knowledge) {
        let (mut total, mut hit) = (0.0, 0.0);
        let mut feasible = self.feasible.clone();
        // Each case's variables as bit positions in this table (absent: always false).
        type Lookup<'o> = (Vec<Option<usize>>, &'o [u8], f64);
        let cases: Vec<Lookup> = o
            .cases
            .iter()
            .map(|c| {
                let pos = c
                    .vars
                    .iter()
                    .map(|v| self.vars.iter().position(|w| w == v))
                    .collect();
                (pos, c.table.as_bytes(), c.p)
            })
            .collect();
        for (k, f) in feasible.iter_mut().enumerate() {
            if !*f {
                continue;
            }
            let w = self.weight(k, priors);
            total += w;
            let p: f64 = cases
                .iter()
                .filter(|(pos, table, _)| {
                    let j = pos
                        .iter()
                        .enumerate()
                        .fold(0usize, |j, (b, p)| j | p.map_or(0, |p| (k >> p & 1) << b));
                    table.get(j) == Some(&b'1')
                })
                .map(|c| c.2)
                .sum();
            hit += w * p;
            // Assignments the priors rule out (a reading that is certain) are dropped too.
            *f = p > 0.0 && w > 0.0;
        }
        let p = if total > 0.0 { hit / total } else { 0.0 };
        (
            p,
            Knowledge {
                vars: self.vars.clone(),
                feasible,
            },
        )
    }

    /// What is still worth knowing in graph state `s`: variables of parts no longer present
    /// can never matter again and are dropped, when the table factors so that dropping
    /// them loses nothing (always, unless one observation tied them to a present part's
    /// variable). Keeps tables small and equal beliefs equal.
    pub fn relevant(self, g: &Graph, s: usize) -> Knowledge {
        let removed = &g.states[s].removed;
        if g.states[s].terminal.is_some() || self.vars.is_empty() {
            return self;
        }
        let gone = |v: usize| {
            let h = &g.hidden[v];
            removed.contains(&h.part) || h.with.is_some_and(|w| removed.contains(&w))
        };
        let drop: Vec<usize> = (0..self.vars.len())
            .filter(|&b| gone(self.vars[b]))
            .collect();
        if drop.is_empty() {
            return self;
        }
        let keep: Vec<usize> = (0..self.vars.len()).filter(|b| !drop.contains(b)).collect();
        let project = |k: usize, bits: &[usize]| {
            bits.iter()
                .enumerate()
                .fold(0usize, |j, (i, &b)| j | ((k >> b & 1) << i))
        };
        let mut kept = vec![false; 1 << keep.len()];
        let mut dropped = vec![false; 1 << drop.len()];
        for (k, &f) in self.feasible.iter().enumerate() {
            if f {
                kept[project(k, &keep)] = true;
                dropped[project(k, &drop)] = true;
            }
        }
        let factors = self
            .feasible
            .iter()
            .enumerate()
            .all(|(k, &f)| f == (kept[project(k, &keep)] && dropped[project(k, &drop)]));
        if !factors {
            return self;
        }
        Knowledge {
            vars: keep.iter().map(|&b| self.vars[b]).collect(),
            feasible: kept,
        }
    }

    /// The same knowledge plus facts (variable, value): what ideal start readings establish.
    pub fn with_facts(&self, facts: &[(usize, bool)]) -> Knowledge {
        let vars: Vec<usize> = facts.iter().map(|f| f.0).collect();
        let mut k = self.extended(&vars).unwrap_or_else(|| self.clone());
        for j in 0..k.feasible.len() {
            let ok = facts.iter().all(|&(v, x)| {
                k.vars
                    .iter()
                    .position(|&u| u == v)
                    .is_none_or(|b| (j >> b & 1 == 1) == x)
            });
            k.feasible[j] = k.feasible[j] && ok;
        }
        k
    }

    /// The facts ideal direct-state readers establish when the hidden truth is `truth`.
    pub fn ideal_facts(g: &Graph, truth: &[bool]) -> Vec<(usize, bool)> {
        g.observers
            .direct
            .iter()
            .filter(|r| r.p_tp == 1.0 && r.p_fp == 0.0)
            .map(|r| (r.variable, truth[r.variable]))
            .collect()
    }

    /// The same table without the assignments the priors rule out: the form in which the
    /// exact planner keys its decisions.
    pub fn pruned(&self, priors: &[f64]) -> Knowledge {
        let mut k = self.clone();
        for (j, f) in k.feasible.iter_mut().enumerate() {
            *f = *f && self.weight(j, priors) > 0.0;
        }
        k
    }

    /// The feasible assignment closest to the nominal model: fewest conditions true.
    pub fn most_nominal(&self, n: usize) -> Option<Vec<bool>> {
        (0..self.feasible.len())
            .filter(|&k| self.feasible[k])
            .min_by_key(|&k| (k.count_ones(), k))
            .map(|k| self.assignment(k, n))
    }
}
