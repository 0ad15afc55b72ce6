//! The precomputed POMDP graph (the paper's Sec. V): observable product states, actions
//! with their motion parameters, and outcomes whose probability depends on hidden EOL
//! variables, stored symbolically so that one compiled graph serves every scenario.
//!
//! Semantics (docs/model.md): a state is the set of parts no longer present (removed,
//! destroyed, or found absent) plus the mounted tool; goal and failure are absorbing.
//! An outcome's probability under a hidden assignment h is the sum of its cases' `p` whose
//! truth table holds at h.

use crate::model::input::{self, FileError, Invalid, ReadError};
use crate::model::limits::{MAX_MAGNITUDE, MAX_READINGS, MAX_TABLE_VARS};
use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::model::input as check;

/// Why a file was refused: it could not be read, or its content is not the format.
#[derive(Debug, thiserror::Error)]
pub enum LoadError<E: std::fmt::Display + std::fmt::Debug> {
    #[error("cannot be read ({0})")]
    Read(ReadError),
    #[error("{0}")]
    Format(E),
}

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
    /// When a planner may give up (the product's `give_up`, or `dsmc solve --give-up`).
    #[serde(default, skip_serializing_if = "GiveUp::is_economic")]
    pub give_up: GiveUp,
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

/// When giving up is a choice (docs/model.md, "give up"). The action is in the graph either
/// way; the mode is applied by the planners and the runtime at solve and execution time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GiveUp {
    /// Never chosen while another action can still make progress; taken only when none can.
    Never,
    /// Only once the goal cannot be reached from what is known (the baseline's test: no
    /// plan under the most nominal consistent assignment): the paper's behaviour.
    Unreachable,
    /// Whenever its penalty (the targets' value) is cheaper than going on, on expectation.
    #[default]
    Economic,
}

impl GiveUp {
    pub fn is_economic(&self) -> bool {
        *self == GiveUp::Economic
    }

    pub fn name(self) -> &'static str {
        match self {
            GiveUp::Never => "never",
            GiveUp::Unreachable => "unreachable",
            GiveUp::Economic => "economic",
        }
    }

    /// The mode a name on the command line or in a spec stands for.
    pub fn from_name(name: &str) -> Option<GiveUp> {
        match name {
            "never" => Some(GiveUp::Never),
            "unreachable" => Some(GiveUp::Unreachable),
            "economic" => Some(GiveUp::Economic),
            _ => None,
        }
    }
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
    /// Inspections the planner may take as actions in any state, each at a price: the
    /// `tool` of an `inspect` action indexes this list.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub inspections: Vec<Inspection>,
}

/// An observer with `mode: inspection`: on request, a reading of the condition it detects
/// on one part, P(detected | holds) = p_tp, P(detected | does not) = p_fp, taking `time_s`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Inspection {
    pub observer: String,
    /// The condition kind it reads (`stuck`, ...).
    pub detects: String,
    pub p_tp: f64,
    pub p_fp: f64,
    pub time_s: f64,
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

impl Action {
    /// Giving up in `state`: one sure outcome to the `failure` terminal, at the price of
    /// the targets (`penalty`, seconds). The one shape every builder of graphs uses.
    pub fn give_up(id: usize, state: usize, failure: usize, penalty: f64) -> Action {
        Action {
            id,
            state,
            kind: ActionKind::GiveUp,
            part: None,
            tool: None,
            time_s: 0.0,
            motion: None,
            outcomes: vec![Outcome {
                result: ActionResult::GaveUp,
                next: failure,
                reward: -penalty,
                cases: vec![Case {
                    vars: vec![],
                    table: "1".into(),
                    p: 1.0,
                }],
                relabel: Default::default(),
            }],
        }
    }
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
    /// Read a hidden condition of the part with an inspecting observer (`tool` indexes
    /// `observers.inspections`); the product stays as it is.
    Inspect,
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
    /// An inspection reported the condition, or did not.
    Detected,
    Clear,
}

impl ActionResult {
    pub fn name(self) -> &'static str {
        match self {
            ActionResult::Moved => "moved",
            ActionResult::NotMoved => "not_moved",
            ActionResult::Absent => "absent",
            ActionResult::Destroyed => "destroyed",
            ActionResult::GaveUp => "gave_up",
            ActionResult::Detected => "detected",
            ActionResult::Clear => "clear",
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
    /// Not JSON, or JSON that does not have the graph's fields (the field and serde's
    /// message).
    #[error("not a dsm graph file: {0}")]
    Json(Invalid),
    #[error("not a dsm graph file (no \"format\": \"{FORMAT}\")")]
    NotAGraph,
    #[error(
        "graph format version {found}, but this dsmc reads version {VERSION}: recompile the product with `dsmc compile`"
    )]
    Version { found: u64 },
    /// A field out of range or inconsistent with the others ([`Graph::validate`]).
    #[error("{0}")]
    Invalid(#[from] Invalid),
}

