//! `dsmc bench STAGE`: the README's figures measured on this machine in one run, so that
//! they are compared as ratios within a run, never against absolute targets.

mod flat;
mod lsp;
mod planners;
mod psi;
mod scale;
mod uncertainty;

#[cfg(feature = "bench-alloc")]
pub mod alloc;

use super::common::GeometryArgs;
use clap::ValueEnum;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// What to measure (`psi`).
    #[arg(value_enum)]
    stage: Stage,
    /// Products to time (e.g. examples/*.dsm).
    specs: Vec<PathBuf>,
    #[command(flatten)]
    geometry: GeometryArgs,
    /// `scale`: where to draw the SVG plot of time against parts.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// `scale`: the numbers of L-brackets of the synthetic rows to build (default
    /// 2,4,8,12,20,40; a row of k brackets has 5k + 4 parts).
    #[arg(long, value_delimiter = ',')]
    brackets: Option<Vec<usize>>,
    /// `uncertainty`: the numbers of screws of the covers to solve (default
    /// 4,8,12,14,16,20,30,40).
    #[arg(long, value_delimiter = ',')]
    screws: Option<Vec<usize>>,
    /// `uncertainty`: the exact search's budget, beliefs weighed (default 2000).
    #[arg(long)]
    budget: Option<usize>,
    /// `uncertainty`: covers side by side over the core, each held by the `--screws` (default 1).
    #[arg(long)]
    covers: Option<usize>,
    /// `uncertainty`: the prior that the core is glued to the tray (only its own attempt
    /// reveals it); none by default.
    #[arg(long)]
    glued: Option<f64>,
    /// `uncertainty`: each cover's value in seconds, what cutting one loses (default 600: a
    /// few cuts cost more than the core is worth, so that giving up competes; at 100 it never
    /// does).
    #[arg(long)]
    cover_value: Option<f64>,
    /// `uncertainty`: how often the screwdriver slips on a free screw (0 by default): a
    /// failed attempt then teaches by degrees, and the search follows the retries.
    #[arg(long)]
    slip: Option<f64>,
    /// `planners`: also the N-screw family in a noisy cell, from these meshes
    /// (examples/meshes/lid_family), N = 1..=4.
    #[arg(long)]
    lids: Option<PathBuf>,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Stage {
    /// psi: raw parry queries, each product, scaling with parts and directions.
    Psi,
    /// Planners: solve time, memory and value per product, scenario and planner; SARSOP and
    /// PBVI on `.pomdp` files (or folders of them) against a VALUES.md beside them.
    Planners,
    /// Runtime: per-step decision + belief update latency, simulated episodes per second.
    Runtime,
    /// The N-screw family (examples/meshes/lid_family): the exact planner with symmetry.
    Symmetry,
    /// The language server: check and hover latency per keystroke.
    Lsp,
    /// The exact planner against the number of uncertain conditions: one cover held by N
    /// screws with distinct priors, within a budget and without (`--screws`, `--budget`).
    Uncertainty,
    /// Compile + exact solve against size: a plate with k brackets (14-204 parts), plus
    /// the specs given (e.g. AS1 from STEP).
    Scale,
}

/// The specs that declare a product. A library among several (a glob such as
/// `examples/*.dsm` takes in `cells.dsm`) is skipped with a note; given alone, it is an
/// error naming it. Specs that do not check are kept: the stage reports their errors.
fn products(specs: &[PathBuf]) -> Result<Vec<PathBuf>, ExitCode> {
    let mut out = vec![];
    for spec in specs {
        let checked = dsm_frontend::check(spec, crate::world());
        let library = checked.model.as_ref().is_some_and(|m| m.product.is_none());
        if !library {
            out.push(spec.clone());
        } else if specs.len() > 1 {
            eprintln!(
                "note: skipping {}: it declares no product (a library of tools and systems)",
                spec.display()
            );
        } else {
            let f = dsm_frontend::error::CheckError::NotAProduct { path: spec.clone() };
            super::common::render(&[f.diagnostic()], &checked.db);
            return Err(ExitCode::from(1));
        }
    }
    Ok(out)
}

