//! The stages wired together, as the CLI, the language server, benches and tests call
//! them: one [`World`] for all IO (with the geometry stage's STEP reader injected into the
//! front end), then spec -> model -> psi -> graph -> policy.
//!
//! Each function here is a thin composition of the stage crates' public functions; the
//! only logic of its own is what needs two stages at once (the likely base of a product
//! that clamps nothing is named from psi's contacts).

pub mod experiment;
pub mod explain;

use dsm_builder::build::{self, GraphOptions};
use dsm_builder::lazy::OnDemandError;
use dsm_frontend::error::CheckError;
use dsm_frontend::model::{Geometry, Model};
use dsm_frontend::source::{Provider, SourceDb, World};
use dsm_geometry::psi;
use dsm_runtime::model::graph::{GiveUp, Graph, SourceHash};
use dsm_runtime::policy::PolicyFile;
use std::path::Path;
use std::time::{Duration, Instant};

/// The World of the command line: files from the disk, STEP assemblies read by the
/// geometry stage.
pub fn disk_world() -> World {
    World::disk().with_assemblies(Box::new(dsm_geometry::step::StepReader))
}

/// Time spent per stage, for the compile summary.
#[derive(Debug, Default)]
pub struct Timings {
    pub check: Duration,
    pub geometry: Duration,
    pub graph: Duration,
}

/// How to compile a spec: psi's options, the graph's, and where psi is cached.
#[derive(Clone, Debug, Default)]
pub struct CompileOptions {
    pub geometry: psi::Options,
    pub graph: GraphOptions,
    /// The folder psi's cache lives in; `None` computes psi afresh.
    pub cache_dir: Option<std::path::PathBuf>,
}

/// A compiled spec: the sources it came from, its model, and the graph on one system.
pub struct Compiled {
    pub db: SourceDb,
    pub model: Model,
    pub graph: Graph,
    /// Findings that did not stop compilation (warnings): the check's in source order,
    /// then the later stages'.
    pub warnings: Vec<CheckError>,
    pub timings: Timings,
    /// Tools with an envelope (`reach:`) that cannot reach a part of the plan they would
    /// take, with the parts in the way, in words (`dsmc explain`; empty when no tool declares one).
    pub out_of_reach: Vec<String>,
}

/// Why a spec did not compile: every finding, warnings included (the check's in source
/// order, then the later stages'), with the sources they point into.
pub struct Failed {
    pub db: SourceDb,
    pub errors: Vec<CheckError>,
}

/// The whole front half of the pipeline: check the spec at `path`, compute psi (cached),
/// build the graph on `system` (default: the product's own).
pub fn compile_spec(
    world: &dyn Provider,
    path: &Path,
    system: Option<&str>,
    options: &CompileOptions,
) -> Result<Compiled, Failed> {
    let CheckedProduct {
        model,
        db,
        mut findings,
        check_time,
    } = check_product(world, path)?;
    // The check's findings in source order (as `Checked::diagnostics` renders them), then
    // the later stages' in the order they were found.
    findings.sort_by_key(|e| {
        e.diagnostic()
            .primary
            .as_ref()
            .map(|l| (l.loc.file, l.loc.span.start))
    });
    match compile_noting_reach(&model, &db, world, system, options) {
        Ok((graph, warnings, mut timings, out_of_reach)) => {
            timings.check = check_time;
            Ok(Compiled {
                db,
                model,
                graph,
                warnings: merge_warnings(findings, warnings),
                timings,
                out_of_reach,
            })
        }
        Err(errors) => {
            findings.extend(errors);
            Err(Failed {
                db,
                errors: findings,
            })
        }
    }
}

/// A spec that checks and declares a product: its model and sources, the check's
/// findings (warnings) and how long the check took.
struct CheckedProduct {
    model: Model,
    db: SourceDb,
    findings: Vec<CheckError>,
    check_time: std::time::Duration,
}

/// Checks the spec at `path`; a file that declares no product (a library) fails with
/// `not-a-product`.
fn check_product(world: &dyn Provider, path: &Path) -> Result<CheckedProduct, Failed> {
    let t = Instant::now();
    let checked = dsm_frontend::check(path, world);
    let check_time = t.elapsed();
    let Some(model) = checked.model else {
        return Err(Failed {
            db: checked.db,
            errors: checked.errors,
        });
    };
    if model.product.is_none() {
        let mut errors = checked.errors;
        errors.push(CheckError::NotAProduct {
            path: path.to_path_buf(),
        });
        return Err(Failed {
            db: checked.db,
            errors,
        });
    }
    Ok(CheckedProduct {
        model,
        db: checked.db,
        findings: checked.errors,
        check_time,
    })
}

