//! From parsed files to the resolved [`Model`]: namespaces, then each declaration lowered
//! with its properties checked, then the checks that need the whole product.

use crate::error::CheckError;
use crate::load::Loaded;
use crate::model::*;
use crate::source::{FileId, Loc, Provider, SourceDb, relative_to};
use crate::units::{Dimension, length_factor, length_unit_names};
use crate::values::{At, Cx, Props};
use dsm_grammar::ast::{Decl, DeclKind, Item, ValueKind};
use std::collections::BTreeMap;

/// A declaration with the file it came from.
type Declared<'a> = (FileId, &'a Decl);

/// Binds names and lowers every declaration; the model is returned only when it is wholly
/// valid, so every later stage may rely on it.
pub fn resolve(
    files: &[Loaded],
    db: &SourceDb,
    provider: &dyn Provider,
) -> (Option<Model>, Vec<CheckError>) {
    let mut cx = Cx {
        names: BTreeMap::new(),
        errors: vec![],
    };
    let steps = StepNames::default();
    let (synthetic, assembly_parts) = assemblies(&mut cx, files, db, provider, &steps);
    let mut by_kind: BTreeMap<DeclKind, Vec<Declared<'_>>> = BTreeMap::new();
    for f in files {
        for item in &f.ast.items {
            if let Item::Decl(d) = item {
                declare(&mut cx, &mut by_kind, f.file, d);
            }
        }
    }
    for (file, d) in &synthetic {
        declare(&mut cx, &mut by_kind, *file, d);
    }
    // References are indices into these declaration lists. A declaration that fails to
    // lower is reported and the model discarded, so indices never shift under a reference.
    let decls = |k: DeclKind| by_kind.get(&k).cloned().unwrap_or_default();
    let parts = lower(&mut cx, &decls(DeclKind::Part), |cx, f, d| {
        part(cx, db, provider, (&assembly_parts, &steps), f, d)
    });
    let tools = lower(&mut cx, &decls(DeclKind::Tool), tool);
    let observers = lower(&mut cx, &decls(DeclKind::Observer), observer);
    let conditions = lower(&mut cx, &decls(DeclKind::Condition), condition);
    let systems = lower(&mut cx, &decls(DeclKind::System), system);
    let scenarios = lower(&mut cx, &decls(DeclKind::Scenario), scenario);
    let product = decls(DeclKind::Product)
        .first()
        .map(|(f, d)| product(&mut cx, *f, d));
    let whole = || -> Option<Model> {
        Some(Model {
            parts: parts.into_iter().collect::<Option<_>>()?,
            tools: tools.into_iter().collect::<Option<_>>()?,
            observers: observers.into_iter().collect::<Option<_>>()?,
            conditions: conditions.into_iter().collect::<Option<_>>()?,
            systems: systems.into_iter().collect::<Option<_>>()?,
            scenarios: scenarios.into_iter().collect::<Option<_>>()?,
            product: product.map_or(Some(None), |p| p.map(Some))?,
        })
    };
    let Some(model) = whole().filter(|_| !cx.errors.iter().any(CheckError::is_error)) else {
        return (None, cx.errors);
    };
    crate::checks::whole_product(&mut cx, &model, &by_kind);
    let valid = !cx.errors.iter().any(CheckError::is_error);
    (valid.then_some(model), cx.errors)
}

fn lower<T>(
    cx: &mut Cx,
    decls: &[Declared<'_>],
    f: impl Fn(&mut Cx, FileId, &Decl) -> Option<T>,
) -> Vec<Option<T>> {
    decls.iter().map(|(file, d)| f(cx, *file, d)).collect()
}

fn declare<'a>(
    cx: &mut Cx,
    by_kind: &mut BTreeMap<DeclKind, Vec<Declared<'a>>>,
    file: FileId,
    d: &'a Decl,
) {
    let at = Loc {
        file,
        span: d.name.span,
    };
    let list = by_kind.entry(d.kind).or_default();
    let table = cx.names.entry(d.kind).or_default();
    if let Some((_, first)) = table.get(&d.name.name) {
        let first = *first;
        let e = if d.kind == DeclKind::Product {
            CheckError::SecondProduct { at, first }
        } else {
            CheckError::DuplicateName {
                at,
                first,
                kind: d.kind,
                name: d.name.name.clone(),
            }
        };
        cx.err(e);
        return;
    }
    if d.kind == DeclKind::Product {
        if let Some((_, first)) = table.values().next() {
            let first = *first;
            cx.err(CheckError::SecondProduct { at, first });
            return;
        }
    }
    table.insert(d.name.name.clone(), (list.len(), at));
    list.push((file, d));
}

/// The property keys a declaration accepts: what the checks hold it to and what an editor
/// offers. A scenario's keys are the conditions it sets priors of.
pub fn properties(kind: DeclKind) -> &'static [&'static str] {
    match kind {
        DeclKind::Part => &[
            "shape", "mesh", "step", "instance", "object", "units", "at", "rotate", "kind", "tags",
            "value", "on",
        ],
        DeclKind::Tool => &[
            "motion",
            "separates",
            "except",
            "p_success",
            "time",
            "speed",
            "pull_distance",
            "feed",
            "depth",
            "reach",
        ],
        DeclKind::Observer => &[
            "mode", "detects", "parts", "p_tp", "p_fp", "p_tn", "p_fn", "time",
        ],
        DeclKind::System => &["tools", "observers", "t_change", "t_place"],
        DeclKind::Condition => &["effect", "prior"],
        DeclKind::Product => &["title", "targets", "keep", "fixed", "system", "give_up"],
        DeclKind::Scenario => &[],
    }
}

