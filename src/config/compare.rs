//! Comparing configs key by key: what a resume checks, and what its error names.

use super::TrainConfig;

/// The first key (as a dotted TOML path, `algo.value_steps`) whose value differs between `a`
/// and `b`, leaving out the top-level keys in `ignore`; `None` when they agree.
pub fn first_difference(a: &TrainConfig, b: &TrainConfig, ignore: &[&str]) -> Option<String> {
    fn walk(a: &toml::Value, b: &toml::Value, path: &str, ignore: &[&str]) -> Option<String> {
        match (a, b) {
            (toml::Value::Table(x), toml::Value::Table(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                keys.into_iter().find_map(|k| {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    if ignore.contains(&p.as_str()) {
                        return None;
                    }
                    match (x.get(k), y.get(k)) {
                        (Some(u), Some(v)) => walk(u, v, &p, ignore),
                        _ => Some(p),
                    }
                })
            }
            _ if a == b => None,
            _ => Some(path.to_string()),
        }
    }
    let value = |c: &TrainConfig| toml::Value::try_from(c).expect("config serialises to TOML");
    walk(&value(a), &value(b), "", ignore)
}

/// The value of the dotted `key` of `config` (from [`first_difference`]), as TOML text.
pub fn value_of(config: &TrainConfig, key: &str) -> String {
    let mut v = toml::Value::try_from(config).expect("config serialises to TOML");
    for part in key.split('.') {
        v = match v.get(part) {
            Some(x) => x.clone(),
            None => return "(absent)".into(),
        };
    }
    v.to_string()
}
