//! The equation table of ARCHITECTURE.md, kept true.
//!
//! Every numbered equation of the paper has at least one row naming the item
//! that implements it (or, for a derivation step, the item that embodies it)
//! and the file that item lives in. Items move between files; this check says
//! exactly which row went stale and what was not found, so the table is
//! updated with the move instead of rotting.
//!
//! Table format (a Markdown table whose header row is [`HEADER`]):
//! `| (N) | what | `crate::module::Item` | `crates/…/file.rs` | erratum or — |`.

use std::collections::BTreeSet;
use std::path::Path;

use super::Violation;

/// The header row that starts the table.
pub const HEADER: &str = "| Eq. | What | Item | File | Erratum |";

/// The paper's numbered equations.
pub const EQUATIONS: std::ops::RangeInclusive<u32> = 1..=34;

/// Keywords after which an item's name is a declaration.
const DECL_KEYWORDS: &[&str] = &["fn", "struct", "enum", "const", "trait", "type", "mod"];

/// Keywords after which a type's name is a declaration.
const TYPE_KEYWORDS: &[&str] = &["struct", "enum", "trait", "type"];

/// One row of the table.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Row {
    /// 1-based line in the document.
    pub line: usize,
    /// Equation number.
    pub eq: u32,
    /// Item path, `crate::module::[Type::]item`.
    pub item: String,
    /// File, relative to the workspace root.
    pub file: String,
    /// The erratum cell (`—` for none).
    pub erratum: String,
}

/// The single backticked span of a cell, if the cell is exactly one.
fn code_span(cell: &str) -> Option<&str> {
    let inner = cell.strip_prefix('`')?.strip_suffix('`')?;
    (!inner.is_empty() && !inner.contains('`')).then_some(inner)
}

/// Parses the table out of `doc` (`name` is used in messages). Malformed rows
/// are violations, not silently skipped: a row the check cannot read is a
/// row it cannot keep true.
pub fn parse(name: &str, doc: &str) -> (Vec<Row>, Vec<Violation>) {
    let mut rows = Vec::new();
    let mut bad = Vec::new();
    let mut lines = doc.lines().enumerate();
    if !lines.any(|(_, l)| l.trim() == HEADER) {
        bad.push(Violation(format!(
            "{name}: no equation table (header row `{HEADER}`)"
        )));
        return (rows, bad);
    }
    // The separator row.
    lines.next();
    for (i, l) in lines {
        let l = l.trim();
        if !l.starts_with('|') {
            break;
        }
        let line = i + 1;
        let cells: Vec<&str> = l.trim_matches('|').split('|').map(str::trim).collect();
        if cells.len() != 5 {
            bad.push(Violation(format!(
                "{name}:{line}: equation row has {} cells, expected 5 (Eq. | What | Item | File | Erratum; no `|` inside a cell): {l}",
                cells.len()
            )));
            continue;
        }
        let eq = cells[0]
            .strip_prefix('(')
            .and_then(|c| c.strip_suffix(')'))
            .and_then(|n| n.parse::<u32>().ok());
        let Some(eq) = eq.filter(|n| EQUATIONS.contains(n)) else {
            bad.push(Violation(format!(
                "{name}:{line}: equation cell `{}` is not `(N)` with N in {}..={}",
                cells[0],
                EQUATIONS.start(),
                EQUATIONS.end()
            )));
            continue;
        };
        let (Some(item), Some(file)) = (code_span(cells[2]), code_span(cells[3])) else {
            bad.push(Violation(format!(
                "{name}:{line}: eq. ({eq}): the Item and File cells must each be one `backticked` path, got `{}` and `{}`",
                cells[2], cells[3]
            )));
            continue;
        };
        rows.push(Row {
            line,
            eq,
            item: item.to_string(),
            file: file.to_string(),
            erratum: cells[4].to_string(),
        });
    }
    (rows, bad)
}

/// The identifier words of a line of code (comment lines give none: a name in
/// prose or in a doctest is not a declaration).
fn words(line: &str) -> Vec<&str> {
    if line.trim_start().starts_with("//") {
        return Vec::new();
    }
    line.split(|c: char| !(c.is_alphanumeric() || c == '_'))
        .filter(|w| !w.is_empty())
        .collect()
}

