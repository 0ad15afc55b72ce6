//! The line-delimited JSON protocol between the runtime and a robot cell's controller
//! (docs/protocol.md). One JSON object per line each way; the runtime speaks first, asks for
//! one thing at a time, and answers every bad line with an `error` and carries on.

use crate::model::observation::Observation;
use crate::session::{Request, Session};
use serde_json::{Value, json};
use std::io::{self, BufRead, Write};

pub const PROTOCOL: &str = "dsm-run/1";

/// Lines longer than this are refused (and skipped to their end).
pub const MAX_LINE: usize = 64 * 1024;

/// How a conversation ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum End {
    /// The session is over (targets out, gave up, or aborted).
    Finished,
    /// The controller went away; the session can go on with the next one.
    Disconnected,
}

/// Reads one line of at most `MAX_LINE` bytes. `Ok(None)` at the end of input;
/// `Ok(Some(Err(n)))` for a line that was too long (its `n` bytes are skipped).
fn read_line(input: &mut impl BufRead) -> io::Result<Option<Result<String, usize>>> {
    let mut buf = Vec::new();
    let mut too_long = 0usize;
    loop {
        let chunk = input.fill_buf()?;
        if chunk.is_empty() {
            return Ok(match (buf.is_empty() && too_long == 0, too_long) {
                (true, _) => None,
                (false, 0) => Some(Ok(String::from_utf8_lossy(&buf).into_owned())),
                (false, n) => Some(Err(n)),
            });
        }
        let (take, done) = match chunk.iter().position(|&b| b == b'\n') {
            Some(i) => (i + 1, true),
            None => (chunk.len(), false),
        };
        if too_long == 0 && buf.len() + take <= MAX_LINE + 1 {
            buf.extend_from_slice(&chunk[..take]);
        } else {
            too_long += take + buf.len();
            buf.clear();
        }
        input.consume(take);
        if done {
            return Ok(Some(if too_long > 0 {
                Err(too_long)
            } else {
                Ok(String::from_utf8_lossy(&buf).into_owned())
            }));
        }
    }
}

fn send(out: &mut impl Write, v: &Value) -> io::Result<()> {
    let mut line = serde_json::to_string(v).unwrap_or_default();
    line.push('\n');
    out.write_all(line.as_bytes())?;
    out.flush()
}

fn error(code: &str, message: impl Into<String>) -> Value {
    json!({"type": "error", "code": code, "message": message.into()})
}

/// The message that asks for what the session needs.
pub fn request_message(s: &Session<'_>) -> Value {
    let g = s.graph();
    match s.next() {
        Request::Reading { step, reading } => {
            let d = &g.observers.direct[reading];
            let h = &g.hidden[d.variable];
            json!({
                "type": "inspect",
                "step": step,
                "observer": d.observer,
                "variable": h.name,
                "condition": h.kind,
                "part": g.parts[h.part].name,
            })
        }
        Request::Action { step, action } => {
            let a = s.progress.state().and_then(|st| action.find(g, st));
            json!({
                "type": "action",
                "step": step,
                "label": s.physical_label(action),
                "kind": action.kind,
                "part": action.part.map(|p| g.parts[s.progress.physical(p)].name.clone()),
                "tool": action.tool.map(|t| g.tools[t].clone()),
                "time_s": a.map(|a| a.time_s),
                "motion": a.and_then(|a| a.motion.clone()),
            })
        }
        Request::Done => {
            let mut v = serde_json::to_value(s.report()).unwrap_or_default();
            v["type"] = json!("done");
            v
        }
    }
}

/// The filter's belief: each hidden variable's marginal and the likely graph states.
pub fn belief_message(s: &Session<'_>) -> Value {
    let g = s.graph();
    let b = &s.progress.belief;
    let variables: Vec<Value> = g
        .hidden
        .iter()
        .enumerate()
        .map(|(v, h)| json!({"name": h.name, "probability": b.marginal(v)}))
        .collect();
    let states: Vec<Value> = b
        .mass
        .keys()
        .map(|&st| json!({"state": g.state_label(&g.states[st]), "probability": b.state_probability(st)}))
        .collect();
    json!({"type": "belief", "step": s.events.len(), "variables": variables, "states": states})
}

