//! Checks that need the whole resolved product, decidable before any geometry.

use crate::error::CheckError;
use crate::model::*;
use crate::source::Loc;
use crate::values::Cx;
use dsm_grammar::Span;
use dsm_grammar::ast::{Decl, DeclKind};
use std::collections::BTreeMap;

type ByKind<'a> = BTreeMap<DeclKind, Vec<(crate::source::FileId, &'a Decl)>>;

pub fn whole_product(cx: &mut Cx, model: &Model, decls: &ByKind<'_>) {
    let loc = |kind: DeclKind, i: usize| -> Option<Loc> {
        let (file, d) = decls.get(&kind)?.get(i)?;
        Some(Loc {
            file: *file,
            span: d.name.span,
        })
    };
    match &model.product {
        None => {
            if let Some(at) = loc(DeclKind::Part, 0) {
                cx.err(CheckError::NoProduct { at });
            }
            return;
        }
        Some(_) if model.parts.is_empty() => {
            if let Some(at) = loc(DeclKind::Product, 0) {
                cx.err(CheckError::NoParts { at });
            }
            return;
        }
        Some(_) => {}
    }
    // Shared cells carry tools a product does not need: only the product's own cell counts.
    let in_scope = |i: usize| match model.product.as_ref().and_then(|p| p.system.as_ref()) {
        Some(s) => model.systems[s.index].tools.iter().any(|t| t.index == i),
        None => true,
    };
    for (i, tool) in model.tools.iter().enumerate().filter(|(i, _)| in_scope(*i)) {
        let matches = model
            .parts
            .iter()
            .enumerate()
            .any(|(pi, p)| tool.separates_part(pi, p));
        if !matches {
            if let Some(at) = separates_loc(decls, i) {
                cx.err(CheckError::ToolSeparatesNothing {
                    at,
                    tool: tool.name.clone(),
                });
            }
        }
    }
    thread_cycles(cx, model);
    if let Some(product) = model.product.as_ref().filter(|p| p.fixed.is_empty()) {
        if model.parts.len() > 1 {
            cx.err(CheckError::NoFixedPart {
                at: Some(product.at),
                likely: likely_base(model),
                by_contacts: false,
            });
        }
    }
    if let Some(product) = &model.product {
        for (ti, target) in product.targets.iter().enumerate() {
            if let Some(reason) = unreachable(model, product, target) {
                let at = target_loc(decls, ti).or_else(|| loc(DeclKind::Product, 0));
                if let Some(at) = at {
                    cx.err(CheckError::UnreachableTarget {
                        at,
                        part: target.name.clone(),
                        reason,
                    });
                }
            }
        }
    }
}

/// Why `target` can never be removed intact, if that is decidable from names alone:
/// no non-destructive tool of any usable system separates it, or it is certainly missing.
fn unreachable(model: &Model, product: &Product, target: &PartRef) -> Option<String> {
    let part = &model.parts[target.index];
    let certainly_missing = model.conditions.iter().any(|c| {
        matches!(&c.effect, Effect::Missing { part } if part.index == target.index)
            && c.prior >= 1.0
    });
    if certainly_missing {
        return Some("a condition declares it missing with prior 1".into());
    }
    let systems: Vec<&System> = match &product.system {
        Some(s) => vec![&model.systems[s.index]],
        None => model.systems.iter().collect(),
    };
    let tools: Vec<&Tool> = if systems.is_empty() {
        model.tools.iter().collect()
    } else {
        systems
            .iter()
            .flat_map(|s| s.tools.iter().map(|t| &model.tools[t.index]))
            .collect()
    };
    let can = tools
        .iter()
        .any(|t| !t.motion.is_destructive() && t.separates_part(target.index, part));
    if can {
        return None;
    }
    let scope = match &product.system {
        Some(s) => format!("system `{}`", s.name),
        None if systems.is_empty() => "the declared tools".to_string(),
        None => "any system".to_string(),
    };
    Some(format!("no non-destructive tool of {scope} separates it"))
}

fn separates_loc(decls: &ByKind<'_>, tool: usize) -> Option<Loc> {
    let (file, d) = decls.get(&DeclKind::Tool)?.get(tool)?;
    let span = d.prop("separates").map_or(d.name.span, |p| p.value.span);
    Some(Loc { file: *file, span })
}

fn target_loc(decls: &ByKind<'_>, i: usize) -> Option<Loc> {
    let (file, d) = decls.get(&DeclKind::Product)?.first()?;
    let prop = d.prop("targets")?;
    let span = match &prop.value.kind {
        dsm_grammar::ast::ValueKind::List { items, .. } => items.get(i).map(|v| v.span),
        _ => Some(prop.value.span),
    };
    Some(Loc {
        file: *file,
        span: span.unwrap_or(Span::default()),
    })
}

/// Kinds that name the part a cell clamps, most telling first.
const BASE_KINDS: [&str; 6] = ["base", "housing", "body", "frame", "chassis", "plate"];

/// The part that is most likely the base, from its kind alone (before geometry; the
/// compile stage names the part with the most contacts instead).
fn likely_base(model: &Model) -> Option<String> {
    BASE_KINDS.iter().find_map(|k| {
        model
            .parts
            .iter()
            .find(|p| p.kind.as_deref() == Some(*k))
            .map(|p| p.name.clone())
    })
}

/// `on:` chains must end: a nut on a bolt on a nut on the same bolt holds nothing up. Each
/// circle is reported once, at the part of it declared first.
fn thread_cycles(cx: &mut Cx, model: &Model) {
    let on = |i: usize| model.parts[i].on.as_ref().map(|r| r.index);
    let mut reported = vec![false; model.parts.len()];
    for start in 0..model.parts.len() {
        let mut path = vec![start];
        let mut at = on(start);
        while let Some(next) = at {
            if next == start {
                if !path.iter().any(|&p| reported[p]) && path.iter().all(|&p| p >= start) {
                    path.iter().for_each(|&p| reported[p] = true);
                    if let Some(loc) = model.parts[start].on_at {
                        cx.err(CheckError::ThreadCycle {
                            at: loc,
                            parts: path.iter().map(|&p| model.parts[p].name.clone()).collect(),
                        });
                    }
                }
                break;
            }
            // A chain into a circle that does not pass through `start`: reported there.
            if path.contains(&next) || path.len() > model.parts.len() {
                break;
            }
            path.push(next);
            at = on(next);
        }
    }
}
