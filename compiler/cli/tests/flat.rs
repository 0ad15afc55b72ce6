//! The graph and its flat `.pomdp` export hold together (issue 22): the exact planner's
//! policy, executed by the runtime inside the flat model (its T, O and R; the start readings,
//! which the flat model leaves out, taken as the runtime takes them), is worth exactly what
//! the planner reports; and at the export's discount no flat policy beats it: every blind
//! policy ("always do a", which includes stalling on an attempt that cannot succeed) on
//! every product, PBVI's on the smallest (single-lid motor, system A, scenario IV: its fast
//! informed bound takes seconds per hundred flat states in a debug build).

use crate::common;

use common::compile;
use dsm_runtime::export::{discount_warning, flat_discount, min_discount};
use dsm_runtime::model::graph::{ActionKind, Graph};
use dsm_runtime::model::key::ActionKey;
use dsm_runtime::model::observation::Observation;
use dsm_runtime::planner::{self, Exact};
use dsm_runtime::policy::{Executor, PolicyFile, Progress};
use dsm_runtime::pomdp::{Pomdp, flat_label, flatten};
use dsm_runtime::solve::{DISCOUNT, pbvi, sarsop};
use std::collections::BTreeMap;

const PRODUCTS: [&str; 3] = ["motor_one_lid", "motor_two_lids", "angle_grinder"];

/// The flat model's observations, in its order (`moved`, `not-moved`, `absent`, `none`,
/// and with inspections `detected`, `clear`).
fn flat_observations(m: &Pomdp) -> Vec<Observation> {
    m.observations
        .iter()
        .map(|z| Observation::parse(&z.replace('-', "_")).expect("a dsm observation"))
        .collect()
}

/// The discounted value of the runtime executing `file` in the flat model `m`, from the
/// (unnormalised) flat belief `b`: the sum over every branch of observations.
fn value_in(m: &Pomdp, exec: &Executor<'_>, b: &BTreeMap<usize, f64>, progress: &Progress) -> f64 {
    let g = &exec.file.graph;
    // A tool that fails at random makes the branches endless: drop those below 1e-15 of
    // mass (each worth at most the value's range, so the sum moves by less than 1e-9).
    if b.values().sum::<f64>() < 1e-15 {
        return 0.0;
    }
    let Some(key) = exec.act(progress) else {
        return 0.0;
    };
    let s = progress.state().expect("a state");
    let a = key
        .find(g, s)
        .expect("the action exists in the believed state");
    let ai = m
        .actions
        .iter()
        .position(|l| *l == flat_label(g, a))
        .expect("a flat action");
    let mut v: f64 = b.iter().map(|(&s, &w)| w * m.reward(ai, s)).sum();
    for (zi, z) in flat_observations(m).into_iter().enumerate() {
        let mut next: BTreeMap<usize, f64> = BTreeMap::new();
        for (&s, &w) in b {
            for (&s2, &t) in &m.t[ai][s] {
                let p = w * t * m.o[ai][s2][zi];
                if p > 0.0 {
                    *next.entry(s2).or_insert(0.0) += p;
                }
            }
        }
        if next.values().sum::<f64>() <= 0.0 {
            continue;
        }
        // The cell reports a cut as `destroyed`; the flat model has `none` for it.
        let z = match key.kind {
            ActionKind::Destroy => Observation::Destroyed,
            ActionKind::GiveUp => Observation::None,
            ActionKind::Remove | ActionKind::Inspect => z,
        };
        let mut p = progress.clone();
        exec.advance(&mut p, key, z).expect("a possible report");
        v += m.discount * value_in(m, exec, &next, &p);
    }
    v
}

/// The exact policy's discounted value in the flat model, the start readings taken first.
fn policy_value(m: &Pomdp, file: &PolicyFile) -> f64 {
    let g = &file.graph;
    let exec = file.executor();
    let n = g.hidden.len();
    let readers = &g.observers.direct;
    let mut total = 0.0;
    for k in 0..1usize << readers.len() {
        let said: Vec<bool> = (0..readers.len()).map(|r| k >> r & 1 == 1).collect();
        let b: BTreeMap<usize, f64> = (0..m.states.len())
            .filter(|&s| m.start[s] > 0.0)
            .map(|s| {
                let h = s % (1 << n);
                let like: f64 = readers
                    .iter()
                    .zip(&said)
                    .map(|(r, &x)| r.likelihood(h >> r.variable & 1 == 1, x))
                    .product();
                (s, m.start[s] * like)
            })
            .filter(|&(_, w)| w > 0.0)
            .collect();
        if b.is_empty() {
            continue;
        }
        let mut progress = Progress::new(file);
        for (r, &x) in said.iter().enumerate() {
            exec.read(&mut progress, r, x).expect("a possible reading");
        }
        total += value_in(m, &exec, &b, &progress);
    }
    assert_eq!(
        exec.misses.load(std::sync::atomic::Ordering::Relaxed),
        0,
        "{}/{}: the executor missed decisions",
        g.product,
        g.system
    );
    total
}

