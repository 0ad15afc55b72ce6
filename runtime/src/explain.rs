//! Why a plan is what it is, from the compiled graph alone: per target the cheapest
//! nominal way to it (parts, tools, directions, seconds) and which parts must be gone
//! before which; and, for a solved policy, why it takes each decision that matters (the
//! first, and the first after every uncertain outcome) over the best alternative, in the
//! reward's own terms (seconds of work, value destroyed, targets lost).
//!
//! Alternatives are compared by their optimal worth: the action, then the best policy
//! from wherever it leads. That needs values at beliefs the policy itself never visits,
//! so this module keeps its own memoised recursion over (state, knowledge, priors) - the
//! exact planner's recursion, without its symmetry reduction, but keeping every action's
//! worth rather than only the best one. It applies where the exact planner does:
//! outcomes and observations decided by the hidden state.

use crate::model::graph::{ActionKind, ActionResult, Graph, Outcome, Terminal};
use crate::model::key::ActionKey;
use crate::model::knowledge::{Knowledge, permute_priors};
use crate::model::observation::Observation;
use crate::model::space::Cheapest;
use crate::policy::{PolicyFile, Progress};
use crate::solve::{SolveError, outcome_time, reading_branches};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet, BinaryHeap};

/// The decisions reported at most: the first ones in the policy's order (depth first,
/// likelier outcomes first); the count of the others is reported.
pub const MAX_DECISIONS: usize = 64;

/// One step of a plan, as the cell does it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Step {
    pub action: String,
    pub part: Option<String>,
    pub tool: Option<String>,
    /// `+z`, or the unit vector when the direction is not an axis.
    pub direction: Option<String>,
    /// The action's own time, s.
    pub time_s: f64,
    /// What the step costs with tool change and placing (and, for a cut, the value
    /// destroyed), s.
    pub cost_s: f64,
}

/// A target and how it can be had.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TargetPlan {
    pub part: String,
    pub value_s: f64,
    /// Whether any state of the graph removes the target intact.
    pub reachable: bool,
    /// Whether the cheapest way needs some EOL condition to hold (none does nominally).
    pub needs_condition: bool,
    /// The cheapest sequence of steps that removes the target, nominally (no EOL
    /// condition holding) where it can; empty when unreachable.
    pub steps: Vec<Step>,
    /// The cheapest sequence's total, s.
    pub cost_s: f64,
    /// For each part of the sequence that must wait: the parts that must be gone first
    /// (directly: a part that waits for another waiting part names only that one).
    pub waits_for: Vec<(String, Vec<String>)>,
    /// The hidden conditions on the parts of the sequence, with their priors.
    pub risks: Vec<(String, f64)>,
}

/// What an action is worth at a belief, when the best policy follows it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Worth {
    /// Expected cost: seconds of work plus value destroyed plus value given up.
    pub cost_s: f64,
    pub time_s: f64,
    pub destroyed_s: f64,
    /// Expected value of targets lost (giving up, a target found missing).
    pub lost_s: f64,
    pub success: f64,
}

impl Worth {
    fn add(&mut self, p: f64, step: &Worth, next: &Worth) {
        self.cost_s += p * (step.cost_s + next.cost_s);
        self.time_s += p * (step.time_s + next.time_s);
        self.destroyed_s += p * (step.destroyed_s + next.destroyed_s);
        self.lost_s += p * (step.lost_s + next.lost_s);
        self.success += p * next.success;
    }

    const GOAL: Worth = Worth {
        cost_s: 0.0,
        time_s: 0.0,
        destroyed_s: 0.0,
        lost_s: 0.0,
        success: 1.0,
    };
}

/// An action at a decision, with its worth and how its outcomes fall there.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Choice {
    pub action: String,
    pub worth: Worth,
    /// (result, probability) of each outcome possible at this belief.
    pub outcomes: Vec<(String, f64)>,
}

