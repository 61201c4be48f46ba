//! The house rules of the source tree, checked by reading it (issue 12):
//! no import cycle among the world's top-level modules, no product file
//! over 600 lines, no function over 80 lines outside tests, and a math
//! crate that names no transport, file or clock.
//!
//! The scan is textual on purpose: it needs no parser crate, and every rule
//! is simple enough that a lexer which skips comments, strings and char
//! literals decides it. Code after a file's first `#[cfg(test)]` is test
//! code (the convention of this workspace: tests sit at the end).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Longest product file, in lines before `#[cfg(test)]`.
const MAX_FILE_LINES: usize = 600;
/// Longest function outside test modules, in lines from `fn` to its `}`.
const MAX_FN_LINES: usize = 80;
/// Names the math crate must not contain (transport, libc, files, clocks).
const MATH_FORBIDDEN: &[&str] = &["iceoryx2", "libc", "std::fs", "Instant", "SystemTime"];

/// Product trees whose size rules are checked.
const PRODUCT_TREES: &[&str] = &[
    "world/src",
    "agent/src",
    "leader/src",
    "shared/math/src",
    "shared/transport/src",
    "bridge/src",
];

/// Paths (relative to the workspace) excluded from the size rules because
/// another piece of issue 12 is splitting them right now; delete an entry
/// when that work lands.
const PENDING_SPLIT: &[&str] = &[];

/// Violations known today and still to split (issue 12), as
/// `path` (a file over the limit) or `path fn name` (a function): the
/// test fails on any violation not listed here, and on an entry that no
/// longer is one, so the list can only shrink.
const KNOWN_OVER: &[&str] = &[];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// Every `.rs` file under `dir`, sorted.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// The product part of a source file: the text before its first
/// `#[cfg(test)]` line.
fn product_part(text: &str) -> &str {
    let mut at = 0;
    for line in text.split_inclusive('\n') {
        if line.trim_start().starts_with("#[cfg(test)]") {
            return &text[..at];
        }
        at += line.len();
    }
    text
}

/// The source with comments, string and char literals blanked (replaced by
/// spaces, newlines kept), so that braces and names in them do not count.
fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    let blank = |out: &mut Vec<u8>, c: u8| out.push(if c == b'\n' { b'\n' } else { b' ' });
    while i < b.len() {
        let c = b[i];
        if c == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                out.push(b' ');
                i += 1;
            }
        } else if c == b'/' && b.get(i + 1) == Some(&b'*') {
            let mut depth = 0;
            while i < b.len() {
                if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
                    depth += 1;
                    out.extend_from_slice(b"  ");
                    i += 2;
                } else if b[i] == b'*' && b.get(i + 1) == Some(&b'/') {
                    depth -= 1;
                    out.extend_from_slice(b"  ");
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    blank(&mut out, b[i]);
                    i += 1;
                }
            }
        } else if c == b'r'
            && matches!(b.get(i + 1), Some(b'"') | Some(b'#'))
            && !ident_byte(prev(b, i))
        {
            // raw string r"…" or r#"…"#
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&b'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&b'"') {
                out.push(c);
                i += 1;
                continue;
            }
            let close: Vec<u8> = std::iter::once(b'"')
                .chain(std::iter::repeat_n(b'#', hashes))
                .collect();
            let end = find(b, j + 1, &close).map_or(b.len(), |e| e + close.len());
            for &x in &b[i..end] {
                blank(&mut out, x);
            }
            i = end;
        } else if c == b'"' {
            let mut j = i + 1;
            while j < b.len() && b[j] != b'"' {
                j += if b[j] == b'\\' { 2 } else { 1 };
            }
            let end = (j + 1).min(b.len());
            for &x in &b[i..end] {
                blank(&mut out, x);
            }
            i = end;
        } else if c == b'\'' {
            // a char literal ('x', '\n', '\u{..}') or a lifetime ('a)
            let end = if b.get(i + 1) == Some(&b'\\') {
                find(b, i + 2, b"'").map(|e| e + 1)
            } else if b.get(i + 2) == Some(&b'\'') {
                Some(i + 3)
            } else {
                None
            };
            match end {
                Some(e) => {
                    for &x in &b[i..e] {
                        blank(&mut out, x);
                    }
                    i = e;
                }
                None => {
                    out.push(c);
                    i += 1;
                }
            }
        } else {
            out.push(c);
            i += 1;
        }
    }
    String::from_utf8(out).expect("blanking keeps ASCII structure")
}

