//! Reading typed values out of syntax: quantities with units, probabilities, vectors,
//! references and enumerated words. Every reader reports what it rejects and returns `None`.

use crate::error::{CheckError, strsim_best};
use crate::source::{FileId, Loc};
use crate::units::{Dimension, known_units, parse_unit};
use dsm_grammar::Span;
use dsm_grammar::ast::{Arg, Decl, DeclKind, Property, UnitLit, Value, ValueKind};
use std::collections::BTreeMap;

/// Name tables and the error sink shared by all readers.
pub struct Cx {
    pub names: BTreeMap<DeclKind, BTreeMap<String, (usize, Loc)>>,
    pub errors: Vec<CheckError>,
}

impl Cx {
    pub fn err(&mut self, e: CheckError) {
        self.errors.push(e);
    }

    /// Resolves `name` as a declaration of `kind`, or reports it with a suggestion.
    pub fn lookup(&mut self, kind: DeclKind, name: &str, at: Loc) -> Option<usize> {
        let table = self.names.get(&kind);
        if let Some((i, _)) = table.and_then(|t| t.get(name)) {
            return Some(*i);
        }
        let candidates: Vec<&String> = table.map(|t| t.keys().collect()).unwrap_or_default();
        let suggestion = strsim_best(name, &candidates);
        self.err(CheckError::UnknownName {
            at,
            kind,
            name: name.to_string(),
            suggestion,
        });
        None
    }
}

/// Describes a value's shape for "expected X, found Y" messages.
pub fn describe(v: &Value) -> String {
    match &v.kind {
        ValueKind::Number { unit: None, .. } => "a number".into(),
        ValueKind::Number { unit: Some(_), .. } => "a quantity".into(),
        ValueKind::String(_) => "a string".into(),
        ValueKind::Ident(s) => format!("the name `{s}`"),
        ValueKind::Direction(d) => format!("the direction `{}`", d.name()),
        ValueKind::List { .. } => "a list".into(),
        ValueKind::Call { callee, .. } => format!("`{}(...)`", callee.name),
    }
}

/// The properties of one declaration, checked against the keys it accepts.
pub struct Props<'a> {
    pub file: FileId,
    pub decl: &'a Decl,
    map: BTreeMap<&'a str, &'a Property>,
}

impl<'a> Props<'a> {
    pub fn new(cx: &mut Cx, file: FileId, decl: &'a Decl, allowed: &[&'static str]) -> Self {
        let mut map: BTreeMap<&str, &Property> = BTreeMap::new();
        for p in &decl.props {
            let key = p.key.name.as_str();
            let at = Loc {
                file,
                span: p.key.span,
            };
            if !allowed.contains(&key) {
                cx.err(CheckError::UnknownProperty {
                    at,
                    decl: decl.kind,
                    key: key.to_string(),
                    suggestion: strsim_best(key, allowed),
                    allowed: allowed.to_vec(),
                });
            } else if let Some(first) = map.get(key) {
                cx.err(CheckError::DuplicateProperty {
                    at,
                    first: Loc {
                        file,
                        span: first.key.span,
                    },
                    key: key.to_string(),
                });
            } else {
                map.insert(key, p);
            }
        }
        Props { file, decl, map }
    }

    pub fn get(&self, key: &str) -> Option<&'a Property> {
        self.map.get(key).copied()
    }

    pub fn loc(&self, span: Span) -> Loc {
        Loc {
            file: self.file,
            span,
        }
    }

    /// The declaration's name, where "missing property" errors point.
    pub fn name_loc(&self) -> Loc {
        self.loc(self.decl.name.span)
    }

    pub fn required(
        &self,
        cx: &mut Cx,
        key: &'static str,
        example: &'static str,
    ) -> Option<&'a Property> {
        let p = self.get(key);
        if p.is_none() {
            cx.err(CheckError::MissingProperty {
                at: self.name_loc(),
                decl: self.decl.kind,
                name: self.decl.name.name.clone(),
                key,
                example,
            });
        }
        p
    }
}

/// A value together with the file it sits in and the key it belongs to, for messages.
#[derive(Clone, Copy)]
pub struct At<'a> {
    pub file: FileId,
    pub key: &'a str,
    pub value: &'a Value,
}

impl<'a> At<'a> {
    pub fn of(props: &Props<'a>, p: &'a Property) -> Self {
        At {
            file: props.file,
            key: &p.key.name,
            value: &p.value,
        }
    }

