//! Cassandra's `.pomdp` text format (pomdp.org; classic models in tests/fixtures/pomdp): a
//! reader for the models solvers are validated on, and a writer that flattens a dsm graph
//! for established solvers (SARSOP, pomdp-solve, POMDPs.jl, pomdp_py).

use crate::model::graph::LoadError;
use crate::model::graph::{Action, ActionKind, ActionResult, Graph};
use crate::model::input::FileError;
use crate::model::key::ActionKey;
use crate::model::limits::{
    MAX_FLAT_STATES, MAX_FLAT_VARS, MAX_MAGNITUDE, MAX_POMDP_ACTIONS, MAX_POMDP_ENTRIES,
    MAX_POMDP_OBSERVATIONS, MAX_POMDP_STATES,
};
use crate::model::observation::Observation;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// A flat POMDP. Transitions and rewards are sparse per (action, state).
#[derive(Clone, Debug, PartialEq)]
pub struct Pomdp {
    pub discount: f64,
    pub states: Vec<String>,
    pub actions: Vec<String>,
    pub observations: Vec<String>,
    pub start: Vec<f64>,
    /// t[a][s]: s' -> probability.
    pub t: Vec<Vec<BTreeMap<usize, f64>>>,
    /// o[a][s']: probability of each observation (conditioned on the end state).
    pub o: Vec<Vec<Vec<f64>>>,
    /// r[a][s]: s' -> reward per observation.
    pub r: Vec<Vec<BTreeMap<usize, Vec<f64>>>>,
}

impl Pomdp {
    /// The expected immediate reward R(s, a) = sum_s' T sum_o O R, as solvers compute it.
    pub fn reward(&self, a: usize, s: usize) -> f64 {
        self.t[a][s]
            .iter()
            .map(|(&s2, &p)| {
                let rs = self.r[a][s].get(&s2);
                let e: f64 = rs.map_or(0.0, |r| {
                    r.iter().zip(&self.o[a][s2]).map(|(r, o)| r * o).sum()
                });
                p * e
            })
            .sum()
    }

    /// Rows of T and O and the start distribution must each sum to 1.
    pub fn validate(&self) -> Result<(), PomdpError> {
        let close = |x: f64| (x - 1.0).abs() <= 1e-5;
        let probability = |x: &f64| (0.0..=1.0).contains(x);
        if !close(self.start.iter().sum()) || !self.start.iter().all(probability) {
            return Err(PomdpError::Start);
        }
        for a in 0..self.actions.len() {
            for s in 0..self.states.len() {
                let row = |matrix| PomdpError::Row {
                    matrix,
                    action: self.actions[a].clone(),
                    state: self.states[s].clone(),
                };
                let t = &self.t[a][s];
                if !close(t.values().sum()) || !t.values().all(probability) {
                    return Err(row('T'));
                }
                let o = &self.o[a][s];
                if !self.observations.is_empty()
                    && (!close(o.iter().sum()) || !o.iter().all(probability))
                {
                    return Err(row('O'));
                }
            }
        }
        if !(0.0..=1.0).contains(&self.discount) {
            return Err(PomdpError::Discount(self.discount));
        }
        Ok(())
    }

