//! Workspace integration tests: one binary, one module per concern.

mod cli;
mod faults;
mod filter;
mod history;
mod honest;
mod io;
mod observe;
mod odometer;
mod sim;
mod strapdown;
mod support;
