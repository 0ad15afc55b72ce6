//! STEP assemblies (AP203/AP214/AP242): the product tree, each instance placed where the
//! assembly says, each part's B-rep tessellated. ruststep reads the records, truck-stepio
//! tessellates the shells; the placement walk is ours: NEXT_ASSEMBLY_USAGE_OCCURRENCE down
//! the tree, each occurrence's ITEM_DEFINED_TRANSFORMATION (through its
//! CONTEXT_DEPENDENT_SHAPE_REPRESENTATION) composed from the root. Repeated products get
//! one part per instance, named `bolt_1`, `bolt_2`, ... in tree order (names that `.dsm`
//! files can refer to).

use crate::mesh::{Mesh, V3};
use dsm_frontend::source::{AssemblyError, AssemblyInstance, AssemblyReader, Provider};
use nalgebra::{Matrix3, Matrix4, Vector3};
use ruststep::ast::{EntityInstance, Name, Parameter, Record};
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::sync::Arc;

/// One placed instance of a STEP product.
#[derive(Clone, Debug)]
pub struct StepPart {
    /// Unique and a `.dsm` identifier: the product name, with `_k` when the product is used
    /// more than once (`bolt_3`).
    pub name: String,
    pub product: String,
    /// The occurrence path from the root (`as1/plate_1`), as the assembly names it.
    pub path: String,
    pub mesh: Mesh,
    /// Axes of the part's cylindrical faces in the assembly frame: exact from the B-rep's
    /// CYLINDRICAL_SURFACEs, else detected on the mesh (round faces written as B-splines).
    pub axes: Vec<V3>,
}

#[derive(Clone, Debug, PartialEq)]
pub enum StepError {
    Syntax(String),
    /// A record refers to something that is not there or not of the expected type.
    Bad {
        id: u64,
        line: usize,
        what: String,
    },
    Tessellation {
        id: u64,
        line: usize,
        message: String,
    },
    NoSolids,
    /// Parentheses nested deeper than [`MAX_NESTING`]: refused before the parser, whose
    /// recursion would otherwise overflow the stack.
    TooDeep {
        line: usize,
    },
}

/// The deepest nesting of parentheses a STEP file may have. Real exchanges nest a few
/// levels (a list of lists of points); the parser recurses once per level.
pub const MAX_NESTING: usize = 64;

/// The deepest product tree a STEP assembly may have (sub-assemblies within
/// sub-assemblies); real products have a handful of levels.
pub const MAX_TREE_DEPTH: usize = 64;

/// The most part instances (shells placed) one assembly may expand to: a sub-assembly used
/// ten times in each of ten levels would otherwise expand to 10^10 of them.
pub const MAX_INSTANCES: usize = 100_000;

impl fmt::Display for StepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StepError::Syntax(e) => write!(f, "not a readable STEP file: {e}"),
            StepError::TooDeep { line } => write!(
                f,
                "line {line}: parentheses nested deeper than {MAX_NESTING} levels; not a STEP exchange this reader takes"
            ),
            StepError::Bad { id, line, what } => write!(f, "entity #{id} (line {line}): {what}"),
            StepError::Tessellation { id, line, message } => write!(
                f,
                "shell #{id} (line {line}) cannot be tessellated: {message}; export it as STL instead"
            ),
            StepError::NoSolids => write!(
                f,
                "no solid (MANIFOLD_SOLID_BREP) found: export the assembly with solids, not surfaces or wireframes"
            ),
        }
    }
}

type Records<'a> = BTreeMap<u64, Vec<&'a Record>>;

struct Reader<'a> {
    records: Records<'a>,
    lines: BTreeMap<u64, usize>,
}

fn refs(p: &Parameter, out: &mut Vec<u64>) {
    match p {
        Parameter::Ref(Name::Entity(id)) => out.push(*id),
        Parameter::List(items) => items.iter().for_each(|x| refs(x, out)),
        Parameter::Typed { parameter, .. } => refs(parameter, out),
        _ => {}
    }
}

fn attrs(r: &Record) -> &[Parameter] {
    match &r.parameter {
        Parameter::List(items) => items,
        _ => &[],
    }
}

fn reals(p: &Parameter) -> Vec<f64> {
    match p {
        Parameter::List(items) => items
            .iter()
            .filter_map(|x| match x {
                Parameter::Real(v) => Some(*v),
                Parameter::Integer(v) => Some(*v as f64),
                _ => None,
            })
            .collect(),
        _ => vec![],
    }
}

impl<'a> Reader<'a> {
    fn line(&self, id: u64) -> usize {
        self.lines.get(&id).copied().unwrap_or(0)
    }