    /// The model in the .pomdp text format: `values: reward`, every entry explicit; rewards
    /// that do not depend on the next state or the observation as `R: a : s : * : * r`.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "# written by dsm\ndiscount: {}\nvalues: reward",
            self.discount
        );
        let _ = writeln!(out, "states: {}", self.states.join(" "));
        let _ = writeln!(out, "actions: {}", self.actions.join(" "));
        let _ = writeln!(out, "observations: {}", self.observations.join(" "));
        let start: Vec<String> = self.start.iter().map(|p| num(*p)).collect();
        let _ = writeln!(out, "start: {}\n", start.join(" "));
        // Each table is written as a default and its exceptions, which the format reads in
        // order, later entries replacing earlier ones: most (action, state) pairs of a
        // flattened graph are actions the state does not offer, a self-loop with one
        // reward and one observation.
        // Entries name actions and states by their position in the lists above (the format
        // allows either): a flattened graph has tens of thousands of entries, and names
        // would make most of the file.
        for a in 0..self.actions.len() {
            self.write_t(&mut out, a);
        }
        for a in 0..self.actions.len() {
            self.write_o(&mut out, a);
        }
        for a in 0..self.actions.len() {
            self.write_r(&mut out, a);
        }
        out
    }

    /// `T` of action `a`: `identity` first where most states loop, then each other row
    /// (a loop's 1 replaced by 0 where the row leaves the state).
    fn write_t(&self, out: &mut String, a: usize) {
        let looping =
            |s: usize, row: &BTreeMap<usize, f64>| row.len() == 1 && row.get(&s) == Some(&1.0);
        let loops = self.t[a]
            .iter()
            .enumerate()
            .filter(|(s, r)| looping(*s, r))
            .count();
        let identity = loops * 2 > self.states.len();
        if identity {
            let _ = writeln!(out, "T: {a}\nidentity");
        }
        for (s, row) in self.t[a].iter().enumerate() {
            if identity && looping(s, row) {
                continue;
            }
            if identity && !row.contains_key(&s) {
                let _ = writeln!(out, "T: {a} : {} : {} 0", s, s);
            }
            for (s2, p) in row {
                let _ = writeln!(out, "T: {a} : {} : {} {}", s, s2, num(*p));
            }
        }
    }

    /// `O` of action `a`: its most common row for every end state, then the others.
    fn write_o(&self, out: &mut String, a: usize) {
        let text = |row: &[f64]| row.iter().map(|p| num(*p)).collect::<Vec<_>>().join(" ");
        let rows: Vec<String> = self.o[a].iter().map(|r| text(r)).collect();
        let default = most_common(&rows);
        if let Some(d) = &default {
            let _ = writeln!(out, "O: {a} : * {d}");
        }
        for (s2, row) in rows.iter().enumerate() {
            if Some(row) != default.as_ref() {
                let _ = writeln!(out, "O: {a} : {} {row}", s2);
            }
        }
    }

    /// `R` of action `a`. The same reward for every next state and observation is written
    /// once, as `R: a : s : * : * r`, which solvers store per (a, s) (SARSOP's stock parser
    /// builds a dense row for each `R: a : s : s' : *` line); the most common such reward
    /// first for every state (`R: a : * : * : * r`) where it is not 0.
    fn write_r(&self, out: &mut String, a: usize) {
        let uniform = |row: &BTreeMap<usize, Vec<f64>>| -> Option<f64> {
            let mut all = row.values().flatten();
            match all.next() {
                None => Some(0.0),
                Some(&v) => all.all(|&x| x == v).then_some(v),
            }
        };
        // With one state the reader takes `R: a : s : * : *` per next state, not as R(s, a).
        let several = self.states.len() > 1;
        let values: Vec<Option<f64>> = self.r[a]
            .iter()
            .map(|row| uniform(row).filter(|_| several))
            .collect();
        let texts: Vec<String> = values.iter().flatten().map(|v| num(*v)).collect();
        let default = most_common(&texts).filter(|d| d != "0");
        if let Some(d) = &default {
            let _ = writeln!(out, "R: {a} : * : * : * {d}");
        }
        let base = default.as_deref().unwrap_or("0");
        for (s, row) in self.r[a].iter().enumerate() {
            if let Some(v) = values[s] {
                let v = num(v);
                if v != base {
                    let _ = writeln!(out, "R: {a} : {} : * : * {v}", s);
                }
                continue;
            }
            for (s2, rs) in row {
                if rs.iter().all(|x| *x == rs[0]) {
                    let _ = writeln!(out, "R: {a} : {} : {} : * {}", s, s2, num(rs[0]));
                } else {
                    let v: Vec<String> = rs.iter().map(|x| num(*x)).collect();
                    let _ = writeln!(out, "R: {a} : {} : {} {}", s, s2, v.join(" "));
                }
            }
        }
    }
}

/// The most frequent of `items` (the first of equally frequent ones); `None` when empty.
fn most_common(items: &[String]) -> Option<String> {
    let mut count: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    for (i, x) in items.iter().enumerate() {
        count.entry(x).or_insert((0, i)).0 += 1;
    }
    count
        .into_iter()
        .max_by(|a, b| a.1.0.cmp(&b.1.0).then(b.1.1.cmp(&a.1.1)))
        .map(|(x, _)| x.to_string())
}

/// Why a flat model is not a POMDP ([`Pomdp::validate`]).
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum PomdpError {
    #[error("the start distribution does not sum to 1")]
    Start,
    /// A row of `T` (over next states) or `O` (over observations) of this action, in this
    /// state (for `O`: the end state), does not sum to 1 or has an entry outside [0, 1].
    #[error(
        "{matrix} row of action {action} in state {state} does not sum to 1 (or has an entry outside [0, 1])"
    )]
    Row {
        matrix: char,
        action: String,
        state: String,
    },
    #[error("discount {0} is not in [0, 1]")]
    Discount(f64),
}

/// A number the format's grammar accepts (no leading '.', no bare exponent).
fn num(x: f64) -> String {
    let s = format!("{x}");
    if s == "-0" { "0".into() } else { s }
}

/// Why a graph cannot be flattened.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum ExportError {
    #[error("no scenario `{0}` in the graph")]
    UnknownScenario(String),
    #[error(
        "flattening {states} states over {hidden} hidden variables gives more than {MAX_FLAT_STATES} flat states; the .pomdp format has no factored states"
    )]
    TooLarge { hidden: usize, states: usize },
    #[error("discount {0} must lie in (0, 1): point-based solvers need gamma < 1")]
    Discount(f64),
    /// Compiled with symmetry: flat states would need the renamings unfolded.
    #[error("{SYMMETRIC}")]
    Symmetric,
}

/// Why a planner or export refuses a graph compiled with symmetry.
pub const SYMMETRIC: &str = "this graph was compiled with --symmetry (twin parts share states), which only the exact planner and the runtime follow; compile without --symmetry for the deterministic, Q-learning and point-based planners and the flat exports";

/// The observations of the flat model, in order (named with `-` for `_`): a flat model
/// has no `destroyed` report; destroying and giving up report `none` there.
const FLAT_OBSERVATIONS: [Observation; 4] = [
    Observation::Moved,
    Observation::NotMoved,
    Observation::Absent,
    Observation::None,
];

/// The flat model's name of an action, the same in every state: `remove-screw1-gripper`.
pub fn flat_label(g: &Graph, a: &Action) -> String {
    let part = a.part.map_or("", |p| g.parts[p].name.as_str());
    let tool = ActionKey::of(a).tool_name(g);
    match a.kind {
        ActionKind::Remove => format!("remove-{part}-{tool}"),
        ActionKind::Destroy => format!("destroy-{part}-{tool}"),
        ActionKind::GiveUp => "give-up".to_string(),
        ActionKind::Inspect => format!("inspect-{part}-{tool}"),
    }
}