fn prev(b: &[u8], i: usize) -> u8 {
    if i == 0 {
        b' '
    } else {
        b[i - 1]
    }
}

fn ident_byte(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_'
}

fn find(hay: &[u8], from: usize, needle: &[u8]) -> Option<usize> {
    (from..hay.len().saturating_sub(needle.len() - 1)).find(|&k| hay[k..].starts_with(needle))
}

/// The world's top-level module a file belongs to (`engine` for
/// `engine.rs`, `output` for `output/block.rs`); `None` for the crate
/// roots and the extra binaries.
fn top_module(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).ok()?;
    let first = rel.components().next()?.as_os_str().to_str()?;
    let name = first.strip_suffix(".rs").unwrap_or(first);
    (!matches!(name, "lib" | "main" | "bin")).then(|| name.to_string())
}

/// The top-level modules a piece of code names through `crate::x`.
fn crate_refs(code: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let b = code.as_bytes();
    let mut from = 0;
    while let Some(k) = code[from..].find("crate::") {
        let at = from + k;
        from = at + 7;
        if at > 0 && (ident_byte(b[at - 1]) || b[at - 1] == b'$') {
            continue;
        }
        let name: String = code[from..]
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        if !name.is_empty() {
            out.insert(name);
        }
    }
    // `use crate::{a, b::c}`
    let mut from = 0;
    while let Some(k) = code[from..].find("crate::{") {
        let start = from + k + 8;
        from = start;
        let mut depth = 1;
        let mut item = String::new();
        let mut at_item_start = true;
        for c in code[start..].chars() {
            match c {
                '{' => depth += 1,
                '}' => {
                    depth -= 1;
                    if depth == 0 {
                        break;
                    }
                }
                ',' if depth == 1 => at_item_start = true,
                _ => {}
            }
            if depth == 1 && at_item_start {
                if c.is_alphanumeric() || c == '_' {
                    item.push(c);
                } else if !item.is_empty() {
                    out.insert(std::mem::take(&mut item));
                    at_item_start = false;
                }
            }
        }
    }
    out
}

/// The import graph among a crate's top-level modules (edges to itself and
/// to names that are not modules dropped).
fn module_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let files = rust_files(src);
    let modules: BTreeSet<String> = files.iter().filter_map(|f| top_module(src, f)).collect();
    let mut g: BTreeMap<String, BTreeSet<String>> = modules
        .iter()
        .map(|m| (m.clone(), BTreeSet::new()))
        .collect();
    for f in &files {
        let Some(m) = top_module(src, f) else {
            continue;
        };
        let text = std::fs::read_to_string(f).expect("read source");
        for to in crate_refs(&code_only(product_part(&text))) {
            if to != m && modules.contains(&to) {
                g.get_mut(&m).expect("node").insert(to);
            }
        }
    }
    g
}

