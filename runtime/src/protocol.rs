//! The line-delimited JSON protocol between the runtime and a robot cell's controller
//! (docs/protocol.md). One JSON object per line each way; the runtime speaks first, asks for
//! one thing at a time, and answers every bad line with an `error` and carries on.

use crate::model::observation::Observation;
use crate::session::{Request, Session};
use serde_json::{Value, json};
use std::io::{self, BufRead, Write};

pub const PROTOCOL: &str = "dsm-run/1";

/// Lines longer than this are refused (and skipped to their end), in the protocol and in
/// interactive runs alike.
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
pub(crate) fn read_line(input: &mut impl BufRead) -> io::Result<Option<Result<String, usize>>> {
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
                "tool": action.tool.map(|_| action.tool_name(g)),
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

/// A controller's message, validated ([`parse_message`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Message {
    Status,
    Belief,
    Abort,
    Observation { step: usize, result: Observation },
    Reading { step: usize, value: bool },
}

/// Why a controller's line is not a message: the protocol's error `code`, the `field` at
/// fault (`(line)` for a line that is not a JSON object) and what is wrong.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct MessageError {
    pub code: &'static str,
    pub field: &'static str,
    pub message: String,
}

fn bad(code: &'static str, field: &'static str, message: impl Into<String>) -> MessageError {
    MessageError {
        code,
        field,
        message: message.into(),
    }
}

/// The validator of the controller's messages: one JSON object with a known `type` and the
/// fields that type needs, each of the right type and in range.
pub fn parse_message(line: &str) -> Result<Message, MessageError> {
    let v: Value = serde_json::from_str(line)
        .map_err(|e| bad("bad_json", "(line)", format!("not JSON: {e}")))?;
    if !v.is_object() {
        return Err(bad("bad_json", "(line)", "a message is a JSON object"));
    }
    let step = |what: &str| -> Result<usize, MessageError> {
        match v.get("step") {
            None => Err(bad(
                "bad_message",
                "step",
                format!("{what} needs its `step`"),
            )),
            Some(x) => x
                .as_u64()
                .and_then(|x| usize::try_from(x).ok())
                .ok_or_else(|| {
                    bad(
                        "bad_value",
                        "step",
                        format!("`step` must be a non-negative integer, not {x}"),
                    )
                }),
        }
    };
    match v.get("type") {
        None => return Err(bad("bad_message", "type", "a message needs a `type`")),
        Some(t) if !t.is_string() => {
            return Err(bad(
                "bad_message",
                "type",
                format!("`type` must be a string, not {t}"),
            ));
        }
        _ => {}
    }
    match v["type"].as_str().unwrap_or_default() {
        "status" => Ok(Message::Status),
        "belief" => Ok(Message::Belief),
        "abort" => Ok(Message::Abort),
        "observation" => {
            let step = step("an observation")?;
            let result = v.get("result").and_then(Value::as_str);
            let Some(z) = result.and_then(Observation::parse) else {
                return Err(bad(
                    "bad_value",
                    "result",
                    format!(
                        "`result` must be one of {}, not {}",
                        Observation::ALL.map(Observation::name).join(", "),
                        v.get("result").map_or("nothing".into(), Value::to_string)
                    ),
                ));
            };
            Ok(Message::Observation { step, result: z })
        }
        "reading" => {
            let step = step("a reading")?;
            let Some(value) = v.get("value").and_then(Value::as_bool) else {
                return Err(bad(
                    "bad_value",
                    "value",
                    "a reading's `value` must be true or false",
                ));
            };
            Ok(Message::Reading { step, value })
        }
        other => Err(bad(
            "unknown_type",
            "type",
            format!(
                "unknown message type `{other}` (expected observation, reading, status, belief or abort)"
            ),
        )),
    }
}

fn handle(s: &mut Session<'_>, line: &str) -> Reply {
    let result = match parse_message(line) {
        Err(e) => {
            return Reply::Send(
                json!({"type": "error", "code": e.code, "field": e.field, "message": e.message}),
            );
        }
        Ok(Message::Status) => return Reply::Send(status_message(s)),
        Ok(Message::Belief) => return Reply::Send(belief_message(s)),
        Ok(Message::Abort) => s.abort(),
        Ok(Message::Observation { step, result }) => s.report_observation(step, result),
        Ok(Message::Reading { step, value }) => s.report_reading(step, value),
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

/// How long a controller may stay silent before it is taken for gone (a half-open
/// connection, a controller that hung): the session then waits for the next one. A
/// controller busy with a long action keeps the connection with `status` messages.
pub const IDLE_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(300);

/// Whether an address is this machine's: 127.0.0.0/8, ::1, or IPv4-mapped loopback
/// (`::ffff:127.0.0.1`, what a dual-stack socket reports for an IPv4 loopback peer).
pub fn is_loopback(ip: std::net::IpAddr) -> bool {
    match ip {
        std::net::IpAddr::V4(v4) => v4.is_loopback(),
        std::net::IpAddr::V6(v6) => {
            v6.is_loopback() || v6.to_ipv4_mapped().is_some_and(|v4| v4.is_loopback())
        }
    }
}

/// The addresses `--listen ADDR` names, refused before anything is bound when one is not
/// loopback and the user did not allow remote controllers (a robot cell obeys whoever
/// connects).
pub fn listen_addresses(
    addr: &str,
    allow_remote: bool,
) -> Result<Vec<std::net::SocketAddr>, String> {
    use std::net::ToSocketAddrs;
    let addrs: Vec<std::net::SocketAddr> = addr
        .to_socket_addrs()
        .map_err(|e| format!("cannot listen on {addr}: {e}"))?
        .collect();
    if addrs.is_empty() {
        return Err(format!("cannot listen on {addr}: it names no address"));
    }
    if !allow_remote && let Some(a) = addrs.iter().find(|a| !is_loopback(a.ip())) {
        return Err(format!(
            "{addr} ({}) is not a loopback address; a robot cell on the network needs --allow-remote",
            a.ip()
        ));
    }
    Ok(addrs)
}

/// Serves controllers on a TCP listener, one at a time, until the session ends; a
/// controller silent for [`IDLE_TIMEOUT`] is disconnected.
pub fn listen(s: &mut Session<'_>, listener: &std::net::TcpListener) -> io::Result<()> {
    listen_with(s, listener, IDLE_TIMEOUT)
}

/// [`listen`] with another idle timeout.
pub fn listen_with(
    s: &mut Session<'_>,
    listener: &std::net::TcpListener,
    idle: std::time::Duration,
) -> io::Result<()> {
    for stream in listener.incoming() {
        let Ok(stream) = stream else {
            // A connection that failed before it was accepted (or no file descriptor left):
            // wait a moment, then for the next.
            std::thread::sleep(std::time::Duration::from_millis(50));
            continue;
        };
        // Reads and writes that wait longer end the conversation, not the session.
        if stream.set_read_timeout(Some(idle)).is_err()
            || stream.set_write_timeout(Some(idle)).is_err()
        {
            continue;
        }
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