    fn bad(&self, id: u64, what: impl Into<String>) -> StepError {
        StepError::Bad {
            id,
            line: self.line(id),
            what: what.into(),
        }
    }

    /// The record of entity `id` named `name` (also inside a complex entity).
    fn record(&self, id: u64, name: &str) -> Option<&'a Record> {
        self.records
            .get(&id)?
            .iter()
            .copied()
            .find(|r| r.name == name)
    }

    /// The `i`-th attribute of `id`'s `name` record, as an entity reference.
    fn ref_at(&self, id: u64, name: &str, i: usize) -> Result<u64, StepError> {
        let r = self
            .record(id, name)
            .ok_or_else(|| self.bad(id, format!("expected a {name}")))?;
        let mut out = vec![];
        refs(
            attrs(r)
                .get(i)
                .ok_or_else(|| self.bad(id, format!("{name} has no attribute {i}")))?,
            &mut out,
        );
        out.first()
            .copied()
            .ok_or_else(|| self.bad(id, format!("{name} attribute {i} is not a reference")))
    }

    fn all(&self, name: &str) -> Vec<(u64, &'a Record)> {
        self.records
            .iter()
            .flat_map(|(&id, rs)| {
                rs.iter()
                    .copied()
                    .filter(|r| r.name == name)
                    .map(move |r| (id, r))
            })
            .collect()
    }

    fn point(&self, id: u64) -> Result<Vector3<f64>, StepError> {
        let r = self
            .record(id, "CARTESIAN_POINT")
            .or_else(|| self.record(id, "DIRECTION"))
            .ok_or_else(|| self.bad(id, "expected a CARTESIAN_POINT or DIRECTION"))?;
        let v = attrs(r).get(1).map(reals).unwrap_or_default();
        match v.as_slice() {
            [x, y, z] => Ok(Vector3::new(*x, *y, *z)),
            [x, y] => Ok(Vector3::new(*x, *y, 0.0)),
            _ => Err(self.bad(id, "a point or direction needs 2 or 3 coordinates")),
        }
    }

    /// The frame of an AXIS2_PLACEMENT_3D as a 4x4 transform (local -> parent).
    fn frame(&self, id: u64) -> Result<Matrix4<f64>, StepError> {
        let r = self
            .record(id, "AXIS2_PLACEMENT_3D")
            .ok_or_else(|| self.bad(id, "expected an AXIS2_PLACEMENT_3D"))?;
        let a = attrs(r);
        let get = |i: usize| -> Option<u64> {
            let mut out = vec![];
            refs(a.get(i)?, &mut out);
            out.first().copied()
        };
        let origin = self.point(get(1).ok_or_else(|| self.bad(id, "no location"))?)?;
        let z = get(2)
            .map(|d| self.point(d))
            .transpose()?
            .unwrap_or(Vector3::z())
            .normalize();
        let x0 = get(3)
            .map(|d| self.point(d))
            .transpose()?
            .unwrap_or(if z.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            });
        let x = (x0 - z * x0.dot(&z)).normalize();
        let y = z.cross(&x);
        let rot = Matrix3::from_columns(&[x, y, z]);
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&rot);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&origin);
        Ok(m)
    }

    /// PRODUCT_DEFINITION -> its PRODUCT entity.
    fn product(&self, pd: u64) -> Result<u64, StepError> {
        let pdf = self.ref_at(pd, "PRODUCT_DEFINITION", 2)?;
        self.ref_at(pdf, "PRODUCT_DEFINITION_FORMATION", 2)
            .or_else(|_| self.ref_at(pdf, "PRODUCT_DEFINITION_FORMATION_WITH_SPECIFIED_SOURCE", 2))
    }

    /// PRODUCT_DEFINITION -> the product's name.
    fn product_name(&self, pd: u64) -> Result<String, StepError> {
        let product = self.product(pd)?;
        let r = self
            .record(product, "PRODUCT")
            .ok_or_else(|| self.bad(product, "expected a PRODUCT"))?;
        let text = |i: usize| match attrs(r).get(i) {
            Some(Parameter::String(s)) if !s.is_empty() => Some(s.clone()),
            _ => None,
        };
        Ok(text(1)
            .or_else(|| text(0))
            .unwrap_or_else(|| format!("product{product}")))
    }

    /// The shape representation of a product definition.
    fn shape_of(&self, pd: u64) -> Option<u64> {
        self.all("SHAPE_DEFINITION_REPRESENTATION")
            .into_iter()
            .find_map(|(id, _)| {
                let pds = self.ref_at(id, "SHAPE_DEFINITION_REPRESENTATION", 0).ok()?;
                (self.ref_at(pds, "PRODUCT_DEFINITION_SHAPE", 2).ok()? == pd)
                    .then(|| self.ref_at(id, "SHAPE_DEFINITION_REPRESENTATION", 1).ok())?
            })
    }

    /// The closed shells of the solids in a representation or those related to it.
    fn shells(&self, rep: u64) -> Result<Vec<u64>, StepError> {
        let mut reps = vec![rep];
        for (id, r) in self.all("SHAPE_REPRESENTATION_RELATIONSHIP") {
            if self.records[&id].len() > 1 {
                continue; // complex: an assembly placement, not a shape link
            }
            let mut ends = vec![];
            attrs(r).iter().skip(2).for_each(|p| refs(p, &mut ends));
            if ends.contains(&rep) {
                reps.extend(ends.into_iter().filter(|&e| e != rep));
            }
        }
        let mut out = vec![];
        for rep in reps {
            let Some(r) = self.records.get(&rep).and_then(|rs| rs.first()) else {
                continue;
            };
            let mut items = vec![];
            if let Some(p) = attrs(r).get(1) {
                refs(p, &mut items);
            }
            for item in items {
                if self.record(item, "MAPPED_ITEM").is_some() {
                    return Err(self.bad(
                        item,
                        "parts placed by MAPPED_ITEM are not supported; export the assembly with NEXT_ASSEMBLY_USAGE_OCCURRENCE placements (AP214 style)",
                    ));
                }
                if let Ok(shell) = self.ref_at(item, "MANIFOLD_SOLID_BREP", 1) {
                    out.push(shell);
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        Ok(out)
    }

    /// Exact axes of the cylindrical faces of a shell (local frame).
    fn cylinder_axes(&self, shell: u64) -> Vec<Vector3<f64>> {
        let mut faces = vec![];
        if let Some(r) = self.record(shell, "CLOSED_SHELL") {
            if let Some(p) = attrs(r).get(1) {
                refs(p, &mut faces);
            }
        }
        let mut out: Vec<Vector3<f64>> = vec![];
        for face in faces {
            let Ok(surface) = self.ref_at(face, "ADVANCED_FACE", 2) else {
                continue;
            };
            let Ok(position) = self.ref_at(surface, "CYLINDRICAL_SURFACE", 1) else {
                continue;
            };
            if let Ok(f) = self.frame(position) {
                let axis = Vector3::new(f[(0, 2)], f[(1, 2)], f[(2, 2)]);
                if !out.iter().any(|a| a.dot(&axis).abs() > 1.0 - 1e-9) {
                    out.push(axis);
                }
            }
        }
        out
    }

    /// The placement of an occurrence in its parent (child frame -> parent frame).
    fn placement(&self, nauo: u64) -> Result<Matrix4<f64>, StepError> {
        for (id, _) in self.all("CONTEXT_DEPENDENT_SHAPE_REPRESENTATION") {
            let pds = self.ref_at(id, "CONTEXT_DEPENDENT_SHAPE_REPRESENTATION", 1)?;
            if self.ref_at(pds, "PRODUCT_DEFINITION_SHAPE", 2)? != nauo {
                continue;
            }
            let rr = self.ref_at(id, "CONTEXT_DEPENDENT_SHAPE_REPRESENTATION", 0)?;
            let idt = self.ref_at(rr, "REPRESENTATION_RELATIONSHIP_WITH_TRANSFORMATION", 0)?;
            let Some(_) = self.record(idt, "ITEM_DEFINED_TRANSFORMATION") else {
                return Err(self.bad(
                    idt,
                    "only ITEM_DEFINED_TRANSFORMATION placements are supported (not CARTESIAN_TRANSFORMATION_OPERATOR)",
                ));
            };
            let item1 = self.ref_at(idt, "ITEM_DEFINED_TRANSFORMATION", 2)?;
            let item2 = self.ref_at(idt, "ITEM_DEFINED_TRANSFORMATION", 3)?;
            let from = self.frame(item1)?;
            let to = self.frame(item2)?;
            let inv = from
                .try_inverse()
                .ok_or_else(|| self.bad(item1, "a degenerate placement"))?;
            return Ok(to * inv);
        }
        Err(self.bad(
            nauo,
            "an occurrence without a placement (CONTEXT_DEPENDENT_SHAPE_REPRESENTATION)",
        ))
    }
}

fn line_numbers(text: &str) -> BTreeMap<u64, usize> {
    let mut out = BTreeMap::new();
    for (n, line) in text.lines().enumerate() {
        let t = line.trim_start();
        if let Some(rest) = t.strip_prefix('#') {
            let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
            if let Ok(id) = digits.parse::<u64>() {
                if rest[digits.len()..].trim_start().starts_with('=') {
                    out.entry(id).or_insert(n + 1);
                }
            }
        }
    }
    out
}

/// Tessellates one shell (local frame) at the chord tolerance.
fn tessellate(
    table: &truck_stepio::r#in::Table,
    shell: u64,
    chord_mm: f64,
    line: usize,
) -> Result<Mesh, StepError> {
    use truck_meshalgo::prelude::*;
    let err = |message: String| StepError::Tessellation {
        id: shell,
        line,
        message,
    };
    let holder = table
        .shell
        .get(&shell)
        .ok_or_else(|| err("not a shell truck-stepio reads".into()))?;
    let compressed = table
        .to_compressed_shell(holder)
        .map_err(|e| err(format!("{e:?}")))?;
    let poly = compressed.robust_triangulation(chord_mm).to_polygon();
    let (vertices, triangles) =
        if poly.faces().quad_faces().is_empty() && poly.faces().other_faces().is_empty() {
            welded_triangles(&poly, chord_mm * 1e-3)
        } else {
            truck_welded(poly, chord_mm * 1e-3)
        };
    if triangles.is_empty() {
        return Err(err("no triangles".into()));
    }
    Ok(Mesh {
        vertices,
        triangles,
    })
}

/// The tessellation's triangles with their positions welded (`weld`, truck's merge in
/// linear time), triangles that collapse dropped and positions numbered by first use: what
/// truck's `put_together_same_attrs`, `remove_degenerate_faces` and `remove_unused_attrs`
/// give on a mesh of triangles.
fn welded_triangles(
    poly: &truck_meshalgo::prelude::PolygonMesh,
    tol: f64,
) -> (Vec<V3>, Vec<[u32; 3]>) {
    let positions: Vec<[f64; 3]> = poly.positions().iter().map(|p| [p.x, p.y, p.z]).collect();
    let map = crate::weld::representatives(&positions, tol);
    let mut number = vec![u32::MAX; positions.len()];
    let mut vertices = vec![];
    let mut triangles = vec![];
    for tri in poly.faces().tri_faces() {
        let [a, b, c] = tri.map(|v| map[v.pos]);
        if a == b || b == c || c == a {
            continue;
        }
        triangles.push([a, b, c].map(|i| {
            if number[i] == u32::MAX {
                number[i] = vertices.len() as u32;
                let p = positions[i];
                vertices.push(V3::new(p[0], p[1], p[2]));
            }
            number[i]
        }));
    }
    (vertices, triangles)
}

/// truck's own weld, for tessellations with faces other than triangles (its triangulation
/// writes none today) and as the oracle of `welded_triangles` in tests.
fn truck_welded(poly: truck_meshalgo::prelude::PolygonMesh, tol: f64) -> (Vec<V3>, Vec<[u32; 3]>) {
    use truck_meshalgo::prelude::*;
    // Only positions are kept: the faces are rebuilt without their normals and texture
    // coordinates before welding (identical normals, a plane's, fall in one cell of truck's
    // weld grid and are compared pairwise).
    let faces: Faces = poly
        .face_iter()
        .map(|face| {
            face.iter()
                .map(|v| StandardVertex {
                    pos: v.pos,
                    uv: None,
                    nor: None,
                })
                .collect::<Vec<_>>()
        })
        .collect();
    let mut poly = PolygonMesh::new(
        StandardAttributes {
            positions: poly.positions().clone(),
            ..Default::default()
        },
        faces,
    );
    poly.put_together_same_attrs(tol)
        .remove_degenerate_faces()
        .remove_unused_attrs();
    let vertices: Vec<V3> = poly
        .positions()
        .iter()
        .map(|p| V3::new(p.x, p.y, p.z))
        .collect();
    let mut triangles = vec![];
    for face in poly.face_iter() {
        let idx: Vec<u32> = face.iter().map(|v| v.pos as u32).collect();
        for k in 1..idx.len().saturating_sub(1) {
            triangles.push([idx[0], idx[k], idx[k + 1]]);
        }
    }
    (vertices, triangles)
}

fn transformed(mesh: &Mesh, m: &Matrix4<f64>) -> Mesh {
    Mesh {
        vertices: mesh
            .vertices
            .iter()
            .map(|v| {
                let p = m * nalgebra::Vector4::new(v.x, v.y, v.z, 1.0);
                V3::new(p.x, p.y, p.z)
            })
            .collect(),
        triangles: mesh.triangles.clone(),
    }
}

/// (product name, occurrence path, shell, placement, product definition).
type Instance = (String, String, u64, Matrix4<f64>, u64);

/// The instances of the tree, depth first from the roots: (product, path, shell, placement).
/// The records of a data section by entity id (a complex entity has several).
fn reader<'a>(data: &'a ruststep::ast::DataSection, text: &str) -> Reader<'a> {
    let mut records: Records = BTreeMap::new();
    for e in &data.entities {
        match e {
            EntityInstance::Simple { id, record } => records.entry(*id).or_default().push(record),
            EntityInstance::Complex { id, subsuper } => {
                records.entry(*id).or_default().extend(subsuper.0.iter())
            }
        }
    }
    Reader {
        records,
        lines: line_numbers(text),
    }
}

