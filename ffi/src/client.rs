//! `dfn_client_*`: a connection to `dfinenet-service` over iceoryx2 shared memory, for flight
//! stacks that do not want iceoryx2's own bindings. Conversion only; the client itself is
//! `dfinenet_transport::Client`.

use std::ffi::{c_char, c_void, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Duration;

use dfinenet_transport::{Client, ClientConfig, ClientError, FrameInfo, FrameSlot, ResultSample};

use crate::handle::{create, destroy, with_handle, Guarded, VersionedConfig};
use crate::message::{copy_last_error, Message};
use dfinenet_abi::*;

/// Opaque connection to `dfinenet-service`. Create with `dfn_client_new`, destroy with
/// `dfn_client_free`. Use a handle from the thread that created it only (iceoryx2 ports are
/// bound to their thread).
pub struct dfn_client {
    client: Client,
    slot: Option<FrameSlot>,
    result: Option<ResultSample>,
    last_error: Message,
    poisoned: bool,
}

/// How to connect. Fill with `dfn_client_config_init`, then set the frame geometry.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct dfn_client_config {
    /// `sizeof(dfn_client_config)`, set by `dfn_client_config_init`.
    pub struct_size: u32,
    /// `DFN_ABI_VERSION`, set by `dfn_client_config_init`.
    pub abi_version: u32,
    /// The service name `dfinenet-service` runs under (NUL-terminated; default "dfinenet/default").
    pub service_name: *const c_char,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// `DFN_DEPTH_U16` or `DFN_DEPTH_F32`.
    pub depth_format: u32,
    /// Zero.
    pub reserved: u32,
}

/// A frame slot in shared memory, loaned by `dfn_client_loan_frame`: write the RGB rows and
/// the depth rows in place, then `dfn_client_publish`. Valid until publish or `dfn_client_free`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct dfn_frame_slot {
    /// Interleaved RGB8, `rgb_stride_bytes` between rows.
    pub rgb: *mut u8,
    /// Bytes writable at `rgb`.
    pub rgb_len: usize,
    /// Distance between row starts, bytes.
    pub rgb_stride_bytes: usize,
    /// Depth samples (`uint16_t*` or `float*` per `depth_format`), aligned for their type.
    pub depth: *mut c_void,
    /// Samples (not bytes) writable at `depth`.
    pub depth_len: usize,
    /// Distance between row starts, samples.
    pub depth_stride_px: usize,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// `DFN_DEPTH_U16` or `DFN_DEPTH_F32`.
    pub depth_format: u32,
    /// Zero.
    pub reserved: u32,
}

/// Per-frame facts that are not pixels.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct dfn_client_frame_info {
    /// Capture time, µs on the camera's monotonic clock; must increase.
    pub timestamp_us: u64,
    /// Focal length x, pixels of this image.
    pub fx_px: f64,
    /// Focal length y, pixels.
    pub fy_px: f64,
    /// Principal point x, pixels.
    pub cx_px: f64,
    /// Principal point y, pixels.
    pub cy_px: f64,
    /// u16 raw units per metre (`DFN_DEPTH_U16` only).
    pub depth_scale: f32,
    /// Zero.
    pub reserved: u32,
}

/// A result held in shared memory, read in place. Valid until `dfn_client_release_result`,
/// the next `dfn_client_wait_result` or `dfn_client_free`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct dfn_client_result {
    /// Status (the frame's `dfn_status`), poses, stage timings, clocks, error text.
    pub header: *const dfn_shm_result_header,
    /// Depth in metres at model resolution (`header->depth_width` × `depth_height`), row-major.
    pub depth: *const f32,
    /// Floats at `depth`.
    pub depth_len: usize,
    /// µs from the frame's publish to the moment this result was taken (CLOCK_MONOTONIC).
    pub end_to_end_us: u64,
}

const _: () = {
    assert!(std::mem::size_of::<dfn_client_config>() == 32);
    assert!(std::mem::size_of::<dfn_frame_slot>() == 64);
    assert!(std::mem::size_of::<dfn_client_frame_info>() == 48);
    assert!(std::mem::size_of::<dfn_client_result>() == 32);
};

