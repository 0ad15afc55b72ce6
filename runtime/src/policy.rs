//! Policy files: what `dsmc solve -o` writes and the runtime executes. Self-contained (the
//! graph travels inside, so a robot cell needs one file), versioned, and executable step by
//! step: every planner's rule answers "what next?" from the execution's progress.

use crate::belief::{Belief, BeliefError};
use crate::model::graph::{ActionKind, Graph, LoadError, Outcome};
use crate::model::input as check;
use crate::model::input::{self, FileError, Invalid};
use crate::model::key::ActionKey;
use crate::model::knowledge::{Knowledge, permute_priors};
use crate::model::limits::{
    MAX_FLAT_STATES, MAX_FLAT_VARS, MAX_MAGNITUDE, MAX_TABLE_VARS, step_limit,
};
use crate::model::observation::Observation;
use crate::pomdp::flat_label;
use crate::solve::Evaluation;
use crate::solve::deterministic::plan;
use crate::solve::exact::{Decision, Twins};
use crate::solve::expectation::ExpectationPolicy;
use crate::solve::qlearning::QPolicy;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const FORMAT: &str = "dsm-policy";
pub const VERSION: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyFile {
    pub format: String,
    pub version: u32,
    pub planner: String,
    pub scenario: Option<String>,
    /// The priors the policy was solved for (one per hidden variable).
    pub priors: Vec<f64>,
    pub evaluation: Evaluation,
    /// `exact` (every hidden assignment played out) or `simulated N episodes, seed S`.
    pub evaluation_method: String,
    /// Bounds on the discounted value at the start belief, where the planner has them.
    pub lower: Option<f64>,
    pub upper: Option<f64>,
    pub solve_ms: f64,
    pub rule: Rule,
    pub graph: Graph,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

/// How a planner's policy chooses, as stored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Rule {
    /// Replans on the nominal model after every contradiction; nothing to store.
    Deterministic,
    /// A decision per reachable belief of the optimal policy.
    Exact {
        branches: Vec<Branch>,
        decisions: Vec<Decision>,
        /// Tools that fail at random: how far the value may be from the policy's true
        /// value, from the mass the planner took as settled (`solve::exact`); 0 otherwise.
        #[serde(default, skip_serializing_if = "is_zero")]
        error_bound: f64,
        /// What the search did and the bound it certified (absent in files written before
        /// the search had a budget).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        search: Option<Search>,
    },
    /// The paper's method: the Q-table of the expectation-MDP, one row per graph state,
    /// executed on the filter's most likely state with preq (`solve::expectation`).
    ExpectationQlearning {
        episodes: usize,
        seed: u64,
        rows: Vec<StateRow>,
    },
    /// `belief-qlearning`: the learnt Q-table over (graph state, knowledge).
    Qlearning {
        episodes: usize,
        seed: u64,
        rows: Vec<QRow>,
    },
    /// Alpha vectors over the flat model (graph state x hidden assignment, bit v = variable
    /// v): act as the vector that maximises alpha . belief says.
    Pbvi {
        discount: f64,
        actions: Vec<String>,
        alphas: Vec<Alpha>,
    },
    /// `sarsop`: alpha vectors over the flat model, each stored over the graph states of the
    /// belief it was backed up at (every hidden assignment of each), `floor` elsewhere.
    Sarsop {
        discount: f64,
        actions: Vec<String>,
        floor: f64,
        /// Bound backups the solve took, and whether it reached its target gap.
        backups: usize,
        converged: bool,
        alphas: Vec<StateAlpha>,
    },
}

/// The exact search's work and its bound: `upper` bounds the optimal expected total reward
/// (undiscounted) at the start from above; the policy's own total reward bounds it from
/// below, and the two are equal when `complete`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Search {
    pub upper: f64,
    pub complete: bool,
    /// Beliefs whose actions were all weighed (what `--max-expansions` caps).
    pub expansions: usize,
    /// Beliefs past the budget, solved by their best-bound action alone.
    pub completions: usize,
}

