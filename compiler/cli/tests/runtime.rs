//! The runtime on the paper's products: the hardware rollouts of Sec. VII replayed in
//! simulation with the ground truth fixed, and `dsmc simulate` / `dsmc run` driven as a user
//! or a robot cell would (stdio, TCP, the Python client, a crash and a resume).

use crate::common;

use common::compile;
use dsm_runtime::planner::{self, Deterministic, Exact, Planner, QLearning};
use dsm_runtime::policy::PolicyFile;
use dsm_runtime::simulate;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn solved(product: &str, system: &str, scenario: &str, p: &dyn Planner) -> PolicyFile {
    planner::solve(p, &compile(product, system), Some(scenario)).expect("solves")
}

fn truth(file: &PolicyFile, holds: &[&str]) -> Vec<bool> {
    let t: Vec<bool> = file
        .graph
        .hidden
        .iter()
        .map(|h| holds.contains(&h.name.as_str()))
        .collect();
    assert_eq!(t.iter().filter(|&&x| x).count(), holds.len(), "{holds:?}");
    t
}

fn rollout(file: &PolicyFile, holds: &[&str]) -> Vec<String> {
    let ep = simulate::episode(&file.executor(), 1, 0, Some(&truth(file, holds)));
    assert!(ep.success, "{:?}", ep.steps);
    ep.steps
        .iter()
        .map(|(k, z)| format!("{} -> {}", k.label(&file.graph), z.name()))
        .collect()
}

#[test]
fn the_motor_with_a_stuck_screw_mills_that_screw_out_after_the_failed_attempt() {
    // Sec. VII, first rollout: the policy tries the screw, the pose check sees it did not
    // move, and the policy switches to milling. The paper's agent mills the lid off; ours
    // mills the stuck screw out: with the toolpath along the milled part's section
    // (docs/model.md) that costs the screw's outline, 7 s, and 1 s of value, against 44 s
    // and the lid's 120 s. Every planner, the paper's Q-learning included, does the same.
    for p in [
        &Exact as &dyn Planner,
        &Deterministic,
        &QLearning(Default::default()),
    ] {
        let file = solved("motor_one_lid", "B", "II", p);
        let steps = rollout(&file, &["screw1_stuck"]);
        let tried = steps
            .iter()
            .position(|s| s == "remove screw1 (screwdriver) -> not_moved")
            .unwrap_or_else(|| panic!("{}: {steps:?}", p.name()));
        assert!(
            steps[tried..]
                .iter()
                .any(|s| s == "destroy screw1 (mill) -> destroyed"),
            "{}: {steps:?}",
            p.name()
        );
        assert!(
            steps.iter().all(|s| !s.contains("destroy lid")),
            "{}: {steps:?}",
            p.name()
        );
        assert!(
            steps[tried + 1..]
                .iter()
                .all(|s| !s.starts_with("remove screw1")),
            "{}: never tried again: {steps:?}",
            p.name()
        );
        // With every screw sound the same policy unscrews all four.
        let sound = rollout(&file, &[]);
        assert_eq!(
            sound.iter().filter(|s| s.contains("screwdriver")).count(),
            4,
            "{}",
            p.name()
        );
    }
}

#[test]
fn the_angle_grinder_never_unscrews_the_screw_the_camera_found_missing() {
    // Sec. VII, second rollout: the inspection finds screw 2 missing; no planner tries it -
    // the paper's Q-learning neither: it acts on the most likely state, where the missing
    // screw counts as removed. (`belief-qlearning`, keyed on beliefs, still tries it on 6-8
    // of 8 seeds at 5,000-50,000 episodes, docs/planners.md, so it is left out here.)
    for p in [
        &Exact as &dyn Planner,
        &Deterministic,
        &QLearning(Default::default()),
    ] {
        let file = solved("angle_grinder", "A", "III", p);
        let steps = rollout(&file, &["screw2_missing"]);
        assert!(
            steps.iter().all(|s| !s.contains("screw2")),
            "{}: {steps:?}",
            p.name()
        );
        // The other three hold the cover and must come out first.
        for s in ["screw1", "screw3", "screw4"] {
            assert!(
                steps
                    .iter()
                    .any(|x| x.starts_with(&format!("remove {s} (screwdriver)"))),
                "{}: {steps:?}",
                p.name()
            );
        }
    }
}