/// Which flat states a flattening writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// Every (graph state, assignment of every hidden variable), node-major: flat state
    /// `node << m | h`, the layout the point-based planners' policies are executed in.
    Dense,
    /// Only the (graph state, assignment) pairs the start belief reaches under the
    /// scenario's priors: a variable at prior 0 or 1 is a constant, and a graph state an
    /// assignment cannot lead to is not written. What `export --format pomdp` writes.
    Reachable,
}

/// Flattens `g` under a scenario's priors: one flat state per (graph state, assignment of
/// every hidden variable). Goal and failure absorb with reward 0; an action not available
/// in a state loops with `invalid_reward` (well below any real plan). The initial
/// inspection (direct-state observers) is not part of the flat model: its start belief is
/// the prior. Observations: `moved`, `not-moved`, `absent` after an attempt, else `none`.
pub fn flatten(g: &Graph, scenario: Option<&str>, discount: f64) -> Result<Pomdp, ExportError> {
    flatten_as(g, scenario, discount, Layout::Dense)
}

/// The flat states of `layout`, as (graph state, assignment as a bit mask over all hidden
/// variables), in (state, mask) order; `None` past [`MAX_FLAT_STATES`].
fn flat_pairs(g: &Graph, priors: &[f64], layout: Layout) -> Option<Vec<(usize, usize)>> {
    let m = g.hidden.len();
    let h_count = 1usize << m;
    if layout == Layout::Dense {
        return Some(
            (0..g.states.len())
                .flat_map(|n| (0..h_count).map(move |h| (n, h)))
                .collect(),
        );
    }
    let free: Vec<usize> = (0..m)
        .filter(|&v| priors[v] > 0.0 && priors[v] < 1.0)
        .collect();
    let fixed: usize = (0..m).filter(|&v| priors[v] >= 1.0).map(|v| 1 << v).sum();
    let mut seen = std::collections::BTreeSet::new();
    let mut queue = std::collections::VecDeque::new();
    for k in 0..1usize << free.len() {
        let h = free
            .iter()
            .enumerate()
            .filter(|(b, _)| k >> b & 1 == 1)
            .fold(fixed, |h, (_, &v)| h | 1 << v);
        if seen.insert((g.start, h)) {
            queue.push_back((g.start, h));
        }
    }
    while let Some((n, h)) = queue.pop_front() {
        if seen.len() > MAX_FLAT_STATES {
            return None;
        }
        let hv: Vec<bool> = (0..m).map(|v| h >> v & 1 == 1).collect();
        for &a in &g.states[n].actions {
            for out in &g.actions[a].outcomes {
                if out.probability(&hv) > 0.0 && seen.insert((out.next, h)) {
                    queue.push_back((out.next, h));
                }
            }
        }
    }
    Some(seen.into_iter().collect())
}

