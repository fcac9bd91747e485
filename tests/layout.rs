//! The house's layout rules, read from the source itself (README, "How the code is laid
//! out"): the shared vocabulary at the bottom, one composition root, no import cycles
//! between the files of a module, and a spec that every citation in the code can open.

// A test states what it expects with `expect`: its failure is the test's report (the crate forbids
// them outside tests, Cargo.toml `[lints]`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn src_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("read src") {
        let path = entry.expect("entry").path();
        if path.is_dir() {
            src_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// (path relative to src/, text) of every source file.
fn sources() -> Vec<(String, String)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    src_files(&root, &mut files);
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let rel = p.strip_prefix(&root).expect("under src").to_string_lossy().replace('\\', "/");
            (rel, std::fs::read_to_string(&p).expect("read"))
        })
        .collect()
}

/// The code of a file without its `#[cfg(test)]` module and without comments.
fn code(text: &str) -> String {
    let body = match text.find("#[cfg(test)]\nmod tests") {
        Some(i) => &text[..i],
        None => text,
    };
    body.lines()
        .map(|l| match l.find("//") {
            Some(i) => &l[..i],
            None => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// The top-level module a file belongs to (`engine/pacer.rs` → `engine`, `cli.rs` → `cli`).
fn module_of(rel: &str) -> &str {
    rel.split('/').next().map(|m| m.trim_end_matches(".rs")).unwrap_or(rel)
}

#[test]
fn the_control_path_never_imports_the_recorder_or_the_console() {
    let mut offences = Vec::new();
    for (rel, text) in sources() {
        let code = code(&text);
        let m = module_of(&rel);
        if m == "record" && code.contains("crate::engine") {
            offences.push(format!("{rel} imports crate::engine"));
        }
        if ["control", "model", "plant", "engine", "vocab", "backend", "sim", "estimator", "clock"].contains(&m) {
            for banned in ["crate::record", "crate::tui", "crate::live", "crate::identify"] {
                if code.contains(banned) {
                    offences.push(format!("{rel} imports {banned}"));
                }
            }
        }
        // The live view is read-only (README, "Watching a session live"): it holds no way to
        // the engine's intents, nor to the session that owns the engine's handle.
        if m == "live" {
            for banned in ["crate::engine", "crate::session", "crate::tui"] {
                if code.contains(banned) {
                    offences.push(format!("{rel} (the read-only live view) imports {banned}"));
                }
            }
        }
        if m == "vocab" {
            for banned in
                ["crate::engine", "crate::backend", "crate::bridge", "crate::sim", "crate::session", "crate::rig"]
            {
                if code.contains(banned) {
                    offences.push(format!("{rel} (the bottom of the house) imports {banned}"));
                }
            }
        }
    }
    assert!(offences.is_empty(), "layering broken:\n{}", offences.join("\n"));
}

/// The rooms in the README's order, bottom to top ("The rooms, bottom to top": the
/// `    src/<room>` lines of its list).
fn readme_rooms() -> Vec<String> {
    let readme = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).expect("README");
    let list = readme.split("The rooms, bottom to top").nth(1).expect("the README lists the rooms");
    list.lines()
        .skip(1)
        .take_while(|l| !l.starts_with("    rigs/"))
        .filter_map(|l| l.strip_prefix("    src/"))
        .map(|l| l.split(['/', ' ', '.']).next().unwrap_or_default().to_string())
        .filter(|r| !r.is_empty())
        .collect()
}

/// The top-level modules `code` names through `crate::` (`crate::rig::…`, `crate::{a, b}`).
fn crate_imports(code: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let inner = group.split('}').next().unwrap_or_default();
            for item in inner.split(',') {
                let name: String = item.trim().chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                out.insert(name);
            }
        } else {
            out.insert(rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect());
        }
    }
    out
}