#[test]
fn executing_under_every_truth_reproduces_each_planners_evaluation_exactly() {
    // Outcomes and observations are deterministic on these products, so an episode is
    // decided by the hidden truth: the prior-weighted sum over all truths must equal what
    // the planner reported, or the runtime does not execute the policy that was evaluated.
    for (product, system, scenario) in [
        ("motor_one_lid", "B", "III"),
        ("motor_two_lids", "A", "IV"),
        ("angle_grinder", "A", "V"),
    ] {
        let g = compile(product, system);
        for p in [
            &Exact as &dyn Planner,
            &Deterministic,
            &QLearning(Default::default()),
        ] {
            let file = planner::solve(p, &g, Some(scenario)).expect("solves");
            let exec = file.executor();
            let (time, reward, success) = common::played_expectation(&exec, &file.priors);
            let e = file.evaluation;
            let what = format!("{product} {} {scenario}", p.name());
            let misses = exec.misses.load(std::sync::atomic::Ordering::Relaxed);
            assert_eq!(misses, 0, "{what}: beliefs the exact rule did not cover");
            assert!(
                (time - e.expected_time).abs() < 1e-6,
                "{what}: {time} vs {e:?}"
            );
            assert!(
                (reward - e.total_reward).abs() < 1e-6,
                "{what}: {reward} vs {e:?}"
            );
            assert!((success - e.success_probability).abs() < 1e-9, "{what}");
        }
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dsm-run-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch");
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

fn policy_file(name: &str, product: &str, system: &str, scenario: &str) -> PathBuf {
    let path = scratch(name);
    let file = solved(product, system, scenario, &Exact);
    std::fs::write(&path, file.to_json()).expect("policy written");
    path
}

fn dsmc() -> Command {
    Command::new(env!("CARGO_BIN_EXE_dsmc"))
}

#[test]
fn simulate_prints_the_documented_json_and_refuses_unknown_conditions() {
    // Scenario IV: the optimal policy mills the lid off at once, whatever the truth.
    let policy = policy_file("sim.policy.json", "motor_one_lid", "B", "IV");
    let out = dsmc()
        .args(["simulate", "--episodes", "300", "--seed", "5", "--json"])
        .arg(&policy)
        .output()
        .expect("runs");
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    for key in [
        "episodes",
        "mean_time",
        "std_time",
        "success_rate",
        "destroyed_value",
        "first_actions",
        "p50",
        "p90",
    ] {
        assert!(!v[key].is_null(), "`{key}` in {v}");
    }
    assert_eq!(v["episodes"], 300);
    assert_eq!(v["first_actions"]["destroy lid (mill)"], 300);
    let bad = dsmc()
        .args(["simulate", "--truth", "screw9_stuck"])
        .arg(&policy)
        .output()
        .expect("runs");
    assert_eq!(bad.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&bad.stderr);
    assert!(
        msg.contains("no hidden condition `screw9_stuck`") && msg.contains("screw1_stuck"),
        "{msg}"
    );
    // A count past the cap is refused before anything is reserved for it.
    let huge = dsmc()
        .args(["simulate", "--episodes", "1000000000000"])
        .arg(&policy)
        .output()
        .expect("runs");
    assert_eq!(huge.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&huge.stderr);
    assert!(msg.contains("at most 1000000"), "{msg}");
}

/// Reads protocol lines until one of type `kind`, answering nothing.
fn until(reader: &mut impl BufRead, kind: &str) -> serde_json::Value {
    loop {
        let mut line = String::new();
        assert!(
            reader.read_line(&mut line).expect("reads") > 0,
            "ended before `{kind}`"
        );
        let v: serde_json::Value = serde_json::from_str(&line).expect("a JSON line");
        if v["type"] == kind {
            return v;
        }
    }
}

fn answer(w: &mut impl Write, step: &serde_json::Value, result: &str) {
    writeln!(
        w,
        "{{\"type\":\"observation\",\"step\":{step},\"result\":\"{result}\"}}"
    )
    .expect("writes");
    w.flush().expect("flush");
}

#[test]
fn a_killed_run_resumes_from_its_journal_without_losing_a_step() {
    let policy = policy_file("crash.policy.json", "motor_one_lid", "B", "II");
    let journal = scratch("crash.journal");
    let mut child = dsmc()
        .args(["run", "--stdio", "--journal"])
        .arg(&journal)
        .arg(&policy)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("starts");
    let mut stdin = child.stdin.take().expect("stdin");
    let mut stdout = BufReader::new(child.stdout.take().expect("stdout"));
    let first = until(&mut stdout, "action");
    assert_eq!(first["label"], "remove screw1 (screwdriver)");
    answer(&mut stdin, &first["step"], "not_moved");
    // The next request proves the report was journalled; then the power goes.
    // Screw1 is stuck: the policy unscrews the others, then mills screw1 out (7 s).
    let second = until(&mut stdout, "action");
    assert_eq!(second["label"], "remove screw2 (screwdriver)");
    child.kill().expect("killed");
    let _ = child.wait();

    let mut again = dsmc()
        .args(["run", "--stdio", "--resume"])
        .arg(&journal)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("resumes");
    let mut stdin = again.stdin.take().expect("stdin");
    let mut stdout = BufReader::new(again.stdout.take().expect("stdout"));
    let resumed = until(&mut stdout, "action");
    assert_eq!(
        (resumed["step"].clone(), resumed["label"].clone()),
        (second["step"].clone(), second["label"].clone())
    );
    writeln!(stdin, "{{\"type\":\"belief\"}}").expect("writes");
    let belief = until(&mut stdout, "belief");
    assert_eq!(belief["variables"][0]["name"], "screw1_stuck");
    assert_eq!(belief["variables"][0]["probability"], 1.0);
    let done = finish(resumed, &mut stdout, &mut stdin);
    assert_eq!(done["success"], true);
    assert_eq!(done["steps"][0]["what"], "remove screw1 (screwdriver)");
    assert!(again.wait().expect("exits").success());
}

/// Answers every action from `first` on as a cell where everything comes off (milled
/// parts destroyed) until the run is done; returns the `done` message.
fn finish(first: serde_json::Value, r: &mut impl BufRead, w: &mut impl Write) -> serde_json::Value {
    let mut msg = first;
    loop {
        let result = if msg["kind"] == "destroy" {
            "destroyed"
        } else {
            "moved"
        };
        answer(w, &msg["step"], result);
        let mut line = String::new();
        r.read_line(&mut line).expect("reads");
        let v: serde_json::Value = serde_json::from_str(&line).expect("JSON");
        if v["type"] == "done" {
            return v;
        }
        msg = v;
    }
}

/// `dsmc run --listen` on a free loopback port, and the address it announced.
fn listening(policy: &Path) -> (std::process::Child, String) {
    let mut server = dsmc()
        .args(["run", "--listen", "127.0.0.1:0"])
        .arg(policy)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts");
    let mut err = BufReader::new(server.stderr.take().expect("stderr"));
    let mut line = String::new();
    err.read_line(&mut line).expect("reads");
    let addr = line
        .trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("announces its address: {line}"))
        .to_string();
    (server, addr)
}

/// The Python client's session over TCP, recorded by the live test below (`<` a line the
/// runtime sent, `>` one the client sent; tests/reference/README.md).
fn cell_client_transcript() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/reference/cell_client.transcript")
}

