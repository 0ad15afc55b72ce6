//! `dsmc bench planners` on flat models: SARSOP and PBVI side by side on Cassandra files
//! (against the reference values of a `VALUES.md` next to them), and on the N-screw lid
//! family in a noisy cell (a screwdriver that slips, a pose check that misses).

use super::planners::measured;
use crate::cmd::common::graph_of;
use dsm_builder::build::GraphOptions;
use dsm_geometry::psi::Options;
use dsm_runtime::planner::{self, Planner};
use dsm_runtime::pomdp::Pomdp;
use dsm_runtime::solve::{pbvi, sarsop};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Whether a bench input is a flat model: a `.pomdp` file or a folder holding some.
pub fn is_flat(path: &Path) -> bool {
    path.is_dir() || has_pomdp_extension(path)
}

fn has_pomdp_extension(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("pomdp"))
}

/// The `.pomdp` files of the inputs (a folder's in name order).
fn files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, String> {
    let mut out = vec![];
    for p in inputs {
        if p.is_dir() {
            let entries = std::fs::read_dir(p).map_err(|e| format!("{}: {e}", p.display()))?;
            let mut found: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| has_pomdp_extension(f))
                .collect();
            found.sort();
            out.extend(found);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// Reference values from a `VALUES.md` table in the file's folder: the row naming the
/// file, its lower and upper columns (SARSOP's) and the exact one where it is a number.
fn reference(file: &Path) -> Option<(f64, f64, Option<f64>)> {
    let name = file.file_name()?.to_str()?;
    let text = std::fs::read_to_string(file.parent()?.join("VALUES.md")).ok()?;
    text.lines().find_map(|l| {
        let cells: Vec<&str> = l.split('|').map(str::trim).collect();
        if cells.get(1) != Some(&name) {
            return None;
        }
        let num = |i: usize| cells.get(i).and_then(|c| c.parse::<f64>().ok());
        Some((num(3)?, num(4)?, num(5)))
    })
}

/// SARSOP (to its default gap, 1e-3) and PBVI (its default budget) on each flat model.
pub fn pomdp_files(inputs: &[PathBuf]) -> ExitCode {
    let files = match files(inputs) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    println!(
        "## flat models: SARSOP to a gap of 1e-3 and PBVI, against the reference values (VALUES.md beside the files)\n"
    );
    println!(
        "| model | states | reference lower - upper (exact) | sarsop lower - upper | backups | sarsop (ms) | within the reference | pbvi lower - upper | pbvi (ms) |\n|---|---|---|---|---|---|---|---|---|"
    );
    for file in &files {
        let model = match std::fs::read_to_string(file)
            .map_err(|e| e.to_string())
            .and_then(|t| dsm_runtime::pomdp::parse(&t).map_err(|e| e.to_string()))
        {
            Ok(m) => m,
            Err(e) => {
                eprintln!("error: {}: {e}", file.display());
                return ExitCode::from(1);
            }
        };
        flat_row(file, &model);
    }
    ExitCode::SUCCESS
}

fn flat_row(file: &Path, model: &Pomdp) {
    let name = file
        .file_name()
        .map_or(String::new(), |n| n.to_string_lossy().into());
    let refs = reference(file);
    let ref_cell = refs.map_or("-".to_string(), |(l, u, e)| {
        let exact = e.map_or(String::new(), |e| format!(" ({e})"));
        format!("{l} - {u}{exact}")
    });
    let (s, s_ms, _) = measured(|| sarsop::solve(model, sarsop::Config::default()));
    let (s_cell, backups, within) = match &s {
        Ok(p) => {
            // Within: SARSOP's bounds and ours overlap, up to the two precisions (1e-3).
            let within = refs.map_or("-", |(l, u, _)| {
                if p.lower <= u + 1e-3 && p.upper >= l - 1e-3 {
                    "yes"
                } else {
                    "NO"
                }
            });
            (
                format!("{:.5} - {:.5}", p.lower, p.upper),
                p.backups.to_string(),
                within,
            )
        }
        Err(e) => (format!("refused: {e}"), "-".into(), "-"),
    };
    let (p, p_ms, _) = measured(|| pbvi::solve(model, pbvi::Config::default()));
    let p_cell = p.map_or_else(
        |e| format!("refused: {e}"),
        |p| format!("{:.5} - {:.5}", p.lower, p.upper),
    );
    println!(
        "| {name} | {} | {ref_cell} | {s_cell} | {backups} | {s_ms:.0} | {within} | {p_cell} | {p_ms:.0} |",
        model.states.len()
    );
}

/// The N-screw family (one lid, N screws each stuck with prior `q`, unscrew or mill) with
/// ideal sensors and tools, with a screwdriver that succeeds 95 % of the time on a free
/// screw, and with that screwdriver and a pose check that misses 5 % of the parts that came
/// off: SARSOP on each flat model, PBVI while it stays within a few minutes (N <= 2), and
/// the exact planner where feedback is ideal (its retries and chains of beliefs solved to a
/// stated error bound; its value discounted at 0.99 for comparison).
pub fn noisy_lids(meshes: &Path, ns: &[usize], q: f64) -> ExitCode {
    use dsm_geometry::synthetic::lid_family_cell_spec;
    let (dir, meshes) = match super::planners::lid_family_dir(meshes, "noisy-lids") {
        Ok(x) => x,
        Err(code) => return code,
    };
    println!(
        "\n## N-screw family in a noisy cell: screws stuck with prior {q}; the flat model at the discount `solve` uses (0.99, or higher where stalling would pay), SARSOP to a gap of 1e-4 of the value\n"
    );
    println!(
        "| N | cell | flat states | discount | sarsop lower - upper | gap (%) | backups | sarsop solve (ms) | pbvi lower - upper | pbvi solve (ms) | simulated success | exact value at 0.99 (error bound) | exact solve (ms) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for &n in ns {
        for (cell, p_success, p_fp) in [
            ("ideal", 1.0, 0.0),
            ("slipping driver", 0.95, 0.0),
            ("slipping, pose check misses 5 %", 0.95, 0.05),
        ] {
            let spec = dir.join(format!("lid_{n}_{}_{}.dsm", p_success, p_fp));
            if let Err(e) =
                std::fs::write(&spec, lid_family_cell_spec(n, q, &meshes, p_success, p_fp))
            {
                eprintln!("error: {e}");
                return ExitCode::from(1);
            }
            let Ok(g) = graph_of(&spec, None, Options::default(), GraphOptions::default()) else {
                return ExitCode::from(1);
            };
            // The discount at which stalling does not pay (docs/model.md), as `solve` uses.
            let gamma = dsm_runtime::export::flat_discount(&g, dsm_runtime::solve::DISCOUNT);
            let flat = (g.states.len() << g.hidden.len()).to_string();
            let s = planner::Sarsop {
                gamma,
                config: sarsop::Config::product(),
            };
            let file = planner::solve(&s, &g, None);
            let ms = file.as_ref().map_or(f64::NAN, |f| f.solve_ms);
            let (bounds, gap, backups, success) = match &file {
                Ok(f) => {
                    let (l, u) = (f.lower.unwrap_or(f64::NAN), f.upper.unwrap_or(f64::NAN));
                    let backups = match &f.rule {
                        dsm_runtime::policy::Rule::Sarsop { backups, .. } => *backups,
                        _ => 0,
                    };
                    (
                        format!("{l:.3} - {u:.3}"),
                        format!("{:.3}", 100.0 * (u - l) / l.abs().max(1e-9)),
                        backups.to_string(),
                        format!("{:.1} %", 100.0 * f.evaluation.success_probability),
                    )
                }
                Err(e) => (format!("refused: {e}"), "-".into(), "-".into(), "-".into()),
            };
            let pbvi = if n <= 2 {
                let p = planner::Pbvi {
                    gamma,
                    config: Default::default(),
                };
                match planner::solve(&p as &dyn Planner, &g, None) {
                    Ok(f) => (
                        format!(
                            "{:.3} - {:.3}",
                            f.lower.unwrap_or(f64::NAN),
                            f.upper.unwrap_or(f64::NAN)
                        ),
                        format!("{:.0}", f.solve_ms),
                    ),
                    Err(e) => (format!("refused: {e}"), "-".into()),
                }
            } else {
                ("-".into(), "-".into())
            };
            let exact = match planner::solve(&planner::Exact, &g, None) {
                Ok(f) => {
                    let bound = match &f.rule {
                        dsm_runtime::policy::Rule::Exact { error_bound, .. } => *error_bound,
                        _ => 0.0,
                    };
                    (
                        format!("{:.3} ({bound:.0e})", f.evaluation.value),
                        format!("{:.1}", f.solve_ms),
                    )
                }
                Err(_) => ("refused (noisy pose check)".into(), "-".into()),
            };
            println!(
                "| {n} | {cell} | {flat} | {gamma} | {bounds} | {gap} | {backups} | {ms:.0} | {} | {} | {success} | {} | {} |",
                pbvi.0, pbvi.1, exact.0, exact.1
            );
        }
    }
    ExitCode::SUCCESS
}
