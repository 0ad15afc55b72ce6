//! From the resolved model, or from mesh files alone, to the solids psi is computed on:
//! meshes loaded once per file, primitives tessellated, everything placed in the product
//! frame in mm, with the defects a user should hear about.

use crate::features::cylinder_axes;
use crate::mesh::{Mesh, MeshError, V3, rotation};
use crate::psi::Solid;
use dsm_frontend::error::CheckError;
use dsm_frontend::model::{Geometry, MeshFormat, Model, Placement};
use dsm_frontend::source::{Loc, Provider};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Tessellation chord error of primitives, mm.
pub const CHORD_MM: f64 = 0.01;

/// A mesh to load: a file, maybe one object of it, its scale, where it sits.
pub struct MeshSpec<'a> {
    pub name: String,
    pub path: &'a Path,
    pub format: MeshFormat,
    pub object: Option<&'a str>,
    pub scale_to_mm: f64,
    pub placement: &'a Placement,
    pub at: Option<Loc>,
}

/// Reads mesh files at most once each.
pub struct MeshCache<'p> {
    provider: &'p dyn Provider,
    files: BTreeMap<PathBuf, Result<Vec<u8>, String>>,
}

impl<'p> MeshCache<'p> {
    pub fn new(provider: &'p dyn Provider) -> Self {
        MeshCache {
            provider,
            files: BTreeMap::new(),
        }
    }

    fn bytes(&mut self, path: &Path) -> Result<&[u8], String> {
        let provider = self.provider;
        let entry = self.files.entry(path.to_path_buf()).or_insert_with(|| {
            provider
                .read_bytes(path)
                .map_err(|e| format!("unreadable ({e})"))
        });
        entry.as_deref().map_err(Clone::clone)
    }

    /// Loads, welds, scales and places one mesh; its own warnings go to `warnings`.
    pub fn solid(
        &mut self,
        spec: &MeshSpec<'_>,
        warnings: &mut Vec<CheckError>,
    ) -> Result<Solid, CheckError> {
        let bad = |reason: String| CheckError::BadMesh {
            at: spec.at,
            part: spec.name.clone(),
            path: spec.path.to_path_buf(),
            reason,
        };
        let bytes = self.bytes(spec.path).map_err(bad)?;
        let mesh = match spec.format {
            MeshFormat::Stl => Mesh::from_stl(bytes),
            MeshFormat::Obj => std::str::from_utf8(bytes)
                .map_err(|_| MeshError::Obj("not UTF-8 text".into()))
                .and_then(|t| Mesh::from_obj(t, spec.object)),
        }
        .map_err(|e| bad(e.to_string()))?;
        let mesh = weld(mesh).scaled(spec.scale_to_mm).placed(spec.placement);
        if mesh.triangles.is_empty() {
            return Err(bad(MeshError::Empty.to_string()));
        }
        mesh.in_range()
            .map_err(|e| bad(format!("{e} once scaled and placed")))?;
        let topo = mesh.topology();
        if !topo.is_closed() {
            warnings.push(CheckError::MeshNotClosed {
                at: spec.at,
                part: spec.name.clone(),
                open_edges: topo.open_edges,
                non_manifold_edges: topo.non_manifold_edges,
                misoriented_edges: topo.misoriented_edges,
            });
        }
        let axes = cylinder_axes(&mesh);
        Ok(Solid {
            name: spec.name.clone(),
            mesh,
            axes,
        })
    }
}

/// Welds coincident corners (STL keeps every triangle apart) at a size-relative epsilon.
/// The size is twice the farthest corner's distance from the corners' mean, which turns
/// with the part (a bounding box's diagonal does not): the slivers `Mesh::weld` drops must
/// be the same whichever way the file was exported.
fn weld(mesh: Mesh) -> Mesh {
    let n = mesh.vertices.len().max(1) as f64;
    let mean = mesh.vertices.iter().fold(V3::zeros(), |s, v| s + v) / n;
    let size = 2.0
        * mesh
            .vertices
            .iter()
            .map(|v| (v - mean).norm())
            .fold(0.0, f64::max);
    mesh.weld((size * 1e-7).max(1e-9))
}

/// One instance of a STEP assembly, placed; the file is parsed and tessellated once per
/// version and chord through the provider's cache.
fn step_solid(
    provider: &dyn Provider,
    part: &dsm_frontend::model::Part,
    (path, instance): (&Path, &str),
    chord_mm: f64,
) -> Result<Solid, CheckError> {
    let bad = |reason: String| CheckError::BadMesh {
        at: Some(part.geometry_at),
        part: part.name.clone(),
        path: path.to_path_buf(),
        reason,
    };
    let parts =
        crate::step::read_cached(provider, path, chord_mm).map_err(|e| bad(e.to_string()))?;
    let p = parts
        .iter()
        .find(|p| p.name == instance)
        .ok_or_else(|| bad(format!("no instance `{instance}` in the assembly")))?;
    let mesh = weld(p.mesh.clone()).placed(&part.placement);
    let rot = crate::mesh::rotation(&part.placement);
    Ok(Solid {
        name: part.name.clone(),
        mesh,
        axes: p.axes.iter().map(|a| rot * a).collect(),
    })
}

