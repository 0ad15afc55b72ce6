//! What an editor asks of a spec, independent of the editor protocol: diagnostics, the
//! declarations (outline), the name under the cursor, its definition and references across
//! imports, hover text and completions. Positions are byte offsets; `dsmc lsp` converts.

use crate::diagnostic::Diagnostic;
use crate::error::CheckError;
use crate::load::{self, Loaded};
use crate::model::Model;
use crate::source::{AssemblyInstance, FileId, Provider, SourceDb};
use dsm_grammar::Span;
use dsm_grammar::ast::{DeclKind, Item, Value, ValueKind};
use std::path::{Path, PathBuf};

/// One check of a root file and its imports, kept for the editor's questions.
pub struct Analysis {
    pub db: SourceDb,
    pub files: Vec<Loaded>,
    pub model: Option<Model>,
    pub errors: Vec<CheckError>,
    /// The instances of the STEP files that `assembly` items name, with the file (for
    /// completion and hover while the spec does not resolve, and go-to-definition).
    pub assembly_parts: Vec<(AssemblyInstance, PathBuf)>,
}

/// A declaration: its kind, name and where it is.
#[derive(Clone, Debug, PartialEq)]
pub struct Symbol {
    pub kind: DeclKind,
    pub name: String,
    pub file: FileId,
    pub name_span: Span,
    pub span: Span,
}

/// Where a part a STEP assembly provides comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum InstanceDefinition {
    /// The STEP file, at the 1-based line of the instance's PRODUCT entity.
    Step { path: PathBuf, line: usize },
    /// The string of the `assembly` item naming the STEP file.
    Assembly { file: FileId, span: Span },
}

/// A name used somewhere (a declaration's own name included), with the kind of
/// declaration it names: each kind has its own namespace (a part and a system may both be
/// called `B`).
#[derive(Clone, Debug, PartialEq)]
pub struct Occurrence {
    pub kind: DeclKind,
    pub name: String,
    pub file: FileId,
    pub span: Span,
    pub is_declaration: bool,
}

impl Analysis {
    /// Loads, parses, resolves and checks `root` through `provider` (an editor's open
    /// buffers over the disk).
    pub fn new(root: &Path, provider: &dyn Provider) -> Analysis {
        let mut db = SourceDb::default();
        let mut errors = Vec::new();
        let files = load::load(root, provider, &mut db, &mut errors);
        let mut model = None;
        if errors.is_empty() {
            let (m, e) = crate::resolve::resolve(&files, &db, provider);
            model = m;
            errors = e;
        }
        let assembly_parts = assembly_parts(&files, &db, provider);
        Analysis {
            db,
            files,
            model,
            errors,
            assembly_parts,
        }
    }

    pub fn diagnostics(&self) -> Vec<Diagnostic> {
        self.errors.iter().map(CheckError::diagnostic).collect()
    }

    pub fn file(&self, path: &Path) -> Option<FileId> {
        self.db.find(path)
    }

    /// Every declaration of every loaded file, in file order.
    pub fn symbols(&self) -> Vec<Symbol> {
        let mut out = vec![];
        for l in &self.files {
            for item in &l.ast.items {
                if let Item::Decl(d) = item {
                    out.push(Symbol {
                        kind: d.kind,
                        name: d.name.name.clone(),
                        file: l.file,
                        name_span: d.name.span,
                        span: d.span,
                    });
                }
            }
        }
        out
    }