/// [`flatten`] with the flat states of `layout`.
pub fn flatten_as(
    g: &Graph,
    scenario: Option<&str>,
    discount: f64,
    layout: Layout,
) -> Result<Pomdp, ExportError> {
    if !(discount > 0.0 && discount < 1.0) {
        return Err(ExportError::Discount(discount));
    }
    if g.has_relabels() {
        return Err(ExportError::Symmetric);
    }
    let priors = g
        .priors(scenario)
        .ok_or_else(|| ExportError::UnknownScenario(scenario.unwrap_or("").into()))?;
    let m = g.hidden.len();
    let too_large = ExportError::TooLarge {
        hidden: m,
        states: g.states.len(),
    };
    let flat = g
        .states
        .len()
        .saturating_mul(1usize.checked_shl(m as u32).unwrap_or(usize::MAX));
    if m > MAX_FLAT_VARS || (layout == Layout::Dense && flat > MAX_FLAT_STATES) {
        return Err(too_large);
    }
    let pairs = flat_pairs(g, &priors, layout).ok_or(too_large)?;
    // Dense pairs are node-major over every assignment: their index is arithmetic.
    let index: BTreeMap<(usize, usize), usize> = match layout {
        Layout::Dense => BTreeMap::new(),
        Layout::Reachable => pairs.iter().enumerate().map(|(i, &p)| (p, i)).collect(),
    };
    let idx = |node: usize, h: usize| match layout {
        Layout::Dense => Some(node << m | h),
        Layout::Reachable => index.get(&(node, h)).copied(),
    };
    let assignment = |h: usize| -> Vec<bool> { (0..m).map(|v| h >> v & 1 == 1).collect() };
    let states: Vec<String> = pairs.iter().map(|(n, h)| format!("s{n}h{h}")).collect();
    // Distinct action labels across states, in first-seen order.
    let mut labels: Vec<String> = vec![];
    let label = |a: &Action| flat_label(g, a);
    for a in &g.actions {
        let l = label(a);
        if !labels.contains(&l) {
            labels.push(l);
        }
    }
    // Inspections add their two reports.
    let mut flat_observations = FLAT_OBSERVATIONS.to_vec();
    if !g.observers.inspections.is_empty() {
        flat_observations.extend([Observation::Detected, Observation::Clear]);
    }
    let nz = flat_observations.len();
    let observations: Vec<String> = flat_observations
        .iter()
        .map(|z| z.name().replace('_', "-"))
        .collect();
    let worst = g
        .actions
        .iter()
        .flat_map(|a| a.outcomes.iter().map(|o| o.reward.abs()))
        .fold(g.failure_penalty, f64::max);
    let invalid_reward = -10.0 * (worst + 1.0);
    // An action the state does not offer. With ideal feedback the graph state is known and
    // such an action is a mistake: a loop well below any real plan. With a noisy (or no)
    // feedback observer the robot may believe a part is still there: the attempt then takes
    // its time and finds the part gone or blocked, as the runtime executes it
    // (`simulate`), so that the flat model does not fear a retry more than giving up.
    let believable = !g.observers.feedback.as_ref().is_some_and(|f| f.is_ideal());
    let attempt_time: BTreeMap<String, f64> =
        g.actions.iter().map(|a| (label(a), a.time_s)).collect();
    let attempt_reward = |l: &str| match attempt_time.get(l) {
        Some(&t) if believable => -t,
        _ => invalid_reward,
    };
    let na = labels.len();
    let ns = states.len();
    let mut t = vec![vec![BTreeMap::new(); ns]; na];
    let mut r = vec![vec![BTreeMap::new(); ns]; na];
    let mut o = vec![vec![vec![0.0; nz]; ns]; na];
    for (s, &(n, h)) in pairs.iter().enumerate() {
        let state = &g.states[n];
        let available: BTreeMap<String, &Action> = state
            .actions
            .iter()
            .map(|&a| (label(&g.actions[a]), &g.actions[a]))
            .collect();
        let hv = assignment(h);
        for (ai, l) in labels.iter().enumerate() {
            match (state.terminal, available.get(l)) {
                (None, Some(action)) => {
                    // Rewards never depend on the observation: the expected reward
                    // R(s, a) is what a solver needs, the same for every next state.
                    let mut expected = 0.0;
                    for out in &action.outcomes {
                        let p = out.probability(&hv);
                        // Every pair an outcome reaches is a flat state (`flat_pairs`).
                        if let Some(s2) = idx(out.next, h).filter(|_| p > 0.0) {
                            *t[ai][s].entry(s2).or_insert(0.0) += p;
                            expected += p * out.reward;
                        }
                    }
                    for &s2 in t[ai][s].keys() {
                        r[ai][s].insert(s2, vec![expected; nz]);
                    }
                }
                (None, None) => {
                    t[ai][s].insert(s, 1.0);
                    r[ai][s].insert(s, vec![attempt_reward(l); nz]);
                }
                (Some(_), _) => {
                    t[ai][s].insert(s, 1.0);
                }
            }
        }
    }
    // Observations, from the end state: did the attempted part leave? An inspection's
    // report depends on the hidden assignment, which the end state holds.
    for (ai, l) in labels.iter().enumerate() {
        let sample = g.actions.iter().find(|a| &label(a) == l);
        for (s2, &(n, h)) in pairs.iter().enumerate() {
            let state = &g.states[n];
            let row = &mut o[ai][s2];
            if let Some(a) = sample.filter(|a| a.kind == ActionKind::Inspect) {
                let part = a.part.unwrap_or(0);
                let gone = state.terminal.is_some() || state.removed.contains(&part);
                for out in a.outcomes.iter().filter(|_| !gone) {
                    let z = out.result;
                    let at = flat_observations
                        .iter()
                        .position(|&x| x.likelihood(g, a.kind, z) > 0.0);
                    if let Some(at) = at {
                        row[at] += out.probability(&assignment(h));
                    }
                }
                if gone || row.iter().sum::<f64>() <= 0.0 {
                    row.iter_mut().for_each(|x| *x = 0.0);
                    row[2] = 1.0;
                }
                continue;
            }
            let Some(a) = sample.filter(|a| a.kind == ActionKind::Remove) else {
                row[3] = 1.0;
                continue;
            };
            let part = a.part.unwrap_or(0);
            let gone = state.terminal.is_some() || state.removed.contains(&part);
            let absent = g
                .hidden
                .iter()
                .enumerate()
                .any(|(v, x)| x.kind == "missing" && x.part == part && h >> v & 1 == 1);
            let result = match (gone, absent) {
                (true, true) => ActionResult::Absent,
                (true, false) => ActionResult::Moved,
                (false, _) => ActionResult::NotMoved,
            };
            for (x, z) in row.iter_mut().zip(flat_observations.iter().copied()) {
                *x = z.likelihood(g, a.kind, result);
            }
        }
    }
    let mut start = vec![0.0; ns];
    for (s, &(n, h)) in pairs.iter().enumerate() {
        if n != g.start {
            continue;
        }
        start[s] = (0..m)
            .map(|v| {
                if h >> v & 1 == 1 {
                    priors[v]
                } else {
                    1.0 - priors[v]
                }
            })
            .product();
    }
    Ok(Pomdp {
        discount,
        states,
        actions: labels,
        observations,
        start,
        t,
        o,
        r,
    })
}

/// Why a .pomdp text was refused: the line and what was wrong.
#[derive(Debug, PartialEq, thiserror::Error)]
#[error("line {line}: {kind}")]
pub struct ParseError {
    /// 1-based; 0 for a model that parsed but is not a POMDP.
    pub line: usize,
    pub kind: ParseErrorKind,
}

