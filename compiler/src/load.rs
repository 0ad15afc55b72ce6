//! Loading a root file and its imports: reading, parsing, cycle detection.

use crate::error::CheckError;
use crate::source::{FileId, Loc, Provider, SourceDb, relative_to};
use dsm_grammar::ast::{self, Item};
use std::path::{Path, PathBuf};

/// A parsed file of the import graph.
pub struct Loaded {
    pub file: FileId,
    pub ast: ast::SourceFile,
}

/// Reads and parses `root` and everything it imports, depth first, each file once.
/// Files come back imports before their importers (the root last), so a name the root
/// declares again is reported at the root, where the user can rename it.
pub fn load(
    root: &Path,
    provider: &dyn Provider,
    db: &mut SourceDb,
    errors: &mut Vec<CheckError>,
) -> Vec<Loaded> {
    let mut loaded = Vec::new();
    let mut stack = Vec::new();
    visit(
        root.to_path_buf(),
        None,
        provider,
        db,
        errors,
        &mut loaded,
        &mut stack,
    );
    loaded
}

fn visit(
    path: PathBuf,
    importer: Option<Loc>,
    provider: &dyn Provider,
    db: &mut SourceDb,
    errors: &mut Vec<CheckError>,
    loaded: &mut Vec<Loaded>,
    stack: &mut Vec<PathBuf>,
) {
    if let Some(pos) = stack.iter().position(|p| *p == path) {
        let mut chain: Vec<String> = stack[pos..].iter().map(|p| display(p)).collect();
        chain.push(display(&path));
        if let Some(at) = importer {
            errors.push(CheckError::ImportCycle { at, chain });
        }
        return;
    }
    if db.find(&path).is_some() {
        return; // already loaded through another import: a diamond, not a cycle
    }
    let text = match provider.read(&path) {
        Ok(t) => t,
        Err(e) => {
            errors.push(CheckError::Unreadable {
                path,
                reason: io_reason(&e),
                at: importer,
            });
            return;
        }
    };
    let file = db.add(path.clone(), text);
    let parsed = dsm_grammar::parse(&db.get(file).text);
    let ast = match parsed {
        Ok(ast) => ast,
        Err(e) => {
            errors.push(CheckError::Syntax {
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
            Item::Decl(_) => None,
        })
        .collect();
    stack.push(path);
    for (target, at) in imports {
        visit(target, Some(at), provider, db, errors, loaded, stack);
    }
    stack.pop();
    loaded.push(Loaded { file, ast });
}

fn display(p: &Path) -> String {
    p.to_string_lossy().replace('\\', "/")
}

fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".into(),
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        std::io::ErrorKind::InvalidData => "not UTF-8 text".into(),
        _ => e.to_string(),
    }
}
