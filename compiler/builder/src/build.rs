//! Building the graph: every state reachable from the intact product, breadth first, with
//! its actions, outcomes, rewards and motion parameters (docs/model.md).

use crate::clearance::Clearance;
use crate::eol::{Eol, MAX_VARS_PER_PART};
use crate::symmetry::Symmetry;
use dsm_frontend::model::{ActionTime, Effect, GiveUpMode, Model, ObserverMode, System};
use dsm_geometry::hull::convex_hull as hull;
use dsm_geometry::mesh::V3;
use dsm_geometry::psi::{Analysis, Bits, Solid};
use dsm_runtime::model::graph::*;
use std::collections::{BTreeMap, VecDeque};

#[derive(Clone, Copy, Debug)]
pub struct GraphOptions {
    /// States beyond this are an error, not an out-of-memory.
    pub max_states: usize,
    /// The reward of giving up; `None`: minus the targets' total value.
    pub failure_penalty: Option<f64>,
    /// One state for every order of interchangeable parts (docs/model.md, symmetry).
    pub symmetry: bool,
    /// Act on every part, not only on those that can matter for the targets (see
    /// `Builder::verify_selection`; off by default: the selection keeps the optimum).
    pub all_parts: bool,
}

impl Default for GraphOptions {
    fn default() -> Self {
        GraphOptions {
            max_states: 200_000,
            failure_penalty: None,
            symmetry: false,
            all_parts: false,
        }
    }
}

#[derive(Debug, PartialEq)]
pub enum BuildError {
    TooManyStates {
        product: String,
        reached: usize,
        cap: usize,
    },
    TooManyVariables {
        part: String,
        count: usize,
    },
    /// A candidate class of twins turned out not to be interchangeable (internal: the
    /// builder retries without it).
    Asymmetric(usize),
    /// Parts left out of the plan turned out to matter (internal: the builder retries with
    /// them in).
    Relevant(Vec<usize>),
}

impl std::fmt::Display for BuildError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BuildError::TooManyStates {
                product,
                reached,
                cap,
            } => write!(
                f,
                "product `{product}`: the graph reached {reached} states, the cap is {cap}; raise it with `--max-states`, or split the product"
            ),
            BuildError::TooManyVariables { part, count } => write!(
                f,
                "part `{part}`: {count} hidden variables bear on whether it can move (at most {MAX_VARS_PER_PART}); attach fewer conditions to it and its neighbours"
            ),
            BuildError::Asymmetric(c) => write!(f, "twin class {c} is not interchangeable"),
            BuildError::Relevant(parts) => write!(f, "parts {parts:?} matter after all"),
        }
    }
}

/// A node before numbering: removed parts, destroyed parts, tool.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) struct Key {
    removed: Vec<bool>,
    destroyed: Vec<bool>,
    tool: Option<usize>,
}

pub(crate) struct Builder<'a> {
    model: &'a Model,
    system: &'a System,
    pub(crate) eol: Eol<'a>,
    solids: &'a [Solid],
    opts: GraphOptions,
    keys: BTreeMap<Key, usize>,
    /// Per state id: its key (`None` for goal and failure).
    pub(crate) key_of: Vec<Option<Key>>,
    pub(crate) queue: VecDeque<Key>,
    /// The graph so far: header, every state made, the actions of those expanded.
    pub(crate) graph: Graph,
    targets: Vec<usize>,
    /// Freedom tables by (part, parts present): states differing only in the tool share them.
    free_memo: BTreeMap<(usize, Vec<bool>), (crate::eol::FreeTable, Option<usize>)>,
    sym: Symmetry,
    /// The parts in the plan. The others stay in place and are never acted on; every
    /// expanded state checks that their presence changes none of its actions.
    relevant: Vec<bool>,
    fixed: Vec<bool>,
    /// Tool envelopes (`reach:`): the parts in the way, cached per tool, part, direction.
    clearance: Clearance<'a>,
    /// Per part, once asked: the mill's approach directions grouped by the parts in their
    /// way (`approaches`).
    approaches: Vec<Option<Vec<Approach>>>,
    /// Per part: whether it may be cut out of the way ([`Builder::cuttable`]), fixed with
    /// the selection.
    cuttable: Vec<bool>,
}

/// Directions a cut of one part may come from that the same parts block: the parts, and
/// the group's first direction in the order a cut prefers (its own axis, then a principal
/// axis, then by index), as that order's key.
#[derive(Clone, Debug)]
struct Approach {
    blockers: Vec<usize>,
    best: (bool, u8, usize),
}

/// Where an outcome leads, before states are numbered.
#[derive(Clone, Debug, PartialEq)]
enum Next {
    Key(Key),
    Failure,
}

/// An action before its outcomes' states are numbered: what verification compares.
#[derive(Clone, Debug)]
struct Spec {
    kind: ActionKind,
    part: usize,
    tool: usize,
    time_s: f64,
    motion: MotionParams,
    outcomes: Vec<(ActionResult, Next, f64, Vec<Case>)>,
}

pub fn build(
    model: &Model,
    system: &System,
    analysis: &Analysis,
    solids: &[Solid],
    opts: GraphOptions,
) -> Result<Graph, BuildError> {
    let mut sym = if opts.symmetry {
        Symmetry::candidates(model, system, solids)
    } else {
        Symmetry::none()
    };
    let mut relevant = if opts.all_parts {
        vec![true; model.parts.len()]
    } else {
        seed_parts(model)
    };
    loop {
        match build_with(
            model,
            system,
            analysis,
            solids,
            opts,
            sym.clone(),
            &relevant,
        ) {
            Err(BuildError::Asymmetric(c)) => sym = sym.without(c, model),
            Err(BuildError::Relevant(parts)) => parts.into_iter().for_each(|k| relevant[k] = true),
            other => return other,
        }
    }
}

