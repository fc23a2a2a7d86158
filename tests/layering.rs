//! The module graph follows the data flow: each core module imports only from the
//! modules listed before it in `LAYERS` (lowest first), so there are no cycles and nothing
//! imports upward (`world` never reads `mpc`; nothing in the core reads `rollout`, `task`
//! or the binding). Checked on the source text: every `crate::<module>` and every
//! `super::` path that climbs to the crate root, outside comments.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Top-level modules in layer order; modules on one line of this list are peers that must
/// not import each other.
const LAYERS: &[&[&str]] = &[
    &["geometry", "rng", "linalg", "interrupt", "prefetch"],
    &["dynamics"],
    &["config"],
    &["safety"],
    &["world"],
    // the one-step safety filter, which the DNMPC's `shield` applies to its inputs
    &["cbf"],
    &["mpc"],
    &["rollout", "task"],
    &["python"],
];

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The module path of a file under src/ (`src/world/plant.rs` → [world, plant]).
fn module_path(rel: &Path) -> Vec<String> {
    let mut parts: Vec<String> = rel.iter().map(|c| c.to_string_lossy().into_owned()).collect();
    let last = parts.pop().unwrap();
    let stem = last.trim_end_matches(".rs");
    if stem != "mod" && stem != "lib" {
        parts.push(stem.to_string());
    }
    parts
}

fn ident_at(s: &str) -> String {
    s.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect()
}

/// Top-level modules a line of code names.
fn referenced(code: &str, own: &[String]) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (i, _) in code.match_indices("crate::") {
        let before = code[..i].chars().last();
        if before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_') {
            continue;
        }
        out.insert(ident_at(&code[i + 7..]));
    }
    for (i, _) in code.match_indices("super::") {
        let before = code[..i].chars().last();
        if before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        let mut rest = &code[i..];
        let mut depth = 0;
        while let Some(r) = rest.strip_prefix("super::") {
            depth += 1;
            rest = r;
        }
        // `super::` from a file at module depth d climbs to depth d − depth.
        if depth == own.len() {
            out.insert(ident_at(rest));
        } else if depth < own.len() && own.len() - depth == 1 {
            out.insert(own[0].clone());
        }
    }
    out.retain(|m| !m.is_empty());
    out
}

fn code_part(line: &str) -> &str {
    match line.find("//") {
        Some(i) => &line[..i],
        None => line,
    }
}

#[test]
fn modules_import_only_from_lower_layers() {
    let src = Path::new("src");
    let mut files = Vec::new();
    rust_files(src, &mut files);
    files.sort();
    let mut problems = Vec::new();
    let mut checked = 0;
    for file in &files {
        let rel = file.strip_prefix(src).unwrap();
        let own = module_path(rel);
        let Some(top) = own.first() else { continue };
        let Some(own_layer) = layer_of(top) else {
            continue; // bin/ is a client of the library
        };
        let text = std::fs::read_to_string(file).unwrap();
        for (n, line) in text.lines().enumerate() {
            for m in referenced(code_part(line), &own) {
                if &m == top {
                    continue;
                }
                checked += 1;
                match layer_of(&m) {
                    Some(l) if l < own_layer => {}
                    Some(_) => problems.push(format!("{}:{}: `{top}` imports `{m}`", file.display(), n + 1)),
                    None => {}
                }
            }
        }
    }
    assert!(checked > 100, "only {checked} cross-module references found: the scan is broken");
    assert!(problems.is_empty(), "imports against the layer order:\n{}", problems.join("\n"));
}

#[test]
fn every_top_level_module_has_a_layer() {
    let lib = std::fs::read_to_string("src/lib.rs").unwrap();
    for line in lib.lines() {
        let code = code_part(line).trim();
        if let Some(rest) = code.strip_prefix("pub mod ").or_else(|| code.strip_prefix("mod ")) {
            let name = rest.trim_end_matches(';').trim();
            assert!(layer_of(name).is_some(), "src/lib.rs declares `{name}`, which LAYERS does not place");
        }
    }
}

#[test]
fn the_scan_sees_crate_and_super_paths() {
    let plant = vec!["world".to_string(), "plant".to_string()];
    let world = vec!["world".to_string()];
    let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<BTreeSet<_>>();
    assert_eq!(referenced("use crate::mpc::ControllerConfig;", &plant), names(&["mpc"]));
    assert_eq!(referenced("let v = crate::geometry::dist(a, b);", &plant), names(&["geometry"]));
    assert_eq!(referenced("use super::super::task::Task;", &plant), names(&["task"]));
    assert_eq!(referenced("use super::contacts::CONTACT_DISTANCE;", &plant), names(&["world"]));
    assert_eq!(referenced("use super::config::Scenario;", &world), names(&["config"]));
    assert_eq!(referenced("notcrate::mpc", &world), names(&[]));
    assert_eq!(code_part("let x = 1; // crate::mpc"), "let x = 1; ");
}
