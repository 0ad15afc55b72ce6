//! `dsmc compile` and `dsmc export`: the POMDP graph from the command line.

use dsm_builder::build::GraphOptions;
use dsm_frontend::diagnostic::{self, Diagnostic};
use dsm_frontend::error::CheckError;
use dsm_geometry::psi::Options;
use dsm_runtime::model::graph::Graph;
use dsm_runtime::planner;
use dsm_runtime::policy::{PolicyFile, Progress, Rule};
use std::io::IsTerminal;
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

fn show(diags: &[Diagnostic], db: &dsm_frontend::source::SourceDb) {
    eprint!(
        "{}",
        diagnostic::render(diags, db, std::io::stderr().is_terminal())
    );
}

pub struct CompileArgs<'a> {
    pub file: &'a Path,
    pub system: Option<&'a str>,
    pub output: Option<&'a Path>,
    pub geometry: Options,
    pub graph: GraphOptions,
    pub json: bool,
    pub cache: bool,
}

pub fn compile(args: CompileArgs<'_>) -> ExitCode {
    let t0 = Instant::now();
    let checked = dsm_frontend::check(args.file, crate::world());
    let t_check = t0.elapsed();
    let diags = checked.diagnostics();
    let Some(model) = checked.model else {
        show(&diags, &checked.db);
        return ExitCode::from(1);
    };
    let cache_dir = args
        .file
        .parent()
        .map(|d| d.join(".dsm-cache"))
        .filter(|_| args.cache);
    let result = dsm_pipeline::compile(
        &model,
        &checked.db,
        crate::world(),
        args.system,
        &dsm_pipeline::CompileOptions {
            geometry: args.geometry,
            graph: args.graph,
            cache_dir: cache_dir.clone(),
        },
    );
    let (graph, warnings, timings) = match result {
        Ok(r) => r,
        Err(errors) => {
            let all: Vec<Diagnostic> = diags
                .into_iter()
                .chain(errors.iter().map(CheckError::diagnostic))
                .collect();
            show(&all, &checked.db);
            return ExitCode::from(1);
        }
    };
    let all: Vec<Diagnostic> = diags
        .into_iter()
        .chain(warnings.iter().map(CheckError::diagnostic))
        .collect();
    show(&all, &checked.db);
    let default_out;
    let out = match args.output {
        Some(o) => o,
        None => {
            default_out = args
                .file
                .with_extension(format!("{}.graph.json", graph.system));
            &default_out
        }
    };
    if let Err(e) = crate::write_atomic(out, &graph.to_json()) {
        eprintln!("error: cannot write {}: {e}", out.display());
        return ExitCode::from(1);
    }
    let summary = serde_json::json!({
        "product": graph.product,
        "system": graph.system,
        "output": out.to_string_lossy(),
        "parts": graph.parts.len(),
        "hidden_variables": graph.hidden.len(),
        "actions": graph.actions.len(),
        "states": graph.states.len(),
        "edges": graph.edges(),
        "time_ms": {
            "check": t_check.as_secs_f64() * 1e3,
            "geometry": timings.geometry.as_secs_f64() * 1e3,
            "graph": timings.graph.as_secs_f64() * 1e3,
        },
    });
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&summary).unwrap_or_default()
        );
    } else {
        println!(
            "{} on system {}: {} parts, {} hidden variables, {} states, {} actions, {} edges -> {}",
            graph.product,
            graph.system,
            graph.parts.len(),
            graph.hidden.len(),
            graph.states.len(),
            graph.actions.len(),
            graph.edges(),
            out.display()
        );
        println!(
            "time: check {:.0} ms, geometry {:.0} ms, graph {:.0} ms",
            t_check.as_secs_f64() * 1e3,
            timings.geometry.as_secs_f64() * 1e3,
            timings.graph.as_secs_f64() * 1e3
        );
    }
    ExitCode::SUCCESS
}

pub fn load_graph(path: &Path) -> Result<Graph, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    Graph::from_json(&text).map_err(|e| format!("{}: {e}", path.display()))
}

