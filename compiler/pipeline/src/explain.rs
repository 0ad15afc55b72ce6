//! `dsmc explain`: a product's plan in words - per target the cheapest way to it and what
//! waits for what (from the graph), why a target stays out of reach (from the geometry,
//! when the spec was compiled here), and why the solved policy decides as it does (from
//! the runtime's comparison of each decision with its best alternative).
//!
//! This module only assembles and words what `dsm_runtime::explain` and
//! `dsm_builder::reach` compute; the CLI prints the text or the JSON.

use dsm_frontend::error::CheckError;
use dsm_runtime::explain::{self, Choice, Decisions, TargetPlan, Worth};
use dsm_runtime::model::graph::Graph;
use dsm_runtime::policy::PolicyFile;
use dsm_runtime::solve::Evaluation;
use serde::Serialize;
use std::fmt::Write;

/// A target that no plan removes, and the chain of parts that holds it (empty when only
/// the graph is known).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Held {
    pub target: String,
    pub reasons: Vec<String>,
}

/// Everything `dsmc explain` says.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Explanation {
    pub product: String,
    pub system: String,
    pub scenario: Option<String>,
    pub planner: String,
    pub evaluation: Evaluation,
    pub targets: Vec<TargetPlan>,
    pub held: Vec<Held>,
    /// Tools with an envelope (`reach:`) that cannot reach a part they would take, and
    /// the parts in the way (when the spec was compiled here; `Compiled::out_of_reach`).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub out_of_reach: Vec<String>,
    /// The policy's decisions and why; `Err` says why they could not be compared.
    pub decisions: Result<Decisions, String>,
}

/// The chains that hold unreachable targets, from a compilation's warnings.
pub fn held_from(warnings: &[CheckError]) -> Vec<Held> {
    warnings
        .iter()
        .filter_map(|w| match w {
            CheckError::TargetNeverRemoved { part, reasons, .. } => Some(Held {
                target: part.clone(),
                reasons: reasons.clone(),
            }),
            _ => None,
        })
        .collect()
}

/// The explanation of a solved policy over its graph; `held` from [`held_from`] when the
/// spec was compiled here.
pub fn explain(policy: &PolicyFile, held: Vec<Held>) -> Explanation {
    let g: &Graph = &policy.graph;
    Explanation {
        product: g.product.clone(),
        system: g.system.clone(),
        scenario: policy.scenario.clone(),
        planner: policy.planner.clone(),
        evaluation: policy.evaluation,
        targets: explain::targets(g, &policy.priors),
        held,
        out_of_reach: vec![],
        decisions: explain::decisions(policy).map_err(|e| e.to_string()),
    }
}

fn pct(p: f64) -> String {
    format!("{:.1} %", 100.0 * p)
}

/// `222.0 s expected (102.0 s of work, 120.0 s of value destroyed)`.
fn worth(w: &Worth) -> String {
    let mut parts = vec![format!("{:.1} s of work", w.time_s)];
    if w.destroyed_s > 0.05 {
        parts.push(format!("{:.1} s of value destroyed", w.destroyed_s));
    }
    if w.lost_s > 0.05 {
        parts.push(format!("{:.1} s of targets given up", w.lost_s));
    }
    if w.success < 1.0 - 1e-9 {
        parts.push(format!("success {}", pct(w.success)));
    }
    format!("{:.1} s expected ({})", w.cost_s, parts.join(", "))
}

/// An action with its worth and, when it can go more than one way, how.
fn choice(c: &Choice) -> String {
    if c.action == "give up" {
        return format!("give up: {:.1} s, the targets' value, lost", c.worth.cost_s);
    }
    let mut s = format!("{}: {}", c.action, worth(&c.worth));
    if c.outcomes.len() > 1 {
        let ways: Vec<String> = c
            .outcomes
            .iter()
            .map(|(r, p)| format!("{} {}", r.replace('_', " "), pct(*p)))
            .collect();
        let _ = write!(s, ", {}", ways.join(" / "));
    }
    s
}

