//! EOL operators f_c on the nominal relation psi^0 (the paper's Table I), and whether a
//! part is free given the parts present and an assignment of the hidden variables.
//!
//! - `stuck(i)`: psi_ij = 0 for every j, and psi_ji = 0 for every j touching i (a part
//!   rusted or glued to its neighbours holds them as they hold it); `stuck(i, with: j)`
//!   both ways for that pair only.
//! - `loosened(i, add: D)`: psi_ij |= D; `damaged(i, free: D)`: psi_ij = D; `deformed(i,
//!   d_theta, d_phi)`: psi_ij(theta, phi) = psi^0_ij(theta + d_theta, phi + d_phi); each for
//!   every j, or `with: j` only. Directions map to the nearest of the direction set.
//! - `missing(i)`: i is absent: it blocks nothing, and an attempt on it finds nothing.
//!
//! Threads are nominal structure, not conditions: a part `on: P` (a nut on a bolt) holds P
//! in every direction while it is present (psi_P,nut = 0), whatever the unthreaded meshes
//! say; the nut itself keeps its geometric freedom (along P's axis).
//!
//! Several conditions on one pair apply in declaration order.

use dsm_frontend::model::{Effect, Model};
use dsm_geometry::mesh::V3;
use dsm_geometry::psi::{Analysis, Bits};

/// What one condition does to the relations it touches.
enum Op {
    Block,
    Add(Bits),
    Replace(Bits),
    /// psi'(k) = psi(map[k]).
    Remap(Vec<usize>),
}

struct Rule {
    var: usize,
    part: usize,
    with: Option<usize>,
    op: Op,
    missing: bool,
}

/// The conditions of a model, compiled against a direction set.
pub struct Eol<'a> {
    pub analysis: &'a Analysis,
    rules: Vec<Rule>,
    contacts: Vec<Vec<bool>>,
    /// `on[j] = Some(p)`: part j is threaded on part p.
    on: Vec<Option<usize>>,
    /// Per hidden variable: its value where every scenario (and the default) gives it prior
    /// 0 or 1 alike - a constant that never enters a freedom table - else `None`. A
    /// `missing` variable is a constant only when false (a part always absent stays a
    /// variable, as it is found by its attempt).
    constant: Vec<Option<bool>>,
    /// The pull direction by a part's free directions (`Analysis::best_pull_among`): a
    /// search meets the same free sets in many states, and the choice costs a pass over
    /// every pair of free and blocked directions.
    pulls: std::sync::Mutex<std::collections::HashMap<Bits, Option<usize>>>,
}

/// At most this many free sets keep their pull direction (about 300 bytes each).
const MAX_PULLS_KEPT: usize = 1 << 16;

/// Per hidden variable, its value where every scenario's prior (and the default) is 0, or
/// every one is 1.
fn constants(model: &Model) -> Vec<Option<bool>> {
    let mut tables = vec![model.priors(None)];
    tables.extend(model.scenarios.iter().map(|s| model.priors(Some(s))));
    (0..model.conditions.len())
        .map(|v| {
            let all = |x: f64| tables.iter().all(|t| t.get(v) == Some(&x));
            let missing = matches!(model.conditions[v].effect, Effect::Missing { .. });
            if all(0.0) {
                Some(false)
            } else if all(1.0) && !missing {
                Some(true)
            } else {
                None
            }
        })
        .collect()
}

/// A part's freedom as a function of the hidden variables that matter for it.
#[derive(Clone, Debug, PartialEq)]
pub struct FreeTable {
    /// Hidden variable indices, ascending.
    pub vars: Vec<usize>,
    /// Entry k: free when `vars[b]` is true exactly for the set bits b of k.
    pub table: Vec<bool>,
}

impl FreeTable {
    pub fn never(&self) -> bool {
        !self.table.iter().any(|&t| t)
    }
}

/// More variables than this on one part's freedom would make its table huge (2^n rows).
/// They become the case variables of the part's actions, which the runtime caps at
/// `MAX_TABLE_VARS`; the assertion below keeps the two limits ordered.
pub const MAX_VARS_PER_PART: usize = 16;
const _: () = assert!(MAX_VARS_PER_PART <= dsm_runtime::model::limits::MAX_TABLE_VARS);

