//! ARCHITECTURE.md's invariants, checked (rust-analyzer's tidy tests, in small):
//! - the front end and the runtime link no geometry stack;
//! - no module of a crate imports, directly or through others, a module that imports it;
//! - the crate map in ARCHITECTURE.md is the workspace.

use crate::common;

use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Crates whose presence means the geometry stack is linked.
fn is_geometry_stack(name: &str) -> bool {
    matches!(name, "parry3d" | "nalgebra" | "ruststep") || name.starts_with("truck-")
}

/// `cargo metadata` for this machine's platform (other platforms' crates are never
/// downloaded), run once per test binary.
fn metadata() -> &'static Value {
    static META: std::sync::OnceLock<Value> = std::sync::OnceLock::new();
    META.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let rustc = std::process::Command::new("rustc")
            .arg("-vV")
            .output()
            .expect("rustc -vV runs");
        let host = String::from_utf8_lossy(&rustc.stdout)
            .lines()
            .find_map(|l| l.strip_prefix("host: ").map(str::to_string))
            .expect("rustc names its host");
        let out = std::process::Command::new(cargo)
            .args(["metadata", "--format-version", "1", "--locked"])
            .args(["--filter-platform", &host])
            .current_dir(common::root())
            .output()
            .expect("cargo metadata runs");
        assert!(
            out.status.success(),
            "cargo metadata failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON")
    })
}

/// Package names by package id.
fn names(meta: &Value) -> BTreeMap<String, String> {
    meta["packages"]
        .as_array()
        .expect("packages")
        .iter()
        .map(|p| {
            (
                p["id"].as_str().unwrap_or_default().to_string(),
                p["name"].as_str().unwrap_or_default().to_string(),
            )
        })
        .collect()
}

/// Every package `root` links in a normal build (dev- and build-dependencies excluded).
fn normal_closure(meta: &Value, root: &str) -> BTreeSet<String> {
    let names = names(meta);
    let nodes: BTreeMap<&str, &Value> = meta["resolve"]["nodes"]
        .as_array()
        .expect("resolve nodes")
        .iter()
        .map(|n| (n["id"].as_str().unwrap_or_default(), n))
        .collect();
    let start = names
        .iter()
        .find(|(_, n)| n.as_str() == root)
        .map(|(id, _)| id.clone())
        .unwrap_or_else(|| panic!("no package {root} in the workspace"));
    let (mut seen, mut todo) = (BTreeSet::new(), vec![start]);
    while let Some(id) = todo.pop() {
        if !seen.insert(id.clone()) {
            continue;
        }
        for dep in nodes[id.as_str()]["deps"].as_array().into_iter().flatten() {
            let normal = dep["dep_kinds"]
                .as_array()
                .into_iter()
                .flatten()
                .any(|k| k["kind"].is_null());
            if normal {
                todo.push(dep["pkg"].as_str().unwrap_or_default().to_string());
            }
        }
    }
    seen.iter().map(|id| names[id].clone()).collect()
}

#[test]
fn the_front_end_and_the_runtime_link_no_geometry_stack() {
    let meta = metadata();
    for krate in ["dsm-grammar", "dsm-frontend", "dsm-runtime"] {
        let geometry: Vec<String> = normal_closure(meta, krate)
            .into_iter()
            .filter(|n| is_geometry_stack(n))
            .collect();
        assert!(
            geometry.is_empty(),
            "{krate} links the geometry stack through {geometry:?}"
        );
    }
    // The check can fail: the geometry crate does link it.
    assert!(normal_closure(meta, "dsm-geometry").contains("parry3d"));
}

/// The workspace's members: package name -> folder relative to the root.
fn members(meta: &Value) -> BTreeMap<String, String> {
    let root = std::fs::canonicalize(common::root()).expect("root");
    let ids: BTreeSet<&str> = meta["workspace_members"]
        .as_array()
        .expect("members")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    meta["packages"]
        .as_array()
        .expect("packages")
        .iter()
        .filter(|p| ids.contains(p["id"].as_str().unwrap_or_default()))
        .map(|p| {
            let manifest = PathBuf::from(p["manifest_path"].as_str().unwrap_or_default());
            let dir = manifest.parent().expect("a folder");
            let rel = dir.strip_prefix(&root).unwrap_or(dir);
            (
                p["name"].as_str().unwrap_or_default().to_string(),
                rel.to_string_lossy().replace('\\', "/"),
            )
        })
        .collect()
}

