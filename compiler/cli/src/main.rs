//! `dsmc`, the dsm command line.

use clap::{Parser, Subcommand, ValueEnum};
use dsm_frontend::diagnostic::{self, Diagnostic};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "dsmc",
    version,
    about = "From CAD to POMDP: the dsm disassembly planner's compiler"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Parse, resolve and check a specification and its imports.
    Check {
        file: PathBuf,
        /// `human` (source excerpts) or `json` (for editors and scripts).
        #[arg(long, value_enum, default_value_t = Format::Human)]
        format: Format,
    },
    /// Free directions of every part of an assembly given as meshes alone (no .dsm file).
    Analyze {
        /// STL or OBJ files; each file is a part named by its stem, each object of a
        /// multi-object OBJ a part named by the object.
        meshes: Vec<PathBuf>,
        /// One OBJ file holding the whole assembly, one part per object.
        #[arg(long)]
        assembly: Option<PathBuf>,
        /// The meshes' length unit.
        #[arg(long, default_value = "mm")]
        units: String,
        #[command(flatten)]
        geometry: GeometryArgs,
        /// Print the documented JSON (docs/geometry.md) instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// psi_ij(theta, phi) between two parts of a product, or part i's removability.
    Psi {
        file: PathBuf,
        part_i: String,
        /// Without it: part i against every other part (the removability map).
        part_j: Option<String>,
        /// Write the map as SVG (like the paper's Fig. 3).
        #[arg(long)]
        svg: Option<PathBuf>,
        #[command(flatten)]
        geometry: GeometryArgs,
        /// Recompute even when the cache (.dsm-cache beside the file) holds the result.
        #[arg(long)]
        no_cache: bool,
    },
    /// Build the POMDP graph of a product on one robot system (docs/model.md).
    Compile {
        file: PathBuf,
        /// The robot cell; default: the product's `system`.
        #[arg(long)]
        system: Option<String>,
        /// Where to write the graph; default: FILE.SYSTEM.graph.json beside the spec.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// States beyond this are an error, not an out-of-memory.
        #[arg(long, default_value_t = 200_000)]
        max_states: usize,
        /// The reward of giving up; default: minus the targets' total value.
        #[arg(long)]
        failure_penalty: Option<f64>,
        /// One state for every order of interchangeable parts (only the exact planner and
        /// the runtime follow such graphs).
        #[arg(long)]
        symmetry: bool,
        #[command(flatten)]
        geometry: GeometryArgs,
        /// Print the summary as JSON.
        #[arg(long)]
        json: bool,
        /// Recompute psi even when the cache holds it.
        #[arg(long)]
        no_cache: bool,
    },
    /// Solve a product (or a compiled graph) under a scenario's priors (docs/planners.md).
    Solve {
        /// A `.dsm` spec (compiled on the fly, psi cached) or a `.graph.json`.
        input: PathBuf,
        #[arg(long)]
        system: Option<String>,
        /// Whose priors; default: the conditions' declared priors.
        #[arg(long)]
        scenario: Option<String>,
        #[arg(long, value_enum, default_value_t = PlannerKind::Exact)]
        planner: PlannerKind,
        /// Q-learning: training episodes.
        #[arg(long, default_value_t = 5000)]
        episodes: usize,
        /// Q-learning: the random seed (same seed, same policy).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// pbvi on a product: the discount of the flat model (a .pomdp file brings its own).
        #[arg(long, default_value_t = 0.99)]
        gamma: f64,
        /// Write the policy (with its evaluation) as JSON.
        #[arg(short, long)]
        output: Option<PathBuf>,
        #[arg(long)]
        json: bool,
        /// Compiling a .dsm: one state for every order of interchangeable parts (exact planner).
        #[arg(long)]
        symmetry: bool,
        #[command(flatten)]
        geometry: GeometryArgs,
    },
    /// The paper's experiment (Fig. 6): every system x scenario x planner solved and simulated.
    Experiment {
        file: PathBuf,
        /// Comma-separated systems; default: the product's own.
        #[arg(long)]
        systems: Option<String>,
        /// Comma-separated scenarios, or `all` (the default).
        #[arg(long)]
        scenarios: Option<String>,
        /// Comma-separated planners.
        #[arg(long, default_value = "deterministic,qlearning,exact")]
        planners: String,
        /// Simulated episodes per cell.
        #[arg(long, default_value_t = 1000)]
        episodes: usize,
        /// Q-learning's training episodes.
        #[arg(long, default_value_t = 5000)]
        q_episodes: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Where results.csv, results.md and the plots go; default: experiment-PRODUCT/.
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        geometry: GeometryArgs,
    },
    /// Assign products to robot systems by success probability and expected time.
    Assign {
        products: Vec<PathBuf>,
        /// Comma-separated systems to choose from.
        #[arg(long)]
        systems: String,
        /// `product weight` per line: the share of each product among arrivals (default equal).
        #[arg(long)]
        mix: Option<PathBuf>,
        /// Whose priors; default: the conditions' declared priors.
        #[arg(long)]
        scenario: Option<String>,
        #[command(flatten)]
        geometry: GeometryArgs,
    },
    /// The language server for editors (LSP over stdio; see editors/).
    Lsp,
    /// Run a policy (from `solve -o`) against simulated products: time distribution, success.
    Simulate {
        policy: PathBuf,
        #[arg(long, default_value_t = 1000)]
        episodes: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Fix the hidden conditions instead of drawing them: the ones that hold, by name
        /// (comma-separated), or `none`.
        #[arg(long)]
        truth: Option<String>,
        #[arg(long)]
        json: bool,
    },
    /// Execute a policy with a person at the terminal or a robot cell (docs/protocol.md).
    Run {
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
    },
    /// Export a compiled graph: Graphviz DOT, or a flat Cassandra .pomdp for other solvers.
    Export {
        graph: PathBuf,
        #[arg(long, value_enum)]
        format: ExportFormat,
        /// The scenario whose priors form the start belief (.pomdp); default: declared priors.
        #[arg(long)]
        scenario: Option<String>,
        /// Discount factor for .pomdp (must be below 1).
        #[arg(long, default_value_t = 0.99)]
        gamma: f64,
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Measure a stage (psi, planners, runtime) on this machine: the README's figures.
    Bench {
        /// What to measure (`psi`).
        #[arg(value_enum)]
        stage: BenchStage,
        /// Products to time (e.g. examples/*.dsm).
        specs: Vec<PathBuf>,
        #[command(flatten)]
        geometry: GeometryArgs,
    },
    /// Rewrite files in the canonical layout.
    Fmt {
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Change nothing; exit 1 if any file is not formatted.
        #[arg(long)]
        check: bool,
    },
}

/// Options of every command that computes psi.
#[derive(clap::Args)]
struct GeometryArgs {
    /// Directions sampled on the sphere, on top of the axes and geometry-derived ones.
    #[arg(long, default_value_t = 2048, value_parser = clap::value_parser!(u32).range(0..=1_000_000))]
    directions: u32,
    /// Contact tolerance in mm: gaps and interferences below it count as touching.
    #[arg(long, default_value_t = 0.1, value_parser = positive_mm)]
    tolerance: f64,
}

/// A tolerance must be a positive, finite length in mm.
fn positive_mm(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a positive length in mm (e.g. 0.1)")),
    }
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum PlannerKind {
    /// The paper's baseline: plan on the nominal model, replan on contradictions.
    Deterministic,
    /// Optimal over the belief space, for deterministic outcomes and observations.
    Exact,
    /// The paper's method: tabular Q-learning on the expectation-MDP.
    Qlearning,
    /// Point-based value iteration on the flat POMDP, with lower and upper bounds.
    Pbvi,
}

#[derive(Clone, Copy, ValueEnum)]
enum ExportFormat {
    /// A line per state and action, for people.
    Text,
    Dot,
    Pomdp,
}

#[derive(Clone, Copy, ValueEnum)]
enum BenchStage {
    /// psi: raw parry queries, each product, scaling with parts and directions.
    Psi,
    /// Planners: solve time, memory and value per product, scenario and planner.
    Planners,
    /// Runtime: per-step decision + belief update latency, simulated episodes per second.
    Runtime,
    /// The N-screw family (examples/meshes/lid_family): the exact planner with symmetry.
    Symmetry,
    /// The language server: check and hover latency per keystroke.
    Lsp,
}

#[derive(Clone, Copy, ValueEnum)]
enum Format {
    Human,
    Json,
}

impl GeometryArgs {
    fn options(&self) -> dsm_geometry::psi::Options {
        dsm_geometry::psi::Options {
            sampled: self.directions as usize,
            tolerance_mm: self.tolerance,
        }
    }
}

mod bench_cmd;
mod bench_plan;
mod experiment_cmd;
mod lsp_cmd;

/// Counts heap bytes so that `dsmc bench planners` can report a solve's peak memory.
#[global_allocator]
static ALLOCATOR: bench_plan::Counting = bench_plan::Counting;
mod geometry_cmd;
mod graph_cmd;
mod run_cmd;

/// The process's one World: every file read once per version, STEP parsed once.
pub(crate) fn world() -> &'static dsm_frontend::source::World {
    static WORLD: std::sync::OnceLock<dsm_frontend::source::World> = std::sync::OnceLock::new();
    WORLD.get_or_init(dsm_pipeline::disk_world)
}

