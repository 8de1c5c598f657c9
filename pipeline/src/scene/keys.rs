//! `--set section.key=VALUE` on the raw table, `domain.open`, and the checks every key
//! shares (positive, finite, a box in the domain).

use crate::Error;

/// Applies one `section.key=VALUE` override to the raw table.
pub fn apply_set(table: &mut toml::Table, s: &str) -> Result<(), Error> {
    let (path, value) = s
        .split_once('=')
        .ok_or_else(|| Error::SetSyntax(s.to_string()))?;
    let path = path.trim();
    let value = value.trim();
    let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(value.into())),
        Err(_) => toml::Value::String(value.trim_matches('"').into()),
    };
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(set_path(path, "empty key segment"));
    }
    let mut cur: &mut toml::Value = table
        .entry(parts[0].to_string())
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if parts.len() == 1 {
        *cur = parsed;
        return Ok(());
    }
    for (n, part) in parts[1..].iter().enumerate() {
        let last = n + 2 == parts.len();
        let here = parts[..n + 1].join(".");
        cur = match cur {
            toml::Value::Table(t) => {
                if last {
                    t.insert(part.to_string(), parsed);
                    return Ok(());
                }
                t.entry(part.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            toml::Value::Array(a) => {
                let i: usize = part.parse().map_err(|_| {
                    set_path(
                        path,
                        format!("`{here}` is an array; index it with a number"),
                    )
                })?;
                let len = a.len();
                let slot = a
                    .get_mut(i)
                    .ok_or_else(|| set_path(path, format!("`{here}` has {len} entries")))?;
                if last {
                    *slot = parsed;
                    return Ok(());
                }
                slot
            }
            _ => return Err(set_path(path, format!("`{here}` is not a table"))),
        };
    }
    Ok(())
}

/// The `domain.open` list (`x-`, `x+`, `y-`, `y+`, `z-`, `z+`) as the solver's flags, in
/// that order; `run` and `enhance` both read it here.
pub fn open_sides<S: AsRef<str>>(sides: &[S]) -> Result<[bool; 6], Error> {
    let mut open = [false; 6];
    for (i, s) in sides.iter().enumerate() {
        let s = s.as_ref();
        let k = ["x-", "x+", "y-", "y+", "z-", "z+"]
            .iter()
            .position(|n| *n == s)
            .ok_or_else(|| {
                key_err(
                    &format!("domain.open[{i}]"),
                    format!("`{s}` is not a side (x-, x+, y-, y+, z-, z+)"),
                )
            })?;
        open[k] = true;
    }
    Ok(open)
}

fn set_path(path: &str, reason: impl Into<String>) -> Error {
    Error::SetPath {
        path: path.to_string(),
        reason: reason.into(),
    }
}

/// `KEY: MSG`.
pub(super) fn key_err(key: &str, msg: impl std::fmt::Display) -> Error {
    Error::key(key, msg)
}

pub(super) fn positive(key: &str, v: f64) -> Result<f64, Error> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(key_err(
            key,
            format!("must be a finite number > 0, got {v}"),
        ))
    }
}

pub(super) fn finite3(key: &str, v: [f64; 3]) -> Result<[f32; 3], Error> {
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(key_err(
                &format!("{key}[{i}]"),
                format!("must be finite, got {x}"),
            ));
        }
    }
    Ok(v.map(|x| x as f32))
}

/// A box `[min, max]` that must lie in the domain and have positive extent.
pub(super) fn box_in_domain(
    key: &str,
    min: [f64; 3],
    max: [f64; 3],
    size: [f64; 3],
) -> Result<(), Error> {
    finite3(&format!("{key}.min"), min)?;
    finite3(&format!("{key}.max"), max)?;
    let tol = 1e-6 * size.iter().cloned().fold(0.0, f64::max);
    for a in 0..3 {
        if max[a] <= min[a] {
            return Err(must_exceed(key, a, max[a], min[a]));
        }
        if min[a] < -tol || min[a] > size[a] + tol {
            return Err(Error::OutsideDomain {
                key: format!("{key}.min[{a}]"),
                value: min[a],
                size: size[a],
            });
        }
        if max[a] > size[a] + tol || max[a] < -tol {
            return Err(Error::OutsideDomain {
                key: format!("{key}.max[{a}]"),
                value: max[a],
                size: size[a],
            });
        }
    }
    Ok(())
}

/// `KEY.max[a] = MAX must exceed KEY.min[a] = MIN`.
pub(super) fn must_exceed(key: &str, a: usize, max: impl ToString, min: impl ToString) -> Error {
    Error::KeyOrder {
        key: format!("{key}.max[{a}]"),
        value: max.to_string(),
        relation: "exceed",
        other: format!("{key}.min[{a}]"),
        other_value: min.to_string(),
    }
}
