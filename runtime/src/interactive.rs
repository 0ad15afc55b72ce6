//! A person at a terminal plays the robot cell: each action is shown with its part, tool
//! and pull direction; the person types what happened; the belief and the time used are
//! shown after each step.

use crate::explain::direction_name;
use crate::model::graph::{Action, ActionKind, ActionResult, Graph};
use crate::model::observation::Observation;
use crate::session::{Request, Session};
use std::io::{self, BufRead, Write};

const HELP: &str = "answers: m = moved, n = not moved, a = absent, d = destroyed, x = cannot tell, \
t = detected, c = clear (an inspection); for a start reading y / n; b = belief, q = abort";

fn observation(answer: &str) -> Option<Observation> {
    Some(match answer {
        "m" | "moved" => Observation::Moved,
        "n" | "not_moved" | "not moved" => Observation::NotMoved,
        "a" | "absent" => Observation::Absent,
        "d" | "destroyed" => Observation::Destroyed,
        "x" | "none" => Observation::None,
        "t" | "detected" => Observation::Detected,
        "c" | "clear" => Observation::Clear,
        _ => return None,
    })
}

fn show_belief(s: &Session<'_>, out: &mut impl Write) -> io::Result<()> {
    let g = s.graph();
    for (v, h) in g.hidden.iter().enumerate() {
        writeln!(
            out,
            "    P({}) = {:.3}",
            h.name,
            s.progress.belief.marginal(v)
        )?;
    }
    let (rest, success) = s.expected_remaining();
    writeln!(
        out,
        "    time used: {:.1} s; expected remaining: {rest:.1} s (success {:.0} %)",
        s.time_used(),
        100.0 * success
    )
}

/// How the cell is to move: `, screwdriver along +z`, `, pull along +z for 100.0 mm`, `, cut
/// approaching along -z` (an unscrewing or cutting step travels no pulling distance).
fn motion_words(a: &Action, g: &Graph) -> String {
    let Some(m) = &a.motion else {
        return String::new();
    };
    let along = direction_name(m.pull);
    let tool = crate::model::key::ActionKey::of(a).tool_name(g);
    match a.kind {
        ActionKind::Destroy => format!(", cut approaching along {}", direction_name(m.approach)),
        ActionKind::Remove if m.distance_mm > 0.0 => {
            format!(", pull along {along} for {:.1} mm", m.distance_mm)
        }
        // A tool without a pulling distance (a screwdriver) works along the axis.
        ActionKind::Remove => format!(", {tool} along {along}"),
        ActionKind::GiveUp | ActionKind::Inspect => String::new(),
    }
}

/// The answers that fit an action: its possible results (`m/n/a`, `d` for a cut).
fn answers_for(a: &Action) -> String {
    let mut out: Vec<&str> = vec![];
    for o in &a.outcomes {
        let key = match o.result {
            ActionResult::Moved => "m",
            ActionResult::NotMoved => "n",
            ActionResult::Absent => "a",
            ActionResult::Destroyed => "d",
            ActionResult::GaveUp => "x",
            ActionResult::Detected => "t",
            ActionResult::Clear => "c",
        };
        if !out.contains(&key) {
            out.push(key);
        }
    }
    if a.kind == ActionKind::Remove && !out.contains(&"n") {
        // A cell may report a part that did not move even where the model rules it out.
        out.push("n");
    }
    out.join("/")
}

/// Runs the session at a terminal until it ends, the person aborts, or input ends.
pub fn run(s: &mut Session<'_>, input: &mut impl BufRead, out: &mut impl Write) -> io::Result<()> {
    run_echoing(s, input, out, false)
}

/// [`run`], writing each answer after its prompt when `echo` (input that is not a
/// terminal, whose typing nobody sees).
pub fn run_echoing(
    s: &mut Session<'_>,
    input: &mut impl BufRead,
    out: &mut impl Write,
    echo: bool,
) -> io::Result<()> {
    writeln!(out, "{HELP}")?;
    loop {
        let g = s.graph();
        let (step, prompt) = match s.next() {
            Request::Done => break,
            Request::Reading { step, reading } => {
                let d = &g.observers.direct[reading];
                (
                    step,
                    format!(
                        "step {step}: inspect with {}: is {} true? [y/n]",
                        d.observer, g.hidden[d.variable].name
                    ),
                )
            }
            Request::Action { step, action } => {
                let a = s.progress.state().and_then(|st| action.find(g, st));
                let motion = a.map_or(String::new(), |a| motion_words(a, g));
                let answers = a.map_or("m/n".to_string(), answers_for);
                (
                    step,
                    format!(
                        "step {step}: {}{motion} [{answers}]",
                        s.physical_label(action)
                    ),
                )
            }
        };
        writeln!(out, "{prompt}")?;
        write!(out, "> ")?;
        out.flush()?;
        // Memory grows with the line read, up to the protocol's cap: a stream without a
        // newline is skipped, not held.
        let line = match crate::protocol::read_line(input)? {
            None => {
                writeln!(out, "\n(input ended; the journal, if any, can be resumed)")?;
                return Ok(());
            }
            Some(Ok(line)) => line,
            Some(Err(n)) => {
                writeln!(
                    out,
                    "? a line of {n} bytes; the limit is {} bytes",
                    crate::protocol::MAX_LINE
                )?;
                continue;
            }
        };
        let answer = line.trim();
        if echo {
            writeln!(out, "{answer}")?;
        }
        let result = match (s.next(), answer) {
            (_, "b") => {
                show_belief(s, out)?;
                continue;
            }
            (_, "q") => s.abort(),
            (Request::Reading { .. }, "y" | "n") => s.report_reading(step, answer == "y"),
            (Request::Action { .. }, a) => match observation(a) {
                Some(z) => s.report_observation(step, z),
                None => {
                    writeln!(out, "? `{a}` is not an answer; {HELP}")?;
                    continue;
                }
            },
            _ => {
                writeln!(out, "? {HELP}")?;
                continue;
            }
        };
        match result {
            Ok(()) => show_belief(s, out)?,
            Err(e) => writeln!(out, "error: {e}")?,
        }
    }
    let r = s.report();
    writeln!(
        out,
        "{}: {:.1} s, recovered [{}], destroyed [{}]",
        if r.success {
            "done"
        } else if r.aborted {
            "aborted"
        } else {
            "failed"
        },
        r.time_s,
        r.recovered.join(", "),
        r.destroyed.join(", ")
    )
}
