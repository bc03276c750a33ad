//! The layering check, and the checks that keep the documentation's paths true.
//!
//! - The stack, bottom to top, with the only edges each crate may have into
//!   the workspace. Anything else (an upward edge, or a sideways one that
//!   breaks an invariant such as "the simulator does not see the
//!   mechanization") fails.
//! - A declared workspace dependency (normal or dev) that no source of the
//!   package uses fails: an unused edge still constrains the layering and the
//!   build order, and hides what a crate really needs.
//! - No file I/O below the integration crate.
//! - ARCHITECTURE.md's equation table ([`equations`]).

mod equations;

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
    // No estimator may name the simulator, so truth cannot leak into it. The
    // filter takes its TYPE1 windows as plain sample ranges, so it does not
    // need the observability analysis either.
    (
        "odoins-filter",
        &["odoins-attitude", "odoins-strapdown", "odoins-odometer"],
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
    // The Python bindings see only the integration crate's in-memory API.
    ("odoins-py", &["odoins"]),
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
    /// The name the sources use for it: the manifest key with `-` as `_`
    /// (differs from `to` for a renamed dependency).
    pub name: String,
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
                        name: name.replace('-', "_"),
                        dev_only: section == "dev-dependencies",
                    });
                }
            }
        }
    }
    out
}

/// Whether `src` uses the crate `name` (a Rust identifier): as the first
/// segment of a path (`name::…`, also in doc links and doctests) or after
/// `use`/`extern crate` (`use name as x;`).
pub fn uses_crate(src: &str, name: &str) -> bool {
    let is_ident = |c: char| c.is_alphanumeric() || c == '_';
    let mut from = 0;
    while let Some(i) = src[from..].find(name).map(|i| i + from) {
        from = i + name.len();
        let before = src[..i].chars().next_back();
        if before.is_some_and(|c| is_ident(c) || c == ':') {
            continue;
        }
        if src[from..].starts_with(|c: char| is_ident(c)) {
            continue;
        }
        let after = src[from..].trim_start();
        let prev_word = src[..i]
            .trim_end()
            .rsplit(|c: char| !is_ident(c))
            .next()
            .unwrap_or_default();
        if after.starts_with("::") || prev_word == "use" || prev_word == "crate" {
            return true;
        }
    }
    false
}

/// The declared edges of `pkg` that none of its `sources` uses.
pub fn unused_edges(pkg: &str, edges: &[Edge], sources: &[String]) -> Vec<Violation> {
    edges
        .iter()
        .filter(|e| !sources.iter().any(|s| uses_crate(s, &e.name)))
        .map(|e| {
            let kind = if e.dev_only { "dev-dependency" } else { "dependency" };
            Violation(format!(
                "{pkg}: declares a {kind} on {} but no source of the package uses `{}` (src/, tests/, benches/, examples/, doc comments): remove the edge",
                e.to, e.name
            ))
        })
        .collect()
}

/// Every `.rs` file under `dir` (sources, tests, benches, examples, build
/// script), skipping build output and hidden directories.
fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let p = e?.path();
        let name = p.file_name().and_then(|f| f.to_str()).unwrap_or_default();
        if p.is_dir() {
            if name != "target" && !name.starts_with('.') {
                rust_files(&p, out)?;
            }
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
    Ok(())
}

/// The package directories of the workspace (`members`, with `dir/*` expanded).
fn member_dirs(root: &Path) -> Result<Vec<PathBuf>> {
    let text = std::fs::read_to_string(root.join("Cargo.toml"))?;
    let manifest: toml::Table = toml::from_str(&text).context("parsing Cargo.toml")?;
    let members = manifest
        .get("workspace")
        .and_then(|w| w.get("members"))
        .and_then(|m| m.as_array())
        .context("Cargo.toml: no workspace.members")?;
    let mut out = Vec::new();
    for m in members.iter().filter_map(|m| m.as_str()) {
        if let Some(parent) = m.strip_suffix("/*") {
            let mut dirs: Vec<PathBuf> = std::fs::read_dir(root.join(parent))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.join("Cargo.toml").is_file())
                .collect();
            dirs.sort();
            out.extend(dirs);
        } else {
            out.push(root.join(m));
        }
    }
    Ok(out)
}

fn package_name(dir: &Path) -> Result<(String, toml::Table)> {
    let path = dir.join("Cargo.toml");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let manifest: toml::Table =
        toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let name = manifest
        .get("package")
        .and_then(|p| p.get("name"))
        .and_then(|n| n.as_str())
        .with_context(|| format!("{}: no package.name", path.display()))?
        .to_string();
    Ok((name, manifest))
}

