//! Helpers of the service tests: the `dfinenet-service` binary of this package as a child
//! process on the fixture models (the rest is in dfinenet-test-support).

#![allow(dead_code)]

use std::process::Command;

pub use dfinenet_test_support::service_process::*;

/// Starts this package's `dfinenet-service` on the fixture models and waits until it serves.
pub fn start_service(name: &str) -> ServiceProcess {
    let mut command = Command::new(env!("CARGO_BIN_EXE_dfinenet-service"));
    command.args(fixture_service_args(name));
    ServiceProcess::start(command, name)
}