    pub fn with(self, value: &'a Value) -> Self {
        At { value, ..self }
    }

    pub fn loc(&self) -> Loc {
        Loc {
            file: self.file,
            span: self.value.span,
        }
    }

    fn loc_of(&self, span: Span) -> Loc {
        Loc {
            file: self.file,
            span,
        }
    }

    pub fn wrong(&self, cx: &mut Cx, expected: &str, hint: Option<String>) {
        cx.err(CheckError::WrongValue {
            at: self.loc(),
            expected: expected.to_string(),
            found: describe(self.value),
            hint,
        });
    }

    /// A number out of its range: says which figure, in the canonical unit.
    fn out_of_range(&self, cx: &mut Cx, expected: &str, v: f64, dim: Dimension, hint: &str) {
        cx.err(CheckError::WrongValue {
            at: self.loc(),
            expected: expected.to_string(),
            found: format!("{v:e} in the base unit of {dim}"),
            hint: Some(hint.into()),
        });
    }

    /// A number in the canonical unit of `dim`, with the unit checked.
    pub fn quantity(&self, cx: &mut Cx, dim: Dimension) -> Option<f64> {
        let ValueKind::Number { value, unit, .. } = &self.value.kind else {
            self.wrong(
                cx,
                &dim.to_string(),
                Some(format!("write e.g. `{}`", dim.example())),
            );
            return None;
        };
        let factor = self.unit_factor(cx, unit.as_ref(), dim)?;
        let v = finite(cx, self, value * factor)?;
        if dim != Dimension::None && v.abs() > MAX_MAGNITUDE {
            self.out_of_range(
                cx,
                &format!("{dim} of at most {MAX_MAGNITUDE:e} in its base unit"),
                v,
                dim,
                "a figure this large overflows the plan's times and rewards",
            );
            return None;
        }
        Some(v)
    }

    fn unit_factor(&self, cx: &mut Cx, unit: Option<&UnitLit>, dim: Dimension) -> Option<f64> {
        match (unit, dim) {
            (None, Dimension::None) => Some(1.0),
            (None, _) => {
                cx.err(CheckError::MissingUnit {
                    at: self.loc(),
                    key: self.key.to_string(),
                    expected: dim,
                });
                None
            }
            (Some(u), Dimension::None) => {
                cx.err(CheckError::UnexpectedUnit {
                    at: self.loc_of(u.span),
                    key: self.key.to_string(),
                    unit: u.text.clone(),
                });
                None
            }
            (Some(u), _) => {
                let Some(parsed) = parse_unit(&u.text) else {
                    cx.err(CheckError::UnknownUnit {
                        at: self.loc_of(u.span),
                        unit: u.text.clone(),
                        suggestion: strsim_best(&u.text, &known_units()),
                    });
                    return None;
                };
                if parsed.dimension != dim {
                    cx.err(CheckError::WrongUnit {
                        at: self.loc_of(u.span),
                        key: self.key.to_string(),
                        expected: dim,
                        found: parsed.dimension,
                        unit: u.text.clone(),
                    });
                    return None;
                }
                Some(parsed.factor)
            }
        }
    }

    pub fn positive(&self, cx: &mut Cx, dim: Dimension, allow_zero: bool) -> Option<f64> {
        let v = self.quantity(cx, dim)?;
        // A speed or a feed divides a distance: below this the time is no longer finite.
        if dim != Dimension::None && v > 0.0 && v < MIN_MAGNITUDE {
            self.out_of_range(
                cx,
                &format!("{dim} of at least {MIN_MAGNITUDE:e} in its base unit, or 0"),
                v,
                dim,
                "a figure this small makes the times it divides infinite",
            );
            return None;
        }
        if v < 0.0 || (v == 0.0 && !allow_zero) {
            cx.err(CheckError::NotPositive {
                at: self.loc(),
                key: self.key.to_string(),
                value: v,
                allow_zero,
            });
            return None;
        }
        Some(v)
    }

    pub fn probability(&self, cx: &mut Cx) -> Option<f64> {
        let v = self.quantity(cx, Dimension::None)?;
        if !(0.0..=1.0).contains(&v) {
            cx.err(CheckError::ProbabilityRange {
                at: self.loc(),
                key: self.key.to_string(),
                value: v,
            });
            return None;
        }
        Some(v)
    }