/// Part names of STEP files, asked of the provider once per check (the provider's reader
/// is the geometry stage's; the front end never parses CAD itself).
type StepNames = std::cell::RefCell<BTreeMap<std::path::PathBuf, StepResult>>;
type StepResult = Result<std::sync::Arc<[String]>, crate::source::AssemblyError>;

/// Which assembly provides a part name: the file that said `assembly`, and its path literal.
type AssemblyParts = BTreeMap<String, (FileId, dsm_grammar::ast::StringLit)>;

fn step_names(steps: &StepNames, provider: &dyn Provider, path: &std::path::Path) -> StepResult {
    steps
        .borrow_mut()
        .entry(path.to_path_buf())
        .or_insert_with(|| provider.assembly_instances(path))
        .clone()
}

/// The parts `assembly "file.step"` items provide that no declaration names: synthetic
/// declarations (`step:` and `instance:` at the assembly's path), and every provided name.
fn assemblies(
    cx: &mut Cx,
    files: &[Loaded],
    db: &SourceDb,
    provider: &dyn Provider,
    steps: &StepNames,
) -> (Vec<(FileId, Decl)>, AssemblyParts) {
    use dsm_grammar::ast::{Ident, Property, Value};
    let declared: std::collections::BTreeSet<&str> = files
        .iter()
        .flat_map(|f| f.ast.items.iter())
        .filter_map(|i| match i {
            Item::Decl(d) if d.kind == DeclKind::Part => Some(d.name.name.as_str()),
            _ => None,
        })
        .collect();
    let (mut synthetic, mut provided) = (vec![], AssemblyParts::new());
    for f in files {
        for item in &f.ast.items {
            let Item::Assembly(a) = item else { continue };
            let path = relative_to(&db.get(f.file).path, &a.path.value);
            let at = Loc {
                file: f.file,
                span: a.path.span,
            };
            if !provider.exists(&path) {
                cx.err(missing_mesh(at, path, provider));
                continue;
            }
            let names = match step_names(steps, provider, &path) {
                Ok(n) => n,
                Err(e) => {
                    cx.err(CheckError::WrongValue {
                        at,
                        expected: "a STEP assembly with solids".into(),
                        found: e.to_string(),
                        hint: Some(
                            "export AP203, AP214 or AP242 with solids (MANIFOLD_SOLID_BREP)".into(),
                        ),
                    });
                    continue;
                }
            };
            let span = a.path.span;
            let string = |s: &str| Value {
                kind: ValueKind::String(s.to_string()),
                span,
            };
            let key = |k: &str| Ident {
                name: k.to_string(),
                span,
            };
            for n in names.iter() {
                provided
                    .entry(n.clone())
                    .or_insert((f.file, a.path.clone()));
                if declared.contains(n.as_str()) {
                    continue;
                }
                synthetic.push((
                    f.file,
                    Decl {
                        kind: DeclKind::Part,
                        kind_span: span,
                        name: key(n),
                        props: vec![
                            Property {
                                key: key("step"),
                                value: string(&a.path.value),
                                span,
                            },
                            Property {
                                key: key("instance"),
                                value: string(n),
                                span,
                            },
                        ],
                        span,
                    },
                ));
            }
        }
    }
    (synthetic, provided)
}

/// `step: "file.step"` (and `instance:`, default: the part's own name).
fn step_geometry(
    cx: &mut Cx,
    db: &SourceDb,
    provider: &dyn Provider,
    steps: &StepNames,
    (file, lit): (FileId, &dsm_grammar::ast::StringLit),
    instance: (String, Loc),
) -> Option<Geometry> {
    let path = relative_to(&db.get(file).path, &lit.value);
    let at = Loc {
        file,
        span: lit.span,
    };
    if !provider.exists(&path) {
        cx.err(missing_mesh(at, path, provider));
        return None;
    }
    match step_names(steps, provider, &path) {
        Ok(names) if names.contains(&instance.0) => Some(Geometry::Step {
            path,
            instance: instance.0,
        }),
        Ok(names) => {
            cx.err(CheckError::WrongValue {
                at: instance.1,
                expected: "a part of the STEP assembly".into(),
                found: format!("`{}`", instance.0),
                hint: Some(format!("its parts: {}", names.join(", "))),
            });
            None
        }
        Err(e) => {
            cx.err(CheckError::WrongValue {
                at,
                expected: "a STEP assembly with solids".into(),
                found: e.to_string(),
                hint: Some("export AP203, AP214 or AP242 with solids (MANIFOLD_SOLID_BREP)".into()),
            });
            None
        }
    }
}

