//! Loading a config: TOML files (every key optional), `section.key=value` overrides, and the
//! known-key and per-key type checks that make every error name its key.

use std::path::Path;

use super::Config;
use crate::error::{Error, Result};

impl Config {
    /// Parse a TOML document (missing keys keep their defaults) and validate it; every error
    /// names `origin`, the file the document came from.
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<Self> {
        let table: toml::Table =
            text.parse()
                .map_err(|e: toml::de::Error| Error::ConfigSyntax {
                    path: origin.to_path_buf(),
                    message: e.to_string(),
                })?;
        let defaults = toml::Value::try_from(Config::default()).expect("default config serialises");
        check_known_keys(&toml::Value::Table(table.clone()), &defaults, "")?;
        let given = toml::Value::Table(table);
        let cfg: Config = given.clone().try_into().map_err(|e: toml::de::Error| {
            let (key, message) = first_type_error(&given, &defaults, "", &defaults)
                .unwrap_or_else(|| ("(the document)".to_string(), e.message().to_string()));
            Error::ConfigFileType {
                path: origin.to_path_buf(),
                key,
                message,
            }
        })?;
        cfg.validate().map_err(|cause| Error::InFile {
            path: origin.to_path_buf(),
            cause: Box::new(cause),
        })?;
        Ok(cfg)
    }

    /// Load and validate a TOML file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_toml_str(&text, path)
    }

    /// The config as a TOML document.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("config serialises to TOML")
    }

    /// Apply one `section.key=value` override (value in TOML syntax; bare words are taken
    /// as strings), then validate.
    pub fn set(&mut self, assignment: &str) -> Result<()> {
        let (key, raw) = assignment
            .split_once('=')
            .ok_or_else(|| Error::BadOverride(assignment.to_string()))?;
        let key = key.trim();
        let raw = raw.trim();
        if key.is_empty() {
            return Err(Error::BadOverride(assignment.to_string()));
        }
        let mut root = toml::Value::try_from(&*self).expect("config serialises");
        let path: Vec<&str> = key.split('.').collect();
        let mut node = &mut root;
        for (i, part) in path.iter().enumerate() {
            let table = node.as_table_mut().ok_or_else(|| Error::UnknownKey {
                key: key.to_string(),
                known: "(a value, not a section)".into(),
            })?;
            if !table.contains_key(*part) {
                return Err(Error::UnknownKey {
                    key: key.to_string(),
                    known: known_keys(table, &path[..i].join(".")),
                });
            }
            node = table.get_mut(*part).expect("checked above");
        }
        *node = replacement(node, key, raw)?;
        let cfg: Config = root
            .try_into()
            .map_err(|e: toml::de::Error| Error::ConfigType {
                key: key.to_string(),
                message: e.message().to_string(),
            })?;
        cfg.validate()?;
        *self = cfg;
        Ok(())
    }
}

