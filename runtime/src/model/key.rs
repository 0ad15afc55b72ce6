//! Actions named independently of the state they are taken in: what the cell is asked to
//! do, and how policies, the filter and journals refer to actions.

use crate::model::graph::{Action, ActionKind, ActionResult, Graph};
use serde::{Deserialize, Serialize};

/// An action independent of the state it is taken in: what the cell is asked to do.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct ActionKey {
    pub kind: ActionKind,
    pub part: Option<usize>,
    pub tool: Option<usize>,
}

impl ActionKey {
    pub fn of(a: &Action) -> ActionKey {
        ActionKey {
            kind: a.kind,
            part: a.part,
            tool: a.tool,
        }
    }

    /// `remove screw1 (screwdriver)`: how actions are named to people.
    pub fn label(self, g: &Graph) -> String {
        let part = self.part.map_or("", |p| g.parts[p].name.as_str());
        let tool = self.tool_name(g);
        match self.kind {
            ActionKind::Remove => format!("remove {part} ({tool})"),
            ActionKind::Destroy => format!("destroy {part} ({tool})"),
            ActionKind::GiveUp => "give up".into(),
            ActionKind::Inspect => format!("inspect {part} ({tool})"),
        }
    }

    /// The tool's name, or for an inspection its observer's.
    pub fn tool_name(self, g: &Graph) -> &str {
        let name = match self.kind {
            ActionKind::Inspect => self
                .tool
                .and_then(|t| g.observers.inspections.get(t))
                .map(|i| i.observer.as_str()),
            _ => self.tool.and_then(|t| g.tools.get(t)).map(String::as_str),
        };
        name.unwrap_or("")
    }

    /// What an attempt finds in a state that lacks the action (the belief was wrong about
    /// the state): the part gone, or blocked.
    pub fn result_where_missing(self, g: &Graph, s: usize) -> ActionResult {
        if self.part.is_some_and(|p| g.states[s].removed.contains(&p)) {
            ActionResult::Absent
        } else {
            ActionResult::NotMoved
        }
    }

    /// This action among those of graph state `s`.
    pub fn find(self, g: &Graph, s: usize) -> Option<&Action> {
        g.states[s]
            .actions
            .iter()
            .map(|&a| &g.actions[a])
            .find(|a| ActionKey::of(a) == self)
    }
}

impl Graph {
    /// Human-readable name of an action: `remove screw1 (screwdriver)`.
    pub fn action_label(&self, a: &Action) -> String {
        ActionKey::of(a).label(self)
    }
}
