//! `dsmc`, the dsm command line: parses the command line and hands it to the command's
//! module under `cmd/`, which owns its arguments and its output.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod cmd;

use cmd::{
    analyze, assign, bench, check, compile, experiment, explain, export, fmt, lsp, psi, run,
    simulate, solve,
};

/// Counts heap bytes so that `dsmc bench planners` can report a solve's peak memory; only
/// with `--features bench-alloc`, so that no other command pays for the counting.
#[cfg(feature = "bench-alloc")]
#[global_allocator]
static ALLOCATOR: cmd::bench::alloc::Counting = cmd::bench::alloc::Counting;

#[derive(Parser)]
#[command(
    name = "dsmc",
    version,
    about = "From CAD to POMDP: the dsm disassembly planner's compiler"
)]
struct Cli {
    /// Worker threads for psi and the solvers, 1 to 256 (default: RAYON_NUM_THREADS, else
    /// one per core). Outputs are the same whatever the count.
    #[arg(long, global = true, value_parser = clap::value_parser!(u16).range(1..=MAX_THREADS as i64))]
    threads: Option<u16>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Parse, resolve and check a specification and its imports.
    Check(check::Args),
    /// Free directions of every part of an assembly given as meshes alone (no .dsm file).
    Analyze(analyze::Args),
    /// psi_ij(theta, phi) between two parts of a product, or part i's removability.
    Psi(psi::Args),
    /// Build the POMDP graph of a product on one robot system (docs/model.md).
    Compile(compile::Args),
    /// Solve a product (or a compiled graph) under a scenario's priors (docs/planners.md).
    Solve(solve::Args),
    /// Why the plan is what it is: per target what goes first, what holds an unreachable
    /// one, and why the policy decides as it does.
    Explain(explain::Args),
    /// The paper's experiment (Fig. 6): every system x scenario x planner solved and simulated.
    Experiment(experiment::Args),
    /// Assign products to robot systems by success probability and expected time.
    Assign(assign::Args),
    /// The language server for editors (LSP over stdio; see editors/).
    Lsp(lsp::Args),
    /// Run a policy (from `solve -o`) against simulated products: time distribution, success.
    Simulate(simulate::Args),
    /// Execute a policy with a person at the terminal or a robot cell (docs/protocol.md).
    Run(run::Args),
    /// Export a compiled graph: Graphviz DOT, or a flat Cassandra .pomdp for other solvers.
    Export(export::Args),
    /// Measure a stage (psi, planners, runtime) on this machine: the README's figures.
    Bench(bench::Args),
    /// Rewrite files in the canonical layout.
    Fmt(fmt::Args),
}

impl Command {
    fn run(self) -> ExitCode {
        match self {
            Command::Check(a) => a.run(),
            Command::Analyze(a) => a.run(),
            Command::Psi(a) => a.run(),
            Command::Compile(a) => a.run(),
            Command::Solve(a) => a.run(),
            Command::Experiment(a) => a.run(),
            Command::Explain(a) => a.run(),
            Command::Assign(a) => a.run(),
            Command::Lsp(a) => a.run(),
            Command::Simulate(a) => a.run(),
            Command::Run(a) => a.run(),
            Command::Export(a) => a.run(),
            Command::Bench(a) => a.run(),
            Command::Fmt(a) => a.run(),
        }
    }
}

/// The process's one World: every file read once per version, STEP parsed once.
pub(crate) fn world() -> &'static dsm_frontend::source::World {
    static WORLD: std::sync::OnceLock<dsm_frontend::source::World> = std::sync::OnceLock::new();
    WORLD.get_or_init(dsm_pipeline::disk_world)
}

/// The most worker threads `RAYON_NUM_THREADS` may ask for: each costs a stack and the
/// work does not split finer, while thousands stall the machine (or abort the pool's start).
const MAX_THREADS: usize = 256;

/// The thread count the environment asks for (`None`: unset or 0, one per core), or why
/// it is refused: a number from 0 to [`MAX_THREADS`], as the thread pool reads it.
fn env_threads() -> Result<Option<usize>, String> {
    let Some(value) = std::env::var_os("RAYON_NUM_THREADS") else {
        return Ok(None);
    };
    let text = value.to_string_lossy();
    match text.trim().parse::<usize>() {
        Ok(n) if n <= MAX_THREADS => Ok(Some(n).filter(|&n| n > 0)),
        _ => Err(format!(
            "RAYON_NUM_THREADS=`{text}`: expected a thread count from 1 to {MAX_THREADS} (0 or unset: one per core)"
        )),
    }
}

fn main() -> ExitCode {
    // Die quietly when a reader such as `head` closes the pipe, like other command-line
    // tools, instead of panicking on the failed write.
    #[cfg(unix)]
    // SAFETY: restoring the default action of one signal before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let env = match env_threads() {
        Ok(n) => n,
        Err(why) => {
            eprintln!("error: {why}");
            return ExitCode::from(2);
        }
    };
    let cli = Cli::parse();
    if let Err(code) = start_threads(cli.threads.map(usize::from).or(env)) {
        return code;
    }
    cli.command.run()
}

/// Whether `n` threads can run at once: each is started and waits until all have been (or
/// one failed to start), then all are joined, so their stacks are given back.
fn threads_start(n: usize) -> bool {
    use std::sync::{Arc, Condvar, Mutex};
    let gate = Arc::new((Mutex::new(false), Condvar::new()));
    let mut started = vec![];
    let mut ok = true;
    for _ in 0..n {
        let gate = gate.clone();
        let spawned = std::thread::Builder::new().spawn(move || {
            let (open, cv) = &*gate;
            let mut is_open = open.lock().unwrap_or_else(|e| e.into_inner());
            while !*is_open {
                is_open = cv.wait(is_open).unwrap_or_else(|e| e.into_inner());
            }
        });
        match spawned {
            Ok(h) => started.push(h),
            Err(_) => {
                ok = false;
                break;
            }
        }
    }
    let (open, cv) = &*gate;
    *open.lock().unwrap_or_else(|e| e.into_inner()) = true;
    cv.notify_all();
    for h in started {
        let _ = h.join();
    }
    ok
}

/// Starts the worker pool with `asked` threads (`--threads`, else the environment's count),
/// else one per core. Where the system cannot start that many, fewer are started (halving,
/// down to one) with a note, rather than the pool's first use panicking.
fn start_threads(asked: Option<usize>) -> Result<(), ExitCode> {
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let wanted = asked.unwrap_or(cores).clamp(1, MAX_THREADS);
    let mut n = wanted;
    // The global pool can be set up once only, even when that attempt fails to start its
    // threads: each count is tried first with plain threads, which are joined (their stacks
    // given back) before the next try, and the pool is built with the first that started.
    while n > 1 && !threads_start(n) {
        n /= 2;
    }
    if let Err(e) = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global()
    {
        eprintln!("error: cannot start {n} worker threads: {e}");
        return Err(ExitCode::from(1));
    }
    if n < wanted {
        eprintln!("note: started {n} worker threads of the {wanted} asked for");
    }
    Ok(())
}