impl Graph {
    /// Everything but the states and actions: what a graph cut down to part of its states
    /// shares with the whole (`subgraph::restrict`), without copying the whole first.
    pub fn clone_header(&self) -> Graph {
        Graph {
            format: self.format.clone(),
            version: self.version,
            product: self.product.clone(),
            system: self.system.clone(),
            sources: self.sources.clone(),
            parts: self.parts.clone(),
            tools: self.tools.clone(),
            hidden: self.hidden.clone(),
            scenarios: self.scenarios.clone(),
            observers: self.observers.clone(),
            failure_penalty: self.failure_penalty,
            give_up: self.give_up,
            start: self.start,
            goal: self.goal,
            failure: self.failure,
            states: vec![],
            actions: vec![],
            symmetry: self.symmetry.clone(),
        }
    }

    /// Reads a graph, refusing other formats and versions with a message that says what to
    /// do, and every graph [`Graph::validate`] refuses.
    pub fn from_json(text: &str) -> Result<Graph, GraphError> {
        // A text that is not even JSON gets the full decoder's error, which names the field.
        if let Some((format, version)) = input::header(text) {
            if format.as_deref() != Some(FORMAT) {
                return Err(GraphError::NotAGraph);
            }
            if !(1..=u64::from(VERSION)).contains(&version) {
                return Err(GraphError::Version { found: version });
            }
        }
        let g: Graph = input::json(text).map_err(GraphError::Json)?;
        g.validate()?;
        Ok(g)
    }

