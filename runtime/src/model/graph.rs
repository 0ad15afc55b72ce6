//! The precomputed POMDP graph (the paper's Sec. V): observable product states, actions
//! with their motion parameters, and outcomes whose probability depends on hidden EOL
//! variables, stored symbolically so that one compiled graph serves every scenario.
//!
//! Semantics (docs/model.md): a state is the set of parts no longer present (removed,
//! destroyed, or found absent) plus the mounted tool; goal and failure are absorbing.
//! An outcome's probability under a hidden assignment h is the sum of its cases' `p` whose
//! truth table holds at h.

use crate::model::limits::MAX_TABLE_VARS;
use serde::{Deserialize, Serialize};

pub const FORMAT: &str = "dsm-graph";
/// Version 2 adds symmetry (relabelling outcomes); graphs without it are still written as 1.
pub const VERSION: u32 = 2;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Graph {
    pub format: String,
    pub version: u32,
    pub product: String,
    pub system: String,
    /// Hashes of every file the graph came from, to tell a stale graph from a fresh one.
    pub sources: Vec<SourceHash>,
    pub parts: Vec<PartInfo>,
    pub tools: Vec<String>,
    pub hidden: Vec<Hidden>,
    pub scenarios: Vec<ScenarioPriors>,
    pub observers: Observers,
    /// The reward of giving up: the targets' value is lost.
    pub failure_penalty: f64,
    pub start: usize,
    pub goal: usize,
    pub failure: usize,
    pub states: Vec<State>,
    pub actions: Vec<Action>,
    /// Classes of interchangeable parts (compiled with symmetry): states keep the removed
    /// members of a class first, and outcomes rename members to keep it so.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub symmetry: Vec<Vec<usize>>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SourceHash {
    pub path: String,
    pub xxh3: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartInfo {
    pub name: String,
    pub value_s: f64,
    pub target: bool,
    pub keep: bool,
    /// Whether actions may touch the part: false for parts the cell clamps and for parts
    /// that cannot matter for the targets (they stay in place). Absent in older files.
    #[serde(default = "in_plan_by_default")]
    pub in_plan: bool,
}

fn in_plan_by_default() -> bool {
    true
}

/// One hidden EOL variable: a condition that holds or not, with its declared prior.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hidden {
    pub name: String,
    pub kind: String,
    pub part: usize,
    pub with: Option<usize>,
    pub prior: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScenarioPriors {
    pub name: String,
    /// One prior per hidden variable.
    pub priors: Vec<f64>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Observers {
    /// After every attempt: did the part move? `None` when the cell cannot tell.
    pub feedback: Option<Feedback>,
    /// At the start: one noisy reading of a hidden variable each.
    pub direct: Vec<Direct>,
}

/// P(report "not moved" | not moved) = p_tp; P(report "not moved" | moved) = p_fp.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Feedback {
    pub observer: String,
    pub p_tp: f64,
    pub p_fp: f64,
}

/// P(reports the variable true | true) = p_tp; P(reports it true | false) = p_fp.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Direct {
    pub observer: String,
    pub variable: usize,
    pub p_tp: f64,
    pub p_fp: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    pub id: usize,
    /// Parts no longer present, ascending indices.
    pub removed: Vec<usize>,
    /// Of those, the destroyed ones.
    pub destroyed: Vec<usize>,
    /// The mounted tool (index into `tools`), `None` before the first action.
    pub tool: Option<usize>,
    pub terminal: Option<Terminal>,
    /// Indices into `actions` of the actions available here.
    pub actions: Vec<usize>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Terminal {
    Goal,
    Failure,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Action {
    pub id: usize,
    pub state: usize,
    pub kind: ActionKind,
    pub part: Option<usize>,
    pub tool: Option<usize>,
    /// The action's own duration, without tool change or placing.
    pub time_s: f64,
    pub motion: Option<MotionParams>,
    pub outcomes: Vec<Outcome>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionKind {
    /// A non-destructive tool separates the part (a_k(i)).
    Remove,
    /// A destructive tool cuts the part out and removes it (a_mill(i)).
    Destroy,
    /// Stop: the failure terminal, at the price of the targets.
    GiveUp,
}

/// What the motion layer needs: pull along `pull` for `distance_mm`, approaching along
/// `approach`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotionParams {
    pub pull: [f64; 3],
    pub distance_mm: f64,
    pub approach: [f64; 3],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    pub result: ActionResult,
    pub next: usize,
    pub reward: f64,
    pub cases: Vec<Case>,
    /// The renaming of interchangeable parts that follows this outcome (graphs compiled
    /// with symmetry); the identity otherwise.
    #[serde(default, skip_serializing_if = "Relabel::is_identity")]
    pub relabel: Relabel,
}

/// Part label `from` is called `to` after the outcome (and so are their hidden variables):
/// how a graph compiled with symmetry keeps one state for all orders of twin parts.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Relabel {
    pub parts: Vec<[usize; 2]>,
    pub vars: Vec<[usize; 2]>,
}

impl Relabel {
    pub fn is_identity(&self) -> bool {
        self.parts.is_empty() && self.vars.is_empty()
    }

    /// Variable v is called `map[v]` afterwards.
    pub fn var_map(&self, n: usize) -> Vec<usize> {
        full_map(&self.vars, n)
    }

    /// Part p is called `map[p]` afterwards.
    pub fn part_map(&self, n: usize) -> Vec<usize> {
        full_map(&self.parts, n)
    }
}

fn full_map(pairs: &[[usize; 2]], n: usize) -> Vec<usize> {
    let mut m: Vec<usize> = (0..n).collect();
    for &[from, to] in pairs {
        if from < n {
            m[from] = to;
        }
    }
    m
}

/// Whether `pairs` is a permutation of indices below n.
fn is_permutation(pairs: &[[usize; 2]], n: usize) -> bool {
    let mut from: Vec<usize> = pairs.iter().map(|p| p[0]).collect();
    let mut to: Vec<usize> = pairs.iter().map(|p| p[1]).collect();
    from.sort_unstable();
    to.sort_unstable();
    from.windows(2).all(|w| w[0] != w[1]) && from == to && from.iter().all(|&x| x < n)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionResult {
    Moved,
    NotMoved,
    Absent,
    Destroyed,
    GaveUp,
}

impl ActionResult {
    pub fn name(self) -> &'static str {
        match self {
            ActionResult::Moved => "moved",
            ActionResult::NotMoved => "not_moved",
            ActionResult::Absent => "absent",
            ActionResult::Destroyed => "destroyed",
            ActionResult::GaveUp => "gave_up",
        }
    }
}

/// `p` applies when the hidden variables `vars` take an assignment whose entry in `table`
/// is `1`; entry k is the assignment with `vars[b]` true exactly when bit b of k is set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Case {
    pub vars: Vec<usize>,
    pub table: String,
    pub p: f64,
}

