//! Untrusted inputs: every file the runtime loads is validated once, at load, so code past
//! the validator never panics on data. Specific refusals the issue lists, and a seeded
//! mutation campaign per format (graph, policy, journal, `.pomdp`, protocol messages):
//! thousands of one-field edits, none may panic, and every refusal names the file and a
//! field.

use crate::common;

use common::cap_graph;
use dsm_runtime::model::graph::Graph;
use dsm_runtime::model::observation::Observation;
use dsm_runtime::planner::{self, Exact, Pbvi, Sarsop};
use dsm_runtime::policy::PolicyFile;
use dsm_runtime::pomdp;
use dsm_runtime::protocol;
use dsm_runtime::session::{Request, Session};
use serde_json::Value;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn pomdp_fixture(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures/pomdp")
        .join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dsm-validation-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

const GRAPH: &str = "angle_grinder.A.graph.min.json";
const EXACT: &str = "angle_grinder.A.exact.policy.min.json";
const QPOLICY: &str = "motor_one_lid.B.qlearning.policy.min.json";

fn graph_value() -> Value {
    serde_json::from_str(&fixture(GRAPH)).expect("fixture")
}

/// The error of loading `v` as a graph file at `path`.
fn graph_error(dir: &Path, v: &Value) -> String {
    let path = dir.join("graph.json");
    std::fs::write(&path, v.to_string()).expect("write");
    Graph::load(&path).expect_err("refused").to_string()
}

fn set(v: &mut Value, pointer: &str, x: Value) {
    match v.pointer_mut(pointer) {
        Some(slot) => *slot = x,
        // A top-level field the file leaves out (`symmetry`).
        None => v[&pointer[1..]] = x,
    }
}

#[test]
fn the_fixtures_are_valid() {
    Graph::from_json(&fixture(GRAPH)).expect("graph");
    PolicyFile::from_json(&fixture(EXACT)).expect("exact policy");
    PolicyFile::from_json(&fixture(QPOLICY)).expect("q-learning policy");
}

#[test]
fn a_state_naming_an_action_out_of_range_is_refused_with_file_and_field() {
    let dir = temp_dir("state-action");
    let mut v = graph_value();
    set(&mut v, "/states/12/actions/0", 999.into());
    let path = dir.join("graph.json");
    assert_eq!(
        graph_error(&dir, &v),
        format!(
            "{}: states[12].actions[0]: action 999 out of range (there are 260 actions)",
            path.display()
        )
    );
}

/// Every one-field edit the issue found a panic for is refused, naming the field.
#[test]
fn each_field_that_crashed_the_runtime_is_refused_naming_it() {
    let dir = temp_dir("crashers");
    let cases: Vec<(&str, Value, &str)> = vec![
        (
            "/actions/3/part",
            99.into(),
            "actions[3].part: part 99 out of range",
        ),
        (
            "/actions/3/tool",
            99.into(),
            "actions[3].tool: tool 99 out of range",
        ),
        (
            "/states/5/tool",
            99.into(),
            "states[5].tool: tool 99 out of range",
        ),
        (
            "/states/5/removed",
            serde_json::json!([99]),
            "states[5].removed[0]: part 99",
        ),
        (
            "/scenarios/1/priors",
            serde_json::json!([0.5]),
            "scenarios[1].priors: 1 priors",
        ),
        (
            "/observers/direct/0/variable",
            99.into(),
            "observers.direct[0].variable",
        ),
        ("/hidden/2/part", 99.into(), "hidden[2].part: part 99"),
        (
            "/symmetry",
            serde_json::json!([[0, 99]]),
            "symmetry[0][1]: part 99",
        ),
        (
            "/actions/7/id",
            8.into(),
            "actions[7].id: id 8 at position 7",
        ),
        ("/states/7/id", 8.into(), "states[7].id: id 8 at position 7"),
        (
            "/hidden/0/prior",
            1.5.into(),
            "hidden[0].prior: 1.5 is not a probability",
        ),
        (
            "/scenarios/0/priors/0",
            (-0.2).into(),
            "scenarios[0].priors[0]",
        ),
        (
            "/actions/3/outcomes/0/reward",
            1e308.into(),
            "actions[3].outcomes[0].reward",
        ),
        ("/actions/3/outcomes/0/reward", 5.0.into(), "is positive"),
        ("/failure_penalty", 1e300.into(), "failure_penalty"),
        ("/goal", 5.into(), "goal: state 5 is not a goal state"),
        ("/start", 1000.into(), "start: state 1000 out of range"),
        (
            "/actions/3/outcomes/0/next",
            100000.into(),
            "actions[3].outcomes[0].next",
        ),
        (
            "/actions/3/outcomes/0/cases/0/p",
            0.5.into(),
            "actions[3].outcomes: probabilities sum",
        ),
    ];
    for (pointer, x, expected) in cases {
        let mut v = graph_value();
        set(&mut v, pointer, x);
        let e = graph_error(&dir, &v);
        assert!(e.contains(expected), "{pointer}: {e}");
        assert!(e.contains("graph.json: "), "{pointer}: {e}");
    }
}

#[test]
fn a_give_up_looping_to_its_own_state_is_refused_before_qlearning_overflows() {
    let mut g = cap_graph();
    let give_up = g
        .actions
        .iter()
        .position(|a| a.kind == dsm_runtime::model::graph::ActionKind::GiveUp)
        .expect("a give-up");
    let own = g.actions[give_up].state;
    g.actions[give_up].outcomes[0].next = own;
    let e = Graph::from_json(&g.to_json())
        .expect_err("refused")
        .to_string();
    assert!(e.contains("giving up leads to the failure state"), "{e}");
}

#[test]
fn a_cycle_of_outcomes_that_cost_nothing_is_refused() {
    let mut g = cap_graph();
    // The cap's failed attempt loops back; free of charge, planners would loop forever.
    for a in &mut g.actions {
        for o in &mut a.outcomes {
            if o.result == dsm_runtime::model::graph::ActionResult::NotMoved {
                o.reward = 0.0;
            }
        }
    }
    let e = Graph::from_json(&g.to_json())
        .expect_err("refused")
        .to_string();
    assert!(e.contains("cycle of outcomes that cost nothing"), "{e}");
}

#[test]
fn a_policy_with_priors_outside_0_1_is_refused() {
    let mut v: Value = serde_json::from_str(&fixture(EXACT)).expect("fixture");
    set(&mut v, "/priors/0", 1.5.into());
    let e = PolicyFile::from_json(&v.to_string()).expect_err("refused");
    assert!(e.to_string().starts_with("priors[0]: 1.5"), "{e}");
    let mut v: Value = serde_json::from_str(&fixture(EXACT)).expect("fixture");
    set(&mut v, "/graph/actions/0/part", 99.into());
    let e = PolicyFile::from_json(&v.to_string()).expect_err("refused");
    assert!(e.to_string().starts_with("graph.actions[0].part"), "{e}");
}

#[test]
fn pomdp_sizes_are_checked_before_allocation() {
    let e =
        pomdp::parse("states: 1000000000000\nactions: 2\nobservations: 2\n").expect_err("refused");
    assert!(e.to_string().contains("more than the limit"), "{e}");
    assert_eq!(e.line, 1);
    let e = pomdp::parse("states: 1e12\nactions: 2\n").expect_err("refused");
    assert!(e.to_string().contains("`1e12` is not a count"), "{e}");
    // Sparse where the file is sparse: an identity of 100,000 states is 100,000 entries.
    let m = pomdp::parse(
        "discount: 0.9\nstates: 100000\nactions: 1\nobservations: 1\nT: * identity\nO: * uniform\n",
    )
    .expect("a sparse identity");
    assert_eq!(m.t[0][99_999].len(), 1);
    let e = pomdp::parse("states: 100000\nactions: 1\nobservations: 1\nT: * uniform\n")
        .expect_err("a dense matrix of 1e10 entries");
    assert!(e.to_string().contains("more than the limit"), "{e}");
    let e = pomdp::parse("states: 2\nactions: 1\nobservations: 0\nO: * uniform\n")
        .expect_err("no observations");
    assert!(e.to_string().contains("declares no observations"), "{e}");
    let e = pomdp::parse("states: 2\nactions: 1\nobservations: 1\nT: 0 : 0 : 0 1e999\n")
        .expect_err("inf");
    assert!(e.to_string().contains("line 4"), "{e}");
}

#[test]
fn inputs_larger_than_the_limit_are_refused_not_read_to_exhaustion() {
    use dsm_runtime::model::input::{ReadError, read_limited};
    let endless = std::io::Read::take(std::io::repeat(b' '), u64::MAX);
    assert!(matches!(read_limited(endless), Err(ReadError::TooLarge)));
}

/// A cell that answers every request with the first report the session accepts.
fn play(s: &mut Session<'_>, max_steps: usize) {
    for _ in 0..max_steps {
        match s.next() {
            Request::Done => return,
            Request::Reading { step, .. } => {
                if s.report_reading(step, false).is_err() {
                    return;
                }
            }
            Request::Action { step, .. } => {
                let accepted = Observation::ALL
                    .into_iter()
                    .any(|z| s.report_observation(step, z).is_ok());
                if !accepted {
                    return;
                }
            }
        }
    }
}

/// A journal of a whole run of the exact grinder policy, written by the runtime.
fn journal(dir: &Path, file: &PolicyFile, text: &str) -> PathBuf {
    let path = dir.join("run.jsonl");
    let _ = std::fs::remove_file(&path);
    let policy = dir.join("grinder.policy.json");
    std::fs::write(&policy, text).expect("policy");
    let mut s = Session::new(file, &policy, text, Some(&path)).expect("session");
    play(&mut s, 200);
    assert_eq!(s.next(), Request::Done);
    path
}

#[test]
fn a_second_resume_of_a_journal_in_use_is_refused() {
    let dir = temp_dir("lock");
    let text = fixture(EXACT);
    let file = PolicyFile::from_json(&text).expect("policy");
    let path = journal(&dir, &file, &text);
    let first = Session::resume(&file, &text, &path).expect("resumes");
    let e = Session::resume(&file, &text, &path).err().expect("refused");
    assert!(e.to_string().contains("in use by another session"), "{e}");
    drop(first);
    Session::resume(&file, &text, &path).expect("free again");
}

#[test]
fn the_journal_names_its_policy_by_a_path_valid_from_any_directory() {
    let dir = temp_dir("policy-path");
    let text = fixture(EXACT);
    let file = PolicyFile::from_json(&text).expect("policy");
    let path = journal(&dir, &file, &text);
    let p = Session::journal_policy(&path).expect("header");
    assert!(p.is_absolute(), "{}", p.display());
    assert_eq!(std::fs::read_to_string(p).expect("readable"), text);
}

#[test]
fn a_journal_line_the_live_session_would_refuse_is_refused_on_replay() {
    let dir = temp_dir("replay");
    let text = fixture(EXACT);
    let file = PolicyFile::from_json(&text).expect("policy");
    let path = journal(&dir, &file, &text);
    let good = std::fs::read_to_string(&path).expect("journal");
    let mut lines: Vec<String> = good.lines().map(String::from).collect();
    // Step 1 claims to be step 7.
    lines[2] = lines[2].replacen("\"step\":1", "\"step\":7", 1);
    std::fs::write(&path, lines.join("\n") + "\n").expect("write");
    let e = Session::resume(&file, &text, &path).err().expect("refused");
    assert!(e.to_string().contains("line 3"), "{e}");
    assert!(e.to_string().contains("step 7"), "{e}");
}

#[test]
fn a_rejected_observation_leaves_the_belief_as_it_was() {
    let text = fixture(EXACT);
    let file = PolicyFile::from_json(&text).expect("policy");
    let mut s = Session::new(&file, "p.json".as_ref(), &text, None).expect("session");
    while let Request::Reading { step, .. } = s.next() {
        s.report_reading(step, false).expect("reading");
    }
    let Request::Action { step, .. } = s.next() else {
        panic!("an action")
    };
    let before = s.progress.clone();
    let refused: Vec<Observation> = Observation::ALL
        .into_iter()
        .filter(|&z| {
            let mut copy = Session::new(&file, "p.json".as_ref(), &text, None).expect("session");
            while let Request::Reading { step, .. } = copy.next() {
                copy.report_reading(step, false).expect("reading");
            }
            copy.report_observation(step, z).is_err()
        })
        .collect();
    assert!(!refused.is_empty(), "some report is impossible");
    for z in refused {
        assert!(s.report_observation(step, z).is_err());
        assert_eq!(s.progress, before);
    }
    assert!(s.report_observation(step + 1, Observation::Moved).is_err());
    assert_eq!(s.progress, before);
}

#[test]
fn non_loopback_addresses_are_refused_before_binding() {
    let e = protocol::listen_addresses("0.0.0.0:0", false).expect_err("refused");
    assert!(e.contains("--allow-remote"), "{e}");
    assert!(protocol::listen_addresses("0.0.0.0:0", true).is_ok());
    assert!(protocol::listen_addresses("127.0.0.1:0", false).is_ok());
    assert!(protocol::listen_addresses("[::1]:0", false).is_ok());
    assert!(protocol::listen_addresses("[::ffff:127.0.0.1]:0", false).is_ok());
    assert!(protocol::is_loopback(
        "::ffff:127.0.0.1".parse().expect("ip")
    ));
    assert!(!protocol::is_loopback(
        "::ffff:10.0.0.1".parse().expect("ip")
    ));
}

#[test]
fn a_silent_controller_is_dropped_and_the_next_one_is_served() {
    use std::io::{BufRead, BufReader, Write};
    let text = fixture(EXACT);
    let file = PolicyFile::from_json(&text).expect("policy");
    let mut s = Session::new(&file, "p.json".as_ref(), &text, None).expect("session");
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("addr");
    std::thread::scope(|scope| {
        let server = scope.spawn(|| {
            protocol::listen_with(&mut s, &listener, std::time::Duration::from_millis(300))
        });
        // The first controller connects and then says nothing, forever.
        let silent = std::net::TcpStream::connect(addr).expect("connect");
        let mut first = BufReader::new(silent.try_clone().expect("clone"));
        let mut hello = String::new();
        first.read_line(&mut hello).expect("hello");
        // The second is served once the first timed out.
        let second = std::net::TcpStream::connect(addr).expect("connect");
        second
            .set_read_timeout(Some(std::time::Duration::from_secs(20)))
            .expect("timeout");
        let mut reader = BufReader::new(second.try_clone().expect("clone"));
        let mut line = String::new();
        reader
            .read_line(&mut line)
            .expect("the second controller's hello");
        assert!(line.contains("\"hello\""), "{line}");
        (&second)
            .write_all(b"{\"type\":\"abort\"}\n")
            .expect("abort");
        server.join().expect("server").expect("served");
        drop(silent);
    });
    assert!(s.report().aborted);
}

// ---- The mutation campaign ----------------------------------------------------------

/// Every node of a JSON document, as a JSON pointer.
fn pointers(v: &Value, at: String, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let p = format!("{at}/{k}");
                pointers(x, p.clone(), out);
                out.push(p);
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                let p = format!("{at}/{i}");
                pointers(x, p.clone(), out);
                out.push(p);
            }
        }
        _ => {}
    }
}

