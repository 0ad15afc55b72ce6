//! Building the graph: every state reachable from the intact product, breadth first, with
//! its actions, outcomes, rewards and motion parameters (docs/model.md).

use super::eol::{Eol, MAX_VARS_PER_PART};
use crate::geometry::mesh::V3;
use crate::geometry::psi::{Analysis, Solid};
use crate::model::{ActionTime, Model, ObserverMode, System};
use dsm_runtime::graph::*;
use std::collections::{BTreeMap, VecDeque};

#[derive(Clone, Copy, Debug)]
pub struct GraphOptions {
    /// States beyond this are an error, not an out-of-memory.
    pub max_states: usize,
    /// The reward of giving up; `None`: minus the targets' total value.
    pub failure_penalty: Option<f64>,
}

impl Default for GraphOptions {
    fn default() -> Self {
        GraphOptions {
            max_states: 200_000,
            failure_penalty: None,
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
        }
    }
}

/// A node before numbering: removed parts, destroyed parts, tool.
#[derive(Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Key {
    removed: Vec<bool>,
    destroyed: Vec<bool>,
    tool: Option<usize>,
}

struct Builder<'a> {
    model: &'a Model,
    system: &'a System,
    eol: Eol<'a>,
    solids: &'a [Solid],
    opts: GraphOptions,
    keys: BTreeMap<Key, usize>,
    queue: VecDeque<Key>,
    states: Vec<State>,
    actions: Vec<Action>,
    goal: usize,
    failure: usize,
    targets: Vec<usize>,
    /// Freedom tables by (part, parts present): states differing only in the tool share them.
    free_memo: BTreeMap<(usize, Vec<bool>), (super::eol::FreeTable, Option<usize>)>,
}

