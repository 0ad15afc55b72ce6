//! Everything `dsmc check` can find wrong, as data. Each variant renders to one
//! [`Diagnostic`] with a stable code, the spans involved and a hint on how to fix it.

use crate::diagnostic::Diagnostic;
use crate::source::Loc;
use crate::units::Dimension;
use dsm_grammar::ast::DeclKind;
use std::path::PathBuf;

#[derive(Clone, Debug, PartialEq)]
pub enum CheckError {
    Syntax {
        at: Loc,
        message: String,
        hint: Option<String>,
    },
    /// A root file (at: None) or an imported one that cannot be read.
    Unreadable {
        path: PathBuf,
        reason: String,
        at: Option<Loc>,
    },
    ImportCycle {
        at: Loc,
        chain: Vec<String>,
    },
    UnknownName {
        at: Loc,
        kind: DeclKind,
        name: String,
        suggestion: Option<String>,
    },
    DuplicateName {
        at: Loc,
        first: Loc,
        kind: DeclKind,
        name: String,
    },
    UnknownProperty {
        at: Loc,
        decl: DeclKind,
        key: String,
        suggestion: Option<String>,
        allowed: Vec<&'static str>,
    },
    DuplicateProperty {
        at: Loc,
        first: Loc,
        key: String,
    },
    MissingProperty {
        at: Loc,
        decl: DeclKind,
        name: String,
        key: &'static str,
        example: &'static str,
    },
    ConflictingProperties {
        at: Loc,
        other: Loc,
        key: String,
        other_key: String,
    },
    /// A value of the wrong shape, e.g. a string where a part name belongs.
    WrongValue {
        at: Loc,
        expected: String,
        found: String,
        hint: Option<String>,
    },
    /// A word outside an enumeration, e.g. `motion: pul`.
    UnknownWord {
        at: Loc,
        what: &'static str,
        word: String,
        allowed: Vec<&'static str>,
    },
    UnknownUnit {
        at: Loc,
        unit: String,
        suggestion: Option<String>,
    },
    WrongUnit {
        at: Loc,
        key: String,
        expected: Dimension,
        found: Dimension,
        unit: String,
    },
    MissingUnit {
        at: Loc,
        key: String,
        expected: Dimension,
    },
    UnexpectedUnit {
        at: Loc,
        key: String,
        unit: String,
    },
    ProbabilityRange {
        at: Loc,
        key: String,
        value: f64,
    },
    NotPositive {
        at: Loc,
        key: String,
        value: f64,
        allow_zero: bool,
    },
    InvalidGeometry {
        at: Loc,
        message: String,
        hint: String,
    },
    MissingMesh {
        at: Loc,
        path: PathBuf,
        /// Whether the folder the path names exists: if not, the path is wrong; if so,
        /// the file name is, or the part was never exported there.
        folder_exists: bool,
    },
    InconsistentRates {
        at: Loc,
        first: Loc,
        message: String,
    },
    /// Warning: `p_fn` / `p_tn`, read as the complements of `p_tp` / `p_fp` of the detected
    /// condition; the paper's O_missing names the part detector's rates the other way.
    ComplementRate {
        at: Loc,
        key: &'static str,
        instead: &'static str,
    },
    ObserverCannotDetect {
        at: Loc,
        mode: &'static str,
        detects: &'static str,
    },
    SecondProduct {
        at: Loc,
        first: Loc,
    },
    NoProduct {
        at: Loc,
    },
    NoParts {
        at: Loc,
    },
    /// A file given to a command that needs a product declares none (a library of tools
    /// and systems, such as `cells.dsm`).
    NotAProduct {
        path: PathBuf,
    },
    EmptySelection {
        at: Loc,
        key: String,
    },
    /// A part is both clamped in the cell and to be recovered.
    FixedTarget {
        at: Loc,
        part: String,
    },
    /// Parts threaded on each other in a circle (`a on b`, `b on a`), or on themselves.
    ThreadCycle {
        at: Loc,
        parts: Vec<String>,
    },
    /// Warning: the product declares no fixed part, so the plan may take the base away.
    NoFixedPart {
        at: Option<Loc>,
        /// The likely base, and whether geometry named it (most contacts) or its kind.
        likely: Option<String>,
        by_contacts: bool,
    },
    /// Warning: a psi cache entry did not match its checksum (altered or damaged): the
    /// analysis was computed again and the entry rewritten.
    CacheDamaged {
        path: std::path::PathBuf,
    },
    /// Warning: in this product, a tool's tool matrix matches no part.
    ToolSeparatesNothing {
        at: Loc,
        tool: String,
    },
    UnreachableTarget {
        at: Loc,
        part: String,
        reason: String,
    },
    /// Warning: on the system compiled for, no plan removes a target intact (the graph
    /// has no state that does); `reasons` are the chain of parts that holds it, one line
    /// each, from the geometry.
    TargetNeverRemoved {
        at: Option<Loc>,
        part: String,
        system: String,
        reasons: Vec<String>,
    },
    ConditionOnPair {
        at: Loc,
        message: String,
    },
    /// A mesh file that does not load; `at` is None when named on the command line.
    BadMesh {
        at: Option<Loc>,
        part: String,
        path: PathBuf,
        reason: String,
    },
    /// Warning: the mesh has holes or edges shared by more than two triangles.
    MeshNotClosed {
        at: Option<Loc>,
        part: String,
        open_edges: usize,
        non_manifold_edges: usize,
        misoriented_edges: usize,
    },
    /// Warning: a part thinner than about twice the tolerance: erosion swallows it.
    ThinPart {
        at: Option<Loc>,
        part: String,
        tolerance_mm: f64,
    },
    /// Warning: two parts overlap by more than the contact tolerance.
    Interpenetration {
        at: Option<Loc>,
        other: Option<Loc>,
        a: String,
        b: String,
        depth_mm: f64,
        tolerance_mm: f64,
    },
    /// The graph could not be built (too many states or variables); the message says why.
    Graph {
        message: String,
    },
    /// The graph holds a figure beyond what graph files hold (a time or reward past 1e12):
    /// figures each within range multiplied past it; the message names the field.
    GraphOutOfRange {
        message: String,
    },
    /// `--system` names no system, or the product has none to default to.
    NoSystem {
        name: Option<String>,
        available: Vec<String>,
    },
    /// Warning: a part is ~1000x larger or smaller than the rest: a unit mistake.
    SuspectUnits {
        at: Option<Loc>,
        part: String,
        ratio: f64,
        larger: bool,
    },
}

