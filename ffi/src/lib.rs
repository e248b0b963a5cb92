//! # libdfinenet — the C ABI of DFineNet-RT
//!
//! A thin conversion layer over `dfinenet-runtime`: C structs in, runtime calls, C structs
//! out. Conventions (rustls-ffi, zenoh-c): `dfn_<object>_<verb>`; every fallible call returns
//! a `dfn_status`; every pointer is checked in every build; out-params are written only on
//! success; opaque handles with `_new`/`_free`, `_free(NULL)` a no-op; every body runs in a
//! panic guard that returns `DFN_STATUS_PANIC` and poisons the handle.
#![allow(non_camel_case_types)]
#![deny(missing_docs)]
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing))]

mod client;
mod engine;
mod handle;
mod memory;
mod message;
mod observer;
mod status;
mod types;

pub use client::*;
pub use engine::*;
pub use memory::*;
pub use observer::*;
pub use status::dfn_status_str;
pub use types::*;
// The vocabulary shared with shared memory and the runtime (statuses, formats, result structs,
// flags, defaults): the C header takes it from dfinenet-abi; Rust users of this crate see it here.
pub use dfinenet_abi::{defaults::*, result::*, shm::*, status::*};

use std::ffi::c_char;

// The unit tests build engines with the default config (fixed memory), as the C library does.
#[cfg(test)]
#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

/// Library major version (equals Cargo.toml's; a test checks it).
pub const DFN_VERSION_MAJOR: u32 = 0;
/// Library minor version.
pub const DFN_VERSION_MINOR: u32 = 1;
/// Library patch version.
pub const DFN_VERSION_PATCH: u32 = 0;
/// `MAJOR·10000 + MINOR·100 + PATCH`, for `#if DFN_VERSION_NUMBER >= …` checks.
pub const DFN_VERSION_NUMBER: u32 = 100;

/// The library version as a static NUL-terminated string, e.g. `"0.1.0"`.
///
/// Real time: no allocation, bounded. Thread-safe.
#[no_mangle]
pub extern "C" fn dfn_version() -> *const c_char {
    const V: &str = concat!(env!("CARGO_PKG_VERSION"), "\0");
    V.as_ptr().cast()
}

/// The C ABI version this library implements (`DFN_ABI_VERSION` of its header).
///
/// Real time: no allocation, bounded. Thread-safe.
#[no_mangle]
pub extern "C" fn dfn_abi_version() -> u32 {
    DFN_ABI_VERSION
}

// The composite version is its parts.
const _: () = assert!(DFN_VERSION_NUMBER == DFN_VERSION_MAJOR * 10_000 + DFN_VERSION_MINOR * 100 + DFN_VERSION_PATCH);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn version_constants_match_cargo_toml() {
        let parse = |s: &str| s.parse::<u32>().unwrap();
        assert_eq!(DFN_VERSION_MAJOR, parse(env!("CARGO_PKG_VERSION_MAJOR")));
        assert_eq!(DFN_VERSION_MINOR, parse(env!("CARGO_PKG_VERSION_MINOR")));
        assert_eq!(DFN_VERSION_PATCH, parse(env!("CARGO_PKG_VERSION_PATCH")));
        let v = unsafe { std::ffi::CStr::from_ptr(dfn_version()) };
        assert_eq!(v.to_str().unwrap(), env!("CARGO_PKG_VERSION"));
        assert_eq!(dfn_abi_version(), DFN_ABI_VERSION);
    }
}
