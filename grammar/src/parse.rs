//! Lowering of pest's parse tree into the typed AST, and of pest's errors into `ParseError`.

use crate::ast::*;
use crate::span::Span;
use pest::Parser as _;
use pest::iterators::Pair;
use std::sync::Once;

#[derive(pest_derive::Parser)]
#[grammar = "dsm.pest"]
struct DsmParser;

/// Deeper nesting than this is refused rather than recursed into (no stack overflow on
/// hostile input); real specs nest two or three levels.
const MAX_DEPTH: usize = 48;

/// The first syntax error of a file: where, what was expected, and how to fix it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParseError {
    pub span: Span,
    pub message: String,
    /// What would have been accepted at `span`, in user terms.
    pub expected: Vec<String>,
    pub hint: Option<String>,
}

/// Parses one source text into its syntax tree, or the first syntax error.
pub fn parse(text: &str) -> Result<SourceFile, ParseError> {
    static DETAIL: Once = Once::new();
    DETAIL.call_once(|| pest::set_error_detail(true));
    let mut pairs = DsmParser::parse(Rule::file, text).map_err(|e| lower_error(text, &e))?;
    let file = pairs.next().ok_or_else(|| ParseError {
        span: Span::new(0, 0),
        message: "empty parse".into(),
        expected: vec![],
        hint: None,
    })?;
    let comments = file
        .clone()
        .into_inner()
        .flatten()
        .filter(|p| p.as_rule() == Rule::COMMENT)
        .map(|p| Comment {
            text: p.as_str().trim_end().to_string(),
            span: p.as_span().into(),
        })
        .collect();
    let mut items = Vec::new();
    for pair in children(file) {
        match pair.as_rule() {
            Rule::import => items.push(Item::Import(lower_import(pair)?)),
            Rule::assembly => items.push(Item::Assembly(lower_import(pair)?)),
            Rule::decl => items.push(Item::Decl(lower_decl(pair)?)),
            _ => {}
        }
    }
    Ok(SourceFile { items, comments })
}

