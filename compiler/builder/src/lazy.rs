//! The graph on demand: states made as a search reaches them, and a state's actions made
//! only when the search expands it. With the exact planner's bounds (`Space::value_bound`)
//! a search expands a fraction of the reachable states, so compile time and memory follow
//! the plan rather than the product (issue "Real size", on-demand states).
//!
//! The selection of parts that matter is checked as states are expanded, as in the full
//! build; when a state shows that a part left out matters, the search starts again with it
//! in ([`solve`]). Twin symmetry is a full-build feature: on demand, `symmetry` is off.

use crate::build::{BuildError, Builder, GraphOptions, seed_parts};
use crate::symmetry::Symmetry;
use dsm_frontend::model::{ActionTime, GiveUpMode, Model, System};
use dsm_geometry::psi::{Analysis, Solid};
use dsm_runtime::model::graph::{GiveUp, Graph, State};
use dsm_runtime::model::knowledge::Knowledge;
use dsm_runtime::model::space::Space;
use dsm_runtime::solve::SolveError;
use dsm_runtime::solve::exact::{self, ExactPolicy, SearchError};
use std::collections::BTreeMap;

/// A graph that grows as a planner expands its states.
pub struct OnDemand<'a> {
    b: Builder<'a>,
    expanded: Vec<bool>,
    bound: Bound,
}

impl<'a> OnDemand<'a> {
    fn new(
        model: &'a Model,
        system: &'a System,
        analysis: &'a Analysis,
        solids: &'a [Solid],
        opts: GraphOptions,
        relevant: &[bool],
    ) -> Result<OnDemand<'a>, BuildError> {
        let mut b = Builder::new(
            model,
            system,
            analysis,
            solids,
            opts,
            Symmetry::none(),
            relevant,
        );
        b.start()?;
        b.queue.clear();
        let bound = Bound::new(&b, model, system);
        Ok(OnDemand {
            b,
            expanded: vec![],
            bound,
        })
    }

    /// States made so far (expanded or only reached).
    pub fn states(&self) -> usize {
        self.b.graph.states.len()
    }
}

impl Space for OnDemand<'_> {
    type Error = BuildError;

    fn graph(&self) -> &Graph {
        &self.b.graph
    }

    fn expand(&mut self, s: usize) -> Result<(), BuildError> {
        if self.expanded.len() <= s {
            self.expanded.resize(s + 1, false);
        }
        if std::mem::replace(&mut self.expanded[s], true) {
            return Ok(());
        }
        let Some(key) = self.b.key_of.get(s).cloned().flatten() else {
            return Ok(());
        };
        let result = self.b.expand(&key);
        // States are expanded when the search asks, not breadth first.
        self.b.queue.clear();
        result
    }

    fn value_bound(&self, s: usize, k: &Knowledge, priors: &[f64]) -> f64 {
        self.bound.value(&self.b.graph.states[s], k, priors)
    }
}

/// What the search found, and how much of the graph it made.
pub struct Solved {
    pub policy: ExactPolicy,
    /// The graph as far as the search made it (the policy's states are all in it).
    pub graph: Graph,
    /// States made (expanded or reached as an outcome of an expanded one).
    pub states_made: usize,
}

/// Why an on-demand solve stopped.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum OnDemandError {
    #[error("{0}")]
    Build(BuildError),
    #[error("{0}")]
    Solve(SolveError),
}