fn part(
    cx: &mut Cx,
    db: &SourceDb,
    provider: &dyn Provider,
    (assembly, steps): (&AssemblyParts, &StepNames),
    file: FileId,
    d: &Decl,
) -> Option<Part> {
    let p = Props::new(cx, file, d, properties(DeclKind::Part));
    let geometry_at = p.loc(
        p.get("mesh")
            .or(p.get("shape"))
            .or(p.get("step"))
            .map_or(d.name.span, |g| g.value.span),
    );
    let instance = match p.get("instance") {
        Some(i) => (At::of(&p, i).string(cx)?.to_string(), p.loc(i.value.span)),
        None => (d.name.name.clone(), p.loc(d.name.span)),
    };
    let step = match p.get("step") {
        Some(s) => match &s.value.kind {
            ValueKind::String(v) => Some((
                file,
                dsm_grammar::ast::StringLit {
                    value: v.clone(),
                    span: s.value.span,
                },
            )),
            _ => {
                At::of(&p, s).string(cx)?;
                None
            }
        },
        // A declared part named like an assembly instance takes the assembly's geometry.
        None if p.get("shape").is_none() && p.get("mesh").is_none() => {
            assembly.get(&d.name.name).map(|(f, lit)| (*f, lit.clone()))
        }
        None => None,
    };
    if let Some(s) = &step {
        if let Some(other) = p.get("mesh").or(p.get("shape")) {
            cx.err(CheckError::ConflictingProperties {
                at: p.loc(other.key.span),
                other: Loc {
                    file: s.0,
                    span: s.1.span,
                },
                key: other.key.name.clone(),
                other_key: "step".into(),
            });
            return None;
        }
    }
    let geometry = match (p.get("shape"), p.get("mesh")) {
        _ if step.is_some() => {
            let s = step.as_ref()?;
            step_geometry(cx, db, provider, steps, (s.0, &s.1), instance)
        }
        (Some(s), None) => {
            for key in ["object", "units"] {
                if let Some(extra) = p.get(key) {
                    cx.err(CheckError::ConflictingProperties {
                        at: p.loc(extra.key.span),
                        other: p.loc(s.key.span),
                        key: key.into(),
                        other_key: "shape".into(),
                    });
                }
            }
            shape(cx, At::of(&p, s))
        }
        (None, Some(m)) => mesh(cx, db, provider, &p, At::of(&p, m)),
        (Some(s), Some(m)) => {
            cx.err(CheckError::ConflictingProperties {
                at: p.loc(m.key.span),
                other: p.loc(s.key.span),
                key: "mesh".into(),
                other_key: "shape".into(),
            });
            None
        }
        (None, None) => {
            p.required(
                cx,
                "shape",
                "box(size: [10, 10, 10] mm)`, `mesh: \"part.stl\"` or `step: \"assembly.step\"",
            );
            None
        }
    };
    let translation_mm = match p.get("at") {
        Some(a) => At::of(&p, a).vec3(cx, Dimension::Length),
        None => Some([0.0; 3]),
    };
    let rotation_deg = match p.get("rotate") {
        Some(r) => At::of(&p, r).vec3(cx, Dimension::Angle),
        None => Some([0.0; 3]),
    };
    let kind = match p.get("kind") {
        Some(k) => Some(At::of(&p, k).ident(cx).map(str::to_string)),
        None => Some(None),
    };
    let tags = match p.get("tags") {
        Some(t) => At::of(&p, t)
            .elements()
            .iter()
            .map(|e| e.ident(cx).map(str::to_string))
            .collect::<Option<Vec<_>>>(),
        None => Some(vec![]),
    };
    let value_s = match p.get("value") {
        Some(v) => At::of(&p, v).positive(cx, Dimension::Time, true),
        None => Some(0.0),
    };
    let on = match p.get("on") {
        Some(o) => {
            let at = p.loc(o.value.span);
            match At::of(&p, o).reference(cx, DeclKind::Part) {
                Some((_, n)) if n == d.name.name => {
                    cx.err(CheckError::ThreadCycle { at, parts: vec![n] });
                    None
                }
                Some((i, n)) => Some(Some((Ref::new(i, n), at))),
                None => None,
            }
        }
        None => Some(None),
    };
    let (on, on_at) = match on? {
        Some((r, at)) => (Some(r), Some(at)),
        None => (None, None),
    };
    Some(Part {
        name: d.name.name.clone(),
        geometry: geometry?,
        placement: Placement {
            translation_mm: translation_mm?,
            rotation_deg: rotation_deg?,
        },
        kind: kind?,
        tags: tags?,
        value_s: value_s?,
        on,
        geometry_at,
        on_at,
    })
}

const SHAPES: [&str; 3] = ["box", "cylinder", "tube"];

