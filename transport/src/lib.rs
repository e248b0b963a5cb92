//! # dfinenet-transport — DFineNet-RT over iceoryx2 shared memory
//!
//! The pieces that `dfinenet-service` and its clients share (design §3):
//! - [`protocol`]: the sample headers of `dfinenet_abi::shm` as iceoryx2 carries them;
//! - [`services`]: service names and the QoS both ends open them with;
//! - [`service_ports`]: the service's end — frames in, results out, pools mapped in;
//! - [`client`]: the client a flight stack links — loan a frame slot in shared memory, let the
//!   camera write into it in place, publish, wait for the result with a timeout, read it;
//! - [`results`]: results read in place, and the [`Observer`] that only subscribes to them;
//! - [`clock`]: the monotonic clock both processes stamp latency with;
//! - [`prefault`]: mapping shared-memory pools in at start-up.
//!
//! No engine here (no tract): a process that only talks to the service links iceoryx2 and
//! this crate. All peers must be built with the same iceoryx2 version (pinned in the workspace).
#![deny(missing_docs)]
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing))]

pub mod client;
pub mod clock;
pub mod prefault;
pub mod protocol;
pub mod results;
pub mod service_ports;
pub mod services;

pub use client::{Client, ClientConfig, ClientError, FrameInfo, FrameSlot};
pub use results::{Observer, ResultSample};
pub use service_ports::{FrameSample, PortFailure, ResultLoan, ServicePorts, Wake};