/// "Always do a" from the start belief, for every action a: the value of each blind policy
/// (deterministic rows, so the belief is propagated; terms below 1e-9 are dropped).
fn blind_values(m: &Pomdp) -> Vec<(String, f64)> {
    let steps = (1e-9f64.ln() / m.discount.ln()).ceil() as usize;
    (0..m.actions.len())
        .map(|a| {
            let mut b: BTreeMap<usize, f64> = (0..m.states.len())
                .filter(|&s| m.start[s] > 0.0)
                .map(|s| (s, m.start[s]))
                .collect();
            let (mut v, mut d) = (0.0, 1.0);
            for _ in 0..steps {
                let r = b.iter().map(|(&s, &w)| w * m.reward(a, s)).sum::<f64>();
                let mut next = BTreeMap::new();
                for (&s, &w) in &b {
                    for (&s2, &t) in &m.t[a][s] {
                        *next.entry(s2).or_insert(0.0) += w * t;
                    }
                }
                if next == b {
                    // A fixed point (the belief loops): the geometric rest at once.
                    v += d * r / (1.0 - m.discount);
                    break;
                }
                v += d * r;
                d *= m.discount;
                b = next;
            }
            (m.actions[a].clone(), v)
        })
        .collect()
}

/// The start belief of scenario `sc`, as `flatten` writes it: the priors over the start
/// state's flat states.
fn flatten_start(g: &Graph, m: &Pomdp, sc: &str) -> Vec<f64> {
    let priors = g.priors(Some(sc)).expect("a scenario");
    let n = g.hidden.len();
    let mut start = vec![0.0; m.states.len()];
    for h in 0..1usize << n {
        start[(g.start << n) + h] = (0..n)
            .map(|v| {
                if h >> v & 1 == 1 {
                    priors[v]
                } else {
                    1.0 - priors[v]
                }
            })
            .product();
    }
    start
}

fn graphs() -> Vec<Graph> {
    PRODUCTS
        .iter()
        .flat_map(|p| ["A", "B"].map(|s| compile(p, s)))
        .collect()
}

#[test]
fn the_exact_policy_is_worth_the_same_in_the_flat_model_and_nothing_there_beats_it() {
    let mut report = vec![];
    let started = std::time::Instant::now();
    for g in graphs() {
        let gamma = flat_discount(&g, DISCOUNT);
        // T, O and R depend neither on the scenario nor on the discount: one flat model per
        // graph, its start belief and discount set per check.
        let mut m = flatten(&g, None, DISCOUNT).expect("flattens");
        for sc in g.scenarios.iter().map(|s| s.name.clone()) {
            m.start = flatten_start(&g, &m, &sc);
            m.discount = DISCOUNT;
            let file = planner::solve(&Exact, &g, Some(&sc)).expect("solves");
            let exact = file.evaluation.value;
            // At the planners' discount, the same value (the readings are no step).
            let flat = policy_value(&m, &file);
            assert!(
                (flat - exact).abs() <= 1e-6 * exact.abs().max(1.0),
                "{}/{}/{sc}: exact {exact}, in the flat model {flat}",
                g.product,
                g.system
            );
            // At the export's discount, no blind policy (stalling included) does better.
            m.discount = gamma;
            let reference = if gamma == DISCOUNT {
                flat
            } else {
                policy_value(&m, &file)
            };
            for (a, v) in blind_values(&m) {
                assert!(
                    v <= reference + 1e-6,
                    "{}/{}/{sc}: always `{a}` is worth {v}, the exact policy {reference} (discount {gamma})",
                    g.product,
                    g.system
                );
            }
            // PBVI on the smallest model, one scenario: its fast informed bound alone takes
            // some 20 s per model in a debug build (thousands of sweeps over every state and
            // action pair, the invalid-action loops converging slowly).
            let mut pbvi_note = String::new();
            if m.states.len() <= 400 && sc == "IV" {
                let cfg = pbvi::Config {
                    max_backups: 1000,
                    ..Default::default()
                };
                let p = pbvi::solve(&m, cfg).expect("pbvi solves");
                assert!(
                    p.lower <= reference + (p.upper - p.lower) + 1e-6,
                    "{}/{}/{sc}: PBVI's policy {} beats the exact one {reference} (gap {})",
                    g.product,
                    g.system,
                    p.lower,
                    p.upper - p.lower
                );
                pbvi_note = format!(", pbvi [{:.3}, {:.3}]", p.lower, p.upper);
            }
            // SARSOP on the same flat model closes its gap. Without start readings (which
            // the exact policy has and the flat model does not) the exact policy is one of
            // the flat model's: SARSOP's upper bound is above its value, and SARSOP's policy
            // is as good to 0.1 % (not exactly: the exact planner optimises the rewards
            // undiscounted, SARSOP discounted).
            let tag = format!("{}/{}/{sc}", g.product, g.system);
            let mut sarsop_note = String::new();
            if g.observers.direct.is_empty() {
                let cfg = sarsop::Config {
                    block: 1 << g.hidden.len(),
                    ..sarsop::Config::product()
                };
                let s = sarsop::solve(&m, cfg).expect("sarsop solves");
                assert!(s.converged, "{tag}: sarsop stopped at gap {}", s.gap());
                assert!(
                    s.upper >= reference - 1e-6,
                    "{tag}: sarsop's upper bound {} is below the exact policy's {reference}",
                    s.upper
                );
                assert!(
                    s.lower >= reference - 1e-3 * reference.abs(),
                    "{tag}: sarsop's policy {} is short of the exact one {reference}",
                    s.lower
                );
                sarsop_note = format!(
                    ", sarsop [{:.4}, {:.4}] in {} backups",
                    s.lower, s.upper, s.backups
                );
            }
            report.push(format!(
                "{tag}: exact {exact:.4}, flat {flat:.4}; at {gamma}: exact policy {reference:.4}{pbvi_note}{sarsop_note}"
            ));
        }
    }
    println!("{}", report.join("\n"));
    println!("{:.1} s", started.elapsed().as_secs_f64());
}

