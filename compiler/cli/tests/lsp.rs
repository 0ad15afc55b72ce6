//! `dsmc lsp` driven over real stdio as an editor would: initialize, open, change (into a
//! broken document and back), hover, definition, references, outline, completion,
//! formatting. The answers are insta snapshots with the workspace path replaced.

use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

struct Client {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    next_id: u64,
    root: String,
}

impl Client {
    fn start() -> Client {
        let mut child = Command::new(env!("CARGO_BIN_EXE_dsmc"))
            .arg("lsp")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("dsmc lsp starts");
        let root = std::fs::canonicalize(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."))
            .expect("workspace")
            .display()
            .to_string();
        Client {
            stdin: child.stdin.take().expect("stdin"),
            stdout: BufReader::new(child.stdout.take().expect("stdout")),
            child,
            next_id: 1,
            root,
        }
    }

    fn send(&mut self, v: &Value) {
        let body = serde_json::to_string(v).expect("json");
        write!(self.stdin, "Content-Length: {}\r\n\r\n{body}", body.len()).expect("writes");
        self.stdin.flush().expect("flush");
    }

    fn read(&mut self) -> Value {
        let mut len = 0usize;
        loop {
            let mut line = String::new();
            assert!(
                self.stdout.read_line(&mut line).expect("reads") > 0,
                "server closed"
            );
            let line = line.trim_end();
            if line.is_empty() {
                break;
            }
            if let Some(n) = line.strip_prefix("Content-Length: ") {
                len = n.parse().expect("length");
            }
        }
        let mut buf = vec![0; len];
        self.stdout.read_exact(&mut buf).expect("body");
        serde_json::from_slice(&buf).expect("a JSON message")
    }

    fn request(&mut self, method: &str, params: Value) -> Value {
        let id = self.next_id;
        self.next_id += 1;
        self.send(&json!({"jsonrpc": "2.0", "id": id, "method": method, "params": params}));
        loop {
            let m = self.read();
            if m["id"] == json!(id) {
                return m;
            }
        }
    }

    fn notify(&mut self, method: &str, params: Value) {
        self.send(&json!({"jsonrpc": "2.0", "method": method, "params": params}));
    }

    /// The next diagnostics the server publishes.
    fn diagnostics(&mut self) -> Value {
        loop {
            let m = self.read();
            if m["method"] == "textDocument/publishDiagnostics" {
                return m["params"].clone();
            }
        }
    }

    /// Opens a document at version 1, as an editor does.
    fn open(&mut self, uri: &str, text: &str) {
        self.notify(
            "textDocument/didOpen",
            json!({"textDocument": {"uri": uri, "languageId": "dsm", "version": 1, "text": text}}),
        );
    }

    fn uri(&self, rel: &str) -> String {
        format!("file://{}/{rel}", self.root)
    }

    /// Snapshot text: the workspace path made relative.
    fn show(&self, v: &Value) -> String {
        serde_json::to_string_pretty(v)
            .expect("json")
            .replace(&format!("file://{}", self.root), "file://$WORKSPACE")
            .replace(&self.root, "$WORKSPACE")
    }
}

impl Client {
    /// A server past the initialize handshake.
    fn initialized() -> Client {
        let mut c = Client::start();
        c.request(
            "initialize",
            json!({"capabilities": {}, "processId": null, "rootUri": null}),
        );
        c.notify("initialized", json!({}));
        c
    }
}

/// A file of the repository, by its path from the root.
fn repo_file(rel: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(rel),
    )
    .unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The LSP position of the `nth` occurrence of `needle` (plus `shift` characters).
fn pos(text: &str, needle: &str, nth: usize, shift: usize) -> Value {
    let at = text
        .match_indices(needle)
        .nth(nth)
        .unwrap_or_else(|| panic!("`{needle}` in the text"))
        .0
        + shift;
    let line = text[..at].matches('\n').count();
    let col = at - text[..at].rfind('\n').map_or(0, |i| i + 1);
    json!({"line": line, "character": col})
}

#[test]
fn the_language_server_answers_an_editor() {
    let mut c = Client::start();
    let init = c.request(
        "initialize",
        json!({"capabilities": {}, "processId": null, "rootUri": null}),
    );
    insta::assert_snapshot!("capabilities", c.show(&init["result"]["capabilities"]));
    c.notify("initialized", json!({}));

    let rel = "examples/motor_one_lid.dsm";
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(rel),
    )
    .expect("example");
    let uri = c.uri(rel);
    c.open(&uri, &text);
    let clean = c.diagnostics();
    assert_eq!(clean["diagnostics"], json!([]), "{clean}");