#[test]
fn no_room_imports_one_above_it_in_the_readmes_order() {
    let rooms = readme_rooms();
    assert!(rooms.len() >= 18 && rooms[0] == "model" && rooms.last().map(String::as_str) == Some("tui"), "{rooms:?}");
    let rank = |m: &str| rooms.iter().position(|r| r == m);
    assert_eq!(
        crate_imports("use crate::{rig::Rig, plant};\ncrate::tui::x"),
        ["plant", "rig", "tui"].map(String::from).into()
    );
    let mut up = Vec::new();
    for (rel, text) in sources() {
        let m = module_of(&rel);
        let Some(own) = rank(m) else { continue };
        for other in crate_imports(&code(&text)) {
            if rank(&other).is_some_and(|r| r > own) {
                up.push(format!("src/{rel} ({m}) imports crate::{other}, which the README lists after it"));
            }
        }
    }
    assert!(up.is_empty(), "imports against the README's order:\n{}", up.join("\n"));
}

#[test]
fn one_place_builds_an_engine() {
    let sites: Vec<String> =
        sources().into_iter().filter(|(_, text)| code(text).contains("Engine::new(")).map(|(rel, _)| rel).collect();
    assert_eq!(sites, vec!["session.rs".to_string()], "Engine::new is called outside the composition root");
}

/// Sibling files a file of module `dir` imports (`use super::x`, `crate::dir::x`).
fn sibling_imports(dir: &str, code: &str, siblings: &BTreeSet<String>) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for prefix in ["super::".to_string(), format!("crate::{dir}::")] {
        let mut rest = code;
        while let Some(i) = rest.find(&prefix) {
            rest = &rest[i + prefix.len()..];
            let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            if siblings.contains(&name) {
                out.insert(name);
            }
        }
    }
    out
}

#[test]
fn no_import_cycle_between_the_files_of_a_module() {
    // Files of one folder (module `dir`), by their stem; `mod.rs` is the folder itself and
    // may re-export its children, so it takes no part.
    let mut by_dir: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    for (rel, text) in sources() {
        let parts: Vec<&str> = rel.split('/').collect();
        if parts.len() < 2 {
            continue;
        }
        let dir = parts[..parts.len() - 1].join("/");
        let stem = parts[parts.len() - 1].trim_end_matches(".rs").to_string();
        if stem != "mod" {
            by_dir.entry(dir).or_default().insert(stem, code(&text));
        }
    }
    let mut cycles = Vec::new();
    for (dir, files) in &by_dir {
        let names: BTreeSet<String> = files.keys().cloned().collect();
        let module = dir.replace('/', "::");
        let edges: BTreeMap<&String, BTreeSet<String>> = files
            .iter()
            .map(|(f, c)| (f, sibling_imports(&module, c, &names).into_iter().filter(|g| g != f).collect()))
            .collect();
        // Depth-first search for a back edge.
        fn visit<'a>(
            n: &'a String,
            edges: &'a BTreeMap<&'a String, BTreeSet<String>>,
            state: &mut BTreeMap<&'a String, u8>,
            path: &mut Vec<&'a String>,
        ) -> Option<String> {
            state.insert(n, 1);
            path.push(n);
            for m in edges.get(n).into_iter().flatten() {
                let Some((key, _)) = edges.get_key_value(m) else { continue };
                match state.get(key) {
                    Some(1) => {
                        let names: Vec<&str> = path.iter().map(|s| s.as_str()).collect();
                        return Some(format!("{} → {m}", names.join(" → ")));
                    }
                    Some(_) => {}
                    None => {
                        if let Some(c) = visit(key, edges, state, path) {
                            return Some(c);
                        }
                    }
                }
            }
            path.pop();
            state.insert(n, 2);
            None
        }
        let mut state = BTreeMap::new();
        for n in edges.keys() {
            if !state.contains_key(n)
                && let Some(c) = visit(n, &edges, &mut state, &mut Vec::new())
            {
                // One cycle per folder is enough to name (the search stops at it).
                cycles.push(format!("src/{dir}: {c}"));
                break;
            }
        }
    }
    assert!(cycles.is_empty(), "import cycles:\n{}", cycles.join("\n"));
}

