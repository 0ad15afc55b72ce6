//! Any bytes as a policy file: refused, or valid and executable for a whole session.
#![no_main]

use dsm_runtime::model::observation::Observation;
use dsm_runtime::policy::PolicyFile;
use dsm_runtime::session::{Request, Session};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(file) = PolicyFile::from_json(text) else {
        return;
    };
    let Ok(mut s) = Session::new(&file, "fuzz.json".as_ref(), text, None) else {
        return;
    };
    for _ in 0..200 {
        match s.next() {
            Request::Done => break,
            Request::Reading { step, .. } => {
                if s.report_reading(step, true).is_err() {
                    break;
                }
            }
            Request::Action { step, .. } => {
                if !Observation::ALL
                    .into_iter()
                    .any(|z| s.report_observation(step, z).is_ok())
                {
                    break;
                }
            }
        }
    }
    let _ = s.report();
});
