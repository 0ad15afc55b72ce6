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
use dsm_frontend::model::{ActionTime, Model, System};
use dsm_geometry::psi::{Analysis, Solid};
use dsm_runtime::model::graph::{Graph, State};
use dsm_runtime::model::space::Space;
use dsm_runtime::solve::SolveError;
use dsm_runtime::solve::exact::{self, ExactPolicy, SearchError};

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

    fn value_bound(&self, s: usize) -> f64 {
        self.bound.value(&self.b.graph.states[s])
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
pub fn solve(
    model: &Model,
    system: &System,
    analysis: &Analysis,
    solids: &[Solid],
    opts: GraphOptions,
    priors: &[f64],
) -> Result<Solved, OnDemandError> {
    let mut relevant = if opts.all_parts {
        vec![true; model.parts.len()]
    } else {
        seed_parts(model)
    };
    loop {
        let mut space = OnDemand::new(model, system, analysis, solids, opts, &relevant)
            .map_err(OnDemandError::Build)?;
        match exact::solve_in(&mut space, priors) {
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
/// least the cheaper of its removal and its cut; a part that may be cut needs nothing
/// cleared behind it. Every needed part takes a tool that separates it, and every tool
/// other than the mounted one takes a change: at least the smallest set of tools that
/// covers the needed parts, less the mounted one. So the value is at most
/// -min(F, missing, needed + changes).
struct Bound {
    failure_penalty: f64,
    /// Per part: the least a removal or a cut of it costs (infinite when no tool of the
    /// system separates it).
    least: Vec<f64>,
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
    /// `holds[i]`: the parts that block part i (a whole part) whatever else is gone.
    holds: Vec<Vec<usize>>,
    /// Parts that can be acted on (in the plan, not clamped).
    actable: Vec<bool>,
}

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
                        least[i] = least[i].min(time + system.t_place_s + part.value_s);
                    }
                } else {
                    least[i] = least[i].min(time + system.t_place_s);
                    attempt[i] = attempt[i].min(time);
                }
            }
        }
        for i in (0..n).filter(|&i| may_be_missing[i]) {
            least[i] = least[i].min(attempt[i]);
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
                if !whole[i] {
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
            .collect();
        Bound {
            failure_penalty: b.graph.failure_penalty,
            least,
            attempt,
            whole,
            targets,
            may_be_missing,
            holds,
            actable,
            tools,
            tool_index,
            t_change: system.t_change_s,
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

    fn value(&self, s: &State) -> f64 {
        if s.terminal.is_some() {
            return 0.0;
        }
        let present = |i: usize| !s.removed.contains(&i);
        let mut needed = vec![false; self.least.len()];
        let mut todo: Vec<usize> = self
            .targets
            .iter()
            .copied()
            .filter(|&t| present(t))
            .collect();
        let mut missing = f64::INFINITY;
        for &t in &todo {
            if self.may_be_missing[t] {
                missing = missing.min(self.attempt[t]);
            }
        }
        let mut cost = 0.0;
        let mut list = vec![];
        while let Some(i) = todo.pop() {
            if std::mem::replace(&mut needed[i], true) {
                continue;
            }
            list.push(i);
            // A part that cannot be acted on never leaves: the goal is out of reach.
            cost += if self.actable[i] {
                self.least[i]
            } else {
                f64::INFINITY
            };
            if self.whole[i] {
                todo.extend(
                    self.holds[i]
                        .iter()
                        .copied()
                        .filter(|&j| present(j) && !needed[j]),
                );
            }
        }
        if cost.is_finite() {
            cost += self.t_change * self.changes(&list, s.tool) as f64;
        }
        -self.failure_penalty.min(missing).min(cost)
    }
}
