//! `dsmc bench runtime`, `dsmc bench planners` and `dsmc bench symmetry`: the planning and
//! execution figures the README quotes, measured on this machine in one run. Memory is the
//! peak of bytes allocated during a solve, counted by the allocator of `--features
//! bench-alloc` builds (`n/a` in others).

use crate::cmd::common::{PlannerKind, graph_of};
use dsm_builder::build::GraphOptions;
use dsm_geometry::psi::Options;
use dsm_runtime::model::graph::Graph;
use dsm_runtime::planner::{self, Planner};
use dsm_runtime::policy::{PolicyFile, Progress};
use dsm_runtime::simulate;
use dsm_runtime::solve::qlearning;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Runs `f` timed (wall ms); with the counting allocator, runs it again counted (peak
/// heap MB; counting slows threads, so the timed run is not counted).
pub(super) fn measured<T>(f: impl Fn() -> T) -> (T, f64, Option<f64>) {
    let t = Instant::now();
    let out = f();
    let ms = t.elapsed().as_secs_f64() * 1e3;
    #[cfg(feature = "bench-alloc")]
    let mb = Some(super::alloc::peak_mb(&f));
    #[cfg(not(feature = "bench-alloc"))]
    let mb = None;
    (out, ms, mb)
}

fn graphs(specs: &[PathBuf]) -> Result<Vec<Graph>, ExitCode> {
    specs
        .iter()
        .map(|s| graph_of(s, None, Options::default(), GraphOptions::default()))
        .collect()
}

/// The planners every product is measured with (PBVI's flat model is benchmarked by the
/// symmetry family, where it stays tractable).
const PLANNERS: [PlannerKind; 4] = [
    PlannerKind::Deterministic,
    PlannerKind::Exact,
    PlannerKind::Qlearning,
    PlannerKind::BeliefQlearning,
];

fn planner_of(kind: PlannerKind) -> Box<dyn Planner> {
    kind.planner(qlearning::Config::default(), 0.99, Default::default())
}

/// Per-step decision + belief update latency (one thread) and episodes per second.
pub fn runtime(specs: &[PathBuf]) -> ExitCode {
    let Ok(graphs) = graphs(specs) else {
        return ExitCode::from(1);
    };
    let threads = rayon::current_num_threads();
    println!("## runtime benchmark (scenario IV; latency on 1 thread, throughput on {threads})\n");
    println!(
        "| product / system | planner | steps per episode | decision + belief update (us per step) | episodes per second |\n|---|---|---|---|---|"
    );
    for g in &graphs {
        for kind in PLANNERS {
            let planner = planner_of(kind);
            let name = planner.name();
            let Ok(file) = planner::solve(planner.as_ref(), g, Some("IV")) else {
                continue;
            };
            let exec = file.executor();
            // Latency: act + advance only, on the steps of real episodes.
            let eps = simulate::episodes(
                &exec,
                &simulate::Config {
                    episodes: 200,
                    seed: 1,
                    truth: None,
                },
                0..200,
            );
            let mut steps = 0usize;
            let t = Instant::now();
            let reps = 20;
            for _ in 0..reps {
                for e in &eps {
                    let mut p = Progress::new(&file);
                    for (r, d) in g.observers.direct.iter().enumerate() {
                        let _ = exec.read(&mut p, r, d.p_fp > 0.5);
                    }
                    for &(k, z) in &e.steps {
                        let chosen = exec.act(&p);
                        std::hint::black_box(chosen);
                        if exec.advance(&mut p, k, z).is_err() {
                            break;
                        }
                        steps += 1;
                    }
                }
            }
            let us = t.elapsed().as_secs_f64() * 1e6 / steps.max(1) as f64;
            let cfg = simulate::Config {
                episodes: 20_000,
                seed: 1,
                truth: None,
            };
            let t = Instant::now();
            let s = simulate::run(&exec, &cfg);
            let eps_per_s = s.episodes as f64 / t.elapsed().as_secs_f64();
            let per_episode = steps as f64 / (reps * eps.len()) as f64;
            println!(
                "| {} / {} | {name} | {per_episode:.1} | {us:.2} | {eps_per_s:.0} |",
                g.product, g.system
            );
        }
    }
    ExitCode::SUCCESS
}

/// A peak in MB, or `n/a` when this build does not count allocations.
pub(super) fn mb_cell(mb: Option<f64>) -> String {
    mb.map_or_else(|| "n/a".to_string(), |mb| format!("{mb:.2}"))
}

fn row(file: &PolicyFile, ms: f64, mb: Option<f64>) {
    let e = file.evaluation;
    println!(
        "| {} / {} | {} | {} | {ms:.1} | {} | {:.1} | {:.1} | {:.1} % |",
        file.graph.product,
        file.graph.system,
        file.scenario.as_deref().unwrap_or("-"),
        file.planner,
        mb_cell(mb),
        e.expected_time,
        e.std_time,
        100.0 * e.success_probability
    );
}

/// Solve time and memory per planner, product and scenario; Q-learning's gap by episodes.
pub fn planners(specs: &[PathBuf]) -> ExitCode {
    let Ok(graphs) = graphs(specs) else {
        return ExitCode::from(1);
    };
    println!("## planner benchmark (1 solve each; exact evaluation of every policy)\n");
    println!(
        "| product / system | scenario | planner | solve (ms) | peak memory (MB) | expected time (s) | std (s) | success |\n|---|---|---|---|---|---|---|---|"
    );
    for g in &graphs {
        for sc in &g.scenarios {
            for kind in PLANNERS {
                let p = planner_of(kind);
                let name = p.name();
                match measured(|| planner::solve(p.as_ref(), g, Some(&sc.name))) {
                    (Ok(file), ms, mb) => row(&file, ms, mb),
                    (Err(e), _, _) => println!(
                        "| {} / {} | {} | {name} | - | - | {e} | | |",
                        g.product, g.system, sc.name
                    ),
                }
            }
        }
    }
    if !cfg!(feature = "bench-alloc") {
        println!(
            "\npeak memory: n/a in this build; to count it: `cargo run --release -p dsmc --features bench-alloc -- bench planners SPEC...`"
        );
    }
    println!(
        "\n## Q-learning's gap to the optimum by training episodes (scenario IV, seed 1): the paper's (expectation-MDP) and over beliefs\n"
    );
    println!(
        "| product / system | learner | episodes | expected time (s) | total reward | exact optimum | gap | train (ms) |\n|---|---|---|---|---|---|---|---|"
    );
    for g in &graphs {
        let Ok(best) = planner::solve(&planner::Exact, g, Some("IV")) else {
            continue;
        };
        for episodes in [250, 500, 1000, 2000, 5000, 10_000, 20_000] {
            let cfg = qlearning::Config {
                episodes,
                ..Default::default()
            };
            let learners: [&dyn Planner; 2] =
                [&planner::QLearning(cfg), &planner::BeliefQLearning(cfg)];
            for q in learners {
                if let (Ok(file), ms, _) = measured(|| planner::solve(q, g, Some("IV"))) {
                    let (r, b) = (file.evaluation.total_reward, best.evaluation.total_reward);
                    println!(
                        "| {} / {} | {} | {episodes} | {:.1} | {r:.1} | {b:.1} | {:.1} | {ms:.0} |",
                        g.product,
                        g.system,
                        q.name(),
                        file.evaluation.expected_time,
                        b - r
                    );
                }
            }
        }
    }
    ExitCode::SUCCESS
}

/// A fresh temp folder for the N-screw family's specs and the absolute path of its meshes
/// (the specs name them from there); the error is printed.
pub(super) fn lid_family_dir(
    meshes: &std::path::Path,
    tag: &str,
) -> Result<(PathBuf, PathBuf), ExitCode> {
    let dir = std::env::temp_dir().join(format!("dsm-{tag}-{}", std::process::id()));
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("error: cannot create {}: {e}", dir.display());
        return Err(ExitCode::from(1));
    }
    let meshes = std::fs::canonicalize(meshes).map_err(|e| {
        eprintln!(
            "error: {}: {e} (the meshes of examples/meshes/lid_family)",
            meshes.display()
        );
        ExitCode::from(1)
    })?;
    Ok((dir, meshes))
}