#[test]
fn every_spec_citation_points_at_a_section_of_the_repositorys_spec() {
    let spec = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/control/spec.md"))
        .expect("src/control/spec.md is the project's spec");
    let sections: BTreeSet<u32> = spec
        .lines()
        .filter_map(|l| l.strip_prefix("## "))
        .filter_map(|h| h.split('.').next()?.trim().parse().ok())
        .collect();
    assert!((1..=10).all(|n| sections.contains(&n)), "spec sections 1–10, found {sections:?}");
    let mut bad = Vec::new();
    let mut cited = 0;
    for (rel, text) in sources() {
        // The shared document's old name, spelt so that this file does not contain it.
        if text.contains(concat!("control", "-spec")) {
            bad.push(format!("{rel} cites the shared control spec, which is not in the repository"));
        }
        let mut rest = text.as_str();
        while let Some(i) = rest.find("spec §") {
            rest = &rest[i + "spec §".len()..];
            let n: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
            cited += 1;
            match n.parse::<u32>() {
                Ok(n) if sections.contains(&n) => {}
                _ => bad.push(format!("{rel}: `spec §{n}` is not a section of src/control/spec.md")),
            }
        }
    }
    assert!(cited > 20, "the code cites its spec ({cited} citations found)");
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn files_stay_small_enough_to_read() {
    // ~600 lines is the house's limit; a file above it must be one concern, and none may
    // grow past 800 without being split.
    let big: Vec<String> = sources()
        .into_iter()
        .map(|(rel, text)| (rel, code(&text).lines().count()))
        .filter(|(_, n)| *n > 800)
        .map(|(rel, n)| format!("{rel}: {n} lines"))
        .collect();
    assert!(big.is_empty(), "split these: {big:?}");
}

/// `(name, first line, lines)` of every function in `code` (comments and the test module
/// already stripped): from its `fn` line to the first line after it that closes its
/// indentation with `}`. Bodies are rustfmt-formatted, so the closing brace of a function
/// indented `n` is the first later line that is exactly `n` spaces and `}`.
fn functions(code: &str) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = code.lines().collect();
    let mut out = Vec::new();
    for (i, l) in lines.iter().enumerate() {
        let indent = l.len() - l.trim_start().len();
        let head = l.trim_start();
        let head = head.strip_prefix("pub(crate) ").or_else(|| head.strip_prefix("pub(super) ")).unwrap_or(head);
        let head = head.strip_prefix("pub ").unwrap_or(head);
        let head = head.strip_prefix("const ").unwrap_or(head);
        let Some(rest) = head.strip_prefix("fn ") else { continue };
        let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        // A declaration without a body (a trait's) ends on its own line.
        if l.trim_end().ends_with(';') {
            continue;
        }
        let close = format!("{}}}", " ".repeat(indent));
        if let Some(end) = lines[i + 1..].iter().position(|m| *m == close) {
            out.push((name, i + 1, end + 2));
        }
    }
    out
}

#[test]
fn functions_read_as_outlines() {
    // Issue 22: a function over 120 lines holds every stage inline; the house names its stages
    // (as the spec's sections are named) and calls them.
    let probe = functions("fn a() {\n    x;\n}\n    pub fn b(\n        y: u8,\n    ) {\n    }\n");
    assert_eq!(probe, vec![("a".into(), 1, 3), ("b".into(), 4, 4)], "the scanner itself");
    let all: Vec<(String, String, usize, usize)> = sources()
        .into_iter()
        .flat_map(|(rel, text)| functions(&code(&text)).into_iter().map(move |(f, l, n)| (rel.clone(), f, l, n)))
        .collect();
    assert!(all.len() > 500, "the scanner found only {} functions", all.len());
    let long: Vec<String> = all
        .iter()
        .filter(|(_, _, _, n)| *n > 120)
        .map(|(rel, name, line, n)| format!("src/{rel}:{line} fn {name}: {n} lines"))
        .collect();
    assert!(long.is_empty(), "split these into named stages:\n{}", long.join("\n"));
}