/// Whether a line of `src` declares `name` after one of `keywords`.
fn declared(src: &str, name: &str, keywords: &[&str]) -> bool {
    src.lines().any(|l| {
        words(l)
            .windows(2)
            .any(|p| keywords.contains(&p[0]) && p[1] == name)
    })
}

/// Whether an `impl` line of `src` names `name` (`impl Name`, `impl Trait
/// for Name`, `impl<T> Name<T>`).
fn implemented(src: &str, name: &str) -> bool {
    src.lines().any(|l| {
        let w = words(l);
        w.first() == Some(&"impl") && w[1..].contains(&name)
    })
}

/// [`declared`] or [`implemented`].
fn declares(src: &str, name: &str, keywords: &[&str]) -> bool {
    declared(src, name, keywords) || implemented(src, name)
}

/// The module path a source file defines, from its path under `src/`
/// (`lib.rs`/`main.rs` → `[]`, `io/stream.rs` → `[io, stream]`, `a/mod.rs` → `[a]`).
fn file_modules(under_src: &str) -> Vec<String> {
    let stem = under_src.strip_suffix(".rs").unwrap_or(under_src);
    let mut parts: Vec<String> = stem.split('/').map(str::to_string).collect();
    if matches!(
        parts.last().map(String::as_str),
        Some("lib" | "main" | "mod")
    ) {
        parts.pop();
    }
    parts
}

/// Checks one row against the file it names; `read` returns a file's text
/// (relative to the workspace root) or `None` if it does not exist.
pub fn check_row(name: &str, row: &Row, read: &dyn Fn(&str) -> Option<String>) -> Vec<Violation> {
    let at = format!("{name}:{}: eq. ({}) `{}`", row.line, row.eq, row.item);
    let fail = |what: String| Violation(format!("{at}: {what}"));
    let Some(src) = read(&row.file) else {
        return vec![fail(format!("file `{}` does not exist", row.file))];
    };
    let segs: Vec<&str> = row.item.split("::").collect();
    if segs.len() < 2 || segs.iter().any(|s| s.is_empty()) {
        return vec![fail("the item must be a path `crate::…::Item`".to_string())];
    }
    let mut out = Vec::new();
    // crates/<dir>/src/<rest>: the crate and modules the file stands for.
    let under = row
        .file
        .strip_prefix("crates/")
        .and_then(|r| r.split_once('/'))
        .and_then(|(dir, r)| r.strip_prefix("src/").map(|r| (dir, r)));
    let Some((dir, under_src)) = under else {
        return vec![fail(format!(
            "file `{}` is not under crates/<crate>/src/",
            row.file
        ))];
    };
    let krate = dir.replace('-', "_");
    if segs[0] != krate {
        out.push(fail(format!(
            "the path starts with `{}` but `{}` is in crate `{krate}`",
            segs[0], row.file
        )));
    }
    let item = segs[segs.len() - 1];
    let middle = &segs[1..segs.len() - 1];
    let n_mods = middle
        .iter()
        .take_while(|s| s.starts_with(|c: char| c.is_lowercase()))
        .count();
    let (mods, owners) = middle.split_at(n_mods);
    let want = file_modules(under_src);
    // An inherent `impl` may sit in another module of the crate than its type
    // (`impl OdometerModel` in `jacobian.rs`): the type's path is the right one.
    let impl_elsewhere = !owners.is_empty()
        && owners
            .iter()
            .all(|o| implemented(&src, o) && !declared(&src, o, TYPE_KEYWORDS));
    if !impl_elsewhere && !mods.starts_with(&want.iter().map(String::as_str).collect::<Vec<_>>()) {
        out.push(fail(format!(
            "module path `{}` does not lie in `{}` (module `{}`)",
            mods.join("::"),
            row.file,
            want.join("::")
        )));
    }
    for owner in owners {
        if !declares(&src, owner, TYPE_KEYWORDS) {
            out.push(fail(format!(
                "no `struct|enum|trait|type {owner}` or `impl … {owner}` in `{}`",
                row.file
            )));
        }
    }
    if !declares(&src, item, DECL_KEYWORDS) {
        out.push(fail(format!(
            "no `fn|struct|enum|const|trait|type|mod {item}` or `impl … {item}` in `{}`",
            row.file
        )));
    }
    out
}