impl Case {
    pub fn holds(&self, h: &[bool]) -> bool {
        let k = self.vars.iter().enumerate().fold(0usize, |k, (b, &v)| {
            k | (usize::from(h.get(v).copied().unwrap_or(false)) << b)
        });
        self.table.as_bytes().get(k) == Some(&b'1')
    }
}

impl Outcome {
    /// The probability of this outcome under the full hidden assignment `h`.
    pub fn probability(&self, h: &[bool]) -> f64 {
        self.cases.iter().filter(|c| c.holds(h)).map(|c| c.p).sum()
    }
}

/// Why a graph file was refused.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum GraphError {
    /// Not JSON, or JSON that does not have the graph's fields (serde's message).
    #[error("not a dsm graph file ({0})")]
    Json(String),
    #[error("not a dsm graph file (no \"format\": \"{FORMAT}\")")]
    NotAGraph,
    #[error(
        "graph format version {found}, but this dsmc reads version {VERSION}: recompile the product with `dsmc compile`"
    )]
    Version { found: u32 },
    #[error("inconsistent graph: {0}")]
    Invalid(#[from] InvalidGraph),
}

/// What [`Graph::validate`] found wrong.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum InvalidGraph {
    /// The start, goal or failure state is not a state of the graph.
    #[error("state {state} out of range")]
    StateOutOfRange { state: usize },
    /// The action's state or one of its outcomes' next states does not exist.
    #[error("action {action} points outside the states")]
    ActionOutsideStates { action: usize },
    /// An outcome's relabelling is not a permutation of parts or of variables.
    #[error("action {action} renames parts inconsistently")]
    BadRelabel { action: usize },
    /// The action's outcomes mention a variable outside the graph, or more than
    /// [`MAX_TABLE_VARS`] variables.
    #[error("action {action} mentions bad hidden variables")]
    BadHiddenVariables { action: usize },
    /// Under hidden assignment `assignment` (bit b: the action's b-th variable) the
    /// action's outcome probabilities sum to `total`, not 1.
    #[error("action {action}'s outcomes sum to {total} under assignment {assignment}")]
    OutcomesDoNotSum {
        action: usize,
        total: f64,
        assignment: usize,
    },
}

