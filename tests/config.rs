//! Configuration validation from the outside: every bad value (given with `--set` or in a
//! `--config` file) is refused before a run directory exists, with a message that names the
//! key and the allowed range; and a property test that feeds random values to every key
//! and finds either a clean error or episodes whose every number is finite.
// Without the `cli` feature the tests that run the binary, and their helpers, are left out.
#![cfg_attr(not(feature = "cli"), allow(unused))]

use std::path::Path;
use std::process::Output;
use std::sync::OnceLock;

use proptest::prelude::*;
use ulag::{Config, EpisodeSpec, Mode, Model, RunOptions};

#[cfg(feature = "cli")]
#[path = "common/cli.rs"]
mod cli_run;

#[cfg(feature = "cli")]
/// `ulag grid` for the smallest grid (one episode) into `dir/run`, with `extra` arguments.
fn tiny_grid(dir: &Path, extra: &[&str]) -> Output {
    let out = dir.join("run");
    let start = ["grid", "--out", cli_run::arg(&out)];
    cli_run::ulag(&[&start[..], &cli_run::one_cell("1"), &["--quiet"], extra].concat())
}

#[cfg(feature = "cli")]
/// The grid with `extra` must fail before writing anything, its stderr containing `needles`.
fn refused(dir: &Path, extra: &[&str], needles: &[&str]) {
    let o = tiny_grid(dir, extra);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{extra:?} should fail");
    assert!(!err.contains("panicked"), "{extra:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{extra:?}: stderr lacks {n:?}: {err}");
    }
    assert!(
        !dir.join("run").exists(),
        "{extra:?} created the run directory"
    );
}

/// Bad array elements: (key, TOML value, the index of the element the message names, the
/// range it states).
const BAD_ELEMENTS: &[(&str, &str, usize, &str)] = &[
    (
        "camera.position_m",
        "[nan, 0.5, 0.5]",
        0,
        "-10 ..= 10 metres",
    ),
    (
        "camera.position_m",
        "[0.35, 0.5, 1e30]",
        2,
        "-10 ..= 10 metres",
    ),
    ("camera.look_at_m", "[0, inf, 0]", 1, "-10 ..= 10 metres"),
    ("scene.place_xy_m", "[0, -inf]", 1, "-0.78 ..= 0.78 metres"),
    ("scene.workspace_center_m", "[nan, 0]", 0, "-0.64 ..= 0.64"),
    ("scene.robot_base_m", "[-0.6, 0, nan]", 2, "-1 ..= 1 metres"),
    (
        "robot.neutral_q_rad",
        "[0, 0.41, 0, -1.85, 0, 2.26, inf]",
        6,
        "-2.8973 ..= 2.8973 radians",
    ),
    (
        "gripper.hand_half_extents_m",
        "[0.03, nan, 0.03]",
        1,
        "0.005 ..= 0.3",
    ),
];

/// Bad values: (key, TOML value, the range the message states); the message names the key.
const BAD: &[(&str, &str, &str)] = &[
    ("icp.max_dist_m", "0", "0.001 ..= 0.5 metres"),
    ("icp.max_iters", "0", "an integer in 1 ..= 1000"),
    ("icp.tolerance", "-1e-6", "1e-12 ..= 0.01"),
    ("uar.lambda", "nan", "0 ..= 10"),
    ("uar.hover_max_m", "0.01", "0.03 ..= 0.2 metres"),
    ("uar.approach_max_m", "0.03", "0.002 ..= 0.02 metres"),
    ("pf.resample_frac", "2", "0 ..= 1"),
    ("pf.gate_sigma", "0", "1 ..= 100"),
    ("pf.obs_floor_xy_m", "0", "0.0001 ..= 0.1 metres"),
    ("pf.collapse_frac", "0.6", "0 ..= 0.5"),
    ("pf.particles", "0", "an integer in 64 ..= 128"),
    ("pf.particles", "256", "an integer in 64 ..= 128"),
    (
        "episode.max_ticks",
        "4000000",
        "an integer in 10 ..= 100000 ticks",
    ),
    ("camera.width_px", "4", "an integer in 8 ..= 8192 px"),
    // A range read from another key is stated whole, even for a value beyond its fixed end.
    (
        "gripper.max_width_m",
        "0.3",
        "0.045 ..= 0.2 metres (wider than the cube)",
    ),
    (
        "pf.collapse_frac",
        "nan",
        "0 ..= 0.5 a fraction of N (at most pf.resample_frac)",
    ),
];

