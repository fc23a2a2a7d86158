//! Every entry point of the Python binding runs its body through `guard::call` under its
//! own Python name, so that a panic anywhere in it becomes `InternalError` (and the test
//! hook `_debug_panic_next` can reach it). Checked on the source text of src/python/:
//! each `fn` of a `#[pymethods]` block and each `#[pyfunction]` must open its body with
//! `call(py, "<Class>.<name>"` (or `"<function>"`), and every `#[pyclass]` is `frozen`
//! (its state sits behind `guard::Shared`, so concurrent use is a typed error).

use std::path::Path;

/// (file, line, fn name, body text) of each fn in `text` after a marker line.
fn functions(text: &str) -> Vec<(usize, String, String)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (n, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        let Some(rest) = t.strip_prefix("fn ").or_else(|| t.strip_prefix("pub fn ")) else { continue };
        let name: String = rest.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
        // The body: from the line that ends the signature with `{` on, a few lines.
        let mut k = n;
        while k < lines.len() && !lines[k].trim_end().ends_with('{') {
            k += 1;
        }
        let body = lines[k + 1..(k + 4).min(lines.len())].join("\n");
        out.push((n + 1, name, body));
    }
    out
}

/// The Python name of a `#[pyclass(name = "X", ...)]` or `#[pyfunction]` `#[pyo3(name = "x")]`.
fn quoted_name(attr: &str) -> Option<String> {
    let i = attr.find("name = \"")? + 8;
    Some(attr[i..].chars().take_while(|&c| c != '"').collect())
}

#[test]
fn every_binding_entry_point_is_guarded_under_its_python_name() {
    let mut problems = Vec::new();
    let mut checked = 0;
    let dir = Path::new("src/python");
    let mut files: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    let mut classes = std::collections::BTreeMap::new();
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        for (n, l) in lines.iter().enumerate() {
            if l.starts_with("#[pyclass(") {
                let py = quoted_name(l).expect("pyclass with a name");
                if !l.contains("frozen") {
                    problems.push(format!("{}:{}: pyclass {py} is not frozen", file.display(), n + 1));
                }
                let rust = lines[n + 1..]
                    .iter()
                    .find_map(|x| x.strip_prefix("pub struct ").or_else(|| x.strip_prefix("pub(crate) struct ")))
                    .map(|x| x.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect::<String>())
                    .unwrap();
                classes.insert(rust, py);
            }
        }
    }
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        let mut n = 0;
        while n < lines.len() {
            let l = lines[n];
            if l.starts_with("#[pymethods]") {
                let rust = lines[n + 1].trim_start_matches("impl ").trim_end_matches(" {").trim();
                let class = classes.get(rust).cloned().unwrap_or_else(|| panic!("unknown class {rust}"));
                let end = (n + 1..lines.len()).find(|&k| lines[k] == "}").unwrap();
                let block = lines[n + 1..end].join("\n");
                for (ln, name, body) in functions(&block) {
                    checked += 1;
                    let py_name = if name == "new" { "__init__".to_string() } else { name.clone() };
                    let want = format!("call(py, \"{class}.{py_name}\"");
                    if !body.contains(&want) {
                        problems.push(format!(
                            "{}:{}: {class}.{py_name} does not open with {want}",
                            file.display(),
                            n + 1 + ln
                        ));
                    }
                }
                n = end;
            } else if l.starts_with("#[pyfunction]") {
                let mut k = n + 1;
                let mut py_name = None;
                while lines[k].starts_with("#[") {
                    if let Some(q) = quoted_name(lines[k]) {
                        py_name = Some(q);
                    }
                    k += 1;
                }
                let f = functions(&lines[k..].join("\n"));
                let (_, name, body) = &f[0];
                let py_name = py_name.unwrap_or_else(|| name.clone());
                checked += 1;
                // The test hook itself must not panic on purpose.
                if py_name != "_debug_panic_next" && !body.contains(&format!("call(py, \"{py_name}\"")) {
                    problems.push(format!(
                        "{}:{}: {py_name} does not open with call(py, \"{py_name}\"",
                        file.display(),
                        k + 1
                    ));
                }
            }
            n += 1;
        }
    }
    assert!(checked > 80, "only {checked} entry points found: the scan is broken");
    assert!(problems.is_empty(), "unguarded entry points:\n{}", problems.join("\n"));
}
