//! Planners: a compiled graph plus a scenario's priors into a policy, and what the policy
//! is worth (expected time, its spread, success probability). See docs/planners.md.

pub mod deterministic;
pub mod exact;
pub mod expectation;
pub mod give_up;
pub mod pbvi;
pub mod qlearning;
pub mod sarsop;

use crate::model::graph::{ActionKind, ActionResult, Graph};
use crate::model::limits::MAX_READINGS;
use crate::pomdp::{ExportError, SYMMETRIC};
use serde::{Deserialize, Serialize};

/// What a policy is worth at the start belief.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Expected total reward (undiscounted): minus time, destroyed value and failure
    /// penalty. What the planners maximise.
    pub total_reward: f64,
    /// Expected discounted reward (per step, discount [`DISCOUNT`]): comparable with what
    /// POMDP solvers report for the flat export at the same discount.
    pub value: f64,
    /// Expected time spent (actions, tool changes, placing), seconds.
    pub expected_time: f64,
    pub std_time: f64,
    pub success_probability: f64,
}

/// The discount of [`Evaluation::value`], the flat export's default.
pub const DISCOUNT: f64 = 0.99;

/// Running sums over the outcomes of a policy.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Stats {
    pub value: f64,
    pub discounted: f64,
    pub time: f64,
    pub time_sq: f64,
    pub success: f64,
    /// Probability mass the exact planner moved onto a settled value of a variable learnt
    /// by chance outcomes (`limits::CERTAIN_BELOW`): what its error bound counts.
    pub collapsed: f64,
}

impl Stats {
    pub const GOAL: Stats = Stats {
        value: 0.0,
        discounted: 0.0,
        time: 0.0,
        time_sq: 0.0,
        success: 1.0,
        collapsed: 0.0,
    };
    pub const FAILURE: Stats = Stats {
        value: 0.0,
        discounted: 0.0,
        time: 0.0,
        time_sq: 0.0,
        success: 0.0,
        collapsed: 0.0,
    };

    /// This step (reward r, time t) followed by `next`, with probability p.
    pub fn add(&mut self, p: f64, r: f64, t: f64, next: &Stats) {
        self.value += p * (r + next.value);
        self.discounted += p * (r + DISCOUNT * next.discounted);
        self.time += p * (t + next.time);
        self.time_sq += p * (t * t + 2.0 * t * next.time + next.time_sq);
        self.success += p * next.success;
        self.collapsed += p * next.collapsed;
    }

    /// The sums of an action whose other outcomes are in `self` and whose outcomes in
    /// `looped` (probability, reward, time) return to the same belief: the fixed point of
    /// taking it until something else happens, which is what a stationary policy does (a
    /// tool that slips regardless of the hidden state teaches nothing when it fails). The
    /// looped probabilities sum below 1.
    pub fn closed_loop(self, looped: &[(f64, f64, f64)]) -> Stats {
        let p: f64 = looped.iter().map(|l| l.0).sum();
        let pr: f64 = looped.iter().map(|l| l.0 * l.1).sum();
        let pt: f64 = looped.iter().map(|l| l.0 * l.2).sum();
        let ptt: f64 = looped.iter().map(|l| l.0 * l.2 * l.2).sum();
        let stay = 1.0 - p;
        let time = (self.time + pt) / stay;
        Stats {
            value: (self.value + pr) / stay,
            discounted: (self.discounted + pr) / (1.0 - DISCOUNT * p),
            time,
            time_sq: (self.time_sq + ptt + 2.0 * pt * time) / stay,
            success: self.success / stay,
            collapsed: self.collapsed / stay,
        }
    }

    /// Mass `lost` of this step's probability p moved onto a settled value.
    pub fn collapse(&mut self, p: f64, lost: f64) {
        self.collapsed += p * lost;
    }

    /// `other` with probability p, no step taken: how the branches of the start readings (and
    /// the hidden assignments of an exact evaluation) combine. No discount applies, as the
    /// readings are not an action (the flat export has no step for them either).
    pub fn mix(&mut self, p: f64, other: &Stats) {
        self.value += p * other.value;
        self.discounted += p * other.discounted;
        self.time += p * other.time;
        self.time_sq += p * other.time_sq;
        self.success += p * other.success;
        self.collapsed += p * other.collapsed;
    }

    pub fn evaluation(&self) -> Evaluation {
        Evaluation {
            total_reward: self.value,
            value: self.discounted,
            expected_time: self.time,
            std_time: (self.time_sq - self.time * self.time).max(0.0).sqrt(),
            success_probability: self.success,
        }
    }
}