/// The lines one side of a transcript sent, in order, parsed as JSON where they are.
fn side(transcript: &[String], mark: &str) -> Vec<serde_json::Value> {
    transcript
        .iter()
        .filter_map(|l| l.strip_prefix(mark))
        .map(|l| serde_json::from_str(l).unwrap_or_else(|_| serde_json::Value::String(l.into())))
        .collect()
}

fn recorded_transcript() -> Vec<String> {
    std::fs::read_to_string(cell_client_transcript())
        .expect("tests/reference/cell_client.transcript")
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(String::from)
        .collect()
}

/// The recorded client's lines, replayed from Rust: the runtime answers them today as it
/// answered the Python client when the transcript was recorded, line for line.
#[test]
fn the_runtime_answers_the_python_client_s_recorded_session_as_recorded() {
    use std::net::TcpStream;
    let transcript = recorded_transcript();
    let want = side(&transcript, "< ");
    assert!(want.len() > 5, "{transcript:?}");
    let policy = policy_file("tcp-replay.policy.json", "motor_one_lid", "B", "II");
    let (mut server, addr) = listening(&policy);
    let s = TcpStream::connect(&addr).expect("connects");
    let (mut r, mut w) = (BufReader::new(s.try_clone().expect("clone")), s);
    let mut got = vec![];
    for line in &transcript {
        if let Some(sent) = line.strip_prefix("> ") {
            writeln!(w, "{sent}").expect("writes");
        } else if line.starts_with("< ") {
            let mut l = String::new();
            r.read_line(&mut l).expect("reads");
            got.push(serde_json::from_str(l.trim()).unwrap_or(serde_json::Value::String(l)));
        }
    }
    assert_eq!(got, want);
    let done = got.last().expect("lines");
    assert_eq!(done["type"], "done");
    assert_eq!(done["success"], true);
    assert!(server.wait().expect("exits").success());
}

