//! One value of an axis written into the scenario's TOML document, at the
//! file's own key (`gains.gamma_theta`, `robots[id=3].theta`,
//! `obstacles[0].radius`).

use super::AxisValue;
use anyhow::{anyhow, Result};
use toml_edit::{DocumentMut, Item, Table, TableLike, Value};

#[derive(Debug, Clone, PartialEq)]
pub(super) enum Seg {
    Key(String),
    Index(String, usize),
    Id(String, i64),
}

/// `a.b`, `robots[id=3].theta`, `obstacles[0].radius`.
pub(super) fn parse_key(key: &str) -> Result<Vec<Seg>, String> {
    if key.is_empty() {
        return Err("empty key".into());
    }
    let mut segs = Vec::new();
    for seg in key.split('.') {
        let ok = |n: &str| {
            !n.is_empty()
                && n.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        };
        match seg.find('[') {
            None if ok(seg) => segs.push(Seg::Key(seg.to_string())),
            Some(p) if ok(&seg[..p]) && seg.ends_with(']') => {
                let name = seg[..p].to_string();
                let sel = &seg[p + 1..seg.len() - 1];
                if let Some(id) = sel.strip_prefix("id=") {
                    let id = id
                        .parse()
                        .map_err(|_| format!("`{seg}`: `{id}` is not an id"))?;
                    segs.push(Seg::Id(name, id));
                } else {
                    let i = sel
                        .parse()
                        .map_err(|_| format!("`{seg}`: `{sel}` is not an index"))?;
                    segs.push(Seg::Index(name, i));
                }
            }
            _ => {
                return Err(format!(
                    "`{seg}` is not a key part (name, name[i] or name[id=N])"
                ))
            }
        }
    }
    if !matches!(segs.last(), Some(Seg::Key(_))) {
        return Err("must end with a key, not a table".into());
    }
    Ok(segs)
}

/// Sets `key` to `value` in the document, creating missing tables. A whole
/// number replacing a float stays a float.
pub fn set_key(doc: &mut DocumentMut, key: &str, value: &Value) -> Result<(), String> {
    let segs = parse_key(key)?;
    let mut table: &mut dyn TableLike = doc.as_table_mut();
    let mut path = String::new();
    for (n, seg) in segs.iter().enumerate() {
        if n > 0 {
            path.push('.');
        }
        match seg {
            Seg::Key(name) if n + 1 == segs.len() => {
                path.push_str(name);
                let mut v = value.clone();
                if let (Some(Item::Value(Value::Float(_))), Value::Integer(i)) =
                    (table.get(name), &v)
                {
                    v = Value::from(*i.value() as f64);
                }
                if let Some(Item::Table(_) | Item::ArrayOfTables(_)) = table.get(name) {
                    return Err(format!("`{path}` is a table, not a value"));
                }
                table.insert(name, Item::Value(v.decorated(" ", "")));
                return Ok(());
            }
            Seg::Key(name) => {
                path.push_str(name);
                if table.get(name).is_none() {
                    let mut t = Table::new();
                    t.set_implicit(false);
                    table.insert(name, Item::Table(t));
                }
                let item = table.get_mut(name).expect("just inserted");
                table = item
                    .as_table_like_mut()
                    .ok_or_else(|| format!("`{path}` is not a table"))?;
            }
            Seg::Index(name, _) | Seg::Id(name, _) => {
                path.push_str(name);
                let Some(Item::ArrayOfTables(a)) = table.get_mut(name) else {
                    return Err(format!("`{path}` is not an array of tables ([[{path}]])"));
                };
                let found = match seg {
                    Seg::Index(_, i) => a.get_mut(*i),
                    Seg::Id(_, id) => a
                        .iter_mut()
                        .find(|t| t.get("id").and_then(|v| v.as_integer()) == Some(*id)),
                    Seg::Key(_) => unreachable!(),
                };
                let Some(t) = found else {
                    let sel = match seg {
                        Seg::Index(_, i) => format!("{i}"),
                        Seg::Id(_, id) => format!("id={id}"),
                        Seg::Key(_) => unreachable!(),
                    };
                    return Err(format!("the file has no `{path}[{sel}]`"));
                };
                table = t;
            }
        }
    }
    Ok(())
}

/// Applies every edit of an axis value.
pub(super) fn apply(doc: &mut DocumentMut, v: &AxisValue) -> Result<()> {
    for (k, val) in &v.edits {
        set_key(doc, k, val).map_err(|m| anyhow!("key `{k}`: {m}"))?;
    }
    Ok(())
}

/// The document as text, with `[random] seed` and `headings = true` for a seed.
pub(super) fn with_seed(doc: &DocumentMut, seed: Option<u64>) -> String {
    let mut d = doc.clone();
    if let Some(s) = seed {
        let s = i64::try_from(s).unwrap_or(i64::MAX);
        set_key(&mut d, "random.seed", &Value::from(s)).expect("random is a table");
        set_key(&mut d, "random.headings", &Value::from(true)).expect("random is a table");
    }
    d.to_string()
}
