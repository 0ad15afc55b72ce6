//! Why a target cannot be reached on a system, in the terms of the product: the chain of
//! parts that stays in the way and, for each, what it lacks - no tool of the system
//! separates it, it is clamped, it is threaded and nothing unscrews it, it is blocked in
//! every direction (by which parts along its least obstructed one), or the destructive
//! tool cannot reach it or may not cut it.
//!
//! The argument is nominal (no EOL condition holding) and optimistic: every part that
//! some tool of the system can take - out along a free direction, or cut when allowed and
//! reachable - is taken, until nothing more comes out. What remains is what no plan on
//! this system can get past; the graph itself (`dsm_runtime::explain`) decides whether a
//! target is reachable, this only says why not.

use crate::clearance::Clearance;
use crate::eol::Eol;
use dsm_frontend::model::{Model, Motion, System};
use dsm_geometry::psi::{Analysis, Solid};
use std::cell::RefCell;

/// What keeps one part in place.
#[derive(Clone, Debug, PartialEq)]
pub enum Obstacle {
    /// The cell clamps it (`fixed`).
    Clamped,
    /// No tool of the system separates it; `elsewhere` lists tools declared elsewhere
    /// that would, each with the systems that have it.
    NoTool {
        elsewhere: Vec<(String, Vec<String>)>,
        /// A destructive tool of the system would take it, but it may not be destroyed
        /// (a target or a part to keep).
        protected: bool,
    },
    /// Threaded on `on` (a nut): only an unscrewing tool takes it, and the system has
    /// none that separates it.
    NeedsUnscrew { on: usize },
    /// Nuts threaded on it hold it in every direction.
    HeldByNuts { nuts: Vec<usize> },
    /// Free to leave, but every tool that would take it declares an envelope (`reach:`)
    /// that parts present stand in: per tool, the direction and the parts in the way.
    OutOfReach { tools: Vec<OutOfReach> },
    /// Blocked in every direction by the parts that remain; along `direction` (the
    /// direction with the fewest clamped parts in the way, then the fewest parts) by `by`. `unreachable_cut`: the
    /// system's destructive tool would take it, but parts not touching it are in the way
    /// of every approach.
    Blocked {
        direction: [f64; 3],
        by: Vec<usize>,
        unreachable_cut: bool,
    },
}

/// A tool that cannot reach a part: along `direction` (the part's way out, the tool's
/// approach axis) its envelope meets the parts `by`.
#[derive(Clone, Debug, PartialEq)]
pub struct OutOfReach {
    pub tool: usize,
    pub part: usize,
    pub direction: [f64; 3],
    pub by: Vec<usize>,
}

/// One link of the chain: a part and what keeps it.
#[derive(Clone, Debug, PartialEq)]
pub struct Link {
    pub part: usize,
    pub obstacle: Obstacle,
}

/// A target that no plan on the system removes intact, and the chain that holds it.
#[derive(Clone, Debug, PartialEq)]
pub struct Unreachable {
    pub target: usize,
    /// The target first, then the parts in the way, each once, depth first.
    pub chain: Vec<Link>,
}

struct Reach<'a> {
    model: &'a Model,
    system: &'a System,
    analysis: &'a Analysis,
    eol: Eol<'a>,
    fixed: Vec<bool>,
    protected: Vec<bool>,
    clearance: Clearance<'a>,
    /// Every tool found out of reach of a part while taking parts out, first time each.
    blocked: RefCell<Vec<OutOfReach>>,
}

