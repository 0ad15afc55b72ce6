//! Semantic highlighting: every token of a parsed file with what it is - keywords,
//! declaration names and the names that refer to them by the kind they name, property
//! keys, strings, numbers and their units, words of the language, calls, comments. Read
//! from the syntax tree, so names are told from words exactly as `resolve` reads them
//! (`kind: lid` is a word, `targets: [lid]` a part), which a TextMate grammar cannot do.

use crate::ide::{Analysis, references_in};
use crate::source::FileId;
use dsm_grammar::Span;
use dsm_grammar::ast::{DeclKind, Item, Value, ValueKind};

/// What a token is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TokenKind {
    /// `import`, `assembly` and the declaration keywords.
    Keyword,
    /// The name of a declaration of this kind, or a reference to one.
    Name(DeclKind),
    /// A property key.
    Property,
    /// A named argument of a call (`size:` in `box(size: ..)`).
    Parameter,
    String,
    Number,
    /// The unit after a number or list (`mm`, `mm/s`).
    Unit,
    /// A word of the language or a free label: `pull`, `any`, `kind: screw`, `+z`.
    Word,
    /// The callee of a call: `stuck`, `kind`, `box`.
    Call,
    Comment,
}

/// One token: where it is (on one line), what it is, and whether it declares its name.
#[derive(Clone, Debug, PartialEq)]
pub struct Token {
    pub span: Span,
    pub kind: TokenKind,
    pub declaration: bool,
}

impl Analysis {
    /// The tokens of `file` in text order, or `None` when it did not parse (the editor
    /// keeps its grammar's colours until it does).
    pub fn semantic_tokens(&self, file: FileId) -> Option<Vec<Token>> {
        let loaded = self.files.iter().find(|l| l.file == file)?;
        let mut out = Tokens(vec![]);
        for c in &loaded.ast.comments {
            // The comment's text is trimmed: a `\r` before the line end is no part of it.
            let end = c.span.start + c.text.len() as u32;
            out.push(
                Span {
                    start: c.span.start,
                    end,
                },
                TokenKind::Comment,
            );
        }
        for item in &loaded.ast.items {
            match item {
                Item::Import(i) | Item::Assembly(i) => {
                    let keyword = if matches!(item, Item::Import(_)) {
                        "import"
                    } else {
                        "assembly"
                    };
                    let end = i.span.start + keyword.len() as u32;
                    out.push(
                        Span {
                            start: i.span.start,
                            end,
                        },
                        TokenKind::Keyword,
                    );
                    out.push(i.path.span, TokenKind::String);
                }
                Item::Decl(d) => {
                    out.push(d.kind_span, TokenKind::Keyword);
                    out.0.push(Token {
                        span: d.name.span,
                        kind: TokenKind::Name(d.kind),
                        declaration: true,
                    });
                    for p in &d.props {
                        // A scenario's keys are the conditions it sets priors of.
                        let key = match d.kind {
                            DeclKind::Scenario => TokenKind::Name(DeclKind::Condition),
                            _ => TokenKind::Property,
                        };
                        out.push(p.key.span, key);
                        let mut names = vec![];
                        references_in(d.kind, &p.key.name, &p.value, &mut |kind, _, span| {
                            names.push((span, kind))
                        });
                        out.value(&p.value, &names);
                    }
                }
            }
        }
        out.0.sort_by_key(|t| (t.span.start, t.span.end));
        Some(out.0)
    }
}

struct Tokens(Vec<Token>);

impl Tokens {
    fn push(&mut self, span: Span, kind: TokenKind) {
        self.0.push(Token {
            span,
            kind,
            declaration: false,
        });
    }

    /// The tokens of a value; `names` are the spans of its identifiers that refer to a
    /// declaration, with the kind they name.
    fn value(&mut self, v: &Value, names: &[(Span, DeclKind)]) {
        match &v.kind {
            ValueKind::Number { text, unit, .. } => {
                let end = v.span.start + text.len() as u32;
                self.push(
                    Span {
                        start: v.span.start,
                        end,
                    },
                    TokenKind::Number,
                );
                if let Some(u) = unit {
                    self.push(u.span, TokenKind::Unit);
                }
            }
            ValueKind::String(_) => self.push(v.span, TokenKind::String),
            ValueKind::Ident(_) => {
                let kind = names
                    .iter()
                    .find(|(s, _)| *s == v.span)
                    .map_or(TokenKind::Word, |(_, k)| TokenKind::Name(*k));
                self.push(v.span, kind);
            }
            ValueKind::Direction(_) => self.push(v.span, TokenKind::Word),
            ValueKind::List { items, unit } => {
                items.iter().for_each(|x| self.value(x, names));
                if let Some(u) = unit {
                    self.push(u.span, TokenKind::Unit);
                }
            }
            ValueKind::Call { callee, args } => {
                self.push(callee.span, TokenKind::Call);
                for a in args {
                    if let Some(n) = &a.name {
                        self.push(n.span, TokenKind::Parameter);
                    }
                    self.value(&a.value, names);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::MemProvider;
    use std::path::Path;

    /// Each token class once, and a word that shares a part's name stays a word.
    #[test]
    fn tokens_tell_names_from_words() {
        let text = "import \"lib.dsm\" // tools\npart lid {\n  kind: lid\n  at: [0, 1] mm\n}\ncondition c {\n  effect: stuck(lid, with: lid)\n}\n";
        let p = MemProvider::default()
            .with("lib.dsm", "")
            .with("a.dsm", text);
        let a = Analysis::new(Path::new("a.dsm"), &p);
        let file = a.file(Path::new("a.dsm")).expect("loaded");
        let shown: Vec<String> = a
            .semantic_tokens(file)
            .expect("parsed")
            .iter()
            .map(|t| {
                let s = &text[t.span.start as usize..t.span.end as usize];
                format!("{s}={:?}{}", t.kind, if t.declaration { "*" } else { "" })
            })
            .collect();
        assert_eq!(
            shown,
            [
                "import=Keyword",
                "\"lib.dsm\"=String",
                "// tools=Comment",
                "part=Keyword",
                "lid=Name(Part)*",
                "kind=Property",
                "lid=Word",
                "at=Property",
                "0=Number",
                "1=Number",
                "mm=Unit",
                "condition=Keyword",
                "c=Name(Condition)*",
                "effect=Property",
                "stuck=Call",
                "lid=Name(Part)",
                "with=Parameter",
                "lid=Name(Part)",
            ]
        );
        let broken = MemProvider::default().with("b.dsm", "part {");
        let a = Analysis::new(Path::new("b.dsm"), &broken);
        let file = a.file(Path::new("b.dsm")).expect("read");
        assert_eq!(a.semantic_tokens(file), None, "no tree, no tokens");
    }
}