/// The exact policy of a product on a system for `priors`, the graph made as the search
/// needs it. Starts from the parts that matter on their face (`seed_parts`, or every part
/// with `all_parts`) and starts again with more when an expanded state shows they matter.
/// `give_up` overrides the product's mode. Under `unreachable`, whether the goal can still
/// be reached is a question about the whole graph (the baseline's plan), so the graph is
/// built whole first. `search` is the exact search's budget.
#[allow(clippy::too_many_arguments)]
pub fn solve(
    model: &Model,
    system: &System,
    analysis: &Analysis,
    solids: &[Solid],
    opts: GraphOptions,
    give_up: Option<GiveUp>,
    priors: &[f64],
    search: exact::Options,
) -> Result<Solved, OnDemandError> {
    let mode = give_up.unwrap_or(match model.product.as_ref().and_then(|p| p.give_up) {
        Some(GiveUpMode::Never) => GiveUp::Never,
        Some(GiveUpMode::Unreachable) => GiveUp::Unreachable,
        Some(GiveUpMode::Economic) | None => GiveUp::Economic,
    });
    if mode == GiveUp::Unreachable {
        let mut graph = crate::build::build(model, system, analysis, solids, opts)
            .map_err(OnDemandError::Build)?;
        graph.give_up = mode;
        let policy = exact::solve_with(&graph, priors, search).map_err(OnDemandError::Solve)?;
        return Ok(Solved {
            policy,
            states_made: graph.states.len(),
            graph,
        });
    }
    let mut relevant = if opts.all_parts {
        vec![true; model.parts.len()]
    } else {
        seed_parts(model)
    };
    loop {
        let mut space = OnDemand::new(model, system, analysis, solids, opts, &relevant)
            .map_err(OnDemandError::Build)?;
        space.b.graph.give_up = mode;
        match exact::solve_in_with(&mut space, priors, search) {
            Ok(policy) => {
                let states_made = space.states();
                return Ok(Solved {
                    policy,
                    graph: space.b.finish(),
                    states_made,
                });
            }
            Err(SearchError::Space(BuildError::Relevant(parts))) => {
                parts.into_iter().for_each(|k| relevant[k] = true);
            }
            Err(SearchError::Space(e)) => return Err(OnDemandError::Build(e)),
            Err(SearchError::Solve(e)) => return Err(OnDemandError::Solve(e)),
        }
    }
}

/// An admissible bound on what a state is worth, from the product's structure alone.
///
/// Every way on ends in one of three ways. Giving up costs the failure penalty F. Finding a
/// target missing costs at least one attempt on it. Reaching the goal removes every target
/// present, whole. A part that must leave whole - a target, a `keep` part, or one no cutting
/// tool of the system takes, unless it may turn out missing - needs gone first every part
/// that holds it whatever else is gone and whatever the hidden conditions (psi with only
/// the two and the parts that never leave present, which more parts can only restrict);
/// those are needed in turn, each at
/// least the cheaper of its removal and its cut. Every needed part takes a tool that separates it, and every tool
/// other than the mounted one takes a change: at least the smallest set of tools that
/// covers the needed parts, less the mounted one. So the value is at most
/// -min(F, missing, needed + changes).
///
/// A needed part that may be cut costs the cheaper of its cut and its removal whole, and
/// the removal whole needs gone first what holds it (each such part counted once, in the
/// first place that needs it, so no cost is counted twice). The conditions decide which of
/// the two is cheaper (a stuck screw leaves only the cut), so every cost is a distribution
/// over the untouched variables, each variable weighed once (a repeated one at its cheaper
/// value); the bound is the expectation of the minimum with giving up, as if every
/// condition were revealed for free: never below the value of the belief.
struct Bound {
    failure_penalty: f64,
    /// Per part: the least a removal or a cut of it costs (infinite when no tool of the
    /// system separates it).
    least: Vec<f64>,
    /// Per part: the least a removal whole costs (or an attempt, for a part that may be
    /// missing; infinite when no non-destructive tool separates it).
    whole_cost: Vec<f64>,
    /// Per part: the least an attempt on it costs (what finding it missing costs).
    attempt: Vec<f64>,
    /// Per part: whether it must leave whole (target, `keep`, or uncuttable and never
    /// missing), so that what holds it must go first.
    whole: Vec<bool>,
    /// Per part: the system's tools that separate it, as bits over `system.tools`.
    tools: Vec<u32>,
    /// Per bit of `tools`: the tool's index in the model.
    tool_index: Vec<usize>,
    t_change: f64,
    targets: Vec<usize>,
    /// Targets that may be missing.
    may_be_missing: Vec<bool>,
    /// `holds[i]`: the parts that block part i whatever else is gone.
    holds: Vec<Vec<usize>>,
    /// Parts that can be acted on (in the plan, not clamped).
    actable: Vec<bool>,
    /// Per part: the least a cut of it costs (infinite when it may not or cannot be cut).
    cut: Vec<f64>,
    /// Whether part j is free to leave while part k (which j holds) is still there, with
    /// only the parts that never leave beside them: by `(j, k)`; `(t, t)` for a target
    /// alone. What the hidden conditions make of a needed part's cost.
    leaves: BTreeMap<(usize, usize), Leaves>,
}

