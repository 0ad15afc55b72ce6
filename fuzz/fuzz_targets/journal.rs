//! Any bytes as the events of a journal of the angle grinder's exact policy, replayed by
//! `Session::resume`: refused with a line, or a session that goes on.
#![no_main]

use dsm_runtime::policy::PolicyFile;
use dsm_runtime::session::{Session, fingerprint};
use libfuzzer_sys::fuzz_target;

const POLICY: &str =
    include_str!("../../runtime/tests/fixtures/angle_grinder.A.exact.policy.min.json");

fuzz_target!(|data: &[u8]| {
    let file = PolicyFile::from_json(POLICY).expect("the fixture is valid");
    let header = format!(
        "{{\"journal\":\"dsm-journal\",\"version\":1,\"policy\":\"p.json\",\"policy_hash\":\"{}\"}}\n",
        fingerprint(POLICY)
    );
    let path = std::env::temp_dir().join(format!("dsm-fuzz-journal-{}.jsonl", std::process::id()));
    let mut bytes = header.into_bytes();
    bytes.extend_from_slice(data);
    if std::fs::write(&path, bytes).is_err() {
        return;
    }
    if let Ok(s) = Session::resume(&file, POLICY, &path) {
        let _ = s.next();
        let _ = s.report();
    }
});
