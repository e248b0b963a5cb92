//! # dfinenet-service — the engine as a shared-memory service (design §3)
//!
//! Frames arrive over iceoryx2 (`dfinenet-transport` defines the layout and the client), the
//! engine runs on each received sample in place, and the result — depth, poses, status,
//! stage timings, clocks for end-to-end latency — is written into a loaned result sample and
//! fanned out to every subscriber. The binary (`src/main.rs`) adds the config file, flags,
//! logging, CPU pinning, real-time priority and clean exit on SIGTERM/SIGINT.
#![deny(missing_docs)]
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing))]

pub mod config;
pub mod frame_view;
pub mod server;
pub mod shipped;

pub use config::ServiceConfig;
pub use server::{Server, ServerError, ServiceStats};