/// Forwards one connection to `upstream` line by line, logging each line (`<` from
/// upstream, `>` to it); returns the proxy's address and the log.
fn recording_proxy(upstream: String) -> (String, std::sync::Arc<std::sync::Mutex<Vec<String>>>) {
    use std::net::{TcpListener, TcpStream};
    use std::sync::{Arc, Mutex};
    let listener = TcpListener::bind("127.0.0.1:0").expect("binds");
    let addr = listener.local_addr().expect("address").to_string();
    let log = Arc::new(Mutex::new(vec![]));
    let shared = log.clone();
    std::thread::spawn(move || {
        let (client, _) = listener.accept().expect("accepts");
        let server = TcpStream::connect(&upstream).expect("connects upstream");
        let pipe = |from: TcpStream, mut to: TcpStream, mark: &'static str| {
            let log = shared.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(from).lines() {
                    let Ok(line) = line else { break };
                    log.lock().expect("log").push(format!("{mark}{line}"));
                    if writeln!(to, "{line}").is_err() {
                        break;
                    }
                }
                let _ = to.shutdown(std::net::Shutdown::Write);
            })
        };
        let a = pipe(
            server.try_clone().expect("clone"),
            client.try_clone().expect("clone"),
            "< ",
        );
        let b = pipe(client, server, "> ");
        let _ = (a.join(), b.join());
    });
    (addr, log)
}

