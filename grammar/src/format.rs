//! The canonical layout of a `.dsm` file, for `dsmc fmt`.
//!
//! Canonical means: imports first as written, one blank line between declarations, two-space
//! indentation, one property per line, single spaces around values, and at most one blank
//! line kept where the author left one. Comments are kept: a comment on its own line stays
//! before the line it preceded; a comment at the end of a line stays at its end; a comment
//! inside a multi-line value moves before that property. Formatting never changes meaning:
//! `parse(format(f))` equals `parse(f)` up to spans, and formatting is idempotent.

use crate::ast::*;
use crate::span::Span;

const INDENT: &str = "  ";
const MAX_WIDTH: usize = 100;

/// Formats a parsed file; `text` is the source it was parsed from (for comments and blank lines).
pub fn format(file: &SourceFile, text: &str) -> String {
    let mut f = Formatter {
        text,
        comments: &file.comments,
        next_comment: 0,
        out: String::new(),
        last_end: 0,
    };
    let mut prev: Option<&Item> = None;
    for item in &file.items {
        let blank = match (prev, item) {
            (None, _) => false,
            (Some(Item::Import(_)), Item::Import(_)) => f.blank_before(item.span().start),
            _ => true,
        };
        f.leading(item.span().start, "", blank);
        match item {
            Item::Import(i) => {
                f.out
                    .push_str(&format!("import {}", string_lit(&i.path.value)));
                f.trailing(i.span.end);
            }
            Item::Assembly(i) => {
                f.out
                    .push_str(&format!("assembly {}", string_lit(&i.path.value)));
                f.trailing(i.span.end);
            }
            Item::Decl(d) => f.decl(d),
        }
        prev = Some(item);
    }
    let rest_blank = !file.items.is_empty();
    f.leading(text.len() as u32 + 1, "", rest_blank);
    f.out
}

struct Formatter<'a> {
    text: &'a str,
    comments: &'a [Comment],
    next_comment: usize,
    out: String,
    /// End offset of the last source construct written, for blank-line detection.
    last_end: u32,
}

impl Formatter<'_> {
    /// Writes the comments that start before `pos`, each on its own line, then prepares the
    /// line for the construct at `pos`. `force_blank` demands a blank line before the first.
    fn leading(&mut self, pos: u32, indent: &str, force_blank: bool) {
        let mut first = true;
        while let Some(c) = self.comments.get(self.next_comment) {
            if c.span.start >= pos {
                break;
            }
            let blank = (first && force_blank) || self.blank_before(c.span.start);
            self.newline(blank);
            self.out.push_str(indent);
            self.out.push_str(&c.text);
            self.last_end = c.span.end;
            self.next_comment += 1;
            first = false;
        }
        if pos as usize <= self.text.len() {
            let blank = (first && force_blank) || (!first && self.blank_before(pos));
            let blank = blank || (first && self.blank_before(pos) && !self.out.ends_with('{'));
            self.newline(blank);
            self.out.push_str(indent);
        } else if !self.out.is_empty() {
            self.out.push('\n');
        }
    }

    /// Ends the current line (if any) and adds a blank line if asked.
    fn newline(&mut self, blank: bool) {
        if self.out.is_empty() {
            return;
        }
        self.out.push('\n');
        if blank {
            self.out.push('\n');
        }
    }

    /// Whether the source has an empty line between the last construct and `pos`.
    fn blank_before(&self, pos: u32) -> bool {
        let (a, b) = (self.last_end as usize, pos as usize);
        if a >= b || b > self.text.len() {
            return false;
        }
        self.text[a..b].matches('\n').count() >= 2
    }

    /// Appends the comment that shares the line ending at `end`, if any.
    fn trailing(&mut self, end: u32) {
        self.last_end = end;
        if let Some(c) = self.comments.get(self.next_comment) {
            let between = self.text.get(end as usize..c.span.start as usize);
            if between.is_some_and(|s| !s.contains('\n')) {
                self.out.push(' ');
                self.out.push_str(&c.text);
                self.last_end = c.span.end;
                self.next_comment += 1;
            }
        }
    }

    fn decl(&mut self, d: &Decl) {
        self.out
            .push_str(&format!("{} {} {{", d.kind.keyword(), d.name.name));
        let open = self.text[d.name.span.end as usize..]
            .find('{')
            .map_or(d.name.span.end, |i| d.name.span.end + i as u32 + 1);
        self.trailing(open);
        for p in &d.props {
            self.leading(p.span.start, INDENT, false);
            self.property(p);
        }
        // Comments before the closing brace stay inside the block.
        let close = Span::new(d.span.end as usize - 1, d.span.end as usize);
        let comment_inside = self
            .comments
            .get(self.next_comment)
            .is_some_and(|c| c.span.start < close.start);
        if d.props.is_empty() && !comment_inside && self.out.ends_with('{') {
            self.out.push('}');
            self.trailing(close.end);
            return;
        }
        self.leading(close.start, INDENT, false);
        if self.out.ends_with(INDENT) {
            self.out.truncate(self.out.len() - INDENT.len());
        }
        self.out.push('}');
        self.trailing(close.end);
    }

    fn property(&mut self, p: &Property) {
        // Comments inside the value cannot keep their place; they go before the property.
        let inner: Vec<&Comment> = self.comments[self.next_comment..]
            .iter()
            .take_while(|c| c.span.end <= p.span.end)
            .collect();
        if !inner.is_empty() {
            for c in &inner {
                self.out.push_str(&c.text);
                self.out.push('\n');
                self.out.push_str(INDENT);
            }
            self.next_comment += inner.len();
        }
        let head = format!("{}: ", p.key.name);
        let inline = value(&p.value);
        let width = INDENT.len() + head.len() + inline.len();
        self.out.push_str(&head);
        match &p.value.kind {
            ValueKind::List { items, unit } if width > MAX_WIDTH && !items.is_empty() => {
                self.out.push('[');
                for item in items {
                    self.out.push('\n');
                    self.out.push_str(INDENT);
                    self.out.push_str(INDENT);
                    self.out.push_str(&value(item));
                    self.out.push(',');
                }
                self.out.push('\n');
                self.out.push_str(INDENT);
                self.out.push(']');
                if let Some(u) = unit {
                    self.out.push(' ');
                    self.out.push_str(&u.text);
                }
            }
            _ => self.out.push_str(&inline),
        }
        self.trailing(p.span.end);
    }
}

/// A value on one line, in canonical spelling.
pub fn value(v: &Value) -> String {
    match &v.kind {
        ValueKind::Number { text, unit, .. } => with_unit(text.clone(), unit),
        ValueKind::String(s) => string_lit(s),
        ValueKind::Ident(s) => s.clone(),
        ValueKind::Direction(d) => d.name().to_string(),
        ValueKind::List { items, unit } => {
            let inner: Vec<String> = items.iter().map(value).collect();
            with_unit(format!("[{}]", inner.join(", ")), unit)
        }
        ValueKind::Call { callee, args } => {
            let inner: Vec<String> = args
                .iter()
                .map(|a| match &a.name {
                    Some(n) => format!("{}: {}", n.name, value(&a.value)),
                    None => value(&a.value),
                })
                .collect();
            format!("{}({})", callee.name, inner.join(", "))
        }
    }
}

fn with_unit(mut s: String, unit: &Option<UnitLit>) -> String {
    if let Some(u) = unit {
        s.push(' ');
        s.push_str(&u.text);
    }
    s
}

fn string_lit(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}