/// The check's findings, then the later stages' warnings. Geometry names the likely base
/// better than the check could, so its no-fixed-part warning replaces the check's.
fn merge_warnings(mut findings: Vec<CheckError>, later: Vec<CheckError>) -> Vec<CheckError> {
    let no_fixed = |w: &CheckError| matches!(w, CheckError::NoFixedPart { .. });
    if later.iter().any(no_fixed) {
        findings.retain(|f| !no_fixed(f));
    }
    findings.extend(later);
    findings
}

/// A checked product made ready for the graph stage: the system, psi and the solids.
struct Prepared<'m> {
    system: &'m dsm_frontend::model::System,
    analysis: psi::Analysis,
    solids: Vec<psi::Solid>,
    warnings: Vec<CheckError>,
    timings: Timings,
}

/// The system named (default: the product's own), then geometry (cached).
fn prepare<'m>(
    model: &'m Model,
    world: &dyn Provider,
    system: Option<&str>,
    options: &CompileOptions,
) -> Result<Prepared<'m>, Vec<CheckError>> {
    let available = || model.systems.iter().map(|s| s.name.clone()).collect();
    let name = system.map(str::to_string).or_else(|| {
        model
            .product
            .as_ref()?
            .system
            .as_ref()
            .map(|s| s.name.clone())
    });
    let Some(system) = name.as_deref().and_then(|n| model.system(n)) else {
        return Err(vec![CheckError::NoSystem {
            name,
            available: available(),
        }]);
    };
    let mut timings = Timings::default();
    let t = Instant::now();
    let (analysis, mut warnings, solids) = dsm_geometry::analyze_model(
        model,
        world,
        options.geometry,
        options.cache_dir.as_deref(),
        &|| {},
    )?;
    timings.geometry = t.elapsed();
    warnings.extend(no_fixed_part(model, &analysis));
    Ok(Prepared {
        system,
        analysis,
        solids,
        warnings,
        timings,
    })
}

/// The graph of a checked product on one system: geometry (cached), then the graph, with
/// the hashes of every source and mesh it came from.
pub fn compile(
    model: &Model,
    db: &SourceDb,
    world: &dyn Provider,
    system: Option<&str>,
    options: &CompileOptions,
) -> Result<(Graph, Vec<CheckError>, Timings), Vec<CheckError>> {
    compile_noting_reach(model, db, world, system, options).map(|(g, w, t, _)| (g, w, t))
}

/// ", removing PART with TOOL" where `field` is an action's (`actions[6].time_s`).
fn action_named(graph: &Graph, field: &str) -> String {
    use dsm_runtime::model::graph::ActionKind;
    let index = field
        .strip_prefix("actions[")
        .and_then(|r| r.split(']').next())
        .and_then(|i| i.parse::<usize>().ok());
    let Some(a) = index.and_then(|i| graph.actions.get(i)) else {
        return String::new();
    };
    let verb = match a.kind {
        ActionKind::Remove => "removing",
        ActionKind::Destroy => "cutting",
        ActionKind::GiveUp => "giving up",
        ActionKind::Inspect => "inspecting",
    };
    let part = a
        .part
        .and_then(|p| graph.parts.get(p))
        .map(|p| p.name.as_str());
    let tool = a.tool.and_then(|t| graph.tools.get(t));
    match (part, tool, a.kind) {
        (Some(p), Some(t), ActionKind::Remove | ActionKind::Destroy) => {
            format!(", {verb} `{p}` with `{t}`")
        }
        (Some(p), _, _) => format!(", {verb} `{p}`"),
        _ => format!(", {verb}"),
    }
}

/// A graph, its warnings and timings, and the tools out of reach in words.
type CompiledParts = (Graph, Vec<CheckError>, Timings, Vec<String>);

