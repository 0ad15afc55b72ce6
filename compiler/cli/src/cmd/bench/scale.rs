//! `dsmc bench scale`: how compile and the exact planner grow with the product. A synthetic
//! family that grows like real products (a plate with k L-brackets, each held by two bolts
//! with nuts, a rod through them all: `dsm_geometry::synthetic::bracket_row`), plus any
//! specs given (e.g. AS1 from its STEP file), compiled cold (no cache) and solved exactly
//! under each of their scenarios. Sizes, times, peak heap and file sizes per product, and
//! an SVG plot of the times against the number of parts.

use super::planners::{mb_cell, measured};
use dsm_builder::build::GraphOptions;
use dsm_frontend::source::MemProvider;
use dsm_geometry::psi::Options;
use dsm_geometry::synthetic::{bracket_row, bracket_row_spec, in_memory};
use dsm_pipeline::CompileOptions;
use dsm_runtime::model::graph::Graph;
use dsm_runtime::planner::{self, Exact};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Brackets per synthetic product: 5k + 4 parts, from 14 to 204.
pub const BRACKETS: [usize; 6] = [2, 4, 8, 12, 20, 40];

/// Stuck priors of the synthetic family's scenarios (every nut alike).
const PRIORS: [f64; 3] = [0.0, 0.1, 0.4];

/// One measured product.
struct Row {
    name: String,
    parts: usize,
    in_plan: usize,
    states: usize,
    actions: usize,
    compile_ms: f64,
    compile_mb: Option<f64>,
    solve_ms: f64,
    solve_mb: Option<f64>,
    graph_bytes: usize,
    policy_bytes: usize,
    /// Expected time of the exact policy per scenario.
    times: Vec<(String, f64)>,
    /// Per scenario, solved with the graph made on demand: states expanded, states made.
    on_demand: Vec<(usize, usize)>,
}

pub fn scale(
    specs: &[PathBuf],
    brackets: &[usize],
    geometry: Options,
    plot: Option<&Path>,
) -> ExitCode {
    let options = CompileOptions {
        geometry,
        graph: GraphOptions::default(),
        cache_dir: None,
    };
    let mut rows = vec![];
    for &k in brackets {
        let (provider, path) = bracket_row_sources(k);
        let (graph, ms, mb) = measured(|| compile_in(&provider, &path, &options));
        match graph {
            Ok(g) => {
                let mut row = solved(format!("bracket_row k={k}"), g, ms, mb);
                row.on_demand = on_demand(&provider, &path, &row.times, &options);
                rows.push(row);
            }
            Err(e) => {
                eprintln!("error: bracket_row k={k}: {e}");
                return ExitCode::from(1);
            }
        }
    }
    for spec in specs {
        let (compiled, ms, mb) = measured(|| {
            dsm_pipeline::compile_spec(crate::world(), spec, None, &options).map(|c| c.graph)
        });
        match compiled {
            Ok(g) => {
                let mut row = solved(spec.display().to_string(), g, ms, mb);
                row.on_demand = on_demand(crate::world(), spec, &row.times, &options);
                rows.push(row);
            }
            Err(f) => {
                super::super::common::render_failure(&f);
                return ExitCode::from(1);
            }
        }
    }
    print_table(&rows);
    if let Some(path) = plot {
        if let Err(e) = draw(&rows, path) {
            eprintln!("error: cannot draw {}: {e}", path.display());
            return ExitCode::from(1);
        }
        println!("\nplot: {}", path.display());
    }
    ExitCode::SUCCESS
}

/// The k-bracket product's meshes and spec in memory, and the spec's path.
fn bracket_row_sources(k: usize) -> (MemProvider, PathBuf) {
    let parts = bracket_row(k);
    let provider = in_memory(&parts, "m");
    let spec = bracket_row_spec(&parts, "m", &PRIORS);
    (
        provider.with("bracket_row.dsm", spec),
        PathBuf::from("bracket_row.dsm"),
    )
}

/// Per scenario of `times` (the whole graph's exact results), the on-demand solve's
/// (states expanded, states made); it must find the same expected time.
fn on_demand(
    world: &dyn dsm_frontend::source::Provider,
    path: &Path,
    times: &[(String, f64)],
    options: &CompileOptions,
) -> Vec<(usize, usize)> {
    times
        .iter()
        .filter_map(|(s, t)| {
            let solved =
                dsm_pipeline::solve_spec_on_demand(world, path, None, Some(s), None, options)
                    .ok()?;
            let same = (solved.file.evaluation.expected_time - t).abs() < 1e-6;
            same.then_some((solved.states_expanded, solved.states_made))
        })
        .collect()
}