    let doc = json!({"uri": uri});
    let hover = c.request(
        "textDocument/hover",
        json!({"textDocument": doc, "position": pos(&text, "targets: [rotor]", 0, 11)}),
    );
    insta::assert_snapshot!("hover_rotor", c.show(&hover["result"]));
    let def = c.request(
        "textDocument/definition",
        json!({"textDocument": doc, "position": pos(&text, "stuck(screw1)", 0, 7)}),
    );
    insta::assert_snapshot!("definition_screw1", c.show(&def["result"]));
    // A name declared in the imported cells.dsm: definition across files.
    let def_b = c.request(
        "textDocument/definition",
        json!({"textDocument": doc, "position": pos(&text, "system: B", 0, 8)}),
    );
    insta::assert_snapshot!("definition_system_b", c.show(&def_b["result"]));
    let refs = c.request(
        "textDocument/references",
        json!({"textDocument": doc, "position": pos(&text, "part screw2", 0, 6), "context": {"includeDeclaration": true}}),
    );
    insta::assert_snapshot!("references_screw2", c.show(&refs["result"]));
    let outline = c.request("textDocument/documentSymbol", json!({"textDocument": doc}));
    let names: Vec<&str> = outline["result"]
        .as_array()
        .expect("symbols")
        .iter()
        .filter_map(|s| s["name"].as_str())
        .collect();
    insta::assert_snapshot!("outline", names.join("\n"));
    // Completion by context: only parts inside `targets: [`, the keys a part has not set
    // on a new line of its declaration, declarations between them.
    let complete = |c: &mut Client, position: Value| -> Vec<String> {
        let r = c.request(
            "textDocument/completion",
            json!({"textDocument": doc, "position": position}),
        );
        r["result"]
            .as_array()
            .expect("items")
            .iter()
            .map(|i| {
                format!(
                    "{} ({})",
                    i["label"].as_str().unwrap_or(""),
                    i["detail"].as_str().unwrap_or("")
                )
            })
            .collect()
    };
    let targets = complete(&mut c, pos(&text, "targets: [rotor]", 0, 10));
    assert!(targets.contains(&"rotor (part)".to_string()), "{targets:?}");
    assert!(
        targets.iter().all(|l| l.ends_with("(part)")),
        "only parts in targets: {targets:?}"
    );
    let keys = complete(&mut c, pos(&text, "  kind: screw\n  value: 1 s", 0, 0));
    let keys: Vec<&str> = keys
        .iter()
        .map(|l| l.split(' ').next().unwrap_or(""))
        .collect();
    assert!(keys.contains(&"on") && keys.contains(&"tags"), "{keys:?}");
    assert!(
        !keys.contains(&"mesh") && !keys.contains(&"motion"),
        "{keys:?}"
    );
    let top = complete(&mut c, pos(&text, "part screw2", 0, 0));
    assert!(
        top.iter().any(|l| l.starts_with("assembly "))
            && top.iter().any(|l| l.starts_with("condition ")),
        "{top:?}"
    );

    // Typing: a misspelt target, then a half-written declaration.
    let broken = text.replacen("targets: [rotor]", "targets: [rotr]", 1);
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": uri, "version": 2}, "contentChanges": [{"text": broken}]}),
    );
    let d = c.diagnostics();
    insta::assert_snapshot!("diagnostics_misspelt", c.show(&d));
    let half = format!("{text}\npart bolt {{\n  mesh: \n");
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": uri, "version": 3}, "contentChanges": [{"text": half}]}),
    );
    let d = c.diagnostics();
    insta::assert_snapshot!("diagnostics_half_written", c.show(&d));
    // Still answering: hover on a broken document, and formatting leaves it alone.
    let hover = c.request(
        "textDocument/hover",
        json!({"textDocument": doc, "position": pos(&half, "targets: [rotor]", 0, 11)}),
    );
    assert!(hover.get("result").is_some(), "{hover}");
    let fmt = c.request(
        "textDocument/formatting",
        json!({"textDocument": doc, "options": {"tabSize": 2, "insertSpaces": true}}),
    );
    assert_eq!(fmt["result"], Value::Null, "{fmt}");
    // Back to a messy but valid document: formatting gives the canonical text.
    let messy = text.replacen("value: 600 s", "value:   600 s", 1);
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": uri, "version": 4}, "contentChanges": [{"text": messy}]}),
    );
    let _ = c.diagnostics();
    let fmt = c.request(
        "textDocument/formatting",
        json!({"textDocument": doc, "options": {"tabSize": 2, "insertSpaces": true}}),
    );
    assert_eq!(
        fmt["result"][0]["newText"],
        json!(text),
        "formatting restores the canonical text"
    );
    let unknown = c.request("workspace/symbol", json!({"query": "x"}));
    assert!(
        unknown["error"]["message"]
            .as_str()
            .is_some_and(|m| m.contains("does not handle"))
    );

    let _ = c.request("shutdown", Value::Null);
    c.notify("exit", Value::Null);
    assert!(c.child.wait().expect("exits").success());
}

