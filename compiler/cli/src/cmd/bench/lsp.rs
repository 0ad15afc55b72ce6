//! `dsmc bench lsp`: edit-to-diagnostics latency as the language server sees it. One World
//! holds the "editor's" buffer over the disk, as the server's does; each iteration changes
//! the buffer (a comment that differs every time, so nothing is served stale) and times a
//! fresh analysis plus its diagnostics. The first, cold analysis is shown beside the
//! median, so that a reader sees what the World's cache saves.

use dsm_frontend::ide::Analysis;
use dsm_frontend::source::Provider;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Timed edits per spec, after one untimed warm-up edit.
const EDITS: usize = 50;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

pub fn lsp(specs: &[PathBuf]) -> ExitCode {
    // One World for the run, like the server's: files that do not change are read once.
    let mut world = dsm_pipeline::disk_world();
    // Every spec read before the table starts, so that a bad name leaves no half table.
    let mut texts = Vec::with_capacity(specs.len());
    for spec in specs {
        match world.read(spec) {
            Ok(t) => texts.push(t),
            Err(e) => {
                eprintln!("error: cannot read {}: {e}", spec.display());
                return ExitCode::from(1);
            }
        }
    }
    println!(
        "## language server: edit-to-diagnostics latency (median of {EDITS} edits after 1 warm-up, 1 thread)\n"
    );
    println!(
        "| spec | bytes (with imports) | first (ms) | edit to diagnostics (ms) | hover on the last name (ms) |\n|---|---|---|---|---|"
    );
    let mut medians = vec![];
    for (spec, text) in specs.iter().zip(texts) {
        let t = Instant::now();
        let a = Analysis::new(spec, &world);
        std::hint::black_box(a.diagnostics());
        let first = ms_since(t);
        let bytes: usize = a.db.iter().map(|(_, f)| f.text.len()).sum();
        let mut edits = Vec::with_capacity(EDITS);
        let mut hovers = Vec::with_capacity(EDITS);
        for i in 0..=EDITS {
            world.set_buffer(spec.clone(), format!("{text}\n// edit {i}\n"));
            let t = Instant::now();
            let a = Analysis::new(spec, &world);
            std::hint::black_box(a.diagnostics());
            let edit = ms_since(t);
            let t = Instant::now();
            if let Some(o) = a.occurrences().last() {
                std::hint::black_box(a.hover(o.file, o.span.start));
            }
            let hover = ms_since(t);
            // Edit 0 warms up (allocator, caches of the code itself) and is not counted.
            if i > 0 {
                edits.push(edit);
                hovers.push(hover);
            }
        }
        world.close_buffer(spec);
        let edit = median(&mut edits);
        medians.push(edit);
        println!(
            "| {} | {bytes} | {first:.2} | {edit:.2} | {:.3} |",
            spec.display(),
            median(&mut hovers)
        );
    }
    // Ratios within the run, not absolute figures: machines differ, a run's specs do not.
    if let [base, ..] = medians[..] {
        if specs.len() > 1 {
            println!();
            for (spec, m) in specs.iter().zip(&medians) {
                println!(
                    "{}: median edit latency {:.2}x the first spec's",
                    spec.display(),
                    m / base
                );
            }
        }
    }
    ExitCode::SUCCESS
}
