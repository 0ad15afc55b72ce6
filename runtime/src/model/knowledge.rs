//! What the robot knows about the hidden variables: the assignments still possible, over
//! the variables it has learnt something about, weighted by independent priors.

use crate::model::graph::{Action, Graph, Outcome};
use crate::model::limits::MAX_TABLE_VARS;

/// The feasible assignments of the variables touched so far (ascending), as a table:
/// entry k has `vars[b]` true exactly for the set bits b of k. Variables whose value is
/// settled (a failed attempt revealed a stuck screw) are kept apart in `fixed`, so tables
/// stay small however many facts accumulate. Untouched variables keep their priors.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Knowledge {
    pub vars: Vec<usize>,
    pub feasible: Vec<bool>,
    /// Settled variables and their values, ascending by variable, none of them in `vars`.
    pub fixed: Vec<(usize, bool)>,
}

impl Default for Knowledge {
    fn default() -> Self {
        Knowledge {
            vars: vec![],
            feasible: vec![true],
            fixed: vec![],
        }
    }
}

impl Knowledge {
    /// The same knowledge over `vars` plus `extra` (nothing learnt about the new ones).
    pub fn extended(&self, extra: &[usize]) -> Option<Knowledge> {
        let known = |v: &usize| self.vars.contains(v) || self.fixed.iter().any(|f| f.0 == *v);
        if extra.iter().all(known) {
            return Some(self.clone());
        }
        let mut vars = self.vars.clone();
        vars.extend(extra.iter().copied().filter(|v| !known(v)));
        vars.sort_unstable();
        vars.dedup();
        if vars.len() > MAX_TABLE_VARS {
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
        Some(Knowledge {
            vars,
            feasible,
            fixed: self.fixed.clone(),
        })
    }

    /// Moves the variables the table settles (one value in every feasible entry) to
    /// `fixed`: the canonical form every method returns.
    pub fn normalized(mut self) -> Knowledge {
        if !self.feasible.iter().any(|&f| f) {
            return self;
        }
        let mut b = 0;
        while b < self.vars.len() {
            let (mut zero, mut one) = (false, false);
            for (k, &f) in self.feasible.iter().enumerate() {
                if f {
                    if k >> b & 1 == 1 {
                        one = true;
                    } else {
                        zero = true;
                    }
                }
            }
            if zero && one {
                b += 1;
                continue;
            }
            let v = self.vars.remove(b);
            self.fixed.push((v, one));
            let low = (1usize << b) - 1;
            self.feasible = (0..self.feasible.len() / 2)
                .map(|j| {
                    let k = (j & low) | ((j & !low) << 1) | (usize::from(one) << b);
                    self.feasible[k]
                })
                .collect();
        }
        self.fixed.sort_unstable();
        self
    }

    /// Keeps the entries whose full assignment passes `keep`.
    pub fn restricted(&self, n: usize, keep: impl Fn(&[bool]) -> bool) -> Knowledge {
        let mut k = self.clone();
        for j in 0..k.feasible.len() {
            if k.feasible[j] {
                k.feasible[j] = keep(&self.assignment(j, n));
            }
        }
        k.normalized()
    }

    /// The same knowledge after variables are renamed (variable v is called `map[v]`).
    pub fn permuted(&self, map: &[usize]) -> Knowledge {
        let renamed: Vec<usize> = self.vars.iter().map(|&v| map[v]).collect();
        let mut vars = renamed.clone();
        vars.sort_unstable();
        let mut fixed: Vec<(usize, bool)> = self.fixed.iter().map(|&(v, x)| (map[v], x)).collect();
        fixed.sort_unstable();
        if vars == renamed {
            return Knowledge {
                vars,
                feasible: self.feasible.clone(),
                fixed,
            };
        }
        // Bit b of the old index is variable renamed[b], at position pos[b] of the new order.
        let pos: Vec<usize> = renamed
            .iter()
            .map(|v| vars.iter().position(|w| w == v).unwrap_or(0))
            .collect();
        let mut feasible = vec![false; self.feasible.len()];
        for (k, &f) in self.feasible.iter().enumerate() {
            let j = pos
                .iter()
                .enumerate()
                .fold(0usize, |j, (b, &p)| j | ((k >> b & 1) << p));
            feasible[j] = f;
        }
        Knowledge {
            vars,
            feasible,
            fixed,
        }
    }

    /// The full assignment (all variables, untouched false) of table entry k.
    pub fn assignment(&self, k: usize, n: usize) -> Vec<bool> {
        let mut h = vec![false; n];
        for (b, &v) in self.vars.iter().enumerate() {
            h[v] = k >> b & 1 == 1;
        }
        for &(v, x) in &self.fixed {
            if v < n {
                h[v] = x;
            }
        }
        h
    }

    /// The prior weight of table entry k.
    pub fn weight(&self, k: usize, priors: &[f64]) -> f64 {
        let table: f64 = self
            .vars
            .iter()
            .enumerate()
            .map(|(b, &v)| {
                if k >> b & 1 == 1 {
                    priors[v]
                } else {
                    1.0 - priors[v]
                }
            })
            .product();
        let fixed: f64 = self
            .fixed
            .iter()
            .map(|&(v, x)| if x { priors[v] } else { 1.0 - priors[v] })
            .product();
        table * fixed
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

    /// P(outcome | table entry k) for every entry of the table (infeasible ones included):
    /// the likelihood Bayes' rule weighs the entries by. `self` must already cover the
    /// action's variables; a variable in neither the table nor `fixed` counts as false.
    pub fn likelihoods(&self, o: &Outcome) -> Vec<f64> {
        // Each case's variables as bit positions in this table, or settled values. A case
        // whose settled part fails never holds.
        type Lookup<'o> = (Vec<Option<usize>>, usize, &'o [u8], f64);
        let cases: Vec<Lookup> = o
            .cases
            .iter()
            .map(|c| {
                let mut constant = 0usize;
                let pos = c
                    .vars
                    .iter()
                    .enumerate()
                    .map(|(b, v)| {
                        if let Some(&(_, x)) = self.fixed.iter().find(|f| f.0 == *v) {
                            constant |= usize::from(x) << b;
                        }
                        self.vars.iter().position(|w| w == v)
                    })
                    .collect();
                (pos, constant, c.table.as_bytes(), c.p)
            })
            .collect();
        (0..self.feasible.len())
            .map(|k| {
                cases
                    .iter()
                    .filter(|(pos, constant, table, _)| {
                        let j = pos.iter().enumerate().fold(*constant, |j, (b, p)| {
                            j | p.map_or(0, |p| (k >> p & 1) << b)
                        });
                        table.get(j) == Some(&b'1')
                    })
                    .map(|c| c.3)
                    .sum()
            })
            .collect()
    }

    /// P(outcome | knowledge) and the knowledge after seeing it: the entries under which
    /// the outcome can happen. With outcomes left to chance the entries' weights change
    /// too; the exact planner folds that into the priors (`solve::exact`). `self` must
    /// already cover the action's variables.
    pub fn observe(&self, o: &Outcome, priors: &[f64], _n: usize) -> (f64, Knowledge) {
        let (mut total, mut hit) = (0.0, 0.0);
        let mut feasible = self.feasible.clone();
        let likelihoods = self.likelihoods(o);
        for (k, f) in feasible.iter_mut().enumerate() {
            if !*f {
                continue;
            }
            let w = self.weight(k, priors);
            total += w;
            let p = likelihoods[k];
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
                fixed: self.fixed.clone(),
            }
            .normalized(),
        )
    }