/// What was wrong on a line of a .pomdp text.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum ParseErrorKind {
    #[error("unexpected end of file")]
    UnexpectedEnd,
    #[error("expected `{expected}`, found `{found}`")]
    Expected { expected: String, found: String },
    #[error("`{0}` is beyond +-{MAX_MAGNITUDE:e}: sums of rewards would not stay finite")]
    TooLargeNumber(String),
    #[error(
        "{states} states x {actions} actions would take about {mib} MiB to read and solve, above the limit of {limit_mib} MiB (`dsmc solve --memory`)"
    )]
    TooMuchMemory {
        states: usize,
        actions: usize,
        mib: usize,
        limit_mib: usize,
    },
    #[error("`{0}` is not a number")]
    NotANumber(String),
    #[error("expected a number, found `{0}`")]
    ExpectedNumber(String),
    #[error("`values:` takes reward or cost, not `{0}`")]
    Values(String),
    /// A state, action or observation (`what`) the preamble did not declare.
    #[error("unknown {what} `{name}`")]
    Unknown { what: &'static str, name: String },
    #[error("the preamble must declare states and actions")]
    NoStatesOrActions,
    /// The preamble declares more states, actions or observations (`what`), or tables of
    /// more entries, than [`PomdpLimits`] allow: refused before anything is allocated.
    #[error("{declared} {what}, more than the limit of {limit}")]
    TooLarge {
        what: &'static str,
        declared: usize,
        limit: usize,
    },
    #[error("`{0}` is not a count")]
    NotACount(String),
    #[error("an `O:` entry, but the preamble declares no observations")]
    NoObservations,
    #[error("unexpected `{0}`: expected start, T, O or R")]
    Unexpected(String),
    /// The entries parsed, but the model is not a POMDP.
    #[error("{0}")]
    Invalid(#[from] PomdpError),
}

#[derive(Clone, Debug, PartialEq)]
struct Tok {
    text: String,
    line: usize,
}

fn tokenize(text: &str) -> Vec<Tok> {
    let mut out = vec![];
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("");
        let mut word = String::new();
        let flush = |word: &mut String, out: &mut Vec<Tok>| {
            if !word.is_empty() {
                out.push(Tok {
                    text: std::mem::take(word),
                    line: n + 1,
                });
            }
        };
        for c in line.chars() {
            if c.is_whitespace() {
                flush(&mut word, &mut out);
            } else if c == ':' || c == '*' {
                flush(&mut word, &mut out);
                out.push(Tok {
                    text: c.to_string(),
                    line: n + 1,
                });
            } else {
                word.push(c);
            }
        }
        flush(&mut word, &mut out);
    }
    out
}

struct Parser {
    toks: Vec<Tok>,
    pos: usize,
}

impl Parser {
    fn peek(&self) -> Option<&str> {
        self.toks.get(self.pos).map(|t| t.text.as_str())
    }
    fn line(&self) -> usize {
        self.toks
            .get(self.pos)
            .or(self.toks.last())
            .map_or(0, |t| t.line)
    }
    fn err<T>(&self, kind: ParseErrorKind) -> Result<T, ParseError> {
        Err(ParseError {
            line: self.line(),
            kind,
        })
    }
    fn next(&mut self) -> Result<String, ParseError> {
        match self.toks.get(self.pos) {
            Some(t) => {
                self.pos += 1;
                Ok(t.text.clone())
            }
            None => self.err(ParseErrorKind::UnexpectedEnd),
        }
    }
    fn expect(&mut self, s: &str) -> Result<(), ParseError> {
        let t = self.next()?;
        if t == s {
            Ok(())
        } else {
            Err(ParseError {
                line: self.toks[self.pos - 1].line,
                kind: ParseErrorKind::Expected {
                    expected: s.into(),
                    found: t,
                },
            })
        }
    }
    fn is_number(s: &str) -> bool {
        let s = s.strip_prefix(['+', '-']).unwrap_or(s);
        s.chars().next().is_some_and(|c| c.is_ascii_digit()) && s.parse::<f64>().is_ok()
    }
    fn number(&mut self) -> Result<f64, ParseError> {
        let t = self.next()?;
        if Self::is_number(&t) {
            match t.parse::<f64>() {
                Ok(x) if x.abs() <= MAX_MAGNITUDE => Ok(x),
                // Past this a reward summed over a plan, or times a probability, is no
                // longer a finite number: values would print as null.
                Ok(x) if x.is_finite() => Err(ParseError {
                    line: self.toks[self.pos - 1].line,
                    kind: ParseErrorKind::TooLargeNumber(t),
                }),
                _ => Err(ParseError {
                    line: self.toks[self.pos - 1].line,
                    kind: ParseErrorKind::NotANumber(t),
                }),
            }
        } else {
            Err(ParseError {
                line: self.toks[self.pos - 1].line,
                kind: ParseErrorKind::ExpectedNumber(t),
            })
        }
    }
    fn numbers(&mut self, n: usize) -> Result<Vec<f64>, ParseError> {
        (0..n).map(|_| self.number()).collect()
    }
    /// A list of names or a count after `states:` and the like (`what`), at most `limit`.
    fn names(
        &mut self,
        prefix: &str,
        what: &'static str,
        limit: usize,
    ) -> Result<Vec<String>, ParseError> {
        let first = self.next()?;
        let line = self.toks[self.pos - 1].line;
        let too_large = |declared| ParseError {
            line,
            kind: ParseErrorKind::TooLarge {
                what,
                declared,
                limit,
            },
        };
        if Self::is_number(&first) {
            let n = first.parse::<usize>().map_err(|_| ParseError {
                line,
                kind: ParseErrorKind::NotACount(first.clone()),
            })?;
            if n > limit {
                return Err(too_large(n));
            }
            return Ok((0..n).map(|i| format!("{prefix}{i}")).collect());
        }
        let mut out = vec![first];
        while let Some(t) = self.peek() {
            if matches!(
                t,
                "discount"
                    | "values"
                    | "states"
                    | "actions"
                    | "observations"
                    | "start"
                    | "T"
                    | "O"
                    | "R"
            ) {
                break;
            }
            out.push(self.next()?);
            if out.len() > limit {
                return Err(too_large(out.len()));
            }
        }
        Ok(out)
    }
}

