//! `dsmc explain`: why the plan is what it is - per target the cheapest way and what waits
//! for what, why an unreachable target stays (the parts that hold it, the capability
//! missing), and why the solved policy takes each decision that matters over the best
//! alternative. The words come from `dsm_pipeline::explain`; this only reads and prints.

use super::common::{
    GeometryArgs, PlannerArgs, PlannerKind, cache_dir, fail, print_json, render_failure,
};
use super::common::{load_graph, usage};
use dsm_builder::build::GraphOptions;
use dsm_pipeline::explain::{self, Held};
use dsm_runtime::model::graph::Graph;
use dsm_runtime::planner;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// A `.dsm` spec (compiled on the fly, psi cached) or a `.graph.json`.
    input: PathBuf,
    /// The robot cell; default: the product's `system`.
    #[arg(long)]
    system: Option<String>,
    /// Whose priors; default: the conditions' declared priors.
    #[arg(long)]
    scenario: Option<String>,
    /// The policy whose decisions are explained (`--planner`) and Q-learning's training.
    #[command(flatten)]
    planner: PlannerArgs,
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    geometry: GeometryArgs,
}

impl Args {
    pub fn run(self) -> ExitCode {
        let (g, held, out_of_reach) = match self.graph() {
            Ok(x) => x,
            Err(code) => return code,
        };
        let scenario = self.scenario.as_deref();
        if g.priors(scenario).is_none() {
            let names: Vec<&str> = g.scenarios.iter().map(|s| s.name.as_str()).collect();
            return usage(format_args!(
                "no scenario `{}` (scenarios: {})",
                scenario.unwrap_or(""),
                names.join(", ")
            ));
        }
        let gamma = dsm_runtime::export::flat_discount(&g, dsm_runtime::solve::DISCOUNT);
        // An explanation weighs the actions the policy does not take: the exact policy keeps
        // the whole graph here (a policy file written by `solve` keeps only what it reaches).
        let planner = match self.planner.planner {
            PlannerKind::Exact => Box::new(planner::ExactWholeGraph),
            _ => self.planner.planner(gamma),
        };
        let policy = match planner::solve(planner.as_ref(), &g, scenario) {
            Ok(p) => p,
            Err(e) => return fail(e),
        };
        let mut e = explain::explain(&policy, held);
        e.out_of_reach = out_of_reach;
        if self.json {
            print_json(&e.json());
        } else {
            print!("{}", e.text());
        }
        ExitCode::SUCCESS
    }

    /// The graph, and for a spec the chains that hold unreachable targets and the tools
    /// out of reach.
    fn graph(&self) -> Result<(Graph, Vec<Held>, Vec<String>), ExitCode> {
        if self.input.extension().is_some_and(|e| e == "json") {
            return load_graph(&self.input)
                .map(|g| (g, vec![], vec![]))
                .map_err(fail);
        }
        let options = dsm_pipeline::CompileOptions {
            geometry: self.geometry.options(),
            graph: GraphOptions::default(),
            cache_dir: cache_dir(&self.input, true),
        };
        match dsm_pipeline::compile_spec(
            crate::world(),
            &self.input,
            self.system.as_deref(),
            &options,
        ) {
            Ok(c) => {
                super::common::render_input_warnings(&c.warnings, &c.db);
                let held = explain::held_from(&c.warnings);
                Ok((c.graph, held, c.out_of_reach))
            }
            Err(f) => {
                render_failure(&f);
                Err(ExitCode::from(1))
            }
        }
    }
}
