//! Workspace integration tests: one binary, one module per concern.

mod cli;
mod faults;
mod filter;
mod honest;
mod input_files;
mod io;
mod observe;
mod odometer;
mod sim;
mod strapdown;
mod support;
