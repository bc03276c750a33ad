//! # odoins
//!
//! The integration crate of the odoins workspace and the `odoins` command-line tool:
//! it joins the simulator (`odoins-sim`), the observability analysis (`odoins-observe`)
//! and the estimators (`odoins-filter`) into one pipeline, and owns all file I/O.
//!
//! - [`io`]: the CSV schema of recorded drives (IMU increments or rates, any declared
//!   axes; odometer speed or distance, asynchronous and jittery), its validation, and the
//!   time-base rule that puts both onto one grid.
//! - [`pipeline`]: simulate or read → segments and verdicts (Theorem 1) → analytic
//!   pre-calibration of `k, αx, αz` (eqs. 31–33) → coarse alignment (eqs. 24–29) → EKF with
//!   the eq. (34) measurement; the same path for simulated and recorded data.
//! - [`latency`]: the odometer latency measured in the data, removed by shifting the
//!   odometer stream when it is significant (beyond 3σ and 10 ms).
//! - [`settings`]: the location and the one sensor specification, resolved once from a
//!   sensors file, and the filter configuration built from them.
//! - [`report`] and [`table`]: the JSON report (schema `odoins-report/1`) and the human
//!   table beside the paper's accuracies; `αy` is reported as null with the reason of
//!   eq. (7). `k` follows eq. (4): the odometer reads `v/k`.
//! - [`history`] and [`plot`]: the time history of a run as CSV (`--history`) and its
//!   SVG figures (`--plots`, `odoins plot`).
//! - [`montecarlo`]: RMS error and mean NEES per state over seeded runs.
//! - [`cli`]: the command line as a function returning the exit code.
//!
//! ```
//! use odoins::io::ImuAxes;
//!
//! // A forward-right-down IMU: file x is forward, y right, z down.
//! let frd = ImuAxes::parse("frd").expect("right-handed");
//! assert_eq!(frd.to_rfu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
//!
//! let (mut out, mut err) = (Vec::new(), Vec::new());
//! let code = odoins::cli::run(["odoins", "scenario", "--print-default"], &mut out, &mut err);
//! assert_eq!(code, odoins::cli::EXIT_OK);
//! assert!(String::from_utf8(out).expect("utf-8").contains("rate_hz = 100.0"));
//! ```

pub mod api;
pub mod batch;
pub mod cli;
pub mod explain;
pub mod gnss_timing;
pub mod health;
pub mod history;
mod inputs;
pub mod io;
pub mod latency;
pub mod measured;
pub mod montecarlo;
mod observe_map;
pub mod pipeline;
pub mod plan;
pub mod plot;
pub mod report;
pub mod settings;
pub mod smooth;
pub mod table;

/// The workspace crates, re-exported for tools built on this one (the xtask's figures).
pub mod stack {
    pub use odoins_attitude as attitude;
    pub use odoins_filter as filter;
    pub use odoins_observe as observe;
    pub use odoins_odometer as odometer;
    pub use odoins_sim as sim;
    pub use odoins_strapdown as strapdown;
}

/// The README's examples, compiled and run as doctests so they cannot drift.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