pub fn build(
    model: &Model,
    system: &System,
    analysis: &Analysis,
    solids: &[Solid],
    opts: GraphOptions,
) -> Result<Graph, BuildError> {
    let product = model.product.as_ref();
    let targets: Vec<usize> = product
        .map(|p| p.targets.iter().map(|t| t.index).collect())
        .unwrap_or_default();
    let keep: Vec<usize> = product
        .map(|p| p.keep.iter().map(|t| t.index).collect())
        .unwrap_or_default();
    let n = model.parts.len();
    let terminal = |id: usize, t: Terminal| State {
        id,
        removed: vec![],
        destroyed: vec![],
        tool: None,
        terminal: Some(t),
        actions: vec![],
    };
    let mut b = Builder {
        model,
        system,
        eol: Eol::new(model, analysis),
        solids,
        opts,
        keys: BTreeMap::new(),
        queue: VecDeque::new(),
        states: vec![terminal(0, Terminal::Goal), terminal(1, Terminal::Failure)],
        actions: vec![],
        goal: 0,
        failure: 1,
        targets: targets.clone(),
        free_memo: BTreeMap::new(),
    };
    let start = b.state(Key {
        removed: vec![false; n],
        destroyed: vec![false; n],
        tool: None,
    })?;
    while let Some(key) = b.queue.pop_front() {
        b.expand(&key)?;
    }
    let failure_penalty = opts
        .failure_penalty
        .unwrap_or_else(|| targets.iter().map(|&t| model.parts[t].value_s).sum());
    let mut graph = Graph {
        format: FORMAT.into(),
        version: VERSION,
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
                    crate::model::Effect::Stuck { with, .. }
                    | crate::model::Effect::Loosened { with, .. }
                    | crate::model::Effect::Deformed { with, .. }
                    | crate::model::Effect::Damaged { with, .. } => with.as_ref().map(|w| w.index),
                    crate::model::Effect::Missing { .. } => None,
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
        start,
        goal: b.goal,
        failure: b.failure,
        states: b.states,
        actions: b.actions,
    };
    // Giving up costs the targets' value.
    for a in graph
        .actions
        .iter_mut()
        .filter(|a| a.kind == ActionKind::GiveUp)
    {
        a.outcomes[0].reward = -failure_penalty;
    }
    Ok(graph)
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

impl Builder<'_> {
    /// The id of a state, creating and queueing it when new.
    fn state(&mut self, key: Key) -> Result<usize, BuildError> {
        if self
            .targets
            .iter()
            .all(|&t| key.removed[t] && !key.destroyed[t])
            && !self.targets.is_empty()
        {
            return Ok(self.goal);
        }
        if let Some(&id) = self.keys.get(&key) {
            return Ok(id);
        }
        let id = self.states.len();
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
        self.states.push(State {
            id,
            removed: ones(&key.removed),
            destroyed: ones(&key.destroyed),
            tool: key.tool,
            terminal: None,
            actions: vec![],
        });
        self.keys.insert(key.clone(), id);
        self.queue.push_back(key);
        Ok(id)
    }

    fn change(&self, key: &Key, tool: usize) -> f64 {
        if key.tool == Some(tool) {
            0.0
        } else {
            self.system.t_change_s
        }
    }

    fn expand(&mut self, key: &Key) -> Result<(), BuildError> {
        let id = self.keys[key];
        let present: Vec<bool> = key.removed.iter().map(|r| !r).collect();
        let n = present.len();
        for i in (0..n).filter(|&i| present[i]) {
            for t in self.system.tools.clone() {
                let tool = &self.model.tools[t.index];
                if !tool.separates_part(i, &self.model.parts[i]) {
                    continue;
                }
                if tool.motion.is_destructive() {
                    self.destroy(id, key, &present, i, t.index)?;
                } else {
                    self.remove(id, key, &present, i, t.index)?;
                }
            }
        }
        let give_up = self.actions.len();
        self.actions.push(Action {
            id: give_up,
            state: id,
            kind: ActionKind::GiveUp,
            part: None,
            tool: None,
            time_s: 0.0,
            motion: None,
            outcomes: vec![Outcome {
                result: ActionResult::GaveUp,
                next: self.failure,
                reward: 0.0,
                cases: vec![Case {
                    vars: vec![],
                    table: "1".into(),
                    p: 1.0,
                }],
            }],
        });
        self.states[id].actions.push(give_up);
        Ok(())
    }

    fn remove(
        &mut self,
        id: usize,
        key: &Key,
        present: &[bool],
        i: usize,
        tool_index: usize,
    ) -> Result<(), BuildError> {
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
        let missing = self.eol.missing_var(i);
        // preq with delta = 0: an action that can never change the state is left out.
        if (free.never() || tool.p_success == 0.0) && missing.is_none() {
            return Ok(());
        }
        // No direction to pull along under any assignment: nothing to attempt.
        let Some(pull) = pull else {
            return Ok(());
        };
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
            outcomes.push(Outcome {
                result: ActionResult::Moved,
                next: self.state(moved_key.clone())?,
                reward: -(time + change + place),
                cases: vec![case(movable.clone(), p)],
            });
        }
        let mut fail = vec![];
        if movable.contains('1') && p < 1.0 {
            fail.push(case(movable, 1.0 - p));
        }
        if stuck.contains('1') {
            fail.push(case(stuck, 1.0));
        }
        if !fail.is_empty() {
            outcomes.push(Outcome {
                result: ActionResult::NotMoved,
                next: self.state(stay_key)?,
                reward: -(time + change),
                cases: fail,
            });
        }
        if missing.is_some() {
            let absent = table(&|_, a| a);
            // A missing target is lost: the goal cannot be reached any more.
            let next = if self.targets.contains(&i) {
                self.failure
            } else {
                self.state(moved_key)?
            };
            outcomes.push(Outcome {
                result: ActionResult::Absent,
                next,
                reward: -(time + change),
                cases: vec![case(absent, 1.0)],
            });
        }
        let aid = self.actions.len();
        self.actions.push(Action {
            id: aid,
            state: id,
            kind: ActionKind::Remove,
            part: Some(i),
            tool: Some(tool_index),
            time_s: time,
            motion: Some(MotionParams {
                pull: round3(d),
                distance_mm: distance,
                approach: round3(-d),
            }),
            outcomes,
        });
        self.states[id].actions.push(aid);
        Ok(())
    }

    fn destroy(
        &mut self,
        id: usize,
        key: &Key,
        present: &[bool],
        i: usize,
        tool_index: usize,
    ) -> Result<(), BuildError> {
        let product = self.model.product.as_ref();
        let protected =
            product.is_some_and(|p| p.targets.iter().chain(&p.keep).any(|r| r.index == i));
        if protected {
            return Ok(());
        }
        let a = self.eol.analysis;
        // Cutting a part out is worth considering only when it frees a part that is stuck
        // in place now (nominally): otherwise removing it whole is at least as good.
        let mut without = present.to_vec();
        without[i] = false;
        let freed: Vec<usize> = (0..present.len())
            .filter(|&j| j != i && present[j])
            .filter(|&j| !a.removable(j, present).any() && a.removable(j, &without).any())
            .collect();
        if freed.is_empty() {
            return Ok(());
        }
        // The mill must reach the part: along some axis, only parts touching it are in the way.
        let touching = |j: usize| a.contacts.contains(&(i.min(j), i.max(j)));
        // Of those axes, the one with the fewest parts in the way (milling through them too).
        let approach = (0..a.directions.len())
            .filter_map(|k| {
                let blockers: Vec<usize> = a
                    .blockers(i, k)
                    .into_iter()
                    .filter(|&j| present[j])
                    .collect();
                blockers
                    .iter()
                    .all(|&j| touching(j))
                    .then_some((blockers.len(), k))
            })
            .min()
            .map(|(_, k)| k);
        let Some(k) = approach else {
            return Ok(());
        };
        let tool = &self.model.tools[tool_index];
        let d = a.directions.get(k);
        let time = match tool.time {
            ActionTime::Fixed { seconds } => seconds,
            ActionTime::FromToolpath { feed_mm_s }
            | ActionTime::FromSpeed {
                speed_mm_s: feed_mm_s,
            } => toolpath_mm(self.solids, &freed, &d) / feed_mm_s,
        };
        let mut removed = key.removed.clone();
        removed[i] = true;
        let mut destroyed = key.destroyed.clone();
        destroyed[i] = true;
        let next = self.state(Key {
            removed,
            destroyed,
            tool: Some(tool_index),
        })?;
        let reward = -(time
            + self.change(key, tool_index)
            + self.system.t_place_s
            + self.model.parts[i].value_s);
        let aid = self.actions.len();
        self.actions.push(Action {
            id: aid,
            state: id,
            kind: ActionKind::Destroy,
            part: Some(i),
            tool: Some(tool_index),
            time_s: time,
            motion: Some(MotionParams {
                pull: round3(d),
                distance_mm: 0.0,
                approach: round3(-d),
            }),
            outcomes: vec![Outcome {
                result: ActionResult::Destroyed,
                next,
                reward,
                cases: vec![Case {
                    vars: vec![],
                    table: "1".into(),
                    p: 1.0,
                }],
            }],
        });
        self.states[id].actions.push(aid);
        Ok(())
    }
}

