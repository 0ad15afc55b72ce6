//! Exports of a graph for other tools: Graphviz DOT (through petgraph).

use crate::model::graph::Graph;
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