/// Where the selection of parts that matter starts: the targets, every part an EOL
/// condition ties to one (`with:`) and the nuts threaded on one (`on:`), to a fixpoint. The builder adds the parts whose
/// presence turns out to change an action of the plan (see `Builder::verify_selection`).
pub(crate) fn seed_parts(model: &Model) -> Vec<bool> {
    let n = model.parts.len();
    let ties: Vec<(usize, usize)> = model
        .conditions
        .iter()
        .filter_map(|c| {
            let with = match &c.effect {
                Effect::Stuck { with, .. }
                | Effect::Loosened { with, .. }
                | Effect::Deformed { with, .. }
                | Effect::Damaged { with, .. } => with.as_ref().map(|w| w.index),
                Effect::Missing { .. } => None,
            };
            with.map(|w| (c.effect.part().index, w))
        })
        .collect();
    let mut seed = vec![false; n];
    let mut todo: Vec<usize> = model
        .product
        .iter()
        .flat_map(|p| p.targets.iter().map(|t| t.index))
        .collect();
    while let Some(j) = todo.pop() {
        if std::mem::replace(&mut seed[j], true) {
            continue;
        }
        for &(a, b) in &ties {
            if a == j && !seed[b] {
                todo.push(b);
            }
            if b == j && !seed[a] {
                todo.push(a);
            }
        }
        let nuts = model
            .parts
            .iter()
            .enumerate()
            .filter(|(k, p)| !seed[*k] && p.on.as_ref().is_some_and(|r| r.index == j));
        todo.extend(nuts.map(|(k, _)| k));
    }
    seed
}

fn build_with(
    model: &Model,
    system: &System,
    analysis: &Analysis,
    solids: &[Solid],
    opts: GraphOptions,
    sym: Symmetry,
    relevant: &[bool],
) -> Result<Graph, BuildError> {
    let mut b = Builder::new(model, system, analysis, solids, opts, sym, relevant);
    b.start()?;
    while let Some(key) = b.queue.pop_front() {
        b.expand(&key)?;
    }
    Ok(b.finish())
}

impl<'a> Builder<'a> {
    /// A builder with the graph's header made (parts, tools, hidden variables, scenarios,
    /// observers, the price of giving up) and only the goal and failure states.
    pub(crate) fn new(
        model: &'a Model,
        system: &'a System,
        analysis: &'a Analysis,
        solids: &'a [Solid],
        opts: GraphOptions,
        sym: Symmetry,
        relevant: &[bool],
    ) -> Builder<'a> {
        let product = model.product.as_ref();
        let targets: Vec<usize> = product
            .map(|p| p.targets.iter().map(|t| t.index).collect())
            .unwrap_or_default();
        let keep: Vec<usize> = product
            .map(|p| p.keep.iter().map(|t| t.index).collect())
            .unwrap_or_default();
        let n = model.parts.len();
        let fixed: Vec<bool> = (0..n)
            .map(|i| product.is_some_and(|p| p.fixed.iter().any(|r| r.index == i)))
            .collect();
        let terminal = |id: usize, t: Terminal| State {
            id,
            removed: vec![],
            destroyed: vec![],
            tool: None,
            terminal: Some(t),
            actions: vec![],
        };
        // Giving up costs the targets' value.
        let failure_penalty = opts
            .failure_penalty
            .unwrap_or_else(|| targets.iter().map(|&t| model.parts[t].value_s).sum());
        let graph = Graph {
            format: FORMAT.into(),
            version: 1,
            product: product.map_or_else(String::new, |p| p.name.clone()),
            system: system.name.clone(),
            sources: vec![],
            parts: model
                .parts
                .iter()
                .enumerate()
                .map(|(i, p)| PartInfo {
                    name: p.name.clone(),
                    value_s: p.value_s,
                    target: targets.contains(&i),
                    keep: keep.contains(&i),
                    in_plan: relevant[i] && !fixed[i],
                })
                .collect(),
            tools: model.tools.iter().map(|t| t.name.clone()).collect(),
            hidden: model
                .conditions
                .iter()
                .map(|c| Hidden {
                    name: c.name.clone(),
                    kind: c.effect.kind().name().into(),
                    part: c.effect.part().index,
                    with: match &c.effect {
                        Effect::Stuck { with, .. }
                        | Effect::Loosened { with, .. }
                        | Effect::Deformed { with, .. }
                        | Effect::Damaged { with, .. } => with.as_ref().map(|w| w.index),
                        Effect::Missing { .. } => None,
                    },
                    prior: c.prior,
                })
                .collect(),
            scenarios: model
                .scenarios
                .iter()
                .map(|s| ScenarioPriors {
                    name: s.name.clone(),
                    priors: model.priors(Some(s)),
                })
                .collect(),
            observers: observers(model, system),
            failure_penalty,
            give_up: match product.and_then(|p| p.give_up) {
                Some(GiveUpMode::Never) => GiveUp::Never,
                Some(GiveUpMode::Unreachable) => GiveUp::Unreachable,
                Some(GiveUpMode::Economic) | None => GiveUp::Economic,
            },
            start: 0,
            goal: 0,
            failure: 1,
            states: vec![terminal(0, Terminal::Goal), terminal(1, Terminal::Failure)],
            actions: vec![],
            symmetry: vec![],
        };
        let mut b = Builder {
            model,
            system,
            eol: Eol::new(model, analysis),
            solids,
            opts,
            keys: BTreeMap::new(),
            key_of: vec![None, None],
            queue: VecDeque::new(),
            graph,
            targets,
            free_memo: BTreeMap::new(),
            sym,
            relevant: relevant.to_vec(),
            fixed,
            clearance: Clearance::new(solids),
            approaches: vec![None; model.parts.len()],
            cuttable: vec![],
        };
        b.cuttable = (0..n).map(|k| b.cuttable(k)).collect();
        b
    }

    /// Part i's cut approaches grouped by what is in their way (computed once per part:
    /// the directions do not change from state to state, only which blockers are present).
    fn approaches(&mut self, i: usize) -> &[Approach] {
        if self.approaches[i].is_none() {
            let a = self.eol.analysis;
            let own_axes = self.solids.get(i).map_or(&[][..], |s| s.axes.as_slice());
            let on_axis = |k: usize| {
                let d = a.directions.get(k);
                !own_axes
                    .iter()
                    .any(|x| x.normalize().dot(&d).abs() > 1.0f64.to_radians().cos())
            };
            let mut groups: BTreeMap<Vec<usize>, (bool, u8, usize)> = BTreeMap::new();
            for k in 0..a.directions.len() {
                let key = (on_axis(k), a.directions.origins[k] as u8, k);
                groups
                    .entry(a.blockers(i, k))
                    .and_modify(|b| *b = (*b).min(key))
                    .or_insert(key);
            }
            self.approaches[i] = Some(
                groups
                    .into_iter()
                    .map(|(blockers, best)| Approach { blockers, best })
                    .collect(),
            );
        }
        self.approaches[i].as_deref().unwrap_or(&[])
    }

    /// Makes the intact product's state, the graph's start.
    pub(crate) fn start(&mut self) -> Result<usize, BuildError> {
        let n = self.model.parts.len();
        let (start, _) = self.state(Key {
            removed: vec![false; n],
            destroyed: vec![false; n],
            tool: None,
        })?;
        self.graph.start = start;
        Ok(start)
    }

    /// The graph, with its twin classes when outcomes rename twins.
    pub(crate) fn finish(mut self) -> Graph {
        if self.graph.has_relabels() {
            self.graph.symmetry = self.sym.classes.clone();
        }
        self.graph
    }
}