    /// Every name in every loaded file: declarations, the identifiers of values in the
    /// places that name a declaration (`targets: [rotor]`, `effect: stuck(screw1)`,
    /// `tools: [gripper]`; not `kind: screw` nor `separates: [kind(screw)]`, which are
    /// words) and a scenario's keys (conditions), when they name a declaration or a part a
    /// STEP assembly provides.
    pub fn occurrences(&self) -> Vec<Occurrence> {
        let declared: std::collections::BTreeSet<(DeclKind, String)> = self
            .symbols()
            .into_iter()
            .map(|s| (s.kind, s.name))
            .chain(
                self.assembly_parts
                    .iter()
                    .map(|(i, _)| (DeclKind::Part, i.name.clone())),
            )
            .collect();
        let mut out = vec![];
        for l in &self.files {
            for item in &l.ast.items {
                let Item::Decl(d) = item else { continue };
                let mut push = |kind: DeclKind, name: &str, span: Span, is_declaration: bool| {
                    if declared.contains(&(kind, name.to_string())) {
                        out.push(Occurrence {
                            kind,
                            name: name.to_string(),
                            file: l.file,
                            span,
                            is_declaration,
                        });
                    }
                };
                push(d.kind, &d.name.name, d.name.span, true);
                for p in &d.props {
                    if d.kind == DeclKind::Scenario {
                        push(DeclKind::Condition, &p.key.name, p.key.span, false);
                    }
                    references_in(d.kind, &p.key.name, &p.value, &mut |kind, name, span| {
                        push(kind, name, span, false)
                    });
                }
            }
        }
        out
    }

    /// Every occurrence of the declaration of `kind` called `name`.
    pub fn occurrences_of(&self, kind: DeclKind, name: &str) -> Vec<Occurrence> {
        self.occurrences()
            .into_iter()
            .filter(|o| o.kind == kind && o.name == name)
            .collect()
    }

    /// The name at a byte offset of a file.
    pub fn at(&self, file: FileId, offset: u32) -> Option<Occurrence> {
        self.occurrences()
            .into_iter()
            .find(|o| o.file == file && o.span.start <= offset && offset <= o.span.end)
    }

    pub fn definition(&self, file: FileId, offset: u32) -> Option<Symbol> {
        let o = self.at(file, offset)?;
        self.symbols()
            .into_iter()
            .find(|s| s.kind == o.kind && s.name == o.name)
    }

    pub fn references(
        &self,
        file: FileId,
        offset: u32,
        include_declaration: bool,
    ) -> Vec<Occurrence> {
        let Some(o) = self.at(file, offset) else {
            return vec![];
        };
        self.occurrences_of(o.kind, &o.name)
            .into_iter()
            .filter(|x| include_declaration || !x.is_declaration)
            .collect()
    }

    /// Markdown for the name at an offset: its declaration, and what the resolved model
    /// knows (a part's kind, value and the tools that separate it; a tool's motion).
    /// On a property key, its meaning and units; on an `import` or `assembly` string, the
    /// file it names; on a part a STEP assembly provides, the assembly.
    pub fn hover(&self, file: FileId, offset: u32) -> Option<String> {
        let Some(s) = self.definition(file, offset) else {
            return self
                .hover_key(file, offset)
                .or_else(|| self.hover_call(file, offset))
                .or_else(|| self.hover_path(file, offset))
                .or_else(|| self.hover_instance(file, offset));
        };
        let text = &self.db.get(s.file).text;
        let decl = text
            .get(s.span.start as usize..s.span.end as usize)
            .unwrap_or("");
        let mut out = format!(
            "**{} `{}`** ({})\n\n```dsm\n{}\n```",
            s.kind.keyword(),
            s.name,
            self.db.display_path(s.file),
            decl.trim_end()
        );
        if let Some(extra) = self.model.as_ref().and_then(|m| model_facts(m, &s)) {
            out.push_str("\n\n");
            out.push_str(&extra);
        }
        Some(out)
    }

    fn items(&self, file: FileId) -> impl Iterator<Item = &Item> {
        self.files
            .iter()
            .filter(move |l| l.file == file)
            .flat_map(|l| l.ast.items.iter())
    }

    fn hover_key(&self, file: FileId, offset: u32) -> Option<String> {
        let within = |span: Span| span.start <= offset && offset <= span.end;
        self.items(file).find_map(|item| {
            let Item::Decl(d) = item else { return None };
            let p = d.props.iter().find(|p| within(p.key.span))?;
            let detail = crate::complete::key_detail(d.kind, &p.key.name);
            (!detail.is_empty()).then(|| {
                format!(
                    "**`{}`** (property of a {})\n\n{detail}",
                    p.key.name,
                    d.kind.keyword()
                )
            })
        })
    }

