//! Loading a root file and its imports: reading, parsing, cycle detection.

use crate::error::CheckError;
use crate::source::{FileId, Loc, Provider, SourceDb, relative_to};
use dsm_grammar::ast::{self, Item};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// A parsed file of the import graph.
pub struct Loaded {
    pub file: FileId,
    pub ast: ast::SourceFile,
}

/// Reads and parses `root` and everything it imports, depth first, each file once - once
/// per file, not per spelling: files are told apart by the provider's canonical path, and
/// shown as they were written. Files come back imports before their importers (the root
/// last), so a name the root declares again is reported at the root, where the user can
/// rename it.
pub fn load(
    root: &Path,
    provider: &dyn Provider,
    db: &mut SourceDb,
    errors: &mut Vec<CheckError>,
) -> Vec<Loaded> {
    let mut walk = Walk {
        provider,
        db,
        errors,
        loaded: vec![],
        stack: vec![],
        seen: BTreeSet::new(),
    };
    walk.visit(root.to_path_buf(), None);
    walk.loaded
}

struct Walk<'a> {
    provider: &'a dyn Provider,
    db: &'a mut SourceDb,
    errors: &'a mut Vec<CheckError>,
    loaded: Vec<Loaded>,
    /// The import chain being followed: (canonical path, path as written).
    stack: Vec<(PathBuf, PathBuf)>,
    seen: BTreeSet<PathBuf>,
}

impl Walk<'_> {
    fn visit(&mut self, path: PathBuf, importer: Option<Loc>) {
        let canonical = self.provider.canonical(&path);
        if let Some(pos) = self.stack.iter().position(|(c, _)| *c == canonical) {
            let mut chain: Vec<String> =
                self.stack[pos..].iter().map(|(_, p)| display(p)).collect();
            chain.push(display(&path));
            if let Some(at) = importer {
                self.errors.push(CheckError::ImportCycle { at, chain });
            }
            return;
        }
        if !self.seen.insert(canonical.clone()) {
            return; // already loaded through another import: a diamond, not a cycle
        }
        let text = match self.provider.read(&path) {
            Ok(t) => t,
            Err(e) => {
                self.errors.push(CheckError::Unreadable {
                    path,
                    reason: io_reason(&e),
                    at: importer,
                });
                return;
            }
        };
        let file = self.db.add(path.clone(), text);
        let ast = match dsm_grammar::parse(&self.db.get(file).text) {
            Ok(ast) => ast,
            Err(e) => {
                self.errors.push(CheckError::Syntax {
                    at: Loc { file, span: e.span },
                    message: e.message,
                    hint: e.hint,
                });
                return;
            }
        };
        let imports: Vec<(PathBuf, Loc)> = ast
            .items
            .iter()
            .filter_map(|i| match i {
                Item::Import(imp) => Some((
                    relative_to(&path, &imp.path.value),
                    Loc {
                        file,
                        span: imp.path.span,
                    },
                )),
                Item::Decl(_) | Item::Assembly(_) => None,
            })
            .collect();
        self.stack.push((canonical, path));
        for (target, at) in imports {
            self.visit(target, Some(at));
        }
        self.stack.pop();
        self.loaded.push(Loaded { file, ast });
    }
}

fn display(p: &Path) -> String {
    p.to_string_lossy().replace('\\', "/")
}

fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".into(),
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        std::io::ErrorKind::InvalidData => "not UTF-8 text".into(),
        std::io::ErrorKind::IsADirectory => "a folder, not a file".into(),
        _ => e.to_string(),
    }
}
