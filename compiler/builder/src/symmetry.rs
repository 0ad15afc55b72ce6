//! Interchangeable parts ("twins": the N identical screws of a lid). With symmetry on, the
//! builder keeps one state for every order in which twins come out: within a class, the
//! destroyed members come first, then the removed ones, then those present, and outcomes
//! rename members to keep it so (`Relabel`). Candidates are found from the spec (same kind,
//! value, tools, conditions, mesh size); the builder then verifies, state by state, that
//! swapping twins maps the actions onto each other, and drops a class that fails.

use dsm_frontend::model::{Effect, Model, System};
use dsm_geometry::psi::Solid;
use dsm_runtime::model::graph::Relabel;
use std::collections::BTreeMap;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Symmetry {
    /// Classes of twins, each ascending, at least two members.
    pub classes: Vec<Vec<usize>>,
    /// Per twin: its hidden variables, ordered by condition kind, so that twins' variables
    /// correspond position by position.
    pub vars: BTreeMap<usize, Vec<usize>>,
}

/// What must agree for two parts to be candidates.
fn signature(model: &Model, system: &System, solids: &[Solid], i: usize) -> Option<String> {
    let part = &model.parts[i];
    let product = model.product.as_ref();
    if product.is_some_and(|p| {
        p.targets
            .iter()
            .chain(&p.keep)
            .chain(&p.fixed)
            .any(|r| r.index == i)
    }) {
        return None;
    }
    let mut conditions = vec![];
    for c in &model.conditions {
        let (on_i, with_i) = match &c.effect {
            Effect::Stuck { part, with }
            | Effect::Loosened { part, with, .. }
            | Effect::Deformed { part, with, .. }
            | Effect::Damaged { part, with, .. } => (
                part.index == i,
                with.as_ref().is_some_and(|w| w.index == i) || (part.index == i && with.is_some()),
            ),
            Effect::Missing { part } => (part.index == i, false),
        };
        if with_i {
            return None; // pair conditions tie a part to one partner: not interchangeable
        }
        if on_i {
            conditions.push(match &c.effect {
                Effect::Stuck { .. } => "stuck".to_string(),
                Effect::Loosened { add, .. } => format!("loosened {add:?}"),
                Effect::Deformed {
                    d_theta_deg,
                    d_phi_deg,
                    ..
                } => format!("deformed {d_theta_deg} {d_phi_deg}"),
                Effect::Damaged { free, .. } => format!("damaged {free:?}"),
                Effect::Missing { .. } => "missing".to_string(),
            });
        }
    }
    conditions.sort();
    // Which start inspections read it.
    let inspected: Vec<bool> = system
        .observers
        .iter()
        .map(|o| &model.observers[o.index])
        .map(|o| {
            o.mode == dsm_frontend::model::ObserverMode::DirectState
                && o.parts.iter().any(|s| s.matches(i, part))
        })
        .collect();
    conditions.push(format!("inspected {inspected:?}"));
    let tools: Vec<bool> = system
        .tools
        .iter()
        .map(|t| model.tools[t.index].separates_part(i, part))
        .collect();
    let mesh = &solids.get(i)?.mesh;
    let (lo, hi) = mesh.aabb();
    let mut extent = [(hi - lo).x, (hi - lo).y, (hi - lo).z];
    extent.sort_by(f64::total_cmp);
    Some(format!(
        "{:?}|{:?}|{}|{:?}|{:?}|{}|{:.4?}",
        part.kind,
        part.tags,
        part.value_s,
        conditions,
        tools,
        mesh.triangles.len(),
        extent
    ))
}

impl Symmetry {
    pub fn none() -> Symmetry {
        Symmetry::default()
    }

    /// Candidate classes from the spec and the meshes (verified while building).
    pub fn candidates(model: &Model, system: &System, solids: &[Solid]) -> Symmetry {
        let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
        for i in 0..model.parts.len() {
            if let Some(s) = signature(model, system, solids, i) {
                groups.entry(s).or_default().push(i);
            }
        }
        let mut classes: Vec<Vec<usize>> = groups.into_values().filter(|c| c.len() > 1).collect();
        classes.sort();
        let mut s = Symmetry {
            classes,
            vars: BTreeMap::new(),
        };
        s.index_vars(model);
        s
    }

    fn index_vars(&mut self, model: &Model) {
        self.vars.clear();
        for &p in self.classes.iter().flatten() {
            let mut vs: Vec<usize> = (0..model.conditions.len())
                .filter(|&v| model.conditions[v].effect.part().index == p)
                .collect();
            vs.sort_by(|&a, &b| {
                model.conditions[a]
                    .effect
                    .kind()
                    .name()
                    .cmp(model.conditions[b].effect.kind().name())
                    .then(a.cmp(&b))
            });
            self.vars.insert(p, vs);
        }
    }

    /// The same without class `c` (it failed verification).
    pub fn without(&self, c: usize, model: &Model) -> Symmetry {
        let mut s = self.clone();
        s.classes.remove(c);
        s.index_vars(model);
        s
    }

    /// The renaming that brings a state into canonical order: within each class, members
    /// sorted by status (destroyed, removed, present), stable. `map[p]` is p's new label.
    pub fn canonical(&self, removed: &[bool], destroyed: &[bool]) -> Vec<usize> {
        let mut map: Vec<usize> = (0..removed.len()).collect();
        for class in &self.classes {
            let status = |p: usize| match (removed[p], destroyed[p]) {
                (true, true) => 0,
                (true, false) => 1,
                _ => 2,
            };
            let mut sorted = class.clone();
            sorted.sort_by_key(|&p| (status(p), p));
            for (&from, &to) in sorted.iter().zip(class) {
                map[from] = to;
            }
        }
        map
    }

    /// The variable map of a part map (twins' variables follow their parts).
    pub fn var_map(&self, parts: &[usize], n_vars: usize) -> Vec<usize> {
        let mut m: Vec<usize> = (0..n_vars).collect();
        for (p, vs) in &self.vars {
            let to = parts[*p];
            if to != *p {
                for (&v, &w) in vs.iter().zip(&self.vars[&to]) {
                    m[v] = w;
                }
            }
        }
        m
    }

    /// The graph's record of a renaming (moved labels only).
    pub fn relabel(&self, parts: &[usize], n_vars: usize) -> Relabel {
        let vars = self.var_map(parts, n_vars);
        let moved = |m: &[usize]| -> Vec<[usize; 2]> {
            m.iter()
                .enumerate()
                .filter(|(a, b)| a != *b)
                .map(|(a, &b)| [a, b])
                .collect()
        };
        Relabel {
            parts: moved(parts),
            vars: moved(&vars),
        }
    }
}
