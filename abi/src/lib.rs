//! # dfinenet-abi — the words every DFineNet-RT boundary shares
//!
//! What the C ABI (`include/dfinenet.h`), the shared-memory protocol, the runtime and the
//! service all have to agree on, defined once (docs/design.md §9):
//! - [`status`]: `dfn_status` and its codes, with their messages;
//! - [`result`]: the frame result, pose, timings and pose-refinement structs, and the flag bits;
//! - [`shm`]: the frame and result sample headers, the packed frame layout, the error field;
//! - [`defaults`]: versions, pixel/depth formats and the engine's default settings.
//!
//! `#[repr(C)]`, no dependencies, `no_std`: the C names are the Rust names, and cbindgen
//! takes every item here (constants included) into the header.
#![no_std]
#![allow(non_camel_case_types)]
#![deny(missing_docs)]
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing))]

pub mod defaults;
pub mod result;
pub mod shm;
pub mod status;

pub use defaults::*;
pub use result::*;
pub use shm::*;
pub use status::*;