/// One combination of start readings and the probability of seeing it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Branch {
    pub readings: Vec<bool>,
    pub probability: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QRow {
    pub state: usize,
    pub known_vars: Vec<usize>,
    pub feasible: String,
    /// Settled variables and their values.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fixed: Vec<(usize, bool)>,
    /// (action, Q value, visits).
    pub actions: Vec<(usize, f64, u32)>,
}

/// One graph state's row of the expectation-MDP's Q-table: (action, Q value, visits).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StateRow {
    pub state: usize,
    pub actions: Vec<(usize, f64, u32)>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Alpha {
    pub action: usize,
    pub vector: Vec<f64>,
}

/// A SARSOP vector: over `states` (sorted graph states), `values` holds 2^hidden entries per
/// state, the flat model's order (bit v of the index: hidden variable v).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StateAlpha {
    pub action: usize,
    pub states: Vec<usize>,
    pub values: Vec<f64>,
}

impl StateAlpha {
    /// alpha . b for a belief given per graph state (its flat weights), the floor outside.
    fn value(&self, b: &[(usize, Vec<f64>)], floor: f64) -> f64 {
        b.iter()
            .map(|(s, w)| match self.states.binary_search(s) {
                Ok(i) => {
                    let n = w.len();
                    dot(&self.values[i * n..(i + 1) * n], w)
                }
                Err(_) => floor * w.iter().sum::<f64>(),
            })
            .sum()
    }
}

/// The flat model's state count a vector rule's file needs: a discount in (0, 1) and a
/// graph small enough to flatten.
fn flat_states(discount: f64, ns: usize, nh: usize) -> Result<usize, Invalid> {
    if !(discount > 0.0 && discount < 1.0) {
        return Err(Invalid::new(
            "rule.discount",
            format!("{discount} is not in (0, 1)"),
        ));
    }
    // Beyond MAX_FLAT_VARS there is no flat model (and the shift could overflow).
    (nh <= MAX_FLAT_VARS)
        .then(|| ns.checked_mul(1 << nh))
        .flatten()
        .filter(|&n| n <= MAX_FLAT_STATES)
        .ok_or_else(|| {
            Invalid::new(
                "graph",
                format!("{ns} states over {nh} hidden variables are too many for a flat model"),
            )
        })
}

/// A SARSOP vector names an action of the rule, sorted distinct graph states, and finite
/// values, `per_state` of them for each.
fn check_state_alpha(
    i: usize,
    a: &StateAlpha,
    na: usize,
    ns: usize,
    per_state: usize,
) -> Result<(), Invalid> {
    check::index(
        || format!("rule.alphas[{i}].action"),
        a.action,
        na,
        "action",
    )?;
    for (k, &s) in a.states.iter().enumerate() {
        check::index(|| format!("rule.alphas[{i}].states[{k}]"), s, ns, "state")?;
        if k > 0 && a.states[k - 1] >= s {
            return Err(Invalid::new(
                format!("rule.alphas[{i}].states[{k}]"),
                "states must be sorted and distinct".to_string(),
            ));
        }
    }
    let want = a.states.len().saturating_mul(per_state);
    if a.values.len() != want {
        return Err(Invalid::new(
            format!("rule.alphas[{i}].values"),
            format!(
                "{} entries, but {} states of {per_state} assignments need {want}",
                a.values.len(),
                a.states.len()
            ),
        ));
    }
    for (k, &x) in a.values.iter().enumerate() {
        check::finite(|| format!("rule.alphas[{i}].values[{k}]"), x, MAX_MAGNITUDE)?;
    }
    Ok(())
}