/// Parses the table, checks every row and that every equation has a row.
pub fn check(name: &str, doc: &str, read: &dyn Fn(&str) -> Option<String>) -> Vec<Violation> {
    let (rows, mut out) = parse(name, doc);
    for r in &rows {
        out.extend(check_row(name, r, read));
    }
    let covered: BTreeSet<u32> = rows.iter().map(|r| r.eq).collect();
    let missing: Vec<String> = EQUATIONS
        .filter(|n| !covered.contains(n))
        .map(|n| format!("({n})"))
        .collect();
    if !missing.is_empty() {
        out.push(Violation(format!(
            "{name}: equation table has no row for {}",
            missing.join(", ")
        )));
    }
    out
}

/// The check over the workspace's ARCHITECTURE.md; returns the rows' count too.
pub fn run(root: &Path) -> anyhow::Result<(usize, Vec<Violation>)> {
    let name = "ARCHITECTURE.md";
    let doc = std::fs::read_to_string(root.join(name))?;
    let read = |p: &str| std::fs::read_to_string(root.join(p)).ok();
    let rows = parse(name, &doc).0.len();
    Ok((rows, check(name, &doc, &read)))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SRC: &str = "\
//! doc: fn not_this() {}
pub struct Model { k: f64 }
impl Model {
    /// fn also_not_this
    pub fn predict(&self) -> f64 { self.k }
}
pub(crate) const LIMIT: f64 = 1.0;
impl From<f64> for Other { fn from(_: f64) -> Self { Other } }
";

    fn read(p: &str) -> Option<String> {
        (p == "crates/odoins-x/src/model.rs").then(|| SRC.to_string())
    }

    fn table(rows: &[&str]) -> String {
        let mut t = format!("# Doc\n\n{HEADER}\n| --- | --- | --- | --- | --- |\n");
        for r in rows {
            t.push_str(r);
            t.push('\n');
        }
        t.push_str("\nafter the table | not a row\n");
        t
    }

    fn all_rows_but(skip: u32) -> Vec<String> {
        EQUATIONS
            .filter(|&n| n != skip)
            .map(|n| {
                format!(
                    "| ({n}) | eq | `odoins_x::model::Model::predict` | `crates/odoins-x/src/model.rs` | — |"
                )
            })
            .collect()
    }

    #[test]
    fn parses_rows_with_their_lines() {
        let doc = table(&[
            "| (4) | odometer | `odoins_x::model::Model::predict` | `crates/odoins-x/src/model.rs` | — |",
            "| (3) | mounting | `odoins_x::model::LIMIT` | `crates/odoins-x/src/model.rs` | **Erratum**: two elements |",
        ]);
        let (rows, bad) = parse("D", &doc);
        assert!(bad.is_empty(), "{bad:?}");
        assert_eq!(rows.len(), 2, "the table ends at the first non-row line");
        assert_eq!(rows[0].line, 5);
        assert_eq!(rows[0].eq, 4);
        assert_eq!(rows[0].item, "odoins_x::model::Model::predict");
        assert_eq!(rows[0].file, "crates/odoins-x/src/model.rs");
        assert_eq!(rows[1].erratum, "**Erratum**: two elements");
    }

    #[test]
    fn malformed_rows_are_reported() {
        let doc = table(&[
            "| (4) | too | few |",
            "| 35 | x | `odoins_x::model::LIMIT` | `crates/odoins-x/src/model.rs` | — |",
            "| (5) | x | odoins_x::model::LIMIT | `crates/odoins-x/src/model.rs` | — |",
        ]);
        let (rows, bad) = parse("D", &doc);
        assert!(rows.is_empty());
        assert_eq!(bad.len(), 3, "{bad:?}");
        assert!(bad[0].0.starts_with("D:5:") && bad[0].0.contains("3 cells"));
        assert!(bad[1].0.contains("`35`"));
        assert!(bad[2].0.contains("eq. (5)"));
        let (_, bad) = parse("D", "no table here");
        assert_eq!(bad.len(), 1);
    }

    #[test]
    fn a_complete_true_table_passes() {
        let rows = all_rows_but(0);
        let refs: Vec<&str> = rows.iter().map(String::as_str).collect();
        let v = check("D", &table(&refs), &read);
        assert!(v.is_empty(), "{v:?}");
    }

    #[test]
    fn a_missing_equation_fails() {
        let rows = all_rows_but(7);
        let refs: Vec<&str> = rows.iter().map(String::as_str).collect();
        let v = check("D", &table(&refs), &read);
        assert_eq!(v.len(), 1, "{v:?}");
        assert!(v[0].0.ends_with("no row for (7)"), "{v:?}");
    }

    fn one(row: &str) -> Vec<Violation> {
        let (rows, bad) = parse("D", &table(&[row]));
        assert!(bad.is_empty(), "{bad:?}");
        check_row("D", &rows[0], &read)
    }

    #[test]
    fn declarations_are_found_and_prose_is_not() {
        for item in ["Model", "Model::predict", "LIMIT", "Other"] {
            let v = one(&format!(
                "| (1) | x | `odoins_x::model::{item}` | `crates/odoins-x/src/model.rs` | — |"
            ));
            assert!(v.is_empty(), "{item}: {v:?}");
        }
        for item in ["not_this", "also_not_this", "Model::k"] {
            let v = one(&format!(
                "| (1) | x | `odoins_x::model::{item}` | `crates/odoins-x/src/model.rs` | — |"
            ));
            assert_eq!(v.len(), 1, "{item}: {v:?}");
        }
    }

    #[test]
    fn a_wrong_path_fails_and_says_which_row_and_what() {
        // The file moved: it does not exist.
        let v = one(
            "| (4) | x | `odoins_x::model::Model::predict` | `crates/odoins-x/src/moved.rs` | — |",
        );
        assert_eq!(v.len(), 1);
        assert_eq!(
            v[0].0,
            "D:5: eq. (4) `odoins_x::model::Model::predict`: file `crates/odoins-x/src/moved.rs` does not exist"
        );
        // The item moved out of an existing file.
        let v = one(
            "| (4) | x | `odoins_x::model::Model::predict_y` | `crates/odoins-x/src/model.rs` | — |",
        );
        assert_eq!(v.len(), 1);
        assert!(
            v[0].0
                .starts_with("D:5: eq. (4) `odoins_x::model::Model::predict_y`: no `fn|")
                && v[0]
                    .0
                    .contains("predict_y` in `crates/odoins-x/src/model.rs`"),
            "{v:?}"
        );
        // The owner type is wrong.
        let v = one(
            "| (4) | x | `odoins_x::model::Filter::predict` | `crates/odoins-x/src/model.rs` | — |",
        );
        assert_eq!(v.len(), 1);
        assert!(v[0].0.contains("Filter"), "{v:?}");
        // The path names another crate or module than the file.
        let v = one(
            "| (4) | x | `odoins_y::ekf::Model::predict` | `crates/odoins-x/src/model.rs` | — |",
        );
        assert_eq!(v.len(), 2, "{v:?}");
        assert!(v[0].0.contains("crate `odoins_x`"));
        assert!(v[1].0.contains("module path `ekf`"));
    }

    #[test]
    fn a_method_in_an_impl_block_of_another_module_keeps_its_types_path() {
        let read_jac = |p: &str| {
            (p == "crates/odoins-x/src/jacobian.rs").then(|| {
                "use crate::model::Model;\nimpl Model {\n    pub fn jacobians(&self) {}\n}\n"
                    .to_string()
            })
        };
        let row = |item: &str| {
            let (rows, _) = parse(
                "D",
                &table(&[&format!(
                    "| (6) | x | `{item}` | `crates/odoins-x/src/jacobian.rs` | — |"
                )]),
            );
            check_row("D", &rows[0], &read_jac)
        };
        assert!(row("odoins_x::model::Model::jacobians").is_empty());
        // A free function still has to be in its file's module.
        let v = row("odoins_x::model::jacobians");
        assert_eq!(v.len(), 1, "{v:?}");
        assert!(v[0].0.contains("module path `model`"));
    }

    #[test]
    fn module_paths_follow_the_file() {
        assert!(file_modules("lib.rs").is_empty());
        assert_eq!(file_modules("io/stream.rs"), ["io", "stream"]);
        assert_eq!(file_modules("io/mod.rs"), ["io"]);
        // An inline module inside the file is a longer path, which is fine.
        let read_ekf = |p: &str| {
            (p == "crates/odoins-x/src/ekf.rs")
                .then(|| "pub mod idx {\n pub const K: usize = 1;\n}\n".to_string())
        };
        let (rows, _) = parse(
            "D",
            &table(&["| (9) | x | `odoins_x::ekf::idx::K` | `crates/odoins-x/src/ekf.rs` | — |"]),
        );
        assert!(check_row("D", &rows[0], &read_ekf).is_empty());
    }
}