/// The N-screw family: exact on the symmetric graph, exact on the plain graph and PBVI on
/// its flat export while they stay tractable.
pub fn symmetry(meshes: &std::path::Path, ns: &[usize], q: f64) -> ExitCode {
    use dsm_geometry::synthetic::lid_family_spec;
    let (dir, meshes) = match lid_family_dir(meshes, "lid-family") {
        Ok(x) => x,
        Err(code) => return code,
    };
    println!(
        "## N-screw family: one lid, N screws each stuck with prior {q}, unscrew or mill (exact solves, release, 2 cores)\n"
    );
    println!(
        "| N | graph states (symmetric / plain) | exact, symmetric (ms) | exact, plain (ms) | PBVI on the flat export (ms) | expected time (s) | first action |\n|---|---|---|---|---|---|---|"
    );
    for &n in ns {
        let spec = dir.join(format!("lid_{n}.dsm"));
        if let Err(e) = std::fs::write(&spec, lid_family_spec(n, q, &meshes)) {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
        let compile = |symmetry: bool, max_states: usize| {
            graph_of(
                &spec,
                None,
                Options::default(),
                GraphOptions {
                    symmetry,
                    max_states,
                    ..GraphOptions::default()
                },
            )
        };
        let Ok(sym) = compile(true, 200_000) else {
            return ExitCode::from(1);
        };
        let (s, sym_ms, _) = measured(|| planner::solve(&planner::Exact, &sym, None));
        let Ok(s) = s else {
            eprintln!("error: the exact planner failed on N = {n}");
            return ExitCode::from(1);
        };
        let plain = if n <= 12 {
            compile(false, 200_000).ok()
        } else {
            None
        };
        let plain_cell = plain
            .as_ref()
            .map_or(("-".to_string(), "-".to_string()), |g| {
                let (p, ms, _) = measured(|| planner::solve(&planner::Exact, g, None));
                let agrees = p.as_ref().is_ok_and(|p| {
                    (p.evaluation.total_reward - s.evaluation.total_reward).abs() < 1e-6
                });
                (
                    g.states.len().to_string(),
                    format!("{ms:.1}{}", if agrees { "" } else { " (differs!)" }),
                )
            });
        let pbvi = plain
            .as_ref()
            .filter(|_| n <= 4)
            .map_or("-".to_string(), |g| {
                let (p, ms, _) = measured(|| {
                    planner::solve(
                        &planner::Pbvi {
                            gamma: 0.99,
                            config: Default::default(),
                        },
                        g,
                        None,
                    )
                });
                match p {
                    Ok(_) => format!("{ms:.0}"),
                    Err(e) => format!("refused: {e}"),
                }
            });
        let first = dsm_runtime::policy::Progress::new(&s);
        let first = s
            .executor()
            .act(&first)
            .map_or(String::new(), |k| k.label(&s.graph));
        println!(
            "| {n} | {} / {} | {sym_ms:.1} | {} | {pbvi} | {:.1} | {first} |",
            sym.states.len(),
            plain_cell.0,
            plain_cell.1,
            s.evaluation.expected_time
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    ExitCode::SUCCESS
}