/// On a spec whose parts come from a STEP file: hover names the assembly a part comes
/// from, the assembly string its instance count, a key its meaning and units; while the
/// spec does not resolve (a half-typed target), completion still offers the parts the
/// assembly provides, and nothing but parts inside `targets: [`.
#[test]
fn step_instances_hover_and_complete_while_the_spec_is_broken() {
    let mut c = Client::initialized();
    let rel = "tests/fixtures/step/lidbox_x8.dsm";
    let clean = repo_file(rel);
    let uri = c.uri(rel);
    c.open(&uri, &clean);
    let _ = c.diagnostics();
    let hover = |c: &mut Client, needle: &str, shift: usize| -> String {
        let r = c.request(
            "textDocument/hover",
            json!({"textDocument": {"uri": uri}, "position": pos(&clean, needle, 0, shift)}),
        );
        r["result"]["contents"]["value"]
            .as_str()
            .unwrap_or("")
            .to_string()
    };
    let instance = hover(&mut c, "targets: [battery_1]", 11);
    assert!(
        instance.contains("part `battery_1`** from the STEP assembly")
            && instance.contains("lidbox_x8.step"),
        "{instance}"
    );
    // The product tree: the root assembly, the first lidbox occurrence, its battery.
    assert!(
        instance.ends_with("in the product tree: `lidbox_x8/lidbox:1/battery`"),
        "{instance}"
    );
    // Definition: the STEP file at the line of the battery's PRODUCT entity.
    let step = repo_file("tests/fixtures/step/lidbox_x8.step");
    let product_line = step
        .lines()
        .position(|l| l.contains("PRODUCT('battery'"))
        .expect("the battery's PRODUCT");
    let def = c.request(
        "textDocument/definition",
        json!({"textDocument": {"uri": uri}, "position": pos(&clean, "targets: [battery_1]", 0, 11)}),
    );
    let at = json!({"line": product_line, "character": 0});
    assert_eq!(
        def["result"],
        json!({"uri": c.uri("tests/fixtures/step/lidbox_x8.step"), "range": {"start": at, "end": at}}),
        "{def}"
    );
    let assembly = hover(&mut c, "assembly \"lidbox_x8.step\"", 12);
    assert!(assembly.contains("56 part instances"), "{assembly}");
    let key = hover(&mut c, "t_change: 15 s", 2);
    assert!(
        key.contains("property of a system") && key.contains("time (s)"),
        "{key}"
    );

    let text = clean.replacen("targets: [battery_1]", "targets: [batt]", 1);
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": uri, "version": 2}, "contentChanges": [{"text": text}]}),
    );
    let broken = c.diagnostics();
    assert_ne!(broken["diagnostics"], json!([]), "{broken}");
    let r = c.request(
        "textDocument/completion",
        json!({"textDocument": {"uri": uri}, "position": pos(&text, "targets: [batt]", 0, 14)}),
    );
    let labels: Vec<&str> = r["result"]
        .as_array()
        .expect("items")
        .iter()
        .filter_map(|i| i["label"].as_str())
        .collect();
    assert!(
        labels.contains(&"battery_1") && labels.contains(&"lid_8"),
        "{labels:?}"
    );
    assert!(
        !labels.contains(&"gripper") && !labels.contains(&"A"),
        "{labels:?}"
    );
}

/// Published diagnostics name the document version they are for; a burst of edits ends
/// with the newest version's, never an older one after a newer; editing an imported file
/// re-publishes its open importer; closing a document clears its diagnostics.
#[test]
fn diagnostics_follow_versions_importers_and_closing() {
    let mut c = Client::initialized();
    let (motor, cells) = (
        repo_file("examples/motor_one_lid.dsm"),
        repo_file("examples/cells.dsm"),
    );
    let (motor_uri, cells_uri) = (
        c.uri("examples/motor_one_lid.dsm"),
        c.uri("examples/cells.dsm"),
    );
    c.open(&motor_uri, &motor);
    let first = c.diagnostics();
    assert_eq!(first["version"], 1, "{first}");
    assert_eq!(first["diagnostics"], json!([]), "{first}");

    // Twenty keystrokes sent at once: versions published only grow and end at the last.
    for v in 10..30 {
        let text = motor.replacen("value: 1 s", &format!("value: {v} s"), 1);
        c.notify(
            "textDocument/didChange",
            json!({"textDocument": {"uri": motor_uri, "version": v}, "contentChanges": [{"text": text}]}),
        );
    }
    let mut last = 0;
    while last != 29 {
        let d = c.diagnostics();
        let v = d["version"].as_i64().expect("a version");
        assert!(v > last, "version {v} published after {last}");
        last = v;
    }

    // Break system B in the imported library: the motor, which uses it, is told.
    c.open(&cells_uri, &cells.replacen("system B {", "system B2 {", 1));
    let mut motor_broken = None;
    for _ in 0..4 {
        let d = c.diagnostics();
        if d["uri"] == json!(motor_uri) {
            motor_broken = Some(d);
            break;
        }
    }
    let motor_broken = motor_broken.expect("the importer re-published");
    assert!(
        motor_broken.to_string().contains("`B`"),
        "the unknown system is named: {motor_broken}"
    );

    c.notify(
        "textDocument/didClose",
        json!({"textDocument": {"uri": cells_uri}}),
    );
    let cleared = c.diagnostics();
    assert_eq!(cleared["uri"], json!(cells_uri), "{cleared}");
    assert_eq!(cleared["diagnostics"], json!([]), "{cleared}");
    // With the library back on disk, the motor is clean again.
    let mut motor_clean = false;
    for _ in 0..4 {
        let d = c.diagnostics();
        if d["uri"] == json!(motor_uri) {
            motor_clean = d["diagnostics"] == json!([]);
            break;
        }
    }
    assert!(motor_clean, "the importer is re-published clean");
}

