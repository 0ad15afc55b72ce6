//! Any bytes as a `.pomdp` text: refused with a line, or a model that writes and reads back.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(m) = dsm_runtime::pomdp::parse(text) {
        for a in 0..m.actions.len() {
            for s in 0..m.states.len() {
                let _ = m.reward(a, s);
            }
        }
        dsm_runtime::pomdp::parse(&m.to_text()).expect("a model reads back");
    }
});
