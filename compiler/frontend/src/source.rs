//! Source files and the provider that reads them, so the checker can run on files in memory.

use dsm_grammar::Span;
use std::any::Any;
use std::collections::BTreeMap;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Index of a file in a [`SourceDb`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FileId(pub u32);

/// A span in a known file: where a diagnostic points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Loc {
    pub file: FileId,
    pub span: Span,
}

/// Where source texts, mesh bytes and CAD assemblies come from. Tests hand in files from
/// memory; the CLI and the language server read the disk through a [`World`] that caches
/// (Typst's `World`, in small).
pub trait Provider: Sync {
    fn read(&self, path: &Path) -> io::Result<String>;
    fn exists(&self, path: &Path) -> bool;
    /// Whether a folder exists (to tell a wrong folder from a wrong file name); `false`
    /// where the provider cannot tell.
    fn is_folder(&self, _path: &Path) -> bool {
        false
    }
    /// Raw bytes, for binary meshes.
    fn read_bytes(&self, path: &Path) -> io::Result<Vec<u8>> {
        self.read(path).map(String::into_bytes)
    }
    /// The path that identifies a file whatever its spelling (`a/../b.dsm`, absolute).
    fn canonical(&self, path: &Path) -> PathBuf {
        path.to_path_buf()
    }
    /// What identifies the current version of the file, without reading it (modification
    /// time and length on disk, a content hash in memory); `None` when it cannot be told,
    /// which disables caching for that file.
    fn version(&self, _path: &Path) -> Option<Version> {
        None
    }
    /// A value derived from the file's bytes (a parsed STEP file, say); `kind` names the
    /// derivation with its parameters (`step-solids@0.075`). A caching provider computes it
    /// at most once per [`Version`] of the file and kind; this default computes it on every
    /// call.
    fn derived(&self, path: &Path, kind: &str, make: &Derive<'_>) -> io::Result<Derived> {
        let _ = kind;
        Ok(make(&self.read_bytes(path)?))
    }
    /// The instance names of the CAD assembly at `path`, in the file's order: the one thing
    /// the front end must know of a STEP file. Answered by the [`AssemblyReader`] a
    /// [`World`] was given; providers without one do not support assemblies.
    fn assembly_instances(&self, path: &Path) -> Result<Arc<[String]>, AssemblyError> {
        let _ = path;
        Err(AssemblyError::Unsupported)
    }
    /// The instances of the CAD assembly at `path` with where they come from (for an
    /// editor's hover and go-to-definition), in the order of [`Provider::assembly_instances`].
    fn assembly_tree(&self, path: &Path) -> Result<Arc<[AssemblyInstance]>, AssemblyError> {
        let _ = path;
        Err(AssemblyError::Unsupported)
    }
}

/// One instance of a CAD assembly as an editor shows it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AssemblyInstance {
    /// The part name the spec uses (`bolt_2`).
    pub name: String,
    /// The occurrence path from the root product through its parent assemblies
    /// (`lidbox/box_1/bolt`), as the file names them; empty when the reader cannot tell.
    pub tree: String,
    /// The 1-based line of the instance's product entity in the file; 0 when unknown.
    pub line: usize,
}

/// A value computed from a file, shared between the caller and the cache.
pub type Derived = Arc<dyn Any + Send + Sync>;
/// How a [`Derived`] value is computed from a file's bytes.
pub type Derive<'a> = dyn Fn(&[u8]) -> Derived + 'a;

/// One version of a file: equal versions mean equal contents (up to the file system's
/// timestamp resolution on disk).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Version {
    /// Modification time (ns since the epoch) and length of a file on disk.
    Disk { modified_ns: u128, len: u64 },
    /// A hash of the text of a file held in memory.
    Memory { hash: u64, len: u64 },
}

impl Version {
    fn of_text(text: &str) -> Version {
        use std::hash::{Hash, Hasher};
        // `DefaultHasher::new()` uses fixed keys: the same text gives the same version.
        let mut h = std::collections::hash_map::DefaultHasher::new();
        text.hash(&mut h);
        Version::Memory {
            hash: h.finish(),
            len: text.len() as u64,
        }
    }
}

/// Why an assembly's instance names are not known.
#[derive(Debug, Clone)]
pub enum AssemblyError {
    /// This provider was built without an assembly reader (e.g. the fuzz target).
    Unsupported,
    /// The file cannot be read.
    Unreadable(Arc<io::Error>),
    /// The reader rejected the file; its error names the entity and line.
    Invalid(Arc<dyn std::error::Error + Send + Sync>),
}

