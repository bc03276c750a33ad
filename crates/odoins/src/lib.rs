//! # odoins
//!
//! The integration crate of the odoins workspace: file formats ([`io`]), the
//! pipeline, the report and the `odoins` command-line tool.

pub mod cli;
pub mod io;
pub mod montecarlo;
mod observe_map;
pub mod pipeline;
pub mod report;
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
