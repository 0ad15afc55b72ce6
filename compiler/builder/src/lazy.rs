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
use dsm_frontend::model::{ActionTime, GiveUpMode, Model, ObserverMode, System};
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

/// The bound [`Bound`] puts on the start state's value before any reading, with every
/// part in the plan: what the search starts from. For tests that hold it against optima.
pub fn start_bound(
    model: &Model,
    system: &System,
    analysis: &Analysis,
    solids: &[Solid],
    opts: GraphOptions,
    priors: &[f64],
) -> Result<f64, BuildError> {
    let relevant = vec![true; model.parts.len()];
    let space = OnDemand::new(model, system, analysis, solids, opts, &relevant)?;
    let g = space.graph();
    Ok(space.value_bound(g.start, &Knowledge::default(), priors))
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
/// A second bound prices what learning the conditions costs ([`Seq`],
/// [`Walk::sequential`]); the value is the smaller of the two.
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
    /// Per part: the bits of `tools` that cut it (destructive tools).
    cut_tools: Vec<u32>,
    /// Whether the system has an inspection, which may read a condition without an
    /// attempt: the sequential bound then prices learning at 0 (whatever the inspection
    /// detects and watches) and leaves a glued target to the revealed bound.
    inspects: bool,
    /// Per hidden variable of a `leaves` entry: the parts whose freedom it can change
    /// (`Eol::touched_by`), so the only attempts that can reveal it.
    touched: BTreeMap<usize, Option<Vec<usize>>>,
    /// Per bit of `tools`: the tool's index in the model.
    tool_index: Vec<usize>,
    /// The tools that remove some target (bits of `tools`): one of them is the last.
    last: u32,
    /// Whether changes are counted beyond the fewest tools: they cost something and every
    /// part's tools fit in the bits.
    counts_changes: bool,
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
        let mut cut_tools = vec![0u32; n];
        let tool_index: Vec<usize> = system.tools.iter().map(|t| t.index).take(16).collect();
        for (i, part) in model.parts.iter().enumerate() {
            for (bit, t) in system.tools.iter().enumerate() {
                let tool = &model.tools[t.index];
                if !tool.separates_part(i, part) {
                    continue;
                }
                if bit < tool_index.len() {
                    tools[i] |= 1 << bit;
                    if tool.motion.is_destructive() {
                        cut_tools[i] |= 1 << bit;
                    }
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
        let touched = leaves
            .values()
            .filter_map(|l| match l {
                Leaves::UnlessTrue(v) => Some((*v, b.eol.touched_by(*v))),
                _ => None,
            })
            .collect();
        let inspects = system
            .observers
            .iter()
            .any(|o| model.observers[o.index].mode == ObserverMode::Inspection);
        let last = targets.iter().fold(0, |m, &t| m | tools[t]);
        let counts_changes = system.t_change_s > 0.0 && !tools.contains(&u32::MAX);
        Bound {
            failure_penalty: b.graph.failure_penalty,
            cut_tools,
            inspects,
            touched,
            least,
            whole_cost,
            attempt,
            whole,
            targets,
            may_be_missing,
            holds,
            actable,
            tools,
            last,
            counts_changes,
            tool_index,
            t_change: system.t_change_s,
            cut,
            leaves,
        }
    }

    /// The least a removal of part `i` whole costs: its cheapest way where it must leave
    /// whole, its cheapest non-destructive way otherwise.
    fn removal(&self, i: usize) -> f64 {
        if self.whole[i] {
            self.least[i]
        } else {
            self.whole_cost[i]
        }
    }

    /// Whether only an attempt on `part` can reveal variable `v`: every other part whose
    /// freedom `v` changes is in `also` (a part `part` holds anyway) or never acted on.
    fn revealed_only_by(&self, v: usize, part: usize, also: &[usize]) -> bool {
        self.touched.get(&v).is_some_and(|t| {
            t.as_ref().is_some_and(|t| {
                t.contains(&part)
                    && t.iter()
                        .all(|&x| x == part || also.contains(&x) || !self.actable[x])
            })
        })
    }

    /// The fewest tool changes that can take every part in `needed` (a bit set over the
    /// system's tools per part), with `mounted` on: the smallest set of tools meeting every
    /// part's, less the mounted one if it is in it.
    fn changes(&self, needed: &[usize], mounted: Option<usize>) -> usize {
        self.changes_with(needed, &[], mounted)
    }

    /// [`Bound::changes`] where the set of tools must also meet each of `required` (bit sets
    /// over the system's tools: a cut that is certain to be needed, a test to be made).
    fn changes_with(&self, needed: &[usize], required: &[u32], mounted: Option<usize>) -> usize {
        let k = self.tool_index.len();
        if needed.iter().any(|&j| self.tools[j] == u32::MAX) || required.contains(&u32::MAX) {
            return 0;
        }
        let on = mounted
            .and_then(|m| self.tool_index.iter().position(|&t| t == m))
            .map_or(0u32, |b| 1 << b);
        (0u32..1 << k)
            .filter(|set| needed.iter().all(|&j| self.tools[j] & set != 0))
            .filter(|set| required.iter().all(|&r| r & set != 0))
            .map(|set| {
                let changes = set.count_ones() as usize;
                // The last action removes a target: where only the mounted tool of the set
                // can, it is mounted again after the others.
                let again = set != on && set & self.last & !on == 0;
                changes - usize::from(set & on != 0 && !again)
            })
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
        let changes = self.t_change * self.changes(&parts, s.tool) as f64;
        let mut walk = Walk {
            bound: self,
            present: &present,
            k,
            priors,
            claimed: needed.clone(),
            seen: vec![],
            mounted: s.tool,
            parts: &parts,
        };
        let mut total = Dist::point(0.0);
        for &(i, parent) in &list {
            total = total.add(&walk.cost(i, parent));
        }
        let revealed = total.add(&Dist::point(changes)).expect_min(give_up);
        // The same walk, pricing what learning a condition costs (struct doc of `Seq`).
        let mut walk = Walk {
            claimed: needed,
            seen: vec![],
            ..walk
        };
        if give_up < self.failure_penalty {
            // A target may be missing: the sequential bound does not model finding it so.
            return -revealed;
        }
        -walk.sequential(&list, changes, give_up).max(revealed)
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
    /// The tool mounted in the state.
    mounted: Option<usize>,
    /// The parts needed whatever the way (what the tool-change count covers).
    parts: &'w [usize],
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
        let mut whole = Dist::point(b.removal(i));
        let holders = self.claim_holders(i);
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
        if self.tabled(v) || self.seen.contains(&v) {
            // Tabulated with others, or weighed already: the cheaper value.
            return either;
        }
        self.seen.push(v);
        let q = self.priors.get(v).copied().unwrap_or(0.0);
        Dist::mix(q, &Dist::point(b.cut[i]), &either)
    }
}

/// The sequential bound: what the revealed-for-free bound leaves out is that learning a
/// condition costs an attempt. A part that may be cut (a cover) with holders that each may
/// be stuck (its screws) is, relaxed, a series test with a fallback: try the holders in some
/// order, each attempt costing at least `attempt`, and at the first that is stuck cut the
/// part instead (its cut, `M`; a stuck holder that could itself be cut for no less than `M`
/// adds nothing). Its optimal expected cost is `min(M, g)`, `g` the cost of trying every
/// holder in increasing order of expected test cost over prior and cutting at the first
/// failure (the series-testing order: Mitten 1960, Garey 1973), and of what is left (the
/// part's own removal, holders whose cost is tabulated as in the revealed bound) paid only
/// when the part leaves whole. Three relaxations keep it a bound: what is left paid as late
/// as possible, a holder that is not such a simple test revealed for free, and a holder's
/// outcome learnt exactly by its first attempt - or, where an inspection could read it, at
/// cost 0 and before any holder is removed (learning no longer means removing). The parts sum (independent conditions, disjoint
/// holders), with the tool changes; a state may be given up instead, which the sum ignores,
/// so it stands only where giving up costs at least the most the relaxed problem can still
/// cost (`Seq::worst` summed, with the changes and the revealed parts' outcome).
///
/// Where cutting the part takes a tool that no other present part uses, while a part
/// needed anyway takes only a tool that also lifts this one, the cut costs one tool change
/// more than the change count already holds: the tools a way uses, less that cutting tool,
/// still cover every needed part.
struct Seq {
    /// Expected cost of the relaxed part.
    expected: f64,
    /// The most completing the relaxed part can cost from any point.
    worst: f64,
    /// Its cut (with the change [`Walk::extra_change`] counts), what it costs when no test
    /// is made anywhere, and whether it has a test (without one it may leave whole).
    cut: f64,
    tested: bool,
    /// The tools that remove its tests whole: one of them is mounted if a test is made.
    test_tools: u32,
    /// The tools of which one must cut where the conditions leave no way whole (its own
    /// condition or a test's is true), with the probability of that; `(0, 0.0)` where
    /// [`Walk::extra_change`] already prices the cut's change.
    forced: (u32, f64),
    /// The part as a chain of tests for [`Walk::give_up_chains`], where it is one: no
    /// condition of its own and a single cost for the rest of its removal whole.
    chain: Option<Chain>,
}

impl Seq {
    /// A part that can only be cut, for `cut`.
    fn cut_only(cut: f64, forced: u32) -> Seq {
        Seq {
            expected: cut,
            worst: cut,
            cut,
            tested: false,
            test_tools: 0,
            forced: (forced, 1.0),
            chain: Some(Chain {
                tests: vec![],
                end: f64::INFINITY,
                stuck: true,
            }),
        }
    }
}

/// A part's tests in an order that dominates every other - each at least as likely to be
/// stuck as the next and no dearer - with what is left once all came out.
struct Chain {
    /// (prior of being stuck, expected cost of the attempt: its attempt and, when it comes
    /// out, its rest).
    tests: Vec<(f64, f64)>,
    /// The removal whole once every test came out.
    end: f64,
    /// A test is known stuck already: only the cut is left.
    stuck: bool,
}

impl Chain {
    /// The tests by prior, decreasing, each priced at the least of its own cost and the
    /// later ones' (cheaper tests: a relaxation), which makes every test dominate the next.
    fn dominant(mut tests: Vec<(f64, f64)>, end: f64) -> Chain {
        tests.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.total_cmp(&y.1)));
        let mut least = f64::INFINITY;
        for t in tests.iter_mut().rev() {
            least = least.min(t.1);
            t.1 = least;
        }
        Chain {
            tests,
            end,
            stuck: false,
        }
    }
}