pub fn export(
    graph: &Path,
    format: &str,
    scenario: Option<&str>,
    gamma: f64,
    output: Option<&Path>,
) -> ExitCode {
    let g = match load_graph(graph) {
        Ok(g) => g,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let text = match format {
        "dot" => Ok(dsm_runtime::export::dot(&g)),
        "text" => Ok(dsm_runtime::export::text(&g)),
        _ => dsm_runtime::pomdp::flatten(&g, scenario, gamma)
            .map(|m| m.to_text())
            .map_err(|e| e.to_string()),
    };
    let text = match text {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    match output {
        Some(o) => {
            if let Err(e) = crate::write_atomic(o, &text) {
                eprintln!("error: cannot write {}: {e}", o.display());
                return ExitCode::from(1);
            }
        }
        None => print!("{text}"),
    }
    ExitCode::SUCCESS
}

/// Writes a JSON document atomically; on failure, says so and gives the exit code.
fn write_json(out: &Path, doc: &serde_json::Value) -> Result<(), ExitCode> {
    let text = serde_json::to_string_pretty(doc).unwrap_or_default() + "\n";
    crate::write_atomic(out, &text).map_err(|e| {
        eprintln!("error: cannot write {}: {e}", out.display());
        ExitCode::from(1)
    })
}

pub struct SolveArgs<'a> {
    pub input: &'a Path,
    pub system: Option<&'a str>,
    pub scenario: Option<&'a str>,
    pub planner: &'a str,
    pub q: dsm_runtime::solve::qlearning::Config,
    pub gamma: f64,
    pub output: Option<&'a Path>,
    pub json: bool,
    pub symmetry: bool,
    pub geometry: Options,
}

/// A graph from a compiled file, or compiled now from a `.dsm` spec (psi cached).
pub(crate) fn graph_of(
    input: &Path,
    system: Option<&str>,
    geometry: Options,
) -> Result<Graph, ExitCode> {
    graph_opts(input, system, geometry, GraphOptions::default())
}

/// A spec's graph on its own system with these graph options.
pub(crate) fn graph_with(
    input: &Path,
    geometry: Options,
    opts: GraphOptions,
) -> Result<Graph, ExitCode> {
    graph_opts(input, None, geometry, opts)
}

fn graph_opts(
    input: &Path,
    system: Option<&str>,
    geometry: Options,
    opts: GraphOptions,
) -> Result<Graph, ExitCode> {
    if input.extension().is_some_and(|e| e == "json") {
        return load_graph(input).map_err(|e| {
            eprintln!("error: {e}");
            ExitCode::from(1)
        });
    }
    let checked = dsm_frontend::check(input, crate::world());
    let diags = checked.diagnostics();
    let Some(model) = checked.model else {
        show(&diags, &checked.db);
        return Err(ExitCode::from(1));
    };
    let cache_dir = input.parent().map(|d| d.join(".dsm-cache"));
    match dsm_pipeline::compile(
        &model,
        &checked.db,
        crate::world(),
        system,
        &dsm_pipeline::CompileOptions {
            geometry,
            graph: opts,
            cache_dir,
        },
    ) {
        Ok((g, _, _)) => Ok(g),
        Err(errors) => {
            let all: Vec<Diagnostic> = diags
                .into_iter()
                .chain(errors.iter().map(CheckError::diagnostic))
                .collect();
            show(&all, &checked.db);
            Err(ExitCode::from(1))
        }
    }
}

/// `dsmc solve MODEL.pomdp --planner pbvi`: a Cassandra file solved at its start belief.
fn solve_pomdp_file(args: &SolveArgs<'_>) -> ExitCode {
    let text = match std::fs::read_to_string(args.input) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: cannot read {}: {e}", args.input.display());
            return ExitCode::from(1);
        }
    };
    let model = match dsm_runtime::pomdp::parse(&text) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("error: {}: {e}", args.input.display());
            return ExitCode::from(1);
        }
    };
    if args.planner != "pbvi" {
        eprintln!("error: a .pomdp file is solved with `--planner pbvi`");
        return ExitCode::from(2);
    }
    pbvi_report(args, &model, None)
}

