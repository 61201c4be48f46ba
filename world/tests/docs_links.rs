//! Every relative link of the README and of `docs/*.md` resolves to a file
//! or folder inside the repository (issue 14: the README's first link used
//! to point at `../shared/SPEC.md`, outside it).
//!
//! Links are markdown inline links and images `[text](target)`,
//! `![alt](target)` and reference definitions `[label]: target`, outside
//! fenced code blocks and inline code. Web addresses (`http:`, `https:`,
//! `mailto:`) and pure anchors (`#section`) are not checked; a target's own
//! `#anchor` is dropped before the file is looked up.

use std::path::{Component, Path, PathBuf};

/// The repository's root (the workspace, one level above this crate).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the crate lies inside the workspace")
        .to_path_buf()
}

/// The markdown files whose links are checked: README.md and docs/*.md.
fn documents() -> Vec<PathBuf> {
    let root = root();
    let mut files = vec![root.join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .expect("docs/ exists")
        .map(|e| e.expect("docs/ can be listed").path())
        .filter(|p| p.extension().is_some_and(|x| x == "md") && p.is_file())
        .collect();
    docs.sort();
    files.extend(docs);
    files
}

/// Removes inline code spans (`…`, ``…``) from a line.
fn strip_inline_code(line: &str) -> String {
    let b = line.as_bytes();
    let mut out = String::with_capacity(line.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'`' {
            let run = b[i..].iter().take_while(|&&c| c == b'`').count();
            let fence = &line[i..i + run];
            if let Some(end) = line[i + run..].find(fence) {
                i += run + end + run;
                continue;
            }
            // an unmatched backtick is literal text
            out.push_str(fence);
            i += run;
            continue;
        }
        let ch = line[i..].chars().next().unwrap();
        out.push(ch);
        i += ch.len_utf8();
    }
    out
}

/// The link targets of a markdown text, with their line numbers.
fn links(text: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    let mut fence: Option<&str> = None;
    for (n, raw) in text.lines().enumerate() {
        let trimmed = raw.trim_start();
        if let Some(f) = fence {
            if trimmed.starts_with(f) {
                fence = None;
            }
            continue;
        }
        if trimmed.starts_with("```") {
            fence = Some("```");
            continue;
        }
        if trimmed.starts_with("~~~") {
            fence = Some("~~~");
            continue;
        }
        let line = strip_inline_code(raw);
        // reference definitions: [label]: target
        if let Some(rest) = line.trim_start().strip_prefix('[') {
            if let Some(close) = rest.find("]:").filter(|&c| !rest[..c].contains(']')) {
                let target = rest[close + 2..].split_whitespace().next().unwrap_or("");
                if !target.is_empty() {
                    found.push((n + 1, target.trim_matches(['<', '>']).to_string()));
                }
            }
        }
        // inline links and images: ](target) or ](target "title")
        let mut from = 0;
        while let Some(at) = line[from..].find("](") {
            let start = from + at + 2;
            let rest = &line[start..];
            let target = if let Some(r) = rest.strip_prefix('<') {
                r.split('>').next().unwrap_or("").to_string()
            } else {
                // up to the closing parenthesis, allowing balanced ones inside
                let mut depth = 0usize;
                let mut end = rest.len();
                for (k, c) in rest.char_indices() {
                    match c {
                        '(' => depth += 1,
                        ')' if depth == 0 => {
                            end = k;
                            break;
                        }
                        ')' => depth -= 1,
                        _ => {}
                    }
                }
                rest[..end]
                    .split_whitespace()
                    .next()
                    .unwrap_or("")
                    .to_string()
            };
            found.push((n + 1, target));
            from = start;
        }
    }
    found
}

/// Whether a target is left alone: a web address or an anchor in the page.
fn is_external_or_anchor(target: &str) -> bool {
    let t = target.to_ascii_lowercase();
    t.starts_with("http://")
        || t.starts_with("https://")
        || t.starts_with("mailto:")
        || t.starts_with('#')
}

/// `%20` and friends decoded (GitHub links spaces that way).
fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            let hex = |c: u8| (c as char).to_digit(16);
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// What is wrong with one link of the document `doc` (None: it resolves
/// inside `root`).
fn problem(root: &Path, doc: &Path, target: &str) -> Option<String> {
    if target.is_empty() {
        return Some("empty link target".into());
    }
    let path = target.split(['#', '?']).next().unwrap_or("");
    if path.is_empty() {
        return None; // `?x#y` on the page itself
    }
    let path = percent_decode(path);
    if path.starts_with('/') {
        return Some(format!(
            "`{target}` is an absolute path; link relative to the document"
        ));
    }
    if doc == root.join("README.md") && path.starts_with("../") {
        return Some(format!(
            "`{target}` starts with ../ and leaves the repository"
        ));
    }
    // resolve lexically, so that a path through a missing folder or a
    // symlink cannot hide where it points
    let base = doc.parent().expect("a document has a folder");
    let mut resolved = PathBuf::new();
    for c in base.join(&path).components() {
        match c {
            Component::ParentDir => {
                if !resolved.pop() {
                    return Some(format!("`{target}` climbs above the file system root"));
                }
            }
            Component::CurDir => {}
            other => resolved.push(other),
        }
    }
    if !resolved.starts_with(root) {
        return Some(format!(
            "`{target}` resolves to {}, outside the repository",
            resolved.display()
        ));
    }
    if !resolved.exists() {
        return Some(format!(
            "`{target}` resolves to {}, which does not exist",
            resolved.display()
        ));
    }
    None
}

#[test]
fn every_relative_link_of_the_readme_and_docs_resolves_inside_the_repository() {
    let root = root();
    let mut checked = 0;
    let mut problems = Vec::new();
    for doc in documents() {
        let text = std::fs::read_to_string(&doc)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", doc.display()));
        for (line, target) in links(&text) {
            if is_external_or_anchor(&target) {
                continue;
            }
            checked += 1;
            if let Some(p) = problem(&root, &doc, &target) {
                let rel = doc.strip_prefix(&root).unwrap_or(&doc);
                problems.push(format!("{}:{line}: {p}", rel.display()));
            }
        }
    }
    assert!(
        problems.is_empty(),
        "broken links:\n{}",
        problems.join("\n")
    );
    // the README alone links its figures, docs/model.md and more
    assert!(
        checked >= 15,
        "only {checked} relative links found: is the extraction broken?"
    );
}

#[test]
fn the_model_document_is_linked_from_the_readme() {
    let text = std::fs::read_to_string(root().join("README.md")).unwrap();
    let targets: Vec<String> = links(&text).into_iter().map(|(_, t)| t).collect();
    assert!(
        targets
            .iter()
            .any(|t| t == "docs/model.md" || t.starts_with("docs/model.md#")),
        "README.md does not link docs/model.md: {targets:?}"
    );
}

/// The checker itself: it finds what it must and reports what is wrong,
/// so that the test above can fail.
#[test]
fn the_link_checker_finds_and_rejects_what_it_should() {
    let md = "\
intro [model](../shared/SPEC.md) and ![fig](docs/figures/x.png \"title\")
`[not a link](inline/code.md)` but [a](<docs/with space.md>) and [w](https://example.org/x)
```sh
[inside a fence](fenced.md)
```
[p](docs/a_(b).md#part) [anchor](#section)
[ref]: docs/ref.md
";
    let found: Vec<String> = links(md).into_iter().map(|(_, t)| t).collect();
    assert_eq!(
        found,
        [
            "../shared/SPEC.md",
            "docs/figures/x.png",
            "docs/with space.md",
            "https://example.org/x",
            "docs/a_(b).md#part",
            "#section",
            "docs/ref.md",
        ]
    );
    assert!(is_external_or_anchor("https://example.org/x"));
    assert!(is_external_or_anchor("#section"));
    assert!(!is_external_or_anchor("docs/model.md"));

    let root = root();
    let readme = root.join("README.md");
    let model = root.join("docs/model.md");
    assert!(problem(&root, &readme, "docs/model.md").is_none());
    assert!(problem(&root, &readme, "docs/model.md#8-interpretation").is_none());
    assert!(problem(&root, &readme, "docs/figures").is_none());
    assert!(problem(&root, &model, "study.md").is_none());
    assert!(problem(&root, &model, "../README.md").is_none());
    // the README's old first link, and ways of leaving or missing
    assert!(problem(&root, &readme, "../shared/SPEC.md")
        .unwrap()
        .contains("leaves the repository"));
    assert!(problem(&root, &model, "../../shared/SPEC.md")
        .unwrap()
        .contains("outside the repository"));
    assert!(problem(&root, &readme, "docs/no-such-file.md")
        .unwrap()
        .contains("does not exist"));
    assert!(problem(&root, &readme, "/etc/passwd")
        .unwrap()
        .contains("absolute"));
    assert!(problem(&root, &readme, "").is_some());
    assert_eq!(percent_decode("with%20space.md"), "with space.md");
}
