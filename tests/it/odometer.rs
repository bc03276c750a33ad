//! Integration tests: odometer.