fn walk(r: &Reader<'_>) -> Result<Vec<Instance>, StepError> {
    // The tree: parent product definition -> (occurrence, child), by occurrence id.
    let mut children: BTreeMap<u64, Vec<(u64, u64, String)>> = BTreeMap::new();
    let mut is_child = std::collections::BTreeSet::new();
    for (id, rec) in r.all("NEXT_ASSEMBLY_USAGE_OCCURRENCE") {
        let parent = r.ref_at(id, "NEXT_ASSEMBLY_USAGE_OCCURRENCE", 3)?;
        let child = r.ref_at(id, "NEXT_ASSEMBLY_USAGE_OCCURRENCE", 4)?;
        let name = match attrs(rec).get(1) {
            Some(Parameter::String(s)) if !s.is_empty() => s.clone(),
            _ => format!("occurrence{id}"),
        };
        children.entry(parent).or_default().push((id, child, name));
        is_child.insert(child);
    }
    let roots: Vec<u64> = r
        .all("PRODUCT_DEFINITION")
        .into_iter()
        .map(|(id, _)| id)
        .filter(|id| !is_child.contains(id))
        .collect();
    let mut instances = vec![];
    // Each entry carries the product definitions above it: a file whose tree leads back to
    // an ancestor (an assembly that contains itself) would otherwise be walked for ever.
    let mut stack: Vec<(u64, Matrix4<f64>, String, Vec<u64>)> = roots
        .iter()
        .rev()
        .map(|&pd| Ok((pd, Matrix4::identity(), r.product_name(pd)?, vec![])))
        .collect::<Result<_, StepError>>()?;
    while let Some((pd, m, path, above)) = stack.pop() {
        if let Some(shape) = r.shape_of(pd) {
            for shell in r.shells(shape)? {
                instances.push((r.product_name(pd)?, path.clone(), shell, m, pd));
            }
        }
        if let Some(kids) = children.get(&pd) {
            let mut above = above;
            above.push(pd);
            for (nauo, child, name) in kids.iter().rev() {
                let bad = |what: String| StepError::Bad {
                    id: *nauo,
                    line: r.line(*nauo),
                    what,
                };
                if above.contains(child) {
                    return Err(bad(format!(
                        "the occurrence places #{child} inside itself (the product tree has a cycle)"
                    )));
                }
                if above.len() >= MAX_TREE_DEPTH {
                    return Err(bad(format!(
                        "the product tree is deeper than {MAX_TREE_DEPTH} levels"
                    )));
                }
                // Shared sub-assemblies multiply: count what the walk would make before
                // making it.
                if instances.len() + stack.len() >= MAX_INSTANCES {
                    return Err(bad(format!(
                        "the assembly places more than {MAX_INSTANCES} instances"
                    )));
                }
                let t = m * r.placement(*nauo)?;
                stack.push((*child, t, format!("{path}/{name}"), above.clone()));
            }
        }
    }
    if instances.is_empty() {
        return Err(StepError::NoSolids);
    }
    Ok(instances)
}

