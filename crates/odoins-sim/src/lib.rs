//! # odoins-sim
//!
//! Part of the odoins workspace. This crate is an empty skeleton: its content
//! lands with its own issue, and until then it offers nothing.