/// Why a policy file was refused.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum PolicyError {
    /// Not JSON, or JSON without the policy's fields (the field and serde's message).
    #[error("not a dsm policy file: {0}")]
    Json(Invalid),
    #[error(
        "not a dsm policy file (no \"format\": \"{FORMAT}\"); write one with `dsmc solve ... -o POLICY.json`"
    )]
    NotAPolicy,
    #[error(
        "policy format version {found}, but this dsmc reads version {VERSION}: solve the product again with `dsmc solve`"
    )]
    Version { found: u64 },
    /// A field out of range or inconsistent with the others, the graph's included
    /// (`graph.states[3].id`).
    #[error("{0}")]
    Invalid(#[from] Invalid),
}

/// Knowledge from its stored form (`0`/`1` per table entry).
pub fn knowledge_of(vars: &[usize], feasible: &str, fixed: &[(usize, bool)]) -> Knowledge {
    Knowledge {
        vars: vars.to_vec(),
        feasible: feasible.bytes().map(|b| b == b'1').collect(),
        fixed: fixed.to_vec(),
    }
}

pub fn feasible_string(k: &Knowledge) -> String {
    k.feasible
        .iter()
        .map(|&f| if f { '1' } else { '0' })
        .collect()
}

/// A stored Q row (`rule.rows[i].actions`): actions of its state, finite values.
fn check_row(
    g: &Graph,
    i: usize,
    state: usize,
    actions: &[(usize, f64, u32)],
) -> Result<(), Invalid> {
    for (j, &(a, q, _)) in actions.iter().enumerate() {
        let field = || format!("rule.rows[{i}].actions[{j}]");
        check::index(field, a, g.actions.len(), "action")?;
        if g.actions[a].state != state {
            return Err(Invalid::new(
                field(),
                format!("action {a} is not one of state {state}'s"),
            ));
        }
        check::finite(field, q, MAX_MAGNITUDE)?;
    }
    Ok(())
}

/// A stored knowledge table (`field`.known_vars, .feasible, .fixed) that fits the graph.
fn check_knowledge(
    field: &str,
    g: &Graph,
    vars: &[usize],
    feasible: &str,
    fixed: &[(usize, bool)],
) -> Result<(), Invalid> {
    let nh = g.hidden.len();
    if vars.len() > MAX_TABLE_VARS {
        return Err(Invalid::new(
            format!("{field}.known_vars"),
            format!("more than {MAX_TABLE_VARS} variables"),
        ));
    }
    for (k, &v) in vars.iter().enumerate() {
        check::index(
            || format!("{field}.known_vars[{k}]"),
            v,
            nh,
            "hidden variable",
        )?;
    }
    if feasible.len() != 1 << vars.len() || feasible.bytes().any(|b| b != b'0' && b != b'1') {
        return Err(Invalid::new(
            format!("{field}.feasible"),
            format!(
                "a table over {} variables is {} characters of 0 and 1",
                vars.len(),
                1usize << vars.len()
            ),
        ));
    }
    for (k, &(v, _)) in fixed.iter().enumerate() {
        check::index(|| format!("{field}.fixed[{k}]"), v, nh, "hidden variable")?;
    }
    Ok(())
}

impl PolicyFile {
    pub fn from_json(text: &str) -> Result<PolicyFile, PolicyError> {
        if let Some((format, version)) = input::header(text) {
            if format.as_deref() != Some(FORMAT) {
                return Err(PolicyError::NotAPolicy);
            }
            if version != u64::from(VERSION) {
                return Err(PolicyError::Version { found: version });
            }
        }
        let p: PolicyFile = input::json(text).map_err(PolicyError::Json)?;
        p.graph.validate().map_err(|e| Invalid {
            field: format!("graph.{}", e.field),
            problem: e.problem,
        })?;
        p.validate()?;
        Ok(p)
    }