/// The LSP range of the `nth` occurrence of `needle`, shifted by `shift` characters and
/// `len` characters long (names in these tests are ASCII: bytes are UTF-16 units).
fn span(text: &str, needle: &str, nth: usize, shift: usize, len: usize) -> Value {
    let start = pos(text, needle, nth, shift);
    let end = json!({"line": start["line"], "character": start["character"].as_u64().unwrap_or(0) as usize + len});
    json!({"start": start, "end": end})
}

/// A text edit replacing `len` characters at an occurrence with `new`.
fn edit(text: &str, needle: &str, nth: usize, shift: usize, len: usize, new: &str) -> Value {
    json!({"range": span(text, needle, nth, shift, len), "newText": new})
}

/// Rename across files: a system used by the open spec and declared in the imported
/// library changes in both (the library's other importers on disk use `A`, so they are
/// untouched); a tool renamed in the library changes in `tools:` but not in `motion: mill`;
/// the system `A` renamed in the library changes in its importers on disk, not open;
/// a part renamed leaves `kind: lid` alone. Refused, with the reason: a new name that is no
/// identifier, a keyword, a name taken by a declaration of the same kind, a word that is no
/// declaration's name, and a part a STEP assembly provides.
#[test]
fn rename_changes_every_occurrence_and_refuses_with_a_reason() {
    let mut c = Client::initialized();
    let (motor, cells) = (
        repo_file("examples/motor_one_lid.dsm"),
        repo_file("examples/cells.dsm"),
    );
    let (motor_uri, cells_uri) = (
        c.uri("examples/motor_one_lid.dsm"),
        c.uri("examples/cells.dsm"),
    );
    c.open(&motor_uri, &motor);
    let _ = c.diagnostics();
    let motor_doc = json!({"uri": motor_uri});

    let prep = c.request(
        "textDocument/prepareRename",
        json!({"textDocument": motor_doc, "position": pos(&motor, "system: B", 0, 8)}),
    );
    assert_eq!(
        prep["result"],
        json!({"range": span(&motor, "system: B", 0, 8, 1), "placeholder": "B"}),
        "{prep}"
    );
    let r = c.request(
        "textDocument/rename",
        json!({"textDocument": motor_doc, "position": pos(&motor, "system: B", 0, 8), "newName": "B_mill"}),
    );
    assert_eq!(
        r["result"],
        json!({"changes": {
            cells_uri.clone(): [edit(&cells, "system B {", 0, 7, 1, "B_mill")],
            motor_uri.clone(): [edit(&motor, "system: B", 0, 8, 1, "B_mill")],
        }}),
        "{r}"
    );

    // The part `lid`: its declaration only; `kind: lid` is a kind, not the part.
    let r = c.request(
        "textDocument/rename",
        json!({"textDocument": motor_doc, "position": pos(&motor, "part lid", 0, 5), "newName": "cover"}),
    );
    assert_eq!(
        r["result"],
        json!({"changes": {motor_uri.clone(): [edit(&motor, "part lid", 0, 5, 3, "cover")]}}),
        "{r}"
    );
    // A condition: its declaration and the scenarios' keys.
    let r = c.request(
        "textDocument/rename",
        json!({"textDocument": motor_doc, "position": pos(&motor, "screw3_stuck: 0.3", 0, 0), "newName": "s3"}),
    );
    let expected: Vec<Value> =
        std::iter::once(edit(&motor, "condition screw3_stuck", 0, 10, 12, "s3"))
            .chain((0..4).map(|k| edit(&motor, "screw3_stuck: ", k, 0, 12, "s3")))
            .collect();
    assert_eq!(r["result"]["changes"][&motor_uri], json!(expected), "{r}");

    // The tool `mill`, from the library: `tools:` changes, `motion: mill` does not.
    c.open(&cells_uri, &cells);
    let r = c.request(
        "textDocument/rename",
        json!({"textDocument": {"uri": cells_uri}, "position": pos(&cells, "tool mill", 0, 5), "newName": "router"}),
    );
    assert_eq!(
        r["result"],
        json!({"changes": {cells_uri.clone(): [
            edit(&cells, "tool mill", 0, 5, 4, "router"),
            edit(&cells, "screwdriver, mill]", 0, 13, 4, "router"),
        ]}}),
        "{r}"
    );

    // The system `A`, from the library: its importers on disk that use it change too,
    // though none of them is open.
    let (grinder, two_lids) = (
        repo_file("examples/angle_grinder.dsm"),
        repo_file("examples/motor_two_lids.dsm"),
    );
    let r = c.request(
        "textDocument/rename",
        json!({"textDocument": {"uri": cells_uri}, "position": pos(&cells, "system A {", 0, 7), "newName": "A1"}),
    );
    assert_eq!(
        r["result"],
        json!({"changes": {
            c.uri("examples/angle_grinder.dsm"): [edit(&grinder, "system: A", 0, 8, 1, "A1")],
            cells_uri.clone(): [edit(&cells, "system A {", 0, 7, 1, "A1")],
            c.uri("examples/motor_two_lids.dsm"): [edit(&two_lids, "system: A", 0, 8, 1, "A1")],
        }}),
        "{r}"
    );

    let refuse = |c: &mut Client, doc: &Value, position: Value, new: &str| -> (i64, String) {
        let r = c.request(
            "textDocument/rename",
            json!({"textDocument": doc, "position": position, "newName": new}),
        );
        assert!(r.get("result").is_none(), "refused: {r}");
        (
            r["error"]["code"].as_i64().unwrap_or(0),
            r["error"]["message"].as_str().unwrap_or("").to_string(),
        )
    };
    let at_screw1 = pos(&motor, "part screw1", 0, 5);
    assert_eq!(
        refuse(&mut c, &motor_doc, at_screw1.clone(), "2nd"),
        (
            -32602,
            "`2nd` is not a name: names start with a letter or `_` and go on with letters, digits and `_`".into()
        )
    );
    assert_eq!(
        refuse(&mut c, &motor_doc, at_screw1.clone(), "part").1,
        "`part` is a keyword of the language, not a name"
    );
    assert_eq!(
        refuse(&mut c, &motor_doc, at_screw1, "screw2").1,
        format!(
            "a part called `screw2` already exists (in {}/examples/motor_one_lid.dsm)",
            c.root
        )
    );
    assert_eq!(
        refuse(&mut c, &motor_doc, pos(&motor, "system: B", 0, 8), "A").1,
        format!(
            "a system called `A` already exists (in {}/examples/cells.dsm)",
            c.root
        )
    );
    let (code, message) = refuse(&mut c, &motor_doc, pos(&motor, "kind: screw", 0, 7), "bolt");
    assert_eq!(code, -32803);
    assert!(message.starts_with("nothing to rename here"), "{message}");

    let step_rel = "tests/fixtures/step/lidbox_x8.dsm";
    let step = repo_file(step_rel);
    let step_uri = c.uri(step_rel);
    c.open(&step_uri, &step);
    let prep = c.request(
        "textDocument/prepareRename",
        json!({"textDocument": {"uri": step_uri}, "position": pos(&step, "targets: [battery_1]", 0, 11)}),
    );
    assert_eq!(prep["error"]["code"], -32803, "{prep}");
    assert_eq!(
        prep["error"]["message"],
        format!(
            "`battery_1` is an instance of the STEP assembly `{}/tests/fixtures/step/lidbox_x8.step`: its name comes from the STEP file; rename the product there",
            c.root
        ),
        "{prep}"
    );
}