/// A decision of the policy and why.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Why {
    /// The start readings of this branch (`camera: screw1_missing`), if any.
    pub readings: Vec<String>,
    /// The steps (action and result) that led here from the start.
    pub after: Vec<String>,
    /// The probability of getting here.
    pub probability: f64,
    /// The parts gone by now.
    pub removed: Vec<String>,
    /// What the conditions still possible are believed to be: (condition, probability).
    pub belief: Vec<(String, f64)>,
    pub chosen: Choice,
    /// The best other action, by optimal worth; `None` when there is no other.
    pub alternative: Option<Choice>,
    /// Whether the chosen action is optimal here (a non-exact policy may not be).
    pub optimal: bool,
}

/// The explanation of a policy's decisions.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Decisions {
    pub planner: String,
    pub scenario: Option<String>,
    pub decisions: Vec<Why>,
    /// Decisions past [`MAX_DECISIONS`], not listed.
    pub more: usize,
}

/// Why decisions could not be explained.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum ExplainError {
    #[error(
        "alternatives are compared exactly, which needs outcomes and observations that the hidden state decides (this graph leaves some to chance)"
    )]
    NotDeterministic,
    #[error("{0}")]
    Solve(#[from] SolveError),
}

/// `+z` for an axis, else the vector to 3 decimals.
pub fn direction_name(d: [f64; 3]) -> String {
    let axes = ["x", "y", "z"];
    for (i, axis) in axes.iter().enumerate() {
        let others_zero = (0..3).all(|j| j == i || d[j].abs() < 1e-3);
        if others_zero && (d[i].abs() - 1.0).abs() < 1e-3 {
            return format!("{}{axis}", if d[i] > 0.0 { '+' } else { '-' });
        }
    }
    format!("[{:.3}, {:.3}, {:.3}]", d[0], d[1], d[2])
}

fn step_of(g: &Graph, ai: usize, cost_s: f64) -> Step {
    let a = &g.actions[ai];
    Step {
        action: g.action_label(a),
        part: a.part.map(|p| g.parts[p].name.clone()),
        tool: a.tool.map(|_| ActionKey::of(a).tool_name(g).to_string()),
        direction: a
            .motion
            .as_ref()
            .filter(|_| a.kind == ActionKind::Remove)
            .map(|m| direction_name(m.pull)),
        time_s: a.time_s,
        cost_s,
    }
}

/// Whether an outcome takes the target out intact.
fn frees(g: &Graph, ai: usize, o: &Outcome, target: usize) -> bool {
    let a = &g.actions[ai];
    a.kind == ActionKind::Remove && a.part == Some(target) && o.result == ActionResult::Moved
}

/// The cheapest sequence of actions that removes `target` intact (Dijkstra on time plus
/// value destroyed). With `nominal`, outcomes as no condition holding decides them;
/// without, any outcome that can happen at all.
fn cheapest(g: &Graph, target: usize, nominal: bool) -> Option<(f64, Vec<(usize, f64)>)> {
    let h = vec![false; g.hidden.len()];
    let possible = |o: &Outcome| {
        if nominal {
            o.probability(&h) > 0.0
        } else {
            o.cases.iter().any(|c| c.p > 0.0 && c.table.contains('1'))
        }
    };
    let mut dist: BTreeMap<usize, f64> = BTreeMap::new();
    // How each state was reached: (previous state, action, step cost).
    let mut via: BTreeMap<usize, (usize, usize, f64)> = BTreeMap::new();
    let mut heap = BinaryHeap::new();
    dist.insert(g.start, 0.0);
    heap.push(Cheapest(0.0, g.start));
    let mut best: Option<(f64, usize, usize, f64)> = None;
    while let Some(Cheapest(d, s)) = heap.pop() {
        if dist.get(&s).is_some_and(|&x| d > x) || best.is_some_and(|b| d >= b.0) {
            continue;
        }
        for &ai in &g.states[s].actions {
            for o in g.actions[ai].outcomes.iter().filter(|o| possible(o)) {
                let nd = d - o.reward;
                if frees(g, ai, o, target) {
                    if best.is_none_or(|b| nd < b.0 - 1e-12) {
                        best = Some((nd, s, ai, -o.reward));
                    }
                    continue;
                }
                if o.next == s || g.states[o.next].terminal.is_some() {
                    continue;
                }
                if dist.get(&o.next).is_none_or(|&x| nd < x - 1e-12) {
                    dist.insert(o.next, nd);
                    via.insert(o.next, (s, ai, -o.reward));
                    heap.push(Cheapest(nd, o.next));
                }
            }
        }
    }
    let (total, mut s, last, last_cost) = best?;
    let mut path = vec![(last, last_cost)];
    while let Some(&(prev, ai, c)) = via.get(&s) {
        path.push((ai, c));
        s = prev;
    }
    path.reverse();
    Some((total, path))
}