/// Whether a part can leave whole at the moment it must, as a function of the conditions.
#[derive(Clone, Copy, Debug)]
enum Leaves {
    Always,
    Never,
    /// Free exactly when variable `var` is false (a stuck nut on its bolt).
    UnlessTrue(usize),
    /// Depends on several variables: bounded by its cheapest way whatever they are.
    Depends,
}

/// Beyond this many points the distribution of a bound's cost is not tabulated: the bound
/// falls back to every part's cheapest way.
const MAX_POINTS: usize = 4096;

impl Bound {
    fn new(b: &Builder<'_>, model: &Model, system: &System) -> Bound {
        let n = model.parts.len();
        let product = model.product.as_ref();
        let targets: Vec<usize> = product
            .map(|p| p.targets.iter().map(|t| t.index).collect())
            .unwrap_or_default();
        let protected: Vec<bool> = (0..n)
            .map(|i| product.is_some_and(|p| p.targets.iter().chain(&p.keep).any(|r| r.index == i)))
            .collect();
        let may_be_missing: Vec<bool> = (0..n).map(|i| b.eol.missing_var(i).is_some()).collect();
        let mut least = vec![f64::INFINITY; n];
        let mut attempt = vec![f64::INFINITY; n];
        let mut cuttable = vec![false; n];
        let mut cut = vec![f64::INFINITY; n];
        let mut whole_cost = vec![f64::INFINITY; n];
        // More tools than bits would only weaken the change count: those are left out of it.
        let mut tools = vec![0u32; n];
        let tool_index: Vec<usize> = system.tools.iter().map(|t| t.index).take(16).collect();
        for (i, part) in model.parts.iter().enumerate() {
            for (bit, t) in system.tools.iter().enumerate() {
                let tool = &model.tools[t.index];
                if !tool.separates_part(i, part) {
                    continue;
                }
                if bit < tool_index.len() {
                    tools[i] |= 1 << bit;
                } else {
                    tools[i] = u32::MAX;
                }
                let whole = protected[i];
                let time = match tool.time {
                    ActionTime::Fixed { seconds } => seconds,
                    ActionTime::FromSpeed { speed_mm_s } if !tool.motion.is_destructive() => {
                        tool.pull_distance_mm.unwrap_or(0.0) / speed_mm_s
                    }
                    // A toolpath's length depends on the state: nothing below 0 is known.
                    _ => 0.0,
                };
                if tool.motion.is_destructive() {
                    if !whole {
                        cuttable[i] = true;
                        cut[i] = cut[i].min(time + system.t_place_s + part.value_s);
                        least[i] = least[i].min(cut[i]);
                    }
                } else {
                    least[i] = least[i].min(time + system.t_place_s);
                    whole_cost[i] = whole_cost[i].min(time + system.t_place_s);
                    attempt[i] = attempt[i].min(time);
                }
            }
        }
        for i in (0..n).filter(|&i| may_be_missing[i]) {
            least[i] = least[i].min(attempt[i]);
            whole_cost[i] = whole_cost[i].min(attempt[i]);
        }
        let targets_set: Vec<bool> = (0..n).map(|i| targets.contains(&i)).collect();
        // A target's holders are needed on the way to the goal even if it may be missing
        // (finding it missing is failure, bounded apart).
        let whole: Vec<bool> = (0..n)
            .map(|i| targets_set[i] || ((protected[i] || !cuttable[i]) && !may_be_missing[i]))
            .collect();
        let actable: Vec<bool> = (0..n).map(|i| b.graph.parts[i].in_plan).collect();
        // Parts that never leave (clamped, or outside the plan) are in every state: what
        // holds a part against them holds it in every state too.
        let stays: Vec<bool> = actable.iter().map(|a| !a).collect();
        let holds = (0..n)
            .map(|i| {
                if !actable[i] && !targets_set[i] {
                    return vec![];
                }
                (0..n)
                    .filter(|&j| j != i && actable[j])
                    .filter(|&j| {
                        let mut with = stays.clone();
                        with[i] = true;
                        with[j] = true;
                        b.eol.free_table(i, &with).is_ok_and(|t| t.never())
                    })
                    .collect()
            })
            .collect::<Vec<Vec<usize>>>();
        let leaves_with = |j: usize, k: usize| {
            let mut with = stays.clone();
            with[j] = true;
            with[k] = true;
            match b.eol.free_table(j, &with) {
                Ok(t) if t.never() => Leaves::Never,
                Ok(t) if t.table.iter().all(|&f| f) => Leaves::Always,
                Ok(t) if t.vars.len() == 1 && t.table == [true, false] => {
                    Leaves::UnlessTrue(t.vars[0])
                }
                _ => Leaves::Depends,
            }
        };
        let mut leaves = BTreeMap::new();
        for &t in &targets {
            leaves.insert((t, t), leaves_with(t, t));
        }
        for (k, held_by) in holds.iter().enumerate() {
            for &j in held_by {
                leaves.insert((j, k), leaves_with(j, k));
            }
        }
        Bound {
            failure_penalty: b.graph.failure_penalty,
            least,
            whole_cost,
            attempt,
            whole,
            targets,
            may_be_missing,
            holds,
            actable,
            tools,
            tool_index,
            t_change: system.t_change_s,
            cut,
            leaves,
        }
    }

