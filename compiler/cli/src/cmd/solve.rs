//! `dsmc solve`: a product (compiled on the fly), a compiled graph, or a Cassandra `.pomdp`
//! file solved under a scenario's priors; the policy summarised, optionally written.

use super::common::{
    GeometryArgs, GiveUpArg, PlannerArgs, PlannerKind, cache_dir, check_destination, fail,
    graph_of, is_graph_file, note_input, print_json, read, render_failure, threshold, usage,
    write_json, write_output,
};
use dsm_builder::build::GraphOptions;
use dsm_pipeline::SolveSpecError;
use dsm_runtime::planner;
use dsm_runtime::policy::{PolicyFile, Progress, Rule};
use dsm_runtime::solve::exact;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(clap::Args)]
pub struct Args {
    /// A `.dsm` spec (compiled on the fly, psi cached) or a `.graph.json`.
    input: PathBuf,
    #[arg(long)]
    system: Option<String>,
    /// Whose priors; default: the conditions' declared priors.
    #[arg(long)]
    scenario: Option<String>,
    #[command(flatten)]
    planner: PlannerArgs,
    /// pbvi and sarsop on a product: the discount of the flat model; default 0.99, or higher
    /// where the graph needs it for stalling not to pay. Refused with the other planners,
    /// which do not discount by it, and with a .pomdp file, which declares its own.
    #[arg(long)]
    gamma: Option<f64>,
    /// When the plan may give up: never, unreachable (the paper) or economic; default: the
    /// product's `give_up`, else economic.
    #[arg(long, value_enum)]
    give_up: Option<GiveUpArg>,
    /// The paper's preq threshold: leave out removals whose chance of success under the
    /// scenario's priors is at most this (the graph is compiled with 0).
    #[arg(long, value_parser = threshold)]
    delta: Option<f64>,
    /// Write the policy (with its evaluation) as JSON.
    #[arg(short, long)]
    output: Option<PathBuf>,
    #[arg(long)]
    json: bool,
    /// Compiling a .dsm: one state for every order of interchangeable parts (exact planner).
    #[arg(long)]
    symmetry: bool,
    /// Compiling a .dsm: act on every part, also those that cannot matter for the targets.
    #[arg(long)]
    all_parts: bool,
    /// Compiling a .dsm: states beyond this are an error, not an out-of-memory (on demand:
    /// states made).
    #[arg(long, default_value_t = 200_000)]
    max_states: usize,
    /// Exact planner on a .dsm: build the whole reachable graph first instead of only the
    /// states the search needs (same policy; for comparison and export).
    #[arg(long)]
    full_graph: bool,
    /// Exact planner: weigh every action at no more than this many beliefs, then complete
    /// the policy by best bounds and report how far from optimal it may be (work, not time:
    /// the same policy on any machine).
    #[arg(long)]
    max_expansions: Option<usize>,
    /// A .pomdp file: the most memory (MiB) its tables may take, estimated from the sizes
    /// it declares before any is allocated (default 2048). Refused with a product, whose
    /// flat model `--max-states` bounds.
    #[arg(long)]
    memory: Option<usize>,
    #[command(flatten)]
    geometry: GeometryArgs,
}

impl Args {
    /// Why `--gamma` would not act here: only the point-based planners discount, and only
    /// on a product's flat model (a `.pomdp` file declares its own discount).
    fn gamma_refused(&self, pomdp_file: bool) -> Option<String> {
        if pomdp_file {
            return Some(
                "`--gamma`: a .pomdp file declares its own discount (its `discount:` line)".into(),
            );
        }
        match self.planner.planner {
            PlannerKind::Pbvi | PlannerKind::Sarsop => None,
            _ => Some(format!(
                "`--gamma` is the discount of the point-based planners' flat model (`--planner pbvi` or `sarsop`), which this planner does not use: the exact and deterministic planners maximise the undiscounted total reward, Q-learning trains at the paper's 0.99, and every `value` is reported at discount {}",
                dsm_runtime::solve::DISCOUNT
            )),
        }
    }

