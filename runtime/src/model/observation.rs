//! The observer models, in one place: what the cell reports after an action given its true
//! result (the action-feedback observer), and what a direct-state observer reads at the
//! start given the truth. The filter, the planners, the simulator and the flat export all
//! take their probabilities from here.

use crate::model::graph::{ActionKind, ActionResult, Direct, Feedback, Graph};
use serde::{Deserialize, Serialize};

/// What the cell reports after an action.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Observation {
    Moved,
    NotMoved,
    /// The part is not there (seen by the feedback, whatever its noise).
    Absent,
    /// A destructive tool went through.
    Destroyed,
    /// The cell cannot tell (a system without an action-feedback observer).
    None,
    /// An inspection reported the condition it reads, or did not.
    Detected,
    Clear,
}

impl Observation {
    pub const ALL: [Observation; 7] = [
        Observation::Moved,
        Observation::NotMoved,
        Observation::Absent,
        Observation::Destroyed,
        Observation::None,
        Observation::Detected,
        Observation::Clear,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Observation::Moved => "moved",
            Observation::NotMoved => "not_moved",
            Observation::Absent => "absent",
            Observation::Destroyed => "destroyed",
            Observation::None => "none",
            Observation::Detected => "detected",
            Observation::Clear => "clear",
        }
    }

    pub fn parse(s: &str) -> Option<Observation> {
        Observation::ALL.into_iter().find(|o| o.name() == s)
    }

    /// P(this report | the action's true result) under the graph's feedback observer.
    pub fn likelihood(self, g: &Graph, kind: ActionKind, result: ActionResult) -> f64 {
        use Observation as Z;
        match (kind, result) {
            (ActionKind::GiveUp, _) => f64::from(self == Z::None),
            // An inspection's noise is in its outcomes' chances: the report is the outcome
            // (or the part is seen gone).
            (ActionKind::Inspect, ActionResult::Detected) => f64::from(self == Z::Detected),
            (ActionKind::Inspect, ActionResult::Clear) => f64::from(self == Z::Clear),
            (ActionKind::Inspect, _) => f64::from(self == Z::Absent),
            (_, ActionResult::Destroyed) => f64::from(self == Z::Destroyed),
            _ => match (&g.observers.feedback, result) {
                (None, _) => f64::from(self == Z::None),
                (Some(_), ActionResult::Absent) => f64::from(self == Z::Absent),
                (Some(f), ActionResult::Moved) => match self {
                    Z::Moved => 1.0 - f.p_fp,
                    Z::NotMoved => f.p_fp,
                    _ => 0.0,
                },
                (Some(f), _) => match self {
                    Z::NotMoved => f.p_tp,
                    Z::Moved => 1.0 - f.p_tp,
                    _ => 0.0,
                },
            },
        }
    }
}

impl Feedback {
    /// Whether the reports are always right: what the exact planner needs.
    pub fn is_ideal(&self) -> bool {
        self.p_tp == 1.0 && self.p_fp == 0.0
    }
}

impl Direct {
    /// P(the reading says `said` | the variable is `truth`).
    pub fn likelihood(&self, truth: bool, said: bool) -> f64 {
        match (truth, said) {
            (true, true) => self.p_tp,
            (true, false) => 1.0 - self.p_tp,
            (false, true) => self.p_fp,
            (false, false) => 1.0 - self.p_fp,
        }
    }

    /// Whether the reading is always right: then it establishes a fact.
    pub fn is_ideal(&self) -> bool {
        self.p_tp == 1.0 && self.p_fp == 0.0
    }
}
