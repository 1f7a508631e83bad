//! `cargo build` and `cargo test` must resolve every shared dependency with the same features
//! (Cargo.toml, "tests'"): where they differ, each builds its own copy of that crate and of
//! everything above it, cpmem included, which costs a cold CI run minutes.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// `package version` → its feature lists, as `cargo tree` resolves them with these edges (a
/// package built for the host and for the target can have one of each).
fn resolved(edges: &str) -> BTreeMap<String, BTreeSet<String>> {
    let out = Command::new(env!("CARGO"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["tree", "--locked", "--prefix", "none"])
        .args(["--edges", edges, "--format", "{p}|{f}"])
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut packages: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in String::from_utf8(out.stdout)
        .expect("cargo tree prints UTF-8")
        .lines()
    {
        let Some((package, features)) = line.trim_end_matches(" (*)").split_once('|') else {
            continue;
        };
        // "name vX.Y.Z" (a path dependency adds its path)
        let package = package.split(" (").next().unwrap_or(package);
        packages
            .entry(package.to_owned())
            .or_default()
            .insert(features.to_owned());
    }
    packages
}

#[test]
fn the_service_and_its_tests_resolve_shared_dependencies_alike() {
    let build = resolved("normal,build");
    let test = resolved("normal,build,dev");
    assert!(
        build.len() > 100,
        "cargo tree listed {} packages",
        build.len()
    );
    let differing: Vec<String> = build
        .iter()
        .filter_map(|(package, features)| {
            let in_tests = test.get(package)?;
            (in_tests != features)
                .then(|| format!("{package}: build {features:?}, test {in_tests:?}"))
        })
        .collect();
    assert!(
        differing.is_empty(),
        "enable the test build's features in Cargo.toml's [dependencies] too:\n{}",
        differing.join("\n")
    );
}