    /// `[x, y, z] mm` (or each element with its own unit) in the canonical unit of `dim`.
    pub fn vec3(&self, cx: &mut Cx, dim: Dimension) -> Option<[f64; 3]> {
        let ValueKind::List { items, unit } = &self.value.kind else {
            self.wrong(
                cx,
                "a list of three numbers",
                Some(format!("write e.g. `[0, 0, 10] {}`", dim.canonical())),
            );
            return None;
        };
        if items.len() != 3 {
            cx.err(CheckError::WrongValue {
                at: self.loc(),
                expected: "three numbers [x, y, z]".into(),
                found: format!("{} element(s)", items.len()),
                hint: None,
            });
            return None;
        }
        let outer = match unit {
            Some(u) => Some(self.unit_factor(cx, Some(u), dim)?),
            None => None,
        };
        let mut out = [0.0; 3];
        for (o, item) in out.iter_mut().zip(items) {
            let ValueKind::Number { value, unit, .. } = &item.kind else {
                self.with(item).wrong(cx, "a number", None);
                return None;
            };
            let factor = match (outer, unit) {
                (Some(f), None) => f,
                (Some(_), Some(u)) => {
                    cx.err(CheckError::WrongValue {
                        at: self.loc_of(u.span),
                        expected: "no unit on an element".into(),
                        found: format!("`{}` here and after the list", u.text),
                        hint: Some("give the unit once, after the list: `[1, 2, 3] mm`".into()),
                    });
                    return None;
                }
                (None, u) => self.with(item).unit_factor(cx, u.as_ref(), dim)?,
            };
            *o = finite(cx, self, value * factor)?;
        }
        Some(out)
    }

    /// A bare word from a fixed set, e.g. a motion or an observer mode.
    pub fn word(
        &self,
        cx: &mut Cx,
        what: &'static str,
        allowed: &[&'static str],
    ) -> Option<&'static str> {
        let ValueKind::Ident(w) = &self.value.kind else {
            self.wrong(
                cx,
                &format!("a {what}"),
                Some(format!("{what}s: {}", allowed.join(", "))),
            );
            return None;
        };
        let found = allowed.iter().find(|a| **a == w.as_str()).copied();
        if found.is_none() {
            cx.err(CheckError::UnknownWord {
                at: self.loc(),
                what,
                word: w.clone(),
                allowed: allowed.to_vec(),
            });
        }
        found
    }

