//! `dsmc analyze` and `dsmc psi`: the geometry stage from the command line.

use dsm_frontend::diagnostic::{self, Diagnostic};
use dsm_frontend::error::CheckError;
use dsm_frontend::model::{MeshFormat, Placement};
use dsm_frontend::source::SourceDb;
use dsm_frontend::units::length_factor;
use dsm_geometry::assemble::{MeshCache, MeshSpec, suspect_units};
use dsm_geometry::directions::AXIS_NAMES;
use dsm_geometry::mesh::Mesh;
use dsm_geometry::psi::{self, Analysis, Options, Solid};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::Path;
use std::process::ExitCode;

fn print(diags: &[Diagnostic], db: &SourceDb) {
    eprint!(
        "{}",
        diagnostic::render(diags, db, std::io::stderr().is_terminal())
    );
}

fn errors(errors: Vec<CheckError>) -> ExitCode {
    let diags: Vec<Diagnostic> = errors.iter().map(CheckError::diagnostic).collect();
    print(&diags, &SourceDb::default());
    ExitCode::from(1)
}

fn usage(message: String) -> ExitCode {
    eprintln!("error: {message}");
    ExitCode::from(2)
}

/// A progress bar on stderr for the pairs, hidden when stderr is not a terminal.
fn progress(pairs: usize) -> ProgressBar {
    let target = if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(pairs as u64), target);
    if let Ok(style) = ProgressStyle::with_template("psi {bar:40} {pos}/{len} pairs ({eta})") {
        bar.set_style(style);
    }
    bar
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
    meshes: &[std::path::PathBuf],
    assembly: Option<&Path>,
    scale: f64,
    tolerance: f64,
) -> Result<Vec<Solid>, Vec<CheckError>> {
    let placement = Placement::default();
    let mut cache = MeshCache::new(crate::world());
    let mut warnings = vec![];
    let mut out: Vec<Solid> = vec![];
    let mut problems = vec![];
    for path in meshes
        .iter()
        .map(|p| (p.as_path(), false))
        .chain(assembly.map(|a| (a, true)))
    {
        let (path, whole) = path;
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
            MeshFormat::Obj => match std::fs::read_to_string(path)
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
            let name = object.clone().unwrap_or_else(|| stem(path));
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
        let diags: Vec<Diagnostic> = warnings.iter().map(CheckError::diagnostic).collect();
        print(&diags, &SourceDb::default());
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

/// The placed instances of a STEP assembly, tessellated at a quarter of the contact
/// tolerance (chord errors stay well inside it), with the B-rep's exact cylinder axes.
fn step_solids(path: &Path, tolerance: f64) -> Result<Vec<Solid>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    let parts = dsm_geometry::step::read(&text, tolerance / 4.0).map_err(|e| e.to_string())?;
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

pub fn analyze(
    meshes: &[std::path::PathBuf],
    assembly: Option<&Path>,
    units: &str,
    opts: Options,
    json: bool,
) -> ExitCode {
    let Some(scale) = length_factor(units) else {
        return usage(format!("unknown length unit `{units}` (mm, cm, m, um, in)"));
    };
    if meshes.is_empty() && assembly.is_none() {
        return usage("name mesh files, or an assembly with --assembly FILE.obj".into());
    }
    let solids = match mesh_solids(meshes, assembly, scale, opts.tolerance_mm) {
        Ok(s) => s,
        Err(e) => return errors(e),
    };
    let n = solids.len();
    let bar = progress(n * n);
    let a = match psi::analyze(&solids, opts, &|| bar.inc(1)) {
        Ok(a) => a,
        Err(e) => return usage(e),
    };
    bar.finish_and_clear();
    for x in &a.interferences {
        let w = CheckError::Interpenetration {
            at: None,
            other: None,
            a: a.names[x.a].clone(),
            b: a.names[x.b].clone(),
            depth_mm: x.depth_mm,
            tolerance_mm: a.tolerance_mm,
        };
        print(&[w.diagnostic()], &SourceDb::default());
    }
    if json {
        match serde_json::to_string_pretty(&dsm_geometry::report::report(&a)) {
            Ok(s) => println!("{s}"),
            Err(e) => return usage(e.to_string()),
        }
    } else {
        print_table(&a);
    }
    ExitCode::SUCCESS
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

pub fn psi(
    file: &Path,
    part_i: &str,
    part_j: Option<&str>,
    svg: Option<&Path>,
    opts: Options,
    use_cache: bool,
) -> ExitCode {
    let checked = dsm_frontend::check(file, crate::world());
    let diags = checked.diagnostics();
    let Some(model) = checked.model else {
        print(&diags, &checked.db);
        return ExitCode::from(1);
    };
    let find = |name: &str| model.parts.iter().position(|p| p.name == name);
    let names: Vec<&str> = model.parts.iter().map(|p| p.name.as_str()).collect();
    let Some(i) = find(part_i) else {
        return usage(format!(
            "no part `{part_i}` in {} (parts: {})",
            file.display(),
            names.join(", ")
        ));
    };
    let j = match part_j.map(|p| (p, find(p))) {
        Some((p, None)) => {
            return usage(format!(
                "no part `{p}` in {} (parts: {})",
                file.display(),
                names.join(", ")
            ));
        }
        Some((_, Some(j))) if j == i => return usage("PART_I and PART_J must differ".into()),
        Some((_, j)) => j,
        None => None,
    };
    let cache_dir = file
        .parent()
        .map(|d| d.join(".dsm-cache"))
        .filter(|_| use_cache);
    let n = model.parts.len();
    let bar = progress(n * n);
    let result =
        dsm_geometry::analyze_model(&model, crate::world(), opts, cache_dir.as_deref(), &|| {
            bar.inc(1)
        });
    bar.finish_and_clear();
    let (a, warnings, _) = match result {
        Ok(r) => r,
        Err(e) => {
            let diags: Vec<Diagnostic> = e.iter().map(CheckError::diagnostic).collect();
            print(&diags, &checked.db);
            return ExitCode::from(1);
        }
    };
    let warn: Vec<Diagnostic> = diags
        .into_iter()
        .chain(warnings.iter().map(CheckError::diagnostic))
        .collect();
    print(&warn, &checked.db);
    let (bits, title) = match j {
        Some(j) => (
            a.pair(i, j).clone(),
            format!(
                "psi({}, {}): {} free against {}",
                part_i,
                part_j.unwrap_or(""),
                part_i,
                part_j.unwrap_or("")
            ),
        ),
        None => (
            a.removable(i, &vec![true; n]),
            format!("removability of {part_i}: free against all other parts together"),
        ),
    };
    let axes: Vec<&str> = (0..6)
        .filter(|&k| bits.get(k))
        .map(|k| AXIS_NAMES[k])
        .collect();
    println!("{title}");
    println!(
        "free in {} of {} directions; axes: {}",
        bits.count(),
        a.directions.len(),
        if axes.is_empty() {
            "-".into()
        } else {
            axes.join(" ")
        }
    );
    if j.is_none() {
        // What is in the way along each axis, the first thing a user asks.
        for (k, name) in AXIS_NAMES.iter().enumerate() {
            let blockers: Vec<&str> = a
                .blockers(i, k)
                .into_iter()
                .map(|b| a.names[b].as_str())
                .collect();
            if !blockers.is_empty() {
                println!("  {name}: blocked by {}", blockers.join(", "));
            }
        }
        if let Some(k) = a.best_pull(i, &vec![true; n]) {
            let v = a.directions.get(k);
            println!("  pull along [{:.4}, {:.4}, {:.4}]", v.x, v.y, v.z);
        }
    }
    if let Some(out) = svg {
        let drawn = dsm_geometry::plot::svg(&a, &bits, &title)
            .and_then(|s| crate::write_atomic(out, &s).map_err(|e| e.to_string()));
        if let Err(e) = drawn {
            eprintln!("error: cannot write {}: {e}", out.display());
            return ExitCode::from(1);
        }
        eprintln!("wrote {}", out.display());
    }
    ExitCode::SUCCESS
}