#[test]
fn the_crate_map_in_architecture_md_is_the_workspace() {
    let doc =
        std::fs::read_to_string(common::root().join("ARCHITECTURE.md")).expect("ARCHITECTURE.md");
    // Rows of the crate table: | `folder/` | `package` | job |
    let documented: BTreeMap<String, String> = doc
        .lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            let folder = cells.get(1)?.strip_prefix('`')?.strip_suffix("/`")?;
            let package = cells.get(2)?.strip_prefix('`')?.strip_suffix('`')?;
            Some((package.to_string(), folder.to_string()))
        })
        .collect();
    assert_eq!(documented, members(metadata()));
}

/// A crate's modules, by path (`solve::exact`), with the file that holds each.
fn modules(src: &Path) -> BTreeMap<String, PathBuf> {
    let mut out = BTreeMap::new();
    let mut todo = vec![src.to_path_buf()];
    while let Some(dir) = todo.pop() {
        for entry in std::fs::read_dir(&dir).expect("a source folder").flatten() {
            let path = entry.path();
            if path.is_dir() {
                todo.push(path);
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let rel = path.strip_prefix(src).expect("inside src");
            let mut parts: Vec<String> = rel
                .with_extension("")
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect();
            if matches!(
                parts.last().map(String::as_str),
                Some("mod" | "lib" | "main")
            ) {
                parts.pop();
            }
            if rel.starts_with("bin") {
                continue;
            }
            out.insert(parts.join("::"), path);
        }
    }
    out
}

/// The code of a file without its comments and its trailing `#[cfg(test)]` module (whose
/// `super::` is the file itself, and whose imports are not the module's).
fn code(text: &str) -> String {
    let text = text.split("#[cfg(test)]").next().unwrap_or_default();
    text.lines()
        .map(|l| l.split("//").next().unwrap_or_default())
        .collect::<Vec<_>>()
        .join("\n")
}

/// The module paths a file's code names: `crate::a::b`, `super::c`, and `use crate::{..}`
/// groups expanded one level.
fn referenced_paths(module: &str, code: &str) -> Vec<Vec<String>> {
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    let parent: Vec<String> = {
        let mut p: Vec<String> = module
            .split("::")
            .filter(|s| !s.is_empty())
            .map(String::from)
            .collect();
        p.pop();
        p
    };
    let mut out = vec![];
    // `use child::x` and `self::child::x` name a child module relative to this one.
    let here: Vec<String> = module
        .split("::")
        .filter(|s| !s.is_empty())
        .map(String::from)
        .collect();
    for stmt in code.split("use ").skip(1) {
        let first: String = stmt.chars().take_while(|&c| ident(c)).collect();
        if !first.is_empty() && !matches!(first.as_str(), "crate" | "super" | "self" | "std") {
            out.push(here.iter().cloned().chain([first]).collect());
        }
    }
    for (prefix, base) in [
        ("crate::", vec![]),
        ("super::", parent),
        ("self::", here.clone()),
    ] {
        let mut rest = code;
        while let Some(at) = rest.find(prefix) {
            let before = rest[..at].chars().next_back();
            rest = &rest[at + prefix.len()..];
            if before.is_some_and(|c| ident(c) || c == ':') {
                continue;
            }
            if let Some(group) = rest.strip_prefix('{') {
                let end = group.find('}').unwrap_or(group.len());
                for item in group[..end].split(',') {
                    let segs: Vec<String> = item
                        .trim()
                        .split("::")
                        .map(|s| s.trim().to_string())
                        .take_while(|s| !s.is_empty() && s.chars().all(ident))
                        .collect();
                    out.push(base.iter().cloned().chain(segs).collect());
                }
                continue;
            }
            let segs: Vec<String> = rest
                .split("::")
                .map(|s| s.chars().take_while(|&c| ident(c)).collect::<String>())
                .scan(true, |go, s| {
                    let keep = *go && !s.is_empty();
                    *go = keep && rest.contains(&format!("{s}::"));
                    keep.then_some(s)
                })
                .collect();
            out.push(base.iter().cloned().chain(segs).collect());
        }
    }
    out
}

/// Module -> the modules it imports (the longest known module prefix of each path).
fn import_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mods = modules(src);
    let mut graph = BTreeMap::new();
    for (module, file) in &mods {
        let text = std::fs::read_to_string(file).expect("a source file");
        let mut deps = BTreeSet::new();
        for path in referenced_paths(module, &code(&text)) {
            let target = (0..=path.len())
                .rev()
                .map(|k| path[..k].join("::"))
                .find(|p| mods.contains_key(p));
            // Declaring a child (`pub mod x;`) is structure, not an import; using its
            // items (`pub use x::Y`) is, and so is a child reaching up into its parent.
            if let Some(t) = target.filter(|t| t != module) {
                deps.insert(t);
            }
        }
        graph.insert(module.clone(), deps);
    }
    graph
}

