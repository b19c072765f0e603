//! How a run was made: the resolved case (after `--set` overrides) as TOML, and a fingerprint
//! of the keys that change the physics. A checkpoint carries both, so that a restart with a
//! different material, lattice or time step is refused with the first differing key, and
//! every output directory holds the `case.toml` that reproduces it.

use crate::case::Case;
use crate::error::{Error, Result};

/// The keys (dotted prefixes) of a case that do not change the state a run computes: its
/// name, the output schedule and the gauges, the end time (a restart may run further), the parallel and
/// neighbour-search settings documented as not changing the results, and the aliases.
pub const NON_PHYSICS_KEYS: &[&str] = &[
    "version",
    "name",
    "output",
    "gauge",
    "time.end",
    "parallel",
    "neighbour.skin",
    "neighbour.families",
    "neighbour.bond_table",
    "aliases",
];

/// The resolved case of a run and the fingerprint of its physics.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CaseRecord {
    /// The resolved case as TOML (every key, defaults included).
    pub toml: String,
    /// FNV-1a 64 of the physics keys and values ([`physics_keys`]).
    pub fingerprint: u64,
}

/// One key whose value differs between two cases (`None`: the key is absent on that side).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Change {
    /// Dotted key, e.g. `material.0.youngs_modulus`.
    pub key: String,
    /// The value in the earlier (checkpointed) case.
    pub before: Option<String>,
    /// The value in the current case.
    pub after: Option<String>,
}

impl std::fmt::Display for Change {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let show = |v: &Option<String>| v.clone().unwrap_or_else(|| "(absent)".into());
        write!(
            f,
            "{}: {} -> {}",
            self.key,
            show(&self.before),
            show(&self.after)
        )
    }
}

/// The resolved case as TOML text (every key, defaults included; no comment).
pub fn case_toml(case: &Case) -> Result<String> {
    toml::to_string(case).map_err(|e| Error::Output(format!("cannot write the case as TOML: {e}")))
}

pub use crate::io::codec::fnv1a;

/// Every leaf of a TOML tree as (dotted key, value), in the tree's order; array entries are
/// indexed (`region.1.spacing`), arrays of plain values are leaves.
fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
    let key = |k: &str| {
        if prefix.is_empty() {
            k.to_string()
        } else {
            format!("{prefix}.{k}")
        }
    };
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                flatten(&key(k), x, out);
            }
        }
        toml::Value::Array(a) if a.iter().any(|x| x.is_table()) => {
            for (i, x) in a.iter().enumerate() {
                flatten(&key(&i.to_string()), x, out);
            }
        }
        other => out.push((prefix.to_string(), other.to_string())),
    }
}

fn is_physics(key: &str) -> bool {
    !NON_PHYSICS_KEYS
        .iter()
        .any(|p| key == *p || key.starts_with(&format!("{p}.")))
}

/// The physics keys of a case TOML text as (dotted key, value), in order.
pub fn physics_keys(toml_text: &str) -> Result<Vec<(String, String)>> {
    let v: toml::Value = toml_text
        .parse::<toml::Table>()
        .map(toml::Value::Table)
        .map_err(|e| Error::Output(format!("the recorded case is not valid TOML: {e}")))?;
    let mut all = Vec::new();
    flatten("", &v, &mut all);
    all.retain(|(k, _)| is_physics(k));
    Ok(all)
}

impl CaseRecord {
    /// The record of a case.
    pub fn of(case: &Case) -> Result<Self> {
        Self::from_toml(case_toml(case)?)
    }

    /// The record of a resolved case given as TOML text (as stored in a checkpoint).
    pub fn from_toml(toml: String) -> Result<Self> {
        let mut text = String::new();
        for (k, v) in physics_keys(&toml)? {
            text.push_str(&k);
            text.push('=');
            text.push_str(&v);
            text.push('\n');
        }
        Ok(CaseRecord {
            fingerprint: fnv1a(text.as_bytes()),
            toml,
        })
    }

    /// The physics keys whose values differ from `self` (the earlier case) to `now`: first
    /// the keys of `now` in its order, then the keys only `self` has. Empty when the
    /// fingerprints agree.
    pub fn changes_to(&self, now: &CaseRecord) -> Result<Vec<Change>> {
        if self.fingerprint == now.fingerprint {
            return Ok(Vec::new());
        }
        let before = physics_keys(&self.toml)?;
        let after = physics_keys(&now.toml)?;
        let find = |list: &[(String, String)], k: &str| {
            list.iter().find(|(x, _)| x == k).map(|(_, v)| v.clone())
        };
        let mut out = Vec::new();
        for (k, v) in &after {
            let b = find(&before, k);
            if b.as_deref() != Some(v.as_str()) {
                out.push(Change {
                    key: k.clone(),
                    before: b,
                    after: Some(v.clone()),
                });
            }
        }
        for (k, v) in &before {
            if find(&after, k).is_none() {
                out.push(Change {
                    key: k.clone(),
                    before: Some(v.clone()),
                    after: None,
                });
            }
        }
        Ok(out)
    }
}

/// The text of `case.toml`: a header saying what it is, then the resolved case, with mesh
/// paths made relative to the working directory of the run (so that `pdsph run case.toml`
/// from there reproduces the run).
pub fn case_toml_file(case: &Case, source: &str) -> Result<String> {
    let mut c = case.clone();
    for r in c.regions.iter_mut() {
        if let Some(f) = r.file.as_mut() {
            *f = case.mesh_path(f).display().to_string();
        }
    }
    Ok(format!(
        "# The case as run by pdsph {} (from {source}, after --set overrides), every key\n\
         # with its value in force. `pdsph run case.toml` (from the directory the run was\n\
         # started in) runs it again.\n{}",
        env!("CARGO_PKG_VERSION"),
        case_toml(&c)?
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(sets: &[&str]) -> Case {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Case::from_str_with("tnt", crate::DEFAULT_CASE_TEXT, &sets).unwrap()
    }

    #[test]
    fn the_resolved_case_reads_back_as_the_same_case() {
        let c = case(&["material.0.youngs_modulus=1.2345e8", "time.dt=3e-8"]);
        let text = case_toml(&c).unwrap();
        let back = Case::from_str_with("back", &text, &[]).unwrap();
        assert_eq!(case_toml(&back).unwrap(), text);
        assert_eq!(back.materials[0].youngs_modulus, Some(1.2345e8));
        assert_eq!(back.time.dt, 3e-8);
    }

    #[test]
    fn fingerprints_see_physics_keys_only() {
        let a = CaseRecord::of(&case(&[])).unwrap();
        let b = CaseRecord::of(&case(&["time.end=1e-3", "output.interval=1e-6"])).unwrap();
        assert_eq!(a.fingerprint, b.fingerprint);
        assert!(a.changes_to(&b).unwrap().is_empty());
        let c = CaseRecord::of(&case(&["material.0.youngs_modulus=1e9"])).unwrap();
        assert_ne!(a.fingerprint, c.fingerprint);
        let ch = a.changes_to(&c).unwrap();
        assert_eq!(ch.len(), 1, "{ch:?}");
        assert_eq!(ch[0].key, "material.0.youngs_modulus");
        assert_eq!(ch[0].after.as_deref(), Some("1000000000.0"));
    }
}
