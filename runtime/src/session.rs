//! One disassembly in progress, driven from outside (a person, a robot cell): it asks for
//! the start readings, then for one action at a time, and takes the reports back. Every
//! accepted report is appended to a journal and flushed to disk before the session moves on,
//! so a crash loses no acknowledged step and `resume` rebuilds the exact belief.

use crate::belief::BeliefError;
use crate::model::graph::{ActionKind, Graph, Terminal};
use crate::model::key::ActionKey;
use crate::model::observation::Observation;
use crate::policy::{Executor, PolicyFile, Progress};
use crate::simulate::remaining;
use crate::solve::outcome_time;
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};

pub const JOURNAL: &str = "dsm-journal";
pub const JOURNAL_VERSION: u32 = 1;

/// Bytes a journal's header line may have when only the header is read.
const MAX_HEADER: u64 = 64 * 1024;

/// What the session needs next.
#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    /// The start reading of direct-state observer `reading`.
    Reading {
        step: usize,
        reading: usize,
    },
    Action {
        step: usize,
        action: ActionKey,
    },
    Done,
}

/// One line of the journal after its header.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    Reading {
        step: usize,
        reading: usize,
        said: bool,
    },
    Action {
        step: usize,
        action: ActionKey,
        observation: Observation,
    },
    Abort {
        step: usize,
    },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Header {
    journal: String,
    version: u32,
    policy: PathBuf,
    /// FNV-1a of the policy file's text: a journal resumes only with its own policy.
    policy_hash: String,
}

/// Why the session refused a report or could not keep its journal.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// A report (`report`: "a reading" or "an observation") for `step`, while the session
    /// waits for `pending`.
    #[error(
        "{report} for step {step}, but the session waits for {}",
        waiting_for(pending)
    )]
    Unexpected {
        report: &'static str,
        step: usize,
        pending: Request,
    },
    #[error("{0}")]
    Belief(#[from] BeliefError),
    #[error("journal: {0}")]
    Journal(#[from] JournalError),
}

/// What went wrong with a journal file (`path`).
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// The journal to resume is a FIFO, a device, a socket or a folder: reading it could
    /// block for ever or never end.
    #[error("{}: not a regular file; a journal is one that `run --journal` wrote", path.display())]
    NotAFile { path: PathBuf },
    /// A new journal would overwrite an existing file (or cannot be created).
    #[error("{}: {source} (to continue an existing journal, use --resume)", path.display())]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Reading, truncating, writing or syncing the file failed.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Appending an event to the open journal failed.
    #[error("{0}")]
    Write(std::io::Error),
    /// The first line is not a journal header (serde's message).
    #[error("{}: not a dsm journal ({source})", path.display())]
    NotAJournal {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("{}: not a dsm journal (no header line)", path.display())]
    NoHeader { path: PathBuf },
    #[error("{}: journal version {found}, this dsmc writes {JOURNAL_VERSION}", path.display())]
    Version { path: PathBuf, found: u32 },
    /// The journal's policy fingerprint is not that of the policy file given.
    #[error(
        "{}: written for another policy than {} (the file changed since)",
        path.display(),
        policy.display()
    )]
    OtherPolicy { path: PathBuf, policy: PathBuf },
    /// Line `line` (1-based, the header is line 1) is not an event.
    #[error("{}: line {line}: {source}", path.display())]
    BadEvent {
        path: PathBuf,
        line: usize,
        source: serde_json::Error,
    },
    /// Another process holds the journal (a second `run --resume` of a journal in use).
    #[error("{}: the journal is in use by another session (another `dsmc run`?)", path.display())]
    Locked { path: PathBuf },
    /// The journal could not be read whole (too large, not text).
    #[error("{}: {source}", path.display())]
    Read {
        path: PathBuf,
        source: crate::model::input::ReadError,
    },
    /// Line `line` records an event the session refuses on replay.
    #[error("{}: line {line}: {source}", path.display())]
    Replay {
        path: PathBuf,
        line: usize,
        source: Box<SessionError>,
    },
}

