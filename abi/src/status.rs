//! `dfn_status`: 0 OK, < 0 error, > 0 non-error outcome. Codes are never reused.

use core::ffi::CStr;

/// Result of every fallible call: 0 OK, < 0 error, > 0 non-error outcome.
#[allow(non_camel_case_types)]
pub type dfn_status = i32;

/// Success.
pub const DFN_STATUS_OK: dfn_status = 0;
/// Non-error: nothing arrived within the timeout (`dfn_client_wait_result`).
pub const DFN_STATUS_TIMEOUT: dfn_status = 1;
/// Non-error: a signal (SIGINT, SIGTERM) interrupted a wait (`dfn_client_wait_result`).
pub const DFN_STATUS_INTERRUPTED: dfn_status = 2;
/// A required pointer argument was NULL.
pub const DFN_STATUS_NULL_ARGUMENT: dfn_status = -1;
/// An argument is out of range (unknown depth format, bad flag, …).
pub const DFN_STATUS_INVALID_ARGUMENT: dfn_status = -2;
/// A caller buffer is too small for the answer.
pub const DFN_STATUS_BUFFER_TOO_SMALL: dfn_status = -3;
/// The config's `struct_size` / `abi_version` do not match this library.
pub const DFN_STATUS_ABI_MISMATCH: dfn_status = -4;
/// A model file could not be read.
pub const DFN_STATUS_MODEL_IO: dfn_status = -10;
/// A model is empty, corrupt or truncated, or tract cannot load it.
pub const DFN_STATUS_MODEL_INVALID: dfn_status = -11;
/// A model breaks the model contract (names, shapes, metadata), or the two disagree.
pub const DFN_STATUS_MODEL_CONTRACT: dfn_status = -12;
/// Width or height 0, or above the maximum side.
pub const DFN_STATUS_FRAME_SIZE: dfn_status = -20;
/// A row stride smaller than a row.
pub const DFN_STATUS_FRAME_STRIDE: dfn_status = -21;
/// An input buffer shorter than its geometry.
pub const DFN_STATUS_FRAME_BUFFER: dfn_status = -22;
/// u16 depth scale not a positive finite number.
pub const DFN_STATUS_DEPTH_SCALE: dfn_status = -23;
/// Depth not the size of the RGB image.
pub const DFN_STATUS_DEPTH_SIZE_MISMATCH: dfn_status = -24;
/// Intrinsics that cannot belong to the image.
pub const DFN_STATUS_INTRINSICS: dfn_status = -25;
/// Timestamp not after the previous accepted frame's.
pub const DFN_STATUS_TIMESTAMP: dfn_status = -26;
/// No valid depth sample in the frame.
pub const DFN_STATUS_NO_VALID_DEPTH: dfn_status = -27;
/// An output buffer of the wrong length.
pub const DFN_STATUS_OUTPUT_SIZE: dfn_status = -28;
/// A graph failed to run; the frame was dropped, the engine keeps working.
pub const DFN_STATUS_INFERENCE: dfn_status = -30;
/// A worker thread could not be started.
pub const DFN_STATUS_THREAD: dfn_status = -31;
/// Fixed memory could not be set up: the arena could not be reserved, or an earlier engine
/// reserved a smaller one.
pub const DFN_STATUS_FIXED_MEMORY: dfn_status = -32;
/// The fixed-memory arena could not hold a frame (or the warm-up): the frame was dropped,
/// the engine keeps working; raise `memory_budget_bytes`.
pub const DFN_STATUS_OUT_OF_FIXED_MEMORY: dfn_status = -33;
/// No `dfinenet-service` of that name is running, or it has no room for another client.
pub const DFN_STATUS_SERVICE_UNAVAILABLE: dfn_status = -40;
/// iceoryx2 refused a loan, send or receive (details in the log and in last_error).
pub const DFN_STATUS_TRANSPORT: dfn_status = -41;
/// A frame sample's header is malformed: protocol version, pixel or depth format, or a
/// layout that does not fit the sample.
pub const DFN_STATUS_PROTOCOL: dfn_status = -42;
/// A call out of order: publish without a loaned slot, a second loan, read without a result.
pub const DFN_STATUS_CALL_ORDER: dfn_status = -43;
/// No result within the timeout and no service publishes results any more: it stopped or
/// died (`dfn_client_wait_result`, `dfn_observer_wait_next`). The handle stays usable and is
/// served again once a service of that name runs.
pub const DFN_STATUS_SERVICE_GONE: dfn_status = -44;
/// A Rust panic was caught; the handle is poisoned.
pub const DFN_STATUS_PANIC: dfn_status = -90;
/// An earlier panic poisoned this handle; free it and build a new one.
pub const DFN_STATUS_POISONED: dfn_status = -91;

