//! `dsmc psi`: psi_ij(theta, phi) between two parts of a product, or part i's removability
//! against all others with what blocks it along each axis; optionally drawn as SVG.

use super::common::{GeometryArgs, cache_dir, pairs_progress, render, usage, write_output};
use dsm_frontend::diagnostic::Diagnostic;
use dsm_frontend::error::CheckError;
use dsm_geometry::directions::AXIS_NAMES;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    file: PathBuf,
    part_i: String,
    /// Without it: part i against every other part (the removability map).
    part_j: Option<String>,
    /// Write the map as SVG (like the paper's Fig. 3).
    #[arg(long)]
    svg: Option<PathBuf>,
    #[command(flatten)]
    geometry: GeometryArgs,
    /// Recompute even when the cache (.dsm-cache beside the file) holds the result.
    #[arg(long)]
    no_cache: bool,
}

impl Args {
    pub fn run(self) -> ExitCode {
        let file = &self.file;
        // Refused (or, as `-`, given standard output) before the work is done.
        if let Some(out) = &self.svg {
            super::common::note_input(file);
            if let Err(code) = super::common::check_destination(out) {
                return code;
            }
        }
        let (part_i, part_j) = (self.part_i.as_str(), self.part_j.as_deref());
        let checked = dsm_frontend::check(file, crate::world());
        let diags = checked.diagnostics();
        let Some(model) = checked.model else {
            render(&diags, &checked.db);
            return ExitCode::from(1);
        };
        let find = |name: &str| model.parts.iter().position(|p| p.name == name);
        let names: Vec<&str> = model.parts.iter().map(|p| p.name.as_str()).collect();
        let Some(i) = find(part_i) else {
            return usage(format_args!(
                "no part `{part_i}` in {} (parts: {})",
                file.display(),
                names.join(", ")
            ));
        };
        let j = match part_j.map(|p| (p, find(p))) {
            Some((p, None)) => {
                return usage(format_args!(
                    "no part `{p}` in {} (parts: {})",
                    file.display(),
                    names.join(", ")
                ));
            }
            Some((_, Some(j))) if j == i => return usage("PART_I and PART_J must differ"),
            Some((_, j)) => j,
            None => None,
        };
        let n = model.parts.len();
        let bar = pairs_progress(n * n.saturating_sub(1) / 2);
        let result = dsm_geometry::analyze_model(
            &model,
            crate::world(),
            self.geometry.options(),
            cache_dir(file, !self.no_cache).as_deref(),
            &|| bar.inc(1),
        );
        bar.finish_and_clear();
        let (a, warnings, _) = match result {
            Ok(r) => r,
            Err(e) => {
                let diags: Vec<Diagnostic> = e.iter().map(CheckError::diagnostic).collect();
                render(&diags, &checked.db);
                return ExitCode::from(1);
            }
        };
        let warn: Vec<Diagnostic> = diags
            .into_iter()
            .chain(warnings.iter().map(CheckError::diagnostic))
            .collect();
        render(&warn, &checked.db);
        let (bits, title) = match j {
            Some(j) => (
                a.pair(i, j).clone(),
                format!(
                    "psi({}, {}): the directions in which {} is free of {}",
                    part_i,
                    part_j.unwrap_or(""),
                    part_i,
                    part_j.unwrap_or("")
                ),
            ),
            None => (
                a.removable(i, &vec![true; n]),
                // A label of what is counted below, not a verdict: the count may be 0.
                format!(
                    "removability of {part_i}: the directions in which it is free of every other part at once"
                ),
            ),
        };
        let axes: Vec<&str> = (0..6)
            .filter(|&k| bits.get(k))
            .map(|k| AXIS_NAMES[k])
            .collect();
        super::common::say(format_args!("{title}"));
        super::common::say(format_args!(
            "free in {} of {} directions; axes: {}",
            bits.count(),
            a.directions.len(),
            if axes.is_empty() {
                "-".into()
            } else {
                axes.join(" ")
            }
        ));
        if j.is_none() {
            // What is in the way along each axis, the first thing a user asks.
            for (k, name) in AXIS_NAMES.iter().enumerate() {
                let blockers: Vec<&str> = a
                    .blockers(i, k)
                    .into_iter()
                    .map(|b| a.names[b].as_str())
                    .collect();
                if !blockers.is_empty() {
                    super::common::say(format_args!(
                        "  {name}: blocked by {}",
                        blockers.join(", ")
                    ));
                }
            }
            if let Some(k) = a.best_pull(i, &vec![true; n]) {
                let v = a.directions.get(k);
                super::common::say(format_args!(
                    "  pull along [{:.4}, {:.4}, {:.4}]",
                    v.x, v.y, v.z
                ));
            }
        }
        if let Some(out) = &self.svg {
            let svg = match dsm_geometry::plot::svg(&a, &bits, &title) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("error: cannot write {}: {e}", out.display());
                    return ExitCode::from(1);
                }
            };
            if let Err(code) = write_output(out, &svg) {
                return code;
            }
            if !super::common::is_stdout(out) {
                eprintln!("wrote {}", out.display());
            }
        }
        ExitCode::SUCCESS
    }
}