fn shape(cx: &mut Cx, at: At<'_>) -> Option<Geometry> {
    let Some(call) = at.call(
        cx,
        &["size", "radius", "length", "outer_radius", "inner_radius"],
    ) else {
        at.wrong(
            cx,
            "a shape",
            Some("write `box(size: [x, y, z] mm)`, `cylinder(radius: r, length: l)` or `tube(outer_radius: R, inner_radius: r, length: l)`".into()),
        );
        return None;
    };
    let allowed: &[&str] = match call.callee {
        "box" => &["size"],
        "cylinder" => &["radius", "length"],
        "tube" => &["outer_radius", "inner_radius", "length"],
        other => {
            cx.err(CheckError::UnknownWord {
                at: at.loc(),
                what: "shape",
                word: other.to_string(),
                allowed: SHAPES.to_vec(),
            });
            return None;
        }
    };
    for (name, arg) in &call.named {
        if !allowed.contains(name) {
            cx.err(CheckError::WrongValue {
                at: arg.loc(),
                expected: format!("an argument of `{}`: {}", call.callee, allowed.join(", ")),
                found: format!("`{name}`"),
                hint: None,
            });
            return None;
        }
    }
    let len = |cx: &mut Cx, name: &'static str| {
        call.required(cx, name, "10 mm")
            .and_then(|a| a.positive(cx, Dimension::Length, false))
    };
    match call.callee {
        "box" => {
            let size = call
                .required(cx, "size", "[10, 10, 10] mm")?
                .vec3(cx, Dimension::Length)?;
            if size.iter().any(|s| *s <= 0.0) {
                cx.err(CheckError::InvalidGeometry {
                    at: at.loc(),
                    message: "a box needs three positive edge lengths".into(),
                    hint: "write e.g. `box(size: [120, 80, 10] mm)`".into(),
                });
                return None;
            }
            Some(Geometry::Box { size_mm: size })
        }
        "cylinder" => {
            let (r, l) = (len(cx, "radius"), len(cx, "length"));
            Some(Geometry::Cylinder {
                radius_mm: r?,
                length_mm: l?,
            })
        }
        _ => {
            let (o, i, l) = (
                len(cx, "outer_radius"),
                len(cx, "inner_radius"),
                len(cx, "length"),
            );
            let (o, i, l) = (o?, i?, l?);
            if i >= o {
                cx.err(CheckError::InvalidGeometry {
                    at: at.loc(),
                    message: format!("a tube's inner radius ({i} mm) must be smaller than its outer radius ({o} mm)"),
                    hint: "swap the radii, or use `cylinder` for a solid part".into(),
                });
                return None;
            }
            Some(Geometry::Tube {
                outer_radius_mm: o,
                inner_radius_mm: i,
                length_mm: l,
            })
        }
    }
}

fn mesh(
    cx: &mut Cx,
    db: &SourceDb,
    provider: &dyn Provider,
    p: &Props<'_>,
    at: At<'_>,
) -> Option<Geometry> {
    let rel = at.string(cx)?;
    let path = relative_to(&db.get(p.file).path, rel);
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let format = match ext.as_str() {
        "stl" => MeshFormat::Stl,
        "obj" => MeshFormat::Obj,
        other => {
            cx.err(CheckError::WrongValue {
                at: at.loc(),
                expected: "an .stl or .obj mesh file".into(),
                found: if other.is_empty() {
                    "a file without extension".into()
                } else {
                    format!("a .{other} file")
                },
                hint: Some("export the part as STL (ASCII or binary) or OBJ".into()),
            });
            return None;
        }
    };
    if !provider.exists(&path) {
        cx.err(missing_mesh(at.loc(), path, provider));
        return None;
    }
    let object = match p.get("object") {
        Some(o) if format == MeshFormat::Obj => Some(At::of(p, o).string(cx)?.to_string()),
        Some(o) => {
            At::of(p, o).wrong(
                cx,
                "no `object` for an STL file",
                Some("`object` picks one named object of an OBJ file".into()),
            );
            return None;
        }
        None => None,
    };
    let scale_to_mm = match p.get("units") {
        Some(u) => {
            let a = At::of(p, u);
            let word = a.word(cx, "length unit", &length_unit_names())?;
            length_factor(word)?
        }
        None => 1.0,
    };
    Some(Geometry::Mesh {
        path,
        format,
        object,
        scale_to_mm,
    })
}

/// `any`, a part name, `kind(NAME)` or `tag(NAME)`: one entry of a tool matrix.
fn selector(cx: &mut Cx, at: At<'_>) -> Option<Selector> {
    match &at.value.kind {
        ValueKind::Ident(name) if name == "any" => Some(Selector::Any),
        ValueKind::Ident(_) => at
            .reference(cx, DeclKind::Part)
            .map(|(i, n)| Selector::Part(Ref::new(i, n))),
        ValueKind::Call { .. } => {
            let call = at.call(cx, &[])?;
            let arg = *call.positional(cx, 1, "kind(screw)")?.first()?;
            let word = arg.ident(cx)?.to_string();
            match call.callee {
                "kind" => Some(Selector::Kind(word)),
                "tag" => Some(Selector::Tag(word)),
                other => {
                    cx.err(CheckError::UnknownWord {
                        at: at.loc(),
                        what: "selector",
                        word: other.to_string(),
                        allowed: vec!["kind", "tag"],
                    });
                    None
                }
            }
        }
        _ => {
            at.wrong(
                cx,
                "a part selector",
                Some("write a part name, `kind(screw)`, `tag(glued)` or `any`".into()),
            );
            None
        }
    }
}

