//! The binary without the `training` feature links no Burn crate and not
//! `weldsight-train` (issue 20: the station runs from a build without the
//! training stack). The normal-dependency graph of the root package is read
//! with `cargo tree`, once with the default features (where Burn must be:
//! the check would pass in silence if the graph could not be read) and once
//! with `--no-default-features` (where no Burn crate may be). Adding Burn
//! back to a crate the binary needs without `training` fails this test.

use std::collections::BTreeSet;
use std::process::Command;

mod common;

use common::{TestResult, describe};

/// The crates (names only) of the root package's normal-dependency graph.
fn normal_graph(extra: &[&str]) -> Result<BTreeSet<String>, Box<dyn std::error::Error>> {
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml");
    let o = Command::new(env!("CARGO"))
        .args(["tree", "--offline", "--manifest-path", manifest, "-p", "weldsight", "-e", "normal"])
        .args(["--prefix", "none", "--format", "{p}"])
        .args(extra)
        .output()?;
    assert!(o.status.success(), "cargo tree failed: {}", describe(&o));
    let text = String::from_utf8(o.stdout)?;
    Ok(text.lines().filter_map(|l| l.split_whitespace().next()).map(str::to_string).collect())
}

fn burn_crates(graph: &BTreeSet<String>) -> Vec<&String> {
    graph.iter().filter(|c| c.as_str() == "burn" || c.starts_with("burn-") || c.as_str() == "weldsight-train").collect()
}

#[test]
fn without_training_the_binary_links_no_burn_crate() -> TestResult {
    let full = normal_graph(&[])?;
    assert!(full.contains("burn") && full.contains("weldsight-train"), "the default build trains: {full:?}");
    let lean = normal_graph(&["--no-default-features"])?;
    for needed in ["weldsight-infer", "weldsight-data", "weldsight-features", "ort", "clap", "indicatif"] {
        assert!(lean.contains(needed), "{needed} missing from the build without training: {lean:?}");
    }
    let burn = burn_crates(&lean);
    assert!(burn.is_empty(), "the build without `training` links {burn:?}");
    Ok(())
}