/// What a pending request waits for, in words.
fn waiting_for(pending: &Request) -> String {
    match pending {
        Request::Reading { step, .. } => format!("a reading for step {step}"),
        Request::Action { step, .. } => format!("an observation for step {step}"),
        Request::Done => "nothing (the session is over)".into(),
    }
}

/// What happened, for the final report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    pub finished: bool,
    pub aborted: bool,
    pub success: bool,
    pub time_s: f64,
    pub recovered: Vec<String>,
    pub destroyed: Vec<String>,
    pub steps: Vec<StepReport>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepReport {
    pub step: usize,
    pub what: String,
    pub observation: String,
    pub time_s: f64,
}

pub struct Session<'p> {
    exec: Executor<'p>,
    pub progress: Progress,
    pub events: Vec<Event>,
    journal: Option<File>,
    time_s: f64,
    step_times: Vec<f64>,
    /// The physical part each step acted on (twin parts are renamed as the run goes).
    step_parts: Vec<Option<usize>>,
    aborted: bool,
}

/// FNV-1a, 64 bits: a stable fingerprint of a policy file's text.
pub fn fingerprint(text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> SessionError + '_ {
    move |source| {
        JournalError::Io {
            path: path.to_path_buf(),
            source,
        }
        .into()
    }
}

/// Refuses a journal that is not a regular file (after links), before it is opened: opening
/// a FIFO to read blocks until a writer comes.
fn regular(journal: &Path) -> Result<(), SessionError> {
    let meta = std::fs::metadata(journal).map_err(io_err(journal))?;
    if meta.is_file() {
        Ok(())
    } else {
        Err(JournalError::NotAFile {
            path: journal.to_path_buf(),
        }
        .into())
    }
}