impl Graph {
    /// Reads a graph, refusing other formats and versions with a message that says what to do.
    pub fn from_json(text: &str) -> Result<Graph, GraphError> {
        let v: serde_json::Value =
            serde_json::from_str(text).map_err(|e| GraphError::Json(e.to_string()))?;
        if v.get("format").and_then(|f| f.as_str()) != Some(FORMAT) {
            return Err(GraphError::NotAGraph);
        }
        let version = v.get("version").and_then(|x| x.as_u64()).unwrap_or(0) as u32;
        if !(1..=VERSION).contains(&version) {
            return Err(GraphError::Version { found: version });
        }
        let g: Graph = serde_json::from_value(v).map_err(|e| GraphError::Json(e.to_string()))?;
        g.validate()?;
        Ok(g)
    }

    pub fn to_json(&self) -> String {
        let mut g = self.clone();
        g.version = if self.symmetry.is_empty() { 1 } else { VERSION };
        let mut s = serde_json::to_string_pretty(&g).unwrap_or_default();
        s.push('\n');
        s
    }

    pub fn edges(&self) -> usize {
        self.actions.iter().map(|a| a.outcomes.len()).sum()
    }

    /// The full prior vector of a scenario, or the declared priors for `None`.
    pub fn priors(&self, scenario: Option<&str>) -> Option<Vec<f64>> {
        match scenario {
            None => Some(self.hidden.iter().map(|h| h.prior).collect()),
            Some(name) => self
                .scenarios
                .iter()
                .find(|s| s.name == name)
                .map(|s| s.priors.clone()),
        }
    }

    /// Structural checks, and that every action's outcomes sum to 1 under every assignment
    /// of the variables it mentions.
    pub fn validate(&self) -> Result<(), InvalidGraph> {
        let n = self.states.len();
        for s in [self.start, self.goal, self.failure] {
            if s >= n {
                return Err(InvalidGraph::StateOutOfRange { state: s });
            }
        }
        for a in &self.actions {
            if a.state >= n || a.outcomes.iter().any(|o| o.next >= n) {
                return Err(InvalidGraph::ActionOutsideStates { action: a.id });
            }
            if a.outcomes.iter().any(|o| {
                !is_permutation(&o.relabel.parts, self.parts.len())
                    || !is_permutation(&o.relabel.vars, self.hidden.len())
            }) {
                return Err(InvalidGraph::BadRelabel { action: a.id });
            }
            let mut vars: Vec<usize> = a
                .outcomes
                .iter()
                .flat_map(|o| o.cases.iter().flat_map(|c| c.vars.iter().copied()))
                .collect();
            vars.sort_unstable();
            vars.dedup();
            if vars.len() > MAX_TABLE_VARS || vars.iter().any(|&v| v >= self.hidden.len()) {
                return Err(InvalidGraph::BadHiddenVariables { action: a.id });
            }
            for k in 0..(1usize << vars.len()) {
                let mut h = vec![false; self.hidden.len()];
                for (b, &v) in vars.iter().enumerate() {
                    h[v] = k >> b & 1 == 1;
                }
                let total: f64 = a.outcomes.iter().map(|o| o.probability(&h)).sum();
                if (total - 1.0).abs() > 1e-9 {
                    return Err(InvalidGraph::OutcomesDoNotSum {
                        action: a.id,
                        total,
                        assignment: k,
                    });
                }
            }
        }
        Ok(())
    }