/// A product name as a `.dsm` identifier: `l-bracket` -> `l_bracket`.
fn identifier(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if !s.starts_with(|c: char| c.is_ascii_alphabetic() || c == '_') {
        s.insert(0, '_');
    }
    s
}

/// Unique part names: the product's, with `_k` for every instance of a repeated product.
fn names(instances: &[Instance]) -> Vec<String> {
    let mut count: BTreeMap<String, usize> = BTreeMap::new();
    for (product, ..) in instances {
        *count.entry(identifier(product)).or_default() += 1;
    }
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    instances
        .iter()
        .map(|(product, ..)| {
            let base = identifier(product);
            let k = seen.entry(base.clone()).or_default();
            *k += 1;
            if count[&base] > 1 {
                format!("{base}_{k}")
            } else {
                base
            }
        })
        .collect()
}

/// Refuses parentheses nested deeper than [`MAX_NESTING`] (outside strings and comments),
/// naming the line where the limit is passed.
fn check_nesting(text: &str) -> Result<(), StepError> {
    let (mut depth, mut line) = (0usize, 1usize);
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '\n' => line += 1,
            // A string: '' is a quote inside it.
            '\'' => {
                while let Some(c) = chars.next() {
                    match c {
                        '\n' => line += 1,
                        '\'' if chars.peek() == Some(&'\'') => {
                            chars.next();
                        }
                        '\'' => break,
                        _ => {}
                    }
                }
            }
            '/' if chars.peek() == Some(&'*') => {
                chars.next();
                let mut star = false;
                for c in chars.by_ref() {
                    if c == '\n' {
                        line += 1;
                    }
                    if star && c == '/' {
                        break;
                    }
                    star = c == '*';
                }
            }
            '(' => {
                depth += 1;
                if depth > MAX_NESTING {
                    return Err(StepError::TooDeep { line });
                }
            }
            ')' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    Ok(())
}