    /// On the name of a call that is a property's value (`cylinder` in `reach:
    /// cylinder(...)`, `box` in `shape: box(...)`): what it means there.
    fn hover_call(&self, file: FileId, offset: u32) -> Option<String> {
        let within = |span: Span| span.start <= offset && offset <= span.end;
        self.items(file).find_map(|item| {
            let Item::Decl(d) = item else { return None };
            let p = d.props.iter().find(|p| within(p.value.span))?;
            let ValueKind::Call { callee, .. } = &p.value.kind else {
                return None;
            };
            if !within(callee.span) {
                return None;
            }
            let detail = crate::complete::call_detail(d.kind, &p.key.name, &callee.name);
            (!detail.is_empty()).then(|| {
                format!(
                    "**`{}(...)`** (`{}` of a {})\n\n{detail}",
                    callee.name,
                    p.key.name,
                    d.kind.keyword()
                )
            })
        })
    }

    fn hover_path(&self, file: FileId, offset: u32) -> Option<String> {
        let base = &self.db.get(file).path;
        self.items(file).find_map(|item| {
            let (what, i) = match item {
                Item::Import(i) => ("import", i),
                Item::Assembly(i) => ("assembly", i),
                Item::Decl(_) => return None,
            };
            if !(i.path.span.start <= offset && offset <= i.path.span.end) {
                return None;
            }
            let path = crate::source::relative_to(base, &i.path.value);
            let parts = self
                .assembly_parts
                .iter()
                .filter(|(_, from)| *from == path)
                .count();
            Some(match what {
                "import" => format!("**import** `{}`", path.display()),
                _ => format!("**assembly** `{}`: {parts} part instances", path.display()),
            })
        })
    }

    fn hover_instance(&self, file: FileId, offset: u32) -> Option<String> {
        let (i, from) = self.instance_at(file, offset)?;
        let mut out = format!(
            "**part `{}`** from the STEP assembly `{}`",
            i.name,
            from.display()
        );
        if !i.tree.is_empty() {
            out.push_str(&format!("\n\nin the product tree: `{}`", i.tree));
        }
        Some(out)
    }

    /// The STEP instance whose name is at an offset, with its STEP file.
    pub fn instance_at(&self, file: FileId, offset: u32) -> Option<&(AssemblyInstance, PathBuf)> {
        let o = self.at(file, offset).filter(|o| o.kind == DeclKind::Part)?;
        self.assembly_parts.iter().find(|(i, _)| i.name == o.name)
    }

    /// Where a part a STEP assembly provides is defined: the STEP file at the line of its
    /// PRODUCT entity when the reader tells it, else the string of the `assembly` item
    /// that names the file (in the analysis's files).
    pub fn instance_definition(&self, file: FileId, offset: u32) -> Option<InstanceDefinition> {
        let (i, step) = self.instance_at(file, offset)?;
        if i.line > 0 {
            return Some(InstanceDefinition::Step {
                path: step.clone(),
                line: i.line,
            });
        }
        self.files.iter().find_map(|l| {
            let base = &self.db.get(l.file).path;
            l.ast.items.iter().find_map(|item| match item {
                Item::Assembly(a) if crate::source::relative_to(base, &a.path.value) == *step => {
                    Some(InstanceDefinition::Assembly {
                        file: l.file,
                        span: a.path.span,
                    })
                }
                _ => None,
            })
        })
    }

    /// What may be typed at byte `offset` of `file`: keys of the enclosing declaration,
    /// the words and names its property takes, or declarations between them
    /// (`crate::complete`).
    pub fn completions_at(&self, file: FileId, offset: u32) -> Vec<crate::complete::Item> {
        let text = &self.db.get(file).text;
        let context = crate::complete::context(text, offset as usize);
        crate::complete::items(&context, &self.names())
    }

