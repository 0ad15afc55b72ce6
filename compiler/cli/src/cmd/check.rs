//! `dsmc check`: parse, resolve and check a spec and its imports; exit 1 on any error.

use super::common::{print_json, render};
use clap::ValueEnum;
use dsm_frontend::diagnostic;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    file: PathBuf,
    /// `human` (source excerpts) or `json` (for editors and scripts).
    #[arg(long, value_enum, default_value_t = Format::Human)]
    format: Format,
}

/// The targets no plan removes on the product's own system, as warnings: the check
/// proper cannot tell (it has no geometry), so a spec that checks clean is compiled too,
/// psi from the cache beside it. A spec that does not compile gets the errors `dsmc
/// compile` would give it (meshes that do not read, a graph past a limit).
fn never_removed(
    file: &std::path::Path,
    checked: &dsm_frontend::Checked,
) -> Vec<dsm_frontend::diagnostic::Diagnostic> {
    let Some(model) = &checked.model else {
        return vec![];
    };
    if model
        .product
        .as_ref()
        .and_then(|p| p.system.as_ref())
        .is_none()
    {
        return vec![];
    }
    let options = dsm_pipeline::CompileOptions {
        cache_dir: super::common::cache_dir(file, true),
        ..Default::default()
    };
    match dsm_pipeline::compile(model, &checked.db, crate::world(), None, &options) {
        Ok((_, warnings, _)) => warnings
            .iter()
            .filter(|w| {
                matches!(
                    w,
                    dsm_frontend::error::CheckError::TargetNeverRemoved { .. }
                        | dsm_frontend::error::CheckError::CacheDamaged { .. }
                )
            })
            .map(dsm_frontend::error::CheckError::diagnostic)
            .collect(),
        // What `compile` would refuse, `check` says: an ok here is an ok there.
        Err(errors) => errors
            .iter()
            .map(dsm_frontend::error::CheckError::diagnostic)
            .collect(),
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum Format {
    Human,
    Json,
}

impl Args {
    pub fn run(self) -> ExitCode {
        let file = &self.file;
        let checked = dsm_frontend::check(file, crate::world());
        let mut diags = checked.diagnostics();
        diags.extend(never_removed(file, &checked));
        let errors = diags.iter().filter(|d| d.is_error()).count();
        let warnings = diags.len() - errors;
        match self.format {
            Format::Human => {
                render(&diags, &checked.db);
                if errors == 0 {
                    eprintln!("{}: ok ({warnings} warning(s))", file.display());
                } else {
                    eprintln!(
                        "{}: {errors} error(s), {warnings} warning(s)",
                        file.display()
                    );
                }
            }
            Format::Json => print_json(&serde_json::json!({
                "file": file.to_string_lossy(),
                "errors": errors,
                "warnings": warnings,
                "diagnostics": diags.iter().map(|d| diagnostic::to_json(d, &checked.db)).collect::<Vec<_>>(),
            })),
        }
        if errors == 0 {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        }
    }
}
