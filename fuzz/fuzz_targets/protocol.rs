//! Any bytes as a controller's side of the protocol, served to a live session of the angle
//! grinder's exact policy: every line is answered, nothing panics.
#![no_main]

use dsm_runtime::policy::PolicyFile;
use dsm_runtime::session::Session;
use libfuzzer_sys::fuzz_target;

const POLICY: &str =
    include_str!("../../runtime/tests/fixtures/angle_grinder.A.exact.policy.min.json");

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        for line in text.lines() {
            let _ = dsm_runtime::protocol::parse_message(line);
        }
    }
    let file = PolicyFile::from_json(POLICY).expect("the fixture is valid");
    let mut s = Session::new(&file, "p.json".as_ref(), POLICY, None).expect("a session");
    let mut input = data;
    let mut out = vec![];
    let _ = dsm_runtime::protocol::serve(&mut s, &mut input, &mut out);
});
