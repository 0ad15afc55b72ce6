//! `dsmc bench uncertainty`: the exact planner against the number of independent doubts.
//! The cover family (`dsm_geometry::synthetic::covers`: K covers side by side over a core,
//! each held by N screws, each screw with its own stuck prior, a mill as the fallback, the
//! core possibly glued) for each N: the search within a budget (lower and upper bound on
//! the optimal total reward, the gap, beliefs weighed and completed, time and peak heap),
//! the search within [`LARGE`] times the budget (the optimum where its gap is 0), and side
//! by side the enumeration it replaces - the whole graph compiled, then solved exactly - up
//! to [`FULL_GRAPH_UP_TO`] conditions (beyond, about 2^k states: minutes and gigabytes).

use super::planners::{mb_cell, measured};
use dsm_frontend::source::MemProvider;
use dsm_geometry::psi::Options;
use dsm_geometry::synthetic::{CoversSpec, covers, covers_spec, in_memory};
use dsm_pipeline::{CompileOptions, SolvedOnDemand};
use dsm_runtime::policy::Rule;
use dsm_runtime::solve::exact;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Screws per product the bench measures by default.
pub const SCREWS: [usize; 8] = [4, 8, 12, 14, 16, 20, 30, 40];

/// Beliefs weighed at most by the budgeted search.
pub const BUDGET: usize = 2_000;

/// The second search's budget, in budgets: large enough to close the gap wherever the
/// first search nearly did, bounded so that the bench always ends.
pub const LARGE: usize = 100;

/// The whole graph is compiled and solved only up to this many conditions.
const FULL_GRAPH_UP_TO: usize = 10;

/// At most this many covers and screws per cover: beyond, the product is no longer a
/// benchmark of doubts but of geometry.
const MAX_COVERS: usize = 8;
const MAX_SCREWS: usize = 64;

/// The products a run measures: `covers` covers, each held by `n` screws for each `n`.
pub struct Family {
    pub covers: usize,
    pub screws: Vec<usize>,
    /// The prior that the core is glued to the tray, if it may be.
    pub glued: Option<f64>,
    /// Each cover's value (what cutting it loses), seconds.
    pub cover_value_s: f64,
    /// How often the screwdriver slips on a free screw.
    pub slip: f64,
}

/// The covers' value by default: three cuts (1,986 s) cost more than the core is worth
/// (1,000 s), so that giving up competes with cutting.
pub const COVER_VALUE_S: f64 = 600.0;

impl Family {
    /// Why the family cannot be built, in words.
    fn refused(&self) -> Option<String> {
        if !(1..=MAX_COVERS).contains(&self.covers) {
            return Some(format!("`--covers` must be 1..={MAX_COVERS}"));
        }
        if self.screws.iter().any(|n| !(1..=MAX_SCREWS).contains(n)) {
            return Some(format!("`--screws` must each be 1..={MAX_SCREWS}"));
        }
        if self.glued.is_some_and(|q| !(0.0..=1.0).contains(&q)) {
            return Some("`--glued` is a probability: 0..=1".into());
        }
        if !(0.0..1.0).contains(&self.slip) {
            return Some("`--slip` is a probability: 0 to below 1".into());
        }
        if !(0.0..=1e6).contains(&self.cover_value_s) {
            return Some("`--cover-value` is in seconds: 0..=1000000".into());
        }
        None
    }

    /// The product with `n` screws a cover: its meshes and spec in memory, the spec's path.
    pub fn sources(&self, n: usize) -> (MemProvider, PathBuf) {
        let parts = covers(self.covers, n);
        let provider = in_memory(&parts, "m");
        let path = PathBuf::from(format!("covers_{}x{n}.dsm", self.covers));
        let extra = CoversSpec {
            glued: self.glued,
            cover_value_s: self.cover_value_s,
            screwdriver_success: 1.0 - self.slip,
            ..CoversSpec::default()
        };
        (
            provider.with(path.clone(), covers_spec(&parts, "m", &extra)),
            path,
        )
    }

    /// The number of uncertain conditions with `n` screws a cover.
    fn conditions(&self, n: usize) -> usize {
        self.covers * n + usize::from(self.glued.is_some())
    }
}

/// One solve's figures.
struct Figures {
    lower: f64,
    upper: f64,
    expansions: usize,
    completions: usize,
    first: String,
    search_ms: f64,
    /// psi of the product (computed afresh, no cache), before the search.
    psi_ms: f64,
    /// States the search made (expanded, or reached as an outcome of an expanded one).
    states: usize,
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
        psi_ms: solved.timings.geometry.as_secs_f64() * 1e3,
        states: solved.states_made,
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

pub fn uncertainty(family: &Family, budget: usize, geometry: Options) -> ExitCode {
    if let Some(why) = family.refused() {
        eprintln!("error: {why}");
        return ExitCode::from(2);
    }
    let options = CompileOptions {
        geometry,
        cache_dir: None,
        ..CompileOptions::default()
    };
    let mut glue = family.glued.map_or(String::new(), |q| {
        format!(", the core glued with prior {q}")
    });
    if family.slip > 0.0 {
        glue += &format!(
            ", a screwdriver that slips {} % of the time",
            100.0 * family.slip
        );
    }
    let large = budget.saturating_mul(LARGE);
    println!(
        "{} cover(s) side by side, each worth {} s, each held by N screws with distinct stuck priors (0.5-8 %), mill as the fallback{glue}; exact planner on demand, budget {budget} beliefs (`--max-expansions`) and {large}; bounds on the optimal expected total reward (s): exact values of the model, the optimum where the gap is 0\n",
        family.covers, family.cover_value_s
    );
    println!(
        "| N | conditions | lower (policy) | upper | gap | beliefs weighed | completed | psi ms | search ms | peak MB | first action | budget {large}: lower | upper | beliefs | states made | search ms | peak MB | full graph: optimum | states | compile + solve ms | peak MB |"
    );
    println!(
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let mut code = ExitCode::SUCCESS;
    for &n in &family.screws {
        let (world, path) = family.sources(n);
        let k = family.conditions(n);
        let budgeted = match solve(&world, &path, &options, Some(budget)) {
            Ok(f) => f,
            Err(e) => {
                println!("| {n} | {k} | error: {e} |");
                code = ExitCode::from(1);
                continue;
            }
        };
        let large = match solve(&world, &path, &options, Some(large)) {
            Ok(f) => format!(
                "{:.3} | {:.3} | {} | {} | {:.0} | {} |",
                f.lower,
                f.upper,
                f.expansions,
                f.states,
                f.search_ms,
                mb_cell(f.mb)
            ),
            Err(e) => format!("error: {e} | | | | | |"),
        };
        let full = if k <= FULL_GRAPH_UP_TO {
            full_graph(&world, &path, &options)
        } else {
            "not run (about 2^k states) | | | |".into()
        };
        println!(
            "| {n} | {k} | {:.3} | {:.3} | {} | {} | {} | {:.0} | {:.0} | {} | {} | {large} {full}",
            budgeted.lower,
            budgeted.upper,
            gap_cell(budgeted.lower, budgeted.upper),
            budgeted.expansions,
            budgeted.completions,
            budgeted.psi_ms,
            budgeted.search_ms,
            mb_cell(budgeted.mb),
            budgeted.first,
        );
    }
    code
}

/// The gap between the bounds, absolute and relative to the larger of them.
fn gap_cell(lower: f64, upper: f64) -> String {
    let gap = upper - lower;
    let rel = gap / lower.abs().max(upper.abs()).max(1e-12);
    format!("{gap:.3} ({:.2} %)", 100.0 * rel)
}