impl Reach<'_> {
    fn tools(&self, i: usize) -> impl Iterator<Item = &dsm_frontend::model::Tool> + '_ {
        let part = &self.model.parts[i];
        self.system
            .tools
            .iter()
            .map(|t| &self.model.tools[t.index])
            .filter(move |t| t.separates_part(i, part))
    }

    /// The non-destructive tools of the system that may take part i (a nut: only by
    /// unscrewing), by index.
    fn removers(&self, i: usize) -> Vec<usize> {
        let threaded = self.eol.threaded_on(i).is_some();
        let part = &self.model.parts[i];
        self.system
            .tools
            .iter()
            .map(|t| t.index)
            .filter(|&t| {
                let tool = &self.model.tools[t];
                tool.separates_part(i, part)
                    && !tool.motion.is_destructive()
                    && (!threaded || tool.motion == Motion::Unscrew)
            })
            .collect()
    }

    fn has_remover(&self, i: usize) -> bool {
        !self.removers(i).is_empty()
    }

    /// For a part free to leave nominally: `Ok` when some remover reaches it, else each
    /// remover with the parts in its way (the builder's direction and envelope test).
    fn reach(&self, i: usize, present: &[bool]) -> Result<(), Vec<OutOfReach>> {
        let Some(pull) = self.analysis.best_pull(i, present) else {
            return Ok(());
        };
        let mut out = vec![];
        for t in self.removers(i) {
            let tool = &self.model.tools[t];
            let k = self.clearance.direction(&self.eol, tool, i, present, pull);
            let by = self
                .clearance
                .in_the_way(&self.eol, self.model, t, i, k, present);
            if by.is_empty() {
                return Ok(());
            }
            let d = self.analysis.directions.get(k);
            out.push(OutOfReach {
                tool: t,
                part: i,
                direction: [d.x, d.y, d.z],
                by,
            });
        }
        if out.is_empty() { Ok(()) } else { Err(out) }
    }

    fn has_cutter(&self, i: usize) -> bool {
        self.tools(i).any(|t| t.motion.is_destructive())
    }

    /// Some approach to i passes only through parts touching it (the builder's rule for a
    /// cut).
    fn cut_reaches(&self, i: usize, present: &[bool]) -> bool {
        let a = self.analysis;
        let touching = |j: usize| a.contacts.contains(&(i.min(j), i.max(j)));
        (0..a.directions.len()).any(|k| {
            a.blockers(i, k)
                .into_iter()
                .filter(|&j| present[j])
                .all(touching)
        })
    }

    fn comes_out(&self, i: usize, present: &[bool]) -> bool {
        if self.fixed[i] {
            return false;
        }
        let removed = self.has_remover(i)
            && self.eol.nominally_free(i, present)
            && match self.reach(i, present) {
                Ok(()) => true,
                Err(found) => {
                    let mut seen = self.blocked.borrow_mut();
                    for f in found {
                        if !seen.iter().any(|s| s.tool == f.tool && s.part == f.part) {
                            seen.push(f);
                        }
                    }
                    false
                }
            };
        removed || (self.has_cutter(i) && !self.protected[i] && self.cut_reaches(i, present))
    }

    /// Every part some tool can take, taken until none more comes out: what remains.
    fn remaining(&self) -> Vec<bool> {
        let n = self.model.parts.len();
        let mut present = vec![true; n];
        loop {
            let next = (0..n).find(|&i| present[i] && self.comes_out(i, &present));
            match next {
                Some(i) => present[i] = false,
                None => return present,
            }
        }
    }

    fn obstacle(&self, i: usize, present: &[bool]) -> Obstacle {
        if self.fixed[i] {
            return Obstacle::Clamped;
        }
        let cutter = self.has_cutter(i);
        if !self.has_remover(i) && (!cutter || self.protected[i]) {
            if let Some(on) = self.eol.threaded_on(i) {
                if self.tools(i).next().is_some() {
                    return Obstacle::NeedsUnscrew { on };
                }
            }
            return Obstacle::NoTool {
                elsewhere: self.elsewhere(i),
                protected: cutter && self.protected[i],
            };
        }
        let nuts: Vec<usize> = (0..present.len())
            .filter(|&j| present[j] && self.eol.threaded_on(j) == Some(i))
            .collect();
        if !nuts.is_empty() {
            return Obstacle::HeldByNuts { nuts };
        }
        if self.eol.nominally_free(i, present) {
            if let Err(tools) = self.reach(i, present) {
                return Obstacle::OutOfReach { tools };
            }
        }
        let a = self.analysis;
        let (k, by) = (0..a.directions.len())
            .map(|k| {
                let by: Vec<usize> = a
                    .blockers(i, k)
                    .into_iter()
                    .filter(|&j| present[j])
                    .collect();
                // Clamped parts never move: a way past movable ones is the telling one.
                let clamped = by.iter().filter(|&&j| self.fixed[j]).count();
                (clamped, by.len(), a.directions.origins[k] as u8, k, by)
            })
            .min()
            .map(|(_, _, _, k, by)| (k, by))
            .unwrap_or((0, vec![]));
        let d = a.directions.get(k);
        Obstacle::Blocked {
            direction: [d.x, d.y, d.z],
            by,
            unreachable_cut: cutter && !self.protected[i],
        }
    }

    /// Tools of the model outside this system that would separate part i non-
    /// destructively, with the systems that carry them.
    fn elsewhere(&self, i: usize) -> Vec<(String, Vec<String>)> {
        let part = &self.model.parts[i];
        let mine: Vec<usize> = self.system.tools.iter().map(|t| t.index).collect();
        self.model
            .tools
            .iter()
            .enumerate()
            .filter(|(ti, t)| {
                !mine.contains(ti) && !t.motion.is_destructive() && t.separates_part(i, part)
            })
            .map(|(ti, t)| {
                let systems = self
                    .model
                    .systems
                    .iter()
                    .filter(|s| s.tools.iter().any(|x| x.index == ti))
                    .map(|s| s.name.clone())
                    .collect();
                (t.name.clone(), systems)
            })
            .collect()
    }

    fn chain(&self, target: usize, present: &[bool]) -> Vec<Link> {
        let mut out: Vec<Link> = vec![];
        let mut todo = vec![target];
        while let Some(i) = todo.pop() {
            if out.iter().any(|l| l.part == i) {
                continue;
            }
            let obstacle = self.obstacle(i, present);
            let next: Vec<usize> = match &obstacle {
                Obstacle::HeldByNuts { nuts } => nuts.clone(),
                Obstacle::Blocked { by, .. } => by.clone(),
                Obstacle::OutOfReach { tools } => {
                    let mut by: Vec<usize> = tools.iter().flat_map(|t| t.by.clone()).collect();
                    by.sort_unstable();
                    by.dedup();
                    by
                }
                _ => vec![],
            };
            out.push(Link { part: i, obstacle });
            todo.extend(next.into_iter().rev());
        }
        out
    }
}

