//! A graph the planners may see grow: the states a search needs, made on demand. A
//! compiled [`Graph`] is a space that is whole from the start; the graph builder's
//! on-demand space (`dsm_builder::lazy`) makes a state's actions only when a planner
//! expands it, so that memory follows the states a search actually needs rather than every
//! reachable one (issue "Real size", on-demand states).

use crate::model::graph::{Graph, Terminal};
use crate::model::knowledge::Knowledge;
use std::collections::BinaryHeap;

/// States that appear as they are needed, with an admissible bound on what each is worth.
pub trait Space {
    /// Why a state could not be made (the builder's errors; never for a whole graph).
    type Error;
    /// The graph so far: every state made yet, the actions of those expanded.
    fn graph(&self) -> &Graph;
    /// Makes state `s`'s actions, and the states their outcomes lead to, part of the graph.
    /// Expanding a state twice does nothing.
    fn expand(&mut self, s: usize) -> Result<(), Self::Error>;
    /// An upper bound on the expected total reward (at most 0) of any way on from state
    /// `s`, knowing `k` with the untouched variables at `priors`: what lets a search skip
    /// an action that cannot beat the best one found. Goal and failure are worth 0.
    fn value_bound(&self, s: usize, k: &Knowledge, priors: &[f64]) -> f64;
}

/// A compiled graph as a space: whole already, bounded by its best case.
pub struct Whole<'g> {
    pub graph: &'g Graph,
    /// Per state: minus the cheapest way to an end (goal, or failure by giving up or
    /// finding a target missing), each outcome taken as if it were the one that happens.
    pub bound: Vec<f64>,
}

impl<'g> Whole<'g> {
    pub fn new(graph: &'g Graph) -> Whole<'g> {
        Whole {
            graph,
            bound: best_case(graph),
        }
    }
}

impl Space for Whole<'_> {
    type Error = std::convert::Infallible;
    fn graph(&self) -> &Graph {
        self.graph
    }
    fn expand(&mut self, _: usize) -> Result<(), Self::Error> {
        Ok(())
    }
    fn value_bound(&self, s: usize, _: &Knowledge, _: &[f64]) -> f64 {
        self.bound.get(s).copied().unwrap_or(0.0)
    }
}

/// The best case of every state: the value if every outcome went the cheapest way (a
/// relaxation of the belief problem, so never below its value). Dijkstra's algorithm
/// backwards from the terminals over the costs -reward >= 0 (`Graph::validate` refuses
/// positive rewards), in O(E log V).
pub fn best_case(g: &Graph) -> Vec<f64> {
    let n = g.states.len();
    let mut into: Vec<Vec<(usize, f64)>> = vec![vec![]; n];
    for a in &g.actions {
        for o in &a.outcomes {
            into[o.next].push((a.state, -o.reward));
        }
    }
    let mut cost = vec![f64::INFINITY; n];
    let mut heap = BinaryHeap::new();
    for (s, state) in g.states.iter().enumerate() {
        if matches!(state.terminal, Some(Terminal::Goal | Terminal::Failure)) {
            cost[s] = 0.0;
            heap.push(Cheapest(0.0, s));
        }
    }
    while let Some(Cheapest(c, s)) = heap.pop() {
        if c > cost[s] {
            continue;
        }
        for &(from, w) in &into[s] {
            let through = c + w;
            if through < cost[from] {
                cost[from] = through;
                heap.push(Cheapest(through, from));
            }
        }
    }
    // A state no end can be reached from has no policy worth anything: no bound on it
    // is needed, and -infinity would poison sums; the exact planner values it as failure.
    cost.into_iter()
        .map(|c| if c.is_finite() { -c } else { 0.0 })
        .collect()
}

/// A heap entry (cost, state) that `BinaryHeap` pops cheapest first, ties to the lower
/// state: the key of every Dijkstra over a graph (best cases, nominal plans, cheapest
/// ways), so that equal costs settle in one deterministic order.
#[derive(PartialEq)]
pub(crate) struct Cheapest(pub f64, pub usize);
impl Eq for Cheapest {}
impl PartialOrd for Cheapest {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Cheapest {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
    }
}
