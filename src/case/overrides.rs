//! `--set key=value` overrides and the short names of a case's `[aliases]` table, applied to
//! the parsed TOML tree before it becomes a [`super::Case`], so that an override is checked
//! exactly like a key in the file.

/// Applies one `key=value` override to a parsed case. Keys are dotted paths; a number
/// indexes an array of tables (`region.0.spacing=0.002`, `time.end=1e-5`). The value is read
/// as a TOML value (`1e-5`, `true`, `[0.0, 1.0]`, `"rtree"`), or as a bare string.
pub fn apply_override(tree: &mut toml::Value, set: &str) -> std::result::Result<(), String> {
    let (key, value) = set
        .split_once('=')
        .ok_or_else(|| format!("--set {set:?}: expected key=value"))?;
    let key = key.trim();
    let value = value.trim();
    let parsed: toml::Value = match format!("v = {value}").parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").unwrap(),
        Err(_) => toml::Value::String(value.to_string()),
    };
    // a short name declared in the case's [aliases] table stands for its full key, or for
    // the keys of one of its choices
    let aliased = match tree.get("aliases").and_then(|a| a.get(key)) {
        Some(toml::Value::String(full)) if tree.get(key).is_none() => Some(full.clone()),
        Some(toml::Value::Table(choices)) if tree.get(key).is_none() => {
            let choice = match &parsed {
                toml::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            let Some(toml::Value::Table(sets)) = choices.get(&choice) else {
                let names: Vec<&str> = choices.keys().map(|s| s.as_str()).collect();
                return Err(format!(
                    "--set {key}={value}: {value:?} is not one of this case's choices for {key}: {}",
                    names.join(", ")
                ));
            };
            let sets: Vec<String> = sets.iter().map(|(k, v)| format!("{k}={v}")).collect();
            for s in sets {
                apply_override(tree, &s).map_err(|e| format!("--set {key}={value}: {e}"))?;
            }
            return Ok(());
        }
        _ => None,
    };
    let key = aliased.as_deref().unwrap_or(key);
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("--set {set:?}: empty key segment"));
    }
    let mut cur: &mut toml::Value = tree;
    for (n, part) in parts.iter().enumerate() {
        let last = n + 1 == parts.len();
        match cur {
            toml::Value::Table(t) => {
                if last {
                    t.insert(part.to_string(), parsed);
                    return Ok(());
                }
                cur = t
                    .entry(part.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            }
            toml::Value::Array(a) => {
                let i: usize = part.parse().map_err(|_| {
                    format!("--set {key}: {part:?} must be an index into the array")
                })?;
                let len = a.len();
                let slot = a.get_mut(i).ok_or_else(|| {
                    format!("--set {key}: index {i} is out of range (the array has {len} entries)")
                })?;
                if last {
                    *slot = parsed;
                    return Ok(());
                }
                cur = slot;
            }
            _ => return Err(format!("--set {key}: {part:?} is not inside a table")),
        }
    }
    Ok(())
}
