//! `cargo xtask memory [--check]`: does `odoins align` stream?
//!
//! Simulates the default 600 s drive and the same drive repeated ten times
//! (6000 s, 600 000 samples), runs the release `odoins align` on each pair of
//! CSV files in its own process and reads the peak resident memory the binary
//! reports (`timings.peak_rss_kib`, Linux `VmHWM`). Streaming means the second
//! figure is not ten times the first: `--check` fails when the long drive needs
//! more than [`MAX_GROWTH`] times the memory of the short one (plus a small
//! allowance for the report, which lists every detected segment).

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};
use odoins::stack::sim::Scenario;

/// How many times the default drive the long drive repeats.
const REPEATS: usize = 10;
/// The long drive may need at most this factor of the short one's peak memory.
const MAX_GROWTH: f64 = 1.15;
/// Allowance (KiB) on top: the segment list and report grow with the drive.
const ALLOWANCE_KIB: f64 = 1024.0;

struct Measured {
    duration_s: f64,
    samples: u64,
    peak_rss_kib: u64,
    total_ms: f64,
}

fn cargo_odoins(args: &[&str]) -> Result<()> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    let status = Command::new(cargo)
        .args(["run", "--release", "--quiet", "-p", "odoins", "--"])
        .args(args)
        .status()
        .context("running cargo")?;
    if !status.success() {
        bail!("odoins {} failed: {status}", args.join(" "));
    }
    Ok(())
}

fn measure(dir: &Path, config: Option<&Path>) -> Result<Measured> {
    let d = dir.to_str().context("scratch path is UTF-8")?;
    let mut sim = vec!["simulate", "--quiet", "--out", d];
    let cfg;
    if let Some(c) = config {
        cfg = c.to_str().context("config path is UTF-8")?.to_owned();
        sim.extend(["--config", &cfg]);
    }
    cargo_odoins(&sim)?;
    let file = |n: &str| dir.join(n).to_string_lossy().into_owned();
    let (imu, odo, sensors, report) = (
        file("imu.csv"),
        file("odo.csv"),
        file("sensors.toml"),
        file("report.json"),
    );
    cargo_odoins(&[
        "align",
        "--quiet",
        "--imu",
        &imu,
        "--odo",
        &odo,
        "--sensors",
        &sensors,
        "--report",
        &report,
    ])?;
    let text = std::fs::read_to_string(&report).with_context(|| format!("reading {report}"))?;
    let v: serde_json::Value = serde_json::from_str(&text)?;
    let num = |a: &str, b: &str| {
        v[a][b]
            .as_f64()
            .with_context(|| format!("{report}: {a}.{b}"))
    };
    Ok(Measured {
        duration_s: num("input", "duration_s")?,
        samples: num("input", "samples")? as u64,
        peak_rss_kib: num("timings", "peak_rss_kib")
            .context("no peak_rss_kib: `cargo xtask memory` needs Linux's /proc")?
            as u64,
        total_ms: num("timings", "total_ms")?,
    })
}

/// Runs the measurement; prints a Markdown table; `check` enforces the bound.
pub fn run(root: &Path, check: bool) -> Result<()> {
    let target =
        std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| root.join("target"), PathBuf::from);
    let scratch: PathBuf = target.join("xtask-memory");
    let (short_dir, long_dir) = (scratch.join("600s"), scratch.join("6000s"));
    for d in [&short_dir, &long_dir] {
        std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
    }
    let mut long = Scenario::paper_table1();
    let one_loop = long.segments.clone();
    for _ in 1..REPEATS {
        long.segments.extend(one_loop.iter().cloned());
    }
    long.name = format!("paper_table1_x{REPEATS}");
    let long_toml = scratch.join("long.toml");
    std::fs::write(&long_toml, long.to_toml_string())?;

    let short = measure(&short_dir, None)?;
    let long = measure(&long_dir, Some(&long_toml))?;
    println!("| drive | samples | `odoins align` peak RSS | wall |");
    println!("| --- | --- | --- | --- |");
    for m in [&short, &long] {
        println!(
            "| {:.0} s | {} | {:.1} MiB | {:.0} ms |",
            m.duration_s,
            m.samples,
            m.peak_rss_kib as f64 / 1024.0,
            m.total_ms
        );
    }
    let limit = MAX_GROWTH * short.peak_rss_kib as f64 + ALLOWANCE_KIB;
    if check && long.peak_rss_kib as f64 > limit {
        bail!(
            "align does not stream: {} KiB for {} samples against {} KiB for {} (limit {limit:.0} KiB)",
            long.peak_rss_kib,
            long.samples,
            short.peak_rss_kib,
            short.samples
        );
    }
    Ok(())
}
