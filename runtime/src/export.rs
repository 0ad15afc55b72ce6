//! Exports of a graph for other tools: Graphviz DOT (through petgraph), and the discount a
//! flat `.pomdp` export needs to mean what the graph means.

use crate::model::graph::{ActionKind, ActionResult, Graph};
use petgraph::dot::{Config, Dot};
use petgraph::graph::DiGraph;

/// The graph as text, a line per state and per action: what the snapshot tests keep and a
/// person reviews.
pub fn text(g: &Graph) -> String {
    let mut out = format!(
        "{} on system {}: {} states, {} actions, {} edges; hidden: {}\n",
        g.product,
        g.system,
        g.states.len(),
        g.actions.len(),
        g.edges(),
        g.hidden
            .iter()
            .map(|h| h.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    for s in &g.states {
        let tool = s.tool.map_or("-", |t| g.tools[t].as_str());
        out += &format!("s{} [{}] tool {}\n", s.id, g.state_label(s), tool);
        for &a in &s.actions {
            let a = &g.actions[a];
            let outs: Vec<String> = a
                .outcomes
                .iter()
                .map(|o| {
                    let when: Vec<String> = o
                        .cases
                        .iter()
                        .map(|c| {
                            let vars: Vec<&str> =
                                c.vars.iter().map(|&v| g.hidden[v].name.as_str()).collect();
                            if vars.is_empty() {
                                format!("p {}", c.p)
                            } else {
                                format!("p {} when {}={}", c.p, vars.join(","), c.table)
                            }
                        })
                        .collect();
                    format!(
                        "{} -> s{} ({}) [{}]",
                        o.result.name(),
                        o.next,
                        o.reward,
                        when.join("; ")
                    )
                })
                .collect();
            out += &format!("  {}: {}\n", g.action_label(a), outs.join(" | "));
        }
    }
    out
}

/// The graph as DOT: states labelled by what is removed (`x` marks destroyed parts), edges
/// by action and result.
pub fn dot(g: &Graph) -> String {
    let mut pg: DiGraph<String, String> = DiGraph::new();
    let nodes: Vec<_> = g
        .states
        .iter()
        .map(|s| pg.add_node(g.state_label(s)))
        .collect();
    for a in &g.actions {
        for o in &a.outcomes {
            pg.add_edge(
                nodes[a.state],
                nodes[o.next],
                format!(
                    "{}: {} ({:.1})",
                    g.action_label(a),
                    o.result.name(),
                    o.reward
                ),
            );
        }
    }
    format!("{}", Dot::with_config(&pg, &[Config::GraphContentOnly]))
        .lines()
        .map(|l| format!("    {}\n", l.trim_start()))
        .fold(format!("digraph \"{}\" {{\n", g.product), |acc, l| acc + &l)
        + "}\n"
}

/// The smallest discount at which the flat model (`pomdp::flatten`) has the graph's optimum:
/// no policy gains by stalling. The graph's plans must end (the planners maximise the total,
/// undiscounted reward; an attempt that is known to fail is no option, the paper's preq on
/// the belief; the runtime gives up at its step limit), but in a discounted flat model
/// repeating a failed attempt that costs c seconds forever is worth only -c / (1 - gamma),
/// and delaying the give-up by one futile step saves (1 - gamma) x the failure penalty P. So
/// a futile step pays off exactly when c < (1 - gamma) P: with the angle grinder's 2 s
/// gripper retry and P = 600 s, gamma = 0.99 lets a policy pull at the cover for ever (-215)
/// rather than give up (-600). At gamma >= 1 - c / P (c the cheapest `not_moved` outcome) no
/// futile step pays, since every belief is worth at least -P (giving up is always there).
/// Returns 0 when nothing can fail, 1 when some failure costs nothing (no discount helps).
pub fn min_discount(g: &Graph) -> f64 {
    let penalty = g
        .actions
        .iter()
        .filter(|a| a.kind == ActionKind::GiveUp)
        .flat_map(|a| a.outcomes.iter().map(|o| -o.reward))
        .fold(g.failure_penalty, f64::max);
    let cheapest = g
        .actions
        .iter()
        .flat_map(|a| &a.outcomes)
        .filter(|o| o.result == ActionResult::NotMoved)
        .map(|o| -o.reward)
        .fold(f64::INFINITY, f64::min);
    // Without ideal feedback the flat model lets an attempt at a part that is gone take its
    // time (`pomdp::flatten`): a futile step too.
    let believable = !g.observers.feedback.as_ref().is_some_and(|f| f.is_ideal());
    let cheapest = if believable {
        g.actions
            .iter()
            .filter(|a| a.kind != ActionKind::GiveUp)
            .map(|a| a.time_s)
            .fold(cheapest, f64::min)
    } else {
        cheapest
    };
    if !cheapest.is_finite() || penalty <= 0.0 {
        return 0.0;
    }
    if cheapest <= 0.0 {
        return 1.0;
    }
    (1.0 - cheapest / penalty).max(0.0)
}

/// The discount of a flat export when none is asked for: `usual` (the planners' 0.99,
/// `solve::DISCOUNT`), or [`min_discount`] rounded up to four decimals where that is higher.
pub fn flat_discount(g: &Graph, usual: f64) -> f64 {
    let d = (min_discount(g) * 1e4).ceil() / 1e4;
    if d < 1.0 { usual.max(d) } else { usual }
}

/// A warning for a discount below [`min_discount`]: the flat model then rewards policies
/// that never finish, and its values are not the graph's.
pub fn discount_warning(g: &Graph, gamma: f64) -> Option<String> {
    let min = min_discount(g);
    (gamma < min).then(|| {
        format!(
            "at discount {gamma} the flat model rewards stalling: repeating an attempt that cannot succeed is worth more than giving up (it is not at discount {:.4} or above, the default for this graph)",
            (min * 1e4).ceil() / 1e4
        )
    })
}
