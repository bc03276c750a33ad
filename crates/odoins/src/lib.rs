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
