//! What several commands share: the geometry options, the planner choice, reading inputs
//! through the process's World, rendering findings, writing outputs atomically, and the
//! spec -> graph step that `solve`, `experiment`, `assign` and the benches all start with.

use clap::ValueEnum;
use dsm_builder::build::GraphOptions;
use dsm_frontend::diagnostic::{self, Diagnostic};
use dsm_frontend::error::CheckError;
use dsm_frontend::source::{Provider, SourceDb};
use dsm_runtime::model::graph::Graph;
use dsm_runtime::planner::{self, Planner};
use dsm_runtime::policy::PolicyFile;
use dsm_runtime::solve::{qlearning, sarsop};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Options of every command that computes psi.
#[derive(clap::Args, Clone, Copy)]
pub struct GeometryArgs {
    /// Directions sampled on the sphere, on top of the axes and geometry-derived ones.
    #[arg(long, default_value_t = 2048, value_parser = clap::value_parser!(u32).range(0..=1_000_000))]
    pub directions: u32,
    /// Contact tolerance in mm: gaps and interferences below it count as touching.
    #[arg(long, default_value_t = 0.1, value_parser = positive_mm)]
    pub tolerance: f64,
}

impl GeometryArgs {
    pub fn options(&self) -> dsm_geometry::psi::Options {
        dsm_geometry::psi::Options {
            sampled: self.directions as usize,
            tolerance_mm: self.tolerance,
        }
    }
}

/// The largest contact tolerance accepted, in mm: beyond it erosion swallows every part
/// (and parry's casts at absurd scales stop terminating in reasonable time).
pub const MAX_TOLERANCE_MM: f64 = 10.0;

/// A tolerance must be a positive, finite length in mm, at most [`MAX_TOLERANCE_MM`].
fn positive_mm(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= MAX_TOLERANCE_MM => Ok(v),
        _ => Err(format!(
            "`{s}` is not a contact tolerance in mm: a number above 0 and at most {MAX_TOLERANCE_MM} (e.g. 0.1)"
        )),
    }
}

/// A reward or penalty on the command line: finite, magnitude at most the graph format's
/// limit (a file with more is refused when read back).
pub fn finite_reward(s: &str) -> Result<f64, String> {
    use dsm_runtime::model::limits::MAX_MAGNITUDE;
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v.abs() <= MAX_MAGNITUDE => Ok(v),
        _ => Err(format!(
            "`{s}` is not a finite number of magnitude at most {MAX_MAGNITUDE:e}"
        )),
    }
}

/// `--give-up`: when a plan may give up (docs/model.md).
#[derive(Clone, Copy, PartialEq, Eq, Debug, ValueEnum)]
pub enum GiveUpArg {
    /// Never while another action can still make progress.
    Never,
    /// Only once the goal cannot be reached from what is known (the paper).
    Unreachable,
    /// Whenever the penalty is cheaper than going on, on expectation.
    Economic,
}

impl GiveUpArg {
    pub fn mode(self) -> dsm_runtime::model::graph::GiveUp {
        use dsm_runtime::model::graph::GiveUp;
        match self {
            GiveUpArg::Never => GiveUp::Never,
            GiveUpArg::Unreachable => GiveUp::Unreachable,
            GiveUpArg::Economic => GiveUp::Economic,
        }
    }
}

/// `--delta`: a probability threshold in [0, 1).
pub fn threshold(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if (0.0..1.0).contains(&v) => Ok(v),
        _ => Err(format!("`{s}` is not a probability in [0, 1)")),
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug, ValueEnum)]
pub enum PlannerKind {
    /// The paper's baseline: plan on the nominal model, replan on contradictions.
    Deterministic,
    /// Optimal over the belief space, for deterministic outcomes and observations.
    Exact,
    /// The paper's method: tabular Q-learning on the expectation-MDP, acting with the filter.
    Qlearning,
    /// Tabular Q-learning over beliefs (graph state and what the filter knows).
    BeliefQlearning,
    /// Point-based value iteration on the flat POMDP, with lower and upper bounds.
    Pbvi,
    /// Bound-guided point-based search (SARSOP class) on the flat POMDP: noisy sensors,
    /// tools that fail at random; lower and upper bounds to a target gap.
    Sarsop,
}