/// One seeded one-field edit of `v`: a value replaced by -1, a huge number, NaN as a
/// string, an index just out of range, null, the wrong type; a field or element deleted.
fn mutate(v: &Value, nodes: &[String], rng: &mut fastrand::Rng) -> Value {
    let mut v = v.clone();
    let p = &nodes[rng.usize(..nodes.len())];
    let replacement: Option<Value> = match rng.u8(..12) {
        0 => Some((-1).into()),
        1 => Some(serde_json::json!(1e300)),
        2 => Some("NaN".into()),
        3 => Some(serde_json::json!(u64::MAX)),
        4 => Some(Value::Null),
        5 => Some(true.into()),
        6 => Some(serde_json::json!([])),
        7 => Some(
            v.pointer(p)
                .and_then(Value::as_u64)
                .map_or(0.into(), |x| (x + 1).into()),
        ),
        8 => Some(serde_json::json!(rng.usize(..300))),
        9 => Some(serde_json::json!(0.5)),
        10 => Some("x".into()),
        _ => None,
    };
    match replacement {
        Some(x) => {
            if let Some(slot) = v.pointer_mut(p) {
                *slot = x;
            }
        }
        None => {
            let (parent, last) = p.rsplit_once('/').unwrap_or(("", p));
            match v.pointer_mut(parent) {
                Some(Value::Object(m)) => {
                    m.remove(last);
                }
                Some(Value::Array(a)) => {
                    if let Ok(i) = last.parse::<usize>()
                        && i < a.len()
                    {
                        a.remove(i);
                    }
                }
                _ => {}
            }
        }
    }
    v
}

