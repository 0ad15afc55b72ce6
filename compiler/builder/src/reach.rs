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

use crate::eol::Eol;
use dsm_frontend::model::{Model, Motion, System};
use dsm_geometry::psi::Analysis;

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

    /// A non-destructive tool of the system may take part i (a nut: only by unscrewing).
    fn has_remover(&self, i: usize) -> bool {
        let threaded = self.eol.threaded_on(i).is_some();
        self.tools(i)
            .any(|t| !t.motion.is_destructive() && (!threaded || t.motion == Motion::Unscrew))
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
        (self.has_remover(i) && self.eol.nominally_free(i, present))
            || (self.has_cutter(i) && !self.protected[i] && self.cut_reaches(i, present))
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
                _ => vec![],
            };
            out.push(Link { part: i, obstacle });
            todo.extend(next.into_iter().rev());
        }
        out
    }
}

/// The targets that stay in place on `system` however the plan goes (nominally), each
/// with the chain of parts that holds it.
pub fn unreachable(model: &Model, system: &System, analysis: &Analysis) -> Vec<Unreachable> {
    let Some(product) = &model.product else {
        return vec![];
    };
    let n = model.parts.len();
    let mark = |refs: &mut dyn Iterator<Item = usize>| {
        let mut v = vec![false; n];
        refs.for_each(|i| v[i] = true);
        v
    };
    let reach = Reach {
        model,
        system,
        analysis,
        eol: Eol::new(model, analysis),
        fixed: mark(&mut product.fixed.iter().map(|r| r.index)),
        protected: mark(&mut product.targets.iter().chain(&product.keep).map(|r| r.index)),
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
