//! Two rules of the layout, checked on the source (`tests/test_architecture.py` checks the
//! same for the Python package):
//!
//! - The core's top-level modules import one another without a cycle: no module uses one that
//!   uses it back, directly or through others. A module's imports are the `crate::name` paths
//!   of its code (comments and the `#[cfg(test)]` part excluded), in its file or its folder.
//! - No production function of either crate (`crates/*/src`, the `#[cfg(test)]` part
//!   excluded) is longer than [`MAX_LINES`] lines, its signature and closing brace included.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

/// Every `.rs` file under `dir`.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for entry in fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            files.extend(rust_files(&path));
        } else if path.extension().is_some_and(|e| e == "rs") {
            files.push(path);
        }
    }
    files
}

/// The top-level modules that the code of `text` names as `crate::name`.
fn imports(text: &str) -> BTreeSet<String> {
    let code = text.split("#[cfg(test)]").next().unwrap_or("");
    let mut found = BTreeSet::new();
    for line in code.lines().filter(|l| !l.trim_start().starts_with("//")) {
        for (at, _) in line.match_indices("crate::") {
            let rest = &line[at + "crate::".len()..];
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            let whole_word = at == 0 || !line[..at].ends_with(|c: char| c.is_alphanumeric());
            if whole_word && !name.is_empty() {
                found.insert(name);
            }
        }
    }
    found
}

/// Top-level module -> the top-level modules it imports.
fn module_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for file in rust_files(src) {
        let relative = file.strip_prefix(src).unwrap();
        let top = relative.components().next().unwrap().as_os_str();
        let top = top.to_str().unwrap().trim_end_matches(".rs").to_owned();
        if top == "lib" {
            continue;
        }
        let used = imports(&fs::read_to_string(&file).unwrap());
        let entry = graph.entry(top.clone()).or_default();
        entry.extend(used.into_iter().filter(|m| *m != top));
    }
    graph
}

/// A path of imports from `from` back to `to`, if there is one.
fn path_back(
    graph: &BTreeMap<String, BTreeSet<String>>,
    from: &str,
    to: &str,
    seen: &mut BTreeSet<String>,
) -> Option<Vec<String>> {
    if from == to {
        return Some(vec![to.to_owned()]);
    }
    if !seen.insert(from.to_owned()) {
        return None;
    }
    for next in graph.get(from).into_iter().flatten() {
        if let Some(mut rest) = path_back(graph, next, to, seen) {
            rest.insert(0, from.to_owned());
            return Some(rest);
        }
    }
    None
}

#[test]
fn no_module_imports_one_that_imports_it_back() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let graph = module_graph(&src);
    assert!(graph.len() > 10, "modules found: {:?}", graph.keys());
    let mut cycles = Vec::new();
    for (module, used) in &graph {
        for next in used {
            if let Some(back) = path_back(&graph, next, module, &mut BTreeSet::new()) {
                cycles.push(format!("{module} -> {}", back.join(" -> ")));
            }
        }
    }
    assert!(cycles.is_empty(), "import cycles:\n{}", cycles.join("\n"));
}

#[test]
fn the_check_sees_imports_and_cycles() {
    let text = "use crate::a::X;\n// crate::comment\nfn f() { crate::b::g() }\n#[cfg(test)]\nuse crate::c;";
    let found: Vec<_> = imports(text).into_iter().collect();
    assert_eq!(found, ["a", "b"]);
    let graph: BTreeMap<String, BTreeSet<String>> = [("a", "b"), ("b", "c"), ("c", "a")]
        .into_iter()
        .map(|(m, u)| (m.to_owned(), BTreeSet::from([u.to_owned()])))
        .collect();
    let back = path_back(&graph, "b", "a", &mut BTreeSet::new()).unwrap();
    assert_eq!(back, ["b", "c", "a"]);
}

/// The longest production function allowed [lines].
const MAX_LINES: usize = 100;

