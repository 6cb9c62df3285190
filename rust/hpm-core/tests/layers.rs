//! The crate's floors hold: no `use` (or inline `crate::`/`super::` path) in
//! `rust/hpm-core/src` runs from a lower floor up to a higher one, no two files import
//! each other in a circle, no module has a second name, and no source file in `rust/`
//! is longer than a reader can hold. The Python package has the same check
//! (`tests/test_package.py`).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The floors, lowest first; a module may import from its own floor and those below.
const FLOORS: &[&[&str]] = &[
    &["math", "error"],
    &["diagnostics", "state", "domain", "kernel"],
    &["geometry"],
    &["linalg"],
    &["system"],
    &["constraint"],
    &["integrate"],
    &["front"],
    &["scenes"],
    // The crate root only re-exports.
    &["lib"],
];

fn floor(top: &str) -> usize {
    FLOORS
        .iter()
        .position(|f| f.contains(&top))
        .unwrap_or_else(|| panic!("module `{top}` is on no floor: add it to FLOORS"))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The module path of a source file: `system/fluid/mod.rs` → `[system, fluid]`.
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap();
    let mut parts: Vec<String> = rel
        .iter()
        .map(|s| s.to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().unwrap();
    let stem = last.trim_end_matches(".rs");
    if stem != "mod" && stem != "lib" {
        parts.push(stem.to_string());
    }
    parts
}

/// Code without comments (line comments, doc comments) and string literals.
fn code_lines(text: &str) -> Vec<String> {
    text.lines()
        .map(|l| {
            let l = l.split("//").next().unwrap_or("");
            let mut out = String::new();
            let mut in_str = false;
            for c in l.chars() {
                if c == '"' {
                    in_str = !in_str;
                } else if !in_str {
                    out.push(c);
                }
            }
            out
        })
        .collect()
}

/// Every `crate::…` or `super::…` path of the code, with `{a, b}` groups of a `use`
/// expanded one level, as module paths (segments).
fn paths(code: &[String], module: &[String]) -> Vec<Vec<String>> {
    let joined = code.join("\n");
    let mut found = Vec::new();
    for start in ["crate::", "super::"] {
        let mut from = 0;
        while let Some(i) = joined[from..].find(start) {
            let at = from + i;
            from = at + start.len();
            let prev = joined[..at].chars().last().unwrap_or(' ');
            if prev.is_alphanumeric() || prev == '_' || prev == ':' && start == "super::" {
                continue;
            }
            let rest = &joined[at..];
            let end = rest
                .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .unwrap_or(rest.len());
            let path: Vec<String> = rest[..end]
                .split("::")
                .filter(|s| !s.is_empty())
                .map(String::from)
                .collect();
            let mut groups = vec![Vec::new()];
            if rest[end..].starts_with('{') {
                let close = rest[end..].find('}').unwrap_or(rest.len() - end);
                groups = rest[end + 1..end + close]
                    .split(',')
                    .map(|s| s.trim().split("::").next().unwrap_or("").to_string())
                    .filter(|s| !s.is_empty() && s != "self")
                    .map(|s| vec![s])
                    .collect();
                groups.push(Vec::new());
            }
            for g in groups {
                let mut p: Vec<String> = Vec::new();
                let mut segs = path.iter().chain(g.iter());
                match segs.next().map(String::as_str) {
                    Some("crate") => {}
                    Some("super") => {
                        // `super` of `a/b.rs` is `a`; of `a/b/mod.rs` also `a`.
                        p.extend_from_slice(&module[..module.len().saturating_sub(1)]);
                    }
                    _ => continue,
                }
                for s in segs {
                    if s == "super" {
                        p.pop();
                    } else {
                        p.push(s.clone());
                    }
                }
                found.push(p);
            }
        }
    }
    found
}

struct Crate {
    /// Module path → file.
    files: BTreeMap<Vec<String>, PathBuf>,
    /// File module → the file modules it imports from.
    edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
}

fn read_crate() -> Crate {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut list = Vec::new();
    rust_files(&src, &mut list);
    let files: BTreeMap<Vec<String>, PathBuf> = list
        .iter()
        .map(|f| (module_of(&src, f), f.clone()))
        .collect();
    let mut edges = BTreeMap::new();
    for (module, file) in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let mut to = BTreeSet::new();
        // An inline test module (`mod tests { … }`, at the end of a file by convention) is
        // a child module: its `super` is the file's module.
        let code = code_lines(&text);
        let split = code
            .iter()
            .position(|l| l.trim_start().starts_with("mod tests {"))
            .unwrap_or(code.len());
        let mut inner = module.clone();
        inner.push("tests".into());
        let found = paths(&code[..split], module)
            .into_iter()
            .chain(paths(&code[split..], &inner));
        for p in found {
            // The deepest prefix that is a file of the crate.
            let target = (0..=p.len())
                .rev()
                .map(|k| p[..k].to_vec())
                .find(|q| files.contains_key(q))
                .unwrap();
            if &target != module {
                to.insert(target);
            }
        }
        edges.insert(module.clone(), to);
    }
    Crate { files, edges }
}