fn known_keys(table: &toml::Table, prefix: &str) -> String {
    table
        .keys()
        .map(|k| {
            if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Every key of `given` must exist in `reference` (recursively through tables).
fn check_known_keys(given: &toml::Value, reference: &toml::Value, prefix: &str) -> Result<()> {
    if let (Some(g), Some(r)) = (given.as_table(), reference.as_table()) {
        for (k, v) in g {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match r.get(k) {
                None => {
                    return Err(Error::UnknownKey {
                        key: path,
                        known: known_keys(r, prefix),
                    })
                }
                Some(rv) => check_known_keys(v, rv, &path)?,
            }
        }
    }
    Ok(())
}

/// The first key of `given` (a TOML document checked by [`check_known_keys`]) whose value
/// does not deserialise: each leaf in turn replaces its default in `root` (the default
/// config as TOML), so the error names the key, e.g. `("scene.cube_edge_m", "invalid type:
/// string \"a\", expected f64")`. `None` if every leaf deserialises on its own.
fn first_type_error(
    given: &toml::Value,
    reference: &toml::Value,
    prefix: &str,
    root: &toml::Value,
) -> Option<(String, String)> {
    if let (Some(g), Some(_)) = (given.as_table(), reference.as_table()) {
        return g.iter().find_map(|(k, v)| {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            first_type_error(v, reference.get(k)?, &path, root)
        });
    }
    let mut doc = root.clone();
    let mut node = &mut doc;
    for part in prefix.split('.') {
        node = node.as_table_mut()?.get_mut(part)?;
    }
    *node = given.clone();
    doc.try_into::<Config>()
        .err()
        .map(|e| (prefix.to_string(), e.message().to_string()))
}

/// The value `raw` (TOML syntax) gives config key `key`, whose value is now `old`: of
/// `old`'s type ([`coerce_like`]), else [`Error::ConfigType`] saying why not. A value TOML
/// cannot parse is taken as a bare string (for string keys); for any other key the parser's
/// complaint is kept for the message. A section (a table of keys) is set one key at a time.
fn replacement(old: &toml::Value, key: &str, raw: &str) -> Result<toml::Value> {
    let refuse = |message| Error::ConfigType {
        key: key.to_string(),
        message,
    };
    if let Some(table) = old.as_table() {
        let keys = known_keys(table, key);
        return Err(refuse(format!(
            "a section, not one key; set its keys one at a time ({key}.KEY=VALUE): {keys}"
        )));
    }
    let (parsed, parse_err) = match format!("v = {raw}").parse::<toml::Table>() {
        Ok(mut t) => (t.remove("v").expect("one key"), None),
        Err(e) => (
            toml::Value::String(raw.to_string()),
            Some(e.message().to_string()),
        ),
    };
    coerce_like(old, parsed).map_err(|why| {
        refuse(match parse_err {
            Some(e) => format!("`{raw}` {why} ({e})"),
            None => format!("`{raw}` {why}"),
        })
    })
}

/// Convert `new` to the type of `old` where TOML would accept it (integer for a float);
/// else why not, as the rest of a sentence about `new`: "is not a float", "has 2 items;
/// expected an array of 3 floats", "has item 3 `\"a\"`, which is not a float".
fn coerce_like(old: &toml::Value, new: toml::Value) -> std::result::Result<toml::Value, String> {
    use toml::Value as V;
    match (old, new) {
        (V::Float(_), V::Integer(i)) => Ok(V::Float(i as f64)),
        (V::Float(_), n @ V::Float(_)) => Ok(n),
        (V::Integer(_), n @ V::Integer(_)) => Ok(n),
        (V::Boolean(_), n @ V::Boolean(_)) => Ok(n),
        (V::String(_), n @ V::String(_)) => Ok(n),
        (V::Array(o), V::Array(n)) if o.len() != n.len() => Err(format!(
            "has {} items; expected {}",
            n.len(),
            a_value_like(old)
        )),
        (V::Array(o), V::Array(n)) => {
            let items = o.iter().zip(n).enumerate().map(|(i, (a, b))| {
                let shown = b.to_string();
                coerce_like(a, b)
                    .map_err(|why| format!("has item {} `{shown}`, which {why}", i + 1))
            });
            items.collect::<std::result::Result<_, _>>().map(V::Array)
        }
        _ => Err(format!("is not {}", a_value_like(old))),
    }
}

/// A value of `v`'s type, with its article: "a float", "an integer", "an array of 3 floats".
fn a_value_like(v: &toml::Value) -> String {
    if let Some(items) = v.as_array() {
        let types: Vec<&str> = items.iter().map(toml::Value::type_str).collect();
        if let Some(ty) = types.first().filter(|t| types.iter().all(|x| x == *t)) {
            return format!("an array of {} {ty}s", items.len());
        }
    }
    let ty = v.type_str();
    let article = if ty.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    };
    format!("{article} {ty}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_validates_and_round_trips_through_toml() {
        let c = Config::default();
        c.validate().unwrap();
        let back = Config::from_toml_str(&c.to_toml(), Path::new("mem")).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn partial_file_keeps_defaults() {
        let c = Config::from_toml_str("[servo]\nmax_step_m = 0.002\n", Path::new("mem")).unwrap();
        assert_eq!(c.servo.max_step_m, 0.002);
        assert_eq!(c.servo.rate_hz, 100.0);
    }

    #[test]
    fn set_overrides_one_key_and_coerces_integers() {
        let mut c = Config::default();
        c.set("servo.max_step_m=0.004").unwrap();
        assert_eq!(c.servo.max_step_m, 0.004);
        c.set("guard.tau_xy_m=1").unwrap();
        assert_eq!(c.guard.tau_xy_m, 1.0);
        c.set("two_stage.enabled=false").unwrap();
        assert!(!c.two_stage.enabled);
    }

    #[test]
    fn errors_name_the_key() {
        let mut c = Config::default();
        let e = c.set("servo.max_step_m 0.1").unwrap_err().to_string();
        assert_eq!(
            e,
            "override `servo.max_step_m 0.1` is not of the form section.key=value (e.g. servo.max_step_m=0.003)"
        );
        let e = c.set("servo.max_stepp=0.1").unwrap_err().to_string();
        assert!(
            e.contains("servo.max_stepp") && e.contains("servo.max_step_m"),
            "{e}"
        );
        let e = c.set("servo.max_step_m=-1").unwrap_err().to_string();
        assert!(
            e.contains("servo.max_step_m") && e.contains("0.0001 ..= 0.05"),
            "{e}"
        );
        let e = c.set("servo.max_step_m=fast").unwrap_err().to_string();
        assert!(e.contains("servo.max_step_m") && e.contains("float"), "{e}");
        // The TOML parser's reason is kept, with the right article.
        let e = c.set("servo.max_step_m=1e400").unwrap_err().to_string();
        assert!(
            e.contains("is not a float") && e.contains("overflow"),
            "{e}"
        );
        let e = c.set("camera.position_m=[0,0").unwrap_err().to_string();
        assert!(
            e.contains("is not an array") && e.contains("unclosed"),
            "{e}"
        );
        let e = Config::from_toml_str("[sensor]\nnoise = 1\n", Path::new("f.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("sensor.noise"), "{e}");
        let e = Config::from_toml_str("[sensor\n", Path::new("f.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("f.toml") && e.contains("malformed"), "{e}");
        assert_eq!(
            c,
            Config::default(),
            "failed overrides leave the config unchanged"
        );
    }

    #[test]
    fn a_wrong_array_or_a_section_set_whole_says_what_is_wrong() {
        let mut c = Config::default();
        // An array of the wrong length or with an item of the wrong type says which; a
        // section is set key by key.
        let e = c.set("camera.position_m=[1,2]").unwrap_err().to_string();
        assert_eq!(
            e,
            "config key `camera.position_m`: `[1,2]` has 2 items; expected an array of 3 floats"
        );
        let e = c
            .set("camera.position_m=[1,2,\"a\"]")
            .unwrap_err()
            .to_string();
        assert!(
            e.ends_with("has item 3 `\"a\"`, which is not a float"),
            "{e}"
        );
        for section in ["servo={max_step_m=0.004}", "servo=3"] {
            let e = c.set(section).unwrap_err().to_string();
            assert!(
                e.starts_with("config key `servo`: a section, not one key")
                    && e.contains("servo.max_step_m, servo.rate_hz"),
                "{e}"
            );
        }
    }

    #[test]
    fn a_type_error_in_a_file_names_the_file_and_the_key() {
        let e = Config::from_toml_str("[scene]\ncube_edge_m = \"a\"\n", Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert_eq!(
            e, "x.toml: scene.cube_edge_m: invalid type: string \"a\", expected f64",
            "{e}"
        );
        let e = Config::from_toml_str("[camera]\nposition_m = [1, 2]\n", Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("x.toml: camera.position_m: "), "{e}");
        let e = Config::from_toml_str("scene = 3\n", Path::new("x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("x.toml: scene: invalid type"), "{e}");
        let c = Config::from_toml_str("[scene]\ncube_edge_m = 0\n", Path::new("x.toml"));
        let e = c.unwrap_err().to_string();
        assert!(
            e.starts_with("x.toml: `scene.cube_edge_m` = 0 is out of range")
                && e.contains("0.01 ..= 0.08"),
            "{e}"
        );
    }
}
