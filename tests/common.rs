//! Helpers shared by the workspace tests.
#![allow(dead_code)]

use dsm_frontend::source::Provider;
use std::path::{Path, PathBuf};

/// Reads files relative to the workspace root, so paths in messages are the same on any
/// machine and in any clone. `overlay` replaces one file's text (a mutated copy).
pub struct Rooted {
    pub root: PathBuf,
    pub overlay: Option<(PathBuf, String)>,
}

impl Rooted {
    pub fn new() -> Self {
        Rooted {
            root: root(),
            overlay: None,
        }
    }
}

impl Provider for Rooted {
    fn read(&self, path: &Path) -> std::io::Result<String> {
        match &self.overlay {
            Some((p, text)) if p == path => Ok(text.clone()),
            _ => std::fs::read_to_string(self.root.join(path)),
        }
    }
    fn exists(&self, path: &Path) -> bool {
        self.root.join(path).is_file()
    }
    fn is_folder(&self, path: &Path) -> bool {
        self.root.join(path).is_dir()
    }
}

pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .canonicalize()
        .expect("workspace root")
}

pub fn relative(path: &Path) -> PathBuf {
    path.strip_prefix(root())
        .expect("inside the workspace")
        .to_path_buf()
}

/// Every `.dsm` file below `dir` (relative to the workspace root), sorted.
pub fn dsm_files(dir: &str) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(root().join(dir))
        .expect("folder exists")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "dsm"))
        .map(|p| relative(&p))
        .collect();
    out.sort();
    out
}

/// The syntax tree as JSON without spans: what formatting must preserve.
pub fn shape_of(ast: &dsm_grammar::ast::SourceFile) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(m) => {
                m.retain(|k, _| !k.ends_with("span"));
                m.values_mut().for_each(strip);
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let mut v = serde_json::to_value(ast).expect("serialisable");
    strip(&mut v);
    v
}