fn main() -> ExitCode {
    // Die quietly when a reader such as `head` closes the pipe, like other command-line
    // tools, instead of panicking on the failed write.
    #[cfg(unix)]
    // SAFETY: restoring the default action of one signal before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    match cli.command {
        Command::Check { file, format } => check(&file, format),
        Command::Fmt { files, check } => fmt(&files, check),
        Command::Compile {
            file,
            system,
            output,
            max_states,
            failure_penalty,
            symmetry,
            geometry,
            json,
            no_cache,
        } => graph_cmd::compile(graph_cmd::CompileArgs {
            file: &file,
            system: system.as_deref(),
            output: output.as_deref(),
            geometry: geometry.options(),
            graph: dsm_builder::build::GraphOptions {
                max_states,
                failure_penalty: failure_penalty.map(f64::abs),
                symmetry,
            },
            json,
            cache: !no_cache,
        }),
        Command::Solve {
            input,
            system,
            scenario,
            planner,
            episodes,
            seed,
            gamma,
            output,
            json,
            symmetry,
            geometry,
        } => graph_cmd::solve(graph_cmd::SolveArgs {
            input: &input,
            system: system.as_deref(),
            scenario: scenario.as_deref(),
            planner: match planner {
                PlannerKind::Deterministic => "deterministic",
                PlannerKind::Exact => "exact",
                PlannerKind::Qlearning => "qlearning",
                PlannerKind::Pbvi => "pbvi",
            },
            gamma,
            q: dsm_runtime::solve::qlearning::Config {
                episodes,
                seed,
                ..Default::default()
            },
            output: output.as_deref(),
            json,
            symmetry,
            geometry: geometry.options(),
        }),
        Command::Experiment {
            file,
            systems,
            scenarios,
            planners,
            episodes,
            q_episodes,
            seed,
            out,
            geometry,
        } => experiment_cmd::experiment(experiment_cmd::ExperimentArgs {
            spec: &file,
            systems: systems.as_deref(),
            scenarios: scenarios.as_deref(),
            planners: Some(&planners),
            episodes,
            q_episodes,
            seed,
            out: out.as_deref(),
            geometry: geometry.options(),
        }),
        Command::Assign {
            products,
            systems,
            mix,
            scenario,
            geometry,
        } => experiment_cmd::assign(experiment_cmd::AssignArgs {
            products: &products,
            systems: &systems,
            mix: mix.as_deref(),
            scenario: scenario.as_deref(),
            geometry: geometry.options(),
        }),
        Command::Lsp => lsp_cmd::lsp(),
        Command::Simulate {
            policy,
            episodes,
            seed,
            truth,
            json,
        } => run_cmd::simulate(run_cmd::SimulateArgs {
            policy: &policy,
            episodes,
            seed,
            truth: truth.as_deref(),
            json,
        }),
        Command::Run {
            policy,
            interactive,
            stdio,
            listen,
            allow_remote,
            journal,
            resume,
            timeline,
        } => {
            let mode = match (interactive, stdio, listen.as_deref()) {
                (_, true, _) => run_cmd::Mode::Stdio,
                (_, _, Some(addr)) => run_cmd::Mode::Listen { addr, allow_remote },
                _ => run_cmd::Mode::Interactive,
            };
            run_cmd::run(run_cmd::RunArgs {
                policy: policy.as_deref(),
                mode,
                journal: journal.as_deref(),
                resume: resume.as_deref(),
                timeline: timeline.as_deref(),
            })
        }
        Command::Export {
            graph,
            format,
            scenario,
            gamma,
            output,
        } => {
            let f = match format {
                ExportFormat::Text => "text",
                ExportFormat::Dot => "dot",
                ExportFormat::Pomdp => "pomdp",
            };
            graph_cmd::export(&graph, f, scenario.as_deref(), gamma, output.as_deref())
        }
        Command::Bench {
            stage,
            specs,
            geometry,
        } => match stage {
            BenchStage::Psi => {
                bench_cmd::psi(&specs, geometry.directions as usize, geometry.tolerance)
            }
            BenchStage::Planners => bench_plan::planners(&specs),
            BenchStage::Runtime => bench_plan::runtime(&specs),
            BenchStage::Lsp => bench_plan::lsp(&specs),
            BenchStage::Symmetry => bench_plan::symmetry(
                specs
                    .first()
                    .map_or(Path::new("examples/meshes/lid_family"), PathBuf::as_path),
                &[1, 2, 4, 8, 12, 16, 20],
                0.2,
            ),
        },
        Command::Analyze {
            meshes,
            assembly,
            units,
            geometry,
            json,
        } => geometry_cmd::analyze(
            &meshes,
            assembly.as_deref(),
            &units,
            geometry.options(),
            json,
        ),
        Command::Psi {
            file,
            part_i,
            part_j,
            svg,
            geometry,
            no_cache,
        } => geometry_cmd::psi(
            &file,
            &part_i,
            part_j.as_deref(),
            svg.as_deref(),
            geometry.options(),
            !no_cache,
        ),
    }
}