/// References asked in a library find its uses in the files of the workspace folder that
/// import it, open or not (here none is open); without a workspace folder, the library's
/// own folder is searched.
#[test]
fn references_in_a_library_reach_its_importers_on_disk() {
    let (cells, grinder, two_lids) = (
        repo_file("examples/cells.dsm"),
        repo_file("examples/angle_grinder.dsm"),
        repo_file("examples/motor_two_lids.dsm"),
    );
    for root in [Some("examples"), None] {
        let mut c = Client::start();
        let folders = root.map(|r| json!([{"uri": c.uri(r), "name": r}]));
        c.request(
            "initialize",
            json!({"capabilities": {}, "processId": null, "rootUri": null, "workspaceFolders": folders}),
        );
        c.notify("initialized", json!({}));
        let cells_uri = c.uri("examples/cells.dsm");
        c.open(&cells_uri, &cells);
        let _ = c.diagnostics();
        let refs = c.request(
            "textDocument/references",
            json!({"textDocument": {"uri": cells_uri}, "position": pos(&cells, "system A {", 0, 7), "context": {"includeDeclaration": true}}),
        );
        let loc = |rel: &str, text: &str, needle: &str, shift: usize| json!({"uri": c.uri(rel), "range": span(text, needle, 0, shift, 1)});
        assert_eq!(
            refs["result"],
            json!([
                loc("examples/cells.dsm", &cells, "system A {", 7),
                loc("examples/angle_grinder.dsm", &grinder, "system: A", 8),
                loc("examples/motor_two_lids.dsm", &two_lids, "system: A", 8),
            ]),
            "root {root:?}: {refs}"
        );
    }
}