#[test]
#[ignore = "needs python3: the client in examples/ (standard library only)"]
fn the_python_client_drives_a_run_over_tcp() {
    let runs = Command::new("python3")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        runs,
        "the Python client's test cannot run: install Python 3"
    );
    let policy = policy_file("tcp.policy.json", "motor_one_lid", "B", "II");
    let (mut server, upstream) = listening(&policy);
    let (addr, log) = recording_proxy(upstream);
    let client = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/cell_client.py");
    let out = Command::new("python3")
        .arg(client)
        .arg(&addr)
        .args(["--stuck", "screw1", "--quiet"])
        .output()
        .expect("client runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("client summary");
    assert_eq!(v["success"], true);
    assert_eq!(v["steps"][1], "remove screw2 (screwdriver)");
    assert!(
        v["steps"]
            .as_array()
            .is_some_and(|s| s.iter().any(|x| x == "destroy screw1 (mill)")),
        "{v}"
    );
    assert!(server.wait().expect("exits").success());
    // The runtime has closed its side: the proxy has logged every line.
    let mut live = vec![];
    for _ in 0..100 {
        live = log.lock().expect("log").clone();
        if side(&live, "< ")
            .last()
            .is_some_and(|d| d["type"] == "done")
        {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    if std::env::var_os("DSM_UPDATE_REFERENCE").is_some() {
        let header = "# examples/cell_client.py --stuck screw1 against `dsmc run --listen` on motor_one_lid, system B, scenario II\n# (`<` the runtime, `>` the client; recorded by compiler/cli/tests/runtime.rs, tests/reference/README.md)\n";
        std::fs::write(
            cell_client_transcript(),
            format!("{header}{}\n", live.join("\n")),
        )
        .expect("records");
    } else {
        // Each side's lines as recorded (how the two interleave is up to the scheduler).
        let recorded = recorded_transcript();
        for mark in ["< ", "> "] {
            assert_eq!(
                side(&live, mark),
                side(&recorded, mark),
                "the session differs from tests/reference/cell_client.transcript ({mark}); if intended, regenerate it (tests/reference/README.md)"
            );
        }
    }
}

#[test]
fn listen_refuses_a_network_address_unless_allowed() {
    let policy = policy_file("remote.policy.json", "motor_one_lid", "B", "I");
    let out = dsmc()
        .args(["run", "--listen", "0.0.0.0:0"])
        .arg(&policy)
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--allow-remote"));
}

#[test]
fn the_tcp_listener_answers_bad_messages_and_serves_a_reconnecting_controller() {
    use std::net::TcpStream;
    let policy = policy_file("tcp2.policy.json", "motor_one_lid", "B", "II");
    let (mut server, addr) = listening(&policy);
    let connect = || {
        let s = TcpStream::connect(&addr).expect("connects");
        (BufReader::new(s.try_clone().expect("clone")), s)
    };
    // First controller: bad lines, one good answer, then it drops the connection.
    let (mut r, mut w) = connect();
    let first = until(&mut r, "action");
    for bad in [
        "{oops",
        "{\"type\":\"fly\"}",
        "{\"type\":\"observation\",\"step\":0,\"result\":\"up\"}",
    ] {
        writeln!(w, "{bad}").expect("writes");
        let e = until(&mut r, "error");
        assert!(e["message"].as_str().is_some_and(|m| !m.is_empty()), "{e}");
    }
    answer(&mut w, &first["step"], "not_moved");
    let second = until(&mut r, "action");
    drop((r, w));
    // The next controller gets the pending request again and finishes the run.
    let (mut r, mut w) = connect();
    let again = until(&mut r, "action");
    assert_eq!(again["step"], second["step"]);
    let done = finish(again, &mut r, &mut w);
    assert_eq!(done["success"], true);
    assert!(server.wait().expect("exits").success());
}

#[test]
fn a_person_at_the_terminal_sees_each_action_and_the_belief() {
    let policy = policy_file("tty.policy.json", "motor_one_lid", "B", "II");
    let svg = scratch("tty.svg");
    let mut child = dsmc()
        .args(["run", "--interactive", "--timeline"])
        .arg(&svg)
        .arg(&policy)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("starts");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(b"huh\nn\nm\nm\nm\nd\nm\nm\n")
        .expect("answers");
    let out = child.wait_with_output().expect("ends");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("step 0: remove screw1 (screwdriver), screwdriver along +z [m/n]\n> huh\n"),
        "{text}"
    );
    assert!(
        text.contains("? `huh` is not an answer; answers:"),
        "an unknown answer is explained: {text}"
    );
    assert!(text.contains("P(screw1_stuck) = 1.000"), "{text}");
    assert!(
        text.contains("step 1: remove screw2 (screwdriver)"),
        "{text}"
    );
    assert!(text.contains("step 4: destroy screw1 (mill)"), "{text}");
    assert!(text.contains("expected remaining"), "{text}");
    assert!(text.trim_end().ends_with("destroyed [screw1]"), "{text}");
    let drawing = std::fs::read_to_string(&svg).expect("timeline written");
    assert!(
        drawing.starts_with("<svg") && drawing.matches("<rect").count() == 7,
        "{drawing}"
    );
}

#[test]
fn exact_policy_files_carry_only_the_part_of_the_graph_their_decisions_reach() {
    // Every example, system and scenario: the policy's graph is the visited states, their
    // chosen actions and give-up, and where those lead - and executing it under every truth
    // still gives the planner's evaluation, with no belief left undecided.
    for product in ["motor_one_lid", "motor_two_lids", "angle_grinder"] {
        for system in ["A", "B"] {
            let g = compile(product, system);
            for s in &g.scenarios {
                let file = planner::solve(&Exact, &g, Some(&s.name)).expect("solves");
                let pg = &file.graph;
                let what = format!("{product}/{system}/{}", s.name);
                assert!(
                    pg.states.len() < g.states.len() && pg.actions.len() < g.actions.len(),
                    "{what}: {} of {} states, {} of {} actions",
                    pg.states.len(),
                    g.states.len(),
                    pg.actions.len(),
                    g.actions.len()
                );
                pg.validate().unwrap_or_else(|e| panic!("{what}: {e}"));
                let dsm_runtime::policy::Rule::Exact { decisions, .. } = &file.rule else {
                    panic!("{what}: not an exact rule");
                };
                let mut needed: std::collections::BTreeSet<usize> =
                    [pg.start, pg.goal, pg.failure].into();
                for d in decisions {
                    needed.insert(d.state);
                    if let Some(a) = d.action {
                        needed.extend(pg.actions[a].outcomes.iter().map(|o| o.next));
                    }
                }
                assert_eq!(
                    needed.len(),
                    pg.states.len(),
                    "{what}: states no decision needs"
                );
                let exec = file.executor();
                let (time, reward, _) = common::played_expectation(&exec, &file.priors);
                assert!(
                    (time - file.evaluation.expected_time).abs() < 1e-6
                        && (reward - file.evaluation.total_reward).abs() < 1e-6,
                    "{what}: played {time} s / {reward}, evaluated {:?}",
                    file.evaluation
                );
                let misses = exec.misses.load(std::sync::atomic::Ordering::Relaxed);
                assert_eq!(misses, 0, "{what}: undecided beliefs");
            }
        }
    }
}

#[test]
fn graphs_and_policies_written_as_json_gz_are_compressed_and_load_like_json() {
    let graph = scratch("grinder.json.gz");
    let policy = scratch("grinder-policy.json.gz");
    let plain = scratch("grinder-policy.json");
    let dsmc = env!("CARGO_BIN_EXE_dsmc");
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/angle_grinder.dsm");
    let run = |args: &[&std::ffi::OsStr]| {
        let out = Command::new(dsmc).args(args).output().expect("dsmc runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    run(&[
        "compile".as_ref(),
        spec.as_os_str(),
        "--system".as_ref(),
        "A".as_ref(),
        "-o".as_ref(),
        graph.as_os_str(),
    ]);
    let bytes = std::fs::read(&graph).expect("graph written");
    assert_eq!(&bytes[..2], &[0x1f, 0x8b], "gzip magic");
    for out in [&policy, &plain] {
        run(&[
            "solve".as_ref(),
            graph.as_os_str(),
            "--scenario".as_ref(),
            "III".as_ref(),
            "-o".as_ref(),
            out.as_os_str(),
        ]);
    }
    let (mut gz, _) = PolicyFile::load(&policy).expect("the compressed policy loads");
    let (json, _) = PolicyFile::load(&plain).expect("the plain policy loads");
    gz.solve_ms = json.solve_ms;
    assert!(gz == json, "one schema, two encodings");
    assert!(
        std::fs::metadata(&policy).unwrap().len() * 4 < std::fs::metadata(&plain).unwrap().len()
    );
    // A corrupt compressed file is refused with its name, not a panic.
    let mut cut = std::fs::read(&policy).expect("read");
    cut.truncate(cut.len() / 2);
    std::fs::write(&policy, cut).expect("write");
    let out = Command::new(dsmc)
        .args(["simulate".as_ref(), policy.as_os_str()])
        .output()
        .expect("dsmc runs");
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("grinder-policy.json.gz") && err.contains("gzip"),
        "{err}"
    );
}

