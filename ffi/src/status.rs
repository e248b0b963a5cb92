//! `dfn_status_str`: the codes and their messages are defined in dfinenet-abi.

use std::ffi::c_char;

use dfinenet_abi::{dfn_status, status_message};

/// A static, NUL-terminated description of `status` ("unknown status" for unknown codes).
///
/// # Safety
/// Always safe; the returned pointer is valid for the life of the program and must not be freed.
///
/// Real time: no allocation, no locks, bounded.
#[no_mangle]
pub extern "C" fn dfn_status_str(status: dfn_status) -> *const c_char {
    status_message(status).as_ptr()
}