/// Every bad value: (key, TOML value, the key or element the message names, the range).
fn bad_values() -> impl Iterator<Item = (&'static str, &'static str, String, &'static str)> {
    let elements = BAD_ELEMENTS
        .iter()
        .map(|&(key, value, i, range)| (key, value, format!("{key}[{i}]"), range));
    let scalars = BAD
        .iter()
        .map(|&(key, value, range)| (key, value, key.to_string(), range));
    elements.chain(scalars)
}

/// The `[section]` document setting `key` (`section.name`) to `value`.
fn toml_doc(key: &str, value: &str) -> String {
    let (section, name) = key.split_once('.').expect("section.key");
    format!("[{section}]\n{name} = {value}\n")
}

#[cfg(feature = "cli")]
#[test]
fn bad_values_are_refused_by_set_and_in_a_config_file_before_the_run_directory() {
    for (key, value, names, range) in bad_values() {
        let dir = tempfile::tempdir().unwrap();
        refused(
            dir.path(),
            &["--set", &format!("{key}={value}")],
            &[&names, range],
        );
        let file = dir.path().join("bad.toml");
        std::fs::write(&file, toml_doc(key, value)).unwrap();
        refused(
            dir.path(),
            &["--config", file.to_str().unwrap()],
            &[&names, range],
        );
    }
}

#[cfg(feature = "cli")]
#[test]
fn a_type_error_names_the_key_in_a_file_and_in_set() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("x.toml");
    std::fs::write(&file, "[scene]\ncube_edge_m = \"a\"\n").unwrap();
    let expected = format!(
        "{}: scene.cube_edge_m: invalid type: string \"a\", expected f64",
        file.display()
    );
    refused(
        dir.path(),
        &["--config", file.to_str().unwrap()],
        &[&expected],
    );
    std::fs::write(&file, "[pf]\nparticles = 1.5\n").unwrap();
    refused(
        dir.path(),
        &["--config", file.to_str().unwrap()],
        &["x.toml: pf.particles: "],
    );
    refused(
        dir.path(),
        &["--set", "scene.cube_edge_m=\"a\""],
        &["scene.cube_edge_m", "float"],
    );
}

#[test]
fn the_edges_of_the_new_ranges_are_accepted() {
    let mut c = Config::default();
    for ok in [
        "pf.particles=64",
        "pf.particles=128",
        "pf.resample_frac=1",
        "pf.gate_sigma=1",
        "icp.max_iters=1",
        "icp.max_dist_m=0.001",
        "uar.lambda=0",
        "uar.hover_max_m=0.03",
        "camera.position_m=[10, -10, 10]",
        "episode.max_ticks=100000",
    ] {
        c.set(ok).unwrap_or_else(|e| panic!("{ok}: {e}"));
    }
    Model::new(c).unwrap();
}

/// One scalar of the default config: its key, its element index inside an array key, and
/// its default value.
#[derive(Debug, Clone)]
struct Leaf {
    key: String,
    element: Option<usize>,
    default: toml::Value,
}

/// Every scalar of `Config::default().to_toml()`, array keys element by element.
fn leaves() -> &'static [Leaf] {
    static LEAVES: OnceLock<Vec<Leaf>> = OnceLock::new();
    LEAVES.get_or_init(|| {
        let doc: toml::Table = Config::default().to_toml().parse().unwrap();
        let mut out = Vec::new();
        for (section, table) in &doc {
            for (name, v) in table.as_table().expect("sections are tables") {
                let key = format!("{section}.{name}");
                match v {
                    toml::Value::Array(items) => {
                        for (i, d) in items.iter().enumerate() {
                            let (key, default) = (key.clone(), d.clone());
                            out.push(Leaf {
                                key,
                                element: Some(i),
                                default,
                            });
                        }
                    }
                    _ => out.push(Leaf {
                        key,
                        element: None,
                        default: v.clone(),
                    }),
                }
            }
        }
        out
    })
}