    /// A graph file: read (at most [`MAX_INPUT_BYTES`](crate::model::limits::MAX_INPUT_BYTES)),
    /// decoded and validated; errors name the file.
    pub fn load(path: &Path) -> Result<Graph, FileError<LoadError<GraphError>>> {
        let named = |error| FileError {
            path: path.to_path_buf(),
            error,
        };
        let text = input::read_text(path).map_err(|e| named(LoadError::Read(e)))?;
        Graph::from_json(&text).map_err(|e| named(LoadError::Format(e)))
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

    /// Everything code past loading relies on, each finding naming its field: every index
    /// in range, ids equal to positions, lengths that agree, finite numbers in range,
    /// consistent terminal states, actions that fit their kind, no cycle the planners
    /// cannot leave (rewards are costs: none positive, and no loop of zero-cost outcomes),
    /// and every action's outcomes summing to 1 under every assignment of its variables.
    pub fn validate(&self) -> Result<(), Invalid> {
        let (np, nt, nh, ns, na) = (
            self.parts.len(),
            self.tools.len(),
            self.hidden.len(),
            self.states.len(),
            self.actions.len(),
        );
        for (i, p) in self.parts.iter().enumerate() {
            check::finite(|| format!("parts[{i}].value_s"), p.value_s, MAX_MAGNITUDE)?;
        }
        for (i, h) in self.hidden.iter().enumerate() {
            check::index(|| format!("hidden[{i}].part"), h.part, np, "part")?;
            if let Some(w) = h.with {
                check::index(|| format!("hidden[{i}].with"), w, np, "part")?;
            }
            check::probability(|| format!("hidden[{i}].prior"), h.prior)?;
        }
        for (i, s) in self.scenarios.iter().enumerate() {
            if s.priors.len() != nh {
                return Err(Invalid::new(
                    format!("scenarios[{i}].priors"),
                    format!(
                        "{} priors, but the graph has {nh} hidden variables",
                        s.priors.len()
                    ),
                ));
            }
            for (v, &p) in s.priors.iter().enumerate() {
                check::probability(|| format!("scenarios[{i}].priors[{v}]"), p)?;
            }
        }
        if let Some(f) = &self.observers.feedback {
            check::probability(|| "observers.feedback.p_tp".into(), f.p_tp)?;
            check::probability(|| "observers.feedback.p_fp".into(), f.p_fp)?;
        }
        if self.observers.direct.len() > MAX_READINGS {
            return Err(Invalid::new(
                "observers.direct",
                format!(
                    "{} start readings; at most {MAX_READINGS} are supported",
                    self.observers.direct.len()
                ),
            ));
        }
        for (i, x) in self.observers.inspections.iter().enumerate() {
            let field = |f: &str| format!("observers.inspections[{i}].{f}");
            check::probability(|| field("p_tp"), x.p_tp)?;
            check::probability(|| field("p_fp"), x.p_fp)?;
            check::finite(|| field("time_s"), x.time_s, MAX_MAGNITUDE)?;
            if x.time_s <= 0.0 {
                return Err(Invalid::new(field("time_s"), "an inspection takes time"));
            }
        }
        for (i, d) in self.observers.direct.iter().enumerate() {
            check::index(
                || format!("observers.direct[{i}].variable"),
                d.variable,
                nh,
                "hidden variable",
            )?;
            check::probability(|| format!("observers.direct[{i}].p_tp"), d.p_tp)?;
            check::probability(|| format!("observers.direct[{i}].p_fp"), d.p_fp)?;
        }
        check::finite(
            || "failure_penalty".into(),
            self.failure_penalty,
            MAX_MAGNITUDE,
        )?;
        check::index(|| "start".into(), self.start, ns, "state")?;
        check::index(|| "goal".into(), self.goal, ns, "state")?;
        check::index(|| "failure".into(), self.failure, ns, "state")?;
        if self.states[self.goal].terminal != Some(Terminal::Goal) {
            return Err(Invalid::new(
                "goal",
                format!("state {} is not a goal state", self.goal),
            ));
        }
        if self.states[self.failure].terminal != Some(Terminal::Failure) {
            return Err(Invalid::new(
                "failure",
                format!("state {} is not a failure state", self.failure),
            ));
        }
        for (i, s) in self.states.iter().enumerate() {
            let field = |f: &str| format!("states[{i}].{f}");
            if s.id != i {
                return Err(Invalid::new(
                    field("id"),
                    format!("id {} at position {i} (ids must equal positions)", s.id),
                ));
            }
            for (j, &p) in s.removed.iter().enumerate() {
                check::index(|| format!("states[{i}].removed[{j}]"), p, np, "part")?;
                if j > 0 && s.removed[j - 1] >= p {
                    return Err(Invalid::new(
                        format!("states[{i}].removed[{j}]"),
                        "removed parts must be ascending and distinct",
                    ));
                }
            }
            for (j, p) in s.destroyed.iter().enumerate() {
                if !s.removed.contains(p) {
                    return Err(Invalid::new(
                        format!("states[{i}].destroyed[{j}]"),
                        format!("part {p} is destroyed but not among the removed parts"),
                    ));
                }
            }
            if let Some(t) = s.tool {
                check::index(|| field("tool"), t, nt, "tool")?;
            }
            if s.terminal.is_some() && !s.actions.is_empty() {
                return Err(Invalid::new(
                    field("actions"),
                    "a terminal state has no actions",
                ));
            }
            for (j, &a) in s.actions.iter().enumerate() {
                check::index(|| format!("states[{i}].actions[{j}]"), a, na, "action")?;
                if self.actions[a].state != i {
                    return Err(Invalid::new(
                        format!("states[{i}].actions[{j}]"),
                        format!(
                            "action {a} belongs to state {}, not {i}",
                            self.actions[a].state
                        ),
                    ));
                }
            }
        }
        for (c, class) in self.symmetry.iter().enumerate() {
            for (j, &p) in class.iter().enumerate() {
                check::index(|| format!("symmetry[{c}][{j}]"), p, np, "part")?;
                let again = self.symmetry[..=c]
                    .iter()
                    .enumerate()
                    .flat_map(|(d, cl)| cl.iter().enumerate().map(move |(k, &q)| (d, k, q)))
                    .any(|(d, k, q)| q == p && (d, k) < (c, j));
                if again {
                    return Err(Invalid::new(
                        format!("symmetry[{c}][{j}]"),
                        format!("part {p} is in a symmetry class twice"),
                    ));
                }
            }
        }
        for (i, a) in self.actions.iter().enumerate() {
            self.validate_action(i, a)?;
        }
        self.validate_cycles()
    }

    fn validate_action(&self, i: usize, a: &Action) -> Result<(), Invalid> {
        let (np, nt, nh, ns) = (
            self.parts.len(),
            self.tools.len(),
            self.hidden.len(),
            self.states.len(),
        );
        let field = |f: &str| format!("actions[{i}].{f}");
        if a.id != i {
            return Err(Invalid::new(
                field("id"),
                format!("id {} at position {i} (ids must equal positions)", a.id),
            ));
        }
        check::index(|| field("state"), a.state, ns, "state")?;
        if self.states[a.state].terminal.is_some() {
            return Err(Invalid::new(
                field("state"),
                format!("state {} is terminal: it has no actions", a.state),
            ));
        }
        if !self.states[a.state].actions.contains(&i) {
            return Err(Invalid::new(
                field("state"),
                format!("state {} does not list this action", a.state),
            ));
        }
        // An inspection's `tool` is its inspecting observer.
        let (tools, what) = match a.kind {
            ActionKind::Inspect => (self.observers.inspections.len(), "inspection"),
            _ => (nt, "tool"),
        };
        match (a.kind, a.part, a.tool) {
            (ActionKind::GiveUp, _, _) => {}
            (_, Some(p), Some(t)) => {
                check::index(|| field("part"), p, np, "part")?;
                check::index(|| field("tool"), t, tools, what)?;
            }
            (_, None, _) => return Err(Invalid::new(field("part"), "a part is needed")),
            (_, _, None) => return Err(Invalid::new(field("tool"), "a tool is needed")),
        }
        if let Some(p) = a.part {
            check::index(|| field("part"), p, np, "part")?;
        }
        if let Some(t) = a.tool {
            check::index(|| field("tool"), t, tools, what)?;
        }
        check::finite(|| field("time_s"), a.time_s, MAX_MAGNITUDE)?;
        if a.time_s < 0.0 {
            return Err(Invalid::new(field("time_s"), "a negative duration"));
        }
        if let Some(m) = &a.motion {
            let numbers = m.pull.iter().chain(&m.approach).chain([&m.distance_mm]);
            for x in numbers {
                check::finite(|| field("motion"), *x, MAX_MAGNITUDE)?;
            }
        }
        if a.outcomes.is_empty() {
            return Err(Invalid::new(field("outcomes"), "an action needs outcomes"));
        }
        for (j, o) in a.outcomes.iter().enumerate() {
            let field = |f: &str| format!("actions[{i}].outcomes[{j}].{f}");
            check::index(|| field("next"), o.next, ns, "state")?;
            let fits = match a.kind {
                ActionKind::Remove => matches!(
                    o.result,
                    ActionResult::Moved | ActionResult::NotMoved | ActionResult::Absent
                ),
                ActionKind::Destroy => o.result == ActionResult::Destroyed,
                ActionKind::GiveUp => o.result == ActionResult::GaveUp,
                ActionKind::Inspect => {
                    matches!(o.result, ActionResult::Detected | ActionResult::Clear)
                }
            };
            if !fits {
                return Err(Invalid::new(
                    field("result"),
                    format!(
                        "`{}` is not a result of this kind of action",
                        o.result.name()
                    ),
                ));
            }
            if a.kind == ActionKind::GiveUp && o.next != self.failure {
                return Err(Invalid::new(
                    field("next"),
                    format!(
                        "giving up leads to the failure state {}, not {}",
                        self.failure, o.next
                    ),
                ));
            }
            if a.kind == ActionKind::Inspect && o.next != a.state {
                return Err(Invalid::new(
                    field("next"),
                    format!(
                        "an inspection leaves the product as it is: state {}, not {}",
                        a.state, o.next
                    ),
                ));
            }
            check::finite(|| field("reward"), o.reward, MAX_MAGNITUDE)?;
            if o.reward > 0.0 {
                return Err(Invalid::new(
                    field("reward"),
                    format!(
                        "{} is positive: rewards are costs (minus time and value), and planners loop on gains",
                        o.reward
                    ),
                ));
            }
            for (c, case) in o.cases.iter().enumerate() {
                let field = |f: &str| format!("actions[{i}].outcomes[{j}].cases[{c}].{f}");
                if case.vars.len() > MAX_TABLE_VARS {
                    return Err(Invalid::new(
                        field("vars"),
                        format!("more than {MAX_TABLE_VARS} variables"),
                    ));
                }
                for (k, &v) in case.vars.iter().enumerate() {
                    check::index(
                        || format!("actions[{i}].outcomes[{j}].cases[{c}].vars[{k}]"),
                        v,
                        nh,
                        "hidden variable",
                    )?;
                }
                if case.table.len() != 1 << case.vars.len()
                    || case.table.bytes().any(|b| b != b'0' && b != b'1')
                {
                    return Err(Invalid::new(
                        field("table"),
                        format!(
                            "a truth table over {} variables is {} characters of 0 and 1",
                            case.vars.len(),
                            1usize << case.vars.len()
                        ),
                    ));
                }
                check::probability(|| field("p"), case.p)?;
            }
            if !is_permutation(&o.relabel.parts, np) {
                return Err(Invalid::new(
                    field("relabel.parts"),
                    "not a permutation of the parts",
                ));
            }
            if !is_permutation(&o.relabel.vars, nh) {
                return Err(Invalid::new(
                    field("relabel.vars"),
                    "not a permutation of the hidden variables",
                ));
            }
        }
        let mut vars: Vec<usize> = a
            .outcomes
            .iter()
            .flat_map(|o| o.cases.iter().flat_map(|c| c.vars.iter().copied()))
            .collect();
        vars.sort_unstable();
        vars.dedup();
        if vars.len() > MAX_TABLE_VARS {
            return Err(Invalid::new(
                field("outcomes"),
                format!(
                    "the outcomes depend on {} hidden variables; at most {MAX_TABLE_VARS} are supported",
                    vars.len()
                ),
            ));
        }
        for k in 0..(1usize << vars.len()) {
            let mut h = vec![false; nh];
            for (b, &v) in vars.iter().enumerate() {
                h[v] = k >> b & 1 == 1;
            }
            let total: f64 = a.outcomes.iter().map(|o| o.probability(&h)).sum();
            // NaN sums fail too.
            let sums_to_one = (total - 1.0).abs() <= 1e-9;
            if !sums_to_one {
                return Err(Invalid::new(
                    field("outcomes"),
                    format!(
                        "probabilities sum to {total}, not 1, under assignment {k} of variables {vars:?}"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Rewards are at most 0, so a cycle of states the planners cannot leave is one whose
    /// outcomes all cost nothing: refused, with the state it passes through.
    fn validate_cycles(&self) -> Result<(), Invalid> {
        let ns = self.states.len();
        // Zero-cost edges between non-terminal states; Kahn's algorithm removes every
        // state not on (or leading into) a cycle of them.
        let mut out: Vec<Vec<usize>> = vec![vec![]; ns];
        let mut into: Vec<Vec<(usize, usize)>> = vec![vec![]; ns];
        let mut indegree = vec![0usize; ns];
        for (i, a) in self.actions.iter().enumerate() {
            for o in &a.outcomes {
                if o.reward == 0.0 && self.states[o.next].terminal.is_none() {
                    out[a.state].push(o.next);
                    into[o.next].push((a.state, i));
                    indegree[o.next] += 1;
                }
            }
        }
        let mut queue: Vec<usize> = (0..ns).filter(|&s| indegree[s] == 0).collect();
        while let Some(s) = queue.pop() {
            for &t in &out[s] {
                indegree[t] -= 1;
                if indegree[t] == 0 {
                    queue.push(t);
                }
            }
        }
        // Every state left has a zero-cost edge from another state left: walking those
        // backwards for as many steps as there are states ends on a cycle.
        let Some(mut s) = (0..ns).find(|&s| indegree[s] > 0) else {
            return Ok(());
        };
        let mut action = 0;
        for _ in 0..ns {
            if let Some(&(from, a)) = into[s].iter().find(|(from, _)| indegree[*from] > 0) {
                (s, action) = (from, a);
            }
        }
        Err(Invalid::new(
            format!("actions[{action}].outcomes"),
            format!(
                "state {s} is on a cycle of outcomes that cost nothing: planners would loop forever"
            ),
        ))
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

    /// The graph without the removals that fail preq(a) = T(removed | state, a) > delta under
    /// `priors` (`dsmc solve --delta`): the paper's action filter at a threshold above the
    /// compile-time delta = 0. Actions are renumbered; every state keeps giving up.
    pub fn with_preq(&self, priors: &[f64], delta: f64) -> Graph {
        let keep: Vec<bool> = self
            .actions
            .iter()
            .map(|a| self.preq(a, priors, delta))
            .collect();
        let mut id = vec![usize::MAX; self.actions.len()];
        let mut g = self.clone();
        g.actions = self
            .actions
            .iter()
            .filter(|a| keep[a.id])
            .cloned()
            .enumerate()
            .map(|(new, mut a)| {
                id[a.id] = new;
                a.id = new;
                a
            })
            .collect();
        for s in &mut g.states {
            s.actions = s
                .actions
                .iter()
                .filter(|&&a| keep[a])
                .map(|&a| id[a])
                .collect();
        }
        g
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
        let e = Graph::from_json("not json").unwrap_err();
        assert!(matches!(e, GraphError::Json(_)), "{e}");
        assert!(e.to_string().contains("(top level)"), "{e}");
        assert_eq!(
            GraphError::NotAGraph.to_string(),
            "not a dsm graph file (no \"format\": \"dsm-graph\")"
        );
    }
}