/// The parts that must be gone before the action `key` (a part, a tool, remove or cut)
/// exists: removed in every state that offers it. Empty when no state offers it.
fn prerequisites(g: &Graph, key: ActionKey) -> Vec<usize> {
    let mut need: Option<BTreeSet<usize>> = None;
    for a in g.actions.iter().filter(|a| ActionKey::of(a) == key) {
        let removed: BTreeSet<usize> = g.states[a.state].removed.iter().copied().collect();
        need = Some(match need {
            None => removed,
            Some(n) => n.intersection(&removed).copied().collect(),
        });
    }
    need.unwrap_or_default().into_iter().collect()
}

/// Whether some state of the graph removes `part` intact (every state of a graph is
/// reachable from the start).
pub fn reachable(g: &Graph, part: usize) -> bool {
    g.actions.iter().any(|a| {
        a.outcomes
            .iter()
            .any(|o| frees(g, a.id, o, part) && o.cases.iter().any(|c| c.p > 0.0))
    })
}

/// Per target: whether it can be had, the cheapest way, what waits for what, and the
/// conditions on the way with their `priors` (a scenario's; those at 0 left out).
pub fn targets(g: &Graph, priors: &[f64]) -> Vec<TargetPlan> {
    (0..g.parts.len())
        .filter(|&t| g.parts[t].target)
        .map(|t| target_plan(g, t, priors))
        .collect()
}

fn target_plan(g: &Graph, t: usize, priors: &[f64]) -> TargetPlan {
    let name = |p: usize| g.parts[p].name.clone();
    let found = cheapest(g, t, true)
        .map(|x| (false, x))
        .or_else(|| cheapest(g, t, false).map(|x| (true, x)));
    let mut plan = TargetPlan {
        part: name(t),
        value_s: g.parts[t].value_s,
        reachable: found.is_some(),
        needs_condition: false,
        steps: vec![],
        cost_s: 0.0,
        waits_for: vec![],
        risks: vec![],
    };
    let Some((needs_condition, (cost, path))) = found else {
        return plan;
    };
    plan.needs_condition = needs_condition;
    plan.cost_s = cost;
    plan.steps = path.iter().map(|&(ai, c)| step_of(g, ai, c)).collect();
    let keys: Vec<ActionKey> = path
        .iter()
        .map(|&(ai, _)| ActionKey::of(&g.actions[ai]))
        .collect();
    let parts: Vec<usize> = keys.iter().filter_map(|k| k.part).collect();
    let pre: Vec<Vec<usize>> = keys.iter().map(|&k| prerequisites(g, k)).collect();
    for (i, k) in keys.iter().enumerate() {
        let Some(p) = k.part else { continue };
        // Direct prerequisites only: drop those that a step of the way, itself waiting
        // for them, already names.
        let all = &pre[i];
        let direct: Vec<String> = all
            .iter()
            .copied()
            .filter(|&q| {
                !keys.iter().zip(&pre).any(|(r, rq)| {
                    r.part.is_some_and(|rp| rp != q && all.contains(&rp)) && rq.contains(&q)
                })
            })
            .map(name)
            .collect();
        if !direct.is_empty() {
            plan.waits_for.push((name(p), direct));
        }
    }
    plan.risks = g
        .hidden
        .iter()
        .enumerate()
        .filter(|(_, h)| parts.contains(&h.part))
        .map(|(v, h)| (h.name.clone(), priors.get(v).copied().unwrap_or(h.prior)))
        // A condition the scenario rules out (prior 0) is nothing on the way.
        .filter(|(_, p)| *p > 0.0)
        .collect();
    plan
}