/// Runs every check over the workspace.
pub fn run() -> Result<()> {
    let root = workspace_root();
    let mut deps = BTreeMap::new();
    let mut violations = Vec::new();
    let crates_dir = root.join("crates");
    let mut packages = 0;
    for dir in member_dirs(&root)? {
        let (name, manifest) = package_name(&dir)?;
        packages += 1;
        let mut files = Vec::new();
        rust_files(&dir, &mut files)?;
        let mut sources = Vec::with_capacity(files.len());
        for f in &files {
            sources.push(
                std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?,
            );
        }
        let edges = workspace_deps(&manifest);
        violations.extend(unused_edges(&name, &edges, &sources));
        // The layering and I/O rules are about the library crates.
        if dir.parent() != Some(crates_dir.as_path()) {
            continue;
        }
        let folder = dir.file_name().and_then(|f| f.to_str()).unwrap_or_default();
        if folder != name {
            violations.push(Violation(format!(
                "crates/{folder}: folder name differs from package name {name}"
            )));
        }
        if name != "odoins" {
            let src_dir = dir.join("src");
            for (f, src) in files.iter().zip(&sources) {
                if !f.starts_with(&src_dir) {
                    continue;
                }
                for (i, line) in src.lines().enumerate() {
                    if let Some(p) = IO_PATTERNS.iter().find(|p| line.contains(*p)) {
                        violations.push(Violation(format!(
                            "{}:{}: file I/O (`{p}`) below the integration crate",
                            f.strip_prefix(&root).unwrap_or(f).display(),
                            i + 1
                        )));
                    }
                }
            }
        }
        deps.insert(name, edges);
    }
    violations.extend(check_edges(&deps));
    let (rows, eq_violations) = equations::run(&root)?;
    violations.extend(eq_violations);
    if violations.is_empty() {
        println!(
            "tidy: {} library crates, layering and I/O rules hold; {packages} packages, no unused workspace dependency; {rows} equation rows cover eqs. ({})–({}) and their items exist",
            deps.len(),
            equations::EQUATIONS.start(),
            equations::EQUATIONS.end()
        );
        Ok(())
    } else {
        for v in &violations {
            eprintln!("tidy: {}", v.0);
        }
        bail!("{} tidy violation(s)", violations.len())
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
                    name: s.replace('-', "_"),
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
    fn crate_uses_are_paths_or_use_items_not_prose() {
        assert!(uses_crate("use odoins_observe::analyse;", "odoins_observe"));
        assert!(uses_crate(
            "let r = odoins_observe :: analyse(x);",
            "odoins_observe"
        ));
        assert!(uses_crate("pub use odoins_sim as sim;", "odoins_sim"));
        assert!(uses_crate("extern crate odoins_sim;", "odoins_sim"));
        assert!(uses_crate("//! [`x`](odoins_sim::Scenario)", "odoins_sim"));
        assert!(uses_crate("/// ```\n/// use odoins::cli;\n", "odoins"));
        // A longer name, a mention in prose, a path segment further in, a string.
        assert!(!uses_crate("use odoins_observe::x;", "odoins"));
        assert!(!uses_crate("use odoins_sim::x;", "odoins_si"));
        assert!(!uses_crate(
            "// unlike odoins_observe, this",
            "odoins_observe"
        ));
        assert!(!uses_crate(
            "use crate::odoins_observe::x;",
            "odoins_observe"
        ));
        assert!(!uses_crate("run([\"odoins\", \"scenario\"])", "odoins"));
    }

    fn edge(to: &str, dev_only: bool) -> Edge {
        Edge {
            to: to.to_string(),
            name: to.replace('-', "_"),
            dev_only,
        }
    }

    #[test]
    fn an_unused_edge_fails() {
        let edges = [
            edge("odoins-attitude", false),
            edge("odoins-observe", false),
            edge("odoins-sim", true),
        ];
        let sources = [
            "use odoins_attitude::Vec3;\n// the windows come from odoins-observe\n".to_string(),
            "#[cfg(test)]\nmod t { use odoins_sim::simulate; }\n".to_string(),
        ];
        let v = unused_edges("odoins-filter", &edges, &sources);
        assert_eq!(v.len(), 1, "{v:?}");
        assert!(
            v[0].0
                .starts_with("odoins-filter: declares a dependency on odoins-observe"),
            "{v:?}"
        );
        // An unused dev-dependency fails too.
        let v = unused_edges("odoins-filter", &edges[2..], &sources[..1]);
        assert_eq!(v.len(), 1);
        assert!(v[0].0.contains("dev-dependency on odoins-sim"), "{v:?}");
        // Every edge used: nothing to report.
        assert!(unused_edges("odoins-filter", &edges[..1], &sources).is_empty());
    }

    #[test]
    fn an_unused_edge_in_a_manifest_on_disk_fails() {
        let dir = std::env::temp_dir().join(format!("xtask-tidy-{}", std::process::id()));
        let src = dir.join("src");
        std::fs::create_dir_all(&src).unwrap();
        std::fs::write(
            dir.join("Cargo.toml"),
            "[package]\nname = \"odoins-filter\"\n[dependencies]\nodoins-odometer = { workspace = true }\nobs = { package = \"odoins-observe\", workspace = true }\n",
        )
        .unwrap();
        std::fs::write(
            src.join("lib.rs"),
            "//! Uses `odoins_observe` in prose only.\npub use odoins_odometer::Sample;\n",
        )
        .unwrap();
        let (name, manifest) = package_name(&dir).unwrap();
        let mut files = Vec::new();
        rust_files(&dir, &mut files).unwrap();
        let sources: Vec<String> = files
            .iter()
            .map(|f| std::fs::read_to_string(f).unwrap())
            .collect();
        let v = unused_edges(&name, &workspace_deps(&manifest), &sources);
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(v.len(), 1, "{v:?}");
        // The renamed dependency is looked for under its local name.
        assert!(
            v[0].0.contains("odoins-observe") && v[0].0.contains("`obs`"),
            "{v:?}"
        );
    }

    #[test]
    fn the_real_workspace_passes() {
        run().unwrap();
    }
}