fn nearest(a: &Analysis, v: &V3) -> usize {
    (0..a.directions.len())
        .max_by(|&x, &y| {
            a.directions
                .get(x)
                .dot(v)
                .total_cmp(&a.directions.get(y).dot(v))
                .then(y.cmp(&x))
        })
        .unwrap_or(0)
}

fn bits_of(a: &Analysis, dirs: &[[f64; 3]]) -> Bits {
    let mut b = Bits::new(a.directions.len(), false);
    for d in dirs {
        b.set(nearest(a, &V3::from(*d)), true);
    }
    b
}

fn rotated(a: &Analysis, d_theta: f64, d_phi: f64) -> Vec<usize> {
    (0..a.directions.len())
        .map(|k| {
            let (t, p) = a.directions.spherical(k);
            let (t, p) = ((t + d_theta).to_radians(), (p + d_phi).to_radians());
            nearest(a, &V3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos()))
        })
        .collect()
}

impl<'a> Eol<'a> {
    pub fn new(model: &Model, analysis: &'a Analysis) -> Eol<'a> {
        let n = analysis.len();
        let mut contacts = vec![vec![false; n]; n];
        for &(i, j) in &analysis.contacts {
            contacts[i][j] = true;
            contacts[j][i] = true;
        }
        let rules = model
            .conditions
            .iter()
            .enumerate()
            .map(|(var, c)| {
                let (part, with, op, missing) = match &c.effect {
                    Effect::Stuck { part, with } => {
                        (part.index, with.as_ref().map(|w| w.index), Op::Block, false)
                    }
                    Effect::Loosened { part, with, add } => (
                        part.index,
                        with.as_ref().map(|w| w.index),
                        Op::Add(bits_of(analysis, add)),
                        false,
                    ),
                    Effect::Damaged { part, with, free } => (
                        part.index,
                        with.as_ref().map(|w| w.index),
                        Op::Replace(bits_of(analysis, free)),
                        false,
                    ),
                    Effect::Deformed {
                        part,
                        with,
                        d_theta_deg,
                        d_phi_deg,
                    } => (
                        part.index,
                        with.as_ref().map(|w| w.index),
                        Op::Remap(rotated(analysis, *d_theta_deg, *d_phi_deg)),
                        false,
                    ),
                    Effect::Missing { part } => (part.index, None, Op::Block, true),
                };
                Rule {
                    var,
                    part,
                    with,
                    op,
                    missing,
                }
            })
            .collect();
        let on = (0..n)
            .map(|i| {
                model
                    .parts
                    .get(i)
                    .and_then(|p| p.on.as_ref())
                    .map(|r| r.index)
            })
            .collect();
        Eol {
            analysis,
            rules,
            contacts,
            on,
            constant: constants(model),
            pulls: Default::default(),
        }
    }

    /// The part `i` is threaded on (`on:`), if any.
    pub fn threaded_on(&self, i: usize) -> Option<usize> {
        self.on.get(i).copied().flatten()
    }

    /// Whether part `i` can leave in the nominal product (no condition holds): free in
    /// some direction against the parts present, and no nut on it.
    pub fn nominally_free(&self, i: usize, present: &[bool]) -> bool {
        let held = (0..present.len()).any(|j| present[j] && self.holds(j, i));
        !held && self.analysis.removable(i, present).any()
    }

    /// Whether `j` is threaded on `i`, so that i cannot move while j is present.
    fn holds(&self, j: usize, i: usize) -> bool {
        self.threaded_on(j) == Some(i)
    }

    /// The hidden variable saying `part` is missing, if one is declared that some scenario
    /// allows.
    pub fn missing_var(&self, part: usize) -> Option<usize> {
        self.rules
            .iter()
            .find(|r| r.missing && r.part == part)
            .map(|r| r.var)
            .filter(|&v| self.constant[v].is_none())
    }

    /// The assignment every evaluation starts from: constants at their value, the rest false.
    fn fixed_active(&self) -> Vec<bool> {
        self.constant.iter().map(|c| *c == Some(true)).collect()
    }

    /// The parts whose freedom hidden variable `v` can change: the part its condition is on
    /// and, for a stuck part, the parts it then holds (its named partner or every part it
    /// touches). `None` for a `missing` variable, which bears on every part it blocked.
    /// What the on-demand bound asks to know which attempts can reveal a condition.
    pub fn touched_by(&self, v: usize) -> Option<Vec<usize>> {
        let mut out = vec![];
        for r in self.rules.iter().filter(|r| r.var == v) {
            if r.missing {
                return None;
            }
            out.push(r.part);
            if matches!(r.op, Op::Block) {
                match r.with {
                    Some(w) => out.push(w),
                    None => {
                        out.extend((0..self.contacts.len()).filter(|&i| self.contacts[i][r.part]))
                    }
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        Some(out)
    }

    /// Whether some scenario allows variable `v` (a prior above 0 in one of them).
    fn possible(&self, v: usize) -> bool {
        self.constant[v] != Some(false)
    }

    /// Whether a condition some scenario allows can change psi_ij (block it, or change its
    /// directions); a `missing` condition only ever frees, so it does not count.
    pub fn may_change(&self, i: usize, j: usize) -> bool {
        self.rules
            .iter()
            .any(|r| self.possible(r.var) && self.acts_on(r, i, j))
    }

    /// Whether a rule that some scenario allows, other than a block, can change psi_ik.
    fn may_widen(&self, i: usize, k: usize) -> bool {
        self.rules.iter().any(|r| {
            self.possible(r.var)
                && !r.missing
                && !matches!(r.op, Op::Block)
                && self.acts_on(r, i, k)
        })
    }

    /// The most of psi_ik any assignment can leave with k present (a block only takes
    /// directions away): all where another condition may widen it, else the nominal
    /// relation (none under a nut).
    fn widest_present(&self, i: usize, k: usize) -> Bits {
        if self.may_widen(i, k) {
            Bits::new(self.analysis.directions.len(), true)
        } else if self.holds(k, i) {
            Bits::new(self.analysis.directions.len(), false)
        } else {
            self.analysis.pair(i, k).clone()
        }
    }

    /// Whether rule `r`, acting on psi_ij, can change whether i is free with `others`
    /// present: a block of psi_ij cannot where, in every assignment, j present already
    /// blocks every direction the others may leave open (a stuck screw under its own head
    /// does not hold the cover more than the screw does); other rules always can.
    fn can_matter(&self, r: &Rule, i: usize, j: usize, others: &[usize]) -> bool {
        if !matches!(r.op, Op::Block) {
            return true;
        }
        let mut open = self.widest_present(i, j);
        for &k in others.iter().filter(|&&k| k != j) {
            if !open.any() {
                break;
            }
            if self.missing_var(k).is_none() {
                open.and(&self.widest_present(i, k));
            }
        }
        open.any()
    }

    /// Whether rule r changes psi_ij.
    fn acts_on(&self, r: &Rule, i: usize, j: usize) -> bool {
        if r.missing {
            return false;
        }
        let direct = r.part == i && r.with.is_none_or(|w| w == j);
        // A stuck part holds its neighbours (or its named partner) as they hold it.
        let reverse = matches!(r.op, Op::Block)
            && r.part == j
            && r.with.map_or(self.contacts[i][j], |w| w == i);
        direct || reverse
    }

    /// psi_ij under the active rules.
    fn relation(&self, i: usize, j: usize, active: &[bool]) -> Bits {
        if self.holds(j, i) {
            return Bits::new(self.analysis.directions.len(), false);
        }
        let mut b = self.analysis.pair(i, j).clone();
        for r in self
            .rules
            .iter()
            .filter(|r| active[r.var] && self.acts_on(r, i, j))
        {
            let reverse = r.part != i;
            b = match (&r.op, reverse) {
                (Op::Block, _) => Bits::new(self.analysis.directions.len(), false),
                (Op::Add(add), false) => {
                    let mut x = b.clone();
                    x.0.iter_mut().zip(&add.0).for_each(|(w, a)| *w |= a);
                    x
                }
                (Op::Replace(free), false) => free.clone(),
                (Op::Remap(map), false) => {
                    let mut x = Bits::new(map.len(), false);
                    for (k, &m) in map.iter().enumerate() {
                        x.set(k, b.get(m));
                    }
                    x
                }
                (_, true) => b,
            };
        }
        b
    }

    /// Whether part `i` can leave, as a truth table over the hidden variables that matter,
    /// given which parts are `present` (i's own `missing` variable is not included).
    pub fn free_table(&self, i: usize, present: &[bool]) -> Result<FreeTable, usize> {
        let n = self.analysis.len();
        let full = Bits::new(self.analysis.directions.len(), true);
        let others: Vec<usize> = (0..n).filter(|&j| j != i && present[j]).collect();
        let mut vars: Vec<usize> = self
            .rules
            .iter()
            .filter(|r| {
                if r.missing {
                    r.part != i
                        && present[r.part]
                        && (*self.analysis.pair(i, r.part) != full || self.holds(r.part, i))
                } else {
                    others
                        .iter()
                        .any(|&j| self.acts_on(r, i, j) && self.can_matter(r, i, j, &others))
                }
            })
            .map(|r| r.var)
            .filter(|&v| self.constant[v].is_none())
            .collect();
        vars.sort_unstable();
        vars.dedup();
        let mut active = self.fixed_active();
        let free_under = |active: &[bool]| {
            let mut free = full.clone();
            for &j in &others {
                let absent = self.missing_var(j).is_some_and(|v| active[v]);
                if !absent {
                    free.and(&self.relation(i, j, active));
                }
            }
            free.any()
        };
        // Conditions that only ever hold parts tighter (stuck) cannot free a part that the
        // nominal geometry blocks: then none of them matters, however many there are.
        let only_blocking = vars.iter().all(|&v| {
            self.rules
                .iter()
                .filter(|r| r.var == v)
                .all(|r| !r.missing && matches!(r.op, Op::Block))
        });
        if only_blocking && !free_under(&active) {
            return Ok(FreeTable {
                vars: vec![],
                table: vec![false],
            });
        }
        if vars.len() > MAX_VARS_PER_PART {
            return Err(vars.len());
        }
        let table = (0..1usize << vars.len())
            .map(|k| {
                for (b, &v) in vars.iter().enumerate() {
                    active[v] = k >> b & 1 == 1;
                }
                free_under(&active)
            })
            .collect();
        Ok(FreeTable { vars, table })
    }

    /// `Analysis::best_pull`, kept by the part's free directions.
    fn best_pull(&self, i: usize, present: &[bool]) -> Option<usize> {
        let free = self.analysis.removable(i, present);
        let kept = self.pulls.lock().ok().and_then(|m| m.get(&free).copied());
        if let Some(k) = kept {
            return k;
        }
        let k = self.analysis.best_pull_among(&free);
        if let Ok(mut m) = self.pulls.lock()
            && m.len() < MAX_PULLS_KEPT
        {
            m.insert(free, k);
        }
        k
    }

    /// A free direction of `i` for pulling: under the nominal model when it is free there,
    /// otherwise under the first assignment that frees it.
    pub fn pull_direction(&self, i: usize, present: &[bool], t: &FreeTable) -> Option<usize> {
        // The nominal way, unless a condition that always holds acts on i's relations.
        let always = self.rules.iter().any(|r| {
            self.constant[r.var] == Some(true)
                && (0..present.len()).any(|j| j != i && present[j] && self.acts_on(r, i, j))
        });
        if let Some(k) = self.best_pull(i, present).filter(|_| !always) {
            return Some(k);
        }
        let k = t.table.iter().position(|&f| f)?;
        let mut active = self.fixed_active();
        for (b, &v) in t.vars.iter().enumerate() {
            active[v] = k >> b & 1 == 1;
        }
        let mut free = Bits::new(self.analysis.directions.len(), true);
        for j in (0..self.analysis.len()).filter(|&j| j != i && present[j]) {
            if !self.missing_var(j).is_some_and(|v| active[v]) {
                free.and(&self.relation(i, j, &active));
            }
        }
        free.ones().next()
    }
}