fn selectors(cx: &mut Cx, at: At<'_>) -> Option<Vec<Selector>> {
    let elements = at.elements();
    if elements.is_empty() {
        cx.err(CheckError::EmptySelection {
            at: at.loc(),
            key: at.key.to_string(),
        });
        return None;
    }
    elements.into_iter().map(|e| selector(cx, e)).collect()
}

fn tool(cx: &mut Cx, file: FileId, d: &Decl) -> Option<Tool> {
    let p = Props::new(cx, file, d, properties(DeclKind::Tool));
    let motions: Vec<&'static str> = Motion::ALL.iter().map(|m| m.name()).collect();
    let motion = p
        .required(cx, "motion", "pull")
        .and_then(|m| At::of(&p, m).word(cx, "motion", &motions));
    let motion = Motion::ALL.into_iter().find(|m| Some(m.name()) == motion);
    let separates = p
        .required(cx, "separates", "kind(screw)")
        .and_then(|s| selectors(cx, At::of(&p, s)));
    let except = match p.get("except") {
        Some(e) => selectors(cx, At::of(&p, e)),
        None => Some(vec![]),
    };
    let motion = motion?;
    let p_success = match p.get("p_success") {
        Some(v) if motion.is_destructive() => {
            At::of(&p, v).wrong(
                cx,
                "no `p_success` on a destructive tool",
                Some(
                    "destructive actions always succeed (the paper's T_mill = 1); remove it".into(),
                ),
            );
            None
        }
        Some(v) => At::of(&p, v).probability(cx),
        None => Some(1.0),
    };
    let time = tool_time(cx, &p, motion);
    let pull_distance_mm = match (motion, p.get("pull_distance")) {
        (Motion::Pull, Some(v)) => Some(At::of(&p, v).positive(cx, Dimension::Length, false)),
        (Motion::Pull, None) => Some(Some(100.0)),
        (_, Some(v)) => {
            At::of(&p, v).wrong(
                cx,
                "no `pull_distance` on this motion",
                Some("`pull_distance` belongs to `motion: pull`".into()),
            );
            None
        }
        (_, None) => Some(None),
    };
    let depth_mm = match p.get("depth") {
        Some(v) if motion.is_destructive() => At::of(&p, v)
            .positive(cx, Dimension::Length, false)
            .map(Some),
        Some(v) => {
            At::of(&p, v).wrong(
                cx,
                "no `depth` on a non-destructive tool",
                Some("`depth` is the depth of one milling or cutting pass".into()),
            );
            None
        }
        None => Some(None),
    };
    let reach = match p.get("reach") {
        Some(v) if motion.is_destructive() => {
            At::of(&p, v).wrong(
                cx,
                "no `reach` on a destructive tool",
                Some(
                    "a cut goes through the parts touching the one it mills; `reach` belongs to `pull` and `unscrew` tools".into(),
                ),
            );
            None
        }
        Some(v) => envelope(cx, At::of(&p, v)).map(Some),
        None => Some(None),
    };
    Some(Tool {
        name: d.name.name.clone(),
        motion,
        separates: separates?,
        except: except?,
        p_success: p_success?,
        time: time?,
        pull_distance_mm: pull_distance_mm?,
        depth_mm: depth_mm?,
        reach: reach?,
    })
}

/// `reach: cylinder(diameter: D, length: L)` or `box(width: W, depth: D, length: L)`.
fn envelope(cx: &mut Cx, at: At<'_>) -> Option<Envelope> {
    let hint = "write `cylinder(diameter: 8 mm, length: 150 mm)` (a driver's bit and shank) or `box(width: 40 mm, depth: 20 mm, length: 60 mm)` (gripper fingers)";
    // The arguments each envelope takes (and `radius`, to say that a cylinder takes a
    // diameter); an unknown envelope is named before its arguments are looked at.
    let accepts: &[&'static str] = match &at.value.kind {
        ValueKind::Call { callee, .. } if callee.name == "cylinder" => {
            &["diameter", "length", "radius"]
        }
        ValueKind::Call { callee, .. } if callee.name == "box" => &["width", "depth", "length"],
        ValueKind::Call { callee, .. } => {
            cx.err(CheckError::UnknownWord {
                at: at.loc(),
                what: "envelope",
                word: callee.name.clone(),
                allowed: Envelope::SHAPES.to_vec(),
            });
            return None;
        }
        _ => {
            at.wrong(cx, "a tool envelope", Some(hint.into()));
            return None;
        }
    };
    let call = at.call(cx, accepts)?;
    if let Some(r) = call.named.get("radius") {
        cx.err(CheckError::WrongValue {
            at: r.loc(),
            expected: "an argument of `cylinder`: diameter, length".into(),
            found: "`radius`".into(),
            hint: Some(
                "an envelope's cylinder is given by its `diameter` (twice the radius)".into(),
            ),
        });
        return None;
    }
    if let Some(extra) = call.positional.first() {
        cx.err(CheckError::WrongValue {
            at: extra.loc(),
            expected: format!("named arguments of `{}`", call.callee),
            found: "an unnamed argument".into(),
            hint: Some(hint.into()),
        });
        return None;
    }
    let len = |cx: &mut Cx, name: &'static str, example: &str| {
        call.required(cx, name, example)
            .and_then(|a| a.positive(cx, Dimension::Length, false))
    };
    if call.callee == "cylinder" {
        let (d, l) = (len(cx, "diameter", "8 mm"), len(cx, "length", "150 mm"));
        Some(Envelope::Cylinder {
            diameter_mm: d?,
            length_mm: l?,
        })
    } else {
        let (w, d, l) = (
            len(cx, "width", "40 mm"),
            len(cx, "depth", "20 mm"),
            len(cx, "length", "60 mm"),
        );
        Some(Envelope::Box {
            width_mm: w?,
            depth_mm: d?,
            length_mm: l?,
        })
    }
}