    pub fn run(self) -> ExitCode {
        if self.max_expansions.is_some() && !matches!(self.planner.planner, PlannerKind::Exact) {
            return usage(
                "`--max-expansions` is the exact planner's budget: use it with `--planner exact`",
            );
        }
        // The input itself, a link or a FIFO as the output is refused before the work.
        if let Some(out) = &self.output {
            note_input(&self.input);
            if let Err(code) = check_destination(out) {
                return code;
            }
        }
        let pomdp_file = self
            .input
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("pomdp"));
        if let Some(why) = self.gamma.and_then(|_| self.gamma_refused(pomdp_file)) {
            return usage(why);
        }
        if self.memory.is_some() && !pomdp_file {
            return usage(
                "`--memory` bounds a .pomdp file's tables; a product's flat model is bounded by `--max-states`",
            );
        }
        if pomdp_file {
            return self.solve_pomdp_file();
        }
        let opts = GraphOptions {
            symmetry: self.symmetry,
            all_parts: self.all_parts,
            max_states: self.max_states,
            ..GraphOptions::default()
        };
        if matches!(self.planner.planner, PlannerKind::Exact)
            && !is_graph_file(&self.input)
            && !self.symmetry
            && !self.full_graph
            && self.delta.is_none()
        {
            return self.solve_on_demand(opts);
        }
        let mut g = match graph_of(
            &self.input,
            self.system.as_deref(),
            self.geometry.options(),
            opts,
        ) {
            Ok(g) => g,
            Err(code) => return code,
        };
        let scenario = self.scenario.as_deref();
        if let Some(mode) = self.give_up {
            g.give_up = mode.mode();
        }
        if let (Some(delta), Some(priors)) = (self.delta, g.priors(scenario)) {
            g = g.with_preq(&priors, delta);
        }
        if g.priors(scenario).is_none() {
            let names: Vec<&str> = g.scenarios.iter().map(|s| s.name.as_str()).collect();
            return usage(format_args!(
                "no scenario `{}` (scenarios: {})",
                scenario.unwrap_or(""),
                names.join(", ")
            ));
        }
        let gamma = self.gamma.unwrap_or_else(|| {
            dsm_runtime::export::flat_discount(&g, dsm_runtime::solve::DISCOUNT)
        });
        if matches!(
            self.planner.planner,
            PlannerKind::Pbvi | PlannerKind::Sarsop
        ) {
            if let Some(w) = dsm_runtime::export::discount_warning(&g, gamma) {
                eprintln!("warning: {w}");
            }
        }
        let planner = match self.planner.planner {
            PlannerKind::Exact => Box::new(planner::ExactWithin(self.search())),
            _ => self.planner.planner(gamma),
        };
        let file = match planner::solve(planner.as_ref(), &g, scenario) {
            Ok(f) => f,
            Err(e) => return fail(e),
        };
        if let Some(out) = &self.output {
            if let Err(code) = write_output(out, &file.to_json()) {
                return code;
            }
        }
        self.report(&file, None);
        ExitCode::SUCCESS
    }

    /// The exact planner's budget from the flags.
    fn search(&self) -> exact::Options {
        exact::Options {
            max_expansions: self.max_expansions,
        }
    }

    /// The exact planner on a spec, the graph made as its search needs it.
    fn solve_on_demand(&self, graph: GraphOptions) -> ExitCode {
        let options = dsm_pipeline::CompileOptions {
            geometry: self.geometry.options(),
            graph,
            cache_dir: cache_dir(&self.input, true),
        };
        let scenario = self.scenario.as_deref();
        let solved = match dsm_pipeline::solve_spec_on_demand_with(
            crate::world(),
            &self.input,
            self.system.as_deref(),
            scenario,
            self.give_up.map(GiveUpArg::mode),
            &options,
            self.search(),
        ) {
            Ok(s) => s,
            Err(SolveSpecError::Failed(f)) => {
                render_failure(&f);
                return ExitCode::from(1);
            }
            Err(SolveSpecError::UnknownScenario { name, available }) => {
                return usage(format_args!(
                    "no scenario `{name}` (scenarios: {})",
                    available.join(", ")
                ));
            }
            Err(SolveSpecError::Solve(e)) => return fail(e),
        };
        super::common::render_input_warnings(&solved.warnings, &solved.db);
        if let Some(out) = &self.output {
            if let Err(code) = write_output(out, &solved.file.to_json()) {
                return code;
            }
        }
        self.report(
            &solved.file,
            Some((solved.states_made, solved.states_expanded)),
        );
        ExitCode::SUCCESS
    }

    /// The summary line, or the documented JSON; `states`: (made, expanded) when the graph
    /// was made on demand.
    fn report(&self, file: &PolicyFile, states: Option<(usize, usize)>) {
        let g = &file.graph;
        let scenario = self.scenario.as_deref();
        if self.json {
            let mut v = policy_summary(file);
            if let Some((made, expanded)) = states {
                v["states_made"] = serde_json::json!(made);
                v["states_expanded"] = serde_json::json!(expanded);
            }
            v["peak_memory_mb"] = serde_json::json!(peak_memory_mb());
            print_json(&v);
        } else {
            let e = file.evaluation;
            let bounds = match (file.lower, file.upper, &file.rule) {
                (Some(l), Some(u), _) => format!(", discounted value in [{l:.1}, {u:.1}]"),
                (
                    _,
                    _,
                    Rule::Exact {
                        decisions,
                        error_bound,
                        ..
                    },
                ) if decisions.iter().any(|d| !d.marginals.is_empty()) => {
                    format!(", error bound {error_bound:.1e}")
                }
                _ => String::new(),
            };
            super::common::say(format_args!(
                "{} on {} / {}, scenario {}: expected time {:.1} s (std {:.1} s), success {:.1} %, value {:.1}{bounds} ({})",
                file.planner,
                g.product,
                g.system,
                scenario.unwrap_or("(declared priors)"),
                e.expected_time,
                e.std_time,
                100.0 * e.success_probability,
                e.value,
                file.evaluation_method,
            ));
            if let Some((made, expanded)) = states {
                super::common::say(format_args!(
                    "on demand: {made} states made, {expanded} expanded (`--full-graph` builds every reachable one)"
                ));
            }
            if let Rule::Exact {
                search: Some(s), ..
            } = &file.rule
                && !s.complete
            {
                let lower = e.total_reward;
                super::common::say(format_args!(
                    "not proven optimal: the budget (--max-expansions) ran out after {} beliefs; the optimal total reward is at most {:.3}, this policy's is {lower:.3} (gap {:.3}, {:.2} %); {} beliefs past the budget follow their best-bound action",
                    s.expansions,
                    s.upper,
                    s.upper - lower,
                    100.0 * relative_gap(lower, s.upper),
                    s.completions,
                ));
            }
        }
    }

    /// `dsmc solve MODEL.pomdp --planner pbvi`: a Cassandra file solved at its start belief.
    fn solve_pomdp_file(&self) -> ExitCode {
        let text = match read(&self.input) {
            Ok(t) => t,
            Err(e) => return fail(e),
        };
        let mut limits = dsm_runtime::pomdp::PomdpLimits::default();
        if let Some(mb) = self.memory {
            limits.memory_bytes = mb.saturating_mul(1 << 20);
        }
        let model = match dsm_runtime::pomdp::parse_with(&text, limits) {
            Ok(m) => m,
            Err(e) => return fail(format_args!("{}: {e}", self.input.display())),
        };
        match self.planner.planner {
            PlannerKind::Pbvi => self.pbvi_report(&model),
            PlannerKind::Sarsop => self.sarsop_report(&model),
            _ => usage("a .pomdp file is solved with `--planner sarsop` or `--planner pbvi`"),
        }
    }

    /// SARSOP's bounds at the file's start belief (the whole file one block).
    fn sarsop_report(&self, model: &dsm_runtime::pomdp::Pomdp) -> ExitCode {
        let t = Instant::now();
        let p =
            match dsm_runtime::solve::sarsop::solve(model, self.planner.sarsop(Default::default()))
            {
                Ok(p) => p,
                Err(e) => return fail(e),
            };
        let summary = serde_json::json!({
            "planner": "sarsop",
            "product": serde_json::Value::Null,
            "scenario": self.scenario,
            "discount": model.discount,
            "value": p.lower,
            "lower": p.lower,
            "upper": p.upper,
            "gap": p.gap(),
            "converged": p.converged,
            "backups": p.backups,
            "trials": p.trials,
            "alpha_vectors": p.alphas.len(),
            "upper_points": p.points,
            "first_action": p.action(&model.start).map(|a| model.actions[a].clone()),
            "solve_ms": t.elapsed().as_secs_f64() * 1e3,
        });
        let alphas: Vec<serde_json::Value> = p
            .alphas
            .iter()
            .map(|a| serde_json::json!({"action": model.actions[a.action], "vector": a.values}))
            .collect();
        let text = format!(
            "sarsop: value at the start belief in [{:.4}, {:.4}], gap {:.2e} (discount {}), {} backups, {} alpha vectors{}",
            p.lower,
            p.upper,
            p.gap(),
            model.discount,
            p.backups,
            p.alphas.len(),
            if p.converged {
                ""
            } else {
                "; stopped by --max-backups before the target gap"
            }
        );
        let extra = serde_json::json!({"floor": p.floor, "alphas": alphas});
        self.flat_report(&summary, extra, &text)
    }

    /// PBVI's bounds at the file's start belief; a flat file names no product.
    fn pbvi_report(&self, model: &dsm_runtime::pomdp::Pomdp) -> ExitCode {
        let t = Instant::now();
        let p = match dsm_runtime::solve::pbvi::solve(model, Default::default()) {
            Ok(p) => p,
            Err(e) => return fail(e),
        };
        let summary = serde_json::json!({
            "planner": "pbvi",
            "product": serde_json::Value::Null,
            "scenario": self.scenario,
            "discount": model.discount,
            "value": p.lower,
            "lower": p.lower,
            "upper": p.upper,
            "beliefs": p.beliefs,
            "alpha_vectors": p.alphas.len(),
            "first_action": p.action(&model.start).map(|a| model.actions[a].clone()),
            "solve_ms": t.elapsed().as_secs_f64() * 1e3,
        });
        let alphas: Vec<serde_json::Value> = p
            .alphas
            .iter()
            .map(|(a, v)| serde_json::json!({"action": model.actions[*a], "vector": v}))
            .collect();
        let text = format!(
            "pbvi: value at the start belief in [{:.4}, {:.4}] (discount {}), {} beliefs",
            p.lower, p.upper, model.discount, p.beliefs
        );
        self.flat_report(&summary, serde_json::json!({"alphas": alphas}), &text)
    }

    /// A flat model's solution: `-o` writes the summary with `extra` (the vectors), then
    /// the summary as JSON or the line of text.
    fn flat_report(
        &self,
        summary: &serde_json::Value,
        extra: serde_json::Value,
        text: &str,
    ) -> ExitCode {
        if let Some(out) = &self.output {
            let mut doc = summary.clone();
            if let (Some(d), serde_json::Value::Object(e)) = (doc.as_object_mut(), extra) {
                d.extend(e);
            }
            if let Err(code) = write_json(out, &doc) {
                return code;
            }
        }
        if self.json {
            print_json(summary);
        } else {
            super::common::say(format_args!("{text}"));
        }
        ExitCode::SUCCESS
    }
}

