//! Where in the text an error is: the line and column of an offset, the
//! key a parse error is about, and the line of a key path (`robots[id=3].p`,
//! `obstacles[1].centre`) for a validation error.

pub(super) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let bytes = text.as_bytes();
    let offset = offset.min(bytes.len());
    let before = &bytes[..offset];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |p| p + 1);
    let column = String::from_utf8_lossy(&before[start..]).chars().count() + 1;
    (line, column)
}

/// The line an error about `key` points at when the key is not in the text
/// at all (nor any table of its path): what asks for it, else line 1 (the
/// root table).
pub(super) fn anchor_line(text: &str, key: &str) -> usize {
    let asked_by = match key {
        // the algorithm is what needs (or refuses) a leader
        "leader" => "algorithm",
        "robots" => "lattice",
        // a body too wide for the sensing radius, with L or r_b defaulted
        "robot.L" | "robot.r_b" => "network.R_s",
        _ => "",
    };
    locate(text, asked_by).unwrap_or(1)
}

/// The key path (as [`locate`] reads it) that a TOML error is about:
/// the missing key within the table the error spans, the unknown or
/// mistyped key at the error's position, or for a syntax error the key
/// written on the error's line.
pub(super) fn error_key(
    text: &str,
    span: Option<std::ops::Range<usize>>,
    message: &str,
    line: usize,
) -> Option<String> {
    let Ok(doc) = toml_edit::ImDocument::parse(text) else {
        return syntax_key(text, line);
    };
    let span = span?;
    if let Some(field) = message
        .strip_prefix("missing field `")
        .and_then(|r| r.split('`').next())
    {
        let table = table_with_span(doc.as_table(), "", &span).unwrap_or_default();
        return Some(join_key(&table, field));
    }
    key_at(doc.as_table(), "", span.start).or_else(|| syntax_key(text, line))
}

fn join_key(path: &str, name: &str) -> String {
    if path.is_empty() {
        name.to_string()
    } else {
        format!("{path}.{name}")
    }
}

/// How an element of an array of tables is named: by its robot id when it
/// has a valid one (`robots[id=3]`), else by its index (`obstacles[0]`).
fn element_key(path: &str, t: &toml_edit::Table, index: usize) -> String {
    match t
        .get("id")
        .and_then(|v| v.as_integer())
        .filter(|&id| (1..=u32::MAX as i64).contains(&id))
    {
        Some(id) => format!("{path}[id={id}]"),
        None => format!("{path}[{index}]"),
    }
}

/// The path of the table (or array element) whose span is exactly `span`.
fn table_with_span(
    t: &toml_edit::Table,
    path: &str,
    span: &std::ops::Range<usize>,
) -> Option<String> {
    use toml_edit::{Item, Value};
    for (name, item) in t.iter() {
        let p = join_key(path, name);
        match item {
            Item::Table(sub) => {
                if sub.span().as_ref() == Some(span) {
                    return Some(p);
                }
                if let Some(r) = table_with_span(sub, &p, span) {
                    return Some(r);
                }
            }
            Item::ArrayOfTables(a) => {
                for (i, sub) in a.iter().enumerate() {
                    let pi = element_key(&p, sub, i);
                    if sub.span().as_ref() == Some(span) {
                        return Some(pi);
                    }
                    if let Some(r) = table_with_span(sub, &pi, span) {
                        return Some(r);
                    }
                }
            }
            Item::Value(Value::InlineTable(it)) if it.span().as_ref() == Some(span) => {
                return Some(p);
            }
            _ => {}
        }
    }
    None
}

fn contains(a: Option<usize>, b: Option<usize>, at: usize) -> bool {
    matches!((a, b), (Some(a), Some(b)) if a <= at && at < b)
}

/// The deepest key whose `key = value` (or table) holds byte `at`.
fn key_at(t: &toml_edit::Table, path: &str, at: usize) -> Option<String> {
    use toml_edit::Item;
    for (name, item) in t.iter() {
        let p = join_key(path, name);
        let ks = t.key(name).and_then(|k| k.span());
        match item {
            Item::Value(v) => {
                let vs = v.span();
                let from = ks.as_ref().or(vs.as_ref()).map(|s| s.start);
                let to = vs.as_ref().or(ks.as_ref()).map(|s| s.end);
                if contains(from, to, at) {
                    return Some(key_in_value(v, p, at));
                }
            }
            Item::Table(sub) => {
                if let Some(r) = key_at(sub, &p, at) {
                    return Some(r);
                }
                let s = sub.span();
                if contains(s.as_ref().map(|s| s.start), s.as_ref().map(|s| s.end), at)
                    || contains(ks.as_ref().map(|s| s.start), ks.as_ref().map(|s| s.end), at)
                {
                    return Some(p);
                }
            }
            Item::ArrayOfTables(a) => {
                for (i, sub) in a.iter().enumerate() {
                    let pi = element_key(&p, sub, i);
                    if let Some(r) = key_at(sub, &pi, at) {
                        return Some(r);
                    }
                    let s = sub.span();
                    if contains(s.as_ref().map(|s| s.start), s.as_ref().map(|s| s.end), at) {
                        return Some(pi);
                    }
                }
            }
            Item::None => {}
        }
    }
    None
}