fn tool_time(cx: &mut Cx, p: &Props<'_>, motion: Motion) -> Option<ActionTime> {
    let fixed = p.get("time");
    let rate_key = if motion.is_destructive() {
        "feed"
    } else {
        "speed"
    };
    let wrong_key = if motion.is_destructive() {
        "speed"
    } else {
        "feed"
    };
    if let Some(w) = p.get(wrong_key) {
        At::of(p, w).wrong(
            cx,
            &format!("`{rate_key}` for `motion: {}`", motion.name()),
            Some(
                "`speed` times a pull over its distance; `feed` times a destructive toolpath"
                    .into(),
            ),
        );
        return None;
    }
    let rate = p.get(rate_key);
    if motion == Motion::Unscrew && rate.is_some() {
        At::of(p, rate?).wrong(
            cx,
            "a measured `time` for unscrewing",
            Some("unscrewing has no pull speed; give `time: 25 s`".into()),
        );
        return None;
    }
    match (fixed, rate) {
        (Some(t), None) => At::of(p, t)
            .positive(cx, Dimension::Time, true)
            .map(|seconds| ActionTime::Fixed { seconds }),
        (None, Some(r)) => {
            let v = At::of(p, r).positive(cx, Dimension::Speed, false)?;
            Some(if motion.is_destructive() {
                ActionTime::FromToolpath { feed_mm_s: v }
            } else {
                ActionTime::FromSpeed { speed_mm_s: v }
            })
        }
        (Some(t), Some(r)) => {
            cx.err(CheckError::ConflictingProperties {
                at: p.loc(r.key.span),
                other: p.loc(t.key.span),
                key: rate_key.into(),
                other_key: "time".into(),
            });
            None
        }
        (None, None) => {
            let example = match motion {
                Motion::Pull => "12 s` or `speed: 50 mm/s",
                Motion::Unscrew => "25 s",
                Motion::Mill | Motion::Cut => "60 s` or `feed: 4 mm/s",
            };
            p.required(cx, "time", example);
            None
        }
    }
}

fn observer(cx: &mut Cx, file: FileId, d: &Decl) -> Option<Observer> {
    let p = Props::new(cx, file, d, properties(DeclKind::Observer));
    let mode = p.required(cx, "mode", "direct_state").and_then(|m| {
        At::of(&p, m).word(
            cx,
            "observer mode",
            &["action_feedback", "direct_state", "inspection"],
        )
    });
    let kinds: Vec<&'static str> = ConditionKind::ALL.iter().map(|k| k.name()).collect();
    let detects = p
        .required(cx, "detects", "stuck")
        .and_then(|m| At::of(&p, m).word(cx, "condition kind", &kinds));
    let detects = ConditionKind::ALL
        .into_iter()
        .find(|k| Some(k.name()) == detects);
    let parts = match p.get("parts") {
        Some(s) => selectors(cx, At::of(&p, s)),
        None => Some(vec![Selector::Any]),
    };
    let p_tp = rate_pair(cx, &p, "p_tp", "p_fn");
    let p_fp = rate_pair(cx, &p, "p_fp", "p_tn");
    let time_s = observer_time(cx, &p, mode);
    let (mode, detects) = (mode?, detects?);
    if mode == "action_feedback" && detects != ConditionKind::Stuck {
        cx.err(CheckError::ObserverCannotDetect {
            at: p.loc(p.get("detects")?.value.span),
            mode: "action_feedback",
            detects: detects.name(),
        });
        return None;
    }
    Some(Observer {
        name: d.name.name.clone(),
        mode: match mode {
            "action_feedback" => ObserverMode::ActionFeedback,
            "inspection" => ObserverMode::Inspection,
            _ => ObserverMode::DirectState,
        },
        detects,
        parts: parts?,
        p_tp: p_tp?,
        p_fp: p_fp?,
        time_s: time_s?,
    })
}

/// An inspection's `time:` (required, positive); the other modes take none, as their
/// readings come with the start or with an attempt.
fn observer_time(cx: &mut Cx, p: &Props<'_>, mode: Option<&str>) -> Option<Option<f64>> {
    match (mode, p.get("time")) {
        (Some("inspection"), Some(t)) => {
            At::of(p, t).positive(cx, Dimension::Time, false).map(Some)
        }
        (Some("inspection"), None) => {
            p.required(cx, "time", "5 s");
            None
        }
        (Some(_), Some(t)) => {
            At::of(p, t).wrong(
                cx,
                "no `time` here: only `mode: inspection` takes one",
                Some(
                    "an inspection is an action of its own, with a time; the other modes read at the start or with each attempt"
                        .into(),
                ),
            );
            None
        }
        (_, None) => Some(None),
        (None, Some(_)) => Some(None),
    }
}