fn parse(text: &str) -> Result<ruststep::ast::Exchange, StepError> {
    check_nesting(text)?;
    ruststep::parser::parse(text).map_err(|e| {
        let s = e.to_string();
        StepError::Syntax(s.lines().next().unwrap_or("").chars().take(200).collect())
    })
}

/// The part names a STEP assembly provides, without tessellating it.
pub fn part_names(text: &str) -> Result<Vec<String>, StepError> {
    let exchange = parse(text)?;
    let data = exchange.data.first().ok_or(StepError::NoSolids)?;
    Ok(names(&walk(&reader(data, text))?))
}

/// The instances a STEP assembly provides with their occurrence paths and the line of
/// their PRODUCT entity, without tessellating it (what an editor shows of a part).
pub fn part_instances(text: &str) -> Result<Vec<AssemblyInstance>, StepError> {
    let exchange = parse(text)?;
    let data = exchange.data.first().ok_or(StepError::NoSolids)?;
    let r = reader(data, text);
    let instances = walk(&r)?;
    let names = names(&instances);
    Ok(instances
        .into_iter()
        .zip(names)
        .map(|((_, tree, _, _, pd), name)| AssemblyInstance {
            name,
            tree,
            line: r.product(pd).map_or(0, |p| r.line(p)),
        })
        .collect())
}

