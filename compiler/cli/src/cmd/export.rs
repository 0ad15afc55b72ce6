//! `dsmc export`: a compiled graph as text, Graphviz DOT, or a flat Cassandra `.pomdp`.

use super::common::{fail, load_graph, write_output};
use clap::ValueEnum;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    graph: PathBuf,
    #[arg(long, value_enum)]
    format: Format,
    /// The scenario whose priors form the start belief (.pomdp); default: declared priors.
    #[arg(long)]
    scenario: Option<String>,
    /// Discount factor for .pomdp (below 1); default 0.99, or higher where the graph needs
    /// it for stalling not to pay (`dsm_runtime::export::min_discount`).
    #[arg(long)]
    gamma: Option<f64>,
    #[arg(short, long)]
    output: Option<PathBuf>,
}

#[derive(Clone, Copy, ValueEnum)]
enum Format {
    /// A line per state and action, for people.
    Text,
    Dot,
    Pomdp,
}

impl Args {
    pub fn run(self) -> ExitCode {
        let g = match load_graph(&self.graph) {
            Ok(g) => g,
            Err(e) => return fail(e),
        };
        if g.priors(self.scenario.as_deref()).is_none() {
            let names: Vec<&str> = g.scenarios.iter().map(|s| s.name.as_str()).collect();
            return super::common::usage(format_args!(
                "--scenario: {} has no scenario `{}` (scenarios: {})",
                self.graph.display(),
                self.scenario.as_deref().unwrap_or(""),
                names.join(", ")
            ));
        }
        let text = match self.format {
            Format::Dot => dsm_runtime::export::dot(&g),
            Format::Text => dsm_runtime::export::text(&g),
            Format::Pomdp => {
                let gamma = self.gamma.unwrap_or_else(|| {
                    dsm_runtime::export::flat_discount(&g, dsm_runtime::solve::DISCOUNT)
                });
                if let Some(w) = dsm_runtime::export::discount_warning(&g, gamma) {
                    eprintln!("warning: {w}");
                }
                // Only what the scenario can reach: a condition at prior 0 or 1 is a
                // constant, and states no assignment leads to are left out.
                let layout = dsm_runtime::pomdp::Layout::Reachable;
                match dsm_runtime::pomdp::flatten_as(&g, self.scenario.as_deref(), gamma, layout) {
                    Ok(m) => m.to_text(),
                    Err(e) => return fail(e),
                }
            }
        };
        match &self.output {
            Some(o) => match write_output(o, &text) {
                Ok(()) => ExitCode::SUCCESS,
                Err(code) => code,
            },
            None => {
                print!("{text}");
                ExitCode::SUCCESS
            }
        }
    }
}
