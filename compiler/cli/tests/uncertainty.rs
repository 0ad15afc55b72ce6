//! Many independent doubts: the one-cover family (`dsm_geometry::synthetic::cover`, a cover
//! held by N screws with distinct stuck priors, a mill as the fallback). The exact planner
//! against the closed form of least-cost testing sequences, and its budgeted search against
//! the optimum it bounds.

use dsm_frontend::source::{MemProvider, Provider};
use dsm_geometry::synthetic::{cover, cover_prior, cover_spec, in_memory};
use dsm_pipeline::CompileOptions;
use dsm_runtime::model::graph::{ActionKind, Graph, Terminal};
use dsm_runtime::planner::{self, Exact, ExactWithin};
use dsm_runtime::policy::{PolicyFile, Progress, Rule};
use dsm_runtime::simulate;
use dsm_runtime::solve::exact;
use std::path::{Path, PathBuf};

fn sources(n: usize) -> (MemProvider, PathBuf) {
    let parts = cover(n);
    let provider = in_memory(&parts, "m");
    let path = PathBuf::from("cover.dsm");
    (provider.with(path.clone(), cover_spec(&parts, "m")), path)
}

fn compile(world: &MemProvider, path: &Path) -> Graph {
    let checked = dsm_frontend::check(path, world);
    let model = checked.model.expect("the cover spec checks");
    dsm_pipeline::compile(&model, &checked.db, world, None, &CompileOptions::default())
        .map(|(g, _, _)| g)
        .map_err(|e| format!("{e:?}"))
        .expect("the cover compiles")
}

/// The one action of `kind` on `part` in state `s` (any tool).
fn action(g: &Graph, s: usize, kind: ActionKind, part: &str) -> usize {
    let p = g.parts.iter().position(|x| x.name == part).expect("part");
    *g.states[s]
        .actions
        .iter()
        .find(|&&a| g.actions[a].kind == kind && g.actions[a].part == Some(p))
        .unwrap_or_else(|| panic!("no {kind:?} {part} in state {s}"))
}

/// Takes action `a` under the hidden assignment `h`: its reward and the next state.
fn take(g: &Graph, a: usize, h: &[bool]) -> (f64, usize) {
    let o = g.actions[a]
        .outcomes
        .iter()
        .find(|o| o.probability(h) > 0.5)
        .expect("a sure outcome");
    (o.reward, o.next)
}

/// The expected total reward of "unscrew in `order`; at the first stuck screw mill the
/// cover; then lift the core", every assignment of the conditions weighed by its prior.
fn order_value(g: &Graph, order: &[usize], priors: &[f64]) -> f64 {
    let n = priors.len();
    let mut total = 0.0;
    for bits in 0..1usize << n {
        let h: Vec<bool> = (0..n).map(|v| bits >> v & 1 == 1).collect();
        let p: f64 = (0..n)
            .map(|v| if h[v] { priors[v] } else { 1.0 - priors[v] })
            .product();
        let (mut s, mut reward) = (g.start, 0.0);
        let mut step = |s: &mut usize, a: usize| {
            let (r, next) = take(g, a, &h);
            reward += r;
            let moved = g.states[next].removed.len() > g.states[*s].removed.len();
            *s = next;
            moved
        };
        let mut milled = false;
        for &k in order {
            let a = action(g, s, ActionKind::Remove, &format!("screw{}", k + 1));
            if !step(&mut s, a) {
                let mill = action(g, s, ActionKind::Destroy, "cover");
                step(&mut s, mill);
                milled = true;
                break;
            }
        }
        if !milled {
            let lift = action(g, s, ActionKind::Remove, "cover");
            step(&mut s, lift);
        }
        let core = action(g, s, ActionKind::Remove, "core");
        step(&mut s, core);
        assert_eq!(
            g.states[s].terminal,
            Some(Terminal::Goal),
            "order {order:?}"
        );
        total += p * reward;
    }
    total
}

fn permutations(n: usize) -> Vec<Vec<usize>> {
    if n == 0 {
        return vec![vec![]];
    }
    let mut out = vec![];
    for rest in permutations(n - 1) {
        for at in 0..=rest.len() {
            let mut p = rest.clone();
            p.insert(at, n - 1);
            out.push(p);
        }
    }
    out
}

