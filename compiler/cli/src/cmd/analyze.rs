//! `dsmc analyze`: free directions of every part of an assembly given as meshes alone (STL,
//! OBJ or a STEP assembly; no .dsm file), as a table or the documented JSON.

use super::common::{GeometryArgs, pairs_progress, render, usage};
use dsm_frontend::diagnostic::Diagnostic;
use dsm_frontend::error::CheckError;
use dsm_frontend::model::{MeshFormat, Placement};
use dsm_frontend::source::{Provider, SourceDb};
use dsm_frontend::units::length_factor;
use dsm_geometry::assemble::{MeshCache, MeshSpec, suspect_units};
use dsm_geometry::directions::AXIS_NAMES;
use dsm_geometry::mesh::Mesh;
use dsm_geometry::psi::{self, Analysis, Solid};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// STL or OBJ files; each file is a part named by its stem, each object of a
    /// multi-object OBJ a part named FILE:OBJECT (the file's stem and the object).
    meshes: Vec<PathBuf>,
    /// One OBJ file holding the whole assembly, one part per object.
    #[arg(long)]
    assembly: Option<PathBuf>,
    /// The meshes' length unit.
    #[arg(long, default_value = "mm")]
    units: String,
    #[command(flatten)]
    geometry: GeometryArgs,
    /// Print the documented JSON (docs/geometry.md) instead of a table.
    #[arg(long)]
    json: bool,
}

/// Findings about bare meshes point into no source file.
fn show(findings: &[CheckError]) {
    let diags: Vec<Diagnostic> = findings.iter().map(CheckError::diagnostic).collect();
    render(&diags, &SourceDb::default());
}

impl Args {
    pub fn run(self) -> ExitCode {
        let Some(scale) = length_factor(&self.units) else {
            return usage(format_args!(
                "unknown length unit `{}` (mm, cm, m, um, in)",
                self.units
            ));
        };
        if self.meshes.is_empty() && self.assembly.is_none() {
            return usage("name mesh files, or an assembly with --assembly FILE.obj");
        }
        let opts = self.geometry.options();
        let solids = match mesh_solids(
            &self.meshes,
            self.assembly.as_deref(),
            scale,
            opts.tolerance_mm,
        ) {
            Ok(s) => s,
            Err(e) => {
                show(&e);
                return ExitCode::from(1);
            }
        };
        let n = solids.len();
        let bar = pairs_progress(n * n.saturating_sub(1) / 2);
        let a = match psi::analyze(&solids, opts, &|| bar.inc(1)) {
            Ok(a) => a,
            Err(e) => return usage(e),
        };
        bar.finish_and_clear();
        for x in &a.interferences {
            show(&[CheckError::Interpenetration {
                at: None,
                other: None,
                a: a.names[x.a].clone(),
                b: a.names[x.b].clone(),
                depth_mm: x.depth_mm,
                tolerance_mm: a.tolerance_mm,
            }]);
        }
        if self.json {
            // Straight to text: a serde_json::Value would reorder the documented keys.
            match serde_json::to_string_pretty(&dsm_geometry::report::report(&a)) {
                Ok(s) => println!("{s}"),
                Err(e) => return usage(e),
            }
        } else {
            print_table(&a);
        }
        ExitCode::SUCCESS
    }
}

fn format_of(path: &Path) -> Option<MeshFormat> {
    match path
        .extension()?
        .to_string_lossy()
        .to_ascii_lowercase()
        .as_str()
    {
        "stl" => Some(MeshFormat::Stl),
        "obj" => Some(MeshFormat::Obj),
        _ => None,
    }
}

