//! What every handle does the same way: `_new` / `_free` (NULL checks, the versioned config's
//! size and ABI check — zenoh-c options pattern —, the panic guard, the error text into the
//! caller's buffer, the box behind the opaque pointer) and the guard around every call on a
//! live handle (poisoning, the last error's text).

use std::ffi::c_char;
use std::fmt::Display;
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::message::{copy_message, set_message, Message};
use dfinenet_abi::*;

/// A `#[repr(C)]` config struct that starts with `struct_size: u32, abi_version: u32`.
pub(crate) trait VersionedConfig: Copy {
    /// The name callers know its init function by, for messages ("dfn_config_init").
    const INIT: &'static str;
    /// `abi_version` of a whole, readable config.
    fn abi_version(&self) -> u32;
}

/// Builds the object with `build` inside the panic guard and hands it to C through `out`. On
/// failure the reason goes into `error_buf` and `*out` is untouched.
///
/// # Safety
/// `out` NULL or writable; `error_buf` NULL or valid for `error_buf_len` bytes.
pub(crate) unsafe fn create_handle<T>(
    out: *mut *mut T,
    error_buf: *mut c_char,
    error_buf_len: usize,
    what: &str,
    build: impl FnOnce() -> Result<T, (dfn_status, String)>,
) -> dfn_status {
    let fail = |status: dfn_status, msg: &str| {
        // SAFETY: per the contract on error_buf.
        unsafe { copy_message(msg, error_buf, error_buf_len) };
        status
    };
    if out.is_null() {
        return fail(DFN_STATUS_NULL_ARGUMENT, "the out-pointer is NULL");
    }
    match catch_unwind(AssertUnwindSafe(build)) {
        Ok(Ok(object)) => {
            // SAFETY: non-null and writable per the contract.
            unsafe { out.write(Box::into_raw(Box::new(object))) };
            DFN_STATUS_OK
        }
        Ok(Err((status, msg))) => fail(status, &msg),
        Err(_) => fail(DFN_STATUS_PANIC, &format!("a Rust panic was caught while creating the {what}")),
    }
}

/// [`create_handle`] from a versioned config: checks its `struct_size` and `abi_version`
/// first, then hands the whole config to `build`.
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
    if config.is_null() {
        // SAFETY: per the contract on error_buf.
        unsafe { copy_message("config is NULL", error_buf, error_buf_len) };
        return DFN_STATUS_NULL_ARGUMENT;
    }
    // SAFETY: per the contract above.
    unsafe {
        create_handle(out, error_buf, error_buf_len, what, || {
            // SAFETY: non-null; the first field is a u32 struct_size. Read it before the rest.
            let size = config.cast::<u32>().read();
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
            let c = config.read();
            if c.abi_version() != DFN_ABI_VERSION {
                return Err((
                    DFN_STATUS_ABI_MISMATCH,
                    format!("config.abi_version is {}, this library implements {DFN_ABI_VERSION}", c.abi_version()),
                ));
            }
            build(c)
        })
    }
}

/// The state every handle's panic guard keeps: poisoned or not, and the last error's text.
pub(crate) trait Guarded {
    /// `(poisoned, last_error)`.
    fn guard_state(&mut self) -> (&mut bool, &mut Message);
}

/// Runs `body` on the handle behind `handle`: NULL → `DFN_STATUS_NULL_ARGUMENT`, a poisoned
/// handle → `DFN_STATUS_POISONED`; an error's text is kept for `_last_error`; a panic is
/// caught, poisons the handle and returns `DFN_STATUS_PANIC`.
///
/// # Safety
/// `handle` is NULL or a live handle, used by one thread at a time.
pub(crate) unsafe fn with_handle<H: Guarded, E: Display>(
    handle: *mut H,
    body: impl FnOnce(&mut H) -> Result<dfn_status, (dfn_status, E)>,
) -> dfn_status {
    if handle.is_null() {
        return DFN_STATUS_NULL_ARGUMENT;
    }
    // SAFETY: non-null and live per the contract.
    let h = unsafe { &mut *handle };
    if *h.guard_state().0 {
        return DFN_STATUS_POISONED;
    }
    let outcome = catch_unwind(AssertUnwindSafe(|| body(h)));
    // SAFETY: as above; the closure's borrow has ended.
    let (poisoned, last_error) = unsafe { &mut *handle }.guard_state();
    match outcome {
        Ok(Ok(status)) => status,
        Ok(Err((status, e))) => {
            set_message(last_error, format_args!("{e}"));
            status
        }
        Err(_) => {
            *poisoned = true;
            set_message(last_error, format_args!("a Rust panic was caught; the handle is poisoned"));
            DFN_STATUS_PANIC
        }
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