    /// What is still worth knowing in graph state `s`: variables of parts no longer present
    /// can never matter again and are dropped, when the table factors so that dropping
    /// them loses nothing (always, unless one observation tied them to a present part's
    /// variable). Keeps tables small and equal beliefs equal.
    pub fn relevant(mut self, g: &Graph, s: usize) -> Knowledge {
        let removed = &g.states[s].removed;
        if g.states[s].terminal.is_some() {
            return self;
        }
        let gone = |v: usize| {
            let h = &g.hidden[v];
            removed.contains(&h.part) || h.with.is_some_and(|w| removed.contains(&w))
        };
        self.fixed.retain(|&(v, _)| !gone(v));
        if self.vars.is_empty() {
            return self;
        }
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
            fixed: self.fixed,
        }
    }

    /// The same knowledge plus facts (variable, value): what ideal start readings establish.
    pub fn with_facts(&self, facts: &[(usize, bool)]) -> Knowledge {
        let mut k = self.clone();
        for &(v, x) in facts {
            if let Some(&(_, y)) = k.fixed.iter().find(|f| f.0 == v) {
                if x != y {
                    k.feasible.iter_mut().for_each(|f| *f = false);
                }
            } else if let Some(b) = k.vars.iter().position(|&u| u == v) {
                for j in 0..k.feasible.len() {
                    k.feasible[j] = k.feasible[j] && (j >> b & 1 == 1) == x;
                }
            } else {
                k.fixed.push((v, x));
            }
        }
        k.fixed.sort_unstable();
        k.normalized()
    }

    /// The facts ideal direct-state readers establish when the hidden truth is `truth`.
    pub fn ideal_facts(g: &Graph, truth: &[bool]) -> Vec<(usize, bool)> {
        g.observers
            .direct
            .iter()
            .filter(|r| r.is_ideal())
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
        k.normalized()
    }

    /// The feasible assignment closest to the nominal model: fewest conditions true.
    pub fn most_nominal(&self, n: usize) -> Option<Vec<bool>> {
        (0..self.feasible.len())
            .filter(|&k| self.feasible[k])
            .min_by_key(|&k| (k.count_ones(), k))
            .map(|k| self.assignment(k, n))
    }
}

/// Priors after renaming variables (variable v is called `map[v]`).
pub fn permute_priors(priors: &[f64], map: &[usize]) -> Vec<f64> {
    let mut out = priors.to_vec();
    for (v, &to) in map.iter().enumerate() {
        out[to] = priors[v];
    }
    out
}
