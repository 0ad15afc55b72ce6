//! psi results on disk, keyed by everything they depend on, so recompiling an unchanged
//! product is instant. A cache entry that fails to read is ignored and rewritten.

use crate::psi::{Analysis, Options, Solid};
use std::path::{Path, PathBuf};
use xxhash_rust::xxh3::Xxh3;

/// Bump when the analysis changes meaning: old entries then miss.
const FORMAT: u32 = 5;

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

pub fn load(dir: &Path, key: u64) -> Option<Analysis> {
    let text = std::fs::read(path(dir, key)).ok()?;
    serde_json::from_slice(&text).ok()
}

/// Stores through a temporary file and a rename: a reader never sees half an entry.
pub fn store(dir: &Path, key: u64, a: &Analysis) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let json = serde_json::to_vec(a).map_err(std::io::Error::other)?;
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
