//! The typed syntax tree of one `.dsm` file. Purely syntactic: names are unresolved and
//! property keys unchecked; the compiler gives them meaning.

use crate::span::Span;
use serde::Serialize;

/// One parsed source file, with its comments kept aside for the formatter.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SourceFile {
    pub items: Vec<Item>,
    #[serde(skip)]
    pub comments: Vec<Comment>,
}

/// A `// ...` line comment; `text` excludes the slashes' line ending.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comment {
    pub text: String,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Item {
    Import(Import),
    /// `assembly "motor.step"`: the STEP file's instances are parts of the product.
    Assembly(Import),
    Decl(Decl),
}

impl Item {
    pub fn span(&self) -> Span {
        match self {
            Item::Import(i) | Item::Assembly(i) => i.span,
            Item::Decl(d) => d.span,
        }
    }
}

/// `import "cells.dsm"`: declarations of another file join this one's namespace.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Import {
    pub path: StringLit,
    pub span: Span,
}

/// `part housing { ... }` and its siblings: a keyword, a name and a block of properties.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Decl {
    pub kind: DeclKind,
    pub kind_span: Span,
    pub name: Ident,
    pub props: Vec<Property>,
    pub span: Span,
}

impl Decl {
    /// The first property with this key.
    pub fn prop(&self, key: &str) -> Option<&Property> {
        self.props.iter().find(|p| p.key.name == key)
    }
}

/// The kinds of top-level declarations; each has its own namespace.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DeclKind {
    Product,
    Part,
    Tool,
    System,
    Observer,
    Condition,
    Scenario,
}

impl DeclKind {
    pub const ALL: [DeclKind; 7] = [
        DeclKind::Product,
        DeclKind::Part,
        DeclKind::Tool,
        DeclKind::System,
        DeclKind::Observer,
        DeclKind::Condition,
        DeclKind::Scenario,
    ];

    pub fn keyword(self) -> &'static str {
        match self {
            DeclKind::Product => "product",
            DeclKind::Part => "part",
            DeclKind::Tool => "tool",
            DeclKind::System => "system",
            DeclKind::Observer => "observer",
            DeclKind::Condition => "condition",
            DeclKind::Scenario => "scenario",
        }
    }

    pub fn from_keyword(s: &str) -> Option<DeclKind> {
        DeclKind::ALL.into_iter().find(|k| k.keyword() == s)
    }
}

/// `key: value` inside a declaration's block.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Property {
    pub key: Ident,
    pub value: Value,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Ident {
    pub name: String,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct StringLit {
    /// The unescaped contents.
    pub value: String,
    pub span: Span,
}

/// A unit as written after a number or list, e.g. `mm`, `mm/s`; checked by the compiler.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct UnitLit {
    pub text: String,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Value {
    pub kind: ValueKind,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum ValueKind {
    /// `12.5 mm`; `text` is kept so formatting never rewrites a number.
    Number {
        value: f64,
        text: String,
        unit: Option<UnitLit>,
    },
    String(String),
    /// A bare name: a reference or an enumerated word such as `pull`.
    Ident(String),
    /// `+x`, `-z`, ...
    Direction(AxisDir),
    /// `[1, 2, 3] mm`: the unit applies to every element.
    List {
        items: Vec<Value>,
        unit: Option<UnitLit>,
    },
    /// `box(size: [1, 2, 3] mm)`, `stuck(screw1)`, `kind(screw)`.
    Call {
        callee: Ident,
        args: Vec<Arg>,
    },
}

/// A call argument, positional or `name: value`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Arg {
    pub name: Option<Ident>,
    pub value: Value,
}

/// One of the six signed axis directions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum AxisDir {
    PosX,
    NegX,
    PosY,
    NegY,
    PosZ,
    NegZ,
}

impl AxisDir {
    pub fn name(self) -> &'static str {
        match self {
            AxisDir::PosX => "+x",
            AxisDir::NegX => "-x",
            AxisDir::PosY => "+y",
            AxisDir::NegY => "-y",
            AxisDir::PosZ => "+z",
            AxisDir::NegZ => "-z",
        }
    }

    pub fn from_name(s: &str) -> Option<AxisDir> {
        Some(match s {
            "+x" => AxisDir::PosX,
            "-x" => AxisDir::NegX,
            "+y" => AxisDir::PosY,
            "-y" => AxisDir::NegY,
            "+z" => AxisDir::PosZ,
            "-z" => AxisDir::NegZ,
            _ => return None,
        })
    }

    pub fn vector(self) -> [f64; 3] {
        match self {
            AxisDir::PosX => [1.0, 0.0, 0.0],
            AxisDir::NegX => [-1.0, 0.0, 0.0],
            AxisDir::PosY => [0.0, 1.0, 0.0],
            AxisDir::NegY => [0.0, -1.0, 0.0],
            AxisDir::PosZ => [0.0, 0.0, 1.0],
            AxisDir::NegZ => [0.0, 0.0, -1.0],
        }
    }
}