fn round3(v: V3) -> [f64; 3] {
    [v.x, v.y, v.z].map(|c| {
        let r = (c * 1e6).round() / 1e6;
        if r == 0.0 { 0.0 } else { r }
    })
}

/// The milling toolpath: the outline of what the cut must free (the parts that cannot leave
/// now but can once `i` is gone), projected along the approach `d` onto the milled part:
/// the perimeter of the projection's convex hull.
fn toolpath_mm(solids: &[Solid], freed: &[usize], d: &V3) -> f64 {
    let parts = freed;
    let u = d
        .cross(&if d.x.abs() < 0.9 { V3::x() } else { V3::y() })
        .normalize();
    let w = d.cross(&u);
    let points: Vec<(f64, f64)> = parts
        .iter()
        .flat_map(|&j| {
            solids[j]
                .mesh
                .vertices
                .iter()
                .map(|p| (p.dot(&u), p.dot(&w)))
        })
        .collect();
    hull_perimeter(points)
}

/// Perimeter of the convex hull of 2-D points (Andrew's monotone chain).
fn hull_perimeter(mut p: Vec<(f64, f64)>) -> f64 {
    p.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    p.dedup();
    if p.len() < 2 {
        return 0.0;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = vec![];
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    (0..hull.len())
        .map(|k| {
            let (a, b) = (hull[k], hull[(k + 1) % hull.len()]);
            ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::hull_perimeter;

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