/// A timeline that would replace the policy is refused before the run starts, and the
/// policy (which a journal's resume needs) is left as it was.
#[test]
fn a_timeline_over_the_policy_is_refused_before_the_run() {
    let policy = policy_file("self-timeline.policy.json", "motor_one_lid", "B", "II");
    let before = std::fs::read_to_string(&policy).expect("policy");
    let out = dsmc()
        .args(["run", "--interactive", "--timeline"])
        .arg(&policy)
        .arg(&policy)
        .stdin(Stdio::null())
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1));
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(msg.contains("it is one of this command's inputs"), "{msg}");
    assert!(out.stdout.is_empty(), "no action was shown");
    assert_eq!(std::fs::read_to_string(&policy).expect("policy"), before);
}

/// A timeline drawn over the run's own journal would leave nothing to resume from: refused
/// before the run, for a new journal and for one resumed.
#[test]
fn a_timeline_over_the_journal_is_refused_before_the_run() {
    let policy = policy_file("journal-timeline.policy.json", "motor_one_lid", "B", "II");
    let journal = scratch("journal-timeline.journal");
    let _ = std::fs::remove_file(&journal);
    let p = policy.as_os_str();
    let j = journal.as_os_str();
    let msg = run_refused(&[
        "--interactive".as_ref(),
        "--journal".as_ref(),
        j,
        "--timeline".as_ref(),
        j,
        p,
    ]);
    assert!(msg.contains("it is this run's journal"), "{msg}");
    assert!(!journal.exists(), "the run started");
    // A run cut short (its input ends at the first question) leaves a journal; resumed with
    // its timeline drawn over it, it is refused and the journal is kept.
    let cut = dsmc()
        .args(["run", "--interactive", "--journal"])
        .arg(&journal)
        .arg(&policy)
        .stdin(Stdio::null())
        .output()
        .expect("runs");
    assert_ne!(cut.status.code(), Some(0));
    let before = std::fs::read_to_string(&journal).expect("journal");
    let msg = run_refused(&[
        "--interactive".as_ref(),
        "--resume".as_ref(),
        j,
        "--timeline".as_ref(),
        j,
    ]);
    assert!(msg.contains("it is this run's journal"), "{msg}");
    assert_eq!(std::fs::read_to_string(&journal).expect("journal"), before);
}

/// `dsmc run ARGS` with nothing on standard input, which must end with exit 1: its
/// standard error.
fn run_refused(args: &[&std::ffi::OsStr]) -> String {
    let out = dsmc()
        .arg("run")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(1), "{args:?}");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A `--listen` that is refused leaves no journal behind (the retry needs no --resume), and
