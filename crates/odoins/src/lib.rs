//! # odoins
//!
//! The integration crate of the odoins workspace (pipeline, file I/O, CLI).
//! It is a skeleton until the pipeline issue lands.