fn pbvi_report(
    args: &SolveArgs<'_>,
    model: &dsm_runtime::pomdp::Pomdp,
    g: Option<&Graph>,
) -> ExitCode {
    let t = Instant::now();
    let p = match dsm_runtime::solve::pbvi::solve(model, Default::default()) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let summary = serde_json::json!({
        "planner": "pbvi",
        "product": g.map(|g| g.product.clone()),
        "scenario": args.scenario,
        "discount": model.discount,
        "value": p.lower,
        "lower": p.lower,
        "upper": p.upper,
        "beliefs": p.beliefs,
        "alpha_vectors": p.alphas.len(),
        "first_action": p.action(&model.start).map(|a| model.actions[a].clone()),
        "solve_ms": t.elapsed().as_secs_f64() * 1e3,
    });
    if let Some(out) = args.output {
        let mut doc = summary.clone();
        doc["alphas"] = serde_json::json!(
            p.alphas
                .iter()
                .map(|(a, v)| serde_json::json!({"action": model.actions[*a], "vector": v}))
                .collect::<Vec<_>>()
        );
        if let Err(code) = write_json(out, &doc) {
            return code;
        }
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&summary).unwrap_or_default()
        );
    } else {
        println!(
            "pbvi: value at the start belief in [{:.4}, {:.4}] (discount {}), {} beliefs",
            p.lower, p.upper, model.discount, p.beliefs
        );
    }
    ExitCode::SUCCESS
}

pub fn solve(args: SolveArgs<'_>) -> ExitCode {
    if args
        .input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("pomdp"))
    {
        return solve_pomdp_file(&args);
    }
    let opts = GraphOptions {
        symmetry: args.symmetry,
        ..GraphOptions::default()
    };
    let g = match graph_opts(args.input, args.system, args.geometry, opts) {
        Ok(g) => g,
        Err(code) => return code,
    };
    if g.priors(args.scenario).is_none() {
        let names: Vec<&str> = g.scenarios.iter().map(|s| s.name.as_str()).collect();
        eprintln!(
            "error: no scenario `{}` (scenarios: {})",
            args.scenario.unwrap_or(""),
            names.join(", ")
        );
        return ExitCode::from(2);
    }
    let Some(planner) = planner::by_name(args.planner, args.q, args.gamma) else {
        eprintln!(
            "error: no planner `{}` (planners: {})",
            args.planner,
            planner::NAMES.join(", ")
        );
        return ExitCode::from(2);
    };
    let file = match planner::solve(planner.as_ref(), &g, args.scenario) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    if let Some(out) = args.output {
        if let Err(e) = crate::write_atomic(out, &file.to_json()) {
            eprintln!("error: cannot write {}: {e}", out.display());
            return ExitCode::from(1);
        }
    }
    let summary = policy_summary(&file);
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&summary).unwrap_or_default()
        );
    } else {
        let e = file.evaluation;
        let bounds = match (file.lower, file.upper) {
            (Some(l), Some(u)) => format!(", discounted value in [{l:.1}, {u:.1}]"),
            _ => String::new(),
        };
        println!(
            "{} on {} / {}, scenario {}: expected time {:.1} s (std {:.1} s), success {:.1} %, value {:.1}{bounds} ({})",
            file.planner,
            g.product,
            g.system,
            args.scenario.unwrap_or("(declared priors)"),
            e.expected_time,
            e.std_time,
            100.0 * e.success_probability,
            e.value,
            file.evaluation_method,
        );
    }
    ExitCode::SUCCESS
}

/// The documented summary of a policy (docs/planners.md): what `solve --json` prints.
pub fn policy_summary(file: &PolicyFile) -> serde_json::Value {
    let g = &file.graph;
    let exec = file.executor();
    let first = exec.act(&Progress::new(file)).map(|k| k.label(g));
    let mut v = serde_json::json!({
        "planner": file.planner,
        "product": g.product,
        "system": g.system,
        "scenario": file.scenario,
        "value": file.evaluation.value,
        "total_reward": file.evaluation.total_reward,
        "expected_time": file.evaluation.expected_time,
        "std_time": file.evaluation.std_time,
        "success_probability": file.evaluation.success_probability,
        "lower": file.lower,
        "upper": file.upper,
        "evaluation_method": file.evaluation_method,
        "first_action": first,
        "solve_ms": file.solve_ms,
    });
    if let Rule::Exact {
        branches,
        decisions,
    } = &file.rule
    {
        v["first_actions"] = serde_json::json!(
            branches
                .iter()
                .enumerate()
                .map(|(b, br)| {
                    let a = decisions
                        .iter()
                        .find(|d| d.branch == b && d.state == g.start && d.known_vars.is_empty())
                        .and_then(|d| d.action)
                        .map(|a| g.action_label(&g.actions[a]));
                    serde_json::json!({"readings": br.readings, "probability": br.probability, "action": a})
                })
                .collect::<Vec<_>>()
        );
        v["decisions"] = serde_json::json!(decisions.len());
    }
    v
}
