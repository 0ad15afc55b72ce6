//! One interface over every planner: a graph and a scenario in, a policy file out (the rule
//! the runtime executes, and what it is worth).

use crate::model::graph::Graph;
use crate::model::subgraph::restrict;
use crate::policy::{
    Alpha, Branch, FORMAT, PolicyFile, QRow, Rule, Search, StateAlpha, StateRow, VERSION,
    feasible_string,
};
use crate::pomdp::flatten;
use crate::simulate;
use crate::solve::{
    Evaluation, SolveError, deterministic, exact, expectation, pbvi, qlearning, sarsop,
};
use std::time::Instant;

pub trait Planner {
    fn name(&self) -> &'static str;
    /// The rule, its evaluation at the start belief, and bounds where the planner has them.
    fn rule(&self, g: &Graph, priors: &[f64], scenario: Option<&str>)
    -> Result<Solved, SolveError>;
}

/// What a planner produced, before it is wrapped into a policy file.
pub struct Solved {
    pub rule: Rule,
    /// `None`: evaluate by simulation (the planner has no exact evaluation).
    pub evaluation: Option<Evaluation>,
    pub lower: Option<f64>,
    pub upper: Option<f64>,
    /// The part of the graph the rule needs, when less than the whole (the exact rule's
    /// reachable decisions); `None`: the policy file carries the whole graph.
    pub graph: Option<Graph>,
}

/// Solves and wraps: the file `dsmc solve -o` writes.
pub fn solve(
    planner: &dyn Planner,
    g: &Graph,
    scenario: Option<&str>,
) -> Result<PolicyFile, SolveError> {
    let priors = g
        .priors(scenario)
        .ok_or_else(|| SolveError::UnknownScenario(scenario.unwrap_or("").into()))?;
    let t = Instant::now();
    let solved = planner.rule(g, &priors, scenario)?;
    let solve_ms = t.elapsed().as_secs_f64() * 1e3;
    Ok(wrap(planner.name(), g, scenario, priors, solved, solve_ms))
}

/// A solved rule as a policy file (evaluated by simulation when the planner could not).
pub fn wrap(
    planner: &str,
    g: &Graph,
    scenario: Option<&str>,
    priors: Vec<f64>,
    solved: Solved,
    solve_ms: f64,
) -> PolicyFile {
    let mut file = PolicyFile {
        format: FORMAT.into(),
        version: VERSION,
        planner: planner.into(),
        scenario: scenario.map(String::from),
        priors,
        evaluation: solved.evaluation.unwrap_or_default(),
        evaluation_method: "exact".into(),
        lower: solved.lower,
        upper: solved.upper,
        solve_ms,
        rule: solved.rule,
        graph: solved.graph.unwrap_or_else(|| g.clone()),
    };
    if solved.evaluation.is_none() {
        let cfg = simulate::Config {
            episodes: SIMULATED_EVALUATION,
            seed: 1,
            truth: None,
        };
        let summary = simulate::run(&file.executor(), &cfg);
        file.evaluation = summary.evaluation();
        file.evaluation_method = format!("simulated {} episodes, seed 1", cfg.episodes);
    }
    file
}

/// Episodes that estimate a policy no exact evaluation exists for.
pub const SIMULATED_EVALUATION: usize = 2000;

pub struct Deterministic;
/// The exact planner: the optimal policy.
pub struct Exact;
/// The exact planner within a budget (`dsmc solve --max-expansions`): the best policy found
/// and an upper bound on the optimum.
pub struct ExactWithin(pub exact::Options);
/// The paper's method: Q-learning on the expectation-MDP, acting with the filter.
pub struct QLearning(pub qlearning::Config);
/// Q-learning over (graph state, filter knowledge): the belief problem, sampled.
pub struct BeliefQLearning(pub qlearning::Config);
pub struct Pbvi {
    pub gamma: f64,
    pub config: pbvi::Config,
}
/// The SARSOP-class solver on the flat model, blocks of one graph state (see
/// `solve::sarsop`); `config.block` is set from the graph.
pub struct Sarsop {
    pub gamma: f64,
    pub config: sarsop::Config,
}