fn reach_of<'a>(
    model: &'a Model,
    system: &'a System,
    analysis: &'a Analysis,
    solids: &'a [Solid],
) -> Option<Reach<'a>> {
    let product = model.product.as_ref()?;
    let n = model.parts.len();
    let mark = |refs: &mut dyn Iterator<Item = usize>| {
        let mut v = vec![false; n];
        refs.for_each(|i| v[i] = true);
        v
    };
    Some(Reach {
        model,
        system,
        analysis,
        eol: Eol::new(model, analysis),
        fixed: mark(&mut product.fixed.iter().map(|r| r.index)),
        protected: mark(&mut product.targets.iter().chain(&product.keep).map(|r| r.index)),
        clearance: Clearance::new(solids),
        blocked: RefCell::new(vec![]),
    })
}

/// The targets that stay in place on `system` however the plan goes (nominally), each
/// with the chain of parts that holds it.
pub fn unreachable(
    model: &Model,
    system: &System,
    analysis: &Analysis,
    solids: &[Solid],
) -> Vec<Unreachable> {
    let (Some(product), Some(reach)) = (&model.product, reach_of(model, system, analysis, solids))
    else {
        return vec![];
    };
    let present = reach.remaining();
    product
        .targets
        .iter()
        .map(|t| t.index)
        .filter(|&t| present[t])
        .map(|t| Unreachable {
            target: t,
            chain: reach.chain(t, &present),
        })
        .collect()
}

/// Every tool of the system with an envelope (`reach:`) that cannot reach a part it would
/// take, while the parts come out as far as they can (nominally, as [`unreachable`]
/// argues): the first time each tool meets each part out of reach, in that order.
pub fn out_of_reach(
    model: &Model,
    system: &System,
    analysis: &Analysis,
    solids: &[Solid],
) -> Vec<OutOfReach> {
    if !system
        .tools
        .iter()
        .any(|t| model.tools[t.index].reach.is_some())
    {
        return vec![];
    }
    let Some(reach) = reach_of(model, system, analysis, solids) else {
        return vec![];
    };
    let n = model.parts.len();
    let mut present = vec![true; n];
    loop {
        // Every part is tried each round, so a tool out of reach of a part that stays is
        // found too, not only of the parts that come out.
        let out: Vec<usize> = (0..n)
            .filter(|&i| present[i] && reach.comes_out(i, &present))
            .collect();
        match out.first() {
            Some(&i) => present[i] = false,
            None => break,
        }
    }
    reach.blocked.into_inner()
}

