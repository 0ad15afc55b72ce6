//! `dsmc run`: a solved policy executed step by step with exact belief updates, with a
//! person at the terminal or a robot cell speaking the protocol (docs/protocol.md); a
//! journal records every step so that a session can be resumed.

use super::common::{check_destination, fail, load_policy, usage, write_output};
use dsm_runtime::session::Session;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    /// The policy file; with --resume, default: the one the journal names.
    policy: Option<PathBuf>,
    /// Ask a person at this terminal for every observation.
    #[arg(long, conflicts_with_all = ["stdio", "listen"])]
    interactive: bool,
    /// Speak the protocol on standard input and output.
    #[arg(long, conflicts_with = "listen")]
    stdio: bool,
    /// Speak the protocol to one controller at a time on this TCP address.
    #[arg(long, value_name = "ADDR")]
    listen: Option<String>,
    /// Allow --listen on an address other than loopback.
    #[arg(long)]
    allow_remote: bool,
    /// Append every step to this journal (created; must not exist).
    #[arg(long, conflicts_with = "resume")]
    journal: Option<PathBuf>,
    /// Continue the session a journal recorded, appending to it.
    #[arg(long, value_name = "JOURNAL")]
    resume: Option<PathBuf>,
    /// At the end, draw the run as an SVG timeline (actions and observations).
    #[arg(long, value_name = "SVG")]
    timeline: Option<PathBuf>,
}

/// Who answers the observations; a person at the terminal unless told otherwise.
enum Mode<'a> {
    Interactive,
    Stdio,
    Listen { addr: &'a str, allow_remote: bool },
}

/// [`Mode`] made ready before the session starts: the cell's listener bound.
enum Answerer {
    Person,
    Stdio,
    Cell(std::net::TcpListener),
}

impl Args {
    fn mode(&self) -> Mode<'_> {
        match (self.stdio, self.listen.as_deref()) {
            (true, _) => Mode::Stdio,
            (_, Some(addr)) => Mode::Listen {
                addr,
                allow_remote: self.allow_remote,
            },
            _ => Mode::Interactive,
        }
    }

    pub fn run(self) -> ExitCode {
        let policy_path = match (&self.policy, &self.resume) {
            (Some(p), _) => p.clone(),
            (None, Some(j)) => match Session::journal_policy(j) {
                Ok(p) => p,
                Err(e) => return fail(e),
            },
            (None, None) => return usage("name a policy file (or --resume JOURNAL)"),
        };
        let (file, text) = match load_policy(&policy_path) {
            Ok(x) => x,
            Err(code) => return code,
        };
        // Refused before the run rather than after it.
        if let Some(svg) = &self.timeline {
            if super::common::is_stdout(svg) {
                return usage(
                    "--timeline -: standard output carries the run itself; give the timeline a file",
                );
            }
            // The journal is the run's own record, written as it goes and read to resume:
            // a timeline drawn over it would leave nothing to resume from.
            let journal = self.journal.as_ref().or(self.resume.as_ref());
            if let Some(j) = journal
                && same_file(svg, j)
            {
                return fail(format_args!(
                    "will not write {}: it is this run's journal",
                    svg.display()
                ));
            }
            if let Err(code) = check_destination(svg) {
                return code;
            }
        }
        // The address is bound before the journal is made: a refused --listen leaves
        // nothing behind that the retry would have to --resume.
        let answerer = match self.mode() {
            Mode::Interactive => Answerer::Person,
            Mode::Stdio => Answerer::Stdio,
            Mode::Listen { addr, allow_remote } => match bind(addr, allow_remote) {
                Ok(l) => Answerer::Cell(l),
                Err(code) => return code,
            },
        };
        let session = match &self.resume {
            Some(j) => Session::resume(&file, &text, j),
            None => Session::new(&file, &policy_path, &text, self.journal.as_deref()),
        };
        let mut session = match session {
            Ok(s) => s,
            Err(e) => return fail(e),
        };
        let result = match &answerer {
            Answerer::Person => {
                let stdin = std::io::stdin();
                // Piped answers are not seen as typed: echo them after their prompts.
                let echo = !std::io::IsTerminal::is_terminal(&stdin);
                dsm_runtime::interactive::run_echoing(
                    &mut session,
                    &mut stdin.lock(),
                    &mut std::io::stdout(),
                    echo,
                )
            }
            Answerer::Stdio => {
                let stdin = std::io::stdin();
                dsm_runtime::protocol::serve(
                    &mut session,
                    &mut stdin.lock(),
                    &mut std::io::stdout(),
                )
                .map(|_| ())
            }
            Answerer::Cell(l) => dsm_runtime::protocol::listen(&mut session, l),
        };
        if let Err(e) = result {
            return fail(e);
        }
        let report = session.report();
        if let Some(svg) = &self.timeline {
            let title = format!("{} on {}", file.graph.product, file.graph.system);
            let text = dsm_runtime::timeline::svg(&title, &report);
            if let Err(code) = write_output(svg, &text) {
                return code;
            }
        }
        let line = serde_json::to_string(&report).unwrap_or_default();
        // On stdio, stdout is the protocol's; the report goes to stderr.
        if matches!(answerer, Answerer::Stdio) {
            eprintln!("{line}");
        }
        if report.finished {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(3)
        }
    }
}

/// The listener of `--listen`, its address checked: a robot cell obeys whoever connects, so
/// the network needs the user's consent, asked before anything is bound.
fn bind(addr: &str, allow_remote: bool) -> Result<std::net::TcpListener, ExitCode> {
    let addrs = dsm_runtime::protocol::listen_addresses(addr, allow_remote).map_err(fail)?;
    let listener = std::net::TcpListener::bind(&addrs[..])
        .map_err(|e| fail(format_args!("cannot listen on {addr}: {e}")))?;
    let local = listener.local_addr().ok();
    if local.is_some_and(|a| !dsm_runtime::protocol::is_loopback(a.ip())) && !allow_remote {
        return Err(fail(format_args!(
            "{addr} is not a loopback address; a robot cell on the network needs --allow-remote"
        )));
    }
    if let Some(a) = local {
        eprintln!("listening on {a}");
    }
    Ok(listener)
}

/// Whether two paths name one file: the same absolute path, or (both existing) the same
/// file after links are resolved.
fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    let same = |x: std::io::Result<std::path::PathBuf>, y: std::io::Result<std::path::PathBuf>| matches!((x, y), (Ok(x), Ok(y)) if x == y);
    same(std::path::absolute(a), std::path::absolute(b))
        || same(std::fs::canonicalize(a), std::fs::canonicalize(b))
}