/// The solids of a product, in the model's part order, with the problems of their meshes,
/// for an analysis at the contact tolerance `tolerance_mm` (STEP B-reps are tessellated at
/// [`crate::step::chord_mm`] of it).
pub fn solids(
    model: &Model,
    provider: &dyn Provider,
    tolerance_mm: f64,
) -> (Vec<Solid>, Vec<CheckError>) {
    let chord_mm = crate::step::chord_mm(tolerance_mm);
    let mut cache = MeshCache::new(provider);
    let mut out = vec![];
    let mut problems = vec![];
    for part in &model.parts {
        let solid = match &part.geometry {
            Geometry::Step { path, instance } => {
                step_solid(provider, part, (path, instance), chord_mm)
            }
            Geometry::Mesh {
                path,
                format,
                object,
                scale_to_mm,
            } => cache.solid(
                &MeshSpec {
                    name: part.name.clone(),
                    path,
                    format: *format,
                    object: object.as_deref(),
                    scale_to_mm: *scale_to_mm,
                    placement: &part.placement,
                    at: Some(part.geometry_at),
                },
                &mut problems,
            ),
            primitive => primitive_solid(&part.name, primitive, &part.placement)
                .ok_or(CheckError::InvalidGeometry {
                at: part.geometry_at,
                message: format!(
                    "part `{}` lies beyond {} mm of the origin, or is that large",
                    part.name,
                    crate::mesh::MAX_COORD_MM
                ),
                hint:
                    "check the sizes and `at:`; dimensions are in mm unless a unit says otherwise"
                        .into(),
            }),
        };
        match solid {
            Ok(s) => out.push(s),
            Err(e) => problems.push(e),
        }
    }
    let locs: Vec<Option<Loc>> = model.parts.iter().map(|p| Some(p.geometry_at)).collect();
    if out.len() == model.parts.len() {
        problems.extend(suspect_units(&out, &locs));
    }
    (out, problems)
}

fn primitive_solid(name: &str, g: &Geometry, placement: &Placement) -> Option<Solid> {
    let mesh = Mesh::primitive(g, CHORD_MM)?.placed(placement);
    mesh.in_range().ok()?;
    let axes = match g {
        Geometry::Cylinder { .. } | Geometry::Tube { .. } => vec![rotation(placement) * V3::z()],
        _ => vec![],
    };
    Some(Solid {
        name: name.to_string(),
        mesh,
        axes,
    })
}

/// Parts that erosion by `tolerance` nearly swallows (closed meshes only: the eroded volume
/// falls below a fifth of the original). A part repeated in the assembly (a moved copy of
/// an earlier one, `Mesh::motion_onto`) is judged once; only parts that
/// `erode::removal_bound` cannot clear - with a factor of two to spare - are eroded.
pub fn thin_parts(solids: &[Solid], locs: &[Option<Loc>], tolerance: f64) -> Vec<CheckError> {
    use rayon::prelude::*;
    // Each solid's original: the first solid it is a moved copy of.
    let mut original: Vec<usize> = Vec::with_capacity(solids.len());
    for (k, s) in solids.iter().enumerate() {
        let (lo, hi) = s.mesh.aabb();
        let eps = 1e-9 * (hi - lo).norm().max(1.0);
        let found = (0..k)
            .filter(|&o| original[o] == o)
            .find(|&o| solids[o].mesh.motion_onto(&s.mesh, eps).is_some());
        original.push(found.unwrap_or(k));
    }
    // Judged on originals only; a copy reads its original's verdict.
    let thin: Vec<bool> = (0..solids.len())
        .into_par_iter()
        .map(|k| original[k] == k && is_thin(&solids[k].mesh, tolerance))
        .collect();
    solids
        .iter()
        .zip(locs)
        .enumerate()
        .filter(|(k, _)| thin[original[*k]])
        .map(|(_, (s, at))| CheckError::ThinPart {
            at: *at,
            part: s.name.clone(),
            tolerance_mm: tolerance,
        })
        .collect()
}

/// Whether eroding a closed mesh by `tolerance` leaves less than a fifth of its volume.
fn is_thin(mesh: &Mesh, tolerance: f64) -> bool {
    if !mesh.topology().is_closed() {
        return false;
    }
    let mesh = mesh.oriented();
    let volume = mesh.volume();
    if 2.0 * crate::erode::removal_bound(&mesh, tolerance) <= 0.8 * volume {
        return false;
    }
    mesh.eroded(tolerance).volume() < 0.2 * volume
}

/// Parts about 1000 times larger or smaller than the median part: a file in m among mm.
pub fn suspect_units(solids: &[Solid], locs: &[Option<Loc>]) -> Vec<CheckError> {
    if solids.len() < 3 {
        return vec![];
    }
    let size = |s: &Solid| {
        let (lo, hi) = s.mesh.aabb();
        (hi - lo).norm().max(1e-12)
    };
    let mut sizes: Vec<f64> = solids.iter().map(size).collect();
    sizes.sort_by(f64::total_cmp);
    let median = sizes[sizes.len() / 2];
    solids
        .iter()
        .zip(locs)
        .filter_map(|(s, at)| {
            let ratio = size(s) / median;
            (!(1.0 / 200.0..=200.0).contains(&ratio)).then(|| CheckError::SuspectUnits {
                at: *at,
                part: s.name.clone(),
                ratio: if ratio > 1.0 { ratio } else { 1.0 / ratio },
                larger: ratio > 1.0,
            })
        })
        .collect()
}
