//! # odoins
//!
//! The integration crate of the odoins workspace: file formats ([`io`]), the
//! pipeline, the report and the `odoins` command-line tool.

pub mod io;
