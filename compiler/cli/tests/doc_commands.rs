//! The documentation's commands are real: every shell command that README.md and docs/*.md
//! show - the lines of their ```sh blocks and the `dsmc ...` spans of their prose - is run
//! here against the built binary, in order per page, in a scratch copy of the repository's
//! examples, docs and test inputs, and its output (stdout and stderr, run-dependent figures
//! masked) is compared with the transcript kept in `tests/doc_commands/<page>.txt`. Where a
//! page shows output itself (README's diagnostic, its table of graph sizes), the page is
//! compared with what the binary prints. A stale figure or a command that fails as written
//! fails this test.
//!
//! Regenerate the transcripts after an intended change of output (and review the diff):
//!
//! ```sh
//! DSM_UPDATE_DOC_COMMANDS=1 cargo test -p dsmc --test main -- doc_commands
//! ```
//!
//! Not every command runs in full, so that the test stays cheap on CI's two cores with a
//! debug build; `PARSE_ONLY` lists those, each with why. They are still checked for
//! parse: the subcommand and every flag they name must exist in `dsmc SUB --help`. So
//! are synopses (`dsmc solve FILE.dsm|GRAPH.json [--system S] ...`) and prose mentions
//! whose inputs do not exist (`dsmc run angle_grinder.policy.json --stdio`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_dsmc")
}

/// Commands checked for parse only, by a substring of the command, and why.
const PARSE_ONLY: &[(&str, &str)] = &[
    (
        "cargo test --workspace",
        "the whole suite: running it from inside itself would recurse",
    ),
    (
        "cargo build -p dsmc",
        "the suite's own build provides the binary (CARGO_BIN_EXE_dsmc)",
    ),
    (
        "cargo +nightly fuzz",
        "needs a nightly toolchain and cargo-fuzz",
    ),
    ("cargo install", "installs a tool from the registry"),
    (
        "--listen 127.0.0.1:7878 &",
        "a TCP server and the Python client in the background; tests/runtime.rs runs the same session over TCP and the client against it",
    ),
    (
        "--features bench-alloc",
        "a second build of the binary with the counting allocator",
    ),
    (
        "bench scale",
        "compiles AS1 from STEP cold and 204-part rows: minutes in a debug build (tests/scale.rs checks the figures on smaller rows)",
    ),
    (
        "bench symmetry",
        "solves the plain 12-screw graph (19 s in a release build); tests/symmetry.rs checks the family",
    ),
    (
        "bench planners",
        "trains Q-learning at up to 50,000 episodes per product and scenario: minutes in a debug build (run below on one product: `bench planners examples/motor_one_lid.dsm` is not shown, so only parse)",
    ),
    (
        "bench uncertainty",
        "solves covers of up to 40 screws and compiles the full graph up to 10: minutes in a debug build (tests/uncertainty.rs checks the family, its closed form and the bounds)",
    ),
    (
        "bench runtime",
        "times millions of steps; its figures are machine-dependent and shown from a release build",
    ),
    (
        "bench psi",
        "times raw parry queries for seconds per product; machine-dependent figures from a release build",
    ),
    (
        "bench lsp",
        "50 timed edits per spec; machine-dependent figures from a release build (tests/lsp.rs runs the server)",
    ),
    (
        "analyze tests/fixtures/step/as1/as1-oc-214.stp",
        "tessellates AS1's STEP file: 80 s in a debug build; compiler/geometry's STEP tests read it against its STL exports",
    ),
    (
        "solve tests/fixtures/step/as1/as1.dsm",
        "compiles AS1 from STEP cold: 90 s in a debug build; tests/scale.rs compiles and solves AS1",
    ),
    (
        "--planner pbvi --json`",
        "PBVI on the two-lid motor's 3,552 flat states takes minutes",
    ),
];

/// Commands documented to fail, by a substring of the command, and their exit code:
/// `dsmc check` on a file with errors exits 1.
const EXIT: &[(&str, i32)] = &[("check tests/bad/", 1)];

/// What a command reads on standard input, by a substring of the command.
const STDIN: &[(&str, &str)] = &[("--interactive", "m\nn\nm\nm\nd\nm\nm\n")];

