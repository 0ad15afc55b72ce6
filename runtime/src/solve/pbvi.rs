//! Point-based value iteration (Pineau et al. 2003) on a flat POMDP, for models whose
//! observations are noisy: alpha vectors backed up at a growing set of reachable beliefs
//! give a lower bound at the start belief; the fast informed bound (Hauskrecht 2000) gives an
//! upper bound. Both are reported, so a user sees how far from optimal the policy may be.

use super::SolveError;
use crate::pomdp::Pomdp;

#[derive(Clone, Copy, Debug)]
pub struct Config {
    /// Stop when upper - lower falls below this.
    pub epsilon: f64,
    /// Belief-set expansions (each at most doubles the set).
    pub expansions: usize,
    /// Backup sweeps over the belief set per expansion.
    pub sweeps: usize,
    /// Belief backups at most (a work budget, not a wall-clock limit, so that the same
    /// model gives the same policy on any machine).
    pub max_backups: usize,
    /// Beliefs kept at most.
    pub max_beliefs: usize,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            epsilon: 1e-3,
            expansions: 12,
            sweeps: 200,
            max_backups: 20_000,
            max_beliefs: 2000,
        }
    }
}

pub struct PbviPolicy {
    /// Alpha vectors with their actions: value(b) = max alpha . b.
    pub alphas: Vec<(usize, Vec<f64>)>,
    pub lower: f64,
    pub upper: f64,
    pub beliefs: usize,
}

impl PbviPolicy {
    pub fn action(&self, b: &[f64]) -> Option<usize> {
        self.alphas
            .iter()
            .max_by(|x, y| dot(&x.1, b).total_cmp(&dot(&y.1, b)))
            .map(|x| x.0)
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

struct Model<'m> {
    m: &'m Pomdp,
    /// R(s, a) expected immediate rewards, [a][s].
    r: Vec<Vec<f64>>,
    no: usize,
}

impl Model<'_> {
    /// The successor belief after action a and observation o, with P(o | b, a).
    fn update(&self, b: &[f64], a: usize, o: usize) -> (f64, Vec<f64>) {
        let ns = b.len();
        let mut next = vec![0.0; ns];
        for (s, &p) in b.iter().enumerate() {
            if p == 0.0 {
                continue;
            }
            for (&s2, &t) in &self.m.t[a][s] {
                next[s2] += p * t * self.m.o[a][s2][o];
            }
        }
        let total: f64 = next.iter().sum();
        if total > 0.0 {
            next.iter_mut().for_each(|x| *x /= total);
        }
        (total, next)
    }

    /// The point-based backup at belief b: the best new alpha vector and its action.
    fn backup(&self, b: &[f64], alphas: &[(usize, Vec<f64>)]) -> (usize, Vec<f64>) {
        let ns = b.len();
        let gamma = self.m.discount;
        let mut best: Option<(f64, usize, Vec<f64>)> = None;
        for a in 0..self.m.actions.len() {
            let mut vec = self.r[a].clone();
            for o in 0..self.no {
                // g_{a,o}^alpha(s) = sum_s' T(s,a,s') O(a,s',o) alpha(s'); keep the best at b.
                let mut chosen: Option<(f64, Vec<f64>)> = None;
                for (_, alpha) in alphas {
                    let g: Vec<f64> = (0..ns)
                        .map(|s| {
                            self.m.t[a][s]
                                .iter()
                                .map(|(&s2, &t)| t * self.m.o[a][s2][o] * alpha[s2])
                                .sum()
                        })
                        .collect();
                    let v = dot(&g, b);
                    if chosen.as_ref().is_none_or(|(cv, _)| v > *cv) {
                        chosen = Some((v, g));
                    }
                }
                if let Some((_, g)) = chosen {
                    vec.iter_mut().zip(&g).for_each(|(x, y)| *x += gamma * y);
                }
            }
            let v = dot(&vec, b);
            if best.as_ref().is_none_or(|(bv, _, _)| v > *bv + 1e-12) {
                best = Some((v, a, vec));
            }
        }
        best.map(|(_, a, v)| (a, v)).unwrap_or((0, vec![0.0; ns]))
    }

    /// The fast informed bound: an upper bound on the optimal value, per state and action.
    fn fib(&self, iterations: usize) -> Vec<Vec<f64>> {
        let (na, ns) = (self.m.actions.len(), self.m.states.len());
        let gamma = self.m.discount;
        let rmax = self
            .r
            .iter()
            .flatten()
            .fold(f64::NEG_INFINITY, |m, &x| m.max(x));
        let mut q = vec![vec![rmax / (1.0 - gamma); ns]; na];
        for _ in 0..iterations {
            let mut next = self.r.clone();
            let mut change: f64 = 0.0;
            for a in 0..na {
                for s in 0..ns {
                    let mut future = 0.0;
                    for o in 0..self.no {
                        let best = (0..na)
                            .map(|a2| {
                                self.m.t[a][s]
                                    .iter()
                                    .map(|(&s2, &t)| t * self.m.o[a][s2][o] * q[a2][s2])
                                    .sum::<f64>()
                            })
                            .fold(f64::NEG_INFINITY, f64::max);
                        future += best;
                    }
                    next[a][s] += gamma * future;
                    change = change.max((next[a][s] - q[a][s]).abs());
                }
            }
            q = next;
            if change < 1e-9 {
                break;
            }
        }
        q
    }
}