impl<'p> Session<'p> {
    /// A fresh session; with a journal path, the journal is created (an existing file is
    /// refused: resume it instead).
    pub fn new(
        file: &'p PolicyFile,
        policy_path: &Path,
        policy_text: &str,
        journal: Option<&Path>,
    ) -> Result<Session<'p>, SessionError> {
        let journal = match journal {
            None => None,
            Some(path) => {
                // Something there that is not a file (a FIFO, a device, a folder) is neither
                // a journal to resume nor one to make.
                if std::fs::symlink_metadata(path).is_ok_and(|m| !m.is_file()) {
                    return Err(JournalError::NotAFile {
                        path: path.to_path_buf(),
                    }
                    .into());
                }
                let mut f = OpenOptions::new()
                    .write(true)
                    .create_new(true)
                    .open(path)
                    .map_err(|source| JournalError::Create {
                        path: path.to_path_buf(),
                        source,
                    })?;
                lock(&f, path)?;
                let header = Header {
                    journal: JOURNAL.into(),
                    version: JOURNAL_VERSION,
                    // Absolute, so that `--resume` finds it from any working directory.
                    policy: std::path::absolute(policy_path)
                        .unwrap_or_else(|_| policy_path.to_path_buf()),
                    policy_hash: fingerprint(policy_text),
                };
                let line = serde_json::to_string(&header).unwrap_or_default() + "\n";
                f.write_all(line.as_bytes())
                    .and_then(|()| f.sync_data())
                    .map_err(io_err(path))?;
                Some(f)
            }
        };
        let mut s = Session::start(file, journal);
        s.settle()?;
        Ok(s)
    }

    /// Nothing done yet.
    fn start(file: &'p PolicyFile, journal: Option<File>) -> Session<'p> {
        Session {
            exec: file.executor(),
            progress: Progress::new(file),
            events: vec![],
            journal,
            time_s: 0.0,
            step_times: vec![],
            step_parts: vec![],
            aborted: false,
        }
    }

    /// The policy a journal was written for: its path as recorded, a relative one (older
    /// journals) taken from the journal's folder when the policy is there, else from the
    /// working directory.
    pub fn journal_policy(journal: &Path) -> Result<PathBuf, SessionError> {
        regular(journal)?;
        let f = File::open(journal).map_err(io_err(journal))?;
        let mut first = String::new();
        BufReader::new(f)
            .take(MAX_HEADER)
            .read_line(&mut first)
            .map_err(io_err(journal))?;
        let h: Header =
            serde_json::from_str(&first).map_err(|source| JournalError::NotAJournal {
                path: journal.to_path_buf(),
                source,
            })?;
        if h.policy.is_absolute() {
            return Ok(h.policy);
        }
        let beside = journal
            .parent()
            .map(|d| d.join(&h.policy))
            .filter(|p| p.exists());
        Ok(beside.unwrap_or(h.policy))
    }

    /// Continues the session a journal recorded: every complete event is replayed (a line
    /// cut short by a crash was never acknowledged and is dropped), then new events append.
    pub fn resume(
        file: &'p PolicyFile,
        policy_text: &str,
        journal: &Path,
    ) -> Result<Session<'p>, SessionError> {
        regular(journal)?;
        // Locked before it is read: a second session on the same journal is refused here.
        let mut f = OpenOptions::new()
            .read(true)
            .append(true)
            .open(journal)
            .map_err(io_err(journal))?;
        lock(&f, journal)?;
        let text =
            crate::model::input::read_limited(&mut f).map_err(|source| JournalError::Read {
                path: journal.to_path_buf(),
                source,
            })?;
        let mut lines = text.split_inclusive('\n');
        let header: Header = lines
            .next()
            .and_then(|l| serde_json::from_str(l).ok())
            .filter(|h: &Header| h.journal == JOURNAL)
            .ok_or_else(|| JournalError::NoHeader {
                path: journal.to_path_buf(),
            })?;
        if header.version != JOURNAL_VERSION {
            return Err(JournalError::Version {
                path: journal.to_path_buf(),
                found: header.version,
            }
            .into());
        }
        if header.policy_hash != fingerprint(policy_text) {
            return Err(JournalError::OtherPolicy {
                path: journal.to_path_buf(),
                policy: header.policy,
            }
            .into());
        }
        let mut s = Session::start(file, None);
        let mut complete = header_len(&text);
        for (n, line) in lines.enumerate() {
            if !line.ends_with('\n') {
                break;
            }
            let event: Event =
                serde_json::from_str(line).map_err(|source| JournalError::BadEvent {
                    path: journal.to_path_buf(),
                    line: n + 2,
                    source,
                })?;
            s.apply(&event).map_err(|e| JournalError::Replay {
                path: journal.to_path_buf(),
                line: n + 2,
                source: Box::new(e),
            })?;
            complete += line.len();
        }
        // Drop a torn last line so that new events start on a line of their own (appends go
        // to the end whatever the position).
        f.set_len(complete as u64).map_err(io_err(journal))?;
        f.flush().map_err(io_err(journal))?;
        s.journal = Some(f);
        s.settle()?;
        Ok(s)
    }

    /// An action's label with the physical part (twin parts are renamed as the run goes).
    pub fn physical_label(&self, action: ActionKey) -> String {
        ActionKey {
            part: action.part.map(|p| self.progress.physical(p)),
            ..action
        }
        .label(self.graph())
    }

    pub fn graph(&self) -> &Graph {
        &self.exec.file.graph
    }

    pub fn file(&self) -> &PolicyFile {
        self.exec.file
    }

    fn step(&self) -> usize {
        self.events.len()
    }

    /// What the session needs now.
    pub fn next(&self) -> Request {
        if self.aborted {
            return Request::Done;
        }
        let step = self.step();
        if let Some(r) = self.progress.readings.iter().position(Option::is_none) {
            return Request::Reading { step, reading: r };
        }
        match self.exec.act(&self.progress) {
            Some(action) => Request::Action { step, action },
            None => Request::Done,
        }
    }

    /// Takes the report for the request of `step`.
    pub fn report_reading(&mut self, step: usize, said: bool) -> Result<(), SessionError> {
        match self.next() {
            Request::Reading { step: s, reading } if s == step => self.record(Event::Reading {
                step,
                reading,
                said,
            }),
            other => Err(self.unexpected(step, "a reading", other)),
        }
    }

    pub fn report_observation(&mut self, step: usize, z: Observation) -> Result<(), SessionError> {
        match self.next() {
            Request::Action { step: s, action } if s == step => self.record(Event::Action {
                step,
                action,
                observation: z,
            }),
            other => Err(self.unexpected(step, "an observation", other)),
        }
    }

    pub fn abort(&mut self) -> Result<(), SessionError> {
        let step = self.step();
        self.record(Event::Abort { step })
    }

    fn unexpected(&self, step: usize, report: &'static str, pending: Request) -> SessionError {
        SessionError::Unexpected {
            report,
            step,
            pending,
        }
    }

    /// Whether `event` answers what the session waits for: the same check for a live
    /// report and for a journal's line on replay.
    fn expects(&self, event: &Event) -> Result<(), SessionError> {
        let pending = self.next();
        let ok = match (event, &pending) {
            (
                Event::Reading { step, reading, .. },
                Request::Reading {
                    step: s,
                    reading: r,
                },
            ) => step == s && reading == r,
            (Event::Action { step, action, .. }, Request::Action { step: s, action: a }) => {
                step == s && action == a
            }
            (Event::Abort { step }, Request::Reading { .. } | Request::Action { .. }) => {
                *step == self.step()
            }
            _ => false,
        };
        if ok {
            return Ok(());
        }
        let (report, step) = match event {
            Event::Reading { step, .. } => ("a reading", *step),
            Event::Action { step, .. } => ("an observation", *step),
            Event::Abort { step } => ("an abort", *step),
        };
        Err(self.unexpected(step, report, pending))
    }

    /// Applies an event to a copy, journals it, then commits: a failed write changes nothing.
    fn record(&mut self, event: Event) -> Result<(), SessionError> {
        self.expects(&event)?;
        let (progress, time) = self.applied(&event)?;
        if let Some(f) = &mut self.journal {
            let line = serde_json::to_string(&event).unwrap_or_default() + "\n";
            f.write_all(line.as_bytes())
                .and_then(|()| f.sync_data())
                .map_err(JournalError::Write)?;
        }
        self.commit(event, progress, time);
        self.settle()
    }

    /// Giving up needs no report from the cell: it is recorded as soon as it is chosen.
    fn settle(&mut self) -> Result<(), SessionError> {
        if let Request::Action { step, action } = self.next()
            && action.kind == ActionKind::GiveUp
        {
            return self.record(Event::Action {
                step,
                action,
                observation: Observation::None,
            });
        }
        Ok(())
    }

    /// A journal's event on replay: through the same checks as a live report.
    fn apply(&mut self, event: &Event) -> Result<(), SessionError> {
        self.expects(event)?;
        let (progress, time) = self.applied(event)?;
        self.commit(event.clone(), progress, time);
        Ok(())
    }

    fn commit(&mut self, event: Event, progress: Progress, time: f64) {
        if matches!(event, Event::Abort { .. }) {
            self.aborted = true;
        }
        let part = match &event {
            Event::Action { action, .. } => action.part.map(|p| self.progress.physical(p)),
            _ => None,
        };
        self.step_parts.push(part);
        self.progress = progress;
        self.time_s += time;
        self.step_times.push(time);
        self.events.push(event);
    }

    /// The progress after an event, and the time it took.
    fn applied(&self, event: &Event) -> Result<(Progress, f64), SessionError> {
        let mut p = self.progress.clone();
        match *event {
            Event::Reading { reading, said, .. } => {
                self.exec.read(&mut p, reading, said)?;
                Ok((p, 0.0))
            }
            Event::Action {
                action,
                observation,
                ..
            } => {
                let time = self.outcome_time(action, observation);
                self.exec.advance(&mut p, action, observation)?;
                Ok((p, time))
            }
            Event::Abort { .. } => Ok((p, 0.0)),
        }
    }

    /// The time an action took by the graph: that of its likeliest outcome consistent with
    /// the report, in the state the product is believed in.
    fn outcome_time(&self, action: ActionKey, z: Observation) -> f64 {
        let g = self.graph();
        let Some(a) = self.progress.state().and_then(|s| action.find(g, s)) else {
            return 0.0;
        };
        a.outcomes
            .iter()
            .filter(|o| z.likelihood(g, a.kind, o.result) > 0.0)
            .map(|o| outcome_time(g, a.kind, a.part, o.result, o.reward))
            .next()
            .unwrap_or(0.0)
    }

    /// The time used so far, by the graph's action times.
    pub fn time_used(&self) -> f64 {
        self.time_s
    }

    /// Expected remaining time and success probability of the policy from here: the
    /// policy's own evaluation before the first step, else 256 seeded continuations from the
    /// current belief.
    pub fn expected_remaining(&self) -> (f64, f64) {
        if self.events.is_empty() {
            let e = self.file().evaluation;
            return (e.expected_time, e.success_probability);
        }
        if self.next() == Request::Done {
            return (0.0, f64::from(u8::from(self.report().success)));
        }
        remaining(&self.exec, &self.progress, 256, 1)
    }

    pub fn report(&self) -> Report {
        let g = self.graph();
        let state = self.progress.state().map(|s| &g.states[s]);
        let finished = self.next() == Request::Done;
        let success = state.is_some_and(|s| s.terminal == Some(Terminal::Goal));
        let (mut recovered, mut destroyed) = (vec![], vec![]);
        // Goal and failure states keep no part list: rebuild it from the events.
        for (e, part) in self.events.iter().zip(&self.step_parts) {
            if let Event::Action {
                action,
                observation,
                ..
            } = e
            {
                let Some(p) = *part else { continue };
                let name = g.parts[p].name.clone();
                match (action.kind, observation) {
                    (ActionKind::Destroy, Observation::Destroyed) => destroyed.push(name),
                    (ActionKind::Remove, Observation::Moved) => recovered.push(name),
                    _ => {}
                }
            }
        }
        let steps = self
            .events
            .iter()
            .zip(&self.step_times)
            .zip(&self.step_parts)
            .map(|((e, &t), part)| match e {
                Event::Reading {
                    step,
                    reading,
                    said,
                } => {
                    let d = &g.observers.direct[*reading];
                    StepReport {
                        step: *step,
                        what: format!("inspect {} ({})", g.hidden[d.variable].name, d.observer),
                        observation: said.to_string(),
                        time_s: t,
                    }
                }
                Event::Action {
                    step,
                    action,
                    observation,
                } => StepReport {
                    step: *step,
                    what: ActionKey {
                        part: *part,
                        ..*action
                    }
                    .label(g),
                    observation: observation.name().into(),
                    time_s: t,
                },
                Event::Abort { step } => StepReport {
                    step: *step,
                    what: "abort".into(),
                    observation: String::new(),
                    time_s: 0.0,
                },
            })
            .collect();
        Report {
            finished,
            aborted: self.aborted,
            success: success && !self.aborted,
            time_s: self.time_s,
            recovered,
            destroyed,
            steps,
        }
    }
}

