//! What every `dfn_<object>_new` / `_free` pair does the same way: NULL checks, the versioned
//! config's size and ABI check (zenoh-c options pattern), the panic guard, the error text into
//! the caller's buffer, and the box behind the opaque pointer.

use std::ffi::c_char;
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::message::copy_message;
use crate::status::*;
use crate::types::DFN_ABI_VERSION;

/// A `#[repr(C)]` config struct that starts with `struct_size: u32, abi_version: u32`.
pub(crate) trait VersionedConfig: Copy {
    /// The name callers know its init function by, for messages ("dfn_config_init").
    const INIT: &'static str;
    /// `abi_version` of a whole, readable config.
    fn abi_version(&self) -> u32;
}

/// Checks `config`, builds the object with `build` inside the panic guard and hands it to C
/// through `out`. On failure the reason goes into `error_buf` and `*out` is untouched.
///
/// # Safety
/// `config` is NULL or points to a readable `C` whose first field is its `struct_size`;
/// `out` NULL or writable; `error_buf` NULL or valid for `error_buf_len` bytes; `build` is
/// given the whole config and may trust the pointers in it as far as the caller promised.
pub(crate) unsafe fn create<C: VersionedConfig, T>(
    config: *const C,
    out: *mut *mut T,
    error_buf: *mut c_char,
    error_buf_len: usize,
    what: &str,
    build: impl FnOnce(C) -> Result<T, (dfn_status, String)>,
) -> dfn_status {
    let fail = |status: dfn_status, msg: &str| {
        // SAFETY: per the contract on error_buf.
        unsafe { copy_message(msg, error_buf, error_buf_len) };
        status
    };
    if config.is_null() || out.is_null() {
        return fail(DFN_STATUS_NULL_ARGUMENT, "config or the out-pointer is NULL");
    }
    let result = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: non-null; the first field is a u32 struct_size. Read it before the rest.
        let size = unsafe { config.cast::<u32>().read() };
        if size as usize != std::mem::size_of::<C>() {
            return Err((
                DFN_STATUS_ABI_MISMATCH,
                format!(
                    "config.struct_size is {size}, this library's is {}; call {}",
                    std::mem::size_of::<C>(),
                    C::INIT
                ),
            ));
        }
        // SAFETY: the size matches: a whole config is readable.
        let c = unsafe { config.read() };
        if c.abi_version() != DFN_ABI_VERSION {
            return Err((
                DFN_STATUS_ABI_MISMATCH,
                format!("config.abi_version is {}, this library implements {DFN_ABI_VERSION}", c.abi_version()),
            ));
        }
        build(c)
    }));
    match result {
        Ok(Ok(object)) => {
            // SAFETY: non-null and writable per the contract.
            unsafe { out.write(Box::into_raw(Box::new(object))) };
            DFN_STATUS_OK
        }
        Ok(Err((status, msg))) => fail(status, &msg),
        Err(_) => fail(DFN_STATUS_PANIC, &format!("a Rust panic was caught while creating the {what}")),
    }
}

/// Drops the object behind a handle from [`create`]; NULL is a no-op; a panic in a destructor
/// is caught.
///
/// # Safety
/// `handle` is NULL or a live handle from [`create`] of this `T`, not used afterwards.
pub(crate) unsafe fn destroy<T>(handle: *mut T) {
    if handle.is_null() {
        return;
    }
    // SAFETY: a live handle from Box::into_raw, freed once.
    let object = unsafe { Box::from_raw(handle) };
    let _ = catch_unwind(AssertUnwindSafe(move || drop(object)));
}