/// Solves `m` from its start belief. The lower bound is the policy's value (its alpha
/// vectors are achievable); the upper bound the fast informed bound.
pub fn solve(m: &Pomdp, cfg: Config) -> Result<PbviPolicy, SolveError> {
    if m.discount.is_nan() || m.discount >= 1.0 {
        return Err(SolveError::Discount(m.discount));
    }
    super::sarsop::tabulable(m.actions.len(), m.states.len())?;
    let mut backups = 0usize;
    let (na, ns) = (m.actions.len(), m.states.len());
    let no = m.observations.len().max(1);
    let r: Vec<Vec<f64>> = (0..na)
        .map(|a| (0..ns).map(|s| m.reward(a, s)).collect())
        .collect();
    let model = Model { m, r, no };
    let rmin = model
        .r
        .iter()
        .flatten()
        .fold(f64::INFINITY, |x, &y| x.min(y));
    // Start from the blind policies ("always do a"), evaluated from below: valid lower
    // bounds, and tight for an action like giving up.
    let mut alphas: Vec<(usize, Vec<f64>)> = (0..na)
        .map(|a| {
            let mut v = vec![rmin / (1.0 - m.discount); ns];
            for _ in 0..500 {
                v = (0..ns)
                    .map(|s| {
                        model.r[a][s]
                            + m.discount * m.t[a][s].iter().map(|(&s2, &t)| t * v[s2]).sum::<f64>()
                    })
                    .collect();
            }
            (a, v)
        })
        .collect();
    let mut beliefs = vec![m.start.clone()];
    let fib = model.fib(10_000);
    let upper = (0..na)
        .map(|a| dot(&fib[a], &m.start))
        .fold(f64::NEG_INFINITY, f64::max);
    let lower_at = |alphas: &[(usize, Vec<f64>)]| {
        alphas
            .iter()
            .map(|a| dot(&a.1, &m.start))
            .fold(f64::NEG_INFINITY, f64::max)
    };
    'outer: for _ in 0..=cfg.expansions {
        for _ in 0..cfg.sweeps {
            let fresh: Vec<(usize, Vec<f64>)> =
                beliefs.iter().map(|b| model.backup(b, &alphas)).collect();
            backups += beliefs.len();
            let mut merged = fresh;
            merged.sort_by(|x, y| {
                x.1.partial_cmp(&y.1)
                    .unwrap_or(std::cmp::Ordering::Equal)
                    .then(x.0.cmp(&y.0))
            });
            merged.dedup_by(|x, y| x.1 == y.1);
            // Converged on this belief set when no belief's value moves any more.
            let value = |set: &[(usize, Vec<f64>)], b: &[f64]| {
                set.iter()
                    .map(|a| dot(&a.1, b))
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            let residual = beliefs
                .iter()
                .map(|b| (value(&merged, b) - value(&alphas, b)).abs())
                .fold(0.0, f64::max);
            alphas = merged;
            if upper - lower_at(&alphas) < cfg.epsilon || backups >= cfg.max_backups {
                break 'outer;
            }
            if residual < 1e-9 {
                break;
            }
        }
        // Expand: for each belief, the successor farthest (L1) from the set.
        if beliefs.len() >= cfg.max_beliefs {
            continue;
        }
        let mut added = vec![];
        for b in &beliefs {
            let mut far: Option<(f64, Vec<f64>)> = None;
            for a in 0..na {
                for o in 0..no {
                    let (p, nb) = model.update(b, a, o);
                    if p <= 0.0 {
                        continue;
                    }
                    let d = beliefs
                        .iter()
                        .chain(&added)
                        .map(|x: &Vec<f64>| {
                            x.iter().zip(&nb).map(|(u, v)| (u - v).abs()).sum::<f64>()
                        })
                        .fold(f64::INFINITY, f64::min);
                    if d > 1e-9 && far.as_ref().is_none_or(|(fd, _)| d > *fd) {
                        far = Some((d, nb));
                    }
                }
            }
            if let Some((_, nb)) = far {
                added.push(nb);
            }
        }
        if added.is_empty() {
            continue;
        }
        beliefs.extend(added);
        beliefs.truncate(cfg.max_beliefs);
    }
    let lower = lower_at(&alphas);
    Ok(PbviPolicy {
        lower,
        upper: upper.max(lower),
        beliefs: beliefs.len(),
        alphas,
    })
}