pub fn status_message(s: &Session<'_>) -> Value {
    let r = s.report();
    json!({
        "type": "status",
        "step": s.events.len(),
        "planner": s.file().planner,
        "product": s.graph().product,
        "system": s.graph().system,
        "time_used_s": r.time_s,
        "expected_remaining_s": s.expected_remaining().0,
        "finished": r.finished,
        "recovered": r.recovered,
        "destroyed": r.destroyed,
    })
}

pub fn hello_message(s: &Session<'_>) -> Value {
    json!({
        "type": "hello",
        "protocol": PROTOCOL,
        "product": s.graph().product,
        "system": s.graph().system,
        "planner": s.file().planner,
        "scenario": s.file().scenario,
        "observations": Observation::ALL.map(Observation::name),
    })
}

/// Converses with one controller until the session ends or the controller leaves.
pub fn serve(
    s: &mut Session<'_>,
    input: &mut impl BufRead,
    out: &mut impl Write,
) -> io::Result<End> {
    send(out, &hello_message(s))?;
    loop {
        send(out, &request_message(s))?;
        if s.next() == Request::Done {
            return Ok(End::Finished);
        }
        loop {
            let line = match read_line(input)? {
                None => return Ok(End::Disconnected),
                Some(Err(n)) => {
                    send(
                        out,
                        &error(
                            "too_long",
                            format!("a message of {n} bytes; the limit is {MAX_LINE}"),
                        ),
                    )?;
                    continue;
                }
                Some(Ok(l)) => l,
            };
            if line.trim().is_empty() {
                continue;
            }
            match handle(s, &line) {
                Reply::Advanced => break,
                Reply::Send(v) => send(out, &v)?,
            }
        }
    }
}

enum Reply {
    /// The session moved on: ask for the next thing.
    Advanced,
    /// An answer (a query's result or an error); the pending request stands.
    Send(Value),
}

fn handle(s: &mut Session<'_>, line: &str) -> Reply {
    let v: Value = match serde_json::from_str(line) {
        Ok(v) => v,
        Err(e) => return Reply::Send(error("bad_json", format!("not JSON: {e}"))),
    };
    let kind = v.get("type").and_then(Value::as_str).unwrap_or("");
    let step = v.get("step").and_then(Value::as_u64).map(|x| x as usize);
    let result = match kind {
        "status" => return Reply::Send(status_message(s)),
        "belief" => return Reply::Send(belief_message(s)),
        "abort" => s.abort(),
        "observation" => {
            let Some(step) = step else {
                return Reply::Send(error("bad_message", "an observation needs its `step`"));
            };
            let result = v.get("result").and_then(Value::as_str).unwrap_or("");
            let Some(z) = Observation::parse(result) else {
                return Reply::Send(error(
                    "bad_value",
                    format!(
                        "`result` must be one of {}, not `{result}`",
                        Observation::ALL.map(Observation::name).join(", ")
                    ),
                ));
            };
            s.report_observation(step, z)
        }
        "reading" => {
            let Some(step) = step else {
                return Reply::Send(error("bad_message", "a reading needs its `step`"));
            };
            let Some(said) = v.get("value").and_then(Value::as_bool) else {
                return Reply::Send(error(
                    "bad_value",
                    "a reading's `value` must be true or false",
                ));
            };
            s.report_reading(step, said)
        }
        "" => return Reply::Send(error("bad_message", "a message needs a `type`")),
        other => {
            return Reply::Send(error(
                "unknown_type",
                format!(
                    "unknown message type `{other}` (expected observation, reading, status, belief or abort)"
                ),
            ));
        }
    };
    match result {
        Ok(()) => Reply::Advanced,
        Err(e @ crate::session::SessionError::Belief(_)) => {
            Reply::Send(error("contradiction", e.to_string()))
        }
        Err(e @ crate::session::SessionError::Journal(_)) => {
            Reply::Send(error("journal", e.to_string()))
        }
        Err(e) => Reply::Send(error("unexpected", e.to_string())),
    }
}

/// Serves controllers on a TCP listener, one at a time, until the session ends.
pub fn listen(s: &mut Session<'_>, listener: &std::net::TcpListener) -> io::Result<()> {
    for stream in listener.incoming() {
        let stream = stream?;
        let mut input = io::BufReader::new(stream.try_clone()?);
        let mut out = io::BufWriter::new(stream);
        match serve(s, &mut input, &mut out) {
            Ok(End::Finished) => return Ok(()),
            // A controller that vanished mid-write is a disconnection too.
            Ok(End::Disconnected) | Err(_) => continue,
        }
    }
    Ok(())
}
