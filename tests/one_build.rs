//! `cargo test` and `cargo build` share one build of the dependencies: every package in the
//! normal/build dependency tree has the same features whether or not the dev-dependencies take
//! part in the resolution. A difference (such as `bitflags/std`, which the dev-dependencies
//! turn on through `rustix`) makes the two commands compile naga, wgpu and everything above
//! them twice — minutes on a small machine.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Each package (`name version`) of the resolved tree and the feature sets it is built with
/// (one per build kind: a package built for host and target may differ).
fn features(edges: &str) -> BTreeMap<String, BTreeSet<String>> {
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml");
    let out = Command::new(env!("CARGO"))
        .args(["tree", "--locked", "--offline", "--manifest-path", manifest])
        .args(["--prefix", "none", "-e", edges, "-f", "{p} {f}"])
        .output()
        .expect("run cargo tree");
    assert!(
        out.status.success(),
        "cargo tree: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut map: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in String::from_utf8(out.stdout).unwrap().lines() {
        // Feature nodes (`name feature "x"`) are implied by the package lines.
        if line.contains(" feature \"") || line.trim().is_empty() {
            continue;
        }
        let line = line.trim_end_matches(" (*)");
        let mut w = line.splitn(3, ' ');
        let (name, version) = (w.next().unwrap(), w.next().unwrap_or(""));
        let rest = w.next().unwrap_or("").to_string();
        map.entry(format!("{name} {version}"))
            .or_default()
            .insert(rest);
    }
    map
}

#[test]
fn dev_dependencies_change_no_shared_package_features() {
    let build = features("features,normal,build");
    let test = features("features,normal,build,dev");
    assert!(build.len() > 50, "parsed only {} packages", build.len());
    let differ: Vec<String> = build
        .iter()
        .filter(|(p, f)| test.get(*p) != Some(f))
        .map(|(p, f)| format!("{p}: build {f:?}, test {:?}", test.get(p)))
        .collect();
    assert!(
        differ.is_empty(),
        "these packages are built twice (name them with the test's features under \
         [dependencies] in Cargo.toml):\n{}",
        differ.join("\n")
    );
}
