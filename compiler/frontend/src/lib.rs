//! The dsm front end: from a `.dsm` specification to a resolved, checked [`model::Model`].
//!
//! It reads nothing itself: every file comes through a [`source::Provider`] (the World),
//! and what it must know of a STEP assembly (its instance names) comes through the
//! provider too, from an implementation the geometry stage injects. So editors and the
//! fuzz target link no geometry stack.
//!
//! Stages (see ARCHITECTURE.md): [`load`] reads and parses the file and its imports,
//! [`resolve`] binds names and lowers declarations with their units, [`checks`] decides
//! what needs the whole product. Every problem is a [`error::CheckError`] rendered through
//! [`diagnostic::Diagnostic`]. Nothing here panics on user input.

pub mod checks;
pub mod complete;
pub mod diagnostic;
pub mod error;
pub mod highlight;
pub mod ide;
pub mod load;
pub mod model;
pub mod rename;
pub mod resolve;
pub mod source;
pub mod units;
mod values;

use diagnostic::Diagnostic;
use source::{Provider, SourceDb};
use std::path::Path;

/// The outcome of checking one specification.
pub struct Checked {
    pub db: SourceDb,
    /// The model, present exactly when no error (warnings aside) was found.
    pub model: Option<model::Model>,
    pub errors: Vec<error::CheckError>,
}

impl Checked {
    /// The findings in source order (file, then position), as users read them.
    pub fn diagnostics(&self) -> Vec<Diagnostic> {
        let mut d: Vec<Diagnostic> = self
            .errors
            .iter()
            .map(error::CheckError::diagnostic)
            .collect();
        d.sort_by_key(|d| d.primary.as_ref().map(|l| (l.loc.file, l.loc.span.start)));
        d
    }

    pub fn has_errors(&self) -> bool {
        self.errors.iter().any(error::CheckError::is_error)
    }
}

/// Parses, resolves and checks the specification at `root` and its imports.
pub fn check(root: &Path, provider: &dyn Provider) -> Checked {
    let mut db = SourceDb::default();
    let mut errors = Vec::new();
    let files = load::load(root, provider, &mut db, &mut errors);
    if !errors.is_empty() {
        return Checked {
            db,
            model: None,
            errors,
        };
    }
    let (model, errors) = resolve::resolve(&files, &db, provider);
    Checked { db, model, errors }
}