/// One cycle of the graph, as the list of its modules, if there is one.
fn find_cycle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    #[derive(Clone, Copy, PartialEq)]
    enum Mark {
        New,
        Open,
        Done,
    }
    fn visit<'a>(
        n: &'a str,
        g: &'a BTreeMap<String, BTreeSet<String>>,
        mark: &mut BTreeMap<&'a str, Mark>,
        path: &mut Vec<&'a str>,
    ) -> Option<Vec<String>> {
        mark.insert(n, Mark::Open);
        path.push(n);
        for to in &g[n] {
            match mark[to.as_str()] {
                Mark::Open => {
                    let from = path
                        .iter()
                        .position(|p| p == to)
                        .expect("open node on path");
                    let mut c: Vec<String> = path[from..].iter().map(|s| s.to_string()).collect();
                    c.push(to.clone());
                    return Some(c);
                }
                Mark::New => {
                    if let Some(c) = visit(to, g, mark, path) {
                        return Some(c);
                    }
                }
                Mark::Done => {}
            }
        }
        path.pop();
        mark.insert(n, Mark::Done);
        None
    }
    let mut mark: BTreeMap<&str, Mark> = g.keys().map(|k| (k.as_str(), Mark::New)).collect();
    for n in g.keys() {
        if mark[n.as_str()] == Mark::New {
            if let Some(c) = visit(n, g, &mut mark, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

/// Functions longer than `max` lines in `code` (comment- and string-free
/// product code): `(line of the fn, name, length)`.
fn long_fns(code: &str, max: usize) -> Vec<(usize, String, usize)> {
    let b = code.as_bytes();
    let line_at = |i: usize| code[..i].bytes().filter(|&c| c == b'\n').count() + 1;
    let mut out = Vec::new();
    let mut from = 0;
    while let Some(k) = code[from..].find("fn ") {
        let at = from + k;
        from = at + 3;
        if at > 0 && ident_byte(b[at - 1]) {
            continue;
        }
        let name: String = code[from..]
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        if name.is_empty() {
            continue; // `fn(` types
        }
        // The body opens at the first `{` before any `;` (a declaration
        // without body ends at `;`); generics and where-clauses have none.
        let Some(open) = code[from..].find(['{', ';']).map(|o| from + o) else {
            break;
        };
        if b[open] == b';' {
            continue;
        }
        let mut depth = 0usize;
        let mut close = open;
        for (j, &c) in b.iter().enumerate().skip(open) {
            match c {
                b'{' => depth += 1,
                b'}' => {
                    depth -= 1;
                    if depth == 0 {
                        close = j;
                        break;
                    }
                }
                _ => {}
            }
        }
        let (first, last) = (line_at(at), line_at(close));
        let len = last - first + 1;
        if len > max {
            out.push((first, name, len));
        }
    }
    out
}

fn pending(rel: &Path) -> bool {
    PENDING_SPLIT.iter().any(|p| rel.starts_with(p))
}

/// Product files and functions over the limits: `(key, message)`, the key
/// as in [`KNOWN_OVER`].
fn size_violations(
    root: &Path,
    trees: &[&str],
    max_file: usize,
    max_fn: usize,
) -> Vec<(String, String)> {
    let mut bad = Vec::new();
    for tree in trees {
        for f in rust_files(&root.join(tree)) {
            let rel = f.strip_prefix(root).expect("under root").to_path_buf();
            if pending(&rel) {
                continue;
            }
            let text = std::fs::read_to_string(&f).expect("read source");
            let product = product_part(&text);
            let lines = product.lines().count();
            let r = rel.display();
            if lines > max_file {
                let msg = format!("{r}: {lines} product lines (over {max_file})");
                bad.push((r.to_string(), msg));
            }
            for (line, name, len) in long_fns(&code_only(product), max_fn) {
                let msg = format!("{r}:{line}: fn {name} is {len} lines (over {max_fn})");
                bad.push((format!("{r} fn {name}"), msg));
            }
        }
    }
    bad
}

/// Forbidden names in the math crate's sources (comments included: a doc
/// comment that says "uses Instant" is as wrong as the code).
fn math_violations(src: &Path) -> Vec<String> {
    let mut bad = Vec::new();
    for f in rust_files(src) {
        let text = std::fs::read_to_string(&f).expect("read source");
        let code = code_only(product_part(&text));
        for name in MATH_FORBIDDEN {
            for (n, line) in code.lines().enumerate() {
                if line.contains(name) {
                    bad.push(format!("{}:{}: names {name}", f.display(), n + 1));
                }
            }
        }
    }
    bad
}

#[test]
fn no_import_cycle_among_the_worlds_modules() {
    let g = module_graph(&root().join("world/src"));
    assert!(g.len() > 5, "the scan found the world's modules: {g:?}");
    assert!(
        g.values().any(|e| !e.is_empty()),
        "the scan found imports: {g:?}"
    );
    if let Some(c) = find_cycle(&g) {
        panic!("import cycle among world's modules: {}", c.join(" -> "));
    }
}

#[test]
fn no_import_cycle_among_the_bridges_modules() {
    let g = module_graph(&root().join("bridge/src"));
    assert!(g.len() > 5, "the scan found the bridge's modules: {g:?}");
    if let Some(c) = find_cycle(&g) {
        panic!(
            "import cycle among the bridge's modules: {}",
            c.join(" -> ")
        );
    }
}

#[test]
fn no_product_file_or_function_over_the_limits() {
    let found = size_violations(&root(), PRODUCT_TREES, MAX_FILE_LINES, MAX_FN_LINES);
    let new: Vec<&str> = found
        .iter()
        .filter(|(key, _)| !KNOWN_OVER.contains(&key.as_str()))
        .map(|(_, msg)| msg.as_str())
        .collect();
    assert!(new.is_empty(), "over the limits:\n{}", new.join("\n"));
    let stale: Vec<&&str> = KNOWN_OVER
        .iter()
        .filter(|k| !found.iter().any(|(key, _)| key == **k))
        .collect();
    assert!(
        stale.is_empty(),
        "no longer over the limits, remove from KNOWN_OVER: {stale:?}"
    );
}

#[test]
fn the_math_crate_names_no_transport_file_or_clock() {
    let src = root().join("shared/math/src");
    if !src.is_dir() {
        eprintln!(
            "skipped: {} does not exist yet (the math crate is not split out)",
            src.display()
        );
        return;
    }
    let bad = math_violations(&src);
    assert!(bad.is_empty(), "the math crate names:\n{}", bad.join("\n"));
}

// The scanner itself, on planted text: each rule fires on a violation.

#[test]
fn the_scanner_sees_a_cycle_a_long_fn_and_a_forbidden_name() {
    let dir = std::env::temp_dir().join(format!("flock-arch-{}", std::process::id()));
    let src = dir.join("src");
    std::fs::create_dir_all(src.join("b")).expect("plant dir");
    let write = |p: &str, s: &str| std::fs::write(src.join(p), s).expect("plant file");
    write("lib.rs", "pub mod a; pub mod b; pub mod c;\n");
    write("a.rs", "use crate::b::X;\n// crate::c::Y in a comment\n");
    write("b.rs", "mod inner;\n");
    write(
        "b/inner.rs",
        "pub fn f() { let s = \"crate::c\"; crate::a::g(); }\n",
    );
    write("c.rs", "#[cfg(test)]\nmod tests { use crate::a; }\n");
    let g = module_graph(&src);
    let cycle = find_cycle(&g);
    let long_body = format!(
        "fn big() {{\n{}}}\n",
        "    let x = '{';\n".repeat(MAX_FN_LINES)
    );
    write("c.rs", &long_body);
    let sizes = size_violations(&dir, &["src"], 3, MAX_FN_LINES);
    write("a.rs", "use std::time::Instant;\n");
    let math = math_violations(&src);
    std::fs::remove_dir_all(&dir).expect("remove plant");

    assert_eq!(
        g["a"],
        BTreeSet::from(["b".to_string()]),
        "comments do not count"
    );
    assert_eq!(
        g["b"],
        BTreeSet::from(["a".to_string()]),
        "strings do not count"
    );
    assert!(g["c"].is_empty(), "test modules do not count");
    assert_eq!(cycle.expect("a <-> b is a cycle"), ["a", "b", "a"]);
    assert!(
        sizes
            .iter()
            .any(|(k, m)| k == "src/c.rs fn big" && m.contains("is 82 lines")),
        "{sizes:?}"
    );
    assert!(
        sizes
            .iter()
            .any(|(k, m)| k == "src/c.rs" && m.contains("82 product lines")),
        "{sizes:?}"
    );
    assert!(math.iter().any(|s| s.contains("names Instant")), "{math:?}");
}