#[test]
fn at_0_99_stalling_on_the_grinder_s_cover_pays_and_the_export_s_discount_stops_it() {
    let g = compile("angle_grinder", "A");
    assert!(discount_warning(&g, 0.99).is_some());
    let gamma = flat_discount(&g, DISCOUNT);
    assert!(gamma > 0.99 && gamma >= min_discount(&g) && discount_warning(&g, gamma).is_none());
    let file = planner::solve(&Exact, &g, Some("IV")).expect("solves");
    let m = flatten(&g, Some("IV"), 0.99).expect("flattens");
    assert_eq!(flatten_start(&g, &m, "IV"), m.start);
    let pull = blind_values(&m)
        .into_iter()
        .find(|(a, _)| a == "remove-cover-gripper")
        .expect("the cover's action")
        .1;
    // -17 for the first pull, then -2 per pull for ever: -17 - 0.99 x 200 = -215 (SARSOP's
    // -214.999), less 3.7 for the 6e-6 chance that all four screws are missing (then the
    // blind policy repeats an action the state does not have, at the invalid-action price).
    assert!(pull < -215.0 && pull > -219.0, "{pull}");
    assert!(pull > file.evaluation.value + 100.0);
    // The two motors need no more than 0.99.
    for p in ["motor_one_lid", "motor_two_lids"] {
        for s in ["A", "B"] {
            let g = compile(p, s);
            assert_eq!(flat_discount(&g, DISCOUNT), DISCOUNT, "{p}/{s}");
        }
    }
    let _ = ActionKey::of;
}

#[test]
fn the_exact_policy_on_a_slipping_screwdriver_is_worth_its_value_in_the_flat_model() {
    // The two-lid motor with a screwdriver that frees a free screw 9 times in 10 and an
    // ideal pose check: the exact planner's beliefs learn from failures by degrees, the
    // runtime matches them by their marginals, and executed inside the flat model the
    // policy is worth what the planner says (discounted). SARSOP's bounds on the same model
    // hold it: its upper bound is above, its policy as good to 0.1 %.
    exact_and_sarsop_agree_in_the_flat_model(compile("noisy_cell", "slipping"));
}

#[test]
fn the_exact_policy_with_inspections_is_worth_its_value_in_the_flat_model() {
    // The two-lid motor with a torque probe: the flat model reports `detected` / `clear`
    // by the hidden assignment of the end state; executed there, the exact policy (which
    // probes screw2 in scenario III) is worth what the planner says, and SARSOP agrees.
    exact_and_sarsop_agree_in_the_flat_model(compile("inspecting_cell", "probing"));
}

fn exact_and_sarsop_agree_in_the_flat_model(g: Graph) {
    let mut m = flatten(&g, None, DISCOUNT).expect("flattens");
    for sc in g.scenarios.iter().map(|s| s.name.clone()) {
        m.start = flatten_start(&g, &m, &sc);
        let file = planner::solve(&Exact, &g, Some(&sc)).expect("solves");
        let exact = file.evaluation.value;
        let flat = policy_value(&m, &file);
        assert!(
            (flat - exact).abs() <= 1e-6 * exact.abs().max(1.0),
            "{sc}: exact {exact}, in the flat model {flat}"
        );
        let cfg = sarsop::Config {
            block: 1 << g.hidden.len(),
            ..sarsop::Config::product()
        };
        let s = sarsop::solve(&m, cfg).expect("sarsop solves");
        assert!(s.converged, "{sc}: sarsop stopped at gap {}", s.gap());
        assert!(s.upper >= exact - 1e-6, "{sc}: {} < {exact}", s.upper);
        assert!(
            s.lower >= exact - 1e-3 * exact.abs(),
            "{sc}: sarsop {} vs exact {exact}",
            s.lower
        );
    }
}