fn observers(model: &Model, system: &System) -> Observers {
    let mut out = Observers::default();
    for o in system.observers.iter().map(|r| &model.observers[r.index]) {
        match o.mode {
            ObserverMode::ActionFeedback => {
                if out.feedback.is_none() {
                    out.feedback = Some(Feedback {
                        observer: o.name.clone(),
                        p_tp: o.p_tp,
                        p_fp: o.p_fp,
                    });
                }
            }
            ObserverMode::Inspection => out.inspections.push(Inspection {
                observer: o.name.clone(),
                detects: o.detects.name().into(),
                p_tp: o.p_tp,
                p_fp: o.p_fp,
                time_s: o.time_s.unwrap_or(0.0),
            }),
            ObserverMode::DirectState => {
                for (v, c) in model.conditions.iter().enumerate() {
                    let part = c.effect.part().index;
                    if c.effect.kind() == o.detects
                        && o.parts.iter().any(|s| s.matches(part, &model.parts[part]))
                    {
                        out.direct.push(Direct {
                            observer: o.name.clone(),
                            variable: v,
                            p_tp: o.p_tp,
                            p_fp: o.p_fp,
                        });
                    }
                }
            }
        }
    }
    out
}

fn ones(v: &[bool]) -> Vec<usize> {
    v.iter()
        .enumerate()
        .filter(|(_, b)| **b)
        .map(|(i, _)| i)
        .collect()
}

fn table_string(t: &[bool]) -> String {
    t.iter().map(|&b| if b { '1' } else { '0' }).collect()
}

/// A key with its parts renamed (part p is called `map[p]`).
fn rename(key: &Key, map: &[usize]) -> Key {
    let mut removed = vec![false; key.removed.len()];
    let mut destroyed = vec![false; key.destroyed.len()];
    for (p, &to) in map.iter().enumerate() {
        removed[to] = key.removed[p];
        destroyed[to] = key.destroyed[p];
    }
    Key {
        removed,
        destroyed,
        tool: key.tool,
    }
}

/// Whether `a` renamed by (parts, vars) is `b`: same actions on the renamed parts, same
/// times and motions, outcomes to the renamed states with the same probabilities under
/// every assignment (renamed).
fn same_actions(
    a: &[Spec],
    b: &[Spec],
    parts: &[usize],
    vars: &[usize],
    n_vars: usize,
    motions: &dyn Fn(&Spec, &Spec) -> bool,
) -> bool {
    a.len() == b.len()
        && a.iter().all(|x| {
            b.iter().any(|y| {
                x.kind == y.kind
                    && parts[x.part] == y.part
                    && x.tool == y.tool
                    && (x.time_s - y.time_s).abs() < 1e-9
                    && motions(x, y)
                    && x.outcomes.len() == y.outcomes.len()
                    && x.outcomes.iter().zip(&y.outcomes).all(|(o, p)| {
                        o.0 == p.0
                            && (o.2 - p.2).abs() < 1e-9
                            && match (&o.1, &p.1) {
                                (Next::Failure, Next::Failure) => true,
                                (Next::Key(k), Next::Key(l)) => rename(k, parts) == *l,
                                _ => false,
                            }
                            && same_cases(&o.3, &p.3, vars, n_vars)
                    })
            })
        })
}

/// The probability of `a` at an assignment equals that of `b` at the renamed assignment.
fn same_cases(a: &[Case], b: &[Case], vars: &[usize], n_vars: usize) -> bool {
    let mut used: Vec<usize> = a
        .iter()
        .flat_map(|c| c.vars.iter().map(|&v| vars[v]))
        .chain(b.iter().flat_map(|c| c.vars.iter().copied()))
        .collect();
    used.sort_unstable();
    used.dedup();
    if used.len() > 16 {
        return false;
    }
    let p = |cases: &[Case], h: &[bool]| -> f64 {
        cases.iter().filter(|c| c.holds(h)).map(|c| c.p).sum()
    };
    (0..1usize << used.len()).all(|k| {
        let mut hb = vec![false; n_vars];
        for (i, &v) in used.iter().enumerate() {
            hb[v] = k >> i & 1 == 1;
        }
        // a's variable v is b's vars[v].
        let ha: Vec<bool> = (0..n_vars).map(|v| hb[vars[v]]).collect();
        (p(a, &ha) - p(b, &hb)).abs() < 1e-12
    })
}