/// a journal to resume that is a FIFO is refused at once instead of blocking on its read.
#[cfg(unix)]
#[test]
fn journals_are_made_after_the_listener_and_resumed_only_from_files() {
    let policy = policy_file("journal-order.policy.json", "motor_one_lid", "B", "II");
    let journal = scratch("refused-listen.journal");
    let _ = std::fs::remove_file(&journal);
    let out = dsmc()
        .args(["run", "--listen", "0.0.0.0:0", "--journal"])
        .arg(&journal)
        .arg(&policy)
        .stdin(Stdio::null())
        .output()
        .expect("runs");
    assert_ne!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--allow-remote"));
    assert!(!journal.exists(), "a refused listen made its journal");

    let fifo = scratch("resume.fifo");
    let _ = std::fs::remove_file(&fifo);
    let made = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
    assert!(made.success());
    for args in [&["run", "--stdio", "--resume"][..], &["run", "--stdio"][..]] {
        let mut cmd = dsmc();
        cmd.args(args);
        if args.len() == 2 {
            cmd.arg(&policy).arg("--resume");
        }
        let out = cmd.arg(&fifo).stdin(Stdio::null()).output().expect("runs");
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let msg = String::from_utf8_lossy(&out.stderr);
        assert!(msg.contains("not a regular file"), "{args:?}: {msg}");
    }
    // Nor is a FIFO a journal to make (it used to say "exists, use --resume").
    let msg = run_refused(&[
        "--stdio".as_ref(),
        "--journal".as_ref(),
        fifo.as_os_str(),
        policy.as_os_str(),
    ]);
    assert!(
        msg.contains("not a regular file") && !msg.contains("--resume"),
        "{msg}"
    );
    let _ = std::fs::remove_file(&fifo);
}

/// An interactive answer longer than the protocol's line cap is skipped with the limit in
/// words, not held in memory; the run goes on with the next line.
#[test]
fn an_endless_interactive_line_is_skipped_with_the_limit() {
    let policy = policy_file("long-line.policy.json", "motor_one_lid", "B", "II");
    let mut child = dsmc()
        .args(["run", "--interactive"])
        .arg(&policy)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("starts");
    let mut input = vec![b'x'; 1 << 20];
    input.extend_from_slice(b"\nq\n");
    let mut stdin = child.stdin.take().expect("stdin");
    let writer = std::thread::spawn(move || stdin.write_all(&input));
    let out = child.wait_with_output().expect("ends");
    let _ = writer.join();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("? a line of 1048577 bytes; the limit is 65536 bytes"),
        "{}",
        &text[..text.len().min(2000)]
    );
    assert!(text.len() < 10_000, "the line was not echoed");
}

/// The examples with some files' text replaced: variants of a product for a claim's
/// condition.
struct Variant {
    root: common::Rooted,
    replaced: std::collections::BTreeMap<PathBuf, String>,
}

impl dsm_frontend::source::Provider for Variant {
    fn read(&self, path: &Path) -> std::io::Result<String> {
        match self.replaced.get(path) {
            Some(text) => Ok(text.clone()),
            None => self.root.read(path),
        }
    }
    fn exists(&self, path: &Path) -> bool {
        self.replaced.contains_key(path) || self.root.exists(path)
    }
    fn is_folder(&self, path: &Path) -> bool {
        self.root.is_folder(path)
    }
    fn read_bytes(&self, path: &Path) -> std::io::Result<Vec<u8>> {
        match self.replaced.get(path) {
            Some(text) => Ok(text.clone().into_bytes()),
            None => self.root.read_bytes(path),
        }
    }
}

/// Example `product` on `system` with `file`'s text replaced by `edit` of it.
fn variant_graph(
    product: &str,
    system: &str,
    file: &str,
    edit: impl Fn(&str) -> String,
) -> dsm_runtime::model::graph::Graph {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let path = Path::new("examples").join(file);
    let text = std::fs::read_to_string(root.join(&path)).expect("example");
    let world = Variant {
        root: common::Rooted::new(root),
        replaced: [(path, edit(&text))].into(),
    };
    let spec = Path::new("examples").join(format!("{product}.dsm"));
    let checked = dsm_frontend::check(&spec, &world);
    let model = checked.model.expect("the variant checks");
    let options = dsm_pipeline::CompileOptions {
        geometry: common::GEOMETRY,
        cache_dir: None,
        ..Default::default()
    };
    dsm_pipeline::compile(&model, &checked.db, &world, Some(system), &options)
        .map(|(g, _, _)| g)
        .map_err(|e| format!("{e:?}"))
        .expect("the variant compiles")
}