/// A shell tessellated in its own frame, with the axes of its cylindrical faces (exact from
/// the B-rep, else detected on the mesh), in that frame.
type Shell = (Mesh, Vec<Vector3<f64>>);

/// Every solid instance of a STEP assembly, placed, in product-tree order.
pub fn read(text: &str, chord_mm: f64) -> Result<Vec<StepPart>, StepError> {
    let exchange = parse(text)?;
    let data = exchange.data.first().ok_or(StepError::NoSolids)?;
    let r = reader(data, text);
    let instances = walk(&r)?;
    let names = names(&instances);
    let table = truck_stepio::r#in::Table::from_data_section(data);
    // Each distinct shell is tessellated once, the shells in parallel (tessellation is most
    // of a cold read); the order of `shells` and of the collect keeps results, and the first
    // error, independent of the thread count.
    let shells: Vec<u64> = instances
        .iter()
        .map(|i| i.2)
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let tessellated: Vec<Result<Shell, StepError>> = {
        use rayon::prelude::*;
        shells
            .par_iter()
            .map(|&shell| {
                let mesh = tessellate(&table, shell, chord_mm, r.line(shell))?;
                // Exact axes where the B-rep has cylinders; exporters that write round
                // faces as B-spline surfaces leave only the mesh to detect them on (once
                // per shell, in its own frame).
                let mut axes = r.cylinder_axes(shell);
                if axes.is_empty() {
                    axes = crate::features::cylinder_axes(&mesh);
                }
                Ok((mesh, axes))
            })
            .collect()
    };
    let tessellated: Vec<Shell> = tessellated.into_iter().collect::<Result<_, _>>()?;
    let meshes: BTreeMap<u64, Shell> = shells.into_iter().zip(tessellated).collect();
    // Each instance placed (its mesh moved, its shell's axes turned), in parallel, in tree
    // order.
    use rayon::prelude::*;
    let placed = instances
        .into_par_iter()
        .zip(names)
        .map(|((product, path, shell, m, _), name)| {
            let (mesh, axes) = &meshes[&shell];
            let rot = m.fixed_view::<3, 3>(0, 0).into_owned();
            let mesh = transformed(mesh, &m);
            let axes = axes.iter().map(|a| (rot * a).normalize()).collect();
            StepPart {
                name,
                product,
                path,
                mesh,
                axes,
            }
        })
        .collect();
    Ok(placed)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A shell of one cylindrical face whose axis is tilted: the exact axis is read from the
    /// B-rep, in the placement's frame.
    #[test]
    fn cylinder_axes_come_exactly_from_the_brep() {
        let text = "ISO-10303-21;\nHEADER;\nFILE_DESCRIPTION((''),'2;1');\n\
FILE_NAME('','',(''),(''),'','','');\nFILE_SCHEMA(('AUTOMOTIVE_DESIGN'));\nENDSEC;\nDATA;\n\
#1 = CLOSED_SHELL('',(#2,#7));\n\
#2 = ADVANCED_FACE('',(#9),#3,.T.);\n\
#3 = CYLINDRICAL_SURFACE('',#4,2.5);\n\
#4 = AXIS2_PLACEMENT_3D('',#5,#6,$);\n\
#5 = CARTESIAN_POINT('',(1.,2.,3.));\n\
#6 = DIRECTION('',(0.,0.6,0.8));\n\
#7 = ADVANCED_FACE('',(#9),#8,.T.);\n\
#8 = PLANE('',#4);\n\
ENDSEC;\nEND-ISO-10303-21;\n";
        let exchange = parse(text).expect("parses");
        let r = reader(&exchange.data[0], text);
        let axes = r.cylinder_axes(1);
        assert_eq!(axes.len(), 1, "one cylinder, the plane adds nothing");
        assert!(
            (axes[0] - Vector3::new(0.0, 0.6, 0.8)).norm() < 1e-12,
            "{axes:?}"
        );
        assert_eq!(r.line(4), 11, "#4 is on line 11");
    }

    #[test]
    fn nesting_past_the_limit_is_refused_with_its_line_before_the_parser() {
        let deep = format!(
            "ISO-10303-21;\nHEADER;\nENDSEC;\nDATA;\n#1=X({}{});\nENDSEC;\nEND-ISO-10303-21;\n",
            "(".repeat(100_000),
            ")".repeat(100_000)
        );
        assert_eq!(part_names(&deep), Err(StepError::TooDeep { line: 5 }));
        // Parentheses in strings and comments do not count.
        let quoted = format!(
            "ISO-10303-21;\nHEADER;\nENDSEC;\nDATA;\n/* {} */\n#1=PRODUCT('{}','it''s','',());\nENDSEC;\nEND-ISO-10303-21;\n",
            "(".repeat(200),
            "(".repeat(200)
        );
        assert!(!matches!(
            part_names(&quoted),
            Err(StepError::TooDeep { .. })
        ));
    }

    #[test]
    fn product_names_become_identifiers() {
        assert_eq!(identifier("l-bracket"), "l_bracket");
        assert_eq!(identifier("3 way valve"), "_3_way_valve");
        let inst = |p: &str| {
            (
                p.to_string(),
                String::new(),
                0u64,
                Matrix4::identity(),
                0u64,
            )
        };
        let n = names(&[inst("bolt"), inst("plate"), inst("bolt")]);
        assert_eq!(n, ["bolt_1", "plate", "bolt_2"]);
    }

    /// The linear-time weld gives truck's merge, vertex for vertex and triangle for
    /// triangle, on every shell of the STEP fixtures at the chords specs use.
    #[test]
    fn our_weld_is_truck_s_on_the_fixtures() {
        use truck_meshalgo::prelude::*;
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/step");
        for (file, chords) in [
            ("lidbox.step", &[0.025, 0.075][..]),
            ("as1/as1-oc-214.stp", &[0.025][..]),
        ] {
            let text = std::fs::read_to_string(root.join(file)).expect("fixture");
            let exchange = parse(&text).expect("parses");
            let data = &exchange.data[0];
            let r = reader(data, &text);
            let table = truck_stepio::r#in::Table::from_data_section(data);
            let shells: std::collections::BTreeSet<u64> =
                walk(&r).expect("walks").iter().map(|i| i.2).collect();
            for &chord in chords {
                for &shell in &shells {
                    let compressed = table
                        .to_compressed_shell(&table.shell[&shell])
                        .expect("shell");
                    let poly = compressed.robust_triangulation(chord).to_polygon();
                    assert!(poly.faces().quad_faces().is_empty());
                    let (ours, ours_t) = welded_triangles(&poly, chord * 1e-3);
                    let (theirs, theirs_t) = truck_welded(poly, chord * 1e-3);
                    let at = format!("{file} #{shell} at {chord} mm");
                    assert_eq!(ours_t, theirs_t, "{at}");
                    assert_eq!(ours.len(), theirs.len(), "{at}");
                    // Where a group's points differ in their last bits, the two may choose
                    // different ones: positions agree to far below the weld's tolerance.
                    let apart = ours
                        .iter()
                        .zip(&theirs)
                        .map(|(a, b)| (a - b).abs().max())
                        .fold(0.0, f64::max);
                    assert!(apart < 1e-12, "{at}: {apart} mm apart");
                }
            }
        }
    }
}