/// Pointers into a held result sample.
pub(crate) fn result_view(r: &ResultSample) -> dfn_client_result {
    dfn_client_result {
        header: r.header(),
        depth: r.depth().as_ptr(),
        depth_len: r.depth().len(),
        end_to_end_us: r.end_to_end_us(),
    }
}

impl Guarded for dfn_client {
    fn guard_state(&mut self) -> (&mut bool, &mut Message) {
        (&mut self.poisoned, &mut self.last_error)
    }
}

/// Why a client call failed: the client's error, a call out of order, or a NULL argument.
pub(crate) enum Failure {
    Client(ClientError),
    CallOrder(&'static str),
    NullArgument(&'static str),
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::Client(e) => e.fmt(f),
            Failure::CallOrder(what) | Failure::NullArgument(what) => f.write_str(what),
        }
    }
}

/// `Err` naming the NULL argument, so the handle's last-error text is this call's.
pub(crate) fn require<T>(ptr: *const T, what: &'static str) -> Result<(), (dfn_status, Failure)> {
    if ptr.is_null() {
        return Err((DFN_STATUS_NULL_ARGUMENT, Failure::NullArgument(what)));
    }
    Ok(())
}

pub(crate) fn call_order(what: &'static str) -> (dfn_status, Failure) {
    (DFN_STATUS_CALL_ORDER, Failure::CallOrder(what))
}

pub(crate) fn client_failure(e: ClientError) -> (dfn_status, Failure) {
    (e.status(), Failure::Client(e))
}

/// Fills `config` with defaults: ABI fields, service "dfinenet/default", 640×480, u16 depth.
///
/// # Safety
/// `config` is NULL or points to writable memory for one `dfn_client_config`.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`.
///
/// Real time: no allocation, bounded. Thread-safe.
#[no_mangle]
pub unsafe extern "C" fn dfn_client_config_init(config: *mut dfn_client_config) -> dfn_status {
    if config.is_null() {
        return DFN_STATUS_NULL_ARGUMENT;
    }
    let value = dfn_client_config {
        struct_size: std::mem::size_of::<dfn_client_config>() as u32,
        abi_version: DFN_ABI_VERSION,
        service_name: c"dfinenet/default".as_ptr(),
        width: 640,
        height: 480,
        depth_format: DFN_DEPTH_U16,
        reserved: 0,
    };
    // SAFETY: non-null; the caller guarantees a writable dfn_client_config.
    unsafe { config.write(value) };
    DFN_STATUS_OK
}

/// Connects to a running `dfinenet-service`: opens its services and creates this client's
/// frame pool (frames of exactly the configured size) and result subscriber.
///
/// # Safety
/// `config` is NULL or filled by `dfn_client_config_init` with a NUL-terminated
/// `service_name`; `out_client` NULL or writable; `error_buf` NULL or valid for
/// `error_buf_len` bytes.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`, `DFN_STATUS_ABI_MISMATCH`, `DFN_STATUS_INVALID_ARGUMENT` (bad
/// geometry or depth format), `DFN_STATUS_SERVICE_UNAVAILABLE` (no service of that name
/// runs, or it is full: retry later), `DFN_STATUS_PANIC`. The reason goes to `error_buf`.
///
/// Real time: NOT real-time: creates shared memory and ports.
#[no_mangle]
pub unsafe extern "C" fn dfn_client_new(
    config: *const dfn_client_config,
    out_client: *mut *mut dfn_client,
    error_buf: *mut c_char,
    error_buf_len: usize,
) -> dfn_status {
    // SAFETY: per the contract above.
    unsafe {
        create(config, out_client, error_buf, error_buf_len, "client", |c: dfn_client_config| {
            if c.service_name.is_null() {
                return Err((DFN_STATUS_NULL_ARGUMENT, "config.service_name is NULL".into()));
            }
            // SAFETY: NUL-terminated per the contract.
            let name = CStr::from_ptr(c.service_name)
                .to_str()
                .map_err(|_| (DFN_STATUS_INVALID_ARGUMENT, "config.service_name is not UTF-8".to_string()))?;
            let client = Client::connect(&ClientConfig::new(name, c.width, c.height, c.depth_format))
                .map_err(|e| (e.status(), e.to_string()))?;
            Ok(dfn_client { client, slot: None, result: None, last_error: Message::new(), poisoned: false })
        })
    }
}