/// Semantic tokens of a small document, decoded back to (line, column, text, type,
/// modifiers) through the legend the server advertised: keywords (`import`, `assembly`,
/// declarations), names by kind (a part's `kind: lid` is a word), keys, strings, numbers
/// and units, calls, comments; columns count UTF-16 units after a non-ASCII comment.
#[test]
fn semantic_tokens_classify_every_token() {
    let mut c = Client::start();
    let init = c.request(
        "initialize",
        json!({"capabilities": {}, "processId": null, "rootUri": null}),
    );
    let legend = init["result"]["capabilities"]["semanticTokensProvider"]["legend"].clone();
    c.notify("initialized", json!({}));
    let text = "import \"cells.dsm\"\nassembly \"x.step\" // ü ok\npart lid {\n  kind: lid\n  value: 12 s\n}\ntool t {\n  separates: [kind(screw), lid]\n}\nscenario s {\n  c1: 0.5\n}\ncondition c1 {\n  effect: stuck(lid)\n}\n";
    let uri = c.uri("examples/tokens_in_memory.dsm");
    c.open(&uri, text);
    let _ = c.diagnostics();
    let r = c.request(
        "textDocument/semanticTokens/full",
        json!({"textDocument": {"uri": uri}}),
    );
    let data: Vec<u64> = r["result"]["data"]
        .as_array()
        .expect("data")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    let lines: Vec<Vec<u16>> = text.lines().map(|l| l.encode_utf16().collect()).collect();
    let (mut line, mut col) = (0usize, 0usize);
    let mut shown = vec![];
    for t in data.chunks(5) {
        if t[0] > 0 {
            col = 0;
        }
        line += t[0] as usize;
        col += t[1] as usize;
        let word = String::from_utf16_lossy(&lines[line][col..col + t[2] as usize]);
        let ty = legend["tokenTypes"][t[3] as usize].as_str().unwrap_or("?");
        let decl = if t[4] == 1 { " declaration" } else { "" };
        shown.push(format!("{line}:{col} {word} {ty}{decl}"));
    }
    assert_eq!(
        shown,
        [
            "0:0 import keyword",
            "0:7 \"cells.dsm\" string",
            "1:0 assembly keyword",
            "1:9 \"x.step\" string",
            "1:18 // ü ok comment",
            "2:0 part keyword",
            "2:5 lid class declaration",
            "3:2 kind property",
            "3:8 lid enumMember",
            "4:2 value property",
            "4:9 12 number",
            "4:12 s type",
            "6:0 tool keyword",
            "6:5 t function declaration",
            "7:2 separates property",
            "7:14 kind macro",
            "7:19 screw enumMember",
            "7:27 lid class",
            "9:0 scenario keyword",
            "9:9 s enum declaration",
            "10:2 c1 event",
            "10:6 0.5 number",
            "12:0 condition keyword",
            "12:10 c1 event declaration",
            "13:2 effect property",
            "13:10 stuck macro",
            "13:16 lid class",
        ]
    );
    assert_eq!(legend["tokenModifiers"], json!(["declaration"]));
}