    /// A policy file and its text (a journal fingerprints the text): read (at most
    /// [`MAX_INPUT_BYTES`](crate::model::limits::MAX_INPUT_BYTES)), decoded and validated;
    /// errors name the file.
    pub fn load(path: &Path) -> Result<(PolicyFile, String), FileError<LoadError<PolicyError>>> {
        let named = |error| FileError {
            path: path.to_path_buf(),
            error,
        };
        let text = input::read_text(path).map_err(|e| named(LoadError::Read(e)))?;
        let file = PolicyFile::from_json(&text).map_err(|e| named(LoadError::Format(e)))?;
        Ok((file, text))
    }

    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).unwrap_or_default();
        s.push('\n');
        s
    }

    /// What the executor relies on beyond a sound graph, each finding naming its field.
    pub fn validate(&self) -> Result<(), Invalid> {
        let g = &self.graph;
        let (ns, na, nh) = (g.states.len(), g.actions.len(), g.hidden.len());
        if self.priors.len() != nh {
            return Err(Invalid::new(
                "priors",
                format!(
                    "{} priors, but the graph has {nh} hidden variables",
                    self.priors.len()
                ),
            ));
        }
        for (v, &p) in self.priors.iter().enumerate() {
            check::probability(|| format!("priors[{v}]"), p)?;
        }
        let e = &self.evaluation;
        for (name, x) in [
            ("total_reward", e.total_reward),
            ("value", e.value),
            ("expected_time", e.expected_time),
            ("std_time", e.std_time),
        ] {
            check::finite(|| format!("evaluation.{name}"), x, MAX_MAGNITUDE)?;
        }
        check::probability(
            || "evaluation.success_probability".into(),
            e.success_probability,
        )?;
        for (name, x) in [("lower", self.lower), ("upper", self.upper)] {
            if let Some(x) = x {
                check::finite(|| name.into(), x, MAX_MAGNITUDE)?;
            }
        }
        check::finite(|| "solve_ms".into(), self.solve_ms, MAX_MAGNITUDE)?;
        match &self.rule {
            Rule::Deterministic => {}
            Rule::Exact {
                decisions,
                branches,
                error_bound,
                search,
            } => {
                check::finite(|| "rule.error_bound".into(), *error_bound, MAX_MAGNITUDE)?;
                if let Some(s) = search {
                    check::finite(|| "rule.search.upper".into(), s.upper, MAX_MAGNITUDE)?;
                    if s.upper < self.evaluation.total_reward - 1e-6 * (1.0 + s.upper.abs()) {
                        return Err(Invalid::new(
                            "rule.search.upper",
                            format!(
                                "upper bound {} is below the policy's own total reward {}",
                                s.upper, self.evaluation.total_reward
                            ),
                        ));
                    }
                }
                for (i, b) in branches.iter().enumerate() {
                    if b.readings.len() != g.observers.direct.len() {
                        return Err(Invalid::new(
                            format!("rule.branches[{i}].readings"),
                            format!(
                                "{} readings, but the graph has {} start readings",
                                b.readings.len(),
                                g.observers.direct.len()
                            ),
                        ));
                    }
                    check::probability(
                        || format!("rule.branches[{i}].probability"),
                        b.probability,
                    )?;
                }
                for (i, d) in decisions.iter().enumerate() {
                    let field = |f: &str| format!("rule.decisions[{i}].{f}");
                    check::index(|| field("state"), d.state, ns, "state")?;
                    check::index(|| field("branch"), d.branch, branches.len(), "branch")?;
                    if let Some(a) = d.action {
                        check::index(|| field("action"), a, na, "action")?;
                        if g.actions[a].state != d.state {
                            return Err(Invalid::new(
                                field("action"),
                                format!("action {a} is not one of state {}'s", d.state),
                            ));
                        }
                    }
                    check_knowledge(
                        &format!("rule.decisions[{i}]"),
                        g,
                        &d.known_vars,
                        &d.feasible,
                        &d.fixed,
                    )?;
                    for (k, &p) in d.twin_priors.iter().enumerate() {
                        check::probability(|| format!("rule.decisions[{i}].twin_priors[{k}]"), p)?;
                    }
                    if !d.marginals.is_empty() && d.marginals.len() != g.hidden.len() {
                        return Err(Invalid::new(
                            field("marginals"),
                            format!(
                                "{} marginals, but the graph has {} hidden variables",
                                d.marginals.len(),
                                g.hidden.len()
                            ),
                        ));
                    }
                    for (k, &p) in d.marginals.iter().enumerate() {
                        check::probability(|| format!("rule.decisions[{i}].marginals[{k}]"), p)?;
                    }
                }
            }
            Rule::ExpectationQlearning { rows, .. } => {
                for (i, r) in rows.iter().enumerate() {
                    check::index(|| format!("rule.rows[{i}].state"), r.state, ns, "state")?;
                    check_row(g, i, r.state, &r.actions)?;
                }
            }
            Rule::Qlearning { rows, .. } => {
                for (i, r) in rows.iter().enumerate() {
                    check::index(|| format!("rule.rows[{i}].state"), r.state, ns, "state")?;
                    check_knowledge(
                        &format!("rule.rows[{i}]"),
                        g,
                        &r.known_vars,
                        &r.feasible,
                        &r.fixed,
                    )?;
                    for (j, &(a, q, _)) in r.actions.iter().enumerate() {
                        let field = || format!("rule.rows[{i}].actions[{j}]");
                        check::index(field, a, na, "action")?;
                        if g.actions[a].state != r.state {
                            return Err(Invalid::new(
                                field(),
                                format!("action {a} is not one of state {}'s", r.state),
                            ));
                        }
                        check::finite(field, q, MAX_MAGNITUDE)?;
                    }
                }
            }
            Rule::Pbvi {
                discount,
                actions,
                alphas,
            } => {
                let flat = flat_states(*discount, ns, nh)?;
                for (i, a) in alphas.iter().enumerate() {
                    check::index(
                        || format!("rule.alphas[{i}].action"),
                        a.action,
                        actions.len(),
                        "action",
                    )?;
                    if a.vector.len() != flat {
                        return Err(Invalid::new(
                            format!("rule.alphas[{i}].vector"),
                            format!(
                                "{} entries, but the flat model has {flat} states",
                                a.vector.len()
                            ),
                        ));
                    }
                    for (k, &x) in a.vector.iter().enumerate() {
                        check::finite(
                            || format!("rule.alphas[{i}].vector[{k}]"),
                            x,
                            MAX_MAGNITUDE,
                        )?;
                    }
                }
            }
            Rule::Sarsop {
                discount,
                actions,
                floor,
                alphas,
                ..
            } => {
                flat_states(*discount, ns, nh)?;
                check::finite(|| "rule.floor".into(), *floor, MAX_MAGNITUDE)?;
                for (i, a) in alphas.iter().enumerate() {
                    check_state_alpha(i, a, actions.len(), ns, 1 << nh)?;
                }
            }
        }
        Ok(())
    }

    /// Prepares the stored rule for fast lookups.
    pub fn executor(&self) -> Executor<'_> {
        let g = &self.graph;
        let mut exact = BTreeMap::new();
        let mut graded: Graded<'_> = BTreeMap::new();
        let mut q = BTreeMap::new();
        let mut flat_keys = BTreeMap::new();
        let mut expectation = ExpectationPolicy::default();
        match &self.rule {
            Rule::Exact { decisions, .. } => {
                for d in decisions {
                    if !d.marginals.is_empty() {
                        graded
                            .entry((d.branch, d.state))
                            .or_default()
                            .push((&d.marginals, d.action));
                        continue;
                    }
                    let twin = d.twin_priors.iter().map(|p| p.to_bits()).collect();
                    exact.insert(
                        (
                            d.branch,
                            d.state,
                            knowledge_of(&d.known_vars, &d.feasible, &d.fixed),
                            twin,
                        ),
                        d.action,
                    );
                }
            }
            Rule::Qlearning { rows, .. } => {
                for r in rows {
                    q.insert(
                        (r.state, knowledge_of(&r.known_vars, &r.feasible, &r.fixed)),
                        r.actions.clone(),
                    );
                }
            }
            Rule::ExpectationQlearning { rows, .. } => {
                expectation = ExpectationPolicy::new(
                    g,
                    rows.iter().map(|r| (r.state, r.actions.clone())).collect(),
                );
            }
            Rule::Pbvi { .. } | Rule::Sarsop { .. } => {
                for a in &g.actions {
                    flat_keys
                        .entry(flat_label(g, a))
                        .or_insert(ActionKey::of(a));
                }
            }
            Rule::Deterministic => {}
        }
        Executor {
            file: self,
            exact,
            graded,
            q: QPolicy {
                q,
                evaluation: Evaluation::default(),
            },
            expectation,
            flat_keys,
            misses: std::sync::atomic::AtomicUsize::new(0),
            twins: Twins::of(g),
        }
    }
}