impl Builder<'_> {
    /// Numbers an action's outcome states and adds it to state `id`.
    fn register(&mut self, id: usize, spec: Spec) -> Result<(), BuildError> {
        let mut outcomes = vec![];
        for (result, next, reward, cases) in spec.outcomes {
            let (next, relabel) = match next {
                Next::Failure => (self.graph.failure, Relabel::default()),
                Next::Key(k) => self.state(k)?,
            };
            outcomes.push(Outcome {
                result,
                next,
                reward,
                cases,
                relabel,
            });
        }
        let aid = self.graph.actions.len();
        self.graph.actions.push(Action {
            id: aid,
            state: id,
            kind: spec.kind,
            part: Some(spec.part),
            tool: Some(spec.tool),
            time_s: spec.time_s,
            motion: Some(spec.motion),
            outcomes,
        });
        self.graph.states[id].actions.push(aid);
        Ok(())
    }

    /// The id of a state, creating and queueing it when new.
    /// The id of a state (in canonical order of twins) and the renaming that got it there,
    /// creating and queueing it when new.
    fn state(&mut self, key: Key) -> Result<(usize, Relabel), BuildError> {
        if self
            .targets
            .iter()
            .all(|&t| key.removed[t] && !key.destroyed[t])
            && !self.targets.is_empty()
        {
            return Ok((self.graph.goal, Relabel::default()));
        }
        let map = self.sym.canonical(&key.removed, &key.destroyed);
        let relabel = self.sym.relabel(&map, self.model.conditions.len());
        let key = rename(&key, &map);
        if let Some(&id) = self.keys.get(&key) {
            return Ok((id, relabel));
        }
        let id = self.graph.states.len();
        if id >= self.opts.max_states {
            return Err(BuildError::TooManyStates {
                product: self
                    .model
                    .product
                    .as_ref()
                    .map_or_else(String::new, |p| p.name.clone()),
                reached: id,
                cap: self.opts.max_states,
            });
        }
        self.graph.states.push(State {
            id,
            removed: ones(&key.removed),
            destroyed: ones(&key.destroyed),
            tool: key.tool,
            terminal: None,
            actions: vec![],
        });
        self.keys.insert(key.clone(), id);
        self.key_of.push(Some(key.clone()));
        self.queue.push_back(key);
        Ok((id, relabel))
    }

    fn change(&self, key: &Key, tool: usize) -> f64 {
        if key.tool == Some(tool) {
            0.0
        } else {
            self.system.t_change_s
        }
    }

    /// Every action of a state, before numbering its outcomes' states.
    fn specs(&mut self, key: &Key) -> Result<Vec<Spec>, BuildError> {
        let present: Vec<bool> = key.removed.iter().map(|r| !r).collect();
        let out = self.specs_at(key, &present)?;
        self.verify_selection(key, &present, &out)?;
        Ok(out)
    }

    /// The actions of the parts in the plan, with `present` the parts physically there.
    fn specs_at(&mut self, key: &Key, present: &[bool]) -> Result<Vec<Spec>, BuildError> {
        let n = present.len();
        let mut out = vec![];
        // Clamped parts, and parts left out of the plan, are never acted on: they stay.
        let actable: Vec<bool> = (0..n)
            .map(|i| present[i] && self.relevant[i] && !self.fixed[i])
            .collect();
        let cuts = self
            .system
            .tools
            .iter()
            .any(|t| self.model.tools[t.index].motion.is_destructive());
        // Computed once per state for every cut's worth (`destroy`).
        let held: Vec<bool> = if cuts {
            (0..n).map(|j| self.may_be_held(j, present)).collect()
        } else {
            vec![]
        };
        for i in (0..n).filter(|&i| actable[i]) {
            for t in self.system.tools.clone() {
                let tool = &self.model.tools[t.index];
                if !tool.separates_part(i, &self.model.parts[i]) {
                    continue;
                }
                let spec = if tool.motion.is_destructive() {
                    self.destroy(key, present, &held, i, t.index)
                } else {
                    self.remove(key, present, i, t.index)?
                };
                out.extend(spec);
            }
        }
        Ok(out)
    }

    /// Why leaving the parts outside the plan in place keeps the optimum: every state
    /// checks that its actions - which exist, their outcomes, cases, rewards and next
    /// states (the pull direction aside, which costs nothing) - are the same as if those
    /// parts were not in the product at all. Then the reduced graph has the value of the
    /// product without them, which is at least the full product's (more parts only take
    /// directions away, and acting on them costs time and reveals only their own hidden
    /// variables); and it is at most the full product's, whose policies include every
    /// policy that never touches them. When a state fails the check, the parts that block
    /// the way are put in the plan and the graph is built again (`BuildError::Relevant`).
    fn verify_selection(
        &mut self,
        key: &Key,
        present: &[bool],
        specs: &[Spec],
    ) -> Result<(), BuildError> {
        let outside = |k: usize| !self.relevant[k] && !self.fixed[k];
        if !(0..present.len()).any(|k| present[k] && outside(k)) {
            return Ok(());
        }
        let bare: Vec<bool> = (0..present.len())
            .map(|k| present[k] && !outside(k))
            .collect();
        let without = self.specs_at(key, &bare)?;
        let essence = |s: &Spec| (s.kind, s.part, s.tool, s.time_s, s.outcomes.clone());
        let differ: Vec<usize> = (0..present.len())
            .filter(|&j| {
                let a: Vec<_> = specs.iter().filter(|s| s.part == j).map(essence).collect();
                let b: Vec<_> = without
                    .iter()
                    .filter(|s| s.part == j)
                    .map(essence)
                    .collect();
                a != b
            })
            .collect();
        if differ.is_empty() {
            return Ok(());
        }
        Err(BuildError::Relevant(self.culprits(&differ, present, &bare)))
    }

    /// The parts outside the plan to bring in for the parts whose actions they change: for
    /// each, the nuts outside the plan on it, on its bolt or its bolt itself; else the
    /// blockers outside the plan along the free direction (without them) that the fewest of
    /// them block; else (a cut whose worth they change) what holds the parts the cut would
    /// free; else the ones touching it; failing all, every part outside the plan.
    fn culprits(&self, differ: &[usize], present: &[bool], bare: &[bool]) -> Vec<usize> {
        let a = self.eol.analysis;
        let outside: Vec<usize> = (0..present.len())
            .filter(|&k| present[k] && !bare[k])
            .collect();
        let mut out = std::collections::BTreeSet::new();
        for &j in differ {
            // A nut outside the plan holds its bolt in every direction; a nut's bolt and
            // the other nuts on it decide what taking the nut off frees.
            let on = self.eol.threaded_on(j);
            let nuts: Vec<usize> = outside
                .iter()
                .copied()
                .filter(|&k| {
                    let k_on = self.eol.threaded_on(k);
                    k_on == Some(j) || Some(k) == on || (on.is_some() && k_on == on)
                })
                .collect();
            if !nuts.is_empty() {
                out.extend(nuts);
                continue;
            }
            // A tool's envelope that parts outside the plan stand in.
            let in_reach: Vec<usize> = self
                .reach_obstacles(j, bare)
                .into_iter()
                .chain(self.reach_obstacles(j, present))
                .filter(|k| outside.contains(k))
                .collect();
            if !in_reach.is_empty() {
                out.extend(in_reach);
                continue;
            }
            if let Some(blockers) = fewest_blockers(a, j, bare, &outside) {
                out.extend(blockers);
                continue;
            }
            // A cut of j whose worth they change: the parts it would free (its bolt, the
            // parts touching it) and what, outside the plan, holds those.
            let mut without_j = bare.to_vec();
            without_j[j] = false;
            let freeable = (0..present.len()).filter(|&m| {
                m != j && bare[m] && (on == Some(m) || a.contacts.contains(&(j.min(m), j.max(m))))
            });
            let held: Vec<usize> = freeable
                .filter_map(|m| fewest_blockers(a, m, &without_j, &outside))
                .flatten()
                .collect();
            if !held.is_empty() {
                out.extend(held);
                continue;
            }
            out.extend(
                outside
                    .iter()
                    .copied()
                    .filter(|&k| a.contacts.contains(&(j.min(k), j.max(k)))),
            );
        }
        if out.is_empty() {
            out.extend(outside);
        }
        out.into_iter().collect()
    }

    /// Every part (present or not) in the envelope of a tool of the system with `reach:`
    /// for part j, along the direction the builder takes j out along with `present`.
    fn reach_obstacles(&self, j: usize, present: &[bool]) -> Vec<usize> {
        let Some((_, Some(pull))) = self.free_memo.get(&(j, present.to_vec())) else {
            return vec![];
        };
        self.system
            .tools
            .iter()
            .filter_map(|t| {
                let tool = &self.model.tools[t.index];
                let envelope = tool.reach?;
                tool.separates_part(j, &self.model.parts[j]).then(|| {
                    let k = self.clearance.direction(&self.eol, tool, j, present, *pull);
                    self.clearance.obstacles(&self.eol, t.index, envelope, j, k)
                })
            })
            .flatten()
            .collect()
    }

    /// Checks that swapping twins maps this state's actions onto those of the swapped
    /// state: between neighbours of one status (the state is its own image) and across
    /// the boundary of two statuses (the image is another order of the same state).
    fn verify(&mut self, key: &Key, specs: &[Spec]) -> Result<(), BuildError> {
        let n_vars = self.model.conditions.len();
        for (c, class) in self.sym.classes.clone().iter().enumerate() {
            for w in class.windows(2) {
                let (a, b) = (w[0], w[1]);
                let mut swap: Vec<usize> = (0..key.removed.len()).collect();
                swap[a] = b;
                swap[b] = a;
                let vars = self.sym.var_map(&swap, n_vars);
                let image = rename(key, &swap);
                let other = if image == *key {
                    specs.to_vec()
                } else {
                    self.specs(&image)?
                };
                // Pull directions may differ (clearance picks among near-equal ones); the
                // graph keeps one, so each must be free in the other order too.
                let a = self.eol.analysis;
                let here: Vec<bool> = key.removed.iter().map(|r| !r).collect();
                let there: Vec<bool> = image.removed.iter().map(|r| !r).collect();
                let pull_free = |part: usize, present: &[bool], m: &MotionParams| {
                    let d = V3::new(m.pull[0], m.pull[1], m.pull[2]);
                    let k = (0..a.directions.len())
                        .max_by(|&x, &y| {
                            a.directions
                                .get(x)
                                .dot(&d)
                                .total_cmp(&a.directions.get(y).dot(&d))
                        })
                        .unwrap_or(0);
                    a.removable(part, present).get(k)
                };
                // A mill may come from another side when the time is the same: any side it
                // can reach passes only through parts touching the one it cuts.
                let motions = |x: &Spec, y: &Spec| {
                    x.motion == y.motion
                        || x.kind == ActionKind::Destroy
                        || (x.kind == ActionKind::Remove
                            && x.motion.distance_mm == y.motion.distance_mm
                            && pull_free(y.part, &there, &x.motion)
                            && pull_free(x.part, &here, &y.motion))
                };
                if !same_actions(specs, &other, &swap, &vars, n_vars, &motions) {
                    return Err(BuildError::Asymmetric(c));
                }
            }
        }
        Ok(())
    }

    pub(crate) fn expand(&mut self, key: &Key) -> Result<(), BuildError> {
        let id = self.keys[key];
        let specs = self.specs(key)?;
        if !self.sym.classes.is_empty() {
            self.verify(key, &specs)?;
        }
        for spec in specs {
            self.register(id, spec)?;
        }
        self.inspections(id, key);
        let give_up = self.graph.actions.len();
        self.graph.actions.push(Action::give_up(
            give_up,
            id,
            self.graph.failure,
            self.graph.failure_penalty,
        ));
        self.graph.states[id].actions.push(give_up);
        Ok(())
    }

    /// The inspections of state `id`: each inspecting observer on each part in the plan
    /// (present, not clamped) that has a condition of the kind it detects and that it
    /// watches. The reading says "detected" with p_tp when one of those conditions holds,
    /// p_fp otherwise; it takes its time and leaves the product as it is.
    fn inspections(&mut self, id: usize, key: &Key) {
        let observers: Vec<_> = self
            .system
            .observers
            .iter()
            .map(|r| &self.model.observers[r.index])
            .filter(|o| o.mode == ObserverMode::Inspection)
            .collect();
        for (k, o) in observers.into_iter().enumerate() {
            for i in 0..key.removed.len() {
                if key.removed[i] || !self.relevant[i] || self.fixed[i] {
                    continue;
                }
                let part = &self.model.parts[i];
                if !o.parts.iter().any(|s| s.matches(i, part)) {
                    continue;
                }
                let vars: Vec<usize> = (0..self.model.conditions.len())
                    .filter(|&v| {
                        let c = &self.model.conditions[v];
                        c.effect.kind() == o.detects && c.effect.part().index == i
                    })
                    .collect();
                if vars.is_empty() || vars.len() > 16 {
                    continue;
                }
                // Entry j of the table: bit b is vars[b]; "some condition holds" is j > 0.
                let some: String = (0..1usize << vars.len())
                    .map(|j| if j > 0 { '1' } else { '0' })
                    .collect();
                let none: String = some
                    .chars()
                    .map(|c| if c == '1' { '0' } else { '1' })
                    .collect();
                let case = |table: &str, p: f64| {
                    (p > 0.0).then(|| Case {
                        vars: vars.clone(),
                        table: table.into(),
                        p,
                    })
                };
                let reward = -o.time_s.unwrap_or(0.0);
                let outcome = |result, cases: Vec<Option<Case>>| Outcome {
                    result,
                    next: id,
                    reward,
                    cases: cases.into_iter().flatten().collect(),
                    relabel: Relabel::default(),
                };
                let aid = self.graph.actions.len();
                self.graph.actions.push(Action {
                    id: aid,
                    state: id,
                    kind: ActionKind::Inspect,
                    part: Some(i),
                    tool: Some(k),
                    time_s: o.time_s.unwrap_or(0.0),
                    motion: None,
                    // A report that cannot happen (a perfect observer's miss) is no outcome.
                    outcomes: [
                        outcome(
                            ActionResult::Detected,
                            vec![case(&some, o.p_tp), case(&none, o.p_fp)],
                        ),
                        outcome(
                            ActionResult::Clear,
                            vec![case(&some, 1.0 - o.p_tp), case(&none, 1.0 - o.p_fp)],
                        ),
                    ]
                    .into_iter()
                    .filter(|o| !o.cases.is_empty())
                    .collect(),
                });
                self.graph.states[id].actions.push(aid);
            }
        }
    }

    fn remove(
        &mut self,
        key: &Key,
        present: &[bool],
        i: usize,
        tool_index: usize,
    ) -> Result<Option<Spec>, BuildError> {
        let memo_key = (i, present.to_vec());
        let (free, pull) = match self.free_memo.get(&memo_key) {
            Some(f) => f.clone(),
            None => {
                let f = self.eol.free_table(i, present).map_err(|count| {
                    BuildError::TooManyVariables {
                        part: self.model.parts[i].name.clone(),
                        count,
                    }
                })?;
                let pull = if f.never() {
                    None
                } else {
                    self.eol.pull_direction(i, present, &f)
                };
                self.free_memo.insert(memo_key, (f.clone(), pull));
                (f, pull)
            }
        };
        let tool = &self.model.tools[tool_index];
        // A threaded part comes off only by unscrewing (a nut does not pull off its bolt).
        let threaded = self.eol.threaded_on(i);
        if threaded.is_some() && tool.motion != dsm_frontend::model::Motion::Unscrew {
            return Ok(None);
        }
        let missing = self.eol.missing_var(i);
        // preq with delta = 0: an action that can never change the state is left out.
        if (free.never() || tool.p_success == 0.0) && missing.is_none() {
            return Ok(None);
        }
        // No direction to pull along under any assignment: nothing to attempt.
        let Some(pull) = pull else {
            return Ok(None);
        };
        // A screw comes out along its own axis when that way is free: the motion the
        // screwdriver makes, and the same for every twin screw.
        let pull = self.clearance.direction(&self.eol, tool, i, present, pull);
        // Tool reach: an envelope that meets a part present leaves the action out.
        if !self
            .clearance
            .in_the_way(&self.eol, self.model, tool_index, i, pull, present)
            .is_empty()
        {
            return Ok(None);
        }
        let d = self.eol.analysis.directions.get(pull);
        let distance = tool.pull_distance_mm.unwrap_or(0.0);
        let time = match tool.time {
            ActionTime::Fixed { seconds } => seconds,
            ActionTime::FromSpeed { speed_mm_s } => distance / speed_mm_s,
            ActionTime::FromToolpath { feed_mm_s } => distance / feed_mm_s,
        };
        let change = self.change(key, tool_index);
        let place = self.system.t_place_s;
        // Cases over the free variables plus, last, i's own `missing` variable.
        let mut vars = free.vars.clone();
        if let Some(m) = missing {
            vars.push(m);
        }
        let width = free.vars.len();
        let table = |f: &dyn Fn(bool, bool) -> bool| -> String {
            let rows: Vec<bool> = (0..1usize << vars.len())
                .map(|k| {
                    let is_free = free.table[k & ((1 << width) - 1)];
                    let absent = missing.is_some() && k >> width & 1 == 1;
                    f(is_free, absent)
                })
                .collect();
            table_string(&rows)
        };
        let case = |t: String, p: f64| Case {
            vars: vars.clone(),
            table: t,
            p,
        };
        let movable = table(&|f, a| f && !a);
        let stuck = table(&|f, a| !f && !a);
        let mut removed = key.removed.clone();
        removed[i] = true;
        let moved_key = Key {
            removed: removed.clone(),
            destroyed: key.destroyed.clone(),
            tool: Some(tool_index),
        };
        let stay_key = Key {
            removed: key.removed.clone(),
            destroyed: key.destroyed.clone(),
            tool: Some(tool_index),
        };
        let mut outcomes = vec![];
        let p = tool.p_success;
        if movable.contains('1') && p > 0.0 {
            outcomes.push((
                ActionResult::Moved,
                Next::Key(moved_key.clone()),
                -(time + change + place),
                vec![case(movable.clone(), p)],
            ));
        }
        let mut fail = vec![];
        if movable.contains('1') && p < 1.0 {
            fail.push(case(movable, 1.0 - p));
        }
        if stuck.contains('1') {
            fail.push(case(stuck, 1.0));
        }
        if !fail.is_empty() {
            outcomes.push((
                ActionResult::NotMoved,
                Next::Key(stay_key),
                -(time + change),
                fail,
            ));
        }
        if missing.is_some() {
            let absent = table(&|_, a| a);
            // A missing target is lost: the goal cannot be reached any more.
            let next = if self.targets.contains(&i) {
                Next::Failure
            } else {
                Next::Key(moved_key)
            };
            outcomes.push((
                ActionResult::Absent,
                next,
                -(time + change),
                vec![case(absent, 1.0)],
            ));
        }
        Ok(Some(Spec {
            kind: ActionKind::Remove,
            part: i,
            tool: tool_index,
            time_s: time,
            motion: MotionParams {
                pull: round3(d),
                distance_mm: distance,
                approach: round3(-d),
            },
            outcomes,
        }))
    }

    /// Whether part `j` may be held in place now: blocked in the nominal model by the parts
    /// present, or a condition some scenario allows may change its relation to one of them.
    fn may_be_held(&self, j: usize, present: &[bool]) -> bool {
        !self.eol.nominally_free(j, present)
            || (0..present.len()).any(|k| k != j && present[k] && self.eol.may_change(j, k))
    }

    /// Whether part `i` surely comes out whole now: free in the nominal model, no condition
    /// can hold it against the parts present, and a non-destructive tool of the system
    /// takes it. Cutting such a part frees nothing that taking it out would not.
    fn surely_whole(&self, i: usize, held: &[bool]) -> bool {
        let part = &self.model.parts[i];
        !held[i]
            && self.system.tools.iter().any(|t| {
                let tool = &self.model.tools[t.index];
                !tool.motion.is_destructive() && tool.separates_part(i, part)
            })
    }

    /// Whether part `k` is a target or a `keep` part: never cut.
    fn protected(&self, k: usize) -> bool {
        let product = self.model.product.as_ref();
        product.is_some_and(|p| p.targets.iter().chain(&p.keep).any(|r| r.index == k))
    }

    /// Whether part `k` may be cut out of the way: in the plan, not clamped, not a target
    /// or `keep` part, and taken by a cutting tool of the system.
    fn cuttable(&self, k: usize) -> bool {
        self.relevant[k]
            && !self.fixed[k]
            && !self.protected(k)
            && self.system.tools.iter().any(|t| {
                let tool = &self.model.tools[t.index];
                tool.motion.is_destructive() && tool.separates_part(k, &self.model.parts[k])
            })
    }

    /// The targets a cut of `i` may free under some assignment of the conditions that a
    /// scenario allows, when `i` may not come out whole: a target that may be held now and
    /// has a way out that cuts can clear - a direction in which only parts that may be cut
    /// block it - that `i` is in the way of (or may be, under a condition; a nut is in its
    /// bolt's way in every direction). Wider than what the cut frees at once in the nominal model: a glued
    /// target comes free only when the tape under it is cut, and two covers over a core
    /// whose screws may all be stuck need both cuts, neither of which frees the core alone
    /// (issue "modelling, round two", conditional destructive actions). Only targets count:
    /// a part that need not leave needs no way cleared, and one that may be cut is its own
    /// way; a part that must leave whole to let a target out (a `keep` part in the way) is
    /// not yet followed.
    fn may_free(&self, i: usize, present: &[bool], held: &[bool]) -> Vec<usize> {
        if self.surely_whole(i, held) {
            return vec![];
        }
        let a = self.eol.analysis;
        let n = present.len();
        (0..n)
            .filter(|&j| j != i && present[j] && held[j] && self.targets.contains(&j))
            .filter(|&j| {
                let mut way = Bits::new(a.directions.len(), true);
                for k in (0..n).filter(|&k| k != j && present[k] && !self.cuttable[k]) {
                    way.and(a.pair(j, k));
                }
                if self.eol.may_change(j, i) || self.eol.threaded_on(i) == Some(j) {
                    way.any()
                } else {
                    way.any_outside(a.pair(j, i))
                }
            })
            .collect()
    }

    fn destroy(
        &mut self,
        key: &Key,
        present: &[bool],
        held: &[bool],
        i: usize,
        tool_index: usize,
    ) -> Option<Spec> {
        if self.protected(i) {
            return None;
        }
        let a = self.eol.analysis;
        // Cutting a part out is worth considering only when it frees a part that is stuck
        // in place now (nominally), or may free one under some assignment of the
        // conditions: otherwise removing it whole is at least as good.
        let mut without = present.to_vec();
        without[i] = false;
        // Only parts the plan may take count: freeing a clamped part or one outside the
        // plan gains nothing.
        let mut freed: Vec<usize> = (0..present.len())
            .filter(|&j| j != i && present[j] && self.relevant[j] && !self.fixed[j])
            .filter(|&j| {
                !self.eol.nominally_free(j, present) && self.eol.nominally_free(j, &without)
            })
            .collect();
        if freed.is_empty() {
            freed = self.may_free(i, present, held);
        }
        if freed.is_empty() {
            return None;
        }
        // The mill must reach the part: along some axis, only parts touching it are in the way.
        // Of those, along the part's own axis first (a lid is faced from above or below: the
        // same whichever twin screws remain), then a principal axis, then the fewest parts
        // in the way (milling through them too).
        let contacts = &a.contacts;
        let touching = |j: usize| contacts.contains(&(i.min(j), i.max(j)));
        let approach = self
            .approaches(i)
            .iter()
            .filter_map(|g| {
                let mut count = 0;
                for &j in g.blockers.iter().filter(|&&j| present[j]) {
                    if !touching(j) {
                        return None;
                    }
                    count += 1;
                }
                Some((g.best.0, g.best.1, count, g.best.2))
            })
            .min()
            .map(|(_, _, _, k)| k);
        let k = approach?;
        let tool = &self.model.tools[tool_index];
        let d = a.directions.get(k);
        let time = match tool.time {
            ActionTime::Fixed { seconds } => seconds,
            ActionTime::FromToolpath { feed_mm_s }
            | ActionTime::FromSpeed {
                speed_mm_s: feed_mm_s,
            } => {
                // The paper (Sec. VII, after Hansjosten et al.): the part to recover is
                // projected onto the obstructing geometry. A cut that frees a target
                // follows the targets; otherwise the parts it frees.
                let targets: Vec<usize> = freed
                    .iter()
                    .copied()
                    .filter(|j| self.targets.contains(j))
                    .collect();
                let cut = if targets.is_empty() { &freed } else { &targets };
                let path = toolpath(self.solids, i, cut, &d);
                path.passes(tool.depth_mm) * path.length_mm / feed_mm_s
            }
        };
        let mut removed = key.removed.clone();
        removed[i] = true;
        let mut destroyed = key.destroyed.clone();
        destroyed[i] = true;
        let next = Next::Key(Key {
            removed,
            destroyed,
            tool: Some(tool_index),
        });
        let reward = -(time
            + self.change(key, tool_index)
            + self.system.t_place_s
            + self.model.parts[i].value_s);
        Some(Spec {
            kind: ActionKind::Destroy,
            part: i,
            tool: tool_index,
            time_s: time,
            motion: MotionParams {
                pull: round3(d),
                distance_mm: 0.0,
                approach: round3(-d),
            },
            outcomes: vec![(
                ActionResult::Destroyed,
                next,
                reward,
                vec![Case {
                    vars: vec![],
                    table: "1".into(),
                    p: 1.0,
                }],
            )],
        })
    }
}