/// Whether the exact recursion applies: ideal feedback and outcomes certain given the
/// hidden state.
fn deterministic(g: &Graph) -> bool {
    g.observers.feedback.as_ref().is_some_and(|f| f.is_ideal())
        && g.actions
            .iter()
            .flat_map(|a| a.outcomes.iter().flat_map(|o| &o.cases))
            .all(|c| c.p == 0.0 || c.p == 1.0)
}

type Belief = (usize, Knowledge, Vec<u64>);

/// Optimal worth at beliefs, memoised: the exact planner's recursion, every action kept.
struct Values<'g> {
    g: &'g Graph,
    n: usize,
    memo: BTreeMap<Belief, Worth>,
    open: BTreeSet<Belief>,
}

fn key(s: usize, k: &Knowledge, priors: &[f64]) -> Belief {
    (s, k.clone(), priors.iter().map(|p| p.to_bits()).collect())
}

impl Values<'_> {
    /// P(outcome), the knowledge after it and the priors in the outcome's naming.
    fn step(&self, kk: &Knowledge, o: &Outcome, priors: &[f64]) -> (f64, Knowledge, Vec<f64>) {
        let (p, after) = kk.observe(o, priors, self.n);
        if o.relabel.is_identity() {
            return (p, after.relevant(self.g, o.next), priors.to_vec());
        }
        let map = o.relabel.var_map(self.n);
        let after = after.permuted(&map).relevant(self.g, o.next);
        (p, after, permute_priors(priors, &map))
    }

    /// What one outcome costs by itself (work, value destroyed, value lost).
    fn step_worth(&self, ai: usize, o: &Outcome) -> Worth {
        let a = &self.g.actions[ai];
        let time = outcome_time(self.g, a.kind, a.part, o.result, o.reward);
        let lost = match a.kind {
            ActionKind::GiveUp => -o.reward,
            _ => 0.0,
        };
        Worth {
            cost_s: -o.reward,
            time_s: time,
            destroyed_s: (-o.reward - time - lost).max(0.0),
            lost_s: lost,
            success: 0.0,
        }
    }

    /// The worth of `ai` at the belief, then the best policy; `None` when the action only
    /// loops (it can never be part of an optimal plan).
    fn q(&mut self, s: usize, k: &Knowledge, priors: &[f64], ai: usize) -> Option<Worth> {
        let a = &self.g.actions[ai];
        let kk = k.extended(&Knowledge::action_vars(a))?;
        let mut w = Worth::default();
        for o in &a.outcomes {
            let (p, after, next_priors) = self.step(&kk, o, priors);
            if p <= 0.0 {
                continue;
            }
            let live = self.g.states[o.next].terminal.is_none();
            let same = live && self.g.states[o.next].removed == self.g.states[s].removed;
            if (same && after == kk && p >= 1.0 - 1e-12)
                || (live && self.open.contains(&key(o.next, &after, &next_priors)))
            {
                return None;
            }
            let next = self.value(o.next, &after, &next_priors);
            w.add(p, &self.step_worth(ai, o), &next);
        }
        Some(w)
    }

    fn value(&mut self, s: usize, k: &Knowledge, priors: &[f64]) -> Worth {
        match self.g.states[s].terminal {
            Some(Terminal::Goal) => return Worth::GOAL,
            Some(Terminal::Failure) => return Worth::default(),
            None => {}
        }
        let b = key(s, k, priors);
        if let Some(w) = self.memo.get(&b) {
            return *w;
        }
        self.open.insert(b.clone());
        let mut best: Option<Worth> = None;
        for ai in self.g.states[s].actions.clone() {
            if let Some(w) = self.q(s, k, priors, ai)
                && best.is_none_or(|b| w.cost_s < b.cost_s - 1e-9)
            {
                best = Some(w);
            }
        }
        let w = best.unwrap_or_default();
        self.open.remove(&b);
        self.memo.insert(b, w);
        w
    }
}