/// A rate given directly (`key`) or as its complement (`complement`), consistent if both.
/// Without either, the observer is ideal (the paper's assumption).
fn rate_pair(
    cx: &mut Cx,
    p: &Props<'_>,
    key: &'static str,
    complement: &'static str,
) -> Option<f64> {
    let ideal = if key == "p_tp" { 1.0 } else { 0.0 };
    if let Some(c) = p.get(complement) {
        cx.err(CheckError::ComplementRate {
            at: p.loc(c.key.span),
            key: complement,
            instead: key,
        });
    }
    let direct = p.get(key).map(|v| (v, At::of(p, v).probability(cx)));
    let comp = p.get(complement).map(|v| (v, At::of(p, v).probability(cx)));
    match (direct, comp) {
        (None, None) => Some(ideal),
        (Some((_, v)), None) => v,
        (None, Some((_, c))) => c.map(|c| 1.0 - c),
        (Some((dp, v)), Some((cp, c))) => {
            let (v, c) = (v?, c?);
            if (v + c - 1.0).abs() > 1e-9 {
                cx.err(CheckError::InconsistentRates {
                    at: p.loc(cp.value.span),
                    first: p.loc(dp.value.span),
                    message: format!("`{key}` = {v} and `{complement}` = {c} do not add up to 1"),
                });
                return None;
            }
            Some(v)
        }
    }
}

fn system(cx: &mut Cx, file: FileId, d: &Decl) -> Option<System> {
    let p = Props::new(cx, file, d, properties(DeclKind::System));
    let tools = p.required(cx, "tools", "[gripper, screwdriver]").map(|t| {
        let a = At::of(&p, t);
        if a.elements().is_empty() {
            cx.err(CheckError::EmptySelection {
                at: a.loc(),
                key: "tools".into(),
            });
        }
        a.references(cx, DeclKind::Tool)
    });
    let observers = p
        .get("observers")
        .map(|o| At::of(&p, o).references(cx, DeclKind::Observer))
        .unwrap_or_default();
    let time = |cx: &mut Cx, key: &str| match p.get(key) {
        Some(v) => At::of(&p, v).positive(cx, Dimension::Time, true),
        None => Some(0.0),
    };
    let (t_change_s, t_place_s) = (time(cx, "t_change"), time(cx, "t_place"));
    Some(System {
        name: d.name.name.clone(),
        tools: tools?.into_iter().map(|(i, n)| Ref::new(i, n)).collect(),
        observers: observers.into_iter().map(|(i, n)| Ref::new(i, n)).collect(),
        t_change_s: t_change_s?,
        t_place_s: t_place_s?,
    })
}

fn condition(cx: &mut Cx, file: FileId, d: &Decl) -> Option<Condition> {
    let p = Props::new(cx, file, d, properties(DeclKind::Condition));
    let effect = p
        .required(cx, "effect", "stuck(screw1)")
        .and_then(|e| effect(cx, At::of(&p, e)));
    let prior = match p.get("prior") {
        Some(v) => At::of(&p, v).probability(cx),
        None => Some(0.0),
    };
    Some(Condition {
        name: d.name.name.clone(),
        effect: effect?,
        prior: prior?,
    })
}

fn effect(cx: &mut Cx, at: At<'_>) -> Option<Effect> {
    let kinds: Vec<&'static str> = ConditionKind::ALL.iter().map(|k| k.name()).collect();
    let Some(call) = at.call(cx, &["with", "add", "free", "d_theta", "d_phi"]) else {
        at.wrong(cx, "an EOL operator", Some("write e.g. `stuck(screw1)`, `missing(screw2)` or `loosened(lid, with: housing, add: [+z])`".into()));
        return None;
    };
    let Some(kind) = ConditionKind::ALL
        .into_iter()
        .find(|k| k.name() == call.callee)
    else {
        cx.err(CheckError::UnknownWord {
            at: at.loc(),
            what: "EOL operator",
            word: call.callee.to_string(),
            allowed: kinds,
        });
        return None;
    };
    let allowed: &[&str] = match kind {
        ConditionKind::Stuck => &["with"],
        ConditionKind::Missing => &[],
        ConditionKind::Loosened => &["with", "add"],
        ConditionKind::Deformed => &["with", "d_theta", "d_phi"],
        ConditionKind::Damaged => &["with", "free"],
    };
    for (name, arg) in &call.named {
        if !allowed.contains(name) {
            cx.err(CheckError::ConditionOnPair {
                at: arg.loc(),
                message: format!("`{}` takes no `{name}`", kind.name()),
            });
            return None;
        }
    }
    let part_at = *call
        .positional(cx, 1, &format!("{}(screw1)", kind.name()))?
        .first()?;
    let (pi, pn) = part_at.reference(cx, DeclKind::Part)?;
    let part = Ref::new(pi, pn);
    let with = match call.named.get("with") {
        Some(w) => {
            let (wi, wn) = w.reference(cx, DeclKind::Part)?;
            if wi == part.index {
                cx.err(CheckError::ConditionOnPair {
                    at: w.loc(),
                    message: format!("`{}` cannot be relative to itself", part.name),
                });
                return None;
            }
            Some(Ref::new(wi, wn))
        }
        None => None,
    };
    let dirs = |cx: &mut Cx, key: &'static str| -> Option<Vec<[f64; 3]>> {
        let a = call.required(cx, key, "[+z]")?;
        a.elements().into_iter().map(|e| e.direction(cx)).collect()
    };
    Some(match kind {
        ConditionKind::Stuck => Effect::Stuck { part, with },
        ConditionKind::Missing => Effect::Missing { part },
        ConditionKind::Loosened => Effect::Loosened {
            part,
            with,
            add: dirs(cx, "add")?,
        },
        ConditionKind::Damaged => Effect::Damaged {
            part,
            with,
            free: dirs(cx, "free")?,
        },
        ConditionKind::Deformed => {
            let angle = |cx: &mut Cx, key| match call.named.get(key) {
                Some(a) => a.quantity(cx, Dimension::Angle),
                None => Some(0.0),
            };
            let (t, f) = (angle(cx, "d_theta"), angle(cx, "d_phi"));
            Effect::Deformed {
                part,
                with,
                d_theta_deg: t?,
                d_phi_deg: f?,
            }
        }
    })
}

