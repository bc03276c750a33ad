//! The layering check.
//!
//! The stack, bottom to top, with the only edges each crate may have into the
//! workspace. Anything else (an upward edge, or a sideways one that breaks an
//! invariant such as "the simulator does not see the mechanization") fails.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

/// Allowed workspace dependencies of each library crate (normal, dev and build).
pub const ALLOWED: &[(&str, &[&str])] = &[
    ("odoins-attitude", &[]),
    ("odoins-strapdown", &["odoins-attitude"]),
    // The odometer-aided INS vocabulary (Sample, SensorNoise, State) names the
    // strapdown's increment type.
    ("odoins-odometer", &["odoins-attitude", "odoins-strapdown"]),
    // Truth is generated independently of the mechanization and the filter.
    ("odoins-sim", &["odoins-attitude"]),
    (
        "odoins-observe",
        &["odoins-attitude", "odoins-strapdown", "odoins-odometer"],
    ),
    // No estimator may name the simulator, so truth cannot leak into it.
    (
        "odoins-filter",
        &[
            "odoins-attitude",
            "odoins-strapdown",
            "odoins-odometer",
            "odoins-observe",
        ],
    ),
    (
        "odoins",
        &[
            "odoins-attitude",
            "odoins-strapdown",
            "odoins-odometer",
            "odoins-sim",
            "odoins-observe",
            "odoins-filter",
        ],
    ),
];

/// Edges allowed only as `[dev-dependencies]`: an estimator's own unit tests may
/// drive it with simulated data, but its library code cannot name the simulator
/// (a dev-dependency is compiled for tests only), so no truth can leak in.
pub const DEV_ONLY_ALLOWED: &[(&str, &[&str])] = &[
    ("odoins-observe", &["odoins-sim"]),
    ("odoins-filter", &["odoins-sim"]),
];

/// One workspace dependency of a crate.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Edge {
    /// The package depended on.
    pub to: String,
    /// Whether it is only a `[dev-dependencies]` entry.
    pub dev_only: bool,
}

/// Source patterns that mean file I/O; only the integration crate may do it.
const IO_PATTERNS: &[&str] = &[
    "std::fs",
    "fs::File",
    "File::open",
    "File::create",
    "std::io::stdin",
];

/// A broken rule.
#[derive(Debug, PartialEq, Eq)]
pub struct Violation(pub String);

/// Checks the edges of a set of manifests (`package name → workspace deps`).
pub fn check_edges(deps: &BTreeMap<String, Vec<Edge>>) -> Vec<Violation> {
    let allowed: BTreeMap<&str, &[&str]> = ALLOWED.iter().copied().collect();
    let dev_allowed: BTreeMap<&str, &[&str]> = DEV_ONLY_ALLOWED.iter().copied().collect();
    let mut out = Vec::new();
    for (pkg, ds) in deps {
        let Some(ok) = allowed.get(pkg.as_str()) else {
            out.push(Violation(format!(
                "{pkg}: not in the layering table of xtask/src/tidy.rs"
            )));
            continue;
        };
        let dev_ok = dev_allowed.get(pkg.as_str()).copied().unwrap_or(&[]);
        for d in ds {
            let to = d.to.as_str();
            if ok.contains(&to) || (d.dev_only && dev_ok.contains(&to)) {
                continue;
            }
            let kind = if d.dev_only { " (dev)" } else { "" };
            out.push(Violation(format!(
                "{pkg} depends{kind} on {to}: not allowed (allowed: {ok:?}, dev-only: {dev_ok:?}); see ARCHITECTURE.md"
            )));
        }
    }
    out
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask sits in the workspace root")
        .to_path_buf()
}