/// A node of the policy's tree: where the execution is, in both the executor's terms and
/// the recursion's.
struct Node {
    progress: Progress,
    state: usize,
    knowledge: Knowledge,
    priors: Vec<f64>,
    probability: f64,
    after: Vec<String>,
    readings: Vec<String>,
    /// Whether an uncertain outcome (or a start reading) led here: a branch point.
    branch: bool,
}

/// The observation an outcome is reported as, under ideal feedback.
fn observation(result: ActionResult) -> Observation {
    match result {
        ActionResult::Moved => Observation::Moved,
        ActionResult::NotMoved => Observation::NotMoved,
        ActionResult::Absent => Observation::Absent,
        ActionResult::Destroyed => Observation::Destroyed,
        ActionResult::GaveUp => Observation::None,
        ActionResult::Detected => Observation::Detected,
        ActionResult::Clear => Observation::Clear,
    }
}

/// Why the policy decides as it does: its first decision (per combination of start
/// readings) and its decision after every uncertain outcome, each against the best
/// alternative. Refused when outcomes or observations are left to chance.
pub fn decisions(file: &PolicyFile) -> Result<Decisions, ExplainError> {
    let g = &file.graph;
    if !deterministic(g) {
        return Err(ExplainError::NotDeterministic);
    }
    let exec = file.executor();
    let mut values = Values {
        g,
        n: g.hidden.len(),
        memo: BTreeMap::new(),
        open: BTreeSet::new(),
    };
    let branches = reading_branches(g, &file.priors)?;
    let mut stack: Vec<Node> = vec![];
    for (p, _post, readings) in branches.into_iter().rev() {
        let mut progress = Progress::new(file);
        let mut said = vec![];
        for (r, &x) in readings.iter().enumerate() {
            let _ = exec.read(&mut progress, r, x);
            let d = &g.observers.direct[r];
            said.push(format!(
                "{} says {} {}",
                d.observer,
                g.hidden[d.variable].name,
                if x { "holds" } else { "does not hold" }
            ));
        }
        stack.push(Node {
            priors: progress.priors.clone(),
            progress,
            state: g.start,
            knowledge: Knowledge::default(),
            probability: p,
            after: vec![],
            readings: said,
            branch: true,
        });
    }
    let mut out = vec![];
    let mut more = 0;
    let mut seen = BTreeSet::new();
    while let Some(node) = stack.pop() {
        let s = node.state;
        if g.states[s].terminal.is_some()
            || !seen.insert((key(s, &node.knowledge, &node.priors), node.readings.clone()))
        {
            continue;
        }
        let Some(chosen) = exec.act(&node.progress) else {
            continue;
        };
        let Some(a) = chosen.find(g, s) else {
            continue;
        };
        let ai = a.id;
        if node.branch {
            if out.len() < MAX_DECISIONS {
                out.push(why(g, &mut values, &node, ai));
            } else {
                more += 1;
            }
        }
        let Some(kk) = node.knowledge.extended(&Knowledge::action_vars(a)) else {
            continue;
        };
        let mut children = vec![];
        for o in &a.outcomes {
            let (p, after, next_priors) = values.step(&kk, o, &node.priors);
            if p <= 0.0 {
                continue;
            }
            let mut progress = node.progress.clone();
            if exec
                .advance(&mut progress, ActionKey::of(a), observation(o.result))
                .is_err()
            {
                continue;
            }
            let mut path = node.after.clone();
            path.push(format!("{}: {}", g.action_label(a), o.result.name()));
            children.push(Node {
                progress,
                state: o.next,
                knowledge: after,
                priors: next_priors,
                probability: node.probability * p,
                after: path,
                readings: node.readings.clone(),
                branch: p < 1.0 - 1e-12,
            });
        }
        // Likelier outcomes first (the stack pops the last pushed).
        children.sort_by(|x, y| x.probability.total_cmp(&y.probability));
        stack.extend(children);
    }
    Ok(Decisions {
        planner: file.planner.clone(),
        scenario: file.scenario.clone(),
        decisions: out,
        more,
    })
}