/// Indices an entry position names: one by name or number, or all for `*`.
fn resolve(
    tok: &str,
    names: &[String],
    what: &'static str,
    line: usize,
) -> Result<Vec<usize>, ParseError> {
    if tok == "*" {
        return Ok((0..names.len()).collect());
    }
    if let Some(i) = names.iter().position(|n| n == tok) {
        return Ok(vec![i]);
    }
    match tok.parse::<usize>() {
        Ok(i) if i < names.len() => Ok(vec![i]),
        _ => Err(ParseError {
            line,
            kind: ParseErrorKind::Unknown {
                what,
                name: tok.into(),
            },
        }),
    }
}

/// The sizes a `.pomdp` file may declare, checked before its tables are allocated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PomdpLimits {
    pub states: usize,
    pub actions: usize,
    pub observations: usize,
    /// Entries of the tables per (action, state) and per (action, state, observation).
    pub entries: usize,
    /// The memory the tables may take, estimated from the declared sizes
    /// ([`table_bytes`]) before any is allocated.
    pub memory_bytes: usize,
}

/// The default of [`PomdpLimits::memory_bytes`]: 2 GiB.
pub const DEFAULT_POMDP_MEMORY: usize = 2 << 30;

/// What a model with these sizes takes to read and solve, about, per (action, state): its
/// transition row (a tree node: every row has an entry, it sums to 1), its reward and
/// observation rows, and the rows the point-based solvers build from them. Calibrated on
/// models of 5,000 to 89,000 states x 50 actions x 2 observations with identity transitions
/// and uniform observations, whose peaks (SARSOP and PBVI, release build) were 820-865
/// bytes per pair, linear in the pairs; 10 observations add 16 bytes each. More entries per
/// row take more, and so do the alpha vectors a long solve adds.
pub fn table_bytes(states: usize, actions: usize, observations: usize) -> usize {
    const PER_PAIR: usize = 840;
    actions
        .saturating_mul(states)
        .saturating_mul(PER_PAIR.saturating_add(observations.max(1).saturating_mul(16)))
}

impl Default for PomdpLimits {
    fn default() -> Self {
        PomdpLimits {
            states: MAX_POMDP_STATES,
            actions: MAX_POMDP_ACTIONS,
            observations: MAX_POMDP_OBSERVATIONS,
            entries: MAX_POMDP_ENTRIES,
            memory_bytes: DEFAULT_POMDP_MEMORY,
        }
    }
}

/// A `.pomdp` file: read (at most [`MAX_INPUT_BYTES`](crate::model::limits::MAX_INPUT_BYTES))
/// and parsed under the default limits; errors name the file and the line.
pub fn load(path: &std::path::Path) -> Result<Pomdp, FileError<LoadError<ParseError>>> {
    let named = |error| FileError {
        path: path.to_path_buf(),
        error,
    };
    let text = crate::model::input::read_text(path).map_err(|e| named(LoadError::Read(e)))?;
    parse(&text).map_err(|e| named(LoadError::Format(e)))
}

/// Reads a .pomdp text under the default [`PomdpLimits`].
pub fn parse(text: &str) -> Result<Pomdp, ParseError> {
    parse_with(text, PomdpLimits::default())
}