impl std::fmt::Display for AssemblyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AssemblyError::Unsupported => f.write_str("CAD assemblies are not supported here"),
            AssemblyError::Unreadable(e) => write!(f, "{e}"),
            AssemblyError::Invalid(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for AssemblyError {}

/// Reads the instance names of CAD assembly files. The front end owns this interface and
/// the geometry stage implements it, so that the front end never links a CAD kernel.
pub trait AssemblyReader: Send + Sync {
    fn instance_names(
        &self,
        provider: &dyn Provider,
        path: &Path,
    ) -> Result<Arc<[String]>, AssemblyError>;

    /// The instances with their place in the product tree and the file; by default the
    /// names only (no tree, no line).
    fn instances(
        &self,
        provider: &dyn Provider,
        path: &Path,
    ) -> Result<Arc<[AssemblyInstance]>, AssemblyError> {
        let names = self.instance_names(provider, path)?;
        Ok(names
            .iter()
            .map(|n| AssemblyInstance {
                name: n.clone(),
                tree: String::new(),
                line: 0,
            })
            .collect())
    }
}

/// The real file system.
pub struct FsProvider;

impl Provider for FsProvider {
    fn read(&self, path: &Path) -> io::Result<String> {
        read_limited(path).and_then(|b| {
            String::from_utf8(b)
                .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "not UTF-8 text"))
        })
    }
    fn exists(&self, path: &Path) -> bool {
        path.is_file()
    }
    fn is_folder(&self, path: &Path) -> bool {
        path.is_dir()
    }
    fn read_bytes(&self, path: &Path) -> io::Result<Vec<u8>> {
        read_limited(path)
    }
    fn canonical(&self, path: &Path) -> PathBuf {
        std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf())
    }
    fn version(&self, path: &Path) -> Option<Version> {
        let meta = std::fs::metadata(path).ok()?;
        let modified = meta.modified().ok()?;
        let modified_ns = modified
            .duration_since(std::time::UNIX_EPOCH)
            .ok()?
            .as_nanos();
        Some(Version::Disk {
            modified_ns,
            len: meta.len(),
        })
    }
}

/// The largest file the toolchain reads (1 GiB): beyond it, or for endless sources such as
/// `/dev/zero`, reading stops with an error instead of exhausting memory.
pub const MAX_FILE_BYTES: u64 = 1 << 30;

fn read_limited(path: &Path) -> io::Result<Vec<u8>> {
    use std::io::Read;
    let too_large = || {
        io::Error::new(
            io::ErrorKind::FileTooLarge,
            format!("larger than {MAX_FILE_BYTES} bytes"),
        )
    };
    let file = std::fs::File::open(path)?;
    // A regular file says its size: one past the limit is refused before a byte is read.
    if file
        .metadata()
        .is_ok_and(|m| m.is_file() && m.len() > MAX_FILE_BYTES)
    {
        return Err(too_large());
    }
    let mut bytes = Vec::new();
    file.take(MAX_FILE_BYTES + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(too_large());
    }
    Ok(bytes)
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
    fn is_folder(&self, path: &Path) -> bool {
        self.files.keys().any(|k| k.starts_with(path) && k != path)
            || self.fallback.as_ref().is_some_and(|f| f.is_folder(path))
    }
    fn read_bytes(&self, path: &Path) -> io::Result<Vec<u8>> {
        match (self.files.get(path), &self.fallback) {
            (Some(t), _) => Ok(t.clone().into_bytes()),
            (None, Some(f)) => f.read_bytes(path),
            (None, None) => Err(io::Error::new(io::ErrorKind::NotFound, "no such file")),
        }
    }
    fn canonical(&self, path: &Path) -> PathBuf {
        match (self.files.contains_key(path), &self.fallback) {
            (false, Some(f)) => f.canonical(path),
            _ => path.to_path_buf(),
        }
    }
    fn version(&self, path: &Path) -> Option<Version> {
        match (self.files.get(path), &self.fallback) {
            (Some(t), _) => Some(Version::of_text(t)),
            (None, Some(f)) => f.version(path),
            (None, None) => None,
        }
    }
}

/// A cached value and the version of the file it came from.
type Cached<T> = (Version, T);

/// The one IO interface of the toolchain: a base provider (the disk, or memory), buffers
/// an editor holds open on top of it, an injected [`AssemblyReader`], and a cache of every
/// file read and every value derived from one, keyed by path and [`Version`]. Repeated
/// analysis of unchanged files neither re-reads nor re-parses them; a changed file (new
/// modification time or length, new buffer text) is read again.
pub struct World {
    base: MemProvider,
    assemblies: Option<Box<dyn AssemblyReader>>,
    bytes: Mutex<BTreeMap<PathBuf, Cached<Arc<[u8]>>>>,
    derived: Mutex<BTreeMap<(PathBuf, String), Cached<Derived>>>,
}

impl World {
    /// Files from the disk.
    pub fn disk() -> World {
        World::over(MemProvider {
            files: BTreeMap::new(),
            fallback: Some(Box::new(FsProvider)),
        })
    }

    /// Files from memory only, as given.
    pub fn memory(files: MemProvider) -> World {
        World::over(files)
    }

    fn over(base: MemProvider) -> World {
        World {
            base,
            assemblies: None,
            bytes: Mutex::default(),
            derived: Mutex::default(),
        }
    }

