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

#[derive(Clone, Copy, ValueEnum)]
enum Format {
    Human,
    Json,
}

impl Args {
    pub fn run(self) -> ExitCode {
        let file = &self.file;
        let checked = dsm_frontend::check(file, crate::world());
        let diags = checked.diagnostics();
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