/// The parts of `outside` that block `j` along the free direction (with `present`) the
/// fewest of them block; `None` when no free direction is blocked by any of them.
fn fewest_blockers(
    a: &Analysis,
    j: usize,
    present: &[bool],
    outside: &[usize],
) -> Option<Vec<usize>> {
    a.removable(j, present)
        .ones()
        .map(|d| {
            let blockers: Vec<usize> = outside
                .iter()
                .copied()
                .filter(|&k| !a.pair(j, k).get(d))
                .collect();
            (blockers.len(), a.directions.origins[d] as u8, d, blockers)
        })
        .filter(|b| b.0 > 0)
        .min()
        .map(|b| b.3)
}

fn round3(v: V3) -> [f64; 3] {
    [v.x, v.y, v.z].map(|c| {
        let r = (c * 1e6).round() / 1e6;
        if r == 0.0 { 0.0 } else { r }
    })
}

/// One pass of a milling toolpath and the depth it must go down.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Toolpath {
    /// The outline of the cut: the milled part's section where it holds what the cut frees.
    pub length_mm: f64,
    /// The milled part's thickness along the approach.
    pub thickness_mm: f64,
}

impl Toolpath {
    /// Passes of at most `depth` each through the thickness; one without a depth.
    pub fn passes(&self, depth: Option<f64>) -> f64 {
        match depth {
            Some(d) if d > 0.0 && self.thickness_mm > 0.0 => {
                (self.thickness_mm / d - 1e-9).ceil().max(1.0)
            }
            _ => 1.0,
        }
    }
}