    /// The paper's prerequisite preq(a) = T(part removed | state, a) > delta under a
    /// prior vector: the chance that a removal succeeds, marginalised over the hidden
    /// variables (independent, with these priors). Destroying and giving up always pass.
    pub fn preq(&self, a: &Action, priors: &[f64], delta: f64) -> bool {
        if a.kind != ActionKind::Remove {
            return true;
        }
        let moved: Vec<&Outcome> = a
            .outcomes
            .iter()
            .filter(|o| o.result == ActionResult::Moved)
            .collect();
        let mut vars: Vec<usize> = moved
            .iter()
            .flat_map(|o| o.cases.iter().flat_map(|c| c.vars.iter().copied()))
            .collect();
        vars.sort_unstable();
        vars.dedup();
        let mut p_success = 0.0;
        for k in 0..(1usize << vars.len()) {
            let mut h = vec![false; self.hidden.len()];
            let mut weight = 1.0;
            for (b, &v) in vars.iter().enumerate() {
                h[v] = k >> b & 1 == 1;
                weight *= if h[v] { priors[v] } else { 1.0 - priors[v] };
            }
            p_success += weight * moved.iter().map(|o| o.probability(&h)).sum::<f64>();
        }
        p_success > delta
    }

    /// Whether outcomes rename parts (compiled with symmetry): planners that do not follow
    /// renamings refuse such graphs.
    pub fn has_relabels(&self) -> bool {
        self.actions
            .iter()
            .any(|a| a.outcomes.iter().any(|o| !o.relabel.is_identity()))
    }

    /// The removed parts of a state, by name: how states are labelled.
    pub fn state_label(&self, s: &State) -> String {
        match s.terminal {
            Some(Terminal::Goal) => return "goal".into(),
            Some(Terminal::Failure) => return "failure".into(),
            None => {}
        }
        if s.removed.is_empty() {
            return "start".into();
        }
        s.removed
            .iter()
            .map(|&p| {
                let mark = if s.destroyed.contains(&p) { "x" } else { "" };
                format!("{mark}{}", self.parts[p].name)
            })
            .collect::<Vec<_>>()
            .join(" ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cases_read_their_truth_table_by_bit() {
        let c = Case {
            vars: vec![2, 0],
            table: "0100".into(),
            p: 0.5,
        };
        // Entry 1: vars[0] = h[2] true, vars[1] = h[0] false.
        assert!(c.holds(&[false, false, true]));
        assert!(!c.holds(&[true, false, true]));
        assert!(!c.holds(&[false, false, false]));
    }

    #[test]
    fn foreign_and_old_files_are_refused_clearly() {
        assert_eq!(
            Graph::from_json("{\"format\": \"other\"}"),
            Err(GraphError::NotAGraph)
        );
        let old = Graph::from_json("{\"format\": \"dsm-graph\", \"version\": 0}");
        assert_eq!(old, Err(GraphError::Version { found: 0 }));
        assert!(old.unwrap_err().to_string().contains("recompile"));
        assert!(matches!(
            Graph::from_json("not json"),
            Err(GraphError::Json(_))
        ));
        let e = GraphError::from(InvalidGraph::OutcomesDoNotSum {
            action: 3,
            total: 0.5,
            assignment: 2,
        });
        assert_eq!(
            e.to_string(),
            "inconsistent graph: action 3's outcomes sum to 0.5 under assignment 2"
        );
        assert_eq!(
            GraphError::NotAGraph.to_string(),
            "not a dsm graph file (no \"format\": \"dsm-graph\")"
        );
    }
}
