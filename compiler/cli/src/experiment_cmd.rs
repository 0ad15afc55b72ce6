//! `dsmc experiment` (the paper's Fig. 6 on any product) and `dsmc assign` (products to
//! robot systems by success probability and time).

use dsm_geometry::psi::Options;
use dsm_pipeline::experiment::{self, Capability, Config};
use dsm_runtime::model::graph::Graph;
use dsm_runtime::planner;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

fn list(s: Option<&str>) -> Vec<String> {
    s.map(|s| {
        s.split(',')
            .map(str::trim)
            .filter(|x| !x.is_empty() && *x != "all")
            .map(String::from)
            .collect()
    })
    .unwrap_or_default()
}

/// Graphs of a product on the named systems (default: its own system).
fn graphs(spec: &Path, systems: &[String], geometry: Options) -> Result<Vec<Graph>, ExitCode> {
    if systems.is_empty() {
        return Ok(vec![crate::graph_cmd::graph_of(spec, None, geometry)?]);
    }
    systems
        .iter()
        .map(|s| crate::graph_cmd::graph_of(spec, Some(s), geometry))
        .collect()
}

pub struct ExperimentArgs<'a> {
    pub spec: &'a Path,
    pub systems: Option<&'a str>,
    pub scenarios: Option<&'a str>,
    pub planners: Option<&'a str>,
    pub episodes: usize,
    pub q_episodes: usize,
    pub seed: u64,
    pub out: Option<&'a Path>,
    pub geometry: Options,
}

pub fn experiment(args: ExperimentArgs<'_>) -> ExitCode {
    let mut cfg = Config {
        scenarios: list(args.scenarios),
        episodes: args.episodes,
        q_episodes: args.q_episodes,
        seed: args.seed,
        ..Config::default()
    };
    let planners = list(args.planners);
    if !planners.is_empty() {
        cfg.planners = planners;
    }
    if let Some(bad) = cfg
        .planners
        .iter()
        .find(|p| !planner::NAMES.contains(&p.as_str()))
    {
        eprintln!(
            "error: --planners: no planner `{bad}` (planners: {})",
            planner::NAMES.join(", ")
        );
        return ExitCode::from(2);
    }
    if cfg.episodes == 0 {
        eprintln!("error: --episodes must be at least 1");
        return ExitCode::from(2);
    }
    let graphs = match graphs(args.spec, &list(args.systems), args.geometry) {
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
            eprintln!(
                "error: --scenarios: {} has no scenario `{bad}` (scenarios: {})",
                g.product,
                names.join(", ")
            );
            return ExitCode::from(2);
        }
    }
    let product = graphs.first().map_or(String::new(), |g| g.product.clone());
    let out: PathBuf = args
        .out
        .map(Path::to_path_buf)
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
                "# {product}: {} episodes per cell, seed {}\n\n{table}",
                cfg.episodes, cfg.seed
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
        if let Err(e) = crate::write_atomic(path, text) {
            eprintln!("error: cannot write {}: {e}", path.display());
            return ExitCode::from(1);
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

/// `name weight` per line, `#` comments: the share of each product among the arrivals.
fn read_mix(path: &Path) -> Result<Vec<(String, f64)>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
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

pub struct AssignArgs<'a> {
    pub products: &'a [PathBuf],
    pub systems: &'a str,
    pub mix: Option<&'a Path>,
    pub scenario: Option<&'a str>,
    pub geometry: Options,
}

pub fn assign(args: AssignArgs<'_>) -> ExitCode {
    let systems = list(Some(args.systems));
    if systems.is_empty() {
        eprintln!("error: --systems needs at least one system (e.g. A,B)");
        return ExitCode::from(2);
    }
    let mut caps = vec![];
    let mut names = vec![];
    for spec in args.products {
        for s in &systems {
            let g = match crate::graph_cmd::graph_of(spec, Some(s), args.geometry) {
                Ok(g) => g,
                Err(code) => return code,
            };
            if !names.contains(&g.product) {
                names.push(g.product.clone());
            }
            match planner::solve(&planner::Exact, &g, args.scenario) {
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
    let mix = match args.mix.map(read_mix).transpose() {
        Ok(Some(m)) => m,
        Ok(None) => names.iter().map(|n| (n.clone(), 1.0)).collect(),
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    if let Some((bad, _)) = mix.iter().find(|(n, _)| !names.contains(n)) {
        eprintln!(
            "error: the mix names `{bad}`, which is none of the products given ({})",
            names.join(", ")
        );
        return ExitCode::from(1);
    }
    let Some(a) = experiment::assign(&caps, &mix) else {
        eprintln!("error: some product cannot be solved on any of the systems");
        return ExitCode::from(1);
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
