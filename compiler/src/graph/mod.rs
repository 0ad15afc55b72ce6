//! The POMDP graph stage: from a checked product, its psi and one robot system to the
//! precomputed graph the runtime's solvers read (format in `dsm_runtime::graph`).

pub mod build;
pub mod eol;
pub mod symmetry;

use crate::error::CheckError;
use crate::geometry::psi;
use crate::model::Model;
use crate::source::{Provider, SourceDb};
use dsm_runtime::graph::{Graph, SourceHash};
use std::path::Path;
use std::time::{Duration, Instant};

/// Time spent per stage, for the compile summary.
#[derive(Debug, Default)]
pub struct Timings {
    pub geometry: Duration,
    pub graph: Duration,
}

/// The graph of a checked product on one system: geometry (cached), then the graph, with
/// the hashes of every source and mesh it came from.
pub fn compile(
    model: &Model,
    db: &SourceDb,
    provider: &dyn Provider,
    system: Option<&str>,
    opts: (psi::Options, build::GraphOptions),
    cache_dir: Option<&Path>,
) -> Result<(Graph, Vec<CheckError>, Timings), Vec<CheckError>> {
    let available = || model.systems.iter().map(|s| s.name.clone()).collect();
    let name = system.map(str::to_string).or_else(|| {
        model
            .product
            .as_ref()?
            .system
            .as_ref()
            .map(|s| s.name.clone())
    });
    let Some(system) = name.as_deref().and_then(|n| model.system(n)) else {
        return Err(vec![CheckError::NoSystem {
            name,
            available: available(),
        }]);
    };
    let mut timings = Timings::default();
    let t = Instant::now();
    let (analysis, warnings, solids) =
        crate::geometry::analyze_model(model, provider, opts.0, cache_dir, &|| {})?;
    timings.geometry = t.elapsed();
    let t = Instant::now();
    let mut graph = build::build(model, system, &analysis, &solids, opts.1).map_err(|e| {
        vec![CheckError::Graph {
            message: e.to_string(),
        }]
    })?;
    timings.graph = t.elapsed();
    graph.sources = source_hashes(model, db, provider);
    Ok((graph, warnings, timings))
}

fn hash(bytes: &[u8]) -> String {
    format!("{:016x}", xxhash_rust::xxh3::xxh3_64(bytes))
}

fn source_hashes(model: &Model, db: &SourceDb, provider: &dyn Provider) -> Vec<SourceHash> {
    let mut out: Vec<SourceHash> = db
        .iter()
        .map(|(id, f)| SourceHash {
            path: db.display_path(id),
            xxh3: hash(f.text.as_bytes()),
        })
        .collect();
    let mut meshes: Vec<&Path> = model
        .parts
        .iter()
        .filter_map(|p| match &p.geometry {
            crate::model::Geometry::Mesh { path, .. }
            | crate::model::Geometry::Step { path, .. } => Some(path.as_path()),
            _ => None,
        })
        .collect();
    meshes.sort();
    meshes.dedup();
    for m in meshes {
        let bytes = provider.read_bytes(m).unwrap_or_default();
        out.push(SourceHash {
            path: m.to_string_lossy().replace('\\', "/"),
            xxh3: hash(&bytes),
        });
    }
    out
}