/// Children of a pair without comments or end-of-input markers.
fn children(pair: Pair<'_, Rule>) -> impl Iterator<Item = Pair<'_, Rule>> {
    pair.into_inner()
        .filter(|p| !matches!(p.as_rule(), Rule::COMMENT | Rule::EOI))
}

fn lower_import(pair: Pair<'_, Rule>) -> Result<Import, ParseError> {
    let span = pair.as_span().into();
    let s = children(pair).next().ok_or_else(|| internal(span))?;
    Ok(Import {
        path: lower_string(s)?,
        span,
    })
}

fn lower_decl(pair: Pair<'_, Rule>) -> Result<Decl, ParseError> {
    let span: Span = pair.as_span().into();
    let mut it = children(pair);
    let kw = it.next().ok_or_else(|| internal(span))?;
    let kind = DeclKind::from_keyword(kw.as_str()).ok_or_else(|| internal(span))?;
    let name = lower_ident(it.next().ok_or_else(|| internal(span))?);
    let props = it.map(|p| lower_property(p, 0)).collect::<Result<_, _>>()?;
    Ok(Decl {
        kind,
        kind_span: kw.as_span().into(),
        name,
        props,
        span,
    })
}

fn lower_property(pair: Pair<'_, Rule>, depth: usize) -> Result<Property, ParseError> {
    let span: Span = pair.as_span().into();
    let mut it = children(pair);
    let key = lower_ident(it.next().ok_or_else(|| internal(span))?);
    let value = lower_value(it.next().ok_or_else(|| internal(span))?, depth + 1)?;
    Ok(Property { key, value, span })
}

fn lower_ident(pair: Pair<'_, Rule>) -> Ident {
    Ident {
        name: pair.as_str().to_string(),
        span: pair.as_span().into(),
    }
}

fn lower_string(pair: Pair<'_, Rule>) -> Result<StringLit, ParseError> {
    let span = pair.as_span().into();
    let body = children(pair).next();
    let start = body.as_ref().map_or(0, |b| b.as_span().start());
    let text = body.as_ref().map_or("", |b| b.as_str());
    Ok(StringLit {
        value: unescape(text, start)?,
        span,
    })
}

/// The string's value; `start` is the body's offset, to point at a bad escape.
fn unescape(body: &str, start: usize) -> Result<String, ParseError> {
    let mut out = String::with_capacity(body.len());
    let mut chars = body.char_indices();
    while let Some((i, c)) = chars.next() {
        if c != '\\' {
            out.push(c);
            continue;
        }
        match chars.next() {
            Some((_, 'n')) => out.push('\n'),
            Some((_, 't')) => out.push('\t'),
            Some((_, q @ ('"' | '\\'))) => out.push(q),
            Some((j, other)) => {
                return Err(ParseError {
                    span: Span::new(start + i, start + j + other.len_utf8()),
                    message: format!("unknown escape `\\{other}` in a string"),
                    expected: vec![],
                    hint: Some("strings know `\\\"`, `\\\\`, `\\n` and `\\t`".into()),
                });
            }
            None => {}
        }
    }
    Ok(out)
}

fn lower_unit(pair: Option<Pair<'_, Rule>>) -> Option<UnitLit> {
    pair.map(|u| UnitLit {
        text: u.as_str().to_string(),
        span: u.as_span().into(),
    })
}

fn lower_value(pair: Pair<'_, Rule>, depth: usize) -> Result<Value, ParseError> {
    let span: Span = pair.as_span().into();
    if depth > MAX_DEPTH {
        return Err(ParseError {
            span,
            message: format!("values nested more than {MAX_DEPTH} levels deep"),
            expected: vec![],
            hint: Some("flatten the list or call; real specifications nest a few levels".into()),
        });
    }
    let kind = match pair.as_rule() {
        Rule::quantity => {
            let mut it = children(pair);
            let num = it.next().ok_or_else(|| internal(span))?;
            let text = num.as_str().to_string();
            let value = text.parse::<f64>().map_err(|_| ParseError {
                span: num.as_span().into(),
                message: format!("`{text}` is not a number"),
                expected: vec![],
                hint: None,
            })?;
            ValueKind::Number {
                value,
                text,
                unit: lower_unit(it.next()),
            }
        }
        Rule::list_value => {
            let mut it = children(pair);
            let list = it.next().ok_or_else(|| internal(span))?;
            let items = children(list)
                .map(|v| lower_value(v, depth + 1))
                .collect::<Result<_, _>>()?;
            ValueKind::List {
                items,
                unit: lower_unit(it.next()),
            }
        }
        Rule::call => {
            let mut it = children(pair);
            let callee = lower_ident(it.next().ok_or_else(|| internal(span))?);
            let args = it
                .map(|a| lower_arg(a, depth + 1))
                .collect::<Result<_, _>>()?;
            ValueKind::Call { callee, args }
        }
        Rule::direction => {
            ValueKind::Direction(AxisDir::from_name(pair.as_str()).ok_or_else(|| internal(span))?)
        }
        Rule::string => ValueKind::String(lower_string(pair)?.value),
        Rule::ident => ValueKind::Ident(pair.as_str().to_string()),
        _ => return Err(internal(span)),
    };
    Ok(Value { kind, span })
}

fn lower_arg(pair: Pair<'_, Rule>, depth: usize) -> Result<Arg, ParseError> {
    if pair.as_rule() == Rule::named_arg {
        let span = pair.as_span().into();
        let mut it = children(pair);
        let name = lower_ident(it.next().ok_or_else(|| internal(span))?);
        let value = lower_value(it.next().ok_or_else(|| internal(span))?, depth + 1)?;
        Ok(Arg {
            name: Some(name),
            value,
        })
    } else {
        Ok(Arg {
            name: None,
            value: lower_value(pair, depth)?,
        })
    }
}

/// A tree shape the grammar cannot produce; reported, never panicked on.
fn internal(span: Span) -> ParseError {
    ParseError {
        span,
        message: "internal parser error: unexpected tree shape".into(),
        expected: vec![],
        hint: Some("please report this input to the dsm developers".into()),
    }
}

fn lower_error(text: &str, e: &pest::error::Error<Rule>) -> ParseError {
    use pest::error::{ErrorVariant, InputLocation};
    let pos = match e.location {
        InputLocation::Pos(p) => p,
        InputLocation::Span((s, _)) => s,
    };
    if let ErrorVariant::CustomError { message } = &e.variant {
        return ParseError {
            span: Span::new(pos, pos),
            message: message.clone(),
            expected: vec![],
            hint: Some("the input nests too deeply or is too large to parse".into()),
        };
    }
    let mut expected = expected_items(e);
    expected.sort();
    expected.dedup();
    let found = found_at(text, pos);
    let span = Span::new(pos, pos + found.map_or(0, str::len));
    let found_desc = match found {
        None => "end of file".to_string(),
        Some("\"") if unterminated_string(text, pos) => "an unterminated string".to_string(),
        Some(tok) => format!("`{tok}`"),
    };
    let message = if expected.is_empty() {
        format!("unexpected {found_desc}")
    } else {
        format!("expected {}, found {found_desc}", join_or(&expected))
    };
    ParseError {
        hint: hint_for(&expected, found, text, pos),
        span,
        message,
        expected,
    }
}

/// Expected items in user terms: literal tokens from pest's parse attempts, rules by name.
fn expected_items(e: &pest::error::Error<Rule>) -> Vec<String> {
    let mut out = Vec::new();
    if let Some(attempts) = e.parse_attempts() {
        // Ranges (`a..z`) and built-ins print as such; they stand for rules named below.
        for tok in attempts.expected_tokens().iter().map(ToString::to_string) {
            let literal =
                tok != "BUILTIN_RULE" && !(tok.chars().count() == 4 && tok.contains(".."));
            // Single characters that start names, strings and signed values are covered by
            // the rule names below ("a name", "a value") and only clutter the message.
            let covered = ["//", "_", "+", "-", "\""].contains(&tok.as_str());
            if literal && !covered && !tok.trim().is_empty() {
                out.push(format!("`{tok}`"));
            }
        }
        for stack in attempts.call_stacks() {
            out.extend(stack.deepest.get_rule().copied().and_then(rule_name));
        }
    }
    if let pest::error::ErrorVariant::ParsingError { positives, .. } = &e.variant {
        out.extend(positives.iter().copied().filter_map(rule_name));
    }
    // Literal keyword alternatives of `decl_kind` read better as one description.
    if out.iter().any(|s| s == "`product`") {
        out.retain(|s| {
            !DeclKind::ALL
                .iter()
                .any(|k| *s == format!("`{}`", k.keyword()))
        });
        out.push(DECLARATION.to_string());
    }
    let value_like = ["a number", "a string", "a name", "a direction", "`[`"];
    if out
        .iter()
        .filter(|s| value_like.contains(&s.as_str()))
        .count()
        >= 3
    {
        out.retain(|s| !value_like.contains(&s.as_str()));
        out.push("a value".to_string());
    }
    out
}

const DECLARATION: &str =
    "a declaration (`product`, `part`, `tool`, `system`, `observer`, `condition`, `scenario`)";

fn rule_name(r: Rule) -> Option<String> {
    let s = match r {
        Rule::decl_kind | Rule::decl => DECLARATION,
        Rule::import => "`import`",
        Rule::assembly => "`assembly`",
        Rule::ident => "a name",
        Rule::property => "a property (`key: value`)",
        Rule::quantity | Rule::number => "a number",
        Rule::string | Rule::string_body => "a string",
        Rule::direction => "a direction",
        Rule::list | Rule::list_value => "`[`",
        Rule::call | Rule::named_arg => "a value",
        Rule::unit => "a unit",
        Rule::EOI => "end of file",
        _ => return None,
    };
    Some(s.to_string())
}

fn join_or(items: &[String]) -> String {
    match items {
        [] => String::new(),
        [one] => one.clone(),
        [init @ .., last] => format!("{} or {last}", init.join(", ")),
    }
}

/// The token at `pos`: a word, or one character; `None` at the end of the input.
fn found_at(text: &str, pos: usize) -> Option<&str> {
    let rest = text.get(pos..)?;
    let first = rest.chars().next()?;
    let len = if first.is_alphanumeric() || first == '_' {
        rest.find(|c: char| !(c.is_alphanumeric() || c == '_'))
            .unwrap_or(rest.len())
    } else {
        first.len_utf8()
    };
    Some(&rest[..len])
}

fn unterminated_string(text: &str, pos: usize) -> bool {
    let line_end = text[pos..].find('\n').map_or(text.len(), |i| pos + i);
    !text[pos + 1..line_end].contains('"')
}

fn hint_for(expected: &[String], found: Option<&str>, text: &str, pos: usize) -> Option<String> {
    let expects = |s: &str| expected.iter().any(|e| e == s);
    if found == Some("%") {
        return Some("probabilities are plain numbers in [0, 1]: write `0.3`, not `30%`".into());
    }
    if found == Some("\"") && unterminated_string(text, pos) {
        return Some("close the string with `\"` on the same line".into());
    }
    if expects(DECLARATION) {
        if let Some(word) = found.filter(|w| w.chars().all(|c| c.is_alphanumeric() || c == '_')) {
            let near = DeclKind::ALL
                .iter()
                .map(|k| k.keyword())
                .find(|k| edit_distance(k, word) <= 2);
            if let Some(k) = near {
                return Some(format!("did you mean `{k}`?"));
            }
        }
        return Some("a file holds imports and declarations such as `part housing { ... }`".into());
    }
    if found.is_none() && expects("`}`") {
        return Some("a block opened with `{` is not closed: add `}`".into());
    }
    if expects("`:`") {
        return Some("properties are written `key: value`, one per line".into());
    }
    if expects("`{`") {
        return Some("a declaration is a keyword, a name and a block: `part lid { ... }`".into());
    }
    if expects("a value") {
        return Some(
            "a value is a number with its unit (`12 mm`), a string, a name, a direction (`+z`), a list `[...]` or a call such as `box(size: [1, 2, 3] mm)`".into(),
        );
    }
    None
}

/// Levenshtein distance, for keyword suggestions on syntax errors.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur.push(sub.min(prev[j + 1] + 1).min(cur[j] + 1));
        }
        prev = cur;
    }
    prev[b.len()]
}
