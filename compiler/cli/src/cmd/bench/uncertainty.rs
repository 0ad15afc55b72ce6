//! `dsmc bench uncertainty`: the exact planner against the number of independent doubts.
//! The one-cover family (`dsm_geometry::synthetic::cover`: a cover held by N screws, each
//! with its own stuck prior, a mill as the fallback) for each N: the search within a budget
//! (lower and upper bound on the optimal total reward, the gap, beliefs weighed and
//! completed, time and peak heap), the search without a budget (the optimum, proven), and
//! side by side the enumeration it replaces - the whole graph compiled, then solved exactly
//! - up to [`FULL_GRAPH_UP_TO`] screws (beyond, about 2^N states: minutes and gigabytes).

use super::planners::{mb_cell, measured};
use dsm_frontend::source::MemProvider;
use dsm_geometry::psi::Options;
use dsm_geometry::synthetic::{cover, cover_spec, in_memory};
use dsm_pipeline::{CompileOptions, SolvedOnDemand};
use dsm_runtime::policy::Rule;
use dsm_runtime::solve::exact;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Screws per product the bench measures by default.
pub const SCREWS: [usize; 8] = [4, 8, 12, 14, 16, 20, 30, 40];

/// Beliefs weighed at most by the budgeted search.
pub const BUDGET: usize = 2_000;

/// The whole graph is compiled and solved only up to this many screws.
const FULL_GRAPH_UP_TO: usize = 10;

/// The N-screw cover's meshes and spec in memory, and the spec's path.
pub fn cover_sources(n: usize) -> (MemProvider, PathBuf) {
    let parts = cover(n);
    let provider = in_memory(&parts, "m");
    let path = PathBuf::from(format!("cover_{n}.dsm"));
    (provider.with(path.clone(), cover_spec(&parts, "m")), path)
}

/// One solve's figures.
struct Figures {
    lower: f64,
    upper: f64,
    expansions: usize,
    completions: usize,
    first: String,
    search_ms: f64,
    mb: Option<f64>,
}

fn solve(
    world: &MemProvider,
    path: &Path,
    options: &CompileOptions,
    budget: Option<usize>,
) -> Result<Figures, String> {
    let search = exact::Options {
        max_expansions: budget,
    };
    let (solved, _, mb) = measured(|| {
        dsm_pipeline::solve_spec_on_demand_with(world, path, None, None, None, options, search)
    });
    let solved: SolvedOnDemand = solved.map_err(|e| match e {
        dsm_pipeline::SolveSpecError::Solve(e) => e.to_string(),
        _ => "the spec does not check".into(),
    })?;
    let file = &solved.file;
    let Rule::Exact {
        search: Some(s), ..
    } = &file.rule
    else {
        return Err("not an exact policy".into());
    };
    let g = &file.graph;
    let first = file
        .executor()
        .act(&dsm_runtime::policy::Progress::new(file))
        .map_or("-".into(), |k| k.label(g));
    Ok(Figures {
        lower: file.evaluation.total_reward,
        upper: s.upper,
        expansions: s.expansions,
        completions: s.completions,
        first,
        search_ms: solved.timings.graph.as_secs_f64() * 1e3,
        mb,
    })
}

/// The enumeration: the whole graph compiled and solved exactly - its optimum, states, time
/// (compile and solve) and peak heap, as a table's cells.
fn full_graph(world: &MemProvider, path: &Path, options: &CompileOptions) -> String {
    let (result, ms, mb) = measured(|| {
        let checked = dsm_frontend::check(path, world);
        let model = checked.model.ok_or("the spec does not check")?;
        let (g, _, _) = dsm_pipeline::compile(&model, &checked.db, world, None, options)
            .map_err(|_| "does not compile")?;
        let file = dsm_runtime::planner::solve(&dsm_runtime::planner::Exact, &g, None)
            .map_err(|_| "does not solve")?;
        Ok::<_, &str>((file.evaluation.total_reward, g.states.len()))
    });
    match result {
        Ok((value, states)) => format!("{value:.3} | {states} | {ms:.0} | {} |", mb_cell(mb)),
        Err(e) => format!("error: {e} | | | |"),
    }
}

pub fn uncertainty(screws: &[usize], budget: usize, geometry: Options) -> ExitCode {
    let options = CompileOptions {
        geometry,
        cache_dir: None,
        ..CompileOptions::default()
    };
    println!(
        "one cover, N screws with distinct stuck priors (0.5-8 %), mill as the fallback; exact planner on demand, budget {budget} beliefs (`--max-expansions`); bounds on the optimal expected total reward (s)\n"
    );
    println!(
        "| N | lower (policy) | upper | gap | beliefs weighed | completed | search ms | peak MB | first action | unlimited: optimum | beliefs | search ms | peak MB | full graph: optimum | states | compile + solve ms | peak MB |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut code = ExitCode::SUCCESS;
    for &n in screws {
        let (world, path) = cover_sources(n);
        let budgeted = match solve(&world, &path, &options, Some(budget)) {
            Ok(f) => f,
            Err(e) => {
                println!("| {n} | error: {e} |");
                code = ExitCode::from(1);
                continue;
            }
        };
        let gap = budgeted.upper - budgeted.lower;
        let rel = gap / budgeted.lower.abs().max(budgeted.upper.abs()).max(1e-12);
        let unlimited = match solve(&world, &path, &options, None) {
            Ok(f) => format!(
                "{:.3} | {} | {:.0} | {} |",
                f.lower,
                f.expansions,
                f.search_ms,
                mb_cell(f.mb)
            ),
            Err(e) => format!("error: {e} | | | |"),
        };
        let full = if n <= FULL_GRAPH_UP_TO {
            full_graph(&world, &path, &options)
        } else {
            "not run (about 2^N states) | | | |".into()
        };
        println!(
            "| {n} | {:.3} | {:.3} | {:.3} ({:.2} %) | {} | {} | {:.0} | {} | {} | {unlimited} {full}",
            budgeted.lower,
            budgeted.upper,
            gap,
            100.0 * rel,
            budgeted.expansions,
            budgeted.completions,
            budgeted.search_ms,
            mb_cell(budgeted.mb),
            budgeted.first,
        );
    }
    code
}