/// An untitled document (no file on disk) is served like a file of the workspace folder:
/// its import of `cells.dsm` and its meshes resolve there (no diagnostics), and hover,
/// definition into the library, references (under its own URI), completion, outline and
/// formatting answer. Without a workspace folder, its import is reported unresolvable,
/// saying why.
#[test]
fn untitled_documents_resolve_against_the_workspace_folder() {
    let motor = repo_file("examples/motor_one_lid.dsm");
    let mut c = Client::start();
    let examples = c.uri("examples");
    c.request(
        "initialize",
        json!({"capabilities": {}, "processId": null, "rootUri": examples}),
    );
    c.notify("initialized", json!({}));
    let uri = "untitled:Untitled-1";
    let doc = json!({"uri": uri});
    c.open(uri, &motor);
    let d = c.diagnostics();
    assert_eq!(
        (&d["uri"], &d["diagnostics"]),
        (&json!(uri), &json!([])),
        "{d}"
    );
    let hover = c.request(
        "textDocument/hover",
        json!({"textDocument": doc, "position": pos(&motor, "system: B", 0, 8)}),
    );
    let hover = hover["result"]["contents"]["value"].as_str().unwrap_or("");
    assert!(
        hover.starts_with(&format!("**system `B`** ({}/examples/cells.dsm)", c.root)),
        "{hover}"
    );
    let def = c.request(
        "textDocument/definition",
        json!({"textDocument": doc, "position": pos(&motor, "system: B", 0, 8)}),
    );
    let cells = repo_file("examples/cells.dsm");
    assert_eq!(
        def["result"],
        json!({"uri": c.uri("examples/cells.dsm"), "range": span(&cells, "system B {", 0, 7, 1)})
    );
    let refs = c.request(
        "textDocument/references",
        json!({"textDocument": doc, "position": pos(&motor, "part screw2", 0, 5), "context": {"includeDeclaration": true}}),
    );
    assert_eq!(
        refs["result"],
        json!([
            {"uri": uri, "range": span(&motor, "part screw2", 0, 5, 6)},
            {"uri": uri, "range": span(&motor, "stuck(screw2)", 0, 6, 6)},
        ])
    );
    let r = c.request(
        "textDocument/completion",
        json!({"textDocument": doc, "position": pos(&motor, "system: B", 0, 8)}),
    );
    let labels: Vec<&str> = r["result"]
        .as_array()
        .expect("items")
        .iter()
        .filter_map(|i| i["label"].as_str())
        .collect();
    assert_eq!(labels, ["A", "B"], "the systems of the imported library");
    let outline = c.request("textDocument/documentSymbol", json!({"textDocument": doc}));
    assert_eq!(outline["result"][0]["name"], "motor_one_lid", "{outline}");
    let messy = motor.replacen("value: 600 s", "value:   600 s", 1);
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": uri, "version": 2}, "contentChanges": [{"text": messy}]}),
    );
    let _ = c.diagnostics();
    let fmt = c.request(
        "textDocument/formatting",
        json!({"textDocument": doc, "options": {"tabSize": 2, "insertSpaces": true}}),
    );
    assert_eq!(fmt["result"][0]["newText"], json!(motor));
    c.notify("textDocument/didClose", json!({"textDocument": doc}));
    let cleared = c.diagnostics();
    assert_eq!(cleared["diagnostics"], json!([]), "{cleared}");

    let mut lone = Client::initialized();
    let text = "import \"cells.dsm\"\n";
    lone.open(uri, text);
    let d = lone.diagnostics();
    assert_eq!(d["uri"], json!(uri));
    assert_eq!(d["diagnostics"].as_array().map(Vec::len), Some(1), "{d}");
    assert_eq!(
        d["diagnostics"][0]["range"],
        span(text, "\"cells.dsm\"", 0, 0, 11)
    );
    assert_eq!(
        d["diagnostics"][0]["message"],
        "imports of an untitled document resolve against the workspace folder, and the editor opened none: open the folder of the files it imports, or save the document beside them"
    );
}

