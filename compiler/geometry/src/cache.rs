//! psi results on disk, keyed by everything they depend on, so recompiling an unchanged
//! product is instant. An entry is a header line - the format, the key and a checksum of
//! the body - and the analysis as JSON. One that fails to read is ignored and rewritten;
//! one whose body does not match its checksum (altered or damaged) too, and the caller
//! says so ([`Loaded::Damaged`]).

use crate::psi::{Analysis, Options, Solid};
use std::path::{Path, PathBuf};
use xxhash_rust::xxh3::Xxh3;

/// Bump when the analysis changes meaning: old entries then miss.
const FORMAT: u32 = 7;

/// The key of an analysis: the format, the options, and every solid's name, vertices,
/// triangles and feature axes, bit for bit.
pub fn key(solids: &[Solid], opts: &Options) -> u64 {
    let mut h = Xxh3::new();
    h.update(&FORMAT.to_le_bytes());
    h.update(&(opts.sampled as u64).to_le_bytes());
    h.update(&opts.tolerance_mm.to_bits().to_le_bytes());
    for s in solids {
        h.update(&(s.name.len() as u64).to_le_bytes());
        h.update(s.name.as_bytes());
        h.update(&(s.mesh.vertices.len() as u64).to_le_bytes());
        h.update(&(s.axes.len() as u64).to_le_bytes());
        h.update(&(s.mesh.triangles.len() as u64).to_le_bytes());
        for v in s.mesh.vertices.iter().chain(&s.axes) {
            for c in v.iter() {
                h.update(&c.to_bits().to_le_bytes());
            }
        }
        for t in &s.mesh.triangles {
            for i in t {
                h.update(&i.to_le_bytes());
            }
        }
    }
    h.digest()
}

pub fn path(dir: &Path, key: u64) -> PathBuf {
    dir.join(format!("psi-{key:016x}.json"))
}

/// What the cache holds for a key.
pub enum Loaded {
    Hit(Analysis),
    /// No entry, or one of another format or key, or unreadable.
    Miss,
    /// An entry whose body does not match its checksum.
    Damaged(PathBuf),
}

/// The most a cache entry may take: larger is not one of ours.
const MAX_ENTRY_BYTES: u64 = 1 << 30;

fn header(key: u64, body: &[u8]) -> String {
    format!(
        "dsm-psi {FORMAT} {key:016x} {:016x}\n",
        xxhash_rust::xxh3::xxh3_64(body)
    )
}

pub fn load(dir: &Path, key: u64) -> Loaded {
    let file = path(dir, key);
    let Ok(meta) = std::fs::metadata(&file) else {
        return Loaded::Miss;
    };
    if !meta.is_file() || meta.len() > MAX_ENTRY_BYTES {
        return Loaded::Miss;
    }
    let Ok(bytes) = std::fs::read(&file) else {
        return Loaded::Miss;
    };
    let Some(split) = bytes.iter().position(|&b| b == b'\n') else {
        return Loaded::Miss;
    };
    let (head, body) = (&bytes[..=split], &bytes[split + 1..]);
    let ours = format!("dsm-psi {FORMAT} {key:016x} ");
    if !head.starts_with(ours.as_bytes()) {
        return Loaded::Miss;
    }
    if head != header(key, body).as_bytes() {
        return Loaded::Damaged(file);
    }
    match serde_json::from_slice(body) {
        Ok(a) => Loaded::Hit(a),
        Err(_) => Loaded::Damaged(file),
    }
}

/// Stores through a temporary file and a rename: a reader never sees half an entry.
pub fn store(dir: &Path, key: u64, a: &Analysis) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let body = serde_json::to_vec(a).map_err(std::io::Error::other)?;
    let mut json = header(key, &body).into_bytes();
    json.extend_from_slice(&body);
    let target = path(dir, key);
    // Unique per process, thread and call: two writers of one entry never share a file.
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let tmp = target.with_extension(format!("tmp{}-{n}-{nanos}", std::process::id()));
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)?;
    std::io::Write::write_all(&mut file, &json)?;
    drop(file);
    std::fs::rename(&tmp, target).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}