/// A static description of `status` ("unknown status" for unknown codes): what
/// `dfn_status_str` returns.
pub fn status_message(status: dfn_status) -> &'static CStr {
    match status {
        DFN_STATUS_OK => c"ok",
        DFN_STATUS_TIMEOUT => c"nothing arrived within the timeout",
        DFN_STATUS_INTERRUPTED => c"a signal interrupted the wait",
        DFN_STATUS_NULL_ARGUMENT => c"a required pointer argument was NULL",
        DFN_STATUS_INVALID_ARGUMENT => c"an argument is out of range",
        DFN_STATUS_BUFFER_TOO_SMALL => c"a caller buffer is too small",
        DFN_STATUS_ABI_MISMATCH => c"config struct_size or abi_version does not match the library",
        DFN_STATUS_MODEL_IO => c"a model file could not be read",
        DFN_STATUS_MODEL_INVALID => c"a model is empty, corrupt, truncated or not loadable",
        DFN_STATUS_MODEL_CONTRACT => c"a model breaks the model contract",
        DFN_STATUS_FRAME_SIZE => c"frame width or height is 0 or too large",
        DFN_STATUS_FRAME_STRIDE => c"a row stride is smaller than a row",
        DFN_STATUS_FRAME_BUFFER => c"an input buffer is shorter than its geometry",
        DFN_STATUS_DEPTH_SCALE => c"depth scale is not a positive finite number",
        DFN_STATUS_DEPTH_SIZE_MISMATCH => c"depth is not the size of the rgb image",
        DFN_STATUS_INTRINSICS => c"intrinsics do not fit the image",
        DFN_STATUS_TIMESTAMP => c"timestamp is not after the previous frame's",
        DFN_STATUS_NO_VALID_DEPTH => c"no valid depth sample in the frame",
        DFN_STATUS_OUTPUT_SIZE => c"an output buffer has the wrong length",
        DFN_STATUS_INFERENCE => c"a graph failed to run",
        DFN_STATUS_THREAD => c"a worker thread could not be started",
        DFN_STATUS_FIXED_MEMORY => c"fixed memory could not be reserved",
        DFN_STATUS_OUT_OF_FIXED_MEMORY => c"the fixed-memory arena is full; raise memory_budget_bytes",
        DFN_STATUS_SERVICE_UNAVAILABLE => c"dfinenet-service is not running or has no room for another client",
        DFN_STATUS_TRANSPORT => c"iceoryx2 refused a loan, send or receive",
        DFN_STATUS_PROTOCOL => c"malformed frame header: version, format or layout",
        DFN_STATUS_CALL_ORDER => c"call out of order: publish without a loan, a second loan, or no result held",
        DFN_STATUS_SERVICE_GONE => c"no result: the service stopped or died; the handle is served again once it runs",
        DFN_STATUS_PANIC => c"a Rust panic was caught; the handle is poisoned",
        DFN_STATUS_POISONED => c"the handle is poisoned by an earlier panic",
        _ => c"unknown status",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_has_its_own_message() {
        let codes = [
            DFN_STATUS_OK,
            DFN_STATUS_TIMEOUT,
            DFN_STATUS_INTERRUPTED,
            DFN_STATUS_NULL_ARGUMENT,
            DFN_STATUS_INVALID_ARGUMENT,
            DFN_STATUS_BUFFER_TOO_SMALL,
            DFN_STATUS_ABI_MISMATCH,
            DFN_STATUS_MODEL_IO,
            DFN_STATUS_MODEL_INVALID,
            DFN_STATUS_MODEL_CONTRACT,
            DFN_STATUS_FRAME_SIZE,
            DFN_STATUS_FRAME_STRIDE,
            DFN_STATUS_FRAME_BUFFER,
            DFN_STATUS_DEPTH_SCALE,
            DFN_STATUS_DEPTH_SIZE_MISMATCH,
            DFN_STATUS_INTRINSICS,
            DFN_STATUS_TIMESTAMP,
            DFN_STATUS_NO_VALID_DEPTH,
            DFN_STATUS_OUTPUT_SIZE,
            DFN_STATUS_INFERENCE,
            DFN_STATUS_THREAD,
            DFN_STATUS_FIXED_MEMORY,
            DFN_STATUS_OUT_OF_FIXED_MEMORY,
            DFN_STATUS_SERVICE_UNAVAILABLE,
            DFN_STATUS_TRANSPORT,
            DFN_STATUS_PROTOCOL,
            DFN_STATUS_CALL_ORDER,
            DFN_STATUS_SERVICE_GONE,
            DFN_STATUS_PANIC,
            DFN_STATUS_POISONED,
        ];
        let unknown = status_message(12345);
        for (i, a) in codes.iter().enumerate() {
            assert_ne!(status_message(*a), unknown, "{a}");
            for b in &codes[i + 1..] {
                assert_ne!(a, b);
                assert_ne!(status_message(*a), status_message(*b), "{a} {b}");
            }
        }
    }
}
