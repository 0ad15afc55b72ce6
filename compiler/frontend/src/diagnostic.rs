//! The one diagnostic type every stage reports through, rendered for people (ariadne) or
//! for editors (JSON).

use crate::source::{Loc, SourceDb};
use dsm_grammar::span::line_col;
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    Error,
    Warning,
}

/// A located message with a stable code, secondary labels and a hint on how to fix it.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    pub severity: Severity,
    /// Stable, kebab-case: scripts and editors may match on it.
    pub code: &'static str,
    pub message: String,
    /// Where the problem is; `None` only for problems with no source (a missing root file).
    pub primary: Option<Label>,
    pub secondary: Vec<Label>,
    pub hint: Option<String>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Label {
    pub loc: Loc,
    pub message: String,
}

impl Diagnostic {
    pub fn error(code: &'static str, message: impl Into<String>) -> Self {
        Diagnostic {
            severity: Severity::Error,
            code,
            message: message.into(),
            primary: None,
            secondary: vec![],
            hint: None,
        }
    }

    pub fn warning(code: &'static str, message: impl Into<String>) -> Self {
        Diagnostic {
            severity: Severity::Warning,
            ..Diagnostic::error(code, message)
        }
    }

    pub fn at(mut self, loc: Loc, label: impl Into<String>) -> Self {
        self.primary = Some(Label {
            loc,
            message: label.into(),
        });
        self
    }

    pub fn also(mut self, loc: Loc, label: impl Into<String>) -> Self {
        self.secondary.push(Label {
            loc,
            message: label.into(),
        });
        self
    }

    pub fn hint(mut self, hint: impl Into<String>) -> Self {
        self.hint = Some(hint.into());
        self
    }

    pub fn is_error(&self) -> bool {
        self.severity == Severity::Error
    }
}

/// Renders diagnostics as a person reads them: `file:line:col`, the source excerpt with the
/// span underlined, and the hint.
pub fn render(diags: &[Diagnostic], db: &SourceDb, color: bool) -> String {
    use ariadne::{Config, IndexType, Label as ALabel, Report, ReportKind};
    let cache = ariadne::sources(
        db.iter()
            .map(|(id, f)| (db.display_path(id), f.text.clone())),
    );
    let mut cache = cache;
    let mut out = Vec::new();
    for d in diags {
        let kind = match d.severity {
            Severity::Error => ReportKind::Error,
            Severity::Warning => ReportKind::Warning,
        };
        let Some(primary) = &d.primary else {
            let word = match d.severity {
                Severity::Error => "Error",
                Severity::Warning => "Warning",
            };
            out.extend_from_slice(format!("[{}] {word}: {}\n", d.code, d.message).as_bytes());
            if let Some(h) = &d.hint {
                out.extend_from_slice(format!("  help: {h}\n").as_bytes());
            }
            continue;
        };
        let span = |l: &Label| {
            let text = &db.get(l.loc.file).text;
            let s = (l.loc.span.start as usize).min(text.len());
            let e = (l.loc.span.end as usize).clamp(s, text.len());
            (db.display_path(l.loc.file), s..e)
        };
        let mut report = Report::build(kind, span(primary))
            .with_config(
                Config::default()
                    .with_color(color)
                    .with_index_type(IndexType::Byte),
            )
            .with_code(d.code)
            .with_message(&d.message)
            .with_label(ALabel::new(span(primary)).with_message(&primary.message));
        for l in &d.secondary {
            report = report.with_label(ALabel::new(span(l)).with_message(&l.message));
        }
        if let Some(h) = &d.hint {
            report = report.with_help(h);
        }
        // Writing into a Vec cannot fail for want of space; a cache miss would be our bug.
        if report.finish().write(&mut cache, &mut out).is_err() {
            out.extend_from_slice(format!("[{}] {}\n", d.code, d.message).as_bytes());
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// One diagnostic as JSON for editors; lines and columns are 1-based, columns in characters.
#[derive(Serialize)]
pub struct JsonDiagnostic {
    pub severity: Severity,
    pub code: &'static str,
    pub message: String,
    pub file: Option<String>,
    pub line: Option<usize>,
    pub column: Option<usize>,
    pub end_line: Option<usize>,
    pub end_column: Option<usize>,
    pub label: Option<String>,
    pub hint: Option<String>,
    pub related: Vec<JsonLabel>,
}

#[derive(Serialize)]
pub struct JsonLabel {
    pub file: String,
    pub line: usize,
    pub column: usize,
    pub end_line: usize,
    pub end_column: usize,
    pub message: String,
}

fn json_label(l: &Label, db: &SourceDb) -> JsonLabel {
    let text = &db.get(l.loc.file).text;
    let (line, column) = line_col(text, l.loc.span.start as usize);
    let (end_line, end_column) = line_col(text, l.loc.span.end as usize);
    JsonLabel {
        file: db.display_path(l.loc.file),
        line,
        column,
        end_line,
        end_column,
        message: l.message.clone(),
    }
}

pub fn to_json(d: &Diagnostic, db: &SourceDb) -> JsonDiagnostic {
    let p = d.primary.as_ref().map(|l| json_label(l, db));
    JsonDiagnostic {
        severity: d.severity,
        code: d.code,
        message: d.message.clone(),
        file: p.as_ref().map(|p| p.file.clone()),
        line: p.as_ref().map(|p| p.line),
        column: p.as_ref().map(|p| p.column),
        end_line: p.as_ref().map(|p| p.end_line),
        end_column: p.as_ref().map(|p| p.end_column),
        label: p.map(|p| p.message),
        hint: d.hint.clone(),
        related: d.secondary.iter().map(|l| json_label(l, db)).collect(),
    }
}