fn choice(g: &Graph, values: &mut Values<'_>, node: &Node, ai: usize, w: Worth) -> Choice {
    let a = &g.actions[ai];
    let outcomes = match node.knowledge.extended(&Knowledge::action_vars(a)) {
        Some(kk) => a
            .outcomes
            .iter()
            .map(|o| {
                (
                    o.result.name().to_string(),
                    values.step(&kk, o, &node.priors).0,
                )
            })
            .filter(|(_, p)| *p > 0.0)
            .collect(),
        None => vec![],
    };
    Choice {
        action: g.action_label(a),
        worth: w,
        outcomes,
    }
}

fn why(g: &Graph, values: &mut Values<'_>, node: &Node, chosen: usize) -> Why {
    let (s, k, priors) = (node.state, &node.knowledge, &node.priors);
    let mut worths: Vec<(usize, Worth)> = vec![];
    for ai in g.states[s].actions.clone() {
        if let Some(w) = values.q(s, k, priors, ai) {
            worths.push((ai, w));
        }
    }
    let chosen_worth = worths
        .iter()
        .find(|(a, _)| *a == chosen)
        .map(|x| x.1)
        .unwrap_or_default();
    let alternative = worths
        .iter()
        .filter(|(a, _)| *a != chosen)
        .min_by(|x, y| x.1.cost_s.total_cmp(&y.1.cost_s))
        .copied();
    let optimal = alternative.is_none_or(|(_, w)| chosen_worth.cost_s <= w.cost_s + 1e-9);
    let belief = belief_of(g, s, k, priors);
    Why {
        readings: node.readings.clone(),
        after: node.after.clone(),
        probability: node.probability,
        removed: g.states[s]
            .removed
            .iter()
            .map(|&p| g.parts[p].name.clone())
            .collect(),
        belief,
        chosen: choice(g, values, node, chosen, chosen_worth),
        alternative: alternative.map(|(a, w)| choice(g, values, node, a, w)),
        optimal,
    }
}

/// P(condition) for the conditions on parts still present, given the knowledge.
fn belief_of(g: &Graph, s: usize, k: &Knowledge, priors: &[f64]) -> Vec<(String, f64)> {
    let removed = &g.states[s].removed;
    let n = g.hidden.len();
    (0..n)
        .filter(|&v| !removed.contains(&g.hidden[v].part))
        .map(|v| {
            let p = if let Some(&(_, x)) = k.fixed.iter().find(|f| f.0 == v) {
                f64::from(u8::from(x))
            } else if let Some(b) = k.vars.iter().position(|&w| w == v) {
                let (mut t, mut all) = (0.0, 0.0);
                for (j, &f) in k.feasible.iter().enumerate() {
                    if f {
                        let w = k.weight(j, priors);
                        all += w;
                        if j >> b & 1 == 1 {
                            t += w;
                        }
                    }
                }
                if all > 0.0 { t / all } else { 0.0 }
            } else {
                priors[v]
            };
            (g.hidden[v].name.clone(), p)
        })
        .collect()
}