/// The planner a command line names; `None` for an unknown name.
pub fn by_name(name: &str, q: qlearning::Config, gamma: f64) -> Option<Box<dyn Planner>> {
    match name {
        "deterministic" => Some(Box::new(Deterministic)),
        "exact" => Some(Box::new(Exact)),
        "qlearning" => Some(Box::new(QLearning(q))),
        "belief-qlearning" => Some(Box::new(BeliefQLearning(q))),
        "pbvi" => Some(Box::new(Pbvi {
            gamma,
            config: pbvi::Config::default(),
        })),
        "sarsop" => Some(Box::new(Sarsop {
            gamma,
            config: sarsop::Config::product(),
        })),
        _ => None,
    }
}

pub const NAMES: [&str; 6] = [
    "deterministic",
    "exact",
    "qlearning",
    "belief-qlearning",
    "pbvi",
    "sarsop",
];

impl Planner for Deterministic {
    fn name(&self) -> &'static str {
        "deterministic"
    }
    fn rule(&self, g: &Graph, priors: &[f64], _: Option<&str>) -> Result<Solved, SolveError> {
        let p = deterministic::solve(g, priors)?;
        Ok(Solved {
            rule: Rule::Deterministic,
            evaluation: Some(p.evaluation),
            lower: None,
            upper: None,
            graph: None,
        })
    }
}

impl Planner for Exact {
    fn name(&self) -> &'static str {
        "exact"
    }
    fn rule(&self, g: &Graph, priors: &[f64], _: Option<&str>) -> Result<Solved, SolveError> {
        Ok(Exact::solved(g, exact::solve(g, priors)?))
    }
}

impl Planner for ExactWithin {
    fn name(&self) -> &'static str {
        "exact"
    }
    fn rule(&self, g: &Graph, priors: &[f64], _: Option<&str>) -> Result<Solved, SolveError> {
        Ok(Exact::solved(g, exact::solve_with(g, priors, self.0)?))
    }
}

/// The exact planner with the whole graph kept in the policy file: what an explanation needs
/// to weigh the actions the policy does not take.
pub struct ExactWholeGraph;

impl Planner for ExactWholeGraph {
    fn name(&self) -> &'static str {
        "exact"
    }
    fn rule(&self, g: &Graph, priors: &[f64], _: Option<&str>) -> Result<Solved, SolveError> {
        Ok(Exact::over_whole_graph(exact::solve(g, priors)?))
    }
}

impl Exact {
    /// The exact planner's result as a rule over the part of `g` it reaches (`g` may be a
    /// graph built on demand: the policy's states are in it).
    pub fn solved(g: &Graph, p: exact::ExactPolicy) -> Solved {
        let mut solved = Exact::over_whole_graph(p);
        if let Rule::Exact { decisions, .. } = &mut solved.rule {
            let (graph, renumbered) = policy_graph(g, std::mem::take(decisions));
            *decisions = renumbered;
            solved.graph = Some(graph);
        }
        solved
    }

    /// The exact planner's result as a rule over the graph it was solved on, whole.
    fn over_whole_graph(p: exact::ExactPolicy) -> Solved {
        let branches = p
            .first_actions
            .iter()
            .zip(&p.branch_readings)
            .map(|((probability, _), readings)| Branch {
                readings: readings.clone(),
                probability: *probability,
            })
            .collect();
        Solved {
            rule: Rule::Exact {
                branches,
                decisions: p.decisions,
                error_bound: p.error_bound,
                search: Some(Search {
                    upper: p.upper,
                    complete: p.complete,
                    expansions: p.expansions,
                    completions: p.completions,
                }),
            },
            evaluation: Some(p.evaluation),
            lower: None,
            upper: None,
            graph: None,
        }
    }
}

/// The exact rule's decisions over the part of the graph they reach, renumbered: a policy
/// file of the size of the plan rather than of the product (the executor needs nothing
/// else; a report outside the solved beliefs ends in giving up).
fn policy_graph(g: &Graph, decisions: Vec<exact::Decision>) -> (Graph, Vec<exact::Decision>) {
    let visited = decisions.iter().map(|d| d.state).collect();
    let chosen = decisions.iter().filter_map(|d| d.action).collect();
    let r = restrict(g, &visited, &chosen);
    let decisions = decisions
        .into_iter()
        .map(|d| exact::Decision {
            state: r.state_map[d.state].unwrap_or(d.state),
            action: d.action.map(|a| r.action_map[a].unwrap_or(a)),
            ..d
        })
        .collect();
    (r.graph, decisions)
}