/// [`compile`], and in words every tool with an envelope that cannot reach a part of the
/// plan it would take (`dsm_builder::reach::out_of_reach`).
fn compile_noting_reach(
    model: &Model,
    db: &SourceDb,
    world: &dyn Provider,
    system: Option<&str>,
    options: &CompileOptions,
) -> Result<CompiledParts, Vec<CheckError>> {
    let Prepared {
        system,
        analysis,
        solids,
        mut warnings,
        mut timings,
    } = prepare(model, world, system, options)?;
    let t = Instant::now();
    let mut graph =
        build::build(model, system, &analysis, &solids, options.graph).map_err(|e| {
            vec![CheckError::Graph {
                message: e.to_string(),
            }]
        })?;
    timings.graph = t.elapsed();
    graph.sources = source_hashes(model, db, world);
    // What `compile` writes, `solve` and `export` read back: figures each within their own
    // range (a slow speed over a long pull, a value of 1e12 s) can still make a time or a
    // reward the graph format refuses, so the graph is checked as the reader will check it.
    graph.validate().map_err(|e| {
        vec![CheckError::GraphOutOfRange {
            message: format!(
                "the graph would not load again ({}: {}{})",
                e.field,
                e.problem,
                action_named(&graph, &e.field)
            ),
        }]
    })?;
    warnings.extend(never_removed(model, system, &analysis, &solids, &graph));
    // Only the parts the plan may act on: a tool that cannot reach a part the plan leaves
    // in place explains nothing about the plan.
    let out_of_reach = dsm_builder::reach::out_of_reach(model, system, &analysis, &solids)
        .iter()
        .filter(|o| graph.parts.get(o.part).is_some_and(|p| p.in_plan))
        .map(|o| dsm_builder::reach::describe_out_of_reach(model, o))
        .collect();
    Ok((graph, warnings, timings, out_of_reach))
}

/// A spec solved by the exact planner with the graph made as its search needs it.
pub struct SolvedOnDemand {
    pub db: SourceDb,
    pub model: Model,
    /// The policy, over the part of the graph it reaches.
    pub file: PolicyFile,
    pub warnings: Vec<CheckError>,
    /// `graph` is the time to make states and search them together.
    pub timings: Timings,
    /// States made (expanded, or reached as an outcome of an expanded one).
    pub states_made: usize,
    /// States whose actions the search made and weighed.
    pub states_expanded: usize,
}

/// Why a spec could not be solved on demand.
pub enum SolveSpecError {
    /// The spec did not check or its geometry failed (as [`compile_spec`] reports it).
    Failed(Failed),
    UnknownScenario {
        name: String,
        available: Vec<String>,
    },
    /// The graph builder or the planner refused (too many states, noisy observers, ...).
    Solve(OnDemandError),
}

/// Check, geometry, then the exact planner's search making the graph on demand
/// (`dsm_builder::lazy`): what `dsmc solve SPEC` does, so that memory and time follow the
/// states the optimal policy needs rather than every reachable one. `scenario`: whose
/// priors (`None`: the conditions' declared priors); `give_up`: the mode, overriding the
/// product's.
pub fn solve_spec_on_demand(
    world: &dyn Provider,
    path: &Path,
    system: Option<&str>,
    scenario: Option<&str>,
    give_up: Option<GiveUp>,
    options: &CompileOptions,
) -> Result<SolvedOnDemand, SolveSpecError> {
    solve_spec_on_demand_with(
        world,
        path,
        system,
        scenario,
        give_up,
        options,
        dsm_runtime::solve::exact::Options::default(),
    )
}

/// [`solve_spec_on_demand`] within the exact search's budget.
pub fn solve_spec_on_demand_with(
    world: &dyn Provider,
    path: &Path,
    system: Option<&str>,
    scenario: Option<&str>,
    give_up: Option<GiveUp>,
    options: &CompileOptions,
    search: dsm_runtime::solve::exact::Options,
) -> Result<SolvedOnDemand, SolveSpecError> {
    let CheckedProduct {
        model,
        db,
        findings,
        check_time,
    } = check_product(world, path).map_err(SolveSpecError::Failed)?;
    let priors = match scenario {
        None => model.priors(None),
        Some(name) => match model.scenarios.iter().find(|s| s.name == name) {
            Some(s) => model.priors(Some(s)),
            None => {
                return Err(SolveSpecError::UnknownScenario {
                    name: name.into(),
                    available: model.scenarios.iter().map(|s| s.name.clone()).collect(),
                });
            }
        },
    };
    let prepared = match prepare(&model, world, system, options) {
        Ok(p) => p,
        Err(errors) => {
            let mut all = findings;
            all.extend(errors);
            return Err(SolveSpecError::Failed(Failed { db, errors: all }));
        }
    };
    let mut timings = prepared.timings;
    timings.check = check_time;
    let t = Instant::now();
    let solved = dsm_builder::lazy::solve(
        &model,
        prepared.system,
        &prepared.analysis,
        &prepared.solids,
        options.graph,
        give_up,
        &priors,
        search,
    )
    .map_err(SolveSpecError::Solve)?;
    let solve_ms = t.elapsed().as_secs_f64() * 1e3;
    timings.graph = t.elapsed();
    let mut graph = solved.graph;
    graph.sources = source_hashes(&model, &db, world);
    let states_expanded = solved.policy.states_expanded;
    let rule = dsm_runtime::planner::Exact::solved(&graph, solved.policy);
    let file = dsm_runtime::planner::wrap("exact", &graph, scenario, priors, rule, solve_ms);
    let warnings = merge_warnings(findings, prepared.warnings);
    Ok(SolvedOnDemand {
        db,
        model,
        file,
        warnings,
        timings,
        states_made: solved.states_made,
        states_expanded,
    })
}

