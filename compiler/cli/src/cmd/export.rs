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
    /// Discount factor for .pomdp (must be below 1).
    #[arg(long, default_value_t = 0.99)]
    gamma: f64,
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
        let text = match self.format {
            Format::Dot => dsm_runtime::export::dot(&g),
            Format::Text => dsm_runtime::export::text(&g),
            Format::Pomdp => {
                match dsm_runtime::pomdp::flatten(&g, self.scenario.as_deref(), self.gamma) {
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
