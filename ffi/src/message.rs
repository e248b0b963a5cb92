//! Error text without allocation: a fixed-capacity string inside each handle, copied into a
//! caller buffer on request (design: detail text never lives on the heap or in a TLS slot).

use std::ffi::c_char;
use std::fmt::Write as _;

use dfinenet_abi::{dfn_status, DFN_ERROR_MAX_LEN, DFN_STATUS_BUFFER_TOO_SMALL, DFN_STATUS_OK};

/// The message a handle keeps of its last failed call.
pub(crate) type Message = heapless::String<{ DFN_ERROR_MAX_LEN - 1 }>;

/// Writes as much of `args` as fits (error text is truncated, never allocated).
pub(crate) fn set_message(dst: &mut Message, args: std::fmt::Arguments<'_>) {
    struct Truncating<'a>(&'a mut Message);
    impl std::fmt::Write for Truncating<'_> {
        fn write_str(&mut self, s: &str) -> std::fmt::Result {
            for c in s.chars() {
                if self.0.push(c).is_err() {
                    break;
                }
            }
            Ok(())
        }
    }
    dst.clear();
    let _ = Truncating(dst).write_fmt(args);
}

/// Copies `msg` NUL-terminated into `buf` (truncated to fit); nothing when `buf` is NULL.
///
/// # Safety
/// `buf` is NULL or valid for `len` bytes.
pub(crate) unsafe fn copy_message(msg: &str, buf: *mut c_char, len: usize) {
    if buf.is_null() || len == 0 {
        return;
    }
    let mut n = msg.len().min(len - 1);
    while !msg.is_char_boundary(n) {
        n -= 1;
    }
    // SAFETY: the caller guarantees `len` writable bytes at `buf`; n + 1 ≤ len.
    unsafe {
        std::ptr::copy_nonoverlapping(msg.as_ptr(), buf.cast::<u8>(), n);
        *buf.add(n) = 0;
    }
}

/// The body of every `dfn_*_last_error`: copies `msg` and its NUL into `buf` and its length
/// into `*out_len`, or returns `DFN_STATUS_BUFFER_TOO_SMALL` writing nothing.
///
/// # Safety
/// `buf` is valid for `buf_len` bytes and `out_len` writable (both checked non-NULL by the caller).
pub(crate) unsafe fn copy_last_error(
    msg: &Message,
    buf: *mut c_char,
    buf_len: usize,
    out_len: *mut usize,
) -> dfn_status {
    if msg.len() + 1 > buf_len {
        return DFN_STATUS_BUFFER_TOO_SMALL;
    }
    // SAFETY: buf_len ≥ len + 1 writable bytes; out_len writable (the caller's contract).
    unsafe {
        copy_message(msg, buf, buf_len);
        out_len.write(msg.len());
    }
    DFN_STATUS_OK
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_truncated_at_char_boundaries() {
        let mut s = heapless::String::<{ DFN_ERROR_MAX_LEN - 1 }>::new();
        set_message(&mut s, format_args!("{}", "é".repeat(600)));
        assert_eq!(s.len(), DFN_ERROR_MAX_LEN - 2); // 255 two-byte chars
        let mut buf = [1 as c_char; 4];
        unsafe { copy_message("aé", buf.as_mut_ptr(), 3) };
        assert_eq!(buf[..2], [b'a' as c_char, 0]);
    }
}