/// A value of category `kind` (0 NaN, 1 inf, 2 −inf, 3 huge, 4 tiny, 5 zero, 6 negative,
/// 7 `u32::MAX` or U(−1, 1), 8 ordinary: default × U(0.5, 2), 9 default × 10^U(−3, 3)) for
/// a scalar whose default is `default`, as TOML text; `u` ∈ [0, 1) draws within a category.
fn value_text(default: &toml::Value, kind: usize, u: f64) -> String {
    match (default, kind) {
        (toml::Value::Boolean(_), _) => (kind % 2 == 0).to_string(),
        // Text keys (a latency spec, an update policy): good and bad spellings of either.
        (toml::Value::String(_), _) => {
            let texts = [
                "fixed:66",
                "lognormal:100:0.5",
                "uniform:250:100",
                "normal:nan:1",
                "gamma:1",
                "",
                "every-frame",
                "once",
                "sometimes",
                "empirical:/no/such.csv",
            ];
            format!("{:?}", texts[(kind + (u * 10.0) as usize) % texts.len()])
        }
        (_, 0) => "nan".into(),
        (_, 1) => "inf".into(),
        (_, 2) => "-inf".into(),
        (_, 3) => "1e30".into(),
        (_, 4) => "1e-30".into(),
        (_, 5) => "0".into(),
        (toml::Value::Integer(d), 6) => (-1 - (*d as f64 * u) as i64).to_string(),
        (toml::Value::Integer(_), 7) => u32::MAX.to_string(),
        (toml::Value::Integer(d), 8) => ((*d as f64 * (0.5 + 1.5 * u)).round() as i64).to_string(),
        (toml::Value::Integer(d), _) => {
            ((*d as f64 * 10f64.powf(6.0 * u - 3.0)).round() as i64).to_string()
        }
        (toml::Value::Float(d), 6) => format!("{:?}", -(d.abs().max(1e-3)) * (0.5 + u)),
        (toml::Value::Float(_), 7) => format!("{:?}", 2.0 * u - 1.0),
        (toml::Value::Float(d), 8) => format!("{:?}", d * (0.5 + 1.5 * u)),
        (toml::Value::Float(d), _) => format!("{:?}", d * 10f64.powf(6.0 * u - 3.0)),
        (other, _) => panic!("unexpected config value {other:?}"),
    }
}

/// `leaf` set to `text` as a `KEY=VALUE` override (an array key gets its whole array).
fn assignment(leaf: &Leaf, text: &str) -> String {
    let value = match leaf.element {
        None => text.to_string(),
        Some(i) => {
            let doc: toml::Table = Config::default().to_toml().parse().unwrap();
            let (section, name) = leaf.key.split_once('.').unwrap();
            let items = doc[section][name].as_array().unwrap();
            let parts: Vec<String> = items
                .iter()
                .enumerate()
                .map(|(j, v)| {
                    if j == i {
                        text.to_string()
                    } else {
                        v.to_string()
                    }
                })
                .collect();
            format!("[{}]", parts.join(", "))
        }
    };
    format!("{}={value}", leaf.key)
}

/// Every number of `v` (walked through tables and arrays) is finite; `path` names the first
/// that is not. TOML keeps NaN and ±inf as floats (JSON would turn them into `null`, which
/// an absent optional field also gives) and leaves absent options out.
fn first_non_finite(v: &toml::Value, path: &str) -> Option<String> {
    match v {
        toml::Value::Float(x) if !x.is_finite() => Some(format!("{path} = {x}")),
        toml::Value::Table(t) => t
            .iter()
            .find_map(|(k, v)| first_non_finite(v, &format!("{path}.{k}"))),
        toml::Value::Array(a) => a
            .iter()
            .enumerate()
            .find_map(|(i, v)| first_non_finite(v, &format!("{path}[{i}]"))),
        _ => None,
    }
}