/// Every key of a JSON document: the names an error may point at.
fn keys(v: &Value, out: &mut std::collections::BTreeSet<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                out.insert(k.clone());
                keys(x, out);
            }
        }
        Value::Array(a) => a.iter().for_each(|x| keys(x, out)),
        _ => {}
    }
}

/// That a refusal names the file and then a field of the format (or the document as a
/// whole, for text that is not an object at all).
fn assert_names_file_and_field(e: &str, path: &Path, fields: &std::collections::BTreeSet<String>) {
    let prefix = format!("{}: ", path.display());
    let rest = e
        .strip_prefix(&prefix)
        .unwrap_or_else(|| panic!("the error does not start with the file: {e}"));
    assert!(
        rest.contains("(top level)") || fields.iter().any(|f| rest.contains(f.as_str())),
        "the error names no field: {e}"
    );
}

/// Truncates `text` at a seeded character boundary.
fn truncated(text: &str, rng: &mut fastrand::Rng) -> String {
    let mut cut = rng.usize(..text.len());
    while !text.is_char_boundary(cut) {
        cut -= 1;
    }
    text[..cut].to_string()
}

struct Campaign {
    cases: usize,
    refused: usize,
}

fn json_campaign(
    name: &str,
    source: &str,
    cases: usize,
    seed: u64,
    load: &dyn Fn(&Path) -> Result<(), String>,
) -> Campaign {
    let dir = temp_dir(name);
    let path = dir.join(format!("{name}.json"));
    let v: Value = serde_json::from_str(source).expect("fixture");
    let mut nodes = vec![];
    pointers(&v, String::new(), &mut nodes);
    let mut fields = std::collections::BTreeSet::new();
    keys(&v, &mut fields);
    fields.extend(["format".to_string(), "version".into()]);
    let mut rng = fastrand::Rng::with_seed(seed);
    let mut refused = 0;
    for i in 0..cases {
        let text = if i % 10 == 9 {
            truncated(source, &mut rng)
        } else {
            mutate(&v, &nodes, &mut rng).to_string()
        };
        std::fs::write(&path, &text).expect("write");
        let outcome = catch_unwind(AssertUnwindSafe(|| load(&path)))
            .unwrap_or_else(|_| panic!("case {i} panicked on:\n{text}"));
        if let Err(e) = outcome {
            refused += 1;
            assert_names_file_and_field(&e, &path, &fields);
        }
    }
    Campaign { cases, refused }
}

