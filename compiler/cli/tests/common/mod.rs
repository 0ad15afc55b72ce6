//! Compiling the example products in tests, with paths relative to the workspace.
#![allow(dead_code)]

use dsm_builder::build::GraphOptions;
use dsm_frontend::source::FsProvider;
use dsm_geometry::psi::Options;
use dsm_runtime::model::graph::Graph;
use std::path::Path;

pub const GEOMETRY: Options = Options {
    sampled: 512,
    tolerance_mm: 0.1,
};

pub fn compile(product: &str, system: &str) -> Graph {
    compile_with(product, system, GraphOptions::default()).expect("compiles")
}

pub fn compile_with(product: &str, system: &str, opts: GraphOptions) -> Result<Graph, String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../examples/{product}.dsm"));
    // Paths relative to the workspace, so hashes and names do not depend on the clone.
    let rel = Path::new("examples").join(format!("{product}.dsm"));
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let provider = Rooted(root);
    let checked = dsm_frontend::check(&rel, &provider);
    let model = checked
        .model
        .unwrap_or_else(|| panic!("{} checks", path.display()));
    dsm_pipeline::compile(
        &model,
        &checked.db,
        &provider,
        Some(system),
        &dsm_pipeline::CompileOptions {
            geometry: GEOMETRY,
            graph: opts,
            cache_dir: None,
        },
    )
    .map(|(g, _, _)| g)
    .map_err(|e| {
        e.iter()
            .map(|e| e.diagnostic().message)
            .collect::<Vec<_>>()
            .join("; ")
    })
}

/// The exact policy of an example product, its graph made on demand (as `dsmc solve SPEC`
/// does); panics when it does not solve.
pub fn solve_on_demand(
    product: &str,
    system: &str,
    scenario: Option<&str>,
) -> dsm_pipeline::SolvedOnDemand {
    let rel = Path::new("examples").join(format!("{product}.dsm"));
    let provider = Rooted(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."));
    let options = dsm_pipeline::CompileOptions {
        geometry: GEOMETRY,
        graph: GraphOptions::default(),
        cache_dir: None,
    };
    match dsm_pipeline::solve_spec_on_demand(
        &provider,
        &rel,
        Some(system),
        scenario,
        None,
        &options,
    ) {
        Ok(s) => s,
        Err(_) => panic!("{product}/{system}: does not solve on demand"),
    }
}

pub struct Rooted(std::path::PathBuf);

impl Rooted {
    pub fn new(root: std::path::PathBuf) -> Rooted {
        Rooted(root)
    }
}

impl dsm_frontend::source::Provider for Rooted {
    fn read(&self, path: &Path) -> std::io::Result<String> {
        FsProvider.read(&self.0.join(path))
    }
    fn exists(&self, path: &Path) -> bool {
        self.0.join(path).is_file()
    }
    fn is_folder(&self, path: &Path) -> bool {
        self.0.join(path).is_dir()
    }
    fn read_bytes(&self, path: &Path) -> std::io::Result<Vec<u8>> {
        FsProvider.read_bytes(&self.0.join(path))
    }
}

/// A policy's expectation computed by playing every hidden assignment through the runtime
/// (exact when outcomes are deterministic): (time, total reward, success probability).
pub fn played_expectation(
    exec: &dsm_runtime::policy::Executor<'_>,
    priors: &[f64],
) -> (f64, f64, f64) {
    let n = priors.len();
    let (mut time, mut reward, mut success) = (0.0, 0.0, 0.0);
    for h in 0..1usize << n {
        let t: Vec<bool> = (0..n).map(|v| h >> v & 1 == 1).collect();
        let w: f64 = t
            .iter()
            .zip(priors)
            .map(|(&x, &q)| if x { q } else { 1.0 - q })
            .product();
        if w > 0.0 {
            let ep = dsm_runtime::simulate::episode(exec, 1, 0, Some(&t));
            time += w * ep.time_s;
            reward += w * ep.reward;
            success += w * f64::from(u8::from(ep.success));
        }
    }
    (time, reward, success)
}

/// Compiles a spec held in memory with everything it reads (meshes too), at the tests'
/// geometry options; panics with the diagnostics when it does not check or compile.
pub fn compile_in_memory(provider: &dsm_frontend::source::MemProvider, spec: &str) -> Graph {
    let checked = dsm_frontend::check(Path::new(spec), provider);
    let model = checked
        .model
        .unwrap_or_else(|| panic!("{spec} checks: {:?}", checked.errors));
    let options = dsm_pipeline::CompileOptions {
        geometry: GEOMETRY,
        graph: GraphOptions::default(),
        cache_dir: None,
    };
    dsm_pipeline::compile(&model, &checked.db, provider, None, &options)
        .map(|(g, _, _)| g)
        .unwrap_or_else(|e| {
            let messages: Vec<String> = e.iter().map(|e| e.diagnostic().message).collect();
            panic!("{spec} compiles: {messages:?}")
        })
}

/// The names of the parts a graph's plan may act on, in part order.
pub fn in_plan(g: &Graph) -> Vec<&str> {
    g.parts
        .iter()
        .filter(|p| p.in_plan)
        .map(|p| p.name.as_str())
        .collect()
}
