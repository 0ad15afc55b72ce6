//! `dsmc experiment`: the paper's Fig. 6 on any product, every system x scenario x planner
//! solved and simulated; results as CSV, markdown and box plots.

use super::common::{GeometryArgs, GiveUpArg, graph_of, known_systems, list, usage, write_output};
use dsm_builder::build::GraphOptions;
use dsm_geometry::psi::Options;
use dsm_pipeline::experiment::{self, Config};
use dsm_runtime::model::graph::Graph;
use dsm_runtime::planner;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    file: PathBuf,
    /// Comma-separated systems; default: the product's own.
    #[arg(long)]
    systems: Option<String>,
    /// Comma-separated scenarios, or `all` (the default).
    #[arg(long)]
    scenarios: Option<String>,
    /// Comma-separated planners.
    // A list in one string (not a ValueEnum list) because the pipeline's Config names
    // planners and the error below lists the runtime's names, pbvi included.
    #[arg(long, default_value = "deterministic,qlearning,exact")]
    planners: String,
    /// Simulated episodes per cell (at most 1,000,000).
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    /// Q-learning's training episodes (1 to 10,000,000).
    #[arg(long, default_value_t = 5000, value_parser = super::common::q_episodes)]
    q_episodes: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// When the plans may give up; `unreachable` (the default) is the paper's. Cells where
    /// giving up economically changes the result are reported again as `PLANNER (economic)`.
    #[arg(long, value_enum, default_value_t = GiveUpArg::Unreachable)]
    give_up: GiveUpArg,
    /// Where results.csv, results.md and the plots go; default: experiment-PRODUCT/.
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    geometry: GeometryArgs,
}

/// Graphs of a product on the named systems (default: its own system).
fn graphs(spec: &Path, systems: &[String], geometry: Options) -> Result<Vec<Graph>, ExitCode> {
    let graph = |s: Option<&str>| graph_of(spec, s, geometry, GraphOptions::default());
    if systems.is_empty() {
        return Ok(vec![graph(None)?]);
    }
    systems.iter().map(|s| graph(Some(s))).collect()
}

impl Args {
    pub fn run(self) -> ExitCode {
        let mut cfg = Config {
            scenarios: list(self.scenarios.as_deref()),
            episodes: self.episodes,
            q_episodes: self.q_episodes,
            seed: self.seed,
            give_up: self.give_up.mode(),
            ..Config::default()
        };
        let planners = list(Some(&self.planners));
        if !planners.is_empty() {
            cfg.planners = planners;
        }
        if let Some(bad) = cfg
            .planners
            .iter()
            .find(|p| !planner::NAMES.contains(&p.as_str()))
        {
            return usage(format_args!(
                "--planners: no planner `{bad}` (planners: {})",
                planner::NAMES.join(", ")
            ));
        }
        if cfg.episodes == 0 {
            return usage("--episodes must be at least 1");
        }
        if cfg.episodes > super::common::MAX_EPISODES {
            return usage(format_args!(
                "--episodes {}: at most {} per cell (every episode is kept for the quantiles)",
                cfg.episodes,
                super::common::MAX_EPISODES
            ));
        }
        if let Err(code) = known_systems(&self.file, &list(self.systems.as_deref())) {
            return code;
        }
        let graphs = match graphs(
            &self.file,
            &list(self.systems.as_deref()),
            self.geometry.options(),
        ) {
            Ok(g) => g,
            Err(code) => return code,
        };
        for g in &graphs {
            if let Some(bad) = cfg
                .scenarios
                .iter()
                .find(|s| !g.scenarios.iter().any(|x| &&x.name == s))
            {
                let names: Vec<&str> = g.scenarios.iter().map(|s| s.name.as_str()).collect();
                return usage(format_args!(
                    "--scenarios: {} has no scenario `{bad}` (scenarios: {})",
                    g.product,
                    names.join(", ")
                ));
            }
        }
        let product = graphs.first().map_or(String::new(), |g| g.product.clone());
        let out: PathBuf = self
            .out
            .unwrap_or_else(|| PathBuf::from(format!("experiment-{product}")));
        if let Err(e) = std::fs::create_dir_all(&out) {
            eprintln!("error: cannot create {}: {e}", out.display());
            return ExitCode::from(1);
        }
        let (rows, skipped) = experiment::run(&graphs, &cfg);
        let table = experiment::markdown(&rows, &skipped);
        let mut files = vec![
            (out.join("results.csv"), experiment::csv(&rows)),
            (
                out.join("results.md"),
                format!(
                    "# {product}: {} episodes per cell, seed {}, give up: {}\n\n{table}",
                    cfg.episodes,
                    cfg.seed,
                    cfg.give_up.name()
                ),
            ),
        ];
        for g in &graphs {
            match experiment::plot(&rows, &g.system) {
                Ok(svg) => files.push((out.join(format!("time-{}.svg", g.system)), svg)),
                Err(e) => eprintln!("warning: no plot for system {}: {e}", g.system),
            }
        }
        for (path, text) in &files {
            if let Err(code) = write_output(path, text) {
                return code;
            }
        }
        println!(
            "{product}: {} episodes per cell, seed {}\n",
            cfg.episodes, cfg.seed
        );
        print!("{table}");
        println!(
            "\nwrote {}",
            files
                .iter()
                .map(|f| f.0.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
        ExitCode::SUCCESS
    }
}