    pub fn string(&self, cx: &mut Cx) -> Option<&'a str> {
        match &self.value.kind {
            ValueKind::String(s) => Some(s),
            _ => {
                self.wrong(
                    cx,
                    "a string",
                    Some("write it in double quotes: \"...\"".into()),
                );
                None
            }
        }
    }

    /// A bare name (a kind, a tag): any identifier.
    pub fn ident(&self, cx: &mut Cx) -> Option<&'a str> {
        match &self.value.kind {
            ValueKind::Ident(s) => Some(s),
            _ => {
                self.wrong(cx, "a name", None);
                None
            }
        }
    }

    /// A reference to a declaration of `kind`, as `(index, name)`.
    pub fn reference(&self, cx: &mut Cx, kind: DeclKind) -> Option<(usize, String)> {
        let ValueKind::Ident(name) = &self.value.kind else {
            self.wrong(cx, &format!("a {} name", kind.keyword()), None);
            return None;
        };
        cx.lookup(kind, name, self.loc()).map(|i| (i, name.clone()))
    }

    /// The elements of a list, or the value itself as a list of one.
    pub fn elements(&self) -> Vec<At<'a>> {
        match &self.value.kind {
            ValueKind::List { items, unit: None } => items.iter().map(|v| self.with(v)).collect(),
            _ => vec![*self],
        }
    }

    pub fn references(&self, cx: &mut Cx, kind: DeclKind) -> Vec<(usize, String)> {
        self.elements()
            .into_iter()
            .filter_map(|e| e.reference(cx, kind))
            .collect()
    }

    /// A unit direction: `+z`, or a vector `[x, y, z]` without unit, normalised.
    pub fn direction(&self, cx: &mut Cx) -> Option<[f64; 3]> {
        if let ValueKind::Direction(d) = &self.value.kind {
            return Some(d.vector());
        }
        if !matches!(self.value.kind, ValueKind::List { .. }) {
            self.wrong(
                cx,
                "a direction",
                Some("write an axis such as `+z`, or a vector `[0, 1, 1]`".into()),
            );
            return None;
        }
        let v = self.vec3(cx, Dimension::None)?;
        // Scale by the largest component first, so huge vectors do not overflow.
        let big = v.iter().fold(0.0f64, |m, c| m.max(c.abs()));
        let v = if big > 0.0 { v.map(|c| c / big) } else { v };
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if n < 1e-12 {
            cx.err(CheckError::WrongValue {
                at: self.loc(),
                expected: "a non-zero vector".into(),
                found: "the zero vector".into(),
                hint: Some("a direction needs a length; it is normalised for you".into()),
            });
            return None;
        }
        Some([v[0] / n, v[1] / n, v[2] / n])
    }

    /// The arguments of a call `callee(...)`, checked against the names it accepts.
    /// Positional arguments are returned in order; named ones by name.
    pub fn call(&self, cx: &mut Cx, allowed: &[&'static str]) -> Option<Call<'a>> {
        let ValueKind::Call { callee, args } = &self.value.kind else {
            return None;
        };
        let mut call = Call {
            at: *self,
            callee: &callee.name,
            positional: vec![],
            named: BTreeMap::new(),
        };
        for Arg { name, value } in args {
            match name {
                None => call.positional.push(self.with(value)),
                Some(n) if !allowed.contains(&n.name.as_str()) => {
                    let at = self.loc_of(n.span);
                    let found = strsim_best(&n.name, allowed);
                    cx.err(CheckError::WrongValue {
                        at,
                        expected: format!("an argument of `{}`", callee.name),
                        found: format!("`{}`", n.name),
                        hint: Some(match found {
                            Some(f) => format!("did you mean `{f}`?"),
                            None => format!("`{}` takes {}", callee.name, allowed.join(", ")),
                        }),
                    });
                }
                Some(n) => {
                    let key = allowed
                        .iter()
                        .find(|a| **a == n.name)
                        .copied()
                        .unwrap_or("");
                    if call
                        .named
                        .insert(
                            key,
                            At {
                                file: self.file,
                                key,
                                value,
                            },
                        )
                        .is_some()
                    {
                        cx.err(CheckError::WrongValue {
                            at: self.loc_of(n.span),
                            expected: "each argument once".into(),
                            found: format!("`{}` again", n.name),
                            hint: None,
                        });
                    }
                }
            }
        }
        Some(call)
    }
}

/// The parts of a call expression, for readers of shapes, effects and selectors.
pub struct Call<'a> {
    pub at: At<'a>,
    pub callee: &'a str,
    pub positional: Vec<At<'a>>,
    pub named: BTreeMap<&'static str, At<'a>>,
}

impl<'a> Call<'a> {
    /// A named argument that must be present.
    pub fn required(&self, cx: &mut Cx, name: &'static str, example: &str) -> Option<At<'a>> {
        let found = self.named.get(name).copied();
        if found.is_none() {
            cx.err(CheckError::WrongValue {
                at: self.at.loc(),
                expected: format!("`{name}:` in `{}(...)`", self.callee),
                found: "no such argument".into(),
                hint: Some(format!("add `{name}: {example}`")),
            });
        }
        found
    }

    /// Exactly `n` positional arguments.
    pub fn positional(&self, cx: &mut Cx, n: usize, example: &str) -> Option<&[At<'a>]> {
        if self.positional.len() != n {
            cx.err(CheckError::WrongValue {
                at: self.at.loc(),
                expected: format!("{n} unnamed argument(s) in `{}(...)`", self.callee),
                found: format!("{}", self.positional.len()),
                hint: Some(format!("write e.g. `{example}`")),
            });
            return None;
        }
        Some(&self.positional)
    }
}

/// The largest magnitude a quantity with a unit may have in its base unit (mm, s, mm/s):
/// sums over a plan's steps and their products with priors stay finite. The same figure
/// as the runtime's limit on the numbers of the files it reads
/// (`dsm_runtime::model::limits::MAX_MAGNITUDE`; the front end does not depend on it).
pub const MAX_MAGNITUDE: f64 = 1e12;

/// The smallest positive magnitude a quantity with a unit may have in its base unit: its
/// inverse (a time from a speed) stays below [`MAX_MAGNITUDE`] times any distance.
pub const MIN_MAGNITUDE: f64 = 1e-9;

fn finite(cx: &mut Cx, at: &At<'_>, v: f64) -> Option<f64> {
    if v.is_finite() {
        Some(v)
    } else {
        at.wrong(
            cx,
            "a finite number",
            Some("the number is too large".into()),
        );
        None
    }
}