    /// The fewest tool changes that can take every part in `needed` (a bit set over the
    /// system's tools per part), with `mounted` on: the smallest set of tools meeting every
    /// part's, less the mounted one if it is in it.
    fn changes(&self, needed: &[usize], mounted: Option<usize>) -> usize {
        let k = self.tool_index.len();
        if needed.iter().any(|&j| self.tools[j] == u32::MAX) || k > 16 {
            return 0;
        }
        let on = mounted
            .and_then(|m| self.tool_index.iter().position(|&t| t == m))
            .map_or(0u32, |b| 1 << b);
        (0u32..1 << k)
            .filter(|set| needed.iter().all(|&j| self.tools[j] & set != 0))
            .map(|set| set.count_ones() as usize - usize::from(set & on != 0))
            .min()
            .unwrap_or(0)
    }

    /// The bound for state `s` knowing `k`, untouched variables at `priors`: the cost of
    /// each needed part is a distribution over the untouched variables (struct doc), and
    /// the expectation is taken of the minimum with giving up, per assignment, which is
    /// what keeps it a bound.
    fn value(&self, s: &State, k: &Knowledge, priors: &[f64]) -> f64 {
        if s.terminal.is_some() {
            return 0.0;
        }
        let present = |i: usize| !s.removed.contains(&i);
        let n = self.least.len();
        let mut needed = vec![false; n];
        // The parts needed whatever the way: the targets and, through every part that
        // must leave whole, what holds it; each with the needed part it makes way for
        // (itself for a target).
        let mut todo: Vec<(usize, usize)> = self
            .targets
            .iter()
            .copied()
            .filter(|&t| present(t))
            .map(|t| (t, t))
            .collect();
        let mut give_up = self.failure_penalty;
        for &(t, _) in &todo {
            if self.may_be_missing[t] {
                give_up = give_up.min(self.attempt[t]);
            }
        }
        let mut list = vec![];
        while let Some((i, parent)) = todo.pop() {
            if std::mem::replace(&mut needed[i], true) {
                continue;
            }
            list.push((i, parent));
            if self.actable[i] && self.whole[i] {
                todo.extend(
                    self.holds[i]
                        .iter()
                        .copied()
                        .filter(|&j| present(j) && !needed[j])
                        .map(|j| (j, i)),
                );
            }
        }
        let parts: Vec<usize> = list.iter().map(|&(i, _)| i).collect();
        let mut walk = Walk {
            bound: self,
            present: &present,
            k,
            priors,
            claimed: needed,
            seen: vec![],
        };
        let mut total = Dist::point(0.0);
        for &(i, parent) in &list {
            total = total.add(&walk.cost(i, parent));
        }
        let changes = self.t_change * self.changes(&parts, s.tool) as f64;
        -total.add(&Dist::point(changes)).expect_min(give_up)
    }
}

/// One walk of [`Bound::value`] over the parts a state needs: which are counted already, and
/// which variables are weighed already.
struct Walk<'w, P: Fn(usize) -> bool> {
    bound: &'w Bound,
    present: &'w P,
    k: &'w Knowledge,
    priors: &'w [f64],
    /// Parts whose cost is counted (or being counted) somewhere.
    claimed: Vec<bool>,
    /// Variables weighed by a distribution already.
    seen: Vec<usize>,
}