impl std::error::Error for StepError {}

/// The geometry stage's answer to the front end's one question about STEP files - which
/// instances they hold, where in the product tree and on which line - parsed once per
/// version of the file through the provider's cache.
pub struct StepReader;

impl AssemblyReader for StepReader {
    /// The names of [`AssemblyReader::instances`]: one parse per version of the file
    /// serves the checker's names and the editor's tree.
    fn instance_names(
        &self,
        provider: &dyn Provider,
        path: &Path,
    ) -> Result<Arc<[String]>, AssemblyError> {
        let tree = self.instances(provider, path)?;
        Ok(tree.iter().map(|i| i.name.clone()).collect())
    }

    fn instances(
        &self,
        provider: &dyn Provider,
        path: &Path,
    ) -> Result<Arc<[AssemblyInstance]>, AssemblyError> {
        type Tree = Result<Arc<[AssemblyInstance]>, AssemblyError>;
        let derived = provider
            .derived(path, "step-instance-tree", &|bytes| {
                let tree: Tree = std::str::from_utf8(bytes)
                    .map_err(|_| StepError::Syntax("not UTF-8 text".into()))
                    .and_then(part_instances)
                    .map(Arc::from)
                    .map_err(|e| AssemblyError::Invalid(Arc::new(e)));
                Arc::new(tree)
            })
            .map_err(|e| AssemblyError::Unreadable(Arc::new(e)))?;
        match derived.downcast_ref::<Tree>() {
            Some(tree) => tree.clone(),
            None => Err(AssemblyError::Unsupported),
        }
    }
}