#[test]
fn thousands_of_mutated_graphs_never_panic_and_errors_name_file_and_field() {
    let c = json_campaign("graph", &fixture(GRAPH), 1500, 1, &|path| {
        let g = Graph::load(path).map_err(|e| e.to_string())?;
        // What an accepted graph is used for must not panic either.
        for s in &g.states {
            let _ = g.state_label(s);
            for &a in &s.actions {
                let _ = g.action_label(&g.actions[a]);
            }
        }
        let nominal = vec![false; g.hidden.len()];
        let _ = dsm_runtime::solve::deterministic::plan(&g, g.start, &nominal);
        Ok(())
    });
    assert!(
        c.refused > c.cases / 2,
        "{} of {} refused",
        c.refused,
        c.cases
    );
}

fn policy_campaign(name: &str, source: &str, cases: usize, seed: u64) -> Campaign {
    json_campaign(name, source, cases, seed, &|path| {
        let (file, text) = PolicyFile::load(path).map_err(|e| e.to_string())?;
        // An accepted policy runs a whole session without panicking.
        let mut s = Session::new(&file, path, &text, None).map_err(|e| e.to_string())?;
        play(&mut s, 100);
        let _ = protocol::status_message(&s);
        let _ = protocol::belief_message(&s);
        Ok(())
    })
}