impl VersionedConfig for dfn_client_config {
    const INIT: &'static str = "dfn_client_config_init";
    fn abi_version(&self) -> u32 {
        self.abi_version
    }
}

/// Disconnects: releases a loaned slot and a held result, destroys the ports. NULL is a no-op.
///
/// # Safety
/// `client` is NULL or a live handle; it must not be used afterwards.
///
/// Real time: NOT real-time (unmaps shared memory, frees).
#[no_mangle]
pub unsafe extern "C" fn dfn_client_free(client: *mut dfn_client) {
    // SAFETY: per the contract above.
    unsafe { destroy(client) }
}

/// Loans a frame slot in shared memory and describes where to write RGB and depth.
///
/// # Safety
/// `client` NULL or a live handle; `out_slot` NULL or writable.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`, `DFN_STATUS_CALL_ORDER` (a slot is already loaned),
/// `DFN_STATUS_TRANSPORT` (pool exhausted), `DFN_STATUS_POISONED`, `DFN_STATUS_PANIC`.
///
/// Real time: bounded; no allocation of ours (iceoryx2's loan makes one small one).
#[no_mangle]
pub unsafe extern "C" fn dfn_client_loan_frame(client: *mut dfn_client, out_slot: *mut dfn_frame_slot) -> dfn_status {
    // SAFETY: per the contract on `client`.
    unsafe {
        with_handle(client, |h| {
            require(out_slot, "out_slot is NULL")?;
            if h.slot.is_some() {
                return Err(call_order("a frame slot is already loaned; publish it first"));
            }
            let mut slot = h.client.loan().map_err(client_failure)?;
            let l = slot.layout();
            let base = slot.payload_mut().as_mut_ptr().cast::<u8>();
            let value = dfn_frame_slot {
                // SAFETY (both adds): the offsets lie inside the loaned payload (FrameLayout).
                rgb: base.add(l.rgb_offset_bytes),
                rgb_len: l.rgb_stride_bytes * l.height as usize,
                rgb_stride_bytes: l.rgb_stride_bytes,
                depth: base.add(l.depth_offset_bytes).cast::<c_void>(),
                depth_len: l.depth_stride_px * l.height as usize,
                depth_stride_px: l.depth_stride_px,
                width: l.width,
                height: l.height,
                depth_format: l.depth_format,
                reserved: 0,
            };
            h.slot = Some(slot);
            out_slot.write(value);
            Ok(DFN_STATUS_OK)
        })
    }
}

/// Publishes the loaned slot (no copy: the service reads this memory) and wakes the service.
/// `*out_seq` receives the frame's number, which its result carries back.
///
/// # Safety
/// `client` NULL or a live handle; `info` NULL or readable; `out_seq` NULL or writable.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`, `DFN_STATUS_CALL_ORDER` (no slot loaned), `DFN_STATUS_TRANSPORT`,
/// `DFN_STATUS_POISONED`, `DFN_STATUS_PANIC`. The slot is gone after the call either way.
///
/// Real time: bounded, no allocation, never blocks (the service's buffer overflows safely:
/// the latest frame wins).
#[no_mangle]
pub unsafe extern "C" fn dfn_client_publish(
    client: *mut dfn_client,
    info: *const dfn_client_frame_info,
    out_seq: *mut u64,
) -> dfn_status {
    // SAFETY: per the contract on `client`, `info` and `out_seq`.
    unsafe {
        with_handle(client, |h| {
            require(info, "info is NULL")?;
            require(out_seq, "out_seq is NULL")?;
            let slot =
                h.slot.take().ok_or_else(|| call_order("no frame slot is loaned; call dfn_client_loan_frame"))?;
            let i = info.read();
            let info = FrameInfo {
                timestamp_us: i.timestamp_us,
                fx_px: i.fx_px,
                fy_px: i.fy_px,
                cx_px: i.cx_px,
                cy_px: i.cy_px,
                depth_scale: i.depth_scale,
            };
            let seq = h.client.publish(slot, &info).map_err(client_failure)?;
            out_seq.write(seq);
            Ok(DFN_STATUS_OK)
        })
    }
}