/// The single-lid motor on B, scenario II, with `file`'s `from` replaced by `to`: the
/// exact policy's rollout with screw1 stuck.
fn motor_variant_rollout(file: &str, from: &str, to: &str) -> Vec<String> {
    let g = variant_graph("motor_one_lid", "B", file, |text| {
        assert!(text.contains(from), "{file} has `{from}`");
        text.replacen(from, to, 1)
    });
    let file = planner::solve(&Exact, &g, Some("II")).expect("solves");
    rollout(&file, &["screw1_stuck"])
}

/// The text with the blocks `part a { ... }` and `part b { ... }` swapped in place (and
/// their conditions' blocks likewise).
fn swap_blocks(text: &str, kind: &str, a: &str, b: &str) -> String {
    let block = |name: &str| {
        let start = text
            .find(&format!("{kind} {name} {{"))
            .unwrap_or_else(|| panic!("no {kind} {name}"));
        let end = start + text[start..].find("\n}\n").expect("block end") + 3;
        (start, end)
    };
    let (x, y) = (block(a), block(b));
    let (first, second) = if x.0 < y.0 { (x, y) } else { (y, x) };
    format!(
        "{}{}{}{}{}",
        &text[..first.0],
        &text[second.0..second.1],
        &text[first.1..second.0],
        &text[first.0..first.1],
        &text[second.1..]
    )
}

/// Declaration order decides nothing a user sees in the values: swapping the two large-lid
/// screws of the two-lid motor (and their conditions) in the spec leaves every scenario's
/// exact optimum and success probability where it was, on both systems. Only which of two
/// equally good actions is named first may change (README, "The two-lid motor first tries
/// the screw that might be rusted": screw2's own prior makes it first, not its place).
#[test]
fn declaring_screws_in_another_order_changes_no_value() {
    for system in ["A", "B"] {
        let plain = common::compile("motor_two_lids", system);
        let swapped = variant_graph("motor_two_lids", system, "motor_two_lids.dsm", |t| {
            let t = swap_blocks(t, "part", "screw1", "screw2");
            swap_blocks(&t, "condition", "screw1_stuck", "screw2_stuck")
        });
        assert_ne!(
            plain.parts.iter().position(|p| p.name == "screw1"),
            swapped.parts.iter().position(|p| p.name == "screw1"),
            "the swap took place"
        );
        for scenario in ["I", "II", "III", "IV", "V"] {
            let value = |g: &dsm_runtime::model::graph::Graph| {
                let e = planner::solve(&Exact, g, Some(scenario))
                    .expect("solves")
                    .evaluation;
                (e.total_reward, e.success_probability)
            };
            let (a, b) = (value(&plain), value(&swapped));
            assert!(
                (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-12,
                "{system} {scenario}: {a:?} against {b:?}"
            );
        }
    }
}

/// README, "Rollout 1": the paper's agent mills the lid after the stuck screw; ours mills
/// the screw, because milling may take the screw (its outline costs 7 s and 1 s of value
/// against the lid's 44 s and 120 s). The claim's condition, measured: with a mill that
/// takes only the lid, the policy tries the screw and mills the lid as the paper's does. A
/// cheaper lid does not bring the paper's rollout back: worth 80 s or less, the lid is
/// milled at once, before any screw is tried; worth 100 s, the screw is still milled.
#[test]
fn rollout_1_mills_the_lid_when_only_the_lid_may_be_milled() {
    let steps = motor_variant_rollout(
        "cells.dsm",
        "separates: any\n  feed",
        "separates: [lid]\n  feed",
    );
    let tried = steps
        .iter()
        .position(|s| s == "remove screw1 (screwdriver) -> not_moved")
        .unwrap_or_else(|| panic!("{steps:?}"));
    assert!(
        steps[tried..]
            .iter()
            .any(|s| s == "destroy lid (mill) -> destroyed"),
        "{steps:?}"
    );
    assert!(
        steps.iter().all(|s| !s.contains("destroy screw")),
        "{steps:?}"
    );
    let at_80 = motor_variant_rollout("motor_one_lid.dsm", "value: 120 s", "value: 80 s");
    assert_eq!(at_80[0], "destroy lid (mill) -> destroyed", "{at_80:?}");
    let at_100 = motor_variant_rollout("motor_one_lid.dsm", "value: 120 s", "value: 100 s");
    assert!(
        at_100
            .iter()
            .any(|s| s == "destroy screw1 (mill) -> destroyed"),
        "{at_100:?}"
    );
    assert!(
        at_100.iter().all(|s| !s.contains("destroy lid")),
        "{at_100:?}"
    );
}