/// Least-cost testing sequences: with equal costs per screw and a fallback whose cost does
/// not depend on how far the sequence got, the best order tries the screws most likely
/// stuck first. The exact planner is general; the closed form is only its oracle here.
#[test]
fn one_cover_is_solved_as_the_closed_form_says() {
    let n = 5;
    let (world, path) = sources(n);
    let g = compile(&world, &path);
    let priors = g.priors(None).expect("declared priors");
    let best = permutations(n)
        .into_iter()
        .map(|o| (order_value(&g, &o, &priors), o))
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .expect("orders");
    let mut by_prior: Vec<usize> = (0..n).collect();
    by_prior.sort_by(|&a, &b| cover_prior(b + 1).total_cmp(&cover_prior(a + 1)));
    assert_eq!(best.1, by_prior, "the closed form: most likely stuck first");
    let file = planner::solve(&Exact, &g, None).expect("solves");
    assert!(
        (file.evaluation.total_reward - best.0).abs() < 1e-9,
        "exact {} against the best order's {}",
        file.evaluation.total_reward,
        best.0
    );
    let first = file
        .executor()
        .act(&Progress::new(&file))
        .map(|k| k.label(&g));
    let likeliest = format!("remove screw{} (screwdriver)", by_prior[0] + 1);
    assert_eq!(first.as_deref(), Some(likeliest.as_str()));
    let Rule::Exact {
        search: Some(s), ..
    } = &file.rule
    else {
        panic!("an exact rule with its search");
    };
    assert!(s.complete && s.upper == file.evaluation.total_reward);
}

/// The expected total reward of a policy file, every assignment played through the runtime.
fn played(file: &PolicyFile) -> f64 {
    let n = file.priors.len();
    let exec = file.executor();
    (0..1usize << n)
        .map(|bits| {
            let h: Vec<bool> = (0..n).map(|v| bits >> v & 1 == 1).collect();
            let p: f64 = (0..n)
                .map(|v| {
                    if h[v] {
                        file.priors[v]
                    } else {
                        1.0 - file.priors[v]
                    }
                })
                .product();
            let e = simulate::episode(&exec, 1, 0, Some(&h));
            assert!(e.success, "{h:?}: {:?}", e.steps);
            p * e.reward
        })
        .sum()
}

/// Within a budget the search stops weighing alternatives, completes its policy by best
/// bounds and says how far from optimal it may be: the optimum lies between the policy's own
/// value (which the runtime reproduces) and the upper bound, and a budget large enough
/// gives the optimum itself, proven.
#[test]
fn a_budget_gives_a_complete_policy_and_certified_bounds() {
    let (world, path) = sources(8);
    let g = compile(&world, &path);
    let optimum = planner::solve(&Exact, &g, None).expect("solves");
    let v = optimum.evaluation.total_reward;
    let mut gaps = vec![];
    for budget in [0, 10, 100, 100_000] {
        let search = exact::Options {
            max_expansions: Some(budget),
        };
        let file = planner::solve(&ExactWithin(search), &g, None).expect("solves");
        let Rule::Exact {
            search: Some(s), ..
        } = &file.rule
        else {
            panic!("an exact rule with its search");
        };
        let lower = file.evaluation.total_reward;
        assert!(s.expansions <= budget, "{budget}: {} weighed", s.expansions);
        assert!(
            lower <= v + 1e-9 && v <= s.upper + 1e-9,
            "{budget}: {lower} <= {v} <= {}",
            s.upper
        );
        assert!(
            (played(&file) - lower).abs() < 1e-6,
            "{budget}: the runtime agrees"
        );
        file.validate().expect("a valid policy file");
        gaps.push(s.upper - lower);
        if budget == 100_000 {
            assert!(s.complete && (lower - v).abs() < 1e-9 && gaps[3] == 0.0);
        } else {
            assert!(!s.complete, "{budget}: the budget ran out");
        }
    }
    assert!(gaps[0] > 0.0, "no budget at all leaves a gap: {gaps:?}");
    // The same budget, the same policy: work, not time.
    let search = exact::Options {
        max_expansions: Some(10),
    };
    let a = planner::solve(&ExactWithin(search), &g, None).expect("solves");
    let b = planner::solve(&ExactWithin(search), &g, None).expect("solves");
    assert_eq!(a.rule, b.rule);
}

/// A small deterministic generator for the variants below (xorshift64*).
struct Draw(u64);

impl Draw {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn pick<T: Copy>(&mut self, from: &[T]) -> T {
        from[((self.next() * from.len() as f64) as usize).min(from.len() - 1)]
    }

    /// A whole number of seconds in `lo..hi`.
    fn time(&mut self, lo: f64, hi: f64) -> f64 {
        (lo + self.next() * (hi - lo)).round()
    }
}

