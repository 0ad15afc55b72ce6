//! `dsmc simulate`: a solved policy run against simulated products (hidden conditions
//! drawn from the policy's priors, or fixed with `--truth`): time distribution, success.

use super::common::{MAX_EPISODES, load_policy, print_json, usage};
use dsm_runtime::policy::PolicyFile;
use dsm_runtime::simulate;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    policy: PathBuf,
    /// Episodes to simulate (at most 1,000,000).
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Fix the hidden conditions instead of drawing them: the ones that hold, by name
    /// (comma-separated), or `none`.
    #[arg(long)]
    truth: Option<String>,
    /// Print the first episodes step by step (at most 20): each action, what the cell
    /// reported, its time and the belief after it, like the paper's hardware runs.
    #[arg(long)]
    trace: bool,
    #[arg(long)]
    json: bool,
}

/// Episodes `--trace` prints at most.
const MAX_TRACED: usize = 20;

/// One traced episode in words.
fn trace_text(i: usize, ep: &simulate::Episode) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let outcome = if ep.success { "success" } else { "failure" };
    let _ = writeln!(
        out,
        "episode {}: {outcome} after {:.1} s, destroyed value {:.1} s",
        i + 1,
        ep.time_s,
        ep.destroyed_value
    );
    for s in &ep.trace {
        let belief: Vec<String> = s
            .belief
            .iter()
            .map(|(n, p)| format!("{n} {:.0} %", 100.0 * p))
            .collect();
        let belief = if belief.is_empty() {
            String::new()
        } else {
            format!("  [{}]", belief.join(", "))
        };
        let _ = writeln!(
            out,
            "  {:>7.1} s  {} -> {} ({:.1} s){belief}",
            s.elapsed_s, s.action, s.observation, s.time_s
        );
    }
    out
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

impl Args {
    pub fn run(self) -> ExitCode {
        let (file, _) = match load_policy(&self.policy) {
            Ok(x) => x,
            Err(code) => return code,
        };
        let truth = match self
            .truth
            .as_deref()
            .map(|t| parse_truth(&file, t))
            .transpose()
        {
            Ok(t) => t,
            Err(e) => return usage(e),
        };
        if self.episodes == 0 {
            return usage("--episodes must be at least 1");
        }
        if self.episodes > MAX_EPISODES {
            return usage(format_args!(
                "--episodes {}: at most {MAX_EPISODES} (every episode is kept for the quantiles)",
                self.episodes
            ));
        }
        let cfg = simulate::Config {
            episodes: self.episodes,
            seed: self.seed,
            truth,
        };
        let exec = file.executor();
        let target = if std::io::stderr().is_terminal() && !self.json {
            ProgressDrawTarget::stderr()
        } else {
            ProgressDrawTarget::hidden()
        };
        let bar = ProgressBar::with_draw_target(Some(self.episodes as u64), target);
        if let Ok(style) =
            ProgressStyle::with_template("simulate {bar:40} {pos}/{len} episodes ({eta})")
        {
            bar.set_style(style);
        }
        let t = std::time::Instant::now();
        // Grown with the episodes run, not reserved for the count asked.
        let mut eps = Vec::new();
        // In chunks, so the bar moves; episodes stay the same whatever the chunking.
        const CHUNK: usize = 512;
        for start in (0..self.episodes).step_by(CHUNK) {
            let end = (start + CHUNK).min(self.episodes);
            eps.extend(simulate::episodes(&exec, &cfg, start..end));
            bar.set_position(end as u64);
        }
        bar.finish_and_clear();
        let secs = t.elapsed().as_secs_f64();
        let s = simulate::summarize(&file.graph, &eps);
        let traces: Vec<simulate::Episode> = if self.trace {
            (0..self.episodes.min(MAX_TRACED))
                .map(|i| simulate::traced(&exec, self.seed, i as u64, cfg.truth.as_deref()))
                .collect()
        } else {
            vec![]
        };
        if self.json {
            let mut v = serde_json::to_value(&s).unwrap_or_default();
            v["planner"] = serde_json::json!(file.planner);
            v["scenario"] = serde_json::json!(file.scenario);
            v["seed"] = serde_json::json!(self.seed);
            if self.trace {
                v["traces"] = serde_json::json!(
                    traces
                        .iter()
                        .map(|e| serde_json::json!({
                            "time_s": e.time_s,
                            "success": e.success,
                            "destroyed_value": e.destroyed_value,
                            "steps": e.trace,
                        }))
                        .collect::<Vec<_>>()
                );
            }
            print_json(&v);
        } else {
            for (i, ep) in traces.iter().enumerate() {
                print!("{}", trace_text(i, ep));
            }
            if self.trace && self.episodes > MAX_TRACED {
                println!(
                    "(traced the first {MAX_TRACED} of {} episodes)",
                    self.episodes
                );
            }
            println!(
                "{} on {} / {}, {} episodes (seed {}): time {:.1} s mean, {:.1} s std, p10 {:.1} / p50 {:.1} / p90 {:.1}; success {:.1} %; destroyed value {:.1} s",
                file.planner,
                file.graph.product,
                file.graph.system,
                s.episodes,
                self.seed,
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
}