fn check(file: &Path, format: Format) -> ExitCode {
    let checked = dsm_frontend::check(file, world());
    let diags = checked.diagnostics();
    let errors = diags.iter().filter(|d| d.is_error()).count();
    let warnings = diags.len() - errors;
    match format {
        Format::Human => {
            let color = std::io::stderr().is_terminal();
            eprint!("{}", diagnostic::render(&diags, &checked.db, color));
            if errors == 0 {
                eprintln!("{}: ok ({warnings} warning(s))", file.display());
            } else {
                eprintln!(
                    "{}: {errors} error(s), {warnings} warning(s)",
                    file.display()
                );
            }
        }
        Format::Json => {
            let json = serde_json::json!({
                "file": file.to_string_lossy(),
                "errors": errors,
                "warnings": warnings,
                "diagnostics": diags.iter().map(|d| diagnostic::to_json(d, &checked.db)).collect::<Vec<_>>(),
            });
            println!(
                "{}",
                serde_json::to_string_pretty(&json).unwrap_or_default()
            );
        }
    }
    if errors == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

fn fmt(files: &[PathBuf], check_only: bool) -> ExitCode {
    let mut failed = false;
    for file in files {
        match fmt_one(file, check_only) {
            Ok(true) => {}
            Ok(false) => {
                failed = true;
                eprintln!(
                    "{}: not formatted (run `dsmc fmt {}`)",
                    file.display(),
                    file.display()
                );
            }
            Err(d) => {
                failed = true;
                let mut db = dsm_frontend::source::SourceDb::default();
                let text = std::fs::read_to_string(file).unwrap_or_default();
                let id = db.add(file.clone(), text);
                let d = d.with_file(id, file);
                eprint!(
                    "{}",
                    diagnostic::render(&[d], &db, std::io::stderr().is_terminal())
                );
            }
        }
    }
    if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

/// Formats one file; `Ok(true)` when it was (or now is) formatted.
fn fmt_one(file: &Path, check_only: bool) -> Result<bool, FmtError> {
    let text = std::fs::read_to_string(file).map_err(|e| FmtError::Io(e.to_string()))?;
    let ast = dsm_grammar::parse(&text).map_err(FmtError::Syntax)?;
    let formatted = dsm_grammar::format::format(&ast, &text);
    if formatted == text {
        return Ok(true);
    }
    if check_only {
        return Ok(false);
    }
    write_atomic(file, &formatted).map_err(|e| FmtError::Io(e.to_string()))?;
    Ok(true)
}

enum FmtError {
    Io(String),
    Syntax(dsm_grammar::ParseError),
}

impl FmtError {
    fn with_file(self, file: dsm_frontend::source::FileId, path: &Path) -> Diagnostic {
        match self {
            FmtError::Io(e) => Diagnostic::error(
                "unreadable-file",
                format!("cannot format `{}`: {e}", path.display()),
            ),
            FmtError::Syntax(e) => {
                let d = Diagnostic::error("syntax", e.message)
                    .at(dsm_frontend::source::Loc { file, span: e.span }, "here");
                match e.hint {
                    Some(h) => d.hint(h),
                    None => d,
                }
            }
        }
    }
}

/// Writes through a temporary file in the same folder and renames it over the target, so
/// an interrupted write never leaves a half-written file.
pub(crate) fn write_atomic(path: &Path, contents: &str) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.dsmc-tmp"));
    let mut f = std::fs::File::create(&tmp)?;
    f.write_all(contents.as_bytes())?;
    f.sync_all()?;
    std::fs::rename(&tmp, path)
}