/// The spec's `screws` priors ([`cover_prior`]) redrawn: some 0, some 1, some one shared
/// value, the rest below 0.6.
fn redraw_priors(mut spec: String, screws: usize, draw: &mut Draw) -> String {
    let shared = draw.pick(&[0.02, 0.3, 0.5]);
    for k in 1..=screws {
        let p = match draw.pick(&[0, 1, 2, 3, 3, 3]) {
            0 => 0.0,
            1 => 1.0,
            2 => shared,
            _ => (draw.next() * 0.6 * 1e4).round() / 1e4,
        };
        spec = spec.replacen(
            &format!("prior: {}\n", cover_prior(k)),
            &format!("prior: {p}\n"),
            1,
        );
    }
    spec
}

/// The cover spec with its figures redrawn: priors (some 0, 1 or shared), the
/// screwdriver's, the mill's and the change's times, the cover's value, and now and then
/// an inspection that reads a screw's state, a mill that may also cut the screws, no
/// gripper for the cover (only the cut takes it off), a core glued to the tray, or a
/// screwdriver and a gripper that slip.
fn variant(n: usize, draw: &mut Draw, inspection: bool) -> (MemProvider, PathBuf) {
    let parts = cover(n);
    let mut spec = cover_spec(&parts, "m");
    spec = redraw_priors(spec, n, draw);
    // A glued core makes failing likelier: a cheaper cover keeps finishing worth it.
    let glued = draw.next() < 0.5;
    let value = if glued { 300.0 } else { 900.0 };
    spec = spec
        .replace("time: 8 s", &format!("time: {} s", draw.time(1.0, 40.0)))
        .replace("time: 60 s", &format!("time: {} s", draw.time(5.0, 200.0)))
        .replace(
            "t_change: 5 s",
            &format!("t_change: {} s", draw.time(0.0, 30.0)),
        )
        .replace(
            "value: 600 s",
            &format!("value: {} s", draw.time(0.0, value)),
        );
    if draw.next() < 0.25 {
        spec = spec.replace("separates: [cover]\n", "separates: [cover, kind(screw)]\n");
    }
    if draw.next() < 0.25 {
        spec = spec.replace("separates: [core, cover]", "separates: [core]");
    }
    if glued {
        let p = 0.02 + draw.next() * 0.2;
        spec += &format!(
            "\ncondition core_glued {{\n  effect: stuck(core, with: tray)\n  prior: {:.3}\n}}\n",
            p
        );
    }
    // Tools that slip: a free screw may take several attempts, and the core's lift may
    // fail at random (the closest calls of the bound's argument).
    // (Three screws at most: each failure of a slipping tool moves a belief by degrees, so
    // the beliefs multiply with the screws.)
    if n <= 3 && draw.next() < 0.5 {
        let p = (0.6 + draw.next() * 0.35).min(0.95);
        spec = spec.replace(
            "separates: kind(screw)\n",
            &format!("separates: kind(screw)\n  p_success: {p:.2}\n"),
        );
        let place = draw.time(2.0, 60.0);
        spec = spec.replace("t_place: 2 s", &format!("t_place: {place} s"));
    }
    if n <= 3 && draw.next() < 0.5 {
        let p = (0.5 + draw.next() * 0.45).min(0.95);
        spec = spec.replace(
            "motion: pull\n",
            &format!("motion: pull\n  p_success: {p:.2}\n"),
        );
    }
    if inspection || draw.next() < 0.25 {
        spec = spec.replace("observers: [feel]", "observers: [feel, look]")
            + "\nobserver look {\n  mode: inspection\n  detects: stuck\n  parts: [kind(screw)]\n  time: 3 s\n}\n";
    }
    let provider = in_memory(&parts, "m");
    let path = PathBuf::from("variant.dsm");
    (provider.with(path.clone(), spec), path)
}

/// The on-demand search prunes with the structure's bound, which prices what learning a
/// condition costs (an attempt on the screw): on variants of the cover family it must hold
/// against the full graph's optimum ([`holds_against_the_full_graph`]).
#[test]
fn the_on_demand_bound_never_cuts_the_optimum_on_cover_variants() {
    let mut draw = Draw(0x5eed_c0de_d15c_0001);
    // The geometry is the same for a number of screws: computed once per number.
    let (cache, options) = cached("dsm-cover-variants");
    for round in 0..16 {
        let n = 3 + round % 3;
        // The last rounds inspect for sure: an inspection can make learning cheaper than
        // an attempt, which the bound must allow for.
        let (world, path) = variant(n, &mut draw, round >= 14);
        let budgets = [0, 1, 2, 3, 5, 8, 13, 21].map(Some);
        holds_against_the_full_graph(&round.to_string(), &world, &path, &options, &budgets);
    }
    let _ = std::fs::remove_dir_all(&cache);
}