fn workspace_deps(manifest: &toml::Table) -> Vec<Edge> {
    let mut out: Vec<Edge> = Vec::new();
    for section in ["dependencies", "build-dependencies", "dev-dependencies"] {
        if let Some(t) = manifest.get(section).and_then(|v| v.as_table()) {
            for (name, spec) in t {
                let pkg = spec
                    .as_table()
                    .and_then(|s| s.get("package"))
                    .and_then(|p| p.as_str())
                    .unwrap_or(name);
                let listed = out.iter().any(|e| e.to == pkg);
                if (pkg == "odoins" || pkg.starts_with("odoins-")) && !listed {
                    out.push(Edge {
                        to: pkg.to_string(),
                        dev_only: section == "dev-dependencies",
                    });
                }
            }
        }
    }
    out
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let p = e?.path();
        if p.is_dir() {
            rust_files(&p, out)?;
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    Ok(())
}

/// Runs the check over `crates/*`.
pub fn run() -> Result<()> {
    let root = workspace_root();
    let mut deps = BTreeMap::new();
    let mut violations = Vec::new();
    for e in std::fs::read_dir(root.join("crates"))? {
        let dir = e?.path();
        let path = dir.join("Cargo.toml");
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let manifest: toml::Table =
            toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
        let name = manifest
            .get("package")
            .and_then(|p| p.get("name"))
            .and_then(|n| n.as_str())
            .with_context(|| format!("{}: no package.name", path.display()))?
            .to_string();
        let folder = dir.file_name().and_then(|f| f.to_str()).unwrap_or_default();
        if folder != name {
            violations.push(Violation(format!(
                "crates/{folder}: folder name differs from package name {name}"
            )));
        }
        if name != "odoins" {
            let mut files = Vec::new();
            rust_files(&dir.join("src"), &mut files)?;
            for f in files {
                let src = std::fs::read_to_string(&f)?;
                for (i, line) in src.lines().enumerate() {
                    if let Some(p) = IO_PATTERNS.iter().find(|p| line.contains(*p)) {
                        violations.push(Violation(format!(
                            "{}:{}: file I/O (`{p}`) below the integration crate",
                            f.strip_prefix(&root).unwrap_or(&f).display(),
                            i + 1
                        )));
                    }
                }
            }
        }
        deps.insert(name, workspace_deps(&manifest));
    }
    violations.extend(check_edges(&deps));
    if violations.is_empty() {
        println!("tidy: {} crates, layering and I/O rules hold", deps.len());
        Ok(())
    } else {
        for v in &violations {
            eprintln!("tidy: {}", v.0);
        }
        bail!("{} layering violation(s)", violations.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edges(pairs: &[(&str, &[&str])], dev_only: bool) -> BTreeMap<String, Vec<Edge>> {
        pairs
            .iter()
            .map(|(p, d)| {
                let e = d.iter().map(|s| Edge {
                    to: s.to_string(),
                    dev_only,
                });
                (p.to_string(), e.collect())
            })
            .collect()
    }

    fn deps(pairs: &[(&str, &[&str])]) -> BTreeMap<String, Vec<Edge>> {
        edges(pairs, false)
    }

    #[test]
    fn the_table_itself_passes() {
        assert!(check_edges(&deps(ALLOWED)).is_empty());
        assert!(check_edges(&edges(DEV_ONLY_ALLOWED, true)).is_empty());
    }

    #[test]
    fn a_dev_only_edge_is_refused_as_a_normal_dependency() {
        let v = check_edges(&deps(DEV_ONLY_ALLOWED));
        assert_eq!(v.len(), DEV_ONLY_ALLOWED.len(), "{v:?}");
        assert!(v.iter().all(|x| x.0.contains("odoins-sim")));
        // And the simulator may not even dev-depend on the mechanization.
        let v = check_edges(&edges(&[("odoins-sim", &["odoins-strapdown"])], true));
        assert_eq!(v.len(), 1);
    }

    #[test]
    fn upward_and_leaking_edges_fail() {
        for (pkg, bad) in [
            ("odoins-attitude", "odoins-strapdown"),
            ("odoins-sim", "odoins-strapdown"),
            ("odoins-sim", "odoins-filter"),
            ("odoins-filter", "odoins-sim"),
            ("odoins-observe", "odoins-filter"),
            ("odoins-strapdown", "odoins"),
        ] {
            let v = check_edges(&deps(&[(pkg, &[bad])]));
            assert_eq!(v.len(), 1, "{pkg} -> {bad} should be refused");
            assert!(v[0].0.contains(bad));
        }
    }

    #[test]
    fn manifest_parsing_sees_dev_and_renamed_deps() {
        let m: toml::Table = toml::from_str(
            "[dependencies]\nfoo = { package = \"odoins-sim\", path = \"x\" }\n[dev-dependencies]\nodoins-filter = \"1\"\nserde = \"1\"\n",
        )
        .unwrap();
        let e = workspace_deps(&m);
        let got: Vec<(&str, bool)> = e.iter().map(|e| (e.to.as_str(), e.dev_only)).collect();
        assert_eq!(got, vec![("odoins-sim", false), ("odoins-filter", true)]);
        // A crate both in [dependencies] and [dev-dependencies] is a normal dependency.
        let m: toml::Table = toml::from_str(
            "[dev-dependencies]\nodoins-sim = \"1\"\n[dependencies]\nodoins-sim = \"1\"\n",
        )
        .unwrap();
        let e = workspace_deps(&m);
        assert_eq!(e.len(), 1);
        assert!(!e[0].dev_only);
    }

    #[test]
    fn the_real_workspace_passes() {
        run().unwrap();
    }
}
