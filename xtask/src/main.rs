//! Project automation, run as `cargo xtask <task>`:
//!
//! - `tidy`: the layering check. Reads every crate manifest and fails on a
//!   dependency edge that points up the stack or breaks an invariant of
//!   ARCHITECTURE.md, and on file I/O in any crate below `odoins`.

mod tidy;

use anyhow::{Result, bail};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("tidy") => tidy::run(),
        _ => bail!("usage: cargo xtask tidy"),
    }
}