/// A spec compiled from `provider` (errors as one line).
fn compile_in(
    provider: &MemProvider,
    path: &Path,
    options: &CompileOptions,
) -> Result<Graph, String> {
    let checked = dsm_frontend::check(path, provider);
    let messages = |e: &[dsm_frontend::error::CheckError]| {
        e.iter()
            .map(|e| e.diagnostic().message)
            .collect::<Vec<_>>()
            .join("; ")
    };
    let model = checked.model.ok_or_else(|| messages(&checked.errors))?;
    dsm_pipeline::compile(&model, &checked.db, provider, None, options)
        .map(|(g, _, _)| g)
        .map_err(|e| messages(&e))
}

/// Solves `g` exactly under each scenario (timed together) and measures its files.
fn solved(name: String, g: Graph, compile_ms: f64, compile_mb: Option<f64>) -> Row {
    let scenarios: Vec<String> = g.scenarios.iter().map(|s| s.name.clone()).collect();
    let (files, solve_ms, solve_mb) = measured(|| {
        scenarios
            .iter()
            .map(|s| planner::solve(&Exact, &g, Some(s)))
            .collect::<Vec<_>>()
    });
    let mut times = vec![];
    let mut policy_bytes = 0;
    for (s, f) in scenarios.iter().zip(&files) {
        match f {
            Ok(f) => {
                times.push((s.clone(), f.evaluation.expected_time));
                policy_bytes = policy_bytes.max(f.to_json().len());
            }
            Err(e) => times.push((format!("{s}: {e}"), f64::NAN)),
        }
    }
    Row {
        name,
        parts: g.parts.len(),
        in_plan: g.parts.iter().filter(|p| p.in_plan).count(),
        states: g.states.len(),
        actions: g.actions.len(),
        compile_ms,
        compile_mb,
        solve_ms,
        solve_mb,
        graph_bytes: g.to_json().len(),
        policy_bytes,
        times,
        on_demand: vec![],
    }
}

fn print_table(rows: &[Row]) {
    println!(
        "| product | parts | in plan | states | actions | compile (ms) | compile peak (MB) | exact solve, all scenarios (ms) | solve peak (MB) | graph (KB) | largest policy (KB) | expected time per scenario (s) | on demand: states expanded / made per scenario |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in rows {
        let times: Vec<String> = r.times.iter().map(|(s, t)| format!("{s} {t:.1}")).collect();
        let lazy: Vec<String> = if r.on_demand.len() == r.times.len() {
            r.on_demand
                .iter()
                .map(|(e, m)| format!("{e} / {m}"))
                .collect()
        } else {
            vec!["differs from the whole graph's policy".into()]
        };
        println!(
            "| {} | {} | {} | {} | {} | {:.0} | {} | {:.0} | {} | {:.0} | {:.0} | {} | {} |",
            r.name,
            r.parts,
            r.in_plan,
            r.states,
            r.actions,
            r.compile_ms,
            mb_cell(r.compile_mb),
            r.solve_ms,
            mb_cell(r.solve_mb),
            r.graph_bytes as f64 / 1e3,
            r.policy_bytes as f64 / 1e3,
            times.join(", "),
            lazy.join(", ")
        );
    }
    if rows.iter().all(|r| r.solve_mb.is_none()) {
        println!(
            "\npeak memory: n/a in this build; to count it: `cargo run --release -p dsmc --features bench-alloc -- bench scale`"
        );
    }
}

/// Compile and solve time against parts, log-scaled time, one series each.
fn draw(rows: &[Row], path: &Path) -> Result<(), Box<dyn std::error::Error>> {
    use plotters::prelude::*;
    let max_parts = rows.iter().map(|r| r.parts).max().unwrap_or(1) as f64 * 1.05;
    let times = || {
        rows.iter()
            .flat_map(|r| [r.compile_ms, r.solve_ms])
            .filter(|t| t.is_finite())
    };
    let hi = times().fold(1.0f64, f64::max) * 2.0;
    let lo = times().fold(hi, f64::min).max(0.01) / 2.0;
    let root = SVGBackend::new(path, (720, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "dsmc bench scale: cold compile and exact solve",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0f64..max_parts, (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("parts")
        .y_desc("time (ms)")
        .draw()?;
    let series = [
        ("compile (psi + graph)", BLUE, 0usize),
        ("exact solve, 3 scenarios", RED, 1),
    ];
    for (label, color, which) in series {
        let points: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.name.starts_with("bracket_row"))
            .map(|r| {
                let t = if which == 0 { r.compile_ms } else { r.solve_ms };
                (r.parts as f64, t.max(lo))
            })
            .collect();
        chart
            .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        chart.draw_series(points.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.9))
        .draw()?;
    root.present()?;
    Ok(())
}