/// One command shown in a page: where, what, and whether it is a complete command.
#[derive(Debug)]
struct Shown {
    line: usize,
    text: String,
    /// A line of a ```sh block (run unless parse-only), not a span of prose.
    block: bool,
    /// What the page shows it printing: the plain ``` block right after the paragraph
    /// that names the command and ends with `:`. Its lines must appear, in order, in the
    /// output.
    expect: Option<String>,
}

/// The lines of ```sh blocks and the `dsmc ...` / `target/debug/dsmc ...` / `cargo ...`
/// spans of the prose, in page order.
fn shown(page: &str) -> Vec<Shown> {
    let mut out = vec![];
    let mut in_block: Option<bool> = None;
    let mut prose = String::new();
    let mut prose_lines = vec![];
    // Plain blocks that follow a paragraph ending in `:`: (the paragraph's first line, the
    // block's line, its text).
    let mut shown_output: Vec<(usize, usize, String)> = vec![];
    let mut paragraph_start = 0;
    let mut previous_paragraph = 0;
    let mut previous = "";
    let mut collecting: Option<(usize, usize, String)> = None;
    for (i, line) in page.lines().enumerate() {
        if let Some(info) = line.trim_start().strip_prefix("```") {
            in_block = match in_block {
                Some(_) => {
                    if let Some(c) = collecting.take() {
                        shown_output.push(c);
                    }
                    None
                }
                None => {
                    if info.trim().is_empty() && previous.trim_end().ends_with(':') {
                        collecting = Some((previous_paragraph, i + 1, String::new()));
                    }
                    Some(matches!(info.trim(), "sh" | "console" | "shell" | "bash"))
                }
            };
            continue;
        }
        if let Some((_, _, text)) = collecting.as_mut() {
            text.push_str(line);
            text.push('\n');
        }
        if in_block.is_none() {
            if line.trim().is_empty() {
                paragraph_start = i + 2;
            } else {
                previous = line;
                previous_paragraph = paragraph_start;
            }
        }
        match in_block {
            Some(true) => {
                let cmd = strip_comment(line);
                if !cmd.is_empty() {
                    out.push(Shown {
                        line: i + 1,
                        text: cmd,
                        block: true,
                        expect: None,
                    });
                }
            }
            Some(false) => {
                // An unlabelled block whose lines are commands (docs/protocol.md's).
                let cmd = strip_comment(line);
                if cmd.starts_with("dsmc ") {
                    out.push(Shown {
                        line: i + 1,
                        text: cmd,
                        block: false,
                        expect: None,
                    });
                }
            }
            None => {
                prose.push_str(line);
                prose.push(' ');
                prose_lines.push((prose.len(), i + 1));
            }
        }
    }
    let spans: Vec<&str> = prose.split('`').collect();
    let mut offset = 0;
    for (k, span) in spans.iter().enumerate() {
        offset += span.len() + 1;
        let text = span.split_whitespace().collect::<Vec<_>>().join(" ");
        let command = ["dsmc ", "target/debug/dsmc ", "cargo run ", "cargo test "]
            .iter()
            .any(|p| text.starts_with(p));
        if k % 2 == 1 && command {
            let line = prose_lines
                .iter()
                .find(|(end, _)| *end >= offset)
                .map_or(0, |x| x.1);
            out.push(Shown {
                line,
                text,
                block: false,
                expect: None,
            });
        }
    }
    out.sort_by_key(|s| s.line);
    // A shown output belongs to the last command named in its paragraph.
    for (start, block, text) in shown_output {
        if let Some(s) = out
            .iter_mut()
            .rev()
            .find(|s| !s.block && s.line >= start && s.line < block)
        {
            s.expect = Some(text);
        }
    }
    out
}

/// Whether every line of `shown` appears in `output`, in order (trailing blanks aside).
fn shows(shown: &str, output: &str) -> Result<(), String> {
    let mut lines = output.lines().map(str::trim_end);
    for want in shown.lines().map(str::trim_end).filter(|l| !l.is_empty()) {
        if !lines.any(|l| l == want) {
            return Err(want.to_string());
        }
    }
    Ok(())
}

/// A shell line without its trailing `# comment`.
fn strip_comment(line: &str) -> String {
    let cut = line.find(" #").unwrap_or(line.len());
    line[..cut].trim().to_string()
}