impl<P: Fn(usize) -> bool> Walk<'_, P> {
    /// What part `i` costs on the way to `parent` (itself for a target): its cut, or its
    /// removal whole after what holds it and is not counted elsewhere, as the conditions
    /// allow.
    fn cost(&mut self, i: usize, parent: usize) -> Dist {
        let b = self.bound;
        if !b.actable[i] {
            // A part that cannot be acted on never leaves: the goal is out of reach.
            return Dist::point(f64::INFINITY);
        }
        let leaves = b
            .leaves
            .get(&(i, parent))
            .copied()
            .unwrap_or(Leaves::Depends);
        if matches!(leaves, Leaves::Never) {
            return Dist::point(b.cut[i]);
        }
        // The removal whole: the part itself, then what holds it and is counted nowhere.
        let mut whole = Dist::point(if b.whole[i] {
            b.least[i]
        } else {
            b.whole_cost[i]
        });
        let holders: Vec<usize> = b.holds[i]
            .iter()
            .copied()
            .filter(|&j| (self.present)(j) && !self.claimed[j])
            .collect();
        for &j in &holders {
            self.claimed[j] = true;
        }
        for j in holders {
            whole = whole.add(&self.cost(j, i));
        }
        // Either way, whichever is cheaper (a part that must leave whole has no cut).
        let either = if b.whole[i] {
            whole
        } else {
            whole.min_const(b.cut[i])
        };
        let Leaves::UnlessTrue(v) = leaves else {
            return either;
        };
        match settled(self.k, v) {
            Some(true) => return Dist::point(b.cut[i]),
            Some(false) => return either,
            None => {}
        }
        if self.k.vars.contains(&v) || self.seen.contains(&v) {
            // Tabulated with others, or weighed already: the cheaper value.
            return either;
        }
        self.seen.push(v);
        let q = self.priors.get(v).copied().unwrap_or(0.0);
        Dist::mix(q, &Dist::point(b.cut[i]), &either)
    }
}

/// A cost's distribution over independent conditions: (cost, probability) points, sorted by
/// cost, equal costs merged. Beyond [`MAX_POINTS`] points costs are rounded down onto a grid,
/// which only lowers them (so a bound stays a bound).
#[derive(Clone, Debug)]
struct Dist(Vec<(f64, f64)>);

impl Dist {
    fn point(c: f64) -> Dist {
        Dist(vec![(c, 1.0)])
    }

    /// The sum of two independent costs.
    fn add(&self, o: &Dist) -> Dist {
        let mut out = Vec::with_capacity(self.0.len() * o.0.len());
        for &(a, p) in &self.0 {
            for &(b, q) in &o.0 {
                out.push((a + b, p * q));
            }
        }
        Dist::merged(out)
    }

    /// The cost, or `c` where that is cheaper.
    fn min_const(&self, c: f64) -> Dist {
        Dist::merged(self.0.iter().map(|&(x, p)| (x.min(c), p)).collect())
    }

    /// `a` with probability q, else `b`.
    fn mix(q: f64, a: &Dist, b: &Dist) -> Dist {
        let mut out = vec![];
        if q > 0.0 {
            out.extend(a.0.iter().map(|&(x, p)| (x, p * q)));
        }
        if q < 1.0 {
            out.extend(b.0.iter().map(|&(x, p)| (x, p * (1.0 - q))));
        }
        Dist::merged(out)
    }

    /// E[min(cost, cap)].
    fn expect_min(&self, cap: f64) -> f64 {
        self.0.iter().map(|&(x, p)| p * x.min(cap)).sum()
    }

    fn merged(mut points: Vec<(f64, f64)>) -> Dist {
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        if points.len() > MAX_POINTS {
            let finite: Vec<f64> = points
                .iter()
                .map(|p| p.0)
                .filter(|x| x.is_finite())
                .collect();
            if let (Some(&lo), Some(&hi)) = (finite.first(), finite.last()) {
                let step = (hi - lo) / (MAX_POINTS / 2) as f64;
                if step > 0.0 {
                    for p in points.iter_mut().filter(|p| p.0.is_finite()) {
                        p.0 = lo + ((p.0 - lo) / step).floor() * step;
                    }
                }
            }
        }
        let mut out: Vec<(f64, f64)> = Vec::with_capacity(points.len());
        for (x, p) in points {
            match out.last_mut() {
                Some(last) if last.0 == x => last.1 += p,
                _ => out.push((x, p)),
            }
        }
        Dist(out)
    }
}

/// A variable's value when `k` has settled it.
fn settled(k: &Knowledge, v: usize) -> Option<bool> {
    k.fixed.iter().find(|f| f.0 == v).map(|f| f.1)
}
