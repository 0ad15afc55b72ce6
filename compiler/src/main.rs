//! `dsmc`, the dsm command line.

use clap::{Parser, Subcommand, ValueEnum};
use dsm_compiler::diagnostic::{self, Diagnostic};
use dsm_compiler::source::FsProvider;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "dsmc",
    version,
    about = "From CAD to POMDP: the dsm disassembly planner's compiler"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Parse, resolve and check a specification and its imports.
    Check {
        file: PathBuf,
        /// `human` (source excerpts) or `json` (for editors and scripts).
        #[arg(long, value_enum, default_value_t = Format::Human)]
        format: Format,
    },
    /// Rewrite files in the canonical layout.
    Fmt {
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Change nothing; exit 1 if any file is not formatted.
        #[arg(long)]
        check: bool,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum Format {
    Human,
    Json,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Check { file, format } => check(&file, format),
        Command::Fmt { files, check } => fmt(&files, check),
    }
}

fn check(file: &Path, format: Format) -> ExitCode {
    let checked = dsm_compiler::check(file, &FsProvider);
    let diags = checked.diagnostics();
    let errors = diags.iter().filter(|d| d.is_error()).count();
    let warnings = diags.len() - errors;
    match format {
        Format::Human => {
            let color = std::io::stderr().is_terminal();
            eprint!("{}", diagnostic::render(&diags, &checked.db, color));
            if errors == 0 {
                eprintln!("{}: ok ({warnings} warning(s))", file.display());
            } else {
                eprintln!(
                    "{}: {errors} error(s), {warnings} warning(s)",
                    file.display()
                );
            }
        }
        Format::Json => {
            let json = serde_json::json!({
                "file": file.to_string_lossy(),
                "errors": errors,
                "warnings": warnings,
                "diagnostics": diags.iter().map(|d| diagnostic::to_json(d, &checked.db)).collect::<Vec<_>>(),
            });
            println!(
                "{}",
                serde_json::to_string_pretty(&json).unwrap_or_default()
            );
        }
    }
    if errors == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

fn fmt(files: &[PathBuf], check_only: bool) -> ExitCode {
    let mut failed = false;
    for file in files {
        match fmt_one(file, check_only) {
            Ok(true) => {}
            Ok(false) => {
                failed = true;
                eprintln!(
                    "{}: not formatted (run `dsmc fmt {}`)",
                    file.display(),
                    file.display()
                );
            }
            Err(d) => {
                failed = true;
                let mut db = dsm_compiler::source::SourceDb::default();
                let text = std::fs::read_to_string(file).unwrap_or_default();
                let id = db.add(file.clone(), text);
                let d = d.with_file(id);
                eprint!(
                    "{}",
                    diagnostic::render(&[d], &db, std::io::stderr().is_terminal())
                );
            }
        }
    }
    if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

/// Formats one file; `Ok(true)` when it was (or now is) formatted.
fn fmt_one(file: &Path, check_only: bool) -> Result<bool, FmtError> {
    let text = std::fs::read_to_string(file).map_err(|e| FmtError::Io(e.to_string()))?;
    let ast = dsm_grammar::parse(&text).map_err(FmtError::Syntax)?;
    let formatted = dsm_grammar::format::format(&ast, &text);
    if formatted == text {
        return Ok(true);
    }
    if check_only {
        return Ok(false);
    }
    write_atomic(file, &formatted).map_err(|e| FmtError::Io(e.to_string()))?;
    Ok(true)
}

enum FmtError {
    Io(String),
    Syntax(dsm_grammar::ParseError),
}

impl FmtError {
    fn with_file(self, file: dsm_compiler::source::FileId) -> Diagnostic {
        match self {
            FmtError::Io(e) => Diagnostic::error("unreadable-file", format!("cannot format: {e}")),
            FmtError::Syntax(e) => {
                let d = Diagnostic::error("syntax", e.message)
                    .at(dsm_compiler::source::Loc { file, span: e.span }, "here");
                match e.hint {
                    Some(h) => d.hint(h),
                    None => d,
                }
            }
        }
    }
}

/// Writes through a temporary file in the same folder and renames it over the target, so
/// an interrupted write never leaves a half-written file.
fn write_atomic(path: &Path, contents: &str) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.dsmc-tmp"));
    let mut f = std::fs::File::create(&tmp)?;
    f.write_all(contents.as_bytes())?;
    f.sync_all()?;
    std::fs::rename(&tmp, path)
}
