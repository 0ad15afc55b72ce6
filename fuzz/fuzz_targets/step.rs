//! Any bytes as a STEP assembly: the reader refuses what it cannot take (nesting past its
//! depth, a product tree with a cycle or past its size, references of the wrong kind) with
//! an error, and never panics, overflows its stack or runs out of memory.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = dsm_geometry::step::part_instances(text);
    let _ = dsm_geometry::step::read(text, dsm_geometry::step::STEP_CHORD_MM);
});