fn name(m: &[String]) -> String {
    if m.is_empty() {
        "lib".into()
    } else {
        m.join("::")
    }
}

fn top(m: &[String]) -> &str {
    m.first().map_or("lib", String::as_str)
}

#[test]
fn no_import_runs_up_a_floor() {
    let c = read_crate();
    let mut up = Vec::new();
    for (from, tos) in &c.edges {
        for to in tos {
            if floor(top(to)) > floor(top(from)) {
                up.push(format!("{} → {}", name(from), name(to)));
            }
        }
    }
    assert!(up.is_empty(), "imports up a floor:\n{}", up.join("\n"));
    // The check sees the crate's imports (a broken parser would pass vacuously).
    let n: usize = c.edges.values().map(BTreeSet::len).sum();
    assert!(n > 100, "only {n} imports found");
    assert!(c.edges[&vec!["integrate".to_string(), "stage".to_string()]]
        .contains(&vec!["integrate".to_string(), "position".to_string()]));
}

#[test]
fn no_files_import_each_other_in_a_circle() {
    let c = read_crate();
    // Depth-first search with colours; a grey node met again closes a circle.
    fn visit(
        m: &Vec<String>,
        c: &Crate,
        colour: &mut BTreeMap<Vec<String>, u8>,
        stack: &mut Vec<Vec<String>>,
        circles: &mut Vec<String>,
    ) {
        colour.insert(m.clone(), 1);
        stack.push(m.clone());
        for to in &c.edges[m] {
            match colour.get(to).copied().unwrap_or(0) {
                0 => visit(to, c, colour, stack, circles),
                1 => {
                    let i = stack.iter().position(|s| s == to).unwrap();
                    let names: Vec<String> = stack[i..].iter().map(|s| name(s)).collect();
                    circles.push(format!("{} → {}", names.join(" → "), name(to)));
                }
                _ => {}
            }
        }
        stack.pop();
        colour.insert(m.clone(), 2);
    }
    let mut colour = BTreeMap::new();
    let mut circles = Vec::new();
    for m in c.files.keys() {
        if !colour.contains_key(m) {
            visit(m, &c, &mut colour, &mut Vec::new(), &mut circles);
        }
    }
    assert!(
        circles.is_empty(),
        "circular imports:\n{}",
        circles.join("\n")
    );
}

/// The items of a `pub use` line as paths from the crate root.
fn reexported(line: &str, module: &[String]) -> Vec<Vec<String>> {
    let body = line
        .trim_start_matches("pub use")
        .trim()
        .trim_end_matches(';');
    let (prefix, items) = match body.find('{') {
        Some(i) => (
            &body[..i],
            body[i + 1..]
                .trim_end_matches('}')
                .split(',')
                .collect::<Vec<_>>(),
        ),
        None => ("", vec![body]),
    };
    let mut out = Vec::new();
    for item in items {
        let text = format!("{prefix}{}", item.trim());
        if text.ends_with('*') {
            continue; // a glob re-exports items, not the module
        }
        let mut p: Vec<String> = module.to_vec();
        for (k, s) in text.split("::").map(str::trim).enumerate() {
            match s {
                "crate" if k == 0 => p.clear(),
                "super" => {
                    p.pop();
                }
                "self" | "" | "*" => {}
                s => p.push(s.split(' ').next().unwrap_or(s).to_string()),
            }
        }
        out.push(p);
    }
    out
}

#[test]
fn no_module_has_a_second_name() {
    let c = read_crate();
    let mut aliases = Vec::new();
    let mut seen = 0;
    for (m, file) in &c.files {
        for line in code_lines(&std::fs::read_to_string(file).unwrap()) {
            let l = line.trim();
            if !l.starts_with("pub use ") {
                continue;
            }
            seen += 1;
            let module_reexport = reexported(l, m).iter().any(|p| c.files.contains_key(p));
            if l.contains(" as ") || module_reexport {
                aliases.push(format!("{}: {l}", name(m)));
            }
        }
    }
    assert!(seen > 10, "only {seen} re-exports found");
    assert!(
        aliases.is_empty(),
        "modules (or items) under a second name:\n{}",
        aliases.join("\n")
    );
}

#[test]
fn no_source_file_is_over_500_lines() {
    let rust = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let mut list = Vec::new();
    rust_files(rust, &mut list);
    let long: Vec<String> = list
        .iter()
        .filter(|f| !f.components().any(|c| c.as_os_str() == "target"))
        .filter_map(|f| {
            let n = std::fs::read_to_string(f).unwrap().lines().count();
            (n > 500).then(|| format!("{} ({n} lines)", f.display()))
        })
        .collect();
    assert!(list.len() > 50, "only {} files found", list.len());
    assert!(
        long.is_empty(),
        "files over 500 lines:\n{}",
        long.join("\n")
    );
}