fn target_text(out: &mut String, t: &TargetPlan, held: Option<&Held>, system: &str) {
    let _ = writeln!(out, "{} (target, worth {:.1} s):", t.part, t.value_s);
    if !t.reachable {
        let _ = writeln!(out, "  cannot be removed intact on system {system}.");
        match held.filter(|h| !h.reasons.is_empty()) {
            Some(h) => h.reasons.iter().for_each(|r| {
                let _ = writeln!(out, "  - {r}");
            }),
            None => {
                let _ = writeln!(
                    out,
                    "  no state of the graph removes it (explain the spec to name the parts that hold it)"
                );
            }
        }
        return;
    }
    let when = if t.needs_condition {
        "only if some condition holds"
    } else {
        "no condition holding"
    };
    let _ = writeln!(out, "  the cheapest way, {when}: {:.1} s", t.cost_s);
    for (i, s) in t.steps.iter().enumerate() {
        let along = s
            .direction
            .as_ref()
            .map(|d| format!(" along {d}"))
            .unwrap_or_default();
        let counting = if s.action.starts_with("destroy") {
            "tool change, placing and the part's value"
        } else {
            "tool change and placing"
        };
        let _ = writeln!(
            out,
            "  {}. {}{along}: {:.1} s, {:.1} s counting {counting}",
            i + 1,
            s.action,
            s.time_s,
            s.cost_s
        );
    }
    for (p, first) in &t.waits_for {
        let _ = writeln!(out, "  {p} waits for {}", first.join(", "));
    }
    if !t.risks.is_empty() {
        let r: Vec<String> = t
            .risks
            .iter()
            .map(|(n, p)| format!("{n} (prior {})", pct(*p)))
            .collect();
        let _ = writeln!(out, "  conditions on the way: {}", r.join(", "));
    }
}

fn decision_text(out: &mut String, d: &explain::Why, first: bool) {
    let mut head = if first {
        "first decision".to_string()
    } else {
        format!(
            "after {} ({} of runs)",
            d.after.last().map_or("", String::as_str),
            pct(d.probability)
        )
    };
    if first && !d.readings.is_empty() {
        let _ = write!(
            head,
            " when {} ({} of runs)",
            d.readings.join(", "),
            pct(d.probability)
        );
    }
    let known: Vec<String> = d
        .belief
        .iter()
        .filter(|(_, p)| *p == 1.0)
        .map(|(n, _)| n.clone())
        .collect();
    if !known.is_empty() && !first {
        let _ = write!(head, ", known: {}", known.join(", "));
    }
    let _ = writeln!(out, "{head}:");
    let verdict = if d.optimal {
        "chosen"
    } else {
        "chosen (not the optimum)"
    };
    let _ = writeln!(out, "  {verdict}: {}", choice(&d.chosen));
    match &d.alternative {
        Some(a) => {
            let tie = if (a.worth.cost_s - d.chosen.worth.cost_s).abs() < 1e-9 {
                " (as good)"
            } else {
                ""
            };
            let _ = writeln!(out, "  best alternative{tie}: {}", choice(a));
        }
        None => {
            let _ = writeln!(out, "  no alternative: every other action only loops");
        }
    }
}

impl Explanation {
    /// The explanation in words.
    pub fn text(&self) -> String {
        let mut out = String::new();
        let scenario = self.scenario.as_deref().unwrap_or("(declared priors)");
        let _ = writeln!(
            out,
            "{} on system {}, scenario {scenario}\n",
            self.product, self.system
        );
        for t in &self.targets {
            let held = self.held.iter().find(|h| h.target == t.part);
            target_text(&mut out, t, held, &self.system);
        }
        if !self.out_of_reach.is_empty() {
            let _ = writeln!(out, "\nout of reach (tool envelopes):");
            for r in &self.out_of_reach {
                let _ = writeln!(out, "  - {r}");
            }
        }
        let e = &self.evaluation;
        let _ = writeln!(
            out,
            "\nthe {} policy: expected time {:.1} s (std {:.1} s), success {}",
            self.planner,
            e.expected_time,
            e.std_time,
            pct(e.success_probability)
        );
        match &self.decisions {
            Err(why) => {
                let _ = writeln!(out, "decisions not compared: {why}");
            }
            Ok(d) => {
                for w in &d.decisions {
                    decision_text(&mut out, w, w.after.is_empty());
                }
                if d.more > 0 {
                    let _ = writeln!(
                        out,
                        "... and {} more decisions after uncertain outcomes",
                        d.more
                    );
                }
            }
        }
        out
    }

    /// The explanation as JSON (docs/planners.md).
    pub fn json(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).unwrap_or_default();
        if let Err(e) = &self.decisions {
            v["decisions"] = serde_json::json!({ "error": e });
        } else if let Some(ok) = v.get_mut("decisions").and_then(|d| d.get_mut("Ok")) {
            let ok = ok.take();
            v["decisions"] = ok;
        }
        v
    }
}