/// A circle of imports, if any, as the modules along it.
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        m: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(m.to_string(), 1);
        stack.push(m.to_string());
        for d in graph.get(m).into_iter().flatten() {
            match state.get(d.as_str()).copied().unwrap_or(0) {
                1 => {
                    let at = stack.iter().position(|s| s == d).unwrap_or(0);
                    let mut c = stack[at..].to_vec();
                    c.push(d.clone());
                    return Some(c);
                }
                0 => {
                    if let Some(c) = visit(d, graph, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(m.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for m in graph.keys() {
        if state.get(m.as_str()).copied().unwrap_or(0) == 0
            && let Some(c) = visit(m, graph, &mut state, &mut vec![])
        {
            return Some(c);
        }
    }
    None
}

#[test]
fn no_module_imports_a_module_that_imports_it() {
    let meta = metadata();
    for (name, dir) in members(meta) {
        let src = common::root().join(&dir).join("src");
        if !src.is_dir() {
            continue;
        }
        let graph = import_graph(&src);
        if std::env::var_os("DSM_TIDY_PRINT").is_some() {
            eprintln!("{name}: {graph:#?}");
        }
        if let Some(cycle) = find_cycle(&graph) {
            panic!(
                "{name}: modules import each other in a circle: {}",
                cycle
                    .iter()
                    .map(|m| if m.is_empty() {
                        "(crate root)"
                    } else {
                        m.as_str()
                    })
                    .collect::<Vec<_>>()
                    .join(" -> ")
            );
        }
    }
}

#[test]
fn the_circle_check_finds_circles() {
    // The check itself can fail: a two-module circle and a child reaching into its parent.
    let dir = std::env::temp_dir().join(format!("dsm-tidy-{}", std::process::id()));
    let src = dir.join("src");
    std::fs::create_dir_all(src.join("solve")).expect("temp dir");
    std::fs::write(
        src.join("lib.rs"),
        "pub mod a;\npub mod b;\npub mod solve;\n",
    )
    .expect("write");
    std::fs::write(src.join("a.rs"), "use crate::b::f;\n").expect("write");
    std::fs::write(src.join("b.rs"), "pub fn f() { crate::a::g() }\n").expect("write");
    std::fs::write(src.join("solve/mod.rs"), "pub mod x;\npub use x::Y;\n").expect("write");
    std::fs::write(
        src.join("solve/x.rs"),
        "use super::Z;\n// crate::a::never\n",
    )
    .expect("write");
    let graph = import_graph(&src);
    assert_eq!(graph["a"], BTreeSet::from(["b".to_string()]));
    assert_eq!(graph["solve::x"], BTreeSet::from(["solve".to_string()]));
    assert_eq!(graph["solve"], BTreeSet::from(["solve::x".to_string()]));
    let cycle = find_cycle(&graph).expect("a circle");
    assert_eq!(cycle.first(), cycle.last());
    std::fs::remove_dir_all(&dir).ok();
}