#[test]
fn thousands_of_mutated_policies_never_panic_and_errors_name_file_and_field() {
    let exact = policy_campaign("exact", &fixture(EXACT), 800, 2);
    let q = policy_campaign("qlearning", &fixture(QPOLICY), 600, 3);
    let mut g = cap_graph();
    g.hidden[0].prior = 0.25;
    let pbvi = planner::solve(
        &Pbvi {
            gamma: 0.95,
            config: Default::default(),
        },
        &g,
        None,
    )
    .expect("pbvi solves the cap");
    let p = policy_campaign("pbvi", &pbvi.to_json(), 400, 4);
    let sarsop = planner::solve(
        &Sarsop {
            gamma: 0.95,
            config: Default::default(),
        },
        &g,
        None,
    )
    .expect("sarsop solves the cap");
    let s = policy_campaign("sarsop", &sarsop.to_json(), 400, 5);
    // The exact planner on a gripper that slips: decisions carry marginals, the rule an
    // error bound.
    let mut slipping = common::slipping_cap_graph(0.9);
    slipping.give_up = dsm_runtime::model::graph::GiveUp::Unreachable;
    let graded = planner::solve(&Exact, &slipping, None).expect("exact solves the slipping cap");
    let e = policy_campaign("exact, slipping", &graded.to_json(), 400, 6);
    for c in [exact, q, p, s, e] {
        assert!(
            c.refused > c.cases / 3,
            "{} of {} refused",
            c.refused,
            c.cases
        );
    }
}