/// Waits up to `timeout_us` for the result of frame `seq` and holds it in shared memory
/// (releasing a result held from before). Results of other frames and clients are skipped.
///
/// # Safety
/// `client` NULL or a live handle; `out_result` NULL or writable.
///
/// # Errors
/// `DFN_STATUS_TIMEOUT` (> 0: no result in time while the service runs — the frame was
/// superseded by a newer one; `*out_result` untouched), `DFN_STATUS_SERVICE_GONE` (no result
/// and no service: it stopped or died; publish again once it is back), `DFN_STATUS_INTERRUPTED` (> 0: a
/// signal woke the wait; check your shutdown flag, then wait again if you like), `DFN_STATUS_NULL_ARGUMENT`,
/// `DFN_STATUS_TRANSPORT`, `DFN_STATUS_POISONED`, `DFN_STATUS_PANIC`. The frame's own outcome
/// is `out_result->header->status`.
///
/// Real time: blocks at most `timeout_us` on an event listener (no spinning), no allocation.
#[no_mangle]
pub unsafe extern "C" fn dfn_client_wait_result(
    client: *mut dfn_client,
    seq: u64,
    timeout_us: u64,
    out_result: *mut dfn_client_result,
) -> dfn_status {
    // SAFETY: per the contract on `client` and `out_result`.
    unsafe {
        with_handle(client, |h| {
            require(out_result, "out_result is NULL")?;
            h.result = None;
            let r = h.client.wait_result(seq, Duration::from_micros(timeout_us)).map_err(client_failure)?;
            let value = result_view(&r);
            h.result = Some(r);
            out_result.write(value);
            Ok(DFN_STATUS_OK)
        })
    }
}

/// Hands the held result back to shared memory (its pointers become invalid).
///
/// # Safety
/// `client` NULL or a live handle.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`, `DFN_STATUS_CALL_ORDER` (no result held), `DFN_STATUS_POISONED`.
///
/// Real time: bounded, no allocation.
#[no_mangle]
pub unsafe extern "C" fn dfn_client_release_result(client: *mut dfn_client) -> dfn_status {
    // SAFETY: per the contract on `client`.
    unsafe {
        with_handle(client, |h| match h.result.take() {
            Some(_) => Ok(DFN_STATUS_OK),
            None => Err(call_order("no result is held")),
        })
    }
}

/// Copies the message of the last failed call on this handle (NUL-terminated; empty when
/// none) into `buf`, and its length without the NUL into `*out_len`.
///
/// # Safety
/// `client` NULL or a live handle; `buf` NULL or valid for `buf_len` bytes; `out_len` NULL
/// or writable.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`; `DFN_STATUS_BUFFER_TOO_SMALL` (nothing written;
/// `DFN_ERROR_MAX_LEN` bytes always suffice).
///
/// Real time: no allocation, bounded.
#[no_mangle]
pub unsafe extern "C" fn dfn_client_last_error(
    client: *const dfn_client,
    buf: *mut c_char,
    buf_len: usize,
    out_len: *mut usize,
) -> dfn_status {
    if client.is_null() || buf.is_null() || out_len.is_null() {
        return DFN_STATUS_NULL_ARGUMENT;
    }
    // SAFETY: a live handle (only read), and buf/out_len valid, per the contract.
    catch_unwind(AssertUnwindSafe(|| unsafe { copy_last_error(&(*client).last_error, buf, buf_len, out_len) }))
        .unwrap_or(DFN_STATUS_PANIC)
}