impl Planner for QLearning {
    fn name(&self) -> &'static str {
        "qlearning"
    }
    fn rule(&self, g: &Graph, priors: &[f64], _: Option<&str>) -> Result<Solved, SolveError> {
        let p = expectation::solve(g, priors, self.0)?;
        let rows =
            p.q.iter()
                .filter(|(_, row)| row.iter().any(|x| x.2 > 0))
                .map(|(state, row)| StateRow {
                    state: *state,
                    actions: row.clone(),
                })
                .collect();
        Ok(Solved {
            rule: Rule::ExpectationQlearning {
                episodes: self.0.episodes,
                seed: self.0.seed,
                rows,
            },
            evaluation: expectation::exactly_evaluable(g).then_some(p.evaluation),
            lower: None,
            upper: None,
            graph: None,
        })
    }
}

impl Planner for BeliefQLearning {
    fn name(&self) -> &'static str {
        "belief-qlearning"
    }
    fn rule(&self, g: &Graph, priors: &[f64], _: Option<&str>) -> Result<Solved, SolveError> {
        let p = qlearning::solve(g, priors, self.0)?;
        let rows =
            p.q.iter()
                .filter(|(_, row)| row.iter().any(|x| x.2 > 0))
                .map(|((state, k), row)| QRow {
                    state: *state,
                    known_vars: k.vars.clone(),
                    feasible: feasible_string(k),
                    fixed: k.fixed.clone(),
                    actions: row.clone(),
                })
                .collect();
        Ok(Solved {
            rule: Rule::Qlearning {
                episodes: self.0.episodes,
                seed: self.0.seed,
                rows,
            },
            evaluation: Some(p.evaluation),
            lower: None,
            upper: None,
            graph: None,
        })
    }
}

/// The flat model the point-based planners solve. It has no beliefs to tell when the goal
/// became unreachable, so only economic giving up is modelled.
fn flat_model(
    g: &Graph,
    scenario: Option<&str>,
    gamma: f64,
) -> Result<crate::pomdp::Pomdp, SolveError> {
    if !g.give_up.is_economic() {
        return Err(SolveError::GiveUpFlat(g.give_up.name()));
    }
    Ok(flatten(g, scenario, gamma)?)
}

impl Planner for Pbvi {
    fn name(&self) -> &'static str {
        "pbvi"
    }
    fn rule(&self, g: &Graph, _: &[f64], scenario: Option<&str>) -> Result<Solved, SolveError> {
        let m = flat_model(g, scenario, self.gamma)?;
        let p = pbvi::solve(&m, self.config)?;
        Ok(Solved {
            rule: Rule::Pbvi {
                discount: m.discount,
                actions: m.actions.clone(),
                alphas: p
                    .alphas
                    .into_iter()
                    .map(|(action, vector)| Alpha { action, vector })
                    .collect(),
            },
            evaluation: None,
            lower: Some(p.lower),
            upper: Some(p.upper),
            graph: None,
        })
    }
}

impl Planner for Sarsop {
    fn name(&self) -> &'static str {
        "sarsop"
    }
    fn rule(&self, g: &Graph, _: &[f64], scenario: Option<&str>) -> Result<Solved, SolveError> {
        let m = flat_model(g, scenario, self.gamma)?;
        // One block per graph state: the flat index is state * 2^hidden + assignment.
        let per_state = 1usize << g.hidden.len();
        let p = sarsop::solve(
            &m,
            sarsop::Config {
                block: per_state,
                ..self.config
            },
        )?;
        Ok(Solved {
            rule: Rule::Sarsop {
                discount: m.discount,
                actions: m.actions.clone(),
                floor: p.floor,
                backups: p.backups,
                converged: p.converged,
                alphas: p
                    .alphas
                    .into_iter()
                    .map(|a| StateAlpha {
                        action: a.action,
                        states: a.blocks,
                        values: a.values,
                    })
                    .collect(),
            },
            evaluation: None,
            lower: Some(p.lower),
            upper: Some(p.upper),
            graph: None,
        })
    }
}