/// The config with `assignment` applied through `--set` semantics or a TOML document.
fn configured(assignment: &str, via_file: bool) -> ulag::Result<Config> {
    if via_file {
        let (key, value) = assignment.split_once('=').unwrap();
        Config::from_toml_str(&toml_doc(key, value), Path::new("prop.toml"))
    } else {
        let mut c = Config::default();
        c.set(assignment).map(|_| c)
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 128,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Any value at any key: a clean error, or one short episode per mode `uar-pf` and `icp`
    /// (shift 6 cm, lag 200 ms, seed 0) whose record holds only finite numbers.
    #[test]
    fn any_value_at_any_key_is_a_clean_error_or_a_finite_run(
        pick in 0usize..1_000_000,
        kind in 0usize..10,
        u in 0.0f64..1.0,
        via_file in any::<bool>(),
    ) {
        let leaf = &leaves()[pick % leaves().len()];
        let assignment = assignment(leaf, &value_text(&leaf.default, kind, u));
        // A refusal is clean if it names a key: the one set, or (for a cross-section rule such
        // as `uar.hover_max_m` ≥ `offsets.hover_m`) the key it conflicts with.
        let named = |e: &ulag::Error| {
            let m = e.to_string();
            m.contains(&leaf.key) || leaves().iter().any(|l| m.contains(&l.key))
        };
        let cfg = match configured(&assignment, via_file) {
            Ok(c) => c,
            Err(e) => {
                prop_assert!(named(&e), "{}: {}", assignment, e);
                return Ok(());
            }
        };
        let model = match Model::new(cfg) {
            Ok(m) => m,
            Err(e) => {
                prop_assert!(named(&e), "{}: {}", assignment, e);
                return Ok(());
            }
        };
        for mode in [Mode::UarPf, Mode::Icp] {
            let spec = EpisodeSpec::new(mode.clone(), 6.0, 200.0, 0, 0);
            if model.validate_spec(&spec).is_err() {
                continue;
            }
            let out = ulag::run_episode(&model, spec, &RunOptions::default());
            let out = out.map_err(|e| TestCaseError::fail(format!("{assignment}: {e}")))?;
            let record = toml::Value::try_from(&out.record).expect("record serialises");
            prop_assert_eq!(first_non_finite(&record, "record"), None, "{} ({:?})", assignment, mode);
        }
    }
}

#[test]
fn the_property_covers_every_key_and_every_array_element() {
    let keys: Vec<String> = leaves()
        .iter()
        .map(|l| match l.element {
            Some(i) => format!("{}[{i}]", l.key),
            None => l.key.clone(),
        })
        .collect();
    for k in [
        "camera.position_m[2]",
        "scene.place_xy_m[1]",
        "robot.neutral_q_rad[6]",
        "icp.max_iters",
        "uar.lambda",
        "pf.particles",
        "pf.resample_frac",
    ] {
        assert!(keys.iter().any(|x| x == k), "{k} missing from {keys:?}");
    }
    let n_scalars = Config::default()
        .to_toml()
        .lines()
        .filter(|l| l.contains(" = "))
        .count();
    assert!(
        keys.len() > n_scalars,
        "array elements are enumerated one by one"
    );
}

#[test]
fn the_finiteness_walk_finds_nan_and_inf_that_json_would_hide() {
    let mut m = std::collections::BTreeMap::new();
    m.insert("a", vec![1.0, f64::NAN]);
    let v = toml::Value::try_from(&m).unwrap();
    assert_eq!(first_non_finite(&v, "r").as_deref(), Some("r.a[1] = NaN"));
    m.insert("a", vec![f64::NEG_INFINITY]);
    let v = toml::Value::try_from(&m).unwrap();
    assert_eq!(first_non_finite(&v, "r").as_deref(), Some("r.a[0] = -inf"));
    assert_eq!(
        serde_json::to_value(f64::NAN).unwrap(),
        serde_json::Value::Null
    );
    m.insert("a", vec![0.5]);
    assert_eq!(
        first_non_finite(&toml::Value::try_from(&m).unwrap(), "r"),
        None
    );
}
