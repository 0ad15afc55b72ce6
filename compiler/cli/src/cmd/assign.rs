//! `dsmc assign`: products to robot systems by success probability and expected time, and
//! the facility's throughput under a product mix.

use super::common::{GeometryArgs, fail, graph_of, list, read, usage};
use dsm_builder::build::GraphOptions;
use dsm_pipeline::experiment::{self, Capability};
use dsm_runtime::planner;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    products: Vec<PathBuf>,
    /// Comma-separated systems to choose from.
    #[arg(long)]
    systems: String,
    /// `product weight` per line: the share of each product among arrivals (default equal).
    #[arg(long)]
    mix: Option<PathBuf>,
    /// Whose priors; default: the conditions' declared priors.
    #[arg(long)]
    scenario: Option<String>,
    #[command(flatten)]
    geometry: GeometryArgs,
}

/// `name weight` per line, `#` comments: the share of each product among the arrivals.
fn read_mix(path: &Path) -> Result<Vec<(String, f64)>, String> {
    let text = read(path)?;
    let mut out = vec![];
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut parts = line.split_whitespace();
        let (Some(name), Some(w), None) = (parts.next(), parts.next(), parts.next()) else {
            return Err(format!(
                "{}:{}: expected `product weight` (e.g. `motor_one_lid 3`)",
                path.display(),
                n + 1
            ));
        };
        match w.parse::<f64>() {
            Ok(w) if w.is_finite() && w >= 0.0 => out.push((name.to_string(), w)),
            _ => {
                return Err(format!(
                    "{}:{}: `{w}` is not a non-negative weight",
                    path.display(),
                    n + 1
                ));
            }
        }
    }
    Ok(out)
}

impl Args {
    pub fn run(self) -> ExitCode {
        let systems = list(Some(&self.systems));
        if systems.is_empty() {
            return usage("--systems needs at least one system (e.g. A,B)");
        }
        let geometry = self.geometry.options();
        let scenario = self.scenario.as_deref();
        let mut caps = vec![];
        let mut names = vec![];
        for spec in &self.products {
            for s in &systems {
                let g = match graph_of(spec, Some(s), geometry, GraphOptions::default()) {
                    Ok(g) => g,
                    Err(code) => return code,
                };
                if !names.contains(&g.product) {
                    names.push(g.product.clone());
                }
                match planner::solve(&planner::Exact, &g, scenario) {
                    Ok(f) => caps.push(Capability {
                        product: g.product.clone(),
                        system: g.system.clone(),
                        expected_time: f.evaluation.expected_time,
                        success_probability: f.evaluation.success_probability,
                    }),
                    Err(e) => eprintln!("warning: {} on {s}: {e}", g.product),
                }
            }
        }
        let mix = match self.mix.as_deref().map(read_mix).transpose() {
            Ok(Some(m)) => m,
            Ok(None) => names.iter().map(|n| (n.clone(), 1.0)).collect(),
            Err(e) => return fail(e),
        };
        if let Some((bad, _)) = mix.iter().find(|(n, _)| !names.contains(n)) {
            return fail(format_args!(
                "the mix names `{bad}`, which is none of the products given ({})",
                names.join(", ")
            ));
        }
        let Some(a) = experiment::assign(&caps, &mix) else {
            return fail("some product cannot be solved on any of the systems");
        };
        println!("| product | system | why |\n|---|---|---|");
        for (p, s, why) in &a.choice {
            println!("| {p} | {s} | {why} |");
        }
        println!(
            "\nexpected facility throughput: {:.1} successful disassemblies per hour (systems in parallel; {} is the bottleneck)",
            a.throughput_per_hour, a.bottleneck
        );
        ExitCode::SUCCESS
    }
}
