//! Any bytes as a graph file: refused with an error, or valid and safe to use.
#![no_main]

use dsm_runtime::model::graph::Graph;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(g) = Graph::from_json(text) {
        for s in &g.states {
            let _ = g.state_label(s);
        }
        let nominal = vec![false; g.hidden.len()];
        let _ = dsm_runtime::solve::deterministic::plan(&g, g.start, &nominal);
        let _ = dsm_runtime::pomdp::flatten(&g, None, 0.95);
    }
});