/// Two covers over one core share the mill, and the core may be glued: cutting both costs
/// one change of tool, not two, and the glue is found only at the end. The on-demand
/// search must still find the full graph's optimum, and its bound at the start must not be
/// below it, for covers worth little (finishing always worth it) and much.
#[test]
fn two_covers_sharing_a_mill_keep_the_bound_admissible() {
    use dsm_geometry::synthetic::{CoversSpec, covers, covers_spec};
    let (cache, options) = cached("dsm-two-covers");
    let parts = covers(2, 2);
    for (value, glued, doubt) in [
        (100.0, Some(0.1), None),
        (100.0, None, None),
        (400.0, Some(0.05), None),
        (100.0, None, Some(0.5)),
        (50.0, Some(0.02), Some(0.3)),
    ] {
        let extra = CoversSpec {
            cover_value_s: value,
            glued,
            ..CoversSpec::default()
        };
        let world = in_memory(&parts, "m");
        let path = PathBuf::from("two.dsm");
        let mut spec = covers_spec(&parts, "m", &extra);
        // Likely stuck screws: both covers are often cut, where a second change would count.
        if let Some(q) = doubt {
            for k in 1..=4 {
                spec = spec.replace(
                    &format!("prior: {}\n", cover_prior(k)),
                    &format!("prior: {q}\n"),
                );
            }
        }
        let world = world.with(path.clone(), spec);
        let g = compile(&world, &path);
        let best = planner::solve(&Exact, &g, None).expect("solves").evaluation;
        let optimum = best.total_reward;
        // Both covers' screws may be stuck at once: both covers are then cut, neither cut
        // freeing the core alone, and the core always comes out.
        assert!(
            glued.is_some() || (best.success_probability - 1.0).abs() < 1e-12,
            "{value}: success {}",
            best.success_probability
        );
        let tol = 1e-9 * optimum.abs().max(1.0);
        let start = dsm_pipeline::start_bound(&world, &path, None, &options).expect("bound");
        assert!(
            start >= optimum - tol,
            "{value} {glued:?}: {start} < {optimum}"
        );
        let lazy = dsm_pipeline::solve_spec_on_demand(&world, &path, None, None, None, &options)
            .unwrap_or_else(|_| panic!("{value} {glued:?}: does not solve on demand"));
        let found = lazy.file.evaluation.total_reward;
        assert!(
            (found - optimum).abs() < tol,
            "{value} {glued:?}: {found} against {optimum}"
        );
    }
    let _ = std::fs::remove_dir_all(&cache);
}