/// Whether a command is a synopsis (placeholders, optional parts, alternatives).
fn is_synopsis(cmd: &str) -> bool {
    const PLACEHOLDERS: [&str; 10] = [
        "FILE", "GRAPH", "MESH", "PART_I", "PART_J", "NAME", "SPEC", "OUT", "MM", "N",
    ];
    cmd.split_whitespace().any(|t| {
        let bare = t.trim_matches(|c: char| "[]|.,".contains(c));
        let file = bare.rsplit('/').next().unwrap_or(bare);
        let stem = file.split('.').next().unwrap_or("");
        t.contains('[')
            || t.contains('|')
            || t.contains("...")
            || PLACEHOLDERS.contains(&bare)
            || (file.contains('.')
                && !stem.is_empty()
                && stem.chars().all(|c| c.is_ascii_uppercase() || c == '_'))
    })
}

/// The command line as the binary sees it: `cargo run ... -p dsmc --` and
/// `target/debug/dsmc` become `dsmc` (a link to the built binary on PATH).
fn normalised(cmd: &str) -> String {
    let mut c = cmd.replace("target/debug/dsmc ", "dsmc ");
    while let Some(at) = c.find("cargo run ") {
        let Some(end) = c[at..].find(" -- ") else {
            break;
        };
        if !c[at..at + end].contains("-p dsmc") {
            break;
        }
        c.replace_range(at..at + end + 4, "dsmc ");
    }
    c
}

/// The subcommand and the flags a command names, for the parse check.
fn flags(cmd: &str) -> Option<(String, Vec<String>)> {
    let c = normalised(cmd);
    let rest = c.split("dsmc ").nth(1)?;
    let mut words = rest.split_whitespace();
    let sub = words.next()?.to_string();
    let mut out = vec![];
    for w in words {
        if w == "&" || w == "&&" || w == "|" {
            break;
        }
        let w = w.trim_matches(|c: char| c == '[' || c == ']' || c == '`');
        for alt in w.split('|') {
            if alt.starts_with('-') && alt.len() > 1 {
                out.push(alt.split('=').next().unwrap_or(alt).to_string());
            }
        }
    }
    Some((sub, out))
}

/// The parse check: the subcommand exists and its help names every flag.
fn check_parse(cmd: &str) -> Result<(), String> {
    let Some((sub, named)) = flags(cmd) else {
        return Ok(());
    };
    let help = Command::new(bin())
        .args([sub.as_str(), "--help"])
        .output()
        .map_err(|e| e.to_string())?;
    if !help.status.success() {
        return Err(format!("`dsmc {sub}` is not a subcommand"));
    }
    let text = String::from_utf8_lossy(&help.stdout);
    let missing: Vec<&String> = named
        .iter()
        .filter(|f| {
            !text
                .split(|c: char| c.is_whitespace() || c == ',' || c == '=' || c == '<')
                .any(|t| t == f.as_str())
        })
        .collect();
    if missing.is_empty() {
        Ok(())
    } else {
        Err(format!("`dsmc {sub} --help` names no {missing:?}"))
    }
}

/// A scratch copy of what the documented commands read, with `dsmc` and
/// `target/debug/dsmc` linked to the built binary.
fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dsm-doc-commands-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    for sub in ["examples", "docs", "tests/bad", "tests/fixtures"] {
        copy_dir(&root().join(sub), &dir.join(sub));
    }
    std::fs::create_dir_all(dir.join("target/debug")).expect("scratch target");
    std::fs::create_dir_all(dir.join("bin")).expect("scratch bin");
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(bin(), dir.join("target/debug/dsmc")).expect("link");
        std::os::unix::fs::symlink(bin(), dir.join("bin/dsmc")).expect("link");
    }
    dir
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("scratch dir");
    for e in std::fs::read_dir(from).expect("read dir").flatten() {
        let p = e.path();
        let name = e.file_name();
        // Outputs of earlier runs are not inputs.
        let n = name.to_string_lossy();
        if n.ends_with(".graph.json") || n.ends_with(".policy.json") || n.ends_with(".dsmc-tmp") {
            continue;
        }
        if p.is_dir() {
            copy_dir(&p, &to.join(&name));
        } else {
            std::fs::copy(&p, to.join(&name)).expect("copy");
        }
    }
}