/// Reads a .pomdp text. Unspecified entries are 0; later entries override earlier ones.
pub fn parse_with(text: &str, limits: PomdpLimits) -> Result<Pomdp, ParseError> {
    let mut p = Parser {
        toks: tokenize(text),
        pos: 0,
    };
    let (mut discount, mut cost) = (None, false);
    let (mut states, mut actions, mut observations): (Vec<String>, Vec<String>, Vec<String>) =
        (vec![], vec![], vec![]);
    // The line that declares the states, where a refusal of the sizes points.
    let mut sizes_line = 0;
    // Preamble.
    while let Some(t) = p.peek() {
        match t {
            "discount" => {
                p.next()?;
                p.expect(":")?;
                discount = Some(p.number()?);
            }
            "values" => {
                p.next()?;
                p.expect(":")?;
                cost = match p.next()?.as_str() {
                    "reward" => false,
                    "cost" => true,
                    other => {
                        return p.err(ParseErrorKind::Values(other.into()));
                    }
                };
            }
            "states" => {
                sizes_line = p.line();
                p.next()?;
                p.expect(":")?;
                states = p.names("s", "states", limits.states)?;
            }
            "actions" => {
                p.next()?;
                p.expect(":")?;
                actions = p.names("a", "actions", limits.actions)?;
            }
            "observations" => {
                p.next()?;
                p.expect(":")?;
                observations = p.names("o", "observations", limits.observations)?;
            }
            _ => break,
        }
    }
    let (ns, na, no) = (states.len(), actions.len(), observations.len());
    if ns == 0 || na == 0 {
        return p.err(ParseErrorKind::NoStatesOrActions);
    }
    // A refusal of the sizes points at the `states:` line (where the preamble ended when
    // the file declares none).
    let sizes_refused = |kind| -> Result<Pomdp, ParseError> {
        Err(ParseError {
            line: if sizes_line > 0 { sizes_line } else { p.line() },
            kind,
        })
    };
    // The tables are allocated per (action, state) and, for O, per observation too.
    let cells = na.saturating_mul(ns).saturating_mul(no.max(1));
    if cells > limits.entries {
        return sizes_refused(ParseErrorKind::TooLarge {
            what: "table entries (actions x states x observations)",
            declared: cells,
            limit: limits.entries,
        });
    }
    let bytes = table_bytes(ns, na, no);
    if bytes > limits.memory_bytes {
        return sizes_refused(ParseErrorKind::TooMuchMemory {
            states: ns,
            actions: na,
            mib: bytes >> 20,
            limit_mib: limits.memory_bytes >> 20,
        });
    }
    // Expected rewards R(s, a) given as `R: a : s : * : * r`, by (action, state).
    let mut expected: BTreeMap<(usize, usize), f64> = BTreeMap::new();
    let mut m = Pomdp {
        discount: discount.unwrap_or(1.0),
        states: states.clone(),
        actions: actions.clone(),
        observations: observations.clone(),
        start: vec![1.0 / ns as f64; ns],
        t: vec![vec![BTreeMap::new(); ns]; na],
        o: vec![vec![vec![0.0; no.max(1)]; ns]; na],
        r: vec![vec![BTreeMap::new(); ns]; na],
    };
    if no == 0 {
        m.observations = vec![];
    }
    while let Some(t) = p.peek().map(str::to_string) {
        let line = p.line();
        match t.as_str() {
            "start" => {
                p.next()?;
                match p.peek() {
                    Some("include") | Some("exclude") => {
                        let include = p.next()? == "include";
                        p.expect(":")?;
                        let mut set = vec![!include; ns];
                        while let Some(tok) = p.peek() {
                            if matches!(tok, "T" | "O" | "R") {
                                break;
                            }
                            let tok = p.next()?;
                            for s in resolve(&tok, &states, "state", line)? {
                                set[s] = include;
                            }
                        }
                        let k = set.iter().filter(|b| **b).count().max(1) as f64;
                        m.start = set.iter().map(|&b| if b { 1.0 / k } else { 0.0 }).collect();
                    }
                    _ => {
                        p.expect(":")?;
                        match p.peek() {
                            Some("uniform") => {
                                p.next()?;
                            }
                            Some(tok) if !Parser::is_number(tok) => {
                                let tok = p.next()?;
                                let s = resolve(&tok, &states, "state", line)?;
                                m.start = vec![0.0; ns];
                                m.start[s[0]] = 1.0;
                            }
                            _ => m.start = p.numbers(ns)?,
                        }
                    }
                }
            }
            "T" => {
                p.next()?;
                p.expect(":")?;
                let a = resolve(&p.next()?, &actions, "action", line)?;
                if p.peek() == Some(":") {
                    p.next()?;
                    let s = resolve(&p.next()?, &states, "state", line)?;
                    if p.peek() == Some(":") {
                        p.next()?;
                        let s2 = resolve(&p.next()?, &states, "state", line)?;
                        let v = p.number()?;
                        for &a in &a {
                            for &s in &s {
                                for &s2 in &s2 {
                                    set(&mut m.t[a][s], s2, v);
                                }
                            }
                        }
                    } else {
                        let row = row_or_keyword(&mut p, ns, &m.start)?;
                        for &a in &a {
                            for &s in &s {
                                m.t[a][s] = dense_to_map(&row);
                            }
                        }
                    }
                } else if p.peek() == Some("identity") {
                    // Sparse: a dense identity of many states would not fit in memory.
                    p.next()?;
                    for &a in &a {
                        for (s, row) in m.t[a].iter_mut().enumerate() {
                            *row = BTreeMap::from([(s, 1.0)]);
                        }
                    }
                } else {
                    if ns.saturating_mul(ns) > limits.entries {
                        return p.err(ParseErrorKind::TooLarge {
                            what: "entries of a full T matrix (states x states)",
                            declared: ns.saturating_mul(ns),
                            limit: limits.entries,
                        });
                    }
                    let matrix = matrix_or_keyword(&mut p, ns, ns)?;
                    for &a in &a {
                        for (s, row) in matrix.iter().enumerate() {
                            m.t[a][s] = dense_to_map(row);
                        }
                    }
                }
            }
            "O" => {
                if no == 0 {
                    return p.err(ParseErrorKind::NoObservations);
                }
                p.next()?;
                p.expect(":")?;
                let a = resolve(&p.next()?, &actions, "action", line)?;
                if p.peek() == Some(":") {
                    p.next()?;
                    let s2 = resolve(&p.next()?, &states, "state", line)?;
                    if p.peek() == Some(":") {
                        p.next()?;
                        let o = resolve(&p.next()?, &observations, "observation", line)?;
                        let v = p.number()?;
                        for &a in &a {
                            for &s2 in &s2 {
                                for &o in &o {
                                    m.o[a][s2][o] = v;
                                }
                            }
                        }
                    } else {
                        let row = row_or_keyword(&mut p, no, &[])?;
                        for &a in &a {
                            for &s2 in &s2 {
                                m.o[a][s2] = row.clone();
                            }
                        }
                    }
                } else {
                    let matrix = matrix_or_keyword(&mut p, ns, no)?;
                    for &a in &a {
                        m.o[a][..ns].clone_from_slice(&matrix[..ns]);
                    }
                }
            }
            "R" => {
                p.next()?;
                p.expect(":")?;
                let a = resolve(&p.next()?, &actions, "action", line)?;
                p.expect(":")?;
                let s = resolve(&p.next()?, &states, "state", line)?;
                let mut s2 = None;
                let mut o = None;
                if p.peek() == Some(":") {
                    p.next()?;
                    s2 = Some(resolve(&p.next()?, &states, "state", line)?);
                    if p.peek() == Some(":") {
                        p.next()?;
                        o = Some(resolve(&p.next()?, &observations, "observation", line)?);
                    }
                }
                let sign = if cost { -1.0 } else { 1.0 };
                let width = no.max(1);
                match (s2, o) {
                    // `R: a : s : * : * r`, the expected reward R(s, a): kept per (a, s) and
                    // spread over T's next states at the end, not over every state.
                    (Some(s2), Some(o)) if s2.len() == ns && o.len() == width && ns > 1 => {
                        let v = sign * p.number()?;
                        for &a in &a {
                            for &s in &s {
                                m.r[a][s].clear();
                                expected.insert((a, s), v);
                            }
                        }
                    }
                    (Some(s2), Some(o)) => {
                        let v = sign * p.number()?;
                        for &a in &a {
                            for &s in &s {
                                let base = expected.get(&(a, s)).copied().unwrap_or(0.0);
                                for &s2 in &s2 {
                                    let e =
                                        m.r[a][s].entry(s2).or_insert_with(|| vec![base; width]);
                                    for &o in &o {
                                        e[o] = v;
                                    }
                                }
                            }
                        }
                    }
                    (Some(s2), None) => {
                        let v: Vec<f64> = p.numbers(width)?.into_iter().map(|x| sign * x).collect();
                        for &a in &a {
                            for &s in &s {
                                for &s2 in &s2 {
                                    m.r[a][s].insert(s2, v.clone());
                                }
                            }
                        }
                    }
                    (None, _) => {
                        if ns.saturating_mul(width) > limits.entries {
                            return p.err(ParseErrorKind::TooLarge {
                                what: "entries of an R matrix (states x observations)",
                                declared: ns.saturating_mul(width),
                                limit: limits.entries,
                            });
                        }
                        let v: Vec<f64> = p
                            .numbers(ns * width)?
                            .into_iter()
                            .map(|x| sign * x)
                            .collect();
                        for &a in &a {
                            for &s in &s {
                                for s2 in 0..ns {
                                    m.r[a][s].insert(s2, v[s2 * width..(s2 + 1) * width].to_vec());
                                }
                            }
                        }
                    }
                }
            }
            other => return p.err(ParseErrorKind::Unexpected(other.into())),
        }
    }
    for (&(a, s), &v) in &expected {
        let width = no.max(1);
        // A zero reward is no entry (what a writer leaves out); one written over a default
        // puts the default back to zero.
        if v == 0.0 {
            continue;
        }
        for &s2 in m.t[a][s].keys() {
            m.r[a][s].entry(s2).or_insert_with(|| vec![v; width]);
        }
    }
    if no == 0 {
        for row in m.o.iter_mut().flatten() {
            row[0] = 1.0;
        }
    }
    m.validate().map_err(|e| ParseError {
        line: 0,
        kind: e.into(),
    })?;
    Ok(m)
}

