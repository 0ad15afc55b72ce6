//! `dsmc fmt`: rewrite files in the canonical layout, or (`--check`) only say which are not.

use super::common::{render, write_atomic};
use dsm_frontend::diagnostic::Diagnostic;
use dsm_frontend::source::{FileId, Loc, Provider, SourceDb};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Change nothing; exit 1 if any file is not formatted.
    #[arg(long)]
    check: bool,
}

impl Args {
    pub fn run(self) -> ExitCode {
        let mut failed = false;
        for file in &self.files {
            match fmt_one(file, self.check) {
                Ok(true) => {}
                Ok(false) => {
                    failed = true;
                    eprintln!(
                        "{}: not formatted (run `dsmc fmt {}`)",
                        file.display(),
                        file.display()
                    );
                }
                Err(e) => {
                    failed = true;
                    // The diagnostic points into the file's text, so the db needs it too.
                    let mut db = SourceDb::default();
                    let text = crate::world().read(file).ok().unwrap_or_default();
                    let id = db.add(file.clone(), text);
                    render(&[e.diagnostic(id, file)], &db);
                }
            }
        }
        if failed {
            ExitCode::from(1)
        } else {
            ExitCode::SUCCESS
        }
    }
}

/// Formats one file; `Ok(true)` when it was (or now is) formatted.
fn fmt_one(file: &Path, check_only: bool) -> Result<bool, FmtError> {
    let text = crate::world()
        .read(file)
        .map_err(|e| FmtError::Io(e.to_string()))?;
    let ast = dsm_grammar::parse(&text).map_err(FmtError::Syntax)?;
    let formatted = dsm_grammar::format::format(&ast, &text);
    if formatted == text {
        return Ok(true);
    }
    if check_only {
        return Ok(false);
    }
    // Through a link, the file it points to is the one formatted (the link stays); a
    // FIFO or a device is no spec to rewrite.
    let real = std::fs::canonicalize(file).map_err(|e| FmtError::Io(e.to_string()))?;
    if !std::fs::metadata(&real).is_ok_and(|m| m.is_file()) {
        return Err(FmtError::Io("not a regular file".into()));
    }
    write_atomic(&real, formatted.as_bytes()).map_err(|e| FmtError::Io(e.to_string()))?;
    Ok(true)
}

enum FmtError {
    Io(String),
    Syntax(dsm_grammar::ParseError),
}

impl FmtError {
    fn diagnostic(self, file: FileId, path: &Path) -> Diagnostic {
        match self {
            FmtError::Io(e) => Diagnostic::error(
                "unreadable-file",
                format!("cannot format `{}`: {e}", path.display()),
            ),
            FmtError::Syntax(e) => {
                let d =
                    Diagnostic::error("syntax", e.message).at(Loc { file, span: e.span }, "here");
                match e.hint {
                    Some(h) => d.hint(h),
                    None => d,
                }
            }
        }
    }
}