/// Why a planner refused a graph or a model.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum SolveError {
    #[error("no scenario `{0}` in the graph")]
    UnknownScenario(String),
    /// The exact solver needs ideal observations, and outcomes whose chance folds into
    /// one variable's prior (or that the hidden state decides).
    #[error(
        "the exact planner needs ideal observations and outcomes whose chance it can track, but {0}; `--planner sarsop` solves this case (bounds on the flat model)"
    )]
    NotDeterministic(Nondeterminism),
    /// More hidden variables (or start readings) than the planner enumerates.
    #[error("{0} hidden variables are too many to enumerate")]
    TooManyVariables(usize),
    /// The graph could not be flattened for a point-based planner.
    #[error("{0}")]
    Flat(#[from] ExportError),
    /// A flat model with more (action, state) pairs than a point-based solver tabulates.
    #[error(
        "{actions} actions x {states} states are more (action, state) pairs than the point-based planners tabulate ({max})"
    )]
    TooLarge {
        actions: usize,
        states: usize,
        max: usize,
    },
    /// Point-based planning needs a discount below 1.
    #[error("discount {0} must be below 1 for point-based planning")]
    Discount(f64),
    /// The flat model has no beliefs to tell when the goal became unreachable.
    #[error(
        "giving up `{0}` needs a belief-aware planner; the flat model (pbvi, the .pomdp export) gives up economically: pass `--give-up economic`"
    )]
    GiveUpFlat(&'static str),
    /// The planner does not follow the renamings of a graph compiled with symmetry.
    #[error("{SYMMETRIC}")]
    Symmetric,
}

/// What makes a graph's outcomes or observations not decided by the hidden state.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum Nondeterminism {
    /// The action-feedback observer (named) errs with some probability.
    #[error("observer `{0}` is noisy")]
    NoisyObserver(String),
    #[error("the system has no action-feedback observer")]
    NoFeedback,
    /// An action (by label) whose outcome is left to chance, on a graph compiled with
    /// symmetry (whose renamings the chance-learnt priors do not follow).
    #[error("`{0}` succeeds only sometimes on a graph compiled with `--symmetry`")]
    Chance(String),
    /// An action (by label) whose chance of an outcome depends on several hidden variables
    /// at once: its failures teach about their combination, which no prior per variable
    /// holds.
    #[error("the chance that `{0}` fails depends on several hidden variables at once")]
    Entangled(String),
    /// An inspection (by label) that errs: its readings can undo each other, so beliefs
    /// cycle, which the planner's recursion does not solve.
    #[error("the inspection `{0}` errs (p_tp < 1 or p_fp > 0)")]
    NoisyInspection(String),
}

/// Every full assignment of the hidden variables with positive prior probability, with that
/// probability (variables independent): what exact evaluation of a policy sums over.
pub(crate) fn assignments(priors: &[f64]) -> impl Iterator<Item = (f64, Vec<bool>)> + '_ {
    let n = priors.len();
    (0..1usize << n).filter_map(move |h| {
        let truth: Vec<bool> = (0..n).map(|v| h >> v & 1 == 1).collect();
        let p: f64 = truth
            .iter()
            .zip(priors)
            .map(|(&t, &q)| if t { q } else { 1.0 - q })
            .product();
        (p > 0.0).then_some((p, truth))
    })
}

/// The time an outcome takes: its reward without the destroyed value or failure penalty.
pub(crate) fn outcome_time(
    g: &Graph,
    kind: ActionKind,
    part: Option<usize>,
    result: ActionResult,
    reward: f64,
) -> f64 {
    match (kind, result) {
        (ActionKind::GiveUp, _) => 0.0,
        (ActionKind::Destroy, _) => -reward - part.map_or(0.0, |p| g.parts[p].value_s),
        _ => -reward,
    }
}

/// One combination of start readings: its probability, the updated priors, the readings.
pub(crate) type ReadingBranch = (f64, Vec<f64>, Vec<bool>);

/// The readings of the direct-state observers at the start, as branches: for every
/// combination of readings, its probability, the priors updated by Bayes' rule, and the
/// readings (one per direct observer, in graph order).
pub(crate) fn reading_branches(
    g: &Graph,
    priors: &[f64],
) -> Result<Vec<ReadingBranch>, SolveError> {
    let readings = &g.observers.direct;
    if readings.len() > MAX_READINGS {
        return Err(SolveError::TooManyVariables(readings.len()));
    }
    let mut out = vec![];
    for k in 0..1usize << readings.len() {
        let mut p = 1.0;
        let mut post = priors.to_vec();
        for (b, r) in readings.iter().enumerate() {
            let said = k >> b & 1 == 1;
            let q = post[r.variable];
            let (like_true, like_false) = (r.likelihood(true, said), r.likelihood(false, said));
            let evidence = q * like_true + (1.0 - q) * like_false;
            p *= evidence;
            if evidence > 0.0 {
                post[r.variable] = q * like_true / evidence;
            }
        }
        if p > 0.0 {
            out.push((
                p,
                post,
                (0..readings.len()).map(|b| k >> b & 1 == 1).collect(),
            ));
        }
    }
    Ok(out)
}