    /// The reader that answers [`Provider::assembly_instances`].
    pub fn with_assemblies(mut self, reader: Box<dyn AssemblyReader>) -> World {
        self.assemblies = Some(reader);
        self
    }

    /// Holds `text` as the contents of `path` (an editor's unsaved buffer).
    pub fn set_buffer(&mut self, path: PathBuf, text: String) {
        self.base.files.insert(path, text);
    }

    /// Drops the buffer of `path`: the disk's version counts again.
    pub fn close_buffer(&mut self, path: &Path) {
        self.base.files.remove(path);
    }

    /// The buffer held for `path`, if any.
    pub fn buffer(&self, path: &Path) -> Option<&str> {
        self.base.files.get(path).map(String::as_str)
    }

    /// The files read from disk so far (what a command must not overwrite).
    pub fn paths_read(&self) -> Vec<PathBuf> {
        let cache = self.bytes.lock().unwrap_or_else(|e| e.into_inner());
        cache.keys().cloned().collect()
    }

    fn cached_bytes(&self, path: &Path) -> io::Result<Arc<[u8]>> {
        let Some(version) = self.base.version(path) else {
            return self.base.read_bytes(path).map(Arc::from);
        };
        let mut cache = self.bytes.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((v, b)) = cache.get(path) {
            if *v == version {
                return Ok(b.clone());
            }
        }
        let b: Arc<[u8]> = Arc::from(self.base.read_bytes(path)?);
        cache.insert(path.to_path_buf(), (version, b.clone()));
        Ok(b)
    }
}

impl Provider for World {
    fn read(&self, path: &Path) -> io::Result<String> {
        if let Some(t) = self.base.files.get(path) {
            return Ok(t.clone());
        }
        let b = self.cached_bytes(path)?;
        String::from_utf8(b.to_vec())
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "not UTF-8 text"))
    }
    fn exists(&self, path: &Path) -> bool {
        self.base.exists(path)
    }
    fn is_folder(&self, path: &Path) -> bool {
        self.base.is_folder(path)
    }
    fn read_bytes(&self, path: &Path) -> io::Result<Vec<u8>> {
        self.cached_bytes(path).map(|b| b.to_vec())
    }
    fn canonical(&self, path: &Path) -> PathBuf {
        self.base.canonical(path)
    }
    fn version(&self, path: &Path) -> Option<Version> {
        self.base.version(path)
    }
    fn derived(&self, path: &Path, kind: &str, make: &Derive<'_>) -> io::Result<Derived> {
        let Some(version) = self.base.version(path) else {
            return Ok(make(&self.base.read_bytes(path)?));
        };
        let key = (path.to_path_buf(), kind.to_owned());
        {
            let cache = self.derived.lock().unwrap_or_else(|e| e.into_inner());
            if let Some((v, d)) = cache.get(&key) {
                if *v == version {
                    return Ok(d.clone());
                }
            }
        }
        // Computed outside the lock: a parse may take long and need other files.
        let d = make(&self.cached_bytes(path)?);
        let mut cache = self.derived.lock().unwrap_or_else(|e| e.into_inner());
        cache.insert(key, (version, d.clone()));
        Ok(d)
    }
    fn assembly_instances(&self, path: &Path) -> Result<Arc<[String]>, AssemblyError> {
        match &self.assemblies {
            Some(r) => r.instance_names(self, path),
            None => Err(AssemblyError::Unsupported),
        }
    }
    fn assembly_tree(&self, path: &Path) -> Result<Arc<[AssemblyInstance]>, AssemblyError> {
        match &self.assemblies {
            Some(r) => r.instances(self, path),
            None => Err(AssemblyError::Unsupported),
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn the_world_derives_once_per_version_of_a_file() {
        let dir = std::env::temp_dir().join(format!("dsm-world-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("a.step");
        std::fs::write(&path, "first").expect("write");
        let world = World::disk();
        let parses = AtomicUsize::new(0);
        let parse = |bytes: &[u8]| -> Derived {
            parses.fetch_add(1, Ordering::SeqCst);
            Arc::new(bytes.len())
        };
        let len = |w: &World| {
            let d = w.derived(&path, "len", &parse).expect("readable");
            *d.downcast_ref::<usize>().expect("a length")
        };
        assert_eq!((len(&world), len(&world)), (5, 5));
        assert_eq!(parses.load(Ordering::SeqCst), 1, "unchanged: parsed once");
        std::fs::write(&path, "second!").expect("write");
        assert_eq!(len(&world), 7, "a new version is read again");
        assert_eq!(parses.load(Ordering::SeqCst), 2);
        // A buffer over the file is a version of its own.
        let mut world = world;
        world.set_buffer(path.clone(), "buffer text".into());
        assert_eq!(world.read(&path).expect("buffer"), "buffer text");
        world.close_buffer(&path);
        assert_eq!(world.read(&path).expect("disk"), "second!");
        std::fs::remove_dir_all(&dir).ok();
    }
}
