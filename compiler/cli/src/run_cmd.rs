//! `dsmc simulate` and `dsmc run`: a solved policy executed against a simulated product, a
//! person at a terminal, or a robot cell speaking the protocol (docs/protocol.md).

use dsm_runtime::policy::PolicyFile;
use dsm_runtime::session::Session;
use dsm_runtime::simulate;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::Path;
use std::process::ExitCode;

fn fail(message: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {message}");
    ExitCode::from(1)
}

/// A policy file and its text (the journal fingerprints the text).
pub fn load_policy(path: &Path) -> Result<(PolicyFile, String), ExitCode> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| fail(format!("cannot read {}: {e}", path.display())))?;
    let file =
        PolicyFile::from_json(&text).map_err(|e| fail(format!("{}: {e}", path.display())))?;
    Ok((file, text))
}

/// `--truth a,b`: the named hidden conditions hold, every other does not; `none`: none holds.
fn parse_truth(file: &PolicyFile, spec: &str) -> Result<Vec<bool>, String> {
    let g = &file.graph;
    let mut truth = vec![false; g.hidden.len()];
    if spec.trim() == "none" {
        return Ok(truth);
    }
    for name in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        match g.hidden.iter().position(|h| h.name == name) {
            Some(v) => truth[v] = true,
            None => {
                let names: Vec<&str> = g.hidden.iter().map(|h| h.name.as_str()).collect();
                return Err(format!(
                    "--truth: no hidden condition `{name}` (the policy's: {}; or `none`)",
                    if names.is_empty() {
                        "none".to_string()
                    } else {
                        names.join(", ")
                    }
                ));
            }
        }
    }
    Ok(truth)
}

pub struct SimulateArgs<'a> {
    pub policy: &'a Path,
    pub episodes: usize,
    pub seed: u64,
    pub truth: Option<&'a str>,
    pub json: bool,
}

pub fn simulate(args: SimulateArgs<'_>) -> ExitCode {
    let (file, _) = match load_policy(args.policy) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let truth = match args.truth.map(|t| parse_truth(&file, t)).transpose() {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if args.episodes == 0 {
        eprintln!("error: --episodes must be at least 1");
        return ExitCode::from(2);
    }
    let cfg = simulate::Config {
        episodes: args.episodes,
        seed: args.seed,
        truth,
    };
    let exec = file.executor();
    let target = if std::io::stderr().is_terminal() && !args.json {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(args.episodes as u64), target);
    if let Ok(style) =
        ProgressStyle::with_template("simulate {bar:40} {pos}/{len} episodes ({eta})")
    {
        bar.set_style(style);
    }
    let t = std::time::Instant::now();
    let mut eps = Vec::with_capacity(args.episodes);
    const CHUNK: usize = 512;
    for start in (0..args.episodes).step_by(CHUNK) {
        let end = (start + CHUNK).min(args.episodes);
        eps.extend(simulate::episodes(&exec, &cfg, start..end));
        bar.set_position(end as u64);
    }
    bar.finish_and_clear();
    let secs = t.elapsed().as_secs_f64();
    let s = simulate::summarize(&file.graph, &eps);
    if args.json {
        let mut v = serde_json::to_value(&s).unwrap_or_default();
        v["planner"] = serde_json::json!(file.planner);
        v["scenario"] = serde_json::json!(file.scenario);
        v["seed"] = serde_json::json!(args.seed);
        println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
    } else {
        println!(
            "{} on {} / {}, {} episodes (seed {}): time {:.1} s mean, {:.1} s std, p10 {:.1} / p50 {:.1} / p90 {:.1}; success {:.1} %; destroyed value {:.1} s",
            file.planner,
            file.graph.product,
            file.graph.system,
            s.episodes,
            args.seed,
            s.mean_time,
            s.std_time,
            s.p10,
            s.p50,
            s.p90,
            100.0 * s.success_rate,
            s.destroyed_value
        );
        for (a, n) in &s.first_actions {
            println!("  first action {a}: {n}");
        }
        eprintln!("({:.0} episodes/s)", s.episodes as f64 / secs.max(1e-9));
    }
    ExitCode::SUCCESS
}

pub enum Mode<'a> {
    Interactive,
    Stdio,
    Listen { addr: &'a str, allow_remote: bool },
}

pub struct RunArgs<'a> {
    pub policy: Option<&'a Path>,
    pub mode: Mode<'a>,
    pub journal: Option<&'a Path>,
    pub resume: Option<&'a Path>,
    pub timeline: Option<&'a Path>,
}

pub fn run(args: RunArgs<'_>) -> ExitCode {
    let policy_path = match (args.policy, args.resume) {
        (Some(p), _) => p.to_path_buf(),
        (None, Some(j)) => match Session::journal_policy(j) {
            Ok(p) => p,
            Err(e) => return fail(e),
        },
        (None, None) => {
            eprintln!("error: name a policy file (or --resume JOURNAL)");
            return ExitCode::from(2);
        }
    };
    let (file, text) = match load_policy(&policy_path) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let session = match args.resume {
        Some(j) => Session::resume(&file, &text, j),
        None => Session::new(&file, &policy_path, &text, args.journal),
    };
    let mut session = match session {
        Ok(s) => s,
        Err(e) => return fail(e),
    };
    let result = match args.mode {
        Mode::Interactive => {
            let stdin = std::io::stdin();
            dsm_runtime::interactive::run(&mut session, &mut stdin.lock(), &mut std::io::stdout())
        }
        Mode::Stdio => {
            let stdin = std::io::stdin();
            dsm_runtime::protocol::serve(&mut session, &mut stdin.lock(), &mut std::io::stdout())
                .map(|_| ())
        }
        Mode::Listen { addr, allow_remote } => {
            let listener = match std::net::TcpListener::bind(addr) {
                Ok(l) => l,
                Err(e) => return fail(format!("cannot listen on {addr}: {e}")),
            };
            let local = listener.local_addr().ok();
            if local.is_some_and(|a| !a.ip().is_loopback()) && !allow_remote {
                return fail(format!(
                    "{addr} is not a loopback address; a robot cell on the network needs --allow-remote"
                ));
            }
            if let Some(a) = local {
                eprintln!("listening on {a}");
            }
            dsm_runtime::protocol::listen(&mut session, &listener)
        }
    };
    if let Err(e) = result {
        return fail(e);
    }
    let report = session.report();
    if let Some(svg) = args.timeline {
        let title = format!("{} on {}", file.graph.product, file.graph.system);
        let text = dsm_runtime::timeline::svg(&title, &report);
        if let Err(e) = crate::write_atomic(svg, &text) {
            return fail(format!("cannot write {}: {e}", svg.display()));
        }
    }
    let line = serde_json::to_string(&report).unwrap_or_default();
    if matches!(args.mode, Mode::Stdio) {
        eprintln!("{line}");
    }
    if report.finished {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(3)
    }
}
