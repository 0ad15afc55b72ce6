//! `dsmc bench runtime` and `dsmc bench planners`: the planning and execution figures the
//! README quotes, measured on this machine in one run. Memory is the peak of bytes
//! allocated during a solve, counted by the binary's allocator.

use dsm_geometry::psi::Options;
use dsm_runtime::model::graph::Graph;
use dsm_runtime::planner::{self, Planner};
use dsm_runtime::policy::{PolicyFile, Progress};
use dsm_runtime::simulate;
use dsm_runtime::solve::qlearning;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Counts live and peak heap bytes, so a benchmark can report a solve's memory.
pub struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
/// Counting only while a benchmark measures: shared counters would slow parallel code.
static COUNTING: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        let p = unsafe { std::alloc::System.alloc(layout) };
        if !p.is_null() && COUNTING.load(Ordering::Relaxed) {
            let now = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) };
        if COUNTING.load(Ordering::Relaxed) {
            // Saturating: blocks allocated before counting began may be freed during it.
            let _ = LIVE.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |l| {
                Some(l.saturating_sub(layout.size()))
            });
        }
    }
}

/// Runs `f` twice: timed (wall ms), then counted (peak heap MB; counting slows threads).
fn measured<T>(f: impl Fn() -> T) -> (T, f64, f64) {
    let t = Instant::now();
    let out = f();
    let ms = t.elapsed().as_secs_f64() * 1e3;
    LIVE.store(0, Ordering::Relaxed);
    PEAK.store(0, Ordering::Relaxed);
    COUNTING.store(true, Ordering::Relaxed);
    drop(f());
    COUNTING.store(false, Ordering::Relaxed);
    (out, ms, PEAK.load(Ordering::Relaxed) as f64 / 1e6)
}

fn graphs(specs: &[PathBuf]) -> Result<Vec<Graph>, ExitCode> {
    let geometry = Options::default();
    specs
        .iter()
        .map(|s| crate::graph_cmd::graph_of(s, None, geometry))
        .collect()
}

const PLANNERS: [&str; 3] = ["deterministic", "exact", "qlearning"];

fn planner_of(name: &str) -> Box<dyn Planner> {
    planner::by_name(name, qlearning::Config::default(), 0.99).unwrap_or(Box::new(planner::Exact))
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
        for name in PLANNERS {
            let Ok(file) = planner::solve(planner_of(name).as_ref(), g, Some("IV")) else {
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

fn row(file: &PolicyFile, ms: f64, mb: f64) {
    let e = file.evaluation;
    println!(
        "| {} / {} | {} | {} | {ms:.1} | {mb:.2} | {:.1} | {:.1} | {:.1} % |",
        file.graph.product,
        file.graph.system,
        file.scenario.as_deref().unwrap_or("-"),
        file.planner,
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
            for name in PLANNERS {
                let p = planner_of(name);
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
    println!("\n## Q-learning's gap to the optimum by training episodes (scenario IV, seed 1)\n");
    println!(
        "| product / system | episodes | expected time (s) | total reward | exact optimum | gap | train (ms) |\n|---|---|---|---|---|---|---|"
    );
    for g in &graphs {
        let Ok(best) = planner::solve(&planner::Exact, g, Some("IV")) else {
            continue;
        };
        for episodes in [250, 500, 1000, 2000, 5000, 10_000, 20_000] {
            let q = planner::QLearning(qlearning::Config {
                episodes,
                ..Default::default()
            });
            if let (Ok(file), ms, _) = measured(|| planner::solve(&q, g, Some("IV"))) {
                let (r, b) = (file.evaluation.total_reward, best.evaluation.total_reward);
                println!(
                    "| {} / {} | {episodes} | {:.1} | {r:.1} | {b:.1} | {:.1} | {ms:.0} |",
                    g.product,
                    g.system,
                    file.evaluation.expected_time,
                    b - r
                );
            }
        }
    }
    ExitCode::SUCCESS
}

/// The N-screw family: exact on the symmetric graph, exact on the plain graph and PBVI on
/// its flat export while they stay tractable.
pub fn symmetry(meshes: &std::path::Path, ns: &[usize], q: f64) -> ExitCode {
    use dsm_builder::build::GraphOptions;
    use dsm_geometry::synthetic::lid_family_spec;
    let dir = std::env::temp_dir().join(format!("dsm-lid-family-{}", std::process::id()));
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("error: cannot create {}: {e}", dir.display());
        return ExitCode::from(1);
    }
    let meshes = match std::fs::canonicalize(meshes) {
        Ok(m) => m,
        Err(e) => {
            eprintln!(
                "error: {}: {e} (the meshes of examples/meshes/lid_family)",
                meshes.display()
            );
            return ExitCode::from(1);
        }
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
            crate::graph_cmd::graph_with(
                &spec,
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

/// What the language server does per keystroke (check from memory, then answer a hover),
/// on each spec: median of 50 runs.
pub fn lsp(specs: &[PathBuf]) -> ExitCode {
    use dsm_frontend::ide::Analysis;
    use dsm_frontend::source::{FsProvider, MemProvider};
    println!("## language server latency per keystroke (median of 50, 1 thread)\n");
    println!(
        "| spec | bytes (with imports) | check (ms) | hover on the last name (ms) |\n|---|---|---|---|"
    );
    for spec in specs {
        let Ok(text) = std::fs::read_to_string(spec) else {
            eprintln!("error: cannot read {}", spec.display());
            return ExitCode::from(1);
        };
        let provider = MemProvider {
            files: [(spec.clone(), text)].into_iter().collect(),
            fallback: Some(Box::new(FsProvider)),
        };
        let mut checks = vec![];
        let mut hovers = vec![];
        let mut bytes = 0;
        for _ in 0..50 {
            let t = Instant::now();
            let a = Analysis::new(spec, &provider);
            checks.push(t.elapsed().as_secs_f64() * 1e3);
            bytes = a.db.iter().map(|(_, f)| f.text.len()).sum();
            let t = Instant::now();
            if let Some(o) = a.occurrences().last() {
                std::hint::black_box(a.hover(o.file, o.span.start));
            }
            hovers.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        println!(
            "| {} | {bytes} | {:.2} | {:.3} |",
            spec.display(),
            median(&mut checks),
            median(&mut hovers)
        );
    }
    ExitCode::SUCCESS
}