#[test]
fn thousands_of_mutated_journals_never_panic_and_errors_name_file_and_line() {
    let dir = temp_dir("journal-campaign");
    let text = fixture(EXACT);
    let file = PolicyFile::from_json(&text).expect("policy");
    let good = std::fs::read_to_string(journal(&dir, &file, &text)).expect("journal");
    let lines: Vec<Value> = good
        .lines()
        .map(|l| serde_json::from_str(l).expect("a line"))
        .collect();
    let path = dir.join("mutated.jsonl");
    let mut rng = fastrand::Rng::with_seed(5);
    let mut refused = 0;
    let cases = 2000;
    for i in 0..cases {
        let text_of = |ls: &[Value]| ls.iter().map(|l| l.to_string() + "\n").collect::<String>();
        let mutated = match i % 10 {
            9 => truncated(&good, &mut rng),
            8 => {
                let mut ls = lines.clone();
                let k = rng.usize(1..ls.len());
                let dup = ls[k].clone();
                ls.insert(k, dup);
                text_of(&ls)
            }
            _ => {
                let mut ls = lines.clone();
                let k = rng.usize(..ls.len());
                let mut nodes = vec![];
                pointers(&ls[k], String::new(), &mut nodes);
                if !nodes.is_empty() {
                    ls[k] = mutate(&ls[k], &nodes, &mut rng);
                }
                text_of(&ls)
            }
        };
        std::fs::write(&path, &mutated).expect("write");
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            Session::resume(&file, &text, &path).map(|mut s| play(&mut s, 100))
        }))
        .unwrap_or_else(|_| panic!("case {i} panicked on:\n{mutated}"));
        if let Err(e) = outcome {
            refused += 1;
            let e = e.to_string();
            assert!(e.contains(&path.display().to_string()), "no file: {e}");
            assert!(
                [
                    ": line ",
                    "header",
                    "not a dsm journal",
                    "version",
                    "another policy"
                ]
                .iter()
                .any(|f| e.contains(f)),
                "no line: {e}"
            );
        }
    }
    assert!(refused > cases / 3, "{refused} of {cases} refused");
}