/// `text` with the contents of comments, strings and character literals blanked out (newlines
/// kept), so that every brace left is code.
fn code_only(text: &str) -> String {
    let chars: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    let blank = |c: char| if c == '\n' { '\n' } else { ' ' };
    while i < chars.len() {
        let rest = &chars[i..];
        let end = if rest.starts_with(&['/', '/']) {
            i + rest.iter().position(|&c| c == '\n').unwrap_or(rest.len())
        } else if rest.starts_with(&['/', '*']) {
            i + 2 + text_end(&rest[2..], &['*', '/'])
        } else if rest[0] == '"' || rest.starts_with(&['r', '"']) || rest.starts_with(&['r', '#']) {
            i + string_end(rest)
        } else if rest[0] == '\'' && (rest.get(2) == Some(&'\'') || rest.get(1) == Some(&'\\')) {
            i + 1
                + rest[1..]
                    .iter()
                    .skip(1)
                    .position(|&c| c == '\'')
                    .unwrap_or(0)
                + 2
        } else {
            out.push(rest[0]);
            i += 1;
            continue;
        };
        out.extend(chars[i..end.min(chars.len())].iter().map(|&c| blank(c)));
        i = end;
    }
    out
}

/// Characters up to and including the first `close` in `rest`.
fn text_end(rest: &[char], close: &[char]) -> usize {
    (0..rest.len())
        .find(|&k| rest[k..].starts_with(close))
        .map_or(rest.len(), |k| k + close.len())
}

/// Characters of the string literal (plain or raw) that starts `rest`.
fn string_end(rest: &[char]) -> usize {
    if rest[0] == 'r' {
        let hashes = rest[1..].iter().take_while(|&&c| c == '#').count();
        let close: Vec<char> = std::iter::once('"')
            .chain("#".repeat(hashes).chars())
            .collect();
        return 2 + hashes + text_end(&rest[2 + hashes..], &close);
    }
    let mut k = 1;
    while k < rest.len() && rest[k] != '"' {
        k += if rest[k] == '\\' { 2 } else { 1 };
    }
    k + 1
}

/// `(name, first line, lines)` of every `fn` with a body in the production part of `text`.
fn functions(text: &str) -> Vec<(String, usize, usize)> {
    let code = code_only(text.split("#[cfg(test)]").next().unwrap_or(""));
    let mut found = Vec::new();
    for (at, _) in code.match_indices("fn ") {
        let word_start =
            at == 0 || !code[..at].ends_with(|c: char| c.is_alphanumeric() || c == '_');
        let name: String = code[at + 3..]
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        if !word_start || name.is_empty() {
            continue;
        }
        // The body opens at the first `{` before any `;` (a declaration has none).
        let tail = &code[at..];
        let Some(open) = tail
            .find(['{', ';'])
            .filter(|&k| tail.as_bytes()[k] == b'{')
        else {
            continue;
        };
        let mut depth = 0usize;
        let close = tail[open..].char_indices().find_map(|(k, c)| {
            depth = match c {
                '{' => depth + 1,
                '}' => depth - 1,
                _ => depth,
            };
            (depth == 0).then_some(open + k)
        });
        let Some(close) = close else { continue };
        let first = code[..at].matches('\n').count() + 1;
        found.push((name, first, tail[..close].matches('\n').count() + 1));
    }
    found
}

#[test]
fn no_production_function_is_over_the_bound() {
    let crates = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let mut long = Vec::new();
    let mut count = 0;
    for krate in ["encircle-core", "encircle-py"] {
        for file in rust_files(&crates.join(krate).join("src")) {
            for (name, line, lines) in functions(&fs::read_to_string(&file).unwrap()) {
                count += 1;
                if lines > MAX_LINES {
                    long.push(format!(
                        "{}:{line} fn {name}: {lines} lines",
                        file.display()
                    ));
                }
            }
        }
    }
    assert!(count > 300, "functions found: {count}");
    assert!(
        long.is_empty(),
        "functions over {MAX_LINES} lines:\n{}",
        long.join("\n")
    );
}

#[test]
fn the_length_check_sees_bodies_not_braces_in_text() {
    let text = "fn a() {\n    let s = \"}}{\";\n    // }\n    let c = '}';\n}\n\
                fn b(x: &str) -> usize;\nfn c<'a>(x: &'a str) {\n    let r = r#\"\"}\"#;\n}\n";
    let found = functions(text);
    let summary: Vec<_> = found.iter().map(|(n, l, k)| (n.as_str(), *l, *k)).collect();
    assert_eq!(summary, [("a", 1, 5), ("c", 7, 3)]);
}