/// The milling toolpath for cutting part `milled` out along approach `d` to free `cut`
/// (docs/model.md): both are projected onto the plane across `d`, and the path follows the
/// outline of the milled part's projection clipped to that of the freed parts (convex hulls):
/// where the milled part holds them. A screw milled to free a lid costs the screw's own
/// outline; a lid milled to free a rotor, the rotor's. When the two do not overlap (a part
/// holding another from the side), the milled part's whole outline. The depth is the milled
/// part's extent along `d`.
pub fn toolpath(solids: &[Solid], milled: usize, cut: &[usize], d: &V3) -> Toolpath {
    let u = d
        .cross(&if d.x.abs() < 0.9 { V3::x() } else { V3::y() })
        .normalize();
    let w = d.cross(&u);
    let project = |parts: &[usize]| -> Vec<(f64, f64)> {
        parts
            .iter()
            .flat_map(|&j| {
                solids[j]
                    .mesh
                    .vertices
                    .iter()
                    .map(|p| (p.dot(&u), p.dot(&w)))
            })
            .collect()
    };
    let own = hull(project(&[milled]));
    let freed = hull(project(cut));
    let section = clip(&own, &freed);
    let outline = if area(&section) > 1e-9 { section } else { own };
    let along: Vec<f64> = solids[milled]
        .mesh
        .vertices
        .iter()
        .map(|p| p.dot(d))
        .collect();
    let thickness = along.iter().copied().fold(f64::NEG_INFINITY, f64::max)
        - along.iter().copied().fold(f64::INFINITY, f64::min);
    Toolpath {
        length_mm: perimeter(&outline),
        thickness_mm: if thickness.is_finite() {
            thickness
        } else {
            0.0
        },
    }
}

