//! Project automation, run as `cargo xtask <task>`:
//!
//! - `tidy`: the structure checks. Reads every manifest and fails on a
//!   dependency edge that points up the stack or breaks an invariant of
//!   ARCHITECTURE.md, on a declared workspace dependency that no source of the
//!   package uses, on file I/O in any crate below `odoins`, and on a row of
//!   ARCHITECTURE.md's equation table whose file or item does not exist (or an
//!   equation (1)–(34) without a row).
//! - `figures [--check]`: regenerates the data and plots behind the paper's
//!   Section 4 figures under `figures/`; `--check` fails if the committed files
//!   are stale.
//! - `memory [--check]`: peak resident memory of the release `odoins align`
//!   on a 600 s and a 6000 s drive; `--check` fails unless it streams.

mod figures;
mod memory;
mod tidy;

use anyhow::{Result, bail};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives one level below the workspace root")
        .to_path_buf();
    match (
        args.first().map(String::as_str),
        args.get(1).map(String::as_str),
    ) {
        (Some("tidy"), None) => tidy::run(),
        (Some("figures"), None) => figures::run(&root, false),
        (Some("figures"), Some("--check")) => figures::run(&root, true),
        (Some("memory"), None) => memory::run(&root, false),
        (Some("memory"), Some("--check")) => memory::run(&root, true),
        _ => bail!(
            "usage: cargo xtask tidy | cargo xtask figures [--check] | cargo xtask memory [--check]"
        ),
    }
}