impl PlannerKind {
    /// The one place a command-line planner becomes a runtime planner: `q` configures
    /// Q-learning, `gamma` is the point-based planners' discount on a product's flat model,
    /// `s` SARSOP's stopping rule.
    pub fn planner(self, q: qlearning::Config, gamma: f64, s: sarsop::Config) -> Box<dyn Planner> {
        match self {
            PlannerKind::Deterministic => Box::new(planner::Deterministic),
            PlannerKind::Exact => Box::new(planner::Exact),
            PlannerKind::Qlearning => Box::new(planner::QLearning(q)),
            PlannerKind::BeliefQlearning => Box::new(planner::BeliefQLearning(q)),
            PlannerKind::Pbvi => Box::new(planner::Pbvi {
                gamma,
                config: Default::default(),
            }),
            PlannerKind::Sarsop => Box::new(planner::Sarsop { gamma, config: s }),
        }
    }
}

/// Which planner, and Q-learning's training: the flags `solve` and `explain` share.
#[derive(clap::Args)]
pub struct PlannerArgs {
    /// The planner (for `explain`: the policy whose decisions are explained).
    #[arg(long, value_enum, default_value_t = PlannerKind::Exact)]
    pub planner: PlannerKind,
    /// Q-learning: training episodes (1 to 10,000,000).
    #[arg(long, default_value_t = 5000, value_parser = q_episodes)]
    pub episodes: usize,
    /// Q-learning: the random seed (same seed, same policy).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// sarsop: stop when upper - lower at the start belief is at most this [default: 0.001].
    #[arg(long)]
    pub target_gap: Option<f64>,
    /// sarsop: ... or at most this fraction of the value's magnitude [default: 0.0001 on a
    /// product, 0 on a .pomdp file].
    #[arg(long)]
    pub relative_gap: Option<f64>,
    /// sarsop: stop after this many bound backups (work, not time: the same policy on any
    /// machine).
    #[arg(long, default_value_t = sarsop::Config::default().max_backups)]
    pub max_backups: usize,
}

impl PlannerArgs {
    /// SARSOP's stopping rule from the flags, over `base` (the product's or the file's).
    pub fn sarsop(&self, base: sarsop::Config) -> sarsop::Config {
        sarsop::Config {
            target_gap: self.target_gap.unwrap_or(base.target_gap),
            relative_gap: self.relative_gap.unwrap_or(base.relative_gap),
            max_backups: self.max_backups,
            ..base
        }
    }

    /// The runtime planner the flags name; `gamma`: the flat model's discount.
    pub fn planner(&self, gamma: f64) -> Box<dyn Planner> {
        let s = self.sarsop(sarsop::Config::product());
        self.planner.planner(self.qlearning(), gamma, s)
    }

    /// Q-learning's configuration from the flags.
    pub fn qlearning(&self) -> qlearning::Config {
        qlearning::Config {
            episodes: self.episodes,
            seed: self.seed,
            ..Default::default()
        }
    }
}

/// Prints diagnostics on stderr, in colour on a terminal.
pub fn render(diags: &[Diagnostic], db: &SourceDb) {
    eprint!(
        "{}",
        diagnostic::render(diags, db, std::io::stderr().is_terminal())
    );
}

/// Prints a compiled spec's warnings in the order the pipeline gives them: the check's,
/// then the later stages' (geometry, graph), as `dsmc compile` has always printed them.
pub fn render_warnings(compiled: &dsm_pipeline::Compiled) {
    let diags: Vec<Diagnostic> = compiled
        .warnings
        .iter()
        .map(CheckError::diagnostic)
        .collect();
    render(&diags, &compiled.db);
}