/// The parts named on the command line: a file per part, or an OBJ's objects.
fn mesh_solids(
    meshes: &[PathBuf],
    assembly: Option<&Path>,
    scale: f64,
    tolerance: f64,
) -> Result<Vec<Solid>, Vec<CheckError>> {
    let placement = Placement::default();
    let mut cache = MeshCache::new(crate::world());
    let mut warnings = vec![];
    let mut out: Vec<Solid> = vec![];
    let mut problems = vec![];
    for (path, whole) in meshes
        .iter()
        .map(|p| (p.as_path(), false))
        .chain(assembly.map(|a| (a, true)))
    {
        let bad = |reason: String| CheckError::BadMesh {
            at: None,
            part: stem(path),
            path: path.to_path_buf(),
            reason,
        };
        if is_step(path) {
            match step_solids(path, tolerance) {
                Ok(s) => out.extend(s),
                Err(e) => problems.push(bad(e)),
            }
            continue;
        }
        let Some(format) = format_of(path) else {
            problems.push(bad("not an .stl, .obj, .step or .stp file".into()));
            continue;
        };
        let objects = match format {
            MeshFormat::Obj => match crate::world()
                .read(path)
                .map_err(|e| e.to_string())
                .and_then(|t| Mesh::obj_objects(&t).map_err(|e| e.to_string()))
            {
                Ok(o) if whole || o.len() > 1 => o.into_iter().map(Some).collect(),
                Ok(_) => vec![None],
                Err(e) => {
                    problems.push(bad(e));
                    continue;
                }
            },
            MeshFormat::Stl => vec![None],
        };
        for object in objects {
            // An assembly file's objects are its parts; the objects of one of several mesh
            // files keep the file's name too (`chair:leg`), so six files of a chair do not
            // become fifteen parts that say nothing of where they came from.
            let name = match (&object, whole) {
                (Some(o), true) => o.clone(),
                (Some(o), false) => format!("{}:{o}", stem(path)),
                (None, _) => stem(path),
            };
            let spec = MeshSpec {
                name,
                path,
                format,
                object: object.as_deref(),
                scale_to_mm: scale,
                placement: &placement,
                at: None,
            };
            match cache.solid(&spec, &mut warnings) {
                Ok(s) => out.push(s),
                Err(e) => problems.push(e),
            }
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    for s in &out {
        if !seen.insert(s.name.clone()) {
            problems.push(CheckError::BadMesh {
                at: None,
                part: s.name.clone(),
                path: Default::default(),
                reason: "a second part of this name; rename one file or object".into(),
            });
        }
    }
    if !problems.is_empty() {
        return Err(problems);
    }
    warnings.extend(suspect_units(&out, &vec![None; out.len()]));
    warnings.extend(dsm_geometry::assemble::thin_parts(
        &out,
        &vec![None; out.len()],
        tolerance,
    ));
    if !warnings.is_empty() {
        show(&warnings);
    }
    Ok(out)
}

fn is_step(p: &Path) -> bool {
    p.extension().is_some_and(|e| {
        matches!(
            e.to_string_lossy().to_ascii_lowercase().as_str(),
            "step" | "stp"
        )
    })
}

/// The placed instances of a STEP assembly, tessellated at the chord of the contact
/// tolerance (`step::chord_mm`, as a spec's `assembly` is), with the B-rep's exact
/// cylinder axes.
fn step_solids(path: &Path, tolerance: f64) -> Result<Vec<Solid>, String> {
    let text = crate::world().read(path).map_err(|e| e.to_string())?;
    let parts = dsm_geometry::step::read(&text, dsm_geometry::step::chord_mm(tolerance))
        .map_err(|e| e.to_string())?;
    Ok(parts
        .into_iter()
        .map(|p| {
            let (lo, hi) = p.mesh.aabb();
            let mesh = p.mesh.weld(((hi - lo).norm() * 1e-7).max(1e-9));
            Solid {
                name: p.name,
                mesh,
                axes: p.axes,
            }
        })
        .collect())
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn print_table(a: &Analysis) {
    let all = vec![true; a.len()];
    println!(
        "{} parts, {} directions, tolerance {} mm",
        a.len(),
        a.directions.len(),
        a.tolerance_mm
    );
    for i in 0..a.len() {
        let free = a.removable(i, &all);
        let axes: Vec<&str> = (0..6)
            .filter(|&k| free.get(k))
            .map(|k| AXIS_NAMES[k])
            .collect();
        let pull = a.best_pull(i, &all).map(|k| {
            let v = a.directions.get(k);
            a.directions
                .name(k)
                .map(str::to_string)
                .unwrap_or(format!("[{:.3}, {:.3}, {:.3}]", v.x, v.y, v.z))
        });
        println!(
            "{:<20} free in {:>5} directions  axes: {:<16} pull: {}",
            a.names[i],
            free.count(),
            if axes.is_empty() {
                "-".to_string()
            } else {
                axes.join(" ")
            },
            pull.unwrap_or_else(|| "- (blocked)".into())
        );
    }
    let liaisons: Vec<String> = a
        .contacts
        .iter()
        .map(|&(i, j)| format!("{}-{}", a.names[i], a.names[j]))
        .collect();
    println!(
        "liaisons: {}",
        if liaisons.is_empty() {
            "-".into()
        } else {
            liaisons.join(", ")
        }
    );
}