/// Figures that change from run to run: durations in ms, rates, JSON timing fields; and
/// the scratch folder's path.
fn masked(text: &str, dir: &Path) -> String {
    let text = text.replace(&dir.display().to_string(), "[scratch]");
    text.lines()
        .map(|line| {
            let t = line.trim_start();
            if let Some((k, _)) = t.split_once(':') {
                let key = k.trim_matches('"');
                if t.starts_with('"')
                    && (key.ends_with("_ms")
                        || key.ends_with("_mb")
                        || key == "check"
                        || key == "geometry"
                        || key == "graph")
                    && k.len() < 20
                    && !t.ends_with('{')
                {
                    let indent = &line[..line.len() - t.len()];
                    let comma = if t.ends_with(',') { "," } else { "" };
                    let unit = if key.ends_with("_mb") { "MB" } else { "ms" };
                    return format!("{indent}{k}: [{unit}]{comma}");
                }
            }
            mask_units(line)
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// `12.3 ms` -> `[ms]`, `(300 episodes/s)` -> `([rate] episodes/s)`.
fn mask_units(line: &str) -> String {
    let words: Vec<&str> = line.split(' ').collect();
    let mut out: Vec<String> = vec![];
    for (i, w) in words.iter().enumerate() {
        let next = words.get(i + 1).copied().unwrap_or("");
        let number = |s: &str| {
            let s = s.trim_start_matches('(');
            !s.is_empty()
                && s.replace([',', '.'], "")
                    .chars()
                    .all(|c| c.is_ascii_digit())
        };
        if number(w) && (next.starts_with("ms") || next.starts_with("episodes/s")) {
            let open = if w.starts_with('(') { "(" } else { "" };
            out.push(format!("{open}#"));
        } else {
            out.push((*w).to_string());
        }
    }
    out.join(" ")
}

struct Ran {
    code: Option<i32>,
    output: String,
}

fn run(cmd: &str, dir: &Path) -> Ran {
    let stdin = STDIN
        .iter()
        .find(|(k, _)| cmd.contains(k))
        .map_or("", |x| x.1);
    let path = format!(
        "{}:{}",
        dir.join("bin").display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut child = Command::new("sh")
        .args(["-c", &normalised(cmd)])
        .current_dir(dir)
        .env("PATH", path)
        .env("NO_COLOR", "1")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sh");
    if let Some(mut i) = child.stdin.take() {
        use std::io::Write;
        let _ = i.write_all(stdin.as_bytes());
    }
    let out = child.wait_with_output().expect("wait");
    let mut text = String::from_utf8_lossy(&out.stdout).into_owned();
    let err = String::from_utf8_lossy(&out.stderr);
    if !err.is_empty() {
        text.push_str("--- stderr\n");
        text.push_str(&err);
    }
    Ran {
        code: out.status.code(),
        output: masked(&text, dir),
    }
}

/// The pages whose commands are run.
fn pages() -> Vec<String> {
    let mut p = vec!["README.md".to_string()];
    let mut docs: Vec<String> = std::fs::read_dir(root().join("docs"))
        .expect("docs")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".md"))
        .map(|n| format!("docs/{n}"))
        .collect();
    docs.sort();
    p.extend(docs);
    p
}

fn transcript_path(page: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/doc_commands")
        .join(format!("{}.txt", page.replace('/', "_")))
}

/// Runs a page's commands in order; returns its transcript and every failure.
fn page_transcript(page: &str, dir: &Path, failures: &mut Vec<String>) -> String {
    let text = std::fs::read_to_string(root().join(page)).expect("page");
    let mut transcript = format!(
        "# {page}: its commands and what they print (DSM_UPDATE_DOC_COMMANDS=1 rewrites this)\n"
    );
    for s in shown(&text) {
        let at = format!("{page}:{}", s.line);
        if let Err(e) = check_parse(&s.text) {
            failures.push(format!("{at}: `{}`: {e}", s.text));
            continue;
        }
        let parse_only = PARSE_ONLY.iter().find(|(k, _)| s.text.contains(k));
        let runnable = s.block || inputs_exist(&s.text, dir);
        if is_synopsis(&s.text) || parse_only.is_some() || !runnable {
            continue;
        }
        let t = std::time::Instant::now();
        let ran = run(&s.text, dir);
        // Shown with --nocapture: where the test's time goes.
        eprintln!("{at}: {:.1} s: {}", t.elapsed().as_secs_f64(), s.text);
        let expected = EXIT
            .iter()
            .find(|(k, _)| s.text.contains(k))
            .map_or(0, |x| x.1);
        if let Some(shown) = &s.expect {
            if let Err(line) = shows(shown, &ran.output) {
                failures.push(format!(
                    "{at}: the page shows `{}` printing {line:?}, which it does not print:\n{}",
                    s.text, ran.output
                ));
            }
        }
        if ran.code != Some(expected) {
            failures.push(format!(
                "{at}: `{}` exits {:?}:\n{}",
                s.text, ran.code, ran.output
            ));
        }
        transcript.push_str(&format!(
            "\n$ {}\n[exit {}]\n{}\n",
            s.text,
            ran.code.map_or("signal".into(), |c| c.to_string()),
            shortened(ran.output.trim_end())
        ));
    }
    transcript
}

/// Lines of output kept whole in a transcript; a longer output keeps its head and tail and
/// stands for the rest by its line count and hash.
const KEPT_LINES: usize = 80;

fn shortened(text: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    if lines.len() <= KEPT_LINES {
        return text.to_string();
    }
    // FNV-1a: stable across toolchains, unlike the standard hasher.
    let hash = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    format!(
        "{}\n[... {} lines in all, FNV-1a {hash:016x} ...]\n{}",
        lines[..KEPT_LINES - 10].join("\n"),
        lines.len(),
        lines[lines.len() - 10..].join("\n")
    )
}

/// Whether a prose mention is a complete command: every path-like argument exists.
fn inputs_exist(cmd: &str, dir: &Path) -> bool {
    let c = normalised(cmd);
    let Some(rest) = c.split("dsmc ").nth(1) else {
        return false;
    };
    let args: Vec<&str> = rest.split_whitespace().skip(1).collect();
    let mut paths = 0;
    for (i, a) in args.iter().enumerate() {
        let after_flag = i > 0
            && args[i - 1].starts_with('-')
            && matches!(
                args[i - 1],
                "-o" | "--out" | "--svg" | "--journal" | "--timeline" | "--plot"
            );
        let pathy =
            a.contains('/') || a.ends_with(".dsm") || a.ends_with(".json") || a.ends_with(".stl");
        if a.starts_with('-') || after_flag || !pathy {
            continue;
        }
        paths += 1;
        if a.contains('*') {
            continue;
        }
        if !dir.join(a).exists() {
            return false;
        }
    }
    paths > 0
}

/// README's diagnostic is what `dsmc check` prints for that file.
fn readme_diagnostic(dir: &Path, failures: &mut Vec<String>) {
    let readme = std::fs::read_to_string(root().join("README.md")).expect("README");
    let Some(at) = readme.find("A diagnostic looks like this (`dsmc check ") else {
        failures.push("README.md: the diagnostic example is gone".into());
        return;
    };
    let rest = &readme[at..];
    let file = rest
        .split("(`dsmc check ")
        .nth(1)
        .and_then(|r| r.split('`').next())
        .unwrap_or("");
    let start = rest.find("```\n").map_or(0, |s| s + 4);
    let shown = rest[start..].split("```").next().unwrap_or("").trim_end();
    let out = Command::new(bin())
        .args(["check", file])
        .current_dir(dir)
        .output()
        .expect("check");
    let printed = String::from_utf8_lossy(&out.stderr);
    let printed = printed
        .lines()
        .filter(|l| !l.contains(": ok (") && !l.contains(" error(s), "))
        .map(str::trim_end)
        .collect::<Vec<_>>()
        .join("\n");
    let shown = shown
        .lines()
        .map(str::trim_end)
        .collect::<Vec<_>>()
        .join("\n");
    if printed.trim_end() != shown {
        failures.push(format!(
            "README.md: the diagnostic shown for {file} is not what `dsmc check` prints:\n{printed}"
        ));
    }
}

/// README's table of graph sizes is what `dsmc compile --json` reports, row by row.
fn readme_graph_table(dir: &Path, failures: &mut Vec<String>) {
    let readme = std::fs::read_to_string(root().join("README.md")).expect("README");
    let Some(at) = readme.find("| product | system | parts | in the plan |") else {
        failures.push("README.md: the table of graph sizes is gone".into());
        return;
    };
    let mut rows = 0;
    for line in readme[at..].lines().skip(2) {
        if !line.starts_with('|') {
            break;
        }
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        let [
            product,
            system,
            parts,
            in_plan,
            hidden,
            states,
            actions,
            edges,
            ..,
        ] = cells[..]
        else {
            continue;
        };
        rows += 1;
        let out = Command::new(bin())
            .args([
                "compile",
                &format!("examples/{product}.dsm"),
                "--system",
                system,
                "--json",
            ])
            .args(["-o", &format!("{product}.{system}.table.graph.json")])
            .current_dir(dir)
            .output()
            .expect("compile");
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
        let n = |k: &str| v[k].as_u64().map(|x| x.to_string()).unwrap_or_default();
        let count = |k: &str| v[k].as_array().map_or(0, Vec::len).to_string();
        let actual = [
            n("parts"),
            count("parts_in_plan"),
            n("hidden_variables"),
            n("states"),
            n("actions"),
            n("edges"),
        ];
        let written: Vec<String> = [parts, in_plan, hidden, states, actions, edges]
            .iter()
            .map(|c| c.replace(',', ""))
            .collect();
        if written != actual {
            failures.push(format!(
                "README.md: graph row {product}/{system} says {written:?} (parts, in the plan, hidden, states, actions, edges) but `dsmc compile --json` gives {actual:?}"
            ));
        }
    }
    if rows == 0 {
        failures.push("README.md: the table of graph sizes has no rows".into());
    }
}

#[test]
fn every_documented_command_runs_as_written() {
    let dir = scratch();
    let update = std::env::var_os("DSM_UPDATE_DOC_COMMANDS").is_some();
    let mut failures = vec![];
    let mut changed = BTreeMap::new();
    for page in pages() {
        let got = page_transcript(&page, &dir, &mut failures);
        let path = transcript_path(&page);
        if update {
            std::fs::create_dir_all(path.parent().expect("dir")).expect("transcripts");
            std::fs::write(&path, &got).expect("write transcript");
            continue;
        }
        let want = std::fs::read_to_string(&path).unwrap_or_default();
        if want != got {
            changed.insert(page.clone(), first_difference(&want, &got));
        }
    }
    readme_diagnostic(&dir, &mut failures);
    readme_graph_table(&dir, &mut failures);
    let _ = std::fs::remove_dir_all(&dir);
    for (page, diff) in &changed {
        failures.push(format!(
            "{page}: output differs from {} ({diff}); if intended, regenerate with DSM_UPDATE_DOC_COMMANDS=1 cargo test -p dsmc --test main -- doc_commands and review the diff",
            transcript_path(page).display()
        ));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

fn first_difference(want: &str, got: &str) -> String {
    let (w, g): (Vec<&str>, Vec<&str>) = (want.lines().collect(), got.lines().collect());
    for i in 0..w.len().max(g.len()) {
        let (a, b) = (w.get(i).copied(), g.get(i).copied());
        if a != b {
            return format!(
                "line {}: expected {:?}, got {:?}",
                i + 1,
                a.unwrap_or("(end)"),
                b.unwrap_or("(end)")
            );
        }
    }
    "same lines".into()
}

#[test]
fn synopses_are_told_from_commands() {
    assert!(is_synopsis("dsmc solve FILE.dsm|GRAPH.json [--system S]"));
    assert!(is_synopsis("dsmc experiment examples/P.dsm --systems A,B"));
    assert!(!is_synopsis(
        "target/debug/dsmc solve examples/motor_two_lids.dsm --system A --scenario IV --planner exact --json"
    ));
    assert_eq!(
        flags("dsmc analyze MESH... [--assembly FILE.obj] [--units mm] --json"),
        Some((
            "analyze".into(),
            vec!["--assembly".into(), "--units".into(), "--json".into()]
        ))
    );
    assert_eq!(
        mask_units("time: check 20 ms, geometry 1652 ms"),
        "time: check # ms, geometry # ms"
    );
}

#[test]
fn shown_output_is_tied_to_its_command() {
    let page = "Intro.\n\nOn the motor (`dsmc simulate p.json --trace`):\n\n```\nepisode 1: success\n```\n\nMore `dsmc check x.dsm` text.\n";
    let s = shown(page);
    assert_eq!(s.len(), 2);
    assert_eq!(s[0].text, "dsmc simulate p.json --trace");
    assert_eq!(s[0].expect.as_deref(), Some("episode 1: success\n"));
    assert_eq!(s[1].expect, None);
    assert!(shows("a\n\nc\n", "a\nb\nc  \n").is_ok());
    assert!(shows("c\na\n", "a\nb\nc\n").is_err());
}
