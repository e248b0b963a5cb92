//! `dfn_observer_*`: a results-only subscriber of `dfinenet-service` (a planner, a logger, a
//! recorder) — every result, no frames of its own. Conversion only; the observer itself is
//! `dfinenet_transport::Observer`. Shares the client's result view and failure texts.

use std::ffi::{c_char, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Duration;

use dfinenet_transport::{Observer, ResultSample};

use crate::client::{call_order, client_failure, dfn_client_result, require, result_view};
use crate::handle::{create_handle, destroy, with_handle, Guarded};
use crate::message::{copy_last_error, Message};
use dfinenet_abi::*;

/// Opaque results-only subscriber of `dfinenet-service` (a planner, a recorder). Create with
/// `dfn_observer_new`, destroy with `dfn_observer_free`; use from the creating thread only.
pub struct dfn_observer {
    observer: Observer,
    result: Option<ResultSample>,
    last_error: Message,
    poisoned: bool,
}

impl Guarded for dfn_observer {
    fn guard_state(&mut self) -> (&mut bool, &mut Message) {
        (&mut self.poisoned, &mut self.last_error)
    }
}

/// Subscribes to the results of the service `service_name` (NUL-terminated).
///
/// # Safety
/// `service_name` NULL or NUL-terminated; `out_observer` NULL or writable; `error_buf` NULL or
/// valid for `error_buf_len` bytes.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`, `DFN_STATUS_INVALID_ARGUMENT` (not UTF-8),
/// `DFN_STATUS_SERVICE_UNAVAILABLE`, `DFN_STATUS_PANIC`; the reason goes to `error_buf`.
///
/// Real time: NOT real-time: maps shared memory, creates ports.
#[no_mangle]
pub unsafe extern "C" fn dfn_observer_new(
    service_name: *const c_char,
    out_observer: *mut *mut dfn_observer,
    error_buf: *mut c_char,
    error_buf_len: usize,
) -> dfn_status {
    // SAFETY: per the contract above.
    unsafe {
        create_handle(out_observer, error_buf, error_buf_len, "observer", || {
            if service_name.is_null() {
                return Err((DFN_STATUS_NULL_ARGUMENT, "service_name is NULL".to_string()));
            }
            // SAFETY: NUL-terminated per the contract.
            let name = CStr::from_ptr(service_name)
                .to_str()
                .map_err(|_| (DFN_STATUS_INVALID_ARGUMENT, "service_name is not UTF-8".to_string()))?;
            let observer = Observer::connect(name).map_err(|e| (e.status(), e.to_string()))?;
            Ok(dfn_observer { observer, result: None, last_error: Message::new(), poisoned: false })
        })
    }
}

/// Unsubscribes and frees the observer (and a result it holds). NULL is a no-op.
///
/// # Safety
/// `observer` NULL or a live handle, not used afterwards.
///
/// Real time: NOT real-time.
#[no_mangle]
pub unsafe extern "C" fn dfn_observer_free(observer: *mut dfn_observer) {
    // SAFETY: per the contract above.
    unsafe { destroy(observer) }
}

/// Waits up to `timeout_us` for the next result of any client (right after `dfn_observer_new`:
/// the last one published) and holds it in shared memory, releasing one held from before.
///
/// # Safety
/// `observer` NULL or a live handle; `out_result` NULL or writable.
///
/// # Errors
/// `DFN_STATUS_TIMEOUT` / `DFN_STATUS_INTERRUPTED` (> 0, `*out_result` untouched),
/// `DFN_STATUS_SERVICE_GONE` (no service runs), `DFN_STATUS_NULL_ARGUMENT`, `DFN_STATUS_TRANSPORT`, `DFN_STATUS_POISONED`, `DFN_STATUS_PANIC`.
///
/// Real time: blocks at most `timeout_us` on a listener, no allocation.
#[no_mangle]
pub unsafe extern "C" fn dfn_observer_wait_next(
    observer: *mut dfn_observer,
    timeout_us: u64,
    out_result: *mut dfn_client_result,
) -> dfn_status {
    // SAFETY: per the contract on `observer` and `out_result`.
    unsafe {
        with_handle(observer, |h| {
            require(out_result, "out_result is NULL")?;
            h.result = None;
            let r = h.observer.wait_next(Duration::from_micros(timeout_us)).map_err(client_failure)?;
            out_result.write(result_view(&r));
            h.result = Some(r);
            Ok(DFN_STATUS_OK)
        })
    }
}

/// Hands the held result back to shared memory.
///
/// # Safety
/// `observer` NULL or a live handle.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`, `DFN_STATUS_CALL_ORDER` (no result held), `DFN_STATUS_POISONED`.
///
/// Real time: bounded, no allocation.
#[no_mangle]
pub unsafe extern "C" fn dfn_observer_release_result(observer: *mut dfn_observer) -> dfn_status {
    // SAFETY: per the contract on `observer`.
    unsafe {
        with_handle(observer, |h| match h.result.take() {
            Some(_) => Ok(DFN_STATUS_OK),
            None => Err(call_order("no result is held")),
        })
    }
}

/// Copies the message of the observer's last failed call (see `dfn_client_last_error`).
///
/// # Safety
/// `observer` NULL or a live handle; `buf` NULL or valid for `buf_len` bytes; `out_len` NULL
/// or writable.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`, `DFN_STATUS_BUFFER_TOO_SMALL`.
///
/// Real time: no allocation, bounded.
#[no_mangle]
pub unsafe extern "C" fn dfn_observer_last_error(
    observer: *const dfn_observer,
    buf: *mut c_char,
    buf_len: usize,
    out_len: *mut usize,
) -> dfn_status {
    if observer.is_null() || buf.is_null() || out_len.is_null() {
        return DFN_STATUS_NULL_ARGUMENT;
    }
    // SAFETY: a live handle (only read), and buf/out_len valid, per the contract.
    catch_unwind(AssertUnwindSafe(|| unsafe { copy_last_error(&(*observer).last_error, buf, buf_len, out_len) }))
        .unwrap_or(DFN_STATUS_PANIC)
}