/// Prints the warnings about the inputs themselves that a command which prints no other
/// warning must still give: a psi cache entry that was altered or damaged (recomputed,
/// and said once, whichever command found it).
pub fn render_input_warnings(warnings: &[CheckError], db: &SourceDb) {
    let diags: Vec<Diagnostic> = warnings
        .iter()
        .filter(|w| matches!(w, CheckError::CacheDamaged { .. }))
        .map(CheckError::diagnostic)
        .collect();
    render(&diags, db);
}

/// Prints why a spec did not compile, in the pipeline's order: the check's findings in
/// source order, then the later stages' (no such system, a graph too large).
pub fn render_failure(failed: &dsm_pipeline::Failed) {
    let diags: Vec<Diagnostic> = failed.errors.iter().map(CheckError::diagnostic).collect();
    render(&diags, &failed.db);
}

/// Says `error: MESSAGE` and gives exit code 1 (a failure, not a usage error).
pub fn fail(message: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {message}");
    ExitCode::from(1)
}

/// The most training episodes Q-learning takes (`--episodes`, `--q-episodes`): about a
/// minute of training per million on the paper's products, so ten million stays within an
/// afternoon; a mistyped 1e12 would never end.
pub const MAX_Q_EPISODES: usize = 10_000_000;

/// Parses a count of Q-learning training episodes, 1 to [`MAX_Q_EPISODES`].
pub fn q_episodes(s: &str) -> Result<usize, String> {
    let n: usize = s
        .parse()
        .map_err(|_| format!("`{s}` is not a whole number of episodes"))?;
    if n == 0 || n > MAX_Q_EPISODES {
        return Err(format!("{n}: from 1 to {MAX_Q_EPISODES} training episodes"));
    }
    Ok(n)
}

/// The most episodes `simulate` (or `experiment`, per cell) runs: each is kept, its steps
/// too, until the quantiles are taken - a few hundred bytes apiece.
pub const MAX_EPISODES: usize = 1_000_000;

/// Says `error: MESSAGE` and gives exit code 2 (the command line asked for the impossible).
pub fn usage(message: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {message}");
    ExitCode::from(2)
}

/// Prints a JSON document on stdout, pretty.
pub fn print_json(doc: &serde_json::Value) {
    say(format_args!(
        "{}",
        serde_json::to_string_pretty(doc).unwrap_or_default()
    ));
}

/// Set once `-o -` gave standard output to the command's file.
static STDOUT_IS_THE_OUTPUT: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

/// The path that names standard output (`-o -`).
pub fn is_stdout(path: &Path) -> bool {
    path == Path::new("-")
}

/// A summary line: on standard output, or on standard error where `-o -` gave standard
/// output to the file itself, so that what a pipe receives is the file alone.
pub fn say(line: std::fmt::Arguments<'_>) {
    if STDOUT_IS_THE_OUTPUT.load(std::sync::atomic::Ordering::Relaxed) {
        eprintln!("{line}");
    } else {
        println!("{line}");
    }
}

/// An input file's text, through the World (buffers, caching, the size limit).
pub fn read(path: &Path) -> Result<String, String> {
    crate::world()
        .read(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))
}

/// Files this process read that are not read through the World (graphs, policies).
static INPUTS: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

/// Remembers `path` as an input, which no output may then replace.
pub fn note_input(path: &Path) {
    INPUTS
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push(path.to_path_buf());
}

/// Why `path` must not be written: it is a link (the write would replace the link, not
/// what it points to), not a regular file (a FIFO, a device, a folder), or a file this
/// command read.
fn destination_refused(path: &Path) -> Option<String> {
    let meta = std::fs::symlink_metadata(path).ok()?;
    if meta.file_type().is_symlink() {
        return Some("it is a symbolic link: give the path it points to, or another".into());
    }
    if !meta.is_file() {
        return Some("it is not a regular file (a folder, a FIFO or a device)".into());
    }
    let here = std::fs::canonicalize(path).ok()?;
    let read = INPUTS
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .clone()
        .into_iter()
        .chain(crate::world().paths_read());
    for input in read {
        if std::fs::canonicalize(&input).is_ok_and(|p| p == here) {
            return Some("it is one of this command's inputs".into());
        }
    }
    None
}