/// The intersection of two convex polygons (counter-clockwise), by clipping `subject`
/// against every edge of `clip` (Sutherland-Hodgman).
fn clip(subject: &[(f64, f64)], clipper: &[(f64, f64)]) -> Vec<(f64, f64)> {
    if clipper.len() < 3 {
        return vec![];
    }
    let side = |a: (f64, f64), b: (f64, f64), p: (f64, f64)| {
        (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0)
    };
    let mut out = subject.to_vec();
    for k in 0..clipper.len() {
        let (a, b) = (clipper[k], clipper[(k + 1) % clipper.len()]);
        let input = std::mem::take(&mut out);
        for m in 0..input.len() {
            let (p, q) = (input[m], input[(m + 1) % input.len()]);
            let (sp, sq) = (side(a, b, p), side(a, b, q));
            if sp >= 0.0 {
                out.push(p);
            }
            if (sp >= 0.0) != (sq >= 0.0) {
                let t = sp / (sp - sq);
                out.push((p.0 + t * (q.0 - p.0), p.1 + t * (q.1 - p.1)));
            }
        }
        if out.is_empty() {
            break;
        }
    }
    out
}

/// The area of a simple polygon (shoelace), unsigned.
fn area(poly: &[(f64, f64)]) -> f64 {
    (0..poly.len())
        .map(|k| {
            let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
            a.0 * b.1 - b.0 * a.1
        })
        .sum::<f64>()
        .abs()
        / 2.0
}