/// The gap as a fraction of the bound's magnitude (0 when both are 0).
fn relative_gap(lower: f64, upper: f64) -> f64 {
    let scale = lower.abs().max(upper.abs());
    if scale > 0.0 {
        (upper - lower) / scale
    } else {
        0.0
    }
}

/// This process's peak resident memory in MB (Linux's VmHWM), `None` where it is not known.
fn peak_memory_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// The documented summary of a policy (docs/planners.md): what `solve --json` prints.
pub fn policy_summary(file: &PolicyFile) -> serde_json::Value {
    let g = &file.graph;
    let exec = file.executor();
    let first = exec.act(&Progress::new(file)).map(|k| k.label(g));
    let mut v = serde_json::json!({
        "planner": file.planner,
        "product": g.product,
        "system": g.system,
        "scenario": file.scenario,
        "value": file.evaluation.value,
        // The discount of `value`, whatever the planner (the flat planners' own bounds are
        // at `model_discount`).
        "discount": dsm_runtime::solve::DISCOUNT,
        "total_reward": file.evaluation.total_reward,
        "expected_time": file.evaluation.expected_time,
        "std_time": file.evaluation.std_time,
        "success_probability": file.evaluation.success_probability,
        "lower": file.lower,
        "upper": file.upper,
        "evaluation_method": file.evaluation_method,
        "first_action": first,
        "give_up": g.give_up.name(),
        "solve_ms": file.solve_ms,
    });
    if let Rule::Exact {
        branches,
        decisions,
        error_bound,
        search,
    } = &file.rule
    {
        // The exact search's bounds are on the optimal expected total reward.
        if let Some(s) = search {
            let lower = file.evaluation.total_reward;
            v["lower"] = serde_json::json!(lower);
            v["upper"] = serde_json::json!(s.upper);
            v["gap"] = serde_json::json!(s.upper - lower);
            v["relative_gap"] = serde_json::json!(relative_gap(lower, s.upper));
            v["bounds_on"] = serde_json::json!("total_reward");
            v["optimal"] = serde_json::json!(s.complete);
            v["expansions"] = serde_json::json!(s.expansions);
            v["completions"] = serde_json::json!(s.completions);
        }
        // Tools that fail at random: how far the value may be from the truth.
        if decisions.iter().any(|d| !d.marginals.is_empty()) {
            v["error_bound"] = serde_json::json!(error_bound);
        }
        v["first_actions"] = serde_json::json!(
            branches
                .iter()
                .enumerate()
                .map(|(b, br)| {
                    let a = decisions
                        .iter()
                        .find(|d| d.branch == b && d.state == g.start && d.known_vars.is_empty())
                        .and_then(|d| d.action)
                        .map(|a| g.action_label(&g.actions[a]));
                    serde_json::json!({"readings": br.readings, "probability": br.probability, "action": a})
                })
                .collect::<Vec<_>>()
        );
        v["decisions"] = serde_json::json!(decisions.len());
    }
    if let (Some(l), Some(u)) = (file.lower, file.upper) {
        v["gap"] = serde_json::json!(u - l);
        v["bounds_on"] = serde_json::json!("value");
    }
    if let Rule::Pbvi { discount, .. } | Rule::Sarsop { discount, .. } = &file.rule {
        v["model_discount"] = serde_json::json!(discount);
    }
    if let Rule::Sarsop {
        backups,
        converged,
        alphas,
        ..
    } = &file.rule
    {
        v["backups"] = serde_json::json!(backups);
        v["converged"] = serde_json::json!(converged);
        v["alpha_vectors"] = serde_json::json!(alphas.len());
    }
    v
}
