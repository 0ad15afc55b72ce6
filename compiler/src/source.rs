//! Source files and the provider that reads them, so the checker can run on files in memory.

use dsm_grammar::Span;
use std::collections::BTreeMap;
use std::io;
use std::path::{Path, PathBuf};

/// Index of a file in a [`SourceDb`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FileId(pub u32);

/// A span in a known file: where a diagnostic points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Loc {
    pub file: FileId,
    pub span: Span,
}

/// Where source texts and mesh files come from. Tests hand in files from memory; the CLI
/// and the language server read the disk (Typst's `World`, in small).
pub trait Provider {
    fn read(&self, path: &Path) -> io::Result<String>;
    fn exists(&self, path: &Path) -> bool;
    /// Raw bytes, for binary meshes.
    fn read_bytes(&self, path: &Path) -> io::Result<Vec<u8>> {
        self.read(path).map(String::into_bytes)
    }
    /// The path that identifies a file whatever its spelling (`a/../b.dsm`, absolute).
    fn canonical(&self, path: &Path) -> PathBuf {
        path.to_path_buf()
    }
}

/// The real file system.
pub struct FsProvider;

impl Provider for FsProvider {
    fn read(&self, path: &Path) -> io::Result<String> {
        std::fs::read_to_string(path)
    }
    fn exists(&self, path: &Path) -> bool {
        path.is_file()
    }
    fn read_bytes(&self, path: &Path) -> io::Result<Vec<u8>> {
        std::fs::read(path)
    }
    fn canonical(&self, path: &Path) -> PathBuf {
        std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
    }
}

/// Files in memory, by path; for tests and for editors' unsaved buffers over the disk.
#[derive(Default)]
pub struct MemProvider {
    pub files: BTreeMap<PathBuf, String>,
    /// Consulted for paths not in `files`.
    pub fallback: Option<Box<dyn Provider + Send + Sync>>,
}

impl MemProvider {
    pub fn with(mut self, path: impl Into<PathBuf>, text: impl Into<String>) -> Self {
        self.files.insert(path.into(), text.into());
        self
    }
}

impl Provider for MemProvider {
    fn read(&self, path: &Path) -> io::Result<String> {
        match (self.files.get(path), &self.fallback) {
            (Some(t), _) => Ok(t.clone()),
            (None, Some(f)) => f.read(path),
            (None, None) => Err(io::Error::new(io::ErrorKind::NotFound, "no such file")),
        }
    }
    fn exists(&self, path: &Path) -> bool {
        self.files.contains_key(path) || self.fallback.as_ref().is_some_and(|f| f.exists(path))
    }
}

/// One loaded source file.
pub struct SourceFile {
    /// The path as the user or the import wrote it, joined to the importer's folder.
    pub path: PathBuf,
    pub text: String,
}

/// All source files of one check, addressed by [`FileId`].
#[derive(Default)]
pub struct SourceDb {
    files: Vec<SourceFile>,
}

impl SourceDb {
    pub fn add(&mut self, path: PathBuf, text: String) -> FileId {
        self.files.push(SourceFile { path, text });
        FileId(self.files.len() as u32 - 1)
    }

    pub fn get(&self, id: FileId) -> &SourceFile {
        &self.files[id.0 as usize]
    }

    pub fn find(&self, path: &Path) -> Option<FileId> {
        self.files
            .iter()
            .position(|f| f.path == path)
            .map(|i| FileId(i as u32))
    }

    pub fn iter(&self) -> impl Iterator<Item = (FileId, &SourceFile)> {
        self.files
            .iter()
            .enumerate()
            .map(|(i, f)| (FileId(i as u32), f))
    }

    /// The path shown to users: forward slashes, so messages are the same on every OS.
    pub fn display_path(&self, id: FileId) -> String {
        self.get(id).path.to_string_lossy().replace('\\', "/")
    }
}

/// Joins `rel` to the folder of `base`, dropping `.` components for stable display.
pub fn relative_to(base: &Path, rel: &str) -> PathBuf {
    let joined = base.parent().unwrap_or(Path::new("")).join(rel);
    let mut out = PathBuf::new();
    for c in joined.components() {
        match c {
            std::path::Component::CurDir => {}
            std::path::Component::ParentDir
                if out
                    .components()
                    .next_back()
                    .is_some_and(|l| matches!(l, std::path::Component::Normal(_))) =>
            {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}