    /// The names completion offers, by kind: the resolved model's when the spec resolves,
    /// else the declarations; STEP instances either way (a spec being typed rarely resolves).
    fn names(&self) -> crate::complete::Names {
        let symbols = self.symbols();
        let declared = |kind: DeclKind| -> Vec<String> {
            let mut v: Vec<String> = symbols
                .iter()
                .filter(|s| s.kind == kind)
                .map(|s| s.name.clone())
                .collect();
            v.sort();
            v.dedup();
            v
        };
        let mut parts = declared(DeclKind::Part);
        parts.extend(self.assembly_parts.iter().map(|(i, _)| i.name.clone()));
        let (mut kinds, mut tags) = (vec![], vec![]);
        if let Some(m) = &self.model {
            parts.extend(m.parts.iter().map(|p| p.name.clone()));
            kinds.extend(m.parts.iter().filter_map(|p| p.kind.clone()));
            tags.extend(m.parts.iter().flat_map(|p| p.tags.iter().cloned()));
        }
        for v in [&mut parts, &mut kinds, &mut tags] {
            v.sort();
            v.dedup();
        }
        crate::complete::Names {
            parts,
            kinds,
            tags,
            tools: declared(DeclKind::Tool),
            systems: declared(DeclKind::System),
            observers: declared(DeclKind::Observer),
            conditions: declared(DeclKind::Condition),
        }
    }
}

/// The instances of every readable STEP file an `assembly` item names (the provider
/// caches them per file version, so this costs no parse while the file is unchanged); from
/// a provider that knows names but no tree, names without tree or line.
fn assembly_parts(
    files: &[Loaded],
    db: &SourceDb,
    provider: &dyn Provider,
) -> Vec<(AssemblyInstance, PathBuf)> {
    let mut out = vec![];
    for f in files {
        for item in &f.ast.items {
            if let Item::Assembly(a) = item {
                let path = crate::source::relative_to(&db.get(f.file).path, &a.path.value);
                let tree: Vec<AssemblyInstance> = match provider.assembly_tree(&path) {
                    Ok(tree) => tree.to_vec(),
                    Err(_) => match provider.assembly_instances(&path) {
                        Ok(names) => names
                            .iter()
                            .map(|n| AssemblyInstance {
                                name: n.clone(),
                                tree: String::new(),
                                line: 0,
                            })
                            .collect(),
                        Err(_) => vec![],
                    },
                };
                out.extend(tree.into_iter().map(|i| (i, path.clone())));
            }
        }
    }
    out
}

/// The kind of declaration that the bare names of a property's value refer to, by the
/// declaration's kind and the key (as `resolve` reads them); `None` where names are words
/// of the language or free labels (`motion: pull`, `kind: screw`, `detects: stuck`).
fn reference_kind(decl: DeclKind, key: &str) -> Option<DeclKind> {
    match (decl, key) {
        (DeclKind::Product, "targets" | "keep" | "fixed")
        | (DeclKind::Part, "on")
        | (DeclKind::Tool, "separates" | "except")
        | (DeclKind::Observer, "parts")
        | (DeclKind::Condition, "effect") => Some(DeclKind::Part),
        (DeclKind::Product, "system") => Some(DeclKind::System),
        (DeclKind::System, "tools") => Some(DeclKind::Tool),
        (DeclKind::System, "observers") => Some(DeclKind::Observer),
        _ => None,
    }
}

/// Visits the identifiers of a property's value that name a declaration, with the kind
/// they name: bare names and list elements, except a tool's `any` and the words inside
/// `kind(..)` / `tag(..)`; in a condition's `effect`, the operator's part arguments
/// (positional and `with:`), never the operator itself.
pub(crate) fn references_in(
    decl: DeclKind,
    key: &str,
    v: &Value,
    f: &mut impl FnMut(DeclKind, &str, Span),
) {
    let Some(kind) = reference_kind(decl, key) else {
        return;
    };
    if decl == DeclKind::Condition {
        if let ValueKind::Call { args, .. } = &v.kind {
            for a in args {
                if a.name.as_ref().is_none_or(|n| n.name == "with") {
                    bare_names(&a.value, &mut |name, span| f(kind, name, span));
                }
            }
        }
        return;
    }
    bare_names(v, &mut |name, span| {
        if !(decl == DeclKind::Tool && name == "any") {
            f(kind, name, span)
        }
    });
}

/// Visits the bare identifiers of a value and of its lists, not those inside calls.
fn bare_names(v: &Value, f: &mut impl FnMut(&str, Span)) {
    match &v.kind {
        ValueKind::Ident(name) => f(name, v.span),
        ValueKind::List { items, .. } => items.iter().for_each(|x| bare_names(x, f)),
        _ => {}
    }
}