/// What has happened so far in one disassembly, as the policies need it.
#[derive(Clone, Debug, PartialEq)]
pub struct Progress {
    /// The exact Bayesian belief.
    pub belief: Belief,
    /// The assignments consistent with every outcome seen (ignoring priors): the key
    /// under which the exact and learnt policies stored their choices.
    pub knowledge: Knowledge,
    /// The start readings, one per direct-state observer, once taken.
    pub readings: Vec<Option<bool>>,
    pub steps: usize,
    /// Part label -> physical part: graphs compiled with symmetry rename twin parts as
    /// they go; the cell is always told the physical part.
    pub labels: Vec<usize>,
    /// The priors after the start readings, in the current naming: what the exact
    /// planner's decisions are keyed by.
    pub priors: Vec<f64>,
}

impl Progress {
    pub fn new(p: &PolicyFile) -> Progress {
        Progress {
            belief: Belief::new(&p.graph, &p.priors),
            knowledge: Knowledge::default(),
            readings: vec![None; p.graph.observers.direct.len()],
            steps: 0,
            labels: (0..p.graph.parts.len()).collect(),
            priors: p.priors.clone(),
        }
    }

    /// The physical part an action's part label names now.
    pub fn physical(&self, label: usize) -> usize {
        self.labels.get(label).copied().unwrap_or(label)
    }