/// Why a STEP assembly's solids are not available.
#[derive(Clone, Debug, thiserror::Error)]
pub enum StepLoadError {
    #[error("{0}")]
    Unreadable(Arc<std::io::Error>),
    #[error("{0}")]
    Step(#[from] StepError),
}

/// The chord tolerance STEP parts are tessellated at under the default contact tolerance
/// (0.1 mm), and the finest [`chord_mm`] gives: chord errors stay well inside the contact
/// tolerance, so they do not look like interference.
pub const STEP_CHORD_MM: f64 = 0.025;

/// The chord tolerance (mm) for a contact tolerance: a quarter of it, never finer than
/// [`STEP_CHORD_MM`]. Tying the two keeps psi honest (chord errors are erased by the
/// erosion) while a coarse tolerance does not pay for a fine tessellation: AS1 at 0.3 mm
/// holds a third of the triangles it would at 0.025 mm. The floor keeps a zero tolerance
/// from asking for an unbounded tessellation.
pub fn chord_mm(tolerance_mm: f64) -> f64 {
    (tolerance_mm / 4.0).max(STEP_CHORD_MM)
}

/// Every solid instance of the STEP file at `path` tessellated at `chord_mm`, computed at
/// most once per version of the file and chord where the provider caches (the language
/// server and repeated compiles share it).
pub fn read_cached(
    provider: &dyn Provider,
    path: &Path,
    chord_mm: f64,
) -> Result<Arc<Vec<StepPart>>, StepLoadError> {
    type Parts = Result<Arc<Vec<StepPart>>, StepLoadError>;
    let derived = provider
        .derived(path, &format!("step-solids@{chord_mm}"), &|bytes| {
            let parts: Parts = std::str::from_utf8(bytes)
                .map_err(|_| StepError::Syntax("not UTF-8 text".into()))
                .and_then(|text| read(text, chord_mm))
                .map(Arc::new)
                .map_err(StepLoadError::from);
            Arc::new(parts)
        })
        .map_err(|e| StepLoadError::Unreadable(Arc::new(e)))?;
    match derived.downcast_ref::<Parts>() {
        Some(parts) => parts.clone(),
        None => Err(StepLoadError::Step(StepError::NoSolids)),
    }
}
