//! Workspace integration tests: one binary, one module per concern.

mod batch;
mod cli;
mod faults;
mod filter;
mod gaps;
mod gnss;
mod gnss_faults;
mod history;
mod honest;
mod imu_errors;
mod input_files;
mod io;
mod latency;
mod mems;
mod observe;
mod odometer;
mod plan;
mod sim;
mod smooth;
mod strapdown;
mod support;