#[test]
fn thousands_of_mutated_pomdp_files_never_panic_and_errors_name_file_and_line() {
    let dir = temp_dir("pomdp-campaign");
    let path = dir.join("mutated.pomdp");
    let mut g = cap_graph();
    g.hidden[0].prior = 0.25;
    let cap = pomdp::flatten(&g, None, 0.9).expect("flattens").to_text();
    let sources = [pomdp_fixture("tiger.95.pomdp"), cap];
    let mut rng = fastrand::Rng::with_seed(6);
    let mut refused = 0;
    let cases = 3000;
    let words = [
        "-1",
        "1e999",
        "NaN",
        "1000000000000",
        "100000",
        "0",
        "*",
        ":",
        "identity",
        "uniform",
        "reset",
        "2.5",
        "-0.5",
        "observations:",
        "O:",
        "T:",
        "states:",
        "x",
    ];
    for i in 0..cases {
        let source = &sources[i % 2];
        let mutated = if i % 10 == 9 {
            truncated(source, &mut rng)
        } else {
            let mut toks: Vec<&str> = source.split(' ').collect();
            let k = rng.usize(..toks.len());
            if rng.bool() {
                toks[k] = words[rng.usize(..words.len())];
            } else {
                toks.remove(k);
            }
            toks.join(" ")
        };
        std::fs::write(&path, &mutated).expect("write");
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            pomdp::load(&path).map(|m| {
                for a in 0..m.actions.len() {
                    for s in 0..m.states.len() {
                        let _ = m.reward(a, s);
                    }
                }
                let _ = pomdp::parse(&m.to_text()).expect("a model reads back");
            })
        }))
        .unwrap_or_else(|_| panic!("case {i} panicked on:\n{mutated}"));
        if let Err(e) = outcome {
            refused += 1;
            let e = e.to_string();
            let prefix = format!("{}: line ", path.display());
            assert!(e.starts_with(&prefix), "no file and line: {e}");
        }
    }
    assert!(refused > cases / 3, "{refused} of {cases} refused");
}

#[test]
fn thousands_of_mutated_protocol_messages_never_panic_and_errors_name_a_field() {
    let text = fixture(EXACT);
    let file = PolicyFile::from_json(&text).expect("policy");
    let templates: Vec<Value> = [
        r#"{"type":"observation","step":4,"result":"moved"}"#,
        r#"{"type":"reading","step":0,"value":true}"#,
        r#"{"type":"status"}"#,
        r#"{"type":"belief"}"#,
    ]
    .iter()
    .map(|t| serde_json::from_str(t).expect("template"))
    .collect();
    let mut rng = fastrand::Rng::with_seed(7);
    let mut lines = vec![];
    let cases = 3000;
    for i in 0..cases {
        let t = &templates[i % templates.len()];
        let line = if i % 10 == 9 {
            truncated(&t.to_string(), &mut rng)
        } else {
            let mut nodes = vec![];
            pointers(t, String::new(), &mut nodes);
            mutate(t, &nodes, &mut rng).to_string()
        };
        if let Err(e) = protocol::parse_message(&line) {
            assert!(
                ["(line)", "type", "step", "result", "value"].contains(&e.field),
                "{line}: {e:?}"
            );
        }
        lines.push(line);
    }
    // And all of them, one after the other, to a live session.
    let mut s = Session::new(&file, "p.json".as_ref(), &text, None).expect("session");
    let input = lines.join("\n") + "\n";
    let mut out = vec![];
    catch_unwind(AssertUnwindSafe(|| {
        protocol::serve(&mut s, &mut input.as_bytes(), &mut out).expect("serves")
    }))
    .expect("no panic");
    let replies = String::from_utf8(out).expect("utf-8");
    assert!(replies.lines().count() > 100, "{replies}");
}

#[test]
fn an_expectation_q_table_is_validated_row_by_row() {
    // The paper's planner stores one Q row per graph state; a row naming another state's
    // action, or a non-finite value, is refused with the field.
    let mut g = cap_graph();
    g.hidden[0].prior = 0.25;
    let file = planner::solve(&planner::QLearning(Default::default()), &g, None).expect("solves");
    assert_eq!(file.planner, "qlearning");
    let text = file.to_json();
    assert_eq!(PolicyFile::from_json(&text).expect("reads back"), file);
    let mut v: Value = serde_json::from_str(&text).expect("json");
    assert_eq!(v["rule"]["kind"], "expectation_qlearning");
    v["rule"]["rows"][0]["actions"][0][0] = Value::from(2);
    let err = PolicyFile::from_json(&v.to_string())
        .expect_err("refused")
        .to_string();
    assert!(err.contains("rule.rows[0].actions[0]"), "{err}");
    let mut v: Value = serde_json::from_str(&text).expect("json");
    v["rule"]["rows"][0]["state"] = Value::from(99);
    let err = PolicyFile::from_json(&v.to_string())
        .expect_err("refused")
        .to_string();
    assert!(err.contains("rule.rows[0].state"), "{err}");
}