/// The search for importers skips hidden folders, `target/` and links to folders (a link
/// back up is no endless walk) and finds the importer in a subfolder.
#[cfg(unix)]
#[test]
fn the_importer_search_skips_hidden_build_and_linked_folders() {
    let dir = std::env::temp_dir().join(format!("dsm-lsp-scan-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let lib = "tool gripper {\n  motion: pull\n  separates: any\n}\n";
    let user = "import \"../lib.dsm\"\n\nsystem S {\n  tools: [gripper]\n}\n";
    for (rel, text) in [
        ("lib.dsm", lib),
        ("a/use.dsm", user),
        (".hidden/use.dsm", user),
        ("target/use.dsm", user),
    ] {
        let path = dir.join(rel);
        std::fs::create_dir_all(path.parent().expect("a folder")).expect("folder");
        std::fs::write(&path, text).expect("written");
    }
    std::os::unix::fs::symlink(&dir, dir.join("a/up")).expect("a link back up");
    let dir = std::fs::canonicalize(&dir).expect("canonical");
    let uri = |rel: &str| format!("file://{}/{rel}", dir.display());

    let mut c = Client::start();
    c.request(
        "initialize",
        json!({"capabilities": {}, "processId": null, "rootUri": uri("")}),
    );
    c.notify("initialized", json!({}));
    c.open(&uri("lib.dsm"), lib);
    let _ = c.diagnostics();
    let refs = c.request(
        "textDocument/references",
        json!({"textDocument": {"uri": uri("lib.dsm")}, "position": pos(lib, "gripper", 0, 0), "context": {"includeDeclaration": false}}),
    );
    assert_eq!(
        refs["result"],
        json!([{"uri": uri("a/use.dsm"), "range": span(user, "gripper]", 0, 0, 7)}]),
        "{refs}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Tool reach (`reach:`): hover on the key and on the envelope's name says what it is and
/// where it stands; completion after `reach:` offers the two envelopes as snippets; a bad
/// envelope is a diagnostic on its argument.
#[test]
fn reach_hovers_completes_and_is_diagnosed() {
    let mut c = Client::initialized();
    let rel = "tests/good/every_feature.dsm";
    let clean = repo_file(rel);
    let uri = c.uri(rel);
    c.open(&uri, &clean);
    let ok = c.diagnostics();
    assert_eq!(ok["diagnostics"], json!([]), "{ok}");
    let hover = |c: &mut Client, text: &str, needle: &str, shift: usize| -> String {
        let r = c.request(
            "textDocument/hover",
            json!({"textDocument": {"uri": uri}, "position": pos(text, needle, 0, shift)}),
        );
        r["result"]["contents"]["value"]
            .as_str()
            .unwrap_or("")
            .to_string()
    };
    let key = hover(&mut c, &clean, "reach: box(", 2);
    assert!(
        key.contains("**`reach`** (property of a tool)")
            && key.contains("cylinder(diameter, length)"),
        "{key}"
    );
    let shape = hover(&mut c, &clean, "reach: box(", 8);
    assert!(
        shape.starts_with("**`box(...)`** (`reach` of a tool)")
            && shape.contains("narrowest extent"),
        "{shape}"
    );
    let tool = hover(&mut c, &clean, "tool pliers", 6);
    assert!(
        tool.contains("reach: a box 12 x 6 mm across, 40 mm long"),
        "{tool}"
    );

    // A new envelope being typed: completion offers both, as snippets.
    let text = clean.replacen(
        "  reach: box(width: 12 mm, depth: 6 mm, length: 40 mm) // the jaws' room\n",
        "  reach: \n",
        1,
    );
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": uri, "version": 2}, "contentChanges": [{"text": text}]}),
    );
    let _ = c.diagnostics();
    let r = c.request(
        "textDocument/completion",
        json!({"textDocument": {"uri": uri}, "position": pos(&text, "  reach: \n", 0, 9)}),
    );
    let items = r["result"].as_array().expect("items");
    let labels: Vec<&str> = items.iter().filter_map(|i| i["label"].as_str()).collect();
    assert_eq!(labels, ["cylinder", "box"], "{r}");
    assert_eq!(
        items[0]["insertText"], "cylinder(diameter: $1 mm, length: $2 mm)",
        "{r}"
    );

    // A diameter of zero: an error on the argument, naming it.
    let bad = clean.replacen("width: 12 mm", "width: 0 mm", 1);
    c.notify(
        "textDocument/didChange",
        json!({"textDocument": {"uri": uri, "version": 3}, "contentChanges": [{"text": bad}]}),
    );
    let d = c.diagnostics();
    let list = d["diagnostics"].as_array().expect("diagnostics");
    assert_eq!(list.len(), 1, "{d}");
    assert_eq!(list[0]["code"], "not-positive", "{d}");
    assert!(
        list[0]["message"]
            .as_str()
            .unwrap_or("")
            .contains("`width`"),
        "{d}"
    );
    assert_eq!(
        list[0]["range"]["start"],
        pos(&bad, "width: 0 mm", 0, 7),
        "{d}"
    );
}

/// A frame announcing more bytes than the server reads is refused with the figure before
/// anything is allocated for it, and the server ends cleanly instead of aborting (frames
/// under the limit: every other test here).
#[test]
fn an_oversized_frame_is_refused_not_allocated() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_dsmc"))
        .arg("lsp")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("dsmc lsp starts");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(b"Content-Length: 99999999999999\r\n\r\n{}")
        .expect("writes");
    let out = child.wait_with_output().expect("ends");
    assert!(out.status.code().is_some(), "killed by a signal: {out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("a frame of 99999999999999 bytes; the limit is 67108864"),
        "{err}"
    );
}

/// A frame that is not a JSON-RPC message (JSON nested past the parser's limit, or no JSON
/// at all) is skipped, and the session goes on: the next request is answered.
#[test]
fn a_malformed_frame_is_skipped_and_the_session_goes_on() {
    let mut c = Client::initialized();
    for body in [
        format!("{}{}", "[".repeat(100_000), "]".repeat(100_000)),
        "not json".to_string(),
    ] {
        write!(c.stdin, "Content-Length: {}\r\n\r\n{body}", body.len()).expect("writes");
        c.stdin.flush().expect("flush");
    }
    let uri = c.uri("examples/motor_one_lid.dsm");
    c.open(&uri, &repo_file("examples/motor_one_lid.dsm"));
    let hover = c.request(
        "textDocument/hover",
        json!({"textDocument": {"uri": uri}, "position": {"line": 0, "character": 3}}),
    );
    assert!(hover.get("result").is_some(), "{hover}");
    c.request("shutdown", json!(null));
    c.notify("exit", json!(null));
    assert!(c.child.wait().expect("ends").success());
}
