//! From CAD to psi: meshes in one frame, the direction set, and the free-direction relation
//! between every pair of parts, with the facts later stages derive from it.

pub mod assemble;
pub mod cache;
pub mod directions;
pub mod envelope;
pub mod erode;
pub mod extent;
pub mod facts;
pub mod features;
pub mod hull;
pub mod mesh;
pub mod orient;
pub mod plot;
pub mod psi;
pub mod report;
pub mod step;
pub mod sweep;
pub mod synthetic;
pub mod weld;

use dsm_frontend::error::CheckError;
use dsm_frontend::model::Model;
use dsm_frontend::source::Provider;
use std::path::Path;

/// psi for a checked product: the analysis (from the cache when nothing changed), the
/// geometric warnings, and the solids it was computed on. Errors are unreadable meshes.
pub fn analyze_model(
    model: &Model,
    provider: &dyn Provider,
    opts: psi::Options,
    cache_dir: Option<&Path>,
    progress: &(dyn Fn() + Sync),
) -> Result<(psi::Analysis, Vec<CheckError>, Vec<psi::Solid>), Vec<CheckError>> {
    let (solids, mut problems) = assemble::solids(model, provider, opts.tolerance_mm);
    if problems.iter().any(CheckError::is_error) {
        return Err(problems);
    }
    let locs: Vec<_> = model.parts.iter().map(|p| Some(p.geometry_at)).collect();
    problems.extend(assemble::thin_parts(&solids, &locs, opts.tolerance_mm));
    let key = cache::key(&solids, &opts);
    let cached = match cache_dir.map(|d| cache::load(d, key)) {
        Some(cache::Loaded::Hit(a)) => Some(a).filter(|a| a.is_consistent(&solids)),
        Some(cache::Loaded::Damaged(path)) => {
            problems.push(CheckError::CacheDamaged { path });
            None
        }
        Some(cache::Loaded::Miss) | None => None,
    };
    let analysis = match cached {
        Some(a) => a,
        None => {
            let a = psi::analyze(&solids, opts, progress).map_err(|e| {
                let psi::PsiError::Unindexable { index, .. } = &e;
                let part = &model.parts[*index];
                vec![CheckError::BadMesh {
                    at: Some(part.geometry_at),
                    part: part.name.clone(),
                    path: match &part.geometry {
                        dsm_frontend::model::Geometry::Mesh { path, .. }
                        | dsm_frontend::model::Geometry::Step { path, .. } => path.clone(),
                        _ => Default::default(),
                    },
                    reason: e.to_string(),
                }]
            })?;
            if let Some(d) = cache_dir {
                // A cache that cannot be written only costs time next run.
                let _ = cache::store(d, key, &a);
            }
            a
        }
    };
    for i in &analysis.interferences {
        problems.push(CheckError::Interpenetration {
            at: Some(model.parts[i.a].geometry_at),
            other: Some(model.parts[i.b].geometry_at),
            a: analysis.names[i.a].clone(),
            b: analysis.names[i.b].clone(),
            depth_mm: i.depth_mm,
            tolerance_mm: analysis.tolerance_mm,
        });
    }
    Ok((analysis, problems, solids))
}