/// Several covers drawn at random - their number and screws, priors (some 0, 1 or shared),
/// the tools' times, the change's, the covers' values (from "giving up never pays" to
/// "two cuts cost more than the core"), now and then a glued core or a mill that also cuts
/// screws: the tool changes a plan cannot avoid (a cut forced by a stuck screw, the
/// screwdriver for any test, the gripper again for the core) and giving up (priced by the
/// chains' program) are where the bound is closest to the optimum; fasteners of a second
/// kind with a tool of their own make tests that no order dominates. The search must hold
/// against the full graph's optimum ([`holds_against_the_full_graph`]).
#[test]
fn the_bound_never_cuts_the_optimum_on_several_covers() {
    use dsm_geometry::synthetic::{CoversSpec, covers, covers_spec};
    let mut draw = Draw(0x5eed_c0de_d15c_0002);
    let (cache, options) = cached("dsm-covers-variants");
    for round in 0..16 {
        let (k, n) = draw.pick(&[(2, 1), (2, 2), (3, 1), (3, 2), (2, 3)]);
        let parts = covers(k, n);
        let glued = (draw.next() < 0.4).then(|| 0.02 + (draw.next() * 0.2 * 1e3).round() / 1e3);
        let extra = CoversSpec {
            cover_value_s: draw.pick(&[0.0, 100.0, 300.0, 600.0]),
            glued,
            ..CoversSpec::default()
        };
        let mut spec = covers_spec(&parts, "m", &extra);
        spec = redraw_priors(spec, k * n, &mut draw);
        spec = spec
            .replace("time: 8 s", &format!("time: {} s", draw.time(1.0, 40.0)))
            .replace("time: 60 s", &format!("time: {} s", draw.time(5.0, 200.0)))
            .replace(
                "t_change: 5 s",
                &format!("t_change: {} s", draw.time(0.0, 30.0)),
            );
        if draw.next() < 0.25 {
            spec = spec.replace(
                "separates: [kind(cover)]\n",
                "separates: [kind(cover), kind(screw)]\n",
            );
        }
        // A slow gripper: lifting a cover may cost more than cutting it.
        if draw.next() < 0.3 {
            spec = spec.replace("time: 4 s", &format!("time: {} s", draw.time(5.0, 120.0)));
        }
        // Fasteners of two kinds, taken by tools of their own times: within a cover the
        // tests differ in cost as well as in prior, and no order dominates every other.
        if draw.next() < 0.4 {
            for c in 1..=k {
                for j in (2..=n).step_by(2) {
                    spec = spec.replace(
                        &format!(
                            "part screw{c}_{j} {{\n  mesh: \"m/screw{c}_{j}.stl\"\n  kind: screw\n"
                        ),
                        &format!(
                            "part screw{c}_{j} {{\n  mesh: \"m/screw{c}_{j}.stl\"\n  kind: bolt\n"
                        ),
                    );
                }
            }
            spec = spec.replace(
                "tools: [gripper, screwdriver, mill]",
                "tools: [gripper, screwdriver, mill, wrench]",
            ) + &format!(
                "\ntool wrench {{\n  motion: unscrew\n  separates: kind(bolt)\n  time: {} s\n}}\n",
                draw.time(1.0, 40.0)
            );
        }
        let path = PathBuf::from("covers.dsm");
        let world = in_memory(&parts, "m").with(path.clone(), spec);
        let budgets = [Some(0), Some(1), Some(3), Some(8), Some(21), Some(55)];
        holds_against_the_full_graph(&round.to_string(), &world, &path, &options, &budgets);
    }
    let _ = std::fs::remove_dir_all(&cache);
}

/// Compile options whose psi cache is a folder of this process's own (`name` and the
/// process id), which the test removes at the end: variants of one geometry share psi.
fn cached(name: &str) -> (PathBuf, CompileOptions) {
    let cache = std::env::temp_dir().join(format!("{name}-{}", std::process::id()));
    let options = CompileOptions {
        cache_dir: Some(cache.clone()),
        ..CompileOptions::default()
    };
    (cache, options)
}

/// The on-demand search against the full graph's optimum: the start's bound is not below
/// it, with no budget the search finds it to 1e-9, and at each budget's frontier (whose
/// states' bounds make the upper bound, so together they check the bound at many beliefs)
/// the policy is not above it nor the upper bound below it - a bound that overreached would
/// cut the optimal branch or claim a certificate it does not have.
fn holds_against_the_full_graph(
    label: &str,
    world: &MemProvider,
    path: &Path,
    options: &CompileOptions,
    budgets: &[Option<usize>],
) {
    let spec = world.read(path).expect("spec");
    let g = compile(world, path);
    let optimum = planner::solve(&Exact, &g, None)
        .expect("solves")
        .evaluation
        .total_reward;
    let tol = 1e-9 * optimum.abs().max(1.0);
    let start = dsm_pipeline::start_bound(world, path, None, options).expect("bound");
    assert!(
        start >= optimum - tol,
        "{label}: the start's bound {start} is below the optimum {optimum}\n{spec}"
    );
    for &budget in std::iter::once(&None).chain(budgets) {
        let search = exact::Options {
            max_expansions: budget,
        };
        let lazy =
            dsm_pipeline::solve_spec_on_demand_with(world, path, None, None, None, options, search)
                .unwrap_or_else(|_| panic!("{label}: does not solve on demand:\n{spec}"));
        let Rule::Exact {
            search: Some(s), ..
        } = &lazy.file.rule
        else {
            panic!("an exact rule with its search");
        };
        let lower = lazy.file.evaluation.total_reward;
        assert!(
            lower <= optimum + tol && optimum <= s.upper + tol,
            "{label} {budget:?}: {lower} <= {optimum} <= {}\n{spec}",
            s.upper
        );
        if budget.is_none() {
            assert!(
                (lower - optimum).abs() < tol,
                "{label}: on demand {lower}, full graph {optimum}\n{spec}"
            );
        }
    }
}