/// Writes through a temporary file in the same folder and renames it over the target, so
/// an interrupted write never leaves a half-written file. The temporary name is unique
/// (process, time, a counter; created exclusively), so concurrent writers of one path
/// never share one: the last rename wins with a whole file.
pub fn write_atomic(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let (tmp, mut f) = loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!(
            ".{name}.{}-{nanos:x}-{n}.dsmc-tmp",
            std::process::id()
        ));
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(f) => break (tmp, f),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    };
    // A file replaced keeps its permissions (a spec kept private by its owner stays so);
    // a new one gets the temporary file's, which follow the umask.
    let keep = std::fs::metadata(path).ok().map(|m| m.permissions());
    let written = f
        .write_all(contents)
        .and_then(|()| f.sync_all())
        .and_then(|()| match keep {
            Some(p) => std::fs::set_permissions(&tmp, p),
            None => Ok(()),
        })
        .and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// `error: will not write PATH: ...` (exit 1) where an output may not go (see
/// `destination_refused`): a command checks before its work what it writes after it.
/// `-` is standard output: from then on the command's summary lines ([`say`]) go to
/// standard error, so a command that checks its `-o` before it prints anything keeps its
/// standard output for the file alone.
pub fn check_destination(path: &Path) -> Result<(), ExitCode> {
    if is_stdout(path) {
        STDOUT_IS_THE_OUTPUT.store(true, std::sync::atomic::Ordering::Relaxed);
        return Ok(());
    }
    match destination_refused(path) {
        Some(why) => Err(fail(format_args!(
            "will not write {}: {why}",
            path.display()
        ))),
        None => Ok(()),
    }
}

/// [`write_atomic`] where [`check_destination`] allows, saying `error: cannot write PATH:
/// ...` (exit 1) when it fails; gzip-compressed when the path ends in `.gz`
/// (`graph.json.gz`, docs/model.md).
pub fn write_output(path: &Path, contents: &str) -> Result<(), ExitCode> {
    check_destination(path)?;
    // Every file dsmc writes is one it reads back: nothing past its reader's limit (which
    // holds for compressed files too, decompressed).
    let limit = dsm_runtime::model::limits::MAX_INPUT_BYTES;
    if contents.len() as u64 > limit {
        return Err(fail(format_args!(
            "{}: {} MiB, more than dsmc reads back ({} MiB); nothing written (a smaller product or fewer conditions, --max-states, or the exact planner on the spec itself, which makes only the states it needs)",
            path.display(),
            contents.len() >> 20,
            limit >> 20
        )));
    }
    if is_stdout(path) {
        use std::io::Write;
        let mut out = std::io::stdout().lock();
        return out
            .write_all(contents.as_bytes())
            .and_then(|()| out.flush())
            .map_err(|e| fail(format_args!("cannot write standard output: {e}")));
    }
    write_atomic(path, &dsm_runtime::model::encoding::encode(path, contents))
        .map_err(|e| fail(format_args!("cannot write {}: {e}", path.display())))
}

/// A JSON document written atomically, pretty and newline-terminated.
pub fn write_json(path: &Path, doc: &serde_json::Value) -> Result<(), ExitCode> {
    write_output(
        path,
        &(serde_json::to_string_pretty(doc).unwrap_or_default() + "\n"),
    )
}

/// psi's cache beside a spec (`.dsm-cache`), unless the user asked for a fresh analysis.
pub fn cache_dir(spec: &Path, use_cache: bool) -> Option<PathBuf> {
    spec.parent()
        .map(|d| d.join(".dsm-cache"))
        .filter(|_| use_cache)
}