/// Takes the journal's exclusive lock (held while the file is open), or says it is in use.
fn lock(f: &File, path: &Path) -> Result<(), SessionError> {
    match f.try_lock() {
        Ok(()) => Ok(()),
        Err(std::fs::TryLockError::WouldBlock) => Err(JournalError::Locked {
            path: path.to_path_buf(),
        }
        .into()),
        Err(std::fs::TryLockError::Error(source)) => Err(JournalError::Io {
            path: path.to_path_buf(),
            source,
        }
        .into()),
    }
}

fn header_len(text: &str) -> usize {
    text.find('\n').map_or(text.len(), |i| i + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_read_as_before() {
        let e = SessionError::Unexpected {
            report: "an observation",
            step: 4,
            pending: Request::Action {
                step: 5,
                action: ActionKey {
                    kind: ActionKind::GiveUp,
                    part: None,
                    tool: None,
                },
            },
        };
        assert_eq!(
            e.to_string(),
            "an observation for step 4, but the session waits for an observation for step 5"
        );
        let e = SessionError::from(JournalError::Version {
            path: "run.jsonl".into(),
            found: 7,
        });
        assert_eq!(
            e.to_string(),
            "journal: run.jsonl: journal version 7, this dsmc writes 1"
        );
        let e = SessionError::from(JournalError::Replay {
            path: "run.jsonl".into(),
            line: 3,
            source: Box::new(BeliefError::NoReading(2).into()),
        });
        assert_eq!(
            e.to_string(),
            "journal: run.jsonl: line 3: no direct-state reading #2"
        );
    }
}