    /// What the ideal start readings established: (variable, value).
    pub fn facts(&self, g: &Graph) -> Vec<(usize, bool)> {
        g.observers
            .direct
            .iter()
            .zip(&self.readings)
            .filter(|(r, _)| r.is_ideal())
            .filter_map(|(r, said)| said.map(|x| (r.variable, x)))
            .collect()
    }

    /// The graph state the policies act on: the only one with ideal feedback, the
    /// likeliest one with noisy feedback.
    pub fn state(&self) -> Option<usize> {
        self.belief.likeliest_state()
    }
}

/// Exact decisions on tools that fail at random, per (branch, graph state): each belief's
/// marginals and its action.
type Graded<'p> = BTreeMap<(usize, usize), Vec<(&'p [f64], Option<usize>)>>;

/// A policy file ready to answer "what next?".
pub struct Executor<'p> {
    pub file: &'p PolicyFile,
    exact: BTreeMap<(usize, usize, Knowledge, Vec<u64>), Option<usize>>,
    /// Exact decisions on tools that fail at random, per (branch, state): each belief's
    /// marginals and its action.
    graded: Graded<'p>,
    twins: Twins,
    q: QPolicy,
    expectation: ExpectationPolicy,
    flat_keys: BTreeMap<String, ActionKey>,
    /// Beliefs the exact rule had no decision for (the baseline decided instead).
    pub misses: std::sync::atomic::AtomicUsize,
}