/// `` `driver` cannot reach `screw3` along +z: `housing` is in the way ``.
pub fn describe_out_of_reach(model: &Model, o: &OutOfReach) -> String {
    let names: Vec<String> =
        o.by.iter()
            .map(|&j| format!("`{}`", model.parts[j].name))
            .collect();
    let verb = if names.len() == 1 { "is" } else { "are" };
    format!(
        "`{}` cannot reach `{}` along {}: {} {verb} in the way",
        model.tools[o.tool].name,
        model.parts[o.part].name,
        dsm_runtime::explain::direction_name(o.direction),
        names.join(", ")
    )
}

/// One line per link: `battery: blocked in every direction; along +z by lid`.
pub fn describe(model: &Model, system: &System, u: &Unreachable) -> Vec<String> {
    let name = |i: usize| model.parts[i].name.clone();
    let names = |v: &[usize]| v.iter().map(|&i| name(i)).collect::<Vec<_>>().join(", ");
    u.chain
        .iter()
        .map(|l| -> (String, String) {
            let what = match &l.obstacle {
                Obstacle::Clamped => "clamped in the cell (`fixed`)".to_string(),
                Obstacle::NoTool {
                    elsewhere,
                    protected,
                } => {
                    let kind = model.parts[l.part].kind.as_deref().unwrap_or("no kind");
                    let mut s = format!(
                        "no tool of system `{}` separates it (kind `{kind}`)",
                        system.name
                    );
                    if *protected {
                        s.push_str("; a destructive tool would, but it may not be destroyed");
                    }
                    if !elsewhere.is_empty() {
                        let alts: Vec<String> = elsewhere
                            .iter()
                            .map(|(t, sys)| {
                                if sys.is_empty() {
                                    format!("`{t}` (in no system)")
                                } else {
                                    format!("`{t}` (system {})", sys.join(", "))
                                }
                            })
                            .collect();
                        s.push_str(&format!("; {} would", alts.join(", ")));
                    }
                    s
                }
                Obstacle::NeedsUnscrew { on } => format!(
                    "threaded on {}: only an unscrewing tool takes it, and system `{}` has none for it",
                    name(*on),
                    system.name
                ),
                Obstacle::HeldByNuts { nuts } => format!("held by the nuts on it: {}", names(nuts)),
                Obstacle::OutOfReach { tools } => {
                    let each: Vec<String> = tools
                        .iter()
                        .map(|o| {
                            format!(
                                "`{}` cannot reach it along {} ({} in the way)",
                                model.tools[o.tool].name,
                                dsm_runtime::explain::direction_name(o.direction),
                                names(&o.by)
                            )
                        })
                        .collect();
                    format!("free to leave, but out of reach: {}", each.join("; "))
                }
                Obstacle::Blocked {
                    direction,
                    by,
                    unreachable_cut,
                } => {
                    let mut s = format!(
                        "blocked in every direction; least along {} by {}",
                        dsm_runtime::explain::direction_name(*direction),
                        names(by)
                    );
                    if *unreachable_cut {
                        s.push_str(
                            "; out of reach of the destructive tool (parts not touching it are in the way of every approach)",
                        );
                    }
                    s
                }
            };
            (name(l.part), what)
        })
        .fold(Vec::<(Vec<String>, String)>::new(), |mut acc, (part, what)| {
            // Twins held the same way share a line: `screw1, screw2: no tool ...`.
            match acc.last_mut() {
                Some((parts, w)) if *w == what => parts.push(part),
                _ => acc.push((vec![part], what)),
            }
            acc
        })
        .into_iter()
        .map(|(parts, what)| format!("{}: {what}", parts.join(", ")))
        .collect()
}