fn suggest(s: &Option<String>) -> Option<String> {
    s.as_ref().map(|s| format!("did you mean `{s}`?"))
}

fn list(items: &[&str]) -> String {
    items
        .iter()
        .map(|s| format!("`{s}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

impl CheckError {
    /// Everything is an error but the few findings that leave the model usable.
    pub fn is_error(&self) -> bool {
        !matches!(
            self,
            CheckError::ToolSeparatesNothing { .. }
                | CheckError::CacheDamaged { .. }
                | CheckError::NoFixedPart { .. }
                | CheckError::TargetNeverRemoved { .. }
                | CheckError::MeshNotClosed { .. }
                | CheckError::ThinPart { .. }
                | CheckError::Interpenetration { .. }
                | CheckError::SuspectUnits { .. }
                | CheckError::ComplementRate { .. }
        )
    }

    pub fn diagnostic(&self) -> Diagnostic {
        use CheckError::*;
        match self {
            Syntax { at, message, hint } => {
                let d = Diagnostic::error("syntax", message).at(*at, "here");
                match hint {
                    Some(h) => d.hint(h),
                    None => d,
                }
            }
            Unreadable { path, reason, at } => {
                let p = path.display();
                let d = Diagnostic::error("unreadable-file", format!("cannot read `{p}`: {reason}"))
                    .hint("check the path; imports and meshes are relative to the file that names them");
                match at {
                    Some(at) => d.at(*at, "imported here"),
                    None => d,
                }
            }
            ImportCycle { at, chain } => Diagnostic::error(
                "import-cycle",
                format!("import cycle: {}", chain.join(" -> ")),
            )
            .at(*at, "this import closes the cycle")
            .hint("move the shared declarations into a file that imports neither"),
            UnknownName {
                at,
                kind,
                name,
                suggestion,
            } => {
                let k = kind.keyword();
                let d = Diagnostic::error("unknown-name", format!("no {k} named `{name}`"))
                    .at(*at, format!("not a declared {k}"));
                d.hint(suggest(suggestion).unwrap_or_else(|| {
                    format!("declare it with `{k} {name} {{ ... }}`, here or in an imported file")
                }))
            }
            DuplicateName {
                at,
                first,
                kind,
                name,
            } => Diagnostic::error(
                "duplicate-name",
                format!("{} `{name}` is declared twice", kind.keyword()),
            )
            .at(*at, "declared again here")
            .also(*first, "first declared here")
            .hint("rename one of them; names are unique per kind of declaration"),
            UnknownProperty {
                at,
                decl,
                key,
                suggestion,
                allowed,
            } => Diagnostic::error(
                "unknown-property",
                format!("a {} has no property `{key}`", decl.keyword()),
            )
            .at(*at, "unknown property")
            .hint(match suggest(suggestion) {
                Some(s) => s,
                None => format!("a {} accepts {}", decl.keyword(), list(allowed)),
            }),
            DuplicateProperty { at, first, key } => {
                Diagnostic::error("duplicate-property", format!("`{key}` is given twice"))
                    .at(*at, "given again here")
                    .also(*first, "first given here")
                    .hint("keep one of them")
            }
            MissingProperty {
                at,
                decl,
                name,
                key,
                example,
            } => Diagnostic::error(
                "missing-property",
                format!("{} `{name}` needs `{key}`", decl.keyword()),
            )
            .at(*at, format!("`{key}` missing"))
            .hint(format!("add `{key}: {example}` to its block")),
            ConflictingProperties {
                at,
                other,
                key,
                other_key,
            } => Diagnostic::error(
                "conflicting-properties",
                format!("`{key}` and `{other_key}` cannot be given together"),
            )
            .at(*at, format!("`{key}` here"))
            .also(*other, format!("`{other_key}` here"))
            .hint("keep the one you mean"),
            WrongValue {
                at,
                expected,
                found,
                hint,
            } => {
                let d = Diagnostic::error("wrong-value", format!("expected {expected}, found {found}"))
                    .at(*at, format!("expected {expected}"));
                match hint {
                    Some(h) => d.hint(h),
                    None => d,
                }
            }
            UnknownWord {
                at,
                what,
                word,
                allowed,
            } => {
                let near = strsim_best(word, allowed);
                let a = article(what);
                Diagnostic::error("unknown-word", format!("`{word}` is not {a} {what}"))
                    .at(*at, format!("not {a} {what}"))
                    .hint(match near {
                        Some(n) => format!("did you mean `{n}`? ({what}s: {})", list(allowed)),
                        None => format!("{what}s: {}", list(allowed)),
                    })
            }
            UnknownUnit {
                at,
                unit,
                suggestion,
            } => Diagnostic::error("unknown-unit", format!("unknown unit `{unit}`"))
                .at(*at, "unknown unit")
                .hint(suggest(suggestion).unwrap_or_else(|| {
                    "units: mm, cm, m, um, in; s, ms, min, h; deg, rad; speeds such as mm/s".into()
                })),
            WrongUnit {
                at,
                key,
                expected,
                found,
                unit,
            } => Diagnostic::error(
                "wrong-unit",
                format!("`{key}` is {expected}, but `{unit}` measures {found}"),
            )
            .at(*at, format!("{found}"))
            .hint(format!("write {expected}, e.g. `{}`", expected.example())),
            MissingUnit { at, key, expected } => Diagnostic::error(
                "missing-unit",
                format!("`{key}` is {expected} and needs a unit"),
            )
            .at(*at, "no unit")
            .hint(format!("write e.g. `{}`", expected.example())),
            UnexpectedUnit { at, key, unit } => Diagnostic::error(
                "unexpected-unit",
                format!("`{key}` is a plain number, but has the unit `{unit}`"),
            )
            .at(*at, "remove this unit")
            .hint("probabilities and counts have no unit: write e.g. `0.5`"),
            ProbabilityRange { at, key, value } => Diagnostic::error(
                "probability-range",
                format!("`{key}` is a probability, but {value} lies outside [0, 1]"),
            )
            .at(*at, "not in [0, 1]")
            .hint("write a probability between 0 and 1, e.g. `0.3` for 30 %"),
            NotPositive {
                at,
                key,
                value,
                allow_zero,
            } => {
                let want = if *allow_zero { "at least 0" } else { "greater than 0" };
                Diagnostic::error("not-positive", format!("`{key}` must be {want}, not {value}"))
                    .at(*at, format!("must be {want}"))
                    .hint("check the sign and the number")
            }
            InvalidGeometry { at, message, hint } => {
                Diagnostic::error("invalid-geometry", message.clone())
                    .at(*at, "here")
                    .hint(hint)
            }
            MissingMesh { at, path, folder_exists } => {
                let folder = path.parent().map_or(String::new(), |p| p.display().to_string());
                Diagnostic::error(
                    "missing-mesh",
                    format!("mesh file `{}` not found", path.display()),
                )
                .at(*at, "no such file")
                .hint(if *folder_exists {
                    format!("the folder `{folder}` exists but has no such file: check the file name, or export the part there (a file that is there but does not load is reported as `bad-mesh`)")
                } else {
                    format!("the folder `{folder}` does not exist: the path is wrong (mesh paths are relative to the .dsm file that names them)")
                })
            }
            InconsistentRates { at, first, message } => {
                Diagnostic::error("inconsistent-rates", message.clone())
                    .at(*at, "this rate")
                    .also(*first, "disagrees with this one")
                    .hint("p_tp + p_fn = 1 and p_tn + p_fp = 1: give one rate of each pair")
            }
            ComplementRate { at, key, instead } => Diagnostic::warning(
                "complement-rate",
                format!(
                    "`{key}` is read as 1 - `{instead}` of the detected condition; the paper's O_missing means another event by p_FN and p_TN"
                ),
            )
            .at(*at, "a complement rate")
            .hint(format!(
                "give `{instead}` instead: p_tp = P(report | the condition holds), p_fp = P(report | it does not); a missing-part camera's p_FN in the paper is our p_fp, its p_TN our p_tp"
            )),
            ObserverCannotDetect { at, mode, detects } => Diagnostic::error(
                "observer-cannot-detect",
                format!("an `{mode}` observer cannot detect `{detects}`"),
            )
            .at(*at, "not observable this way")
            .hint("action feedback tells whether an attempted part moved (`detects: stuck`); use `mode: direct_state` for other conditions"),
            SecondProduct { at, first } => {
                Diagnostic::error("second-product", "a specification describes one product")
                    .at(*at, "second product")
                    .also(*first, "first product")
                    .hint("put each product in its own file; share cells through `import`")
            }
            NoProduct { at } => Diagnostic::error(
                "no-product",
                "parts are declared, but no product says what to recover",
            )
            .at(*at, "first part")
            .hint("add `product NAME { targets: [PART] }`"),
            NoParts { at } => Diagnostic::error("no-parts", "the product has no parts")
                .at(*at, "this product")
                .hint("declare its parts with `part NAME { shape: ... }` or `mesh: \"file.stl\"`"),
            EmptySelection { at, key } => {
                Diagnostic::error("empty-selection", format!("`{key}` selects nothing"))
                    .at(*at, "empty list")
                    .hint("name parts, `kind(NAME)`, `tag(NAME)` or `any`")
            }
            FixedTarget { at, part } => Diagnostic::error(
                "fixed-target",
                format!("part `{part}` is both fixed in the cell and a target"),
            )
            .at(*at, "fixed here")
            .hint("a clamped part is never removed; drop it from `fixed` or from `targets`"),
            ThreadCycle { at, parts } => {
                let circle = match parts.as_slice() {
                    [one] => format!("part `{one}` is threaded on itself"),
                    _ => format!(
                        "parts threaded on each other in a circle: {} -> {}",
                        parts.iter().map(|p| format!("`{p}`")).collect::<Vec<_>>().join(" -> "),
                        format_args!("`{}`", parts[0])
                    ),
                };
                Diagnostic::error("on-cycle", circle)
                    .at(*at, "threaded on")
                    .hint("`on:` names the bolt, rod or stud a nut sits on; one of these parts must not be threaded")
            }
            NoFixedPart { at, likely, by_contacts } => {
                let d = Diagnostic::warning(
                    "no-fixed-part",
                    "the product declares no fixed part: the plan may pull the base away from under the others",
                )
                .hint(match (likely, by_contacts) {
                    (Some(p), true) => format!("declare the part the cell clamps, e.g. `fixed: [{p}]` (the part with the most contacts)"),
                    (Some(p), false) => format!("declare the part the cell clamps, e.g. `fixed: [{p}]` (its kind names a base)"),
                    (None, _) => "declare the part the cell clamps with `fixed: [...]` in the product".into(),
                });
                match at {
                    Some(at) => d.at(*at, "in this product"),
                    None => d,
                }
            }
            CacheDamaged { path } => Diagnostic::warning(
                "cache-damaged",
                format!(
                    "the psi cache entry {} does not match its checksum (altered or damaged); psi was computed again and the entry rewritten",
                    path.display()
                ),
            ),
            ToolSeparatesNothing { at, tool } => Diagnostic::warning(
                "tool-separates-nothing",
                format!("tool `{tool}` separates no part of this product"),
            )
            .at(*at, "matches no part")
            .hint("check the kinds and tags in `separates`, or the parts' `kind` and `tags`"),
            UnreachableTarget { at, part, reason } => Diagnostic::error(
                "unreachable-target",
                format!("target `{part}` can never be recovered: {reason}"),
            )
            .at(*at, "unreachable target")
            .hint("add a non-destructive tool that separates it to a system, or widen a tool's `separates`"),
            NotAProduct { path } => Diagnostic::error(
                "not-a-product",
                format!("`{}` declares no product: there is nothing to plan", path.display()),
            )
            .hint("a file of tools and systems only (a library) is imported by a product's spec: `import \"cells.dsm\"`; give the command that spec"),
            TargetNeverRemoved { at, part, system, reasons } => {
                let why = if reasons.is_empty() {
                    "no state of the graph removes it".to_string()
                } else {
                    reasons.join("; then ")
                };
                let d = Diagnostic::warning(
                    "target-never-removed",
                    format!("target `{part}` can never be removed on system `{system}`: {why}"),
                )
                .hint(format!(
                    "give system `{system}` a tool for the part that holds it, or compile for another system (`--system`); `dsmc explain` says more"
                ));
                located(d, at, "this target")
            }
            BadMesh { at, part, path, reason } => {
                let d = Diagnostic::error("bad-mesh", format!("part `{part}`, mesh `{}`: {reason}", path.display()))
                    .hint("export the part again as STL (ASCII or binary) or OBJ, with at least one closed solid");
                located(d, at, "this mesh")
            }
            MeshNotClosed { at, part, open_edges, non_manifold_edges, misoriented_edges } => {
                let d = Diagnostic::warning(
                    "mesh-not-closed",
                    format!("part `{part}`: the mesh is not a closed, consistently wound solid ({open_edges} open, {non_manifold_edges} non-manifold and {misoriented_edges} flipped edge(s))"),
                )
                .hint("psi is computed on its surface, but parts inside it go unnoticed; export it as a closed solid");
                located(d, at, "this mesh")
            }
            ThinPart { at, part, tolerance_mm } => {
                let d = Diagnostic::warning(
                    "thin-part",
                    format!("part `{part}` is thinner than about twice the contact tolerance ({tolerance_mm} mm): eroding it by the tolerance leaves almost nothing, so its free directions are unreliable"),
                )
                .hint("lower `--tolerance`, or check the mesh's `units:`");
                located(d, at, "this part")
            }
            Interpenetration { at, other, a, b, depth_mm, tolerance_mm } => {
                let d = Diagnostic::warning(
                    "interpenetration",
                    if *depth_mm > 1e-3 {
                        format!("parts `{a}` and `{b}` overlap by {depth_mm:.3} mm, more than the contact tolerance of {tolerance_mm} mm; they are treated as blocking each other in every direction")
                    } else {
                        format!("the surfaces of parts `{a}` and `{b}` cross by more than the contact tolerance of {tolerance_mm} mm; they are treated as blocking each other in every direction")
                    },
                )
                .hint(format!("model the hole the part sits in; if it is tessellation error, raise the tolerance above the overlap (e.g. `--tolerance {:.2}`)", (depth_mm * 1.3).max(tolerance_mm * 1.5)));
                let d = located(d, at, format!("`{a}`"));
                match other {
                    Some(o) => d.also(*o, format!("`{b}`")),
                    None => d,
                }
            }
            Graph { message } => Diagnostic::error("graph", message.clone())
                .hint("see docs/model.md for what makes graphs grow"),
            GraphOutOfRange { message } => Diagnostic::error("graph-out-of-range", message.clone())
                .hint("a time is distance / speed (plus changes), a reward a value or a time: each figure may be in range and their product not"),
            NoSystem { name, available } => Diagnostic::error(
                "no-system",
                match name {
                    Some(n) => format!("no system named `{n}`"),
                    None => "no system given, and the product names none".into(),
                },
            )
            .hint(format!("pass `--system NAME` (systems: {})", if available.is_empty() { "none declared".into() } else { available.join(", ") })),
            SuspectUnits { at, part, ratio, larger } => {
                let d = Diagnostic::warning(
                    "suspect-units",
                    if *larger {
                        format!("part `{part}` is {ratio:.0} times larger than the typical part")
                    } else {
                        format!("part `{part}` is {ratio:.0} times smaller than the typical part")
                    },
                )
                .hint("check the mesh's `units:` (mm by default; m, cm and in are common in exports)");
                located(d, at, "this part")
            }
            ConditionOnPair { at, message } => {
                Diagnostic::error("invalid-condition", message.clone())
                    .at(*at, "here")
                    .hint("a condition names a part, and optionally `with:` the part it is relative to")
            }
        }
    }
}

fn located(d: Diagnostic, at: &Option<Loc>, label: impl Into<String>) -> Diagnostic {
    match at {
        Some(at) => d.at(*at, label),
        None => d,
    }
}

fn article(word: &str) -> &'static str {
    if word.starts_with(['a', 'e', 'i', 'o', 'u', 'E']) {
        "an"
    } else {
        "a"
    }
}

/// The closest of `candidates` to `word`, if any is close enough to be a likely typo.
pub fn strsim_best<S: AsRef<str>>(word: &str, candidates: &[S]) -> Option<String> {
    candidates
        .iter()
        .map(|c| (strsim::jaro_winkler(word, c.as_ref()), c.as_ref()))
        .filter(|(score, c)| *score >= 0.8 || strsim::levenshtein(word, c) <= 1)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c)| c.to_string())
}