fn set(row: &mut BTreeMap<usize, f64>, k: usize, v: f64) {
    if v == 0.0 {
        row.remove(&k);
    } else {
        row.insert(k, v);
    }
}

fn dense_to_map(row: &[f64]) -> BTreeMap<usize, f64> {
    row.iter()
        .enumerate()
        .filter(|(_, p)| **p != 0.0)
        .map(|(i, p)| (i, *p))
        .collect()
}

/// A row: numbers, `uniform`, or `reset` (the start distribution).
fn row_or_keyword(p: &mut Parser, n: usize, start: &[f64]) -> Result<Vec<f64>, ParseError> {
    match p.peek() {
        Some("uniform") => {
            p.next()?;
            Ok(vec![1.0 / n as f64; n])
        }
        Some("reset") => {
            p.next()?;
            Ok(start.to_vec())
        }
        _ => p.numbers(n),
    }
}

/// A matrix: numbers, `uniform`, or `identity`.
fn matrix_or_keyword(
    p: &mut Parser,
    rows: usize,
    cols: usize,
) -> Result<Vec<Vec<f64>>, ParseError> {
    match p.peek() {
        Some("uniform") => {
            p.next()?;
            Ok(vec![vec![1.0 / cols as f64; cols]; rows])
        }
        Some("identity") => {
            p.next()?;
            Ok((0..rows)
                .map(|i| (0..cols).map(|j| f64::from(u8::from(i == j))).collect())
                .collect())
        }
        _ => {
            let v = p.numbers(rows * cols)?;
            Ok(v.chunks(cols).map(<[f64]>::to_vec).collect())
        }
    }
}