impl Args {
    /// A flag given to a stage that does not use it, in words: refused rather than ignored.
    fn misplaced(&self) -> Option<String> {
        let stage = self.stage;
        let only = |given: bool, flag: &str, wanted: &[Stage]| {
            (given && !wanted.contains(&stage)).then(|| {
                let names: Vec<String> = wanted
                    .iter()
                    .filter_map(|w| w.to_possible_value())
                    .map(|v| format!("`bench {}`", v.get_name()))
                    .collect();
                format!("{flag} is for {} only", names.join(" and "))
            })
        };
        only(self.plot.is_some(), "`--plot`", &[Stage::Scale])
            .or_else(|| only(self.brackets.is_some(), "`--brackets`", &[Stage::Scale]))
            .or_else(|| only(self.screws.is_some(), "`--screws`", &[Stage::Uncertainty]))
            .or_else(|| only(self.budget.is_some(), "`--budget`", &[Stage::Uncertainty]))
            .or_else(|| only(self.covers.is_some(), "`--covers`", &[Stage::Uncertainty]))
            .or_else(|| only(self.glued.is_some(), "`--glued`", &[Stage::Uncertainty]))
            .or_else(|| only(self.slip.is_some(), "`--slip`", &[Stage::Uncertainty]))
            .or_else(|| {
                only(
                    self.cover_value.is_some(),
                    "`--cover-value`",
                    &[Stage::Uncertainty],
                )
            })
            .or_else(|| only(self.lids.is_some(), "`--lids`", &[Stage::Planners]))
            .or_else(|| {
                (matches!(stage, Stage::Uncertainty) && !self.specs.is_empty()).then(|| {
                    "`bench uncertainty` measures its own synthetic covers and takes no specs"
                        .to_string()
                })
            })
    }

    pub fn run(self) -> ExitCode {
        if let Some(why) = self.misplaced() {
            eprintln!("error: {why}");
            return ExitCode::from(2);
        }
        let specs = match self.stage {
            Stage::Symmetry | Stage::Lsp | Stage::Planners | Stage::Uncertainty => {
                self.specs.clone()
            }
            _ => match products(&self.specs) {
                Ok(s) => s,
                Err(code) => return code,
            },
        };
        let specs = &specs;
        match self.stage {
            Stage::Psi => psi::psi(specs, self.geometry.options()),
            Stage::Planners => self.planners(),
            Stage::Runtime => planners::runtime(specs),
            Stage::Lsp => lsp::lsp(specs),
            Stage::Scale => scale::scale(
                specs,
                self.brackets.as_deref().unwrap_or(&scale::BRACKETS),
                self.geometry.options(),
                self.plot.as_deref(),
            ),
            Stage::Uncertainty => uncertainty::uncertainty(
                &uncertainty::Family {
                    covers: self.covers.unwrap_or(1),
                    screws: self.screws.clone().unwrap_or(uncertainty::SCREWS.to_vec()),
                    glued: self.glued,
                    cover_value_s: self.cover_value.unwrap_or(uncertainty::COVER_VALUE_S),
                    slip: self.slip.unwrap_or(0.0),
                },
                self.budget.unwrap_or(uncertainty::BUDGET),
                self.geometry.options(),
            ),
            Stage::Symmetry => planners::symmetry(
                specs
                    .first()
                    .map_or(Path::new("examples/meshes/lid_family"), PathBuf::as_path),
                &[1, 2, 4, 8, 12, 16, 20],
                0.2,
            ),
        }
    }
}

impl Args {
    /// Products, flat models (`.pomdp` files and folders) and the noisy lid family, each
    /// table for the inputs that call for it.
    fn planners(&self) -> ExitCode {
        let (flat, products_given): (Vec<PathBuf>, Vec<PathBuf>) =
            self.specs.iter().cloned().partition(|p| flat::is_flat(p));
        let mut code = ExitCode::SUCCESS;
        if !products_given.is_empty() || (flat.is_empty() && self.lids.is_none()) {
            code = match products(&products_given) {
                Ok(s) => planners::planners(&s),
                Err(c) => return c,
            };
        }
        if !flat.is_empty() {
            code = flat::pomdp_files(&flat);
        }
        if let Some(meshes) = &self.lids {
            code = flat::noisy_lids(meshes, &[1, 2, 3, 4], 0.1);
        }
        code
    }
}