/// The on-demand search's bound on the start state's value (the spec's priors, before any
/// reading; `dsm_builder::lazy::start_bound`): never below the optimal expected total
/// reward. `None` when the spec does not check or compile.
pub fn start_bound(
    world: &dyn Provider,
    path: &Path,
    system: Option<&str>,
    options: &CompileOptions,
) -> Option<f64> {
    let checked = check_product(world, path).ok()?;
    let model = &checked.model;
    let prepared = prepare(model, world, system, options).ok()?;
    dsm_builder::lazy::start_bound(
        model,
        prepared.system,
        &prepared.analysis,
        &prepared.solids,
        options.graph,
        &model.priors(None),
    )
    .ok()
}

/// A warning per target that no state of the graph removes intact, with the chain of
/// parts that holds it on this system (from psi, nominally).
fn never_removed(
    model: &Model,
    system: &dsm_frontend::model::System,
    analysis: &psi::Analysis,
    solids: &[psi::Solid],
    graph: &Graph,
) -> Vec<CheckError> {
    let Some(product) = &model.product else {
        return vec![];
    };
    let held = dsm_builder::reach::unreachable(model, system, analysis, solids);
    product
        .targets
        .iter()
        .filter(|t| !dsm_runtime::explain::reachable(graph, t.index))
        .map(|t| {
            let reasons = held
                .iter()
                .find(|u| u.target == t.index)
                .map(|u| dsm_builder::reach::describe(model, system, u))
                .unwrap_or_default();
            CheckError::TargetNeverRemoved {
                at: Some(product.at),
                part: t.name.clone(),
                system: system.name.clone(),
                reasons,
            }
        })
        .collect()
}

/// A warning when the product clamps nothing: without a fixed part, geometry lets the plan
/// pull the base out from under the rest. The likely base is the part with the most
/// contacts (ties: the first declared); it replaces the check's kind-based guess.
fn no_fixed_part(model: &Model, analysis: &psi::Analysis) -> Option<CheckError> {
    let product = model.product.as_ref()?;
    if !product.fixed.is_empty() {
        return None;
    }
    let mut count = vec![0usize; analysis.len()];
    for &(i, j) in &analysis.contacts {
        count[i] += 1;
        count[j] += 1;
    }
    let likely = (0..count.len())
        .filter(|&i| count[i] > 0)
        .max_by_key(|&i| (count[i], std::cmp::Reverse(i)))
        .map(|i| analysis.names[i].clone());
    Some(CheckError::NoFixedPart {
        at: Some(product.at),
        likely,
        by_contacts: true,
    })
}

fn hash(bytes: &[u8]) -> String {
    format!("{:016x}", xxhash_rust::xxh3::xxh3_64(bytes))
}

/// The hashes of every source file and mesh a graph came from, so that a policy can tell
/// whether it still matches its product.
fn source_hashes(model: &Model, db: &SourceDb, world: &dyn Provider) -> Vec<SourceHash> {
    let mut out: Vec<SourceHash> = db
        .iter()
        .map(|(id, f)| SourceHash {
            path: db.display_path(id),
            xxh3: hash(f.text.as_bytes()),
        })
        .collect();
    let mut meshes: Vec<&Path> = model
        .parts
        .iter()
        .filter_map(|p| match &p.geometry {
            Geometry::Mesh { path, .. } | Geometry::Step { path, .. } => Some(path.as_path()),
            _ => None,
        })
        .collect();
    meshes.sort();
    meshes.dedup();
    for m in meshes {
        let bytes = world.read_bytes(m).unwrap_or_default();
        out.push(SourceHash {
            path: m.to_string_lossy().replace('\\', "/"),
            xxh3: hash(&bytes),
        });
    }
    out
}