impl Executor<'_> {
    fn graph(&self) -> &Graph {
        &self.file.graph
    }

    /// The next action, `None` when the episode is over (a terminal state).
    pub fn act(&self, progress: &Progress) -> Option<ActionKey> {
        let g = self.graph();
        let s = progress.state()?;
        if g.states[s].terminal.is_some() {
            return None;
        }
        let give_up = g.states[s]
            .actions
            .iter()
            .map(|&a| &g.actions[a])
            .find(|a| a.kind == ActionKind::GiveUp)
            .map(ActionKey::of);
        if progress.steps >= step_limit(g.parts.len()) {
            return give_up;
        }
        if let Rule::Sarsop {
            alphas,
            actions,
            floor,
            ..
        } = &self.file.rule
        {
            // The flat model's action is a label, which the likeliest state need not offer:
            // with a noisy sensor the robot may be unsure a part came off, and an attempt
            // at a part that is gone takes its time and finds it so, in the flat model as
            // in the cell.
            let b = self.state_belief(progress);
            let best = alphas.iter().map(|a| (a, a.value(&b, *floor))).fold(
                None,
                |best: Option<(&StateAlpha, f64)>, (a, v)| match best {
                    Some((_, bv)) if bv >= v => best,
                    _ => Some((a, v)),
                },
            );
            return best
                .and_then(|(a, _)| self.flat_keys.get(&actions[a.action]).copied())
                .or(give_up);
        }
        let chosen = match &self.file.rule {
            Rule::Deterministic => self.replan(s, progress),
            Rule::Exact { branches, .. } => {
                let readings: Vec<bool> = progress
                    .readings
                    .iter()
                    .map(|r| r.unwrap_or(false))
                    .collect();
                let branch = branches.iter().position(|b| b.readings == readings);
                let key = progress.knowledge.pruned(&progress.priors).relevant(g, s);
                let twin = self.twins.prior_key(&progress.priors);
                let found = if self.graded.is_empty() {
                    branch.and_then(|b| self.exact.get(&(b, s, key, twin)))
                } else {
                    branch.and_then(|b| self.nearest(b, s, progress))
                };
                match found {
                    Some(a) => *a,
                    // Outside the solved beliefs (a report the model deemed impossible):
                    // fall back on the baseline rather than stop.
                    None => {
                        self.misses
                            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        self.replan(s, progress)
                    }
                }
            }
            Rule::ExpectationQlearning { .. } => {
                let k = progress.knowledge.with_facts(&progress.facts(g));
                self.expectation.act(g, s, &k, &progress.priors)
            }
            Rule::Qlearning { .. } => {
                let k = progress
                    .knowledge
                    .with_facts(&progress.facts(g))
                    .relevant(g, s);
                self.q.act(g, s, &k)
            }
            Rule::Pbvi {
                alphas, actions, ..
            } => {
                let b = self.flat_belief(progress);
                alphas
                    .iter()
                    .max_by(|x, y| dot(&x.vector, &b).total_cmp(&dot(&y.vector, &b)))
                    .and_then(|a| self.flat_keys.get(&actions[a.action]))
                    .and_then(|k| k.find(g, s))
                    .map(|a| a.id)
            }
            // Chosen above.
            Rule::Sarsop { .. } => None,
        };
        chosen.map(|a| ActionKey::of(&g.actions[a])).or(give_up)
    }

    /// The decision, among an exact policy's beliefs in graph state `s` of branch `b`, whose
    /// marginals are nearest the runtime's belief (over the variables of parts still
    /// present: the planner forgets the others); `None` when none is within 1e-6, a belief
    /// the planner did not reach. The planner's beliefs differ from the runtime's exact
    /// Bayesian one only by rounding, or by a posterior below `limits::CERTAIN_BELOW` it
    /// took as settled.
    fn nearest(&self, b: usize, s: usize, progress: &Progress) -> Option<&Option<usize>> {
        let g = self.graph();
        let removed = &g.states[s].removed;
        let present: Vec<usize> = (0..g.hidden.len())
            .filter(|&v| {
                let h = &g.hidden[v];
                !removed.contains(&h.part) && !h.with.is_some_and(|w| removed.contains(&w))
            })
            .collect();
        let ours: Vec<f64> = present
            .iter()
            .map(|&v| progress.belief.marginal(v))
            .collect();
        let distance = |m: &[f64]| {
            present
                .iter()
                .zip(&ours)
                .map(|(&v, x)| (m[v] - x).abs())
                .fold(0.0, f64::max)
        };
        self.graded
            .get(&(b, s))?
            .iter()
            .map(|(m, a)| (distance(m), a))
            .filter(|(d, _)| *d <= 1e-6)
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .map(|(_, a)| a)
    }

    /// The deterministic baseline's choice: the cheapest plan under the most nominal
    /// assignment consistent with what was seen, ideal readings taken as facts.
    fn replan(&self, s: usize, progress: &Progress) -> Option<usize> {
        let g = self.graph();
        let n = g.hidden.len();
        let assumed = progress
            .knowledge
            .with_facts(&progress.facts(g))
            .most_nominal(n)
            .unwrap_or_else(|| vec![false; n]);
        plan(g, s, &assumed)
    }

    /// The belief per graph state with mass: the flat weights of its hidden assignments.
    fn state_belief(&self, progress: &Progress) -> Vec<(usize, Vec<f64>)> {
        let n = self.graph().hidden.len();
        progress
            .belief
            .mass
            .keys()
            .filter_map(|&s| progress.belief.flat(s, n).map(|w| (s, w)))
            .collect()
    }

    fn flat_belief(&self, progress: &Progress) -> Vec<f64> {
        let g = self.graph();
        let n = g.hidden.len();
        let mut out = vec![0.0; g.states.len() << n];
        for &s in progress.belief.mass.keys() {
            if let Some(w) = progress.belief.flat(s, n) {
                out[s << n..(s + 1) << n].copy_from_slice(&w);
            }
        }
        out
    }

    /// Records that `action` was done and `z` reported: the belief by Bayes' rule, the
    /// knowledge by consistency with the outcome (in the likeliest state).
    pub fn advance(
        &self,
        progress: &mut Progress,
        action: ActionKey,
        z: Observation,
    ) -> Result<(), BeliefError> {
        let g = self.graph();
        let s = progress.state();
        progress.belief.update(g, action, z)?;
        if let Some(a) = s.and_then(|s| action.find(g, s))
            && let Some(kk) = progress.knowledge.extended(&Knowledge::action_vars(a))
        {
            let n = g.hidden.len();
            let seen: Vec<&Outcome> = a
                .outcomes
                .iter()
                .filter(|o| z.likelihood(g, a.kind, o.result) > 0.0)
                .collect();
            let mut learnt = kk.restricted(n, |h| seen.iter().any(|o| o.probability(h) > 0.0));
            // Symmetric graphs: keep tables small (twins come by the dozen) and follow
            // the renaming of the outcome that happened.
            if let ([o], false) = (seen.as_slice(), g.symmetry.is_empty()) {
                if !o.relabel.is_identity() {
                    learnt = learnt.permuted(&o.relabel.var_map(n));
                    let map = o.relabel.part_map(g.parts.len());
                    let mut labels = progress.labels.clone();
                    for (l, &to) in map.iter().enumerate() {
                        labels[to] = progress.labels[l];
                    }
                    progress.labels = labels;
                    progress.priors = permute_priors(&progress.priors, &o.relabel.var_map(n));
                }
                learnt = learnt.relevant(g, o.next);
            }
            progress.knowledge = learnt;
        }
        progress.steps += 1;
        Ok(())
    }

    /// Takes the start reading of direct-state observer r.
    pub fn read(&self, progress: &mut Progress, r: usize, said: bool) -> Result<(), BeliefError> {
        progress.belief.read(self.graph(), r, said)?;
        if let Some(x) = progress.readings.get_mut(r) {
            *x = Some(said);
        }
        if let Some(d) = self.graph().observers.direct.get(r) {
            progress.priors[d.variable] = progress.belief.marginal(d.variable);
        }
        Ok(())
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