/// The deepest key at byte `at` within value `v` at path `p`: into inline
/// tables, and into the elements of arrays (`segments[1].until`).
fn key_in_value(v: &toml_edit::Value, p: String, at: usize) -> String {
    use toml_edit::Value;
    match v {
        Value::InlineTable(it) => key_at_inline(it, &p, at).unwrap_or(p),
        Value::Array(a) => {
            for (i, e) in a.iter().enumerate() {
                let s = e.span();
                if contains(s.as_ref().map(|s| s.start), s.as_ref().map(|s| s.end), at)
                    && matches!(e, Value::InlineTable(_) | Value::Array(_))
                {
                    return key_in_value(e, format!("{p}[{i}]"), at);
                }
            }
            p
        }
        _ => p,
    }
}

fn key_at_inline(t: &toml_edit::InlineTable, path: &str, at: usize) -> Option<String> {
    for (name, v) in t.iter() {
        let p = join_key(path, name);
        let ks = t.key(name).and_then(|k| k.span());
        let vs = v.span();
        let from = ks.as_ref().or(vs.as_ref()).map(|s| s.start);
        let to = vs.as_ref().or(ks.as_ref()).map(|s| s.end);
        if contains(from, to, at) {
            return Some(key_in_value(v, p, at));
        }
    }
    None
}

/// For text that is not TOML: the key written on `line` (`key = …`, or a
/// `[table]` header), with the path of the table above it.
fn syntax_key(text: &str, line: usize) -> Option<String> {
    let bare = |k: &str| {
        !k.is_empty()
            && k.chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
    };
    let mut table = String::new();
    let mut arrays: std::collections::HashMap<String, usize> = Default::default();
    for (n, l) in text.split('\n').enumerate().take(line) {
        let l = l.trim();
        let here = n + 1 == line;
        if let Some(h) = l.strip_prefix("[[") {
            let name = h.split("]]").next().unwrap_or("").trim().to_string();
            let c = arrays.entry(name.clone()).or_insert(0);
            table = format!("{name}[{c}]");
            *c += 1;
            if here {
                return bare(&name).then_some(table);
            }
        } else if let Some(h) = l.strip_prefix('[') {
            table = h.split(']').next().unwrap_or("").trim().to_string();
            if here {
                return bare(&table).then(|| table.clone());
            }
        } else if here {
            let (k, _) = l.split_once('=')?;
            let k = k.trim();
            return bare(k).then(|| join_key(&table, k));
        }
    }
    None
}

/// The line of a key path such as `network.R_s`, `robots[id=3].theta` or
/// `obstacles[0].radius`: the deepest part of the path found in the text
/// (a missing key points at its table).
pub fn locate(text: &str, key: &str) -> Option<usize> {
    use toml_edit::{ImDocument, Item};
    let doc = ImDocument::parse(text).ok()?;
    let mut table: &toml_edit::Table = doc.as_table();
    let mut best: Option<usize> = None;
    let segs: Vec<&str> = key.split('.').collect();
    for (depth, seg) in segs.iter().enumerate() {
        let (name, sel) = split_selector(seg);
        if let Some(k) = table.key(name) {
            best = k.span().map(|s| s.start).or(best);
        }
        let Some(item) = table.get(name) else { break };
        match (item, sel) {
            (Item::ArrayOfTables(a), Some(sel)) => {
                let found = if let Some(id) = sel.strip_prefix("id=") {
                    let id: i64 = id.parse().ok()?;
                    a.iter()
                        .find(|t| t.get("id").and_then(|v| v.as_integer()) == Some(id))
                } else {
                    a.get(sel.parse().ok()?)
                };
                let Some(t) = found else { break };
                if let Some(s) = t.span() {
                    best = Some(s.start);
                } else if let Some(s) = t.get("id").and_then(|v| v.span()) {
                    best = Some(s.start);
                }
                table = t;
            }
            (Item::Table(t), _) => {
                table = t;
            }
            (Item::Value(v), _) => {
                best = value_start(v, sel, &segs[depth + 1..]).or(best);
                break;
            }
            _ => break,
        }
    }
    best.map(|b| line_col(text, b).0)
}

/// `name[sel]` into its name and selector.
fn split_selector(seg: &str) -> (&str, Option<&str>) {
    match seg.find('[') {
        Some(p) => (&seg[..p], Some(seg[p + 1..].trim_end_matches(']'))),
        None => (seg, None),
    }
}

/// Where the deepest part of `rest` is within a value: an element of an
/// inline array (`segments[2]`), a key of an inline table (`.until`).
fn value_start(v: &toml_edit::Value, sel: Option<&str>, rest: &[&str]) -> Option<usize> {
    use toml_edit::Value;
    let here = v.span().map(|s| s.start);
    let v = match (v, sel) {
        (Value::Array(a), Some(i)) => match a.get(i.parse().ok()?) {
            Some(e) => e,
            None => return here,
        },
        _ => v,
    };
    let at = v.span().map(|s| s.start).or(here);
    match (v, rest.split_first()) {
        (Value::InlineTable(t), Some((seg, more))) => {
            let (name, sel) = split_selector(seg);
            match t.get(name) {
                Some(inner) => {
                    let key = t.key(name).and_then(|k| k.span()).map(|s| s.start);
                    value_start(inner, sel, more).or(key).or(at)
                }
                None => at,
            }
        }
        _ => at,
    }
}
