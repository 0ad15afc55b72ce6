//! `dsmc compile`: a spec's POMDP graph on one robot system, written as JSON, summarised.

use super::common::{
    GeometryArgs, cache_dir, check_destination, note_input, print_json, render_failure,
    render_warnings, write_output,
};
use dsm_builder::build::GraphOptions;
use dsm_pipeline::{CompileOptions, Compiled};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct Args {
    file: PathBuf,
    /// The robot cell; default: the product's `system`.
    #[arg(long)]
    system: Option<String>,
    /// Where to write the graph; default: FILE.SYSTEM.graph.json beside the spec. A path
    /// ending in `.gz` (`g.json.gz`) is written gzip-compressed.
    #[arg(short, long)]
    output: Option<PathBuf>,
    /// States beyond this are an error, not an out-of-memory.
    #[arg(long, default_value_t = 200_000)]
    max_states: usize,
    /// The reward of giving up; default: minus the targets' total value.
    #[arg(long, value_parser = super::common::finite_reward)]
    failure_penalty: Option<f64>,
    /// One state for every order of interchangeable parts (only the exact planner and
    /// the runtime follow such graphs).
    #[arg(long)]
    symmetry: bool,
    /// Act on every part, also those that cannot matter for the targets (by default
    /// they stay in place: `parts_ignored` in the JSON summary; the optimum is the same).
    #[arg(long)]
    all_parts: bool,
    #[command(flatten)]
    geometry: GeometryArgs,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    /// Recompute psi even when the cache holds it.
    #[arg(long)]
    no_cache: bool,
}

impl Args {
    pub fn run(self) -> ExitCode {
        // What can be refused before the work is (the spec itself, a link, a FIFO); the
        // imports and meshes are known once read, and checked when the graph is written.
        if let Some(out) = &self.output {
            note_input(&self.file);
            if let Err(code) = check_destination(out) {
                return code;
            }
        }
        let options = CompileOptions {
            geometry: self.geometry.options(),
            graph: GraphOptions {
                max_states: self.max_states,
                // A penalty is a cost whichever sign the user wrote it with.
                failure_penalty: self.failure_penalty.map(f64::abs),
                symmetry: self.symmetry,
                all_parts: self.all_parts,
            },
            cache_dir: cache_dir(&self.file, !self.no_cache),
        };
        let compiled = dsm_pipeline::compile_spec(
            crate::world(),
            &self.file,
            self.system.as_deref(),
            &options,
        );
        let compiled = match compiled {
            Ok(c) => c,
            Err(f) => {
                render_failure(&f);
                return ExitCode::from(1);
            }
        };
        render_warnings(&compiled);
        let Compiled { graph, timings, .. } = compiled;
        let out = self.output.unwrap_or_else(|| {
            self.file
                .with_extension(format!("{}.graph.json", graph.system))
        });
        if let Err(code) = write_output(&out, &graph.to_json()) {
            return code;
        }
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        // Parts the plan may act on, and those that stay in place (clamped, or unable to
        // matter for the targets).
        let names = |in_plan: bool| -> Vec<&str> {
            graph
                .parts
                .iter()
                .filter(|p| p.in_plan == in_plan)
                .map(|p| p.name.as_str())
                .collect()
        };
        if self.json {
            print_json(&serde_json::json!({
                "product": graph.product,
                "system": graph.system,
                "output": out.to_string_lossy(),
                "parts": graph.parts.len(),
                "hidden_variables": graph.hidden.len(),
                "actions": graph.actions.len(),
                "states": graph.states.len(),
                "edges": graph.edges(),
                "parts_in_plan": names(true),
                "parts_ignored": names(false),
                "time_ms": {
                    "check": ms(timings.check),
                    "geometry": ms(timings.geometry),
                    "graph": ms(timings.graph),
                },
            }));
        } else {
            super::common::say(format_args!(
                "{} on system {}: {} parts, {} hidden variables, {} states, {} actions, {} edges -> {}",
                graph.product,
                graph.system,
                graph.parts.len(),
                graph.hidden.len(),
                graph.states.len(),
                graph.actions.len(),
                graph.edges(),
                out.display()
            ));
            super::common::say(format_args!(
                "time: check {:.0} ms, geometry {:.0} ms, graph {:.0} ms",
                ms(timings.check),
                ms(timings.geometry),
                ms(timings.graph)
            ));
        }
        ExitCode::SUCCESS
    }
}
