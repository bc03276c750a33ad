//! Integration tests: strapdown.