/// `a, b,,c` -> `[a, b, c]`; `all` stands for "no restriction" and is dropped.
pub fn list(s: Option<&str>) -> Vec<String> {
    s.map(|s| {
        s.split(',')
            .map(str::trim)
            .filter(|x| !x.is_empty() && *x != "all")
            .map(String::from)
            .collect()
    })
    .unwrap_or_default()
}

/// A compiled graph file, validated (errors name the file and the field).
pub fn load_graph(path: &Path) -> Result<Graph, String> {
    note_input(path);
    Graph::load(path).map_err(|e| e.to_string())
}

/// A policy file and its text (the journal fingerprints the text), validated.
pub fn load_policy(path: &Path) -> Result<(PolicyFile, String), ExitCode> {
    note_input(path);
    PolicyFile::load(path).map_err(fail)
}

/// A compiled graph (`.json`, or compressed `.json.gz`) rather than a spec.
pub fn is_graph_file(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e == "json" || dsm_runtime::model::encoding::is_compressed(path))
}

/// A graph from a compiled file (`.json` or `.json.gz`), or compiled now from a `.dsm` spec with psi
/// cached beside it. Findings are shown only when compilation fails: commands that solve
/// on the fly report the solve, and `dsmc compile` is where warnings are read.
pub fn graph_of(
    input: &Path,
    system: Option<&str>,
    geometry: dsm_geometry::psi::Options,
    graph: GraphOptions,
) -> Result<Graph, ExitCode> {
    if is_graph_file(input) {
        return load_graph(input).map_err(fail);
    }
    let options = dsm_pipeline::CompileOptions {
        geometry,
        graph,
        cache_dir: cache_dir(input, true),
    };
    match dsm_pipeline::compile_spec(crate::world(), input, system, &options) {
        Ok(c) => Ok(c.graph),
        Err(f) => {
            render_failure(&f);
            Err(ExitCode::from(1))
        }
    }
}

/// `--systems` names only systems the spec declares: else a usage error that lists them
/// (the compile error would hint the singular `--system`). A spec that does not check is
/// left to the compile step, which reports why.
pub fn known_systems(spec: &Path, systems: &[String]) -> Result<(), ExitCode> {
    let checked = dsm_frontend::check(spec, crate::world());
    let Some(model) = checked.model else {
        return Ok(());
    };
    let names: Vec<&str> = model.systems.iter().map(|s| s.name.as_str()).collect();
    match systems.iter().find(|s| !names.contains(&s.as_str())) {
        Some(bad) => Err(usage(format_args!(
            "--systems: {} declares no system `{bad}` (systems: {})",
            spec.display(),
            names.join(", ")
        ))),
        None => Ok(()),
    }
}

/// A progress bar on stderr for psi's pairs, hidden when stderr is not a terminal.
pub fn pairs_progress(pairs: usize) -> indicatif::ProgressBar {
    use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
    let target = if std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(pairs as u64), target);
    if let Ok(style) = ProgressStyle::with_template("psi {bar:40} {pos}/{len} pairs ({eta})") {
        bar.set_style(style);
    }
    bar
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A document past what dsmc reads back is refused and nothing is written; one at the
    /// limit is written.
    #[test]
    fn outputs_past_the_readers_limit_are_not_written() {
        let dir = std::env::temp_dir().join(format!("dsmc-write-limit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let limit = dsm_runtime::model::limits::MAX_INPUT_BYTES as usize;
        let big = dir.join("big.graph.json");
        assert!(write_output(&big, &"x".repeat(limit + 1)).is_err());
        assert!(!big.exists(), "nothing written");
        let ok = dir.join("ok.txt");
        assert!(write_output(&ok, &"x".repeat(limit)).is_ok());
        assert_eq!(std::fs::metadata(&ok).expect("written").len(), limit as u64);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