fn scenario(cx: &mut Cx, file: FileId, d: &Decl) -> Option<Scenario> {
    let mut priors: Vec<ScenarioPrior> = vec![];
    let mut seen: BTreeMap<&str, Loc> = BTreeMap::new();
    let mut ok = true;
    for prop in &d.props {
        let key_at = Loc {
            file,
            span: prop.key.span,
        };
        if let Some(first) = seen.insert(&prop.key.name, key_at) {
            cx.err(CheckError::DuplicateProperty {
                at: key_at,
                first,
                key: prop.key.name.clone(),
            });
            ok = false;
            continue;
        }
        let index = cx.lookup(DeclKind::Condition, &prop.key.name, key_at);
        let at = At {
            file,
            key: &prop.key.name,
            value: &prop.value,
        };
        match (index, at.probability(cx)) {
            (Some(i), Some(prior)) => priors.push(ScenarioPrior {
                condition: Ref::new(i, prop.key.name.clone()),
                prior,
            }),
            _ => ok = false,
        }
    }
    ok.then(|| Scenario {
        name: d.name.name.clone(),
        priors,
    })
}

fn product(cx: &mut Cx, file: FileId, d: &Decl) -> Option<Product> {
    let p = Props::new(cx, file, d, properties(DeclKind::Product));
    let modes: Vec<&'static str> = GiveUpMode::ALL.iter().map(|m| m.name()).collect();
    let give_up = match p.get("give_up") {
        Some(g) => At::of(&p, g)
            .word(cx, "give-up mode", &modes)
            .map(|w| GiveUpMode::ALL.into_iter().find(|m| m.name() == w)),
        None => Some(None),
    };
    let title = match p.get("title") {
        Some(t) => Some(At::of(&p, t).string(cx).map(str::to_string)),
        None => Some(None),
    };
    let targets = p.required(cx, "targets", "[rotor]").map(|t| {
        let a = At::of(&p, t);
        if a.elements().is_empty() {
            cx.err(CheckError::EmptySelection {
                at: a.loc(),
                key: "targets".into(),
            });
        }
        a.references(cx, DeclKind::Part)
    });
    let keep = p
        .get("keep")
        .map(|k| At::of(&p, k).references(cx, DeclKind::Part))
        .unwrap_or_default();
    let fixed: Vec<(usize, String, Loc)> = p
        .get("fixed")
        .map(|k| {
            At::of(&p, k)
                .elements()
                .into_iter()
                .filter_map(|e| {
                    e.reference(cx, DeclKind::Part)
                        .map(|(i, n)| (i, n, e.loc()))
                })
                .collect()
        })
        .unwrap_or_default();
    if let Some(targets) = &targets {
        for (i, name, at) in &fixed {
            if targets.iter().any(|(t, _)| t == i) {
                cx.err(CheckError::FixedTarget {
                    at: *at,
                    part: name.clone(),
                });
            }
        }
    }
    let system = match p.get("system") {
        Some(s) => Some(
            At::of(&p, s)
                .reference(cx, DeclKind::System)
                .map(|(i, n)| Ref::new(i, n)),
        ),
        None => Some(None),
    };
    let refs = |v: Vec<(usize, String)>| v.into_iter().map(|(i, n)| Ref::new(i, n)).collect();
    Some(Product {
        name: d.name.name.clone(),
        title: title?,
        targets: refs(targets?),
        keep: refs(keep),
        fixed: fixed.into_iter().map(|(i, n, _)| Ref::new(i, n)).collect(),
        at: p.name_loc(),
        system: system?,
        give_up: give_up?,
    })
}

/// A mesh or assembly that is not there, telling a wrong folder from a wrong file name.
fn missing_mesh(at: Loc, path: std::path::PathBuf, provider: &dyn Provider) -> CheckError {
    let folder_exists = path
        .parent()
        .is_some_and(|p| p.as_os_str().is_empty() || provider.is_folder(p));
    CheckError::MissingMesh {
        at,
        path,
        folder_exists,
    }
}