fn perimeter(poly: &[(f64, f64)]) -> f64 {
    if poly.len() < 2 {
        return 0.0;
    }
    (0..poly.len())
        .map(|k| {
            let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
            ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::{Toolpath, area, clip, hull, perimeter};

    #[test]
    fn a_square_clipped_by_a_smaller_one_inside_is_the_smaller_one() {
        let big = hull(vec![(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]);
        let small = hull(vec![(2.0, 2.0), (4.0, 2.0), (4.0, 4.0), (2.0, 4.0)]);
        assert!((perimeter(&clip(&big, &small)) - 8.0).abs() < 1e-9);
        assert!((perimeter(&clip(&small, &big)) - 8.0).abs() < 1e-9);
        // Half overlapping: a 5 x 10 rectangle.
        let right = hull(vec![(5.0, 0.0), (15.0, 0.0), (15.0, 10.0), (5.0, 10.0)]);
        let half = clip(&big, &right);
        assert!((area(&half) - 50.0).abs() < 1e-9 && (perimeter(&half) - 30.0).abs() < 1e-9);
        // Apart: nothing.
        let far = hull(vec![(20.0, 0.0), (30.0, 0.0), (30.0, 10.0)]);
        assert!(area(&clip(&big, &far)) < 1e-12);
    }

    #[test]
    fn passes_round_up_the_thickness_over_the_depth() {
        let t = Toolpath {
            length_mm: 10.0,
            thickness_mm: 14.0,
        };
        assert_eq!(t.passes(None), 1.0);
        assert_eq!(t.passes(Some(5.0)), 3.0);
        assert_eq!(t.passes(Some(7.0)), 2.0);
        assert_eq!(t.passes(Some(20.0)), 1.0);
    }

    fn hull_perimeter(p: Vec<(f64, f64)>) -> f64 {
        perimeter(&hull(p))
    }

    #[test]
    fn hull_perimeter_of_a_square_with_inner_points() {
        let pts = vec![
            (0.0, 0.0),
            (2.0, 0.0),
            (2.0, 2.0),
            (0.0, 2.0),
            (1.0, 1.0),
            (0.5, 1.5),
        ];
        assert!((hull_perimeter(pts) - 8.0).abs() < 1e-12);
    }
}
