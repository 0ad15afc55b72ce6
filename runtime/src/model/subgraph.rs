//! The part of a graph a decision table reaches: what an exact policy file carries instead
//! of the whole graph (issue "Real size", compact files). A policy that decides in a few
//! dozen beliefs needs the states it visits, the actions it takes there, where their
//! outcomes lead and the give-up action of each such state - not the thousands of states
//! and actions no execution of it can meet.

use crate::model::graph::{Action, ActionKind, Graph, State};
use std::collections::BTreeSet;

/// A graph cut down to a policy, and where the old ids went.
pub struct Restricted {
    pub graph: Graph,
    /// Old state id -> new one, for the states kept.
    pub state_map: Vec<Option<usize>>,
    /// Old action id -> new one, for the actions kept.
    pub action_map: Vec<Option<usize>>,
}

/// `g` restricted to the states in `visited` with, in each, the actions in `chosen` (and its
/// give-up action); plus start, goal and failure, and every state an outcome of a kept
/// action leads to. Such a state outside `visited` keeps only its give-up action (one is
/// made for a state a graph built on demand never expanded): an execution that ends up
/// there (the model said it could not) stops rather than guesses.
/// Ids are renumbered in their old order, so the result is deterministic and a graph that
/// loses nothing is returned unchanged.
pub fn restrict(g: &Graph, visited: &BTreeSet<usize>, chosen: &BTreeSet<usize>) -> Restricted {
    let give_up = |s: usize| {
        g.states[s]
            .actions
            .iter()
            .copied()
            .filter(|&a| g.actions[a].kind == ActionKind::GiveUp)
    };
    let mut keep_actions: BTreeSet<usize> = chosen
        .iter()
        .copied()
        .filter(|&a| visited.contains(&g.actions[a].state))
        .collect();
    let mut keep_states: BTreeSet<usize> = [g.start, g.goal, g.failure].into();
    keep_states.extend(visited);
    for &a in &keep_actions {
        keep_states.extend(g.actions[a].outcomes.iter().map(|o| o.next));
    }
    for &s in &keep_states {
        keep_actions.extend(give_up(s));
    }
    let mut state_map = vec![None; g.states.len()];
    for (new, &old) in keep_states.iter().enumerate() {
        state_map[old] = Some(new);
    }
    let mut action_map = vec![None; g.actions.len()];
    for (new, &old) in keep_actions.iter().enumerate() {
        action_map[old] = Some(new);
    }
    // Every id below is of a kept state or action: kept actions' states and outcomes' next
    // states were put in `keep_states` above.
    let s_of = |old: usize| state_map[old].unwrap_or(old);
    let a_of = |old: usize| action_map[old].unwrap_or(old);
    let states: Vec<State> = keep_states
        .iter()
        .map(|&old| {
            let mut s = g.states[old].clone();
            s.id = s_of(old);
            s.actions = s
                .actions
                .iter()
                .copied()
                .filter(|a| keep_actions.contains(a))
                .map(a_of)
                .collect();
            s
        })
        .collect();
    let mut actions: Vec<Action> = keep_actions
        .iter()
        .map(|&old| {
            let mut a = g.actions[old].clone();
            a.id = a_of(old);
            a.state = s_of(a.state);
            for o in &mut a.outcomes {
                o.next = s_of(o.next);
            }
            a
        })
        .collect();
    let mut states: Vec<State> = states;
    for s in states
        .iter_mut()
        .filter(|s| s.terminal.is_none() && s.actions.is_empty())
    {
        let id = actions.len();
        actions.push(Action::give_up(
            id,
            s.id,
            s_of(g.failure),
            g.failure_penalty,
        ));
        s.actions.push(id);
    }
    let graph = Graph {
        start: s_of(g.start),
        goal: s_of(g.goal),
        failure: s_of(g.failure),
        states,
        actions,
        ..g.clone_header()
    };
    Restricted {
        graph,
        state_map,
        action_map,
    }
}