/// Beyond this many states the chains' program is not run (the bound falls back).
const MAX_CHAIN_STATES: usize = 1 << 16;

/// How the sequential bound prices one needed part.
enum Priced {
    Sequential(Seq),
    /// Its cost's distribution, the conditions revealed for free (as in [`Bound::value`]).
    Revealed(Dist),
}

/// A holder tried as a simple test: its attempt's cost, its prior of being stuck, and what
/// its removal costs beyond the attempt (paid when it comes out, as a removal pays its
/// placing, unless an inspection could have told first).
struct Test {
    attempt: f64,
    q: f64,
    rest: f64,
    /// The tools that remove it whole, and those that cut it.
    tools: u32,
    cut_tools: u32,
}

impl<P: Fn(usize) -> bool> Walk<'_, P> {
    /// The sequential bound's cost of the needed parts `list` (with their parents) plus
    /// `changes` (struct doc of [`Seq`]). The parts priced sequentially sum; the others
    /// are revealed for free, and under each of their outcomes the sum stands where giving
    /// up (`give_up`) cannot undercut what is left, and otherwise the outcome's cost, or
    /// giving up where cheaper, bounds it alone.
    fn sequential(&mut self, list: &[(usize, usize)], changes: f64, give_up: f64) -> f64 {
        let (mut expected, mut worst, mut fixed) = (0.0, 0.0, 0.0);
        let mut revealed = Dist::point(changes);
        let alone = list.iter().filter(|&&(i, parent)| i == parent).count() == 1;
        let mut priced = vec![];
        for &(i, parent) in list {
            if let Some(cost) = self.doomed(i, parent, alone, give_up) {
                expected += cost;
                worst += cost;
                fixed += cost;
                continue;
            }
            match self.seq(i, parent) {
                Priced::Sequential(part) => priced.push(part),
                Priced::Revealed(d) => revealed = revealed.add(&d),
            }
        }
        let (parts, more) = self.with_changes(&priced, changes);
        expected += parts;
        worst += priced.iter().map(|p| p.worst).sum::<f64>() + more;
        // Where giving up may pay, the chains' program prices it (for a few outcomes).
        let chains = revealed.0.len() <= 8;
        revealed
            .0
            .iter()
            .map(|&(x, p)| {
                p * if x + worst <= give_up {
                    x + expected
                } else {
                    let chained = chains
                        .then(|| self.give_up_chains(&priced, x + fixed, changes, give_up))
                        .flatten();
                    x.min(give_up).max(chained.unwrap_or(f64::NEG_INFINITY))
                }
            })
            .sum()
    }

    /// The relaxed problem of [`Walk::sequential`] where giving up may pay, solved exactly:
    /// each part a [`Chain`] of tests, `rest` paid on completing (the revealed outcome and
    /// the lone target's attempt), giving up for `give_up` at any point. Within a part, an
    /// optimal plan tests along the chain: taking the dominating test first never costs
    /// more, whatever follows, since either failing leaves the same belief (the part can
    /// only be cut) and a plan that would fail the later one can be followed as if it had.
    /// Cuts teach nothing and wait until the end, where the plan completes - every part
    /// left open or stuck cut, every tested one lifted, with the tool changes the tools it
    /// then needs take (a cut's, the tests') - or gives up. A dynamic program over the
    /// chains' positions; `None` where a part is no chain or the positions are too many.
    fn give_up_chains(&self, priced: &[Seq], rest: f64, base: f64, give_up: f64) -> Option<f64> {
        let chains: Vec<&Chain> = priced
            .iter()
            .map(|p| p.chain.as_ref())
            .collect::<Option<_>>()?;
        if chains.is_empty() || chains.len() > 16 {
            return None;
        }
        // Positions per part: 0..=n tests out, or n + 1: stuck.
        let mut stride = Vec::with_capacity(chains.len());
        let mut total = 1usize;
        for c in &chains {
            stride.push(total);
            total = total.checked_mul(c.tests.len() + 2)?;
            if total > MAX_CHAIN_STATES {
                return None;
            }
        }
        let b = self.bound;
        let tested_tools = priced.iter().fold(0, |m, p| m | p.test_tools);
        // The changes a completion adds, by the parts it cuts and whether it tested.
        let mut increments: BTreeMap<(u32, bool), f64> = BTreeMap::new();
        let mut increment = |cut: u32, tested: bool| -> f64 {
            if !b.counts_changes {
                return 0.0;
            }
            *increments.entry((cut, tested)).or_insert_with(|| {
                let mut required: Vec<u32> = (0..priced.len())
                    .filter(|&j| cut >> j & 1 == 1 && priced[j].forced.0 != 0)
                    .map(|j| priced[j].forced.0)
                    .collect();
                // An inspection may read what an attempt would: no tool is then owed.
                if tested && tested_tools != 0 && !b.inspects {
                    required.push(tested_tools);
                }
                self.added_changes(&required, base)
            })
        };
        let mut value = vec![0.0; total];
        for idx in (0..total).rev() {
            let (mut done, mut cut, mut tested) = (rest, 0u32, false);
            let mut best = f64::INFINITY;
            for (j, c) in chains.iter().enumerate() {
                let n = c.tests.len();
                let at = idx / stride[j] % (n + 2);
                // A test made before this belief is paid: it needs no tool now.
                tested |= at > 0 && !c.stuck;
                if at == n + 1 || c.stuck {
                    done += priced[j].cut;
                    cut |= 1 << j;
                    continue;
                }
                if at == n && c.end.is_finite() {
                    // Every test out: lifted whole or cut, whichever is cheaper, and no
                    // tool required for it (either way's tools are at least none).
                    done += c.end.min(priced[j].cut);
                } else {
                    // Tests left, or no way whole (a holder that never leaves): the cut.
                    done += priced[j].cut;
                    cut |= 1 << j;
                }
                if at < n {
                    let (q, s) = c.tests[at];
                    let stuck = value[idx + (n + 1 - at) * stride[j]];
                    let out = value[idx + stride[j]];
                    best = best.min(s + q * stuck + (1.0 - q) * out);
                }
            }
            let complete = done + increment(cut, tested);
            value[idx] = best.min(complete).min(give_up);
        }
        let start: usize = chains
            .iter()
            .enumerate()
            .filter(|(_, c)| c.stuck)
            .map(|(j, c)| (c.tests.len() + 1) * stride[j])
            .sum();
        Some(value[start])
    }

    /// The sequentially priced parts' expected cost with the tool changes the change count
    /// `base` leaves out, and the most those changes add. Every tool a plan mounts takes a
    /// change (less the mounted one): a cutting tool where some part is forced to a cut,
    /// and a tool of the tests where any test is made; no test made anywhere leaves every
    /// part with a test only its cut. That is either relaxed problem's optimum: nothing
    /// is learnt before the first test, and after it the parts are independent again.
    fn with_changes(&self, priced: &[Seq], base: f64) -> (f64, f64) {
        let b = self.bound;
        let expected: f64 = priced.iter().map(|p| p.expected).sum();
        if !b.counts_changes {
            return (expected, 0.0);
        }
        // A cut forced with each of these tool sets, with the probability of any such.
        let mut forced: Vec<(u32, f64)> = vec![];
        for &(mask, p) in priced.iter().map(|p| &p.forced) {
            if mask == 0 || p <= 0.0 {
                continue;
            }
            match forced.iter_mut().find(|f| f.0 == mask) {
                Some(f) => f.1 = 1.0 - (1.0 - f.1) * (1.0 - p),
                None => forced.push((mask, p)),
            }
        }
        // Beyond a few distinct sets, the rarest are left out (fewer changes: a bound).
        forced.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
        forced.truncate(4);
        // A test is owed a tool only where whether a part is tested cannot hang on what the
        // relaxation reveals for free (its own condition, its other holders, a reading).
        let clean = !b.inspects
            && priced
                .iter()
                .all(|p| p.test_tools == 0 || p.chain.is_some());
        let tested = if clean {
            priced.iter().fold(0, |m, p| m | p.test_tools)
        } else {
            0
        };
        // E[changes] over which forced sets come true, with `always` required besides.
        let expected_changes = |always: &[u32]| -> (f64, f64) {
            let (mut mean, mut most) = (0.0, 0.0f64);
            for combo in 0u32..1 << forced.len() {
                let mut p = 1.0;
                let mut required = always.to_vec();
                for (bit, &(mask, q)) in forced.iter().enumerate() {
                    if combo >> bit & 1 == 1 {
                        p *= q;
                        required.push(mask);
                    } else {
                        p *= 1.0 - q;
                    }
                }
                let c = self.added_changes(&required, base);
                most = most.max(c);
                mean += p * c;
            }
            (mean, most)
        };
        let (with_tests, most) = if tested == 0 {
            expected_changes(&[])
        } else {
            expected_changes(&[tested])
        };
        let testing = expected + with_tests;
        if tested == 0 {
            return (testing, most);
        }
        // No test anywhere: every part with a test is cut, with its tool.
        let cuts: Vec<u32> = priced
            .iter()
            .filter(|p| p.tested && p.forced.0 != 0)
            .map(|p| p.forced.0)
            .collect();
        let (without, most_without) = expected_changes(&cuts);
        let untested: f64 = priced
            .iter()
            .map(|p| if p.tested { p.cut } else { p.expected })
            .sum::<f64>()
            + without;
        (testing.min(untested), most.max(most_without))
    }

    /// The time of the changes the needed parts' tools take once each of `required` is met
    /// too, beyond `base` (what the change count already holds).
    fn added_changes(&self, required: &[u32], base: f64) -> f64 {
        let b = self.bound;
        let changes = b.changes_with(self.parts, required, self.mounted);
        (b.t_change * changes as f64 - base).max(0.0)
    }

    /// Whether variable `v` is weighed jointly with others by the belief's table. A table
    /// whose every entry is still possible (a slipping tool's failure rules nothing out, it
    /// only moves the prior) is the product of the priors: its variables are independent
    /// again and are weighed like untouched ones.
    fn tabled(&self, v: usize) -> bool {
        self.k.vars.contains(&v) && !self.k.feasible.iter().all(|&f| f)
    }

    /// The holders of `i` present and counted nowhere yet, now counted here.
    fn claim_holders(&mut self, i: usize) -> Vec<usize> {
        let holders: Vec<usize> = self.bound.holds[i]
            .iter()
            .copied()
            .filter(|&j| (self.present)(j) && !self.claimed[j])
            .collect();
        for &j in &holders {
            self.claimed[j] = true;
        }
        holders
    }

    /// Whether variable `v`, at prior `q`, is still open to weigh: neither settled nor
    /// tabulated with others nor weighed already, and neither impossible nor certain.
    fn open(&self, v: usize, q: f64) -> bool {
        settled(self.k, v).is_none()
            && !self.tabled(v)
            && !self.seen.contains(&v)
            && q > 0.0
            && q < 1.0
    }

    /// The expected cost of target `i`, the only one the needed parts lead to (`alone`),
    /// when a condition of its own that only its attempt reveals (glue) may keep it from
    /// leaving: it is tried only once all
    /// that holds it is gone, so the way there is paid either way and then its removal, or
    /// the attempt and giving up. `None` where that is not the case.
    fn doomed(&mut self, i: usize, parent: usize, alone: bool, give_up: f64) -> Option<f64> {
        let b = self.bound;
        // An inspection might tell sooner, for less than the way there.
        if i != parent || !alone || !b.whole[i] || b.cut[i].is_finite() || b.inspects {
            return None;
        }
        let Some(Leaves::UnlessTrue(v)) = b.leaves.get(&(i, i)).copied() else {
            return None;
        };
        let q = self.priors.get(v).copied().unwrap_or(0.0);
        let simple = b.revealed_only_by(v, i, &[])
            && self.open(v, q)
            && b.actable[i]
            && b.least[i].is_finite();
        if !simple {
            return None;
        }
        self.seen.push(v);
        Some((1.0 - q) * b.least[i] + q * (b.attempt[i] + give_up))
    }

    /// Part `i` on the way to `parent`: sequentially where it may be cut (its holders that
    /// are simple tests in series), otherwise its revealed distribution.
    fn seq(&mut self, i: usize, parent: usize) -> Priced {
        let b = self.bound;
        let leaves = b.leaves.get(&(i, parent)).copied();
        let cuttable = b.actable[i] && !b.whole[i] && b.cut[i].is_finite();
        if !cuttable || matches!(leaves, Some(Leaves::Never)) {
            return Priced::Revealed(self.cost(i, parent));
        }
        let extra = self.extra_change(i);
        let cut = b.cut[i] + extra;
        // Where the cut's own change is priced in `cut`, its tool is not required again.
        let knife = if extra > 0.0 { 0 } else { b.cut_tools[i] };
        // The part's own condition: stuck, it can only be cut.
        let mut own_q = 0.0;
        if let Some(Leaves::UnlessTrue(v)) = leaves {
            match settled(self.k, v) {
                Some(true) => {
                    let forced = if b.may_be_missing[i] { 0 } else { knife };
                    return Priced::Sequential(Seq::cut_only(cut, forced));
                }
                Some(false) => {}
                None if self.tabled(v) || self.seen.contains(&v) => {}
                None => {
                    self.seen.push(v);
                    own_q = self.priors.get(v).copied().unwrap_or(0.0);
                }
            }
        }
        let holders = self.claim_holders(i);
        let mut tests = vec![];
        let mut deferred = Dist::point(b.whole_cost[i]);
        for j in holders {
            match self.test(j, i, cut) {
                Some(t) => tests.push(t),
                None => deferred = deferred.add(&self.cost(j, i)),
            }
        }
        // Where only an attempt reveals a holder, learning it is removing it: its rest is
        // paid then. Where an inspection may read it, the removal can wait until every
        // holder is known: its rest is left to the end.
        let now = !b.inspects;
        let spent = |t: &Test| t.attempt + if now { (1.0 - t.q) * t.rest } else { 0.0 };
        let later: f64 = if now {
            0.0
        } else {
            tests.iter().map(|t| t.rest).sum()
        };
        // The series-testing order: a test's expected cost over its prior, increasing.
        tests.sort_by(|x, y| (spent(x) * y.q).total_cmp(&(spent(y) * x.q)));
        let (mut before, mut through) = (0.0, 1.0);
        for t in &tests {
            before += through * (spent(t) + t.q * cut);
            through *= 1.0 - t.q;
        }
        let whole: f64 = deferred
            .0
            .iter()
            .map(|&(d, p)| p * cut.min(before + through * (d + later)))
            .sum();
        // Forced to the cut: its own condition true, or a test's (whose own cut is no
        // cheaper, so the way on is a cut, of it or of a test: one of their tools).
        let whole_possible: f64 = deferred
            .0
            .iter()
            .filter(|d| d.0.is_finite())
            .map(|d| d.1)
            .sum();
        let free: f64 = whole_possible * tests.iter().map(|t| 1.0 - t.q).product::<f64>();
        let forced_tools = if knife == 0 || b.may_be_missing[i] {
            0
        } else {
            tests.iter().fold(knife, |m, t| m | t.cut_tools)
        };
        let forced_p = if forced_tools == 0 {
            0.0
        } else {
            1.0 - (1.0 - own_q) * free
        };
        let chain = match deferred.0.as_slice() {
            [(d, _)] if own_q == 0.0 => Some(Chain::dominant(
                tests.iter().map(|t| (t.q, spent(t))).collect(),
                d + later,
            )),
            _ => None,
        };
        Priced::Sequential(Seq {
            expected: own_q * cut + (1.0 - own_q) * whole,
            worst: cut,
            cut,
            // A part that may be missing may leave without its tests' tool (or a cut).
            tested: !tests.is_empty() && !b.may_be_missing[i],
            test_tools: tests.iter().fold(0, |m, t| m | t.tools),
            forced: (forced_tools, forced_p),
            chain,
        })
    }

    /// Holder `j` of `parent` as a simple test: it has a condition of its own that nothing
    /// has settled or weighed yet and that only an attempt on it can reveal (the other
    /// parts whose freedom the condition changes are `parent`, which `j` holds anyway, or
    /// parts never acted on), whatever holds it is counted elsewhere, and when stuck it is
    /// no cheaper to cut than `parent` is (so the way on is the parent's cut).
    fn test(&mut self, j: usize, parent: usize, cut: f64) -> Option<Test> {
        let b = self.bound;
        let Some(Leaves::UnlessTrue(v)) = b.leaves.get(&(j, parent)).copied() else {
            return None;
        };
        let q = self.priors.get(v).copied().unwrap_or(0.0);
        let removal = b.removal(j);
        let simple = b.revealed_only_by(v, j, &[parent])
            && self.open(v, q)
            && b.actable[j]
            && removal.is_finite()
            && removal <= b.cut[j]
            && b.cut[j] >= cut
            && b.holds[j]
                .iter()
                .all(|&h| !(self.present)(h) || self.claimed[h]);
        if !simple {
            return None;
        }
        self.seen.push(v);
        let attempt = if b.inspects {
            0.0
        } else {
            b.attempt[j].min(removal)
        };
        Some(Test {
            attempt,
            q,
            rest: removal - attempt,
            tools: b.tools[j] & !b.cut_tools[j],
            cut_tools: b.cut_tools[j],
        })
    }

    /// The tool change that cutting part `i` adds to the change count (struct doc of
    /// [`Seq`]): its cutting tools serve no other present part that can be acted on and are
    /// not mounted, and a needed part takes only tools that also lift `i`.
    fn extra_change(&self, i: usize) -> f64 {
        let b = self.bound;
        let knife = b.cut_tools[i];
        let lifts = b.tools[i] & !knife;
        if knife == 0 || b.tools[i] == u32::MAX || b.t_change <= 0.0 {
            return 0.0;
        }
        let mounted = self
            .mounted
            .and_then(|m| b.tool_index.iter().position(|&t| t == m))
            .is_some_and(|bit| knife & (1 << bit) != 0);
        let alone = (0..b.tools.len())
            .filter(|&r| r != i && b.actable[r] && (self.present)(r))
            .all(|r| b.tools[r] & knife == 0);
        let covered = self.parts.iter().any(|&r| {
            r != i && b.tools[r] != 0 && b.tools[r] != u32::MAX && b.tools[r] & !lifts == 0
        });
        if !mounted && alone && covered {
            b.t_change
        } else {
            0.0
        }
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