fn model_facts(m: &Model, s: &Symbol) -> Option<String> {
    match s.kind {
        DeclKind::Part => {
            let (i, p) = m.parts.iter().enumerate().find(|(_, p)| p.name == s.name)?;
            let tools: Vec<String> = m
                .tools
                .iter()
                .filter(|t| t.separates_part(i, p))
                .map(|t| format!("`{}` ({})", t.name, t.motion.name()))
                .collect();
            let conditions: Vec<String> = m
                .conditions
                .iter()
                .filter(|c| c.effect.part().index == i)
                .map(|c| {
                    format!(
                        "`{}` ({}, prior {})",
                        c.name,
                        c.effect.kind().name(),
                        c.prior
                    )
                })
                .collect();
            // Threads either way: what this part sits on, and what sits on it.
            let nuts: Vec<String> = m
                .parts
                .iter()
                .filter(|q| q.on.as_ref().is_some_and(|r| r.index == i))
                .map(|q| format!("`{}`", q.name))
                .collect();
            let threads = match (&p.on, nuts.is_empty()) {
                (Some(on), true) => format!("\n\nthreaded on `{}`", on.name),
                (Some(on), false) => {
                    format!("\n\nthreaded on `{}`; held by {}", on.name, nuts.join(", "))
                }
                (None, false) => format!("\n\nheld by {} (threaded on it)", nuts.join(", ")),
                (None, true) => String::new(),
            };
            Some(format!(
                "kind: {}; value: {} s{threads}\n\ntaken by: {}\n\nconditions: {}",
                p.kind.as_deref().unwrap_or("-"),
                p.value_s,
                if tools.is_empty() {
                    "no tool".to_string()
                } else {
                    tools.join(", ")
                },
                if conditions.is_empty() {
                    "none".to_string()
                } else {
                    conditions.join(", ")
                }
            ))
        }
        DeclKind::Tool => {
            let t = m.tools.iter().find(|t| t.name == s.name)?;
            let reach = match t.reach {
                Some(crate::model::Envelope::Cylinder {
                    diameter_mm,
                    length_mm,
                }) => format!("; reach: a cylinder {diameter_mm} mm across, {length_mm} mm long"),
                Some(crate::model::Envelope::Box {
                    width_mm,
                    depth_mm,
                    length_mm,
                }) => {
                    format!("; reach: a box {width_mm} x {depth_mm} mm across, {length_mm} mm long")
                }
                None => String::new(),
            };
            Some(format!(
                "motion: {}; p_success: {}{reach}",
                t.motion.name(),
                t.p_success
            ))
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::{AssemblyError, AssemblyReader, MemProvider, World};
    use std::sync::Arc;

    /// A reader that knows names only, as the trait's default `instances` gives them.
    struct NamesOnly;

    impl AssemblyReader for NamesOnly {
        fn instance_names(
            &self,
            _: &dyn Provider,
            _: &Path,
        ) -> Result<Arc<[String]>, AssemblyError> {
            Ok(Arc::from(vec!["bolt_1".to_string()]))
        }
    }

    /// Without a line in the STEP file, a STEP part's definition is the `assembly` string
    /// naming the file, and its hover names no product tree.
    #[test]
    fn a_step_part_without_a_line_is_defined_by_its_assembly_string() {
        let text = "assembly \"a.step\"\nproduct p {\n  targets: [bolt_1]\n}\n";
        let world = World::memory(MemProvider::default().with("s.dsm", text))
            .with_assemblies(Box::new(NamesOnly));
        let a = Analysis::new(Path::new("s.dsm"), &world);
        let file = a.file(Path::new("s.dsm")).expect("loaded");
        let at = text.find("bolt_1]").map_or(0, |i| i as u32);
        let string = text.find("\"a.step\"").map_or(0, |i| i as u32);
        assert_eq!(
            a.instance_definition(file, at),
            Some(InstanceDefinition::Assembly {
                file,
                span: Span {
                    start: string,
                    end: string + 8
                }
            })
        );
        assert_eq!(
            a.hover(file, at).as_deref(),
            Some("**part `bolt_1`** from the STEP assembly `a.step`")
        );
    }
}
