//! `dfn_engine_*`: the engine handle.

use std::ffi::{c_char, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};

use dfinenet_runtime::{
    DepthOut, DepthPixels, DepthPlaneError, Engine, EngineConfig, Frame, FrameGeometry, Intrinsics, ModelSource,
};

use crate::handle::{create, destroy, with_handle, Guarded, VersionedConfig};
use crate::message::{copy_last_error, set_message, Message};
use crate::types::*;
use dfinenet_abi::*;

/// Opaque engine handle. Create with `dfn_engine_new`, destroy with `dfn_engine_free`.
/// One thread at a time may call functions on a handle.
pub struct dfn_engine {
    engine: Engine,
    last_error: Message,
    poisoned: bool,
    #[cfg(test)]
    panic_on_next_call: bool,
}

impl Guarded for dfn_engine {
    fn guard_state(&mut self) -> (&mut bool, &mut Message) {
        (&mut self.poisoned, &mut self.last_error)
    }
}

/// Runs `body` on the handle behind `engine` inside the handle guard (`body` keeps its own
/// messages; panics poison the handle).
///
/// # Safety
/// `engine` is NULL or a live handle from `dfn_engine_new`, used by one thread at a time.
unsafe fn with_engine(engine: *mut dfn_engine, body: impl FnOnce(&mut dfn_engine) -> dfn_status) -> dfn_status {
    // SAFETY: per the contract above.
    unsafe {
        with_handle(engine, |h| {
            #[cfg(test)]
            if std::mem::take(&mut h.panic_on_next_call) {
                panic!("test-triggered panic");
            }
            Ok::<_, (dfn_status, std::convert::Infallible)>(body(h))
        })
    }
}

/// Fills `config` with defaults: ABI fields set, no model sources, workers pinned, 1 s gap
/// limit, valid depth required, `DFN_DEFAULT_MEMORY_BUDGET` of fixed memory,
/// `DFN_DEFAULT_DEPTH_THREADS` threads for the depth graph.
///
/// # Safety
/// `config` is NULL or points to writable memory for one `dfn_config`.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT` when `config` is NULL.
///
/// Real time: no allocation, bounded. Thread-safe.
#[no_mangle]
pub unsafe extern "C" fn dfn_config_init(config: *mut dfn_config) -> dfn_status {
    if config.is_null() {
        return DFN_STATUS_NULL_ARGUMENT;
    }
    let value = || dfn_config {
        struct_size: std::mem::size_of::<dfn_config>() as u32,
        abi_version: DFN_ABI_VERSION,
        depth_model_path: std::ptr::null(),
        pose_model_path: std::ptr::null(),
        depth_model_data: std::ptr::null(),
        depth_model_len: 0,
        pose_model_data: std::ptr::null(),
        pose_model_len: 0,
        max_frame_gap_us: DFN_DEFAULT_MAX_FRAME_GAP_US,
        memory_budget_bytes: DFN_DEFAULT_MEMORY_BUDGET,
        pin_workers: DFN_DEFAULT_PIN_WORKERS,
        require_valid_depth: DFN_DEFAULT_REQUIRE_VALID_DEPTH,
        depth_threads: DFN_DEFAULT_DEPTH_THREADS,
        reserved: [0; 5],
    };
    // Guarded like every other entry point, although nothing here can panic.
    catch_unwind(|| {
        // SAFETY: non-null; the caller guarantees a writable dfn_config.
        unsafe { config.write(value()) };
        DFN_STATUS_OK
    })
    .unwrap_or(DFN_STATUS_PANIC)
}

/// Model source from a path or from bytes.
///
/// # Safety
/// `path` is NULL or a NUL-terminated string; `data` is NULL or valid for `len` bytes.
unsafe fn model_source(
    path: *const c_char,
    data: *const u8,
    len: usize,
    what: &str,
) -> Result<ModelSource, (dfn_status, String)> {
    if !path.is_null() {
        // SAFETY: NUL-terminated per the contract.
        let p = unsafe { CStr::from_ptr(path) };
        let p = p.to_str().map_err(|_| (DFN_STATUS_INVALID_ARGUMENT, format!("{what} model path is not UTF-8")))?;
        return Ok(ModelSource::path(p));
    }
    if data.is_null() {
        return Err((DFN_STATUS_NULL_ARGUMENT, format!("{what} model: neither a path nor data given")));
    }
    // SAFETY: `len` readable bytes at `data` per the contract; copied before returning.
    Ok(ModelSource::bytes(unsafe { std::slice::from_raw_parts(data, len) }))
}

/// Loads and checks both graphs and creates every buffer and worker thread.
///
/// Each model comes from its path when the path is non-NULL, else from its bytes (copied;
/// the caller may free them after the call).
///
/// # Safety
/// `config` is NULL or a `dfn_config` filled by `dfn_config_init`, its strings NUL-terminated
/// and its buffers valid for their lengths; `out_engine` is NULL or writable; `error_buf` is
/// NULL or valid for `error_buf_len` bytes.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`, `DFN_STATUS_ABI_MISMATCH`, `DFN_STATUS_INVALID_ARGUMENT`,
/// `DFN_STATUS_MODEL_IO`, `DFN_STATUS_MODEL_INVALID`, `DFN_STATUS_MODEL_CONTRACT`,
/// `DFN_STATUS_THREAD`, `DFN_STATUS_FIXED_MEMORY` (the arena could not be reserved, or an
/// earlier engine reserved a smaller one), `DFN_STATUS_OUT_OF_FIXED_MEMORY` (the warm-up
/// frames did not fit the budget), `DFN_STATUS_PANIC`. On failure the reason is copied into `error_buf`
/// (NUL-terminated, truncated to fit) and `*out_engine` is left untouched.
///
/// Real time: NOT real-time: reads files, allocates, starts two threads, reserves the fixed
/// arena and runs warm-up frames. Thread-safe.
#[no_mangle]
pub unsafe extern "C" fn dfn_engine_new(
    config: *const dfn_config,
    out_engine: *mut *mut dfn_engine,
    error_buf: *mut c_char,
    error_buf_len: usize,
) -> dfn_status {
    // SAFETY: per the contract above.
    unsafe {
        create(config, out_engine, error_buf, error_buf_len, "engine", |c: dfn_config| {
            if c.pin_workers > 1 || c.require_valid_depth > 1 {
                return Err((DFN_STATUS_INVALID_ARGUMENT, "pin_workers and require_valid_depth must be 0 or 1".into()));
            }
            // SAFETY: per the contract on the config's strings and buffers.
            let depth = model_source(c.depth_model_path, c.depth_model_data, c.depth_model_len, "depth")?;
            // SAFETY: as above.
            let pose = model_source(c.pose_model_path, c.pose_model_data, c.pose_model_len, "pose")?;
            let mut config = EngineConfig::new(depth, pose);
            config.pin_workers = c.pin_workers == 1;
            config.require_valid_depth = c.require_valid_depth == 1;
            if c.depth_threads > 0 {
                config.depth_threads = usize::from(c.depth_threads);
            }
            config.max_frame_gap_us = (c.max_frame_gap_us > 0).then_some(c.max_frame_gap_us);
            config.memory_budget_bytes = match usize::try_from(c.memory_budget_bytes) {
                Ok(0) => None,
                Ok(n) => Some(n),
                Err(_) => {
                    return Err((DFN_STATUS_INVALID_ARGUMENT, "memory_budget_bytes does not fit this platform".into()))
                }
            };
            let engine = Engine::new(config).map_err(|e| (e.status(), e.to_string()))?;
            Ok(dfn_engine {
                engine,
                last_error: Message::new(),
                poisoned: false,
                #[cfg(test)]
                panic_on_next_call: false,
            })
        })
    }
}

impl VersionedConfig for dfn_config {
    const INIT: &'static str = "dfn_config_init";
    fn abi_version(&self) -> u32 {
        self.abi_version
    }
}

/// Destroys the engine: joins its worker threads and frees its memory. NULL is a no-op.
///
/// # Safety
/// `engine` is NULL or a live handle; it must not be used afterwards.
///
/// Real time: NOT real-time (joins threads, frees memory).
#[no_mangle]
pub unsafe extern "C" fn dfn_engine_free(engine: *mut dfn_engine) {
    // SAFETY: per the contract above.
    unsafe { destroy(engine) }
}

/// The depth output resolution W×H (the length `dfn_depth_out.model_res` must have is W·H).
///
/// # Safety
/// `engine` is NULL or a live handle; `width`, `height` NULL or writable.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`, `DFN_STATUS_POISONED`, `DFN_STATUS_PANIC`.
///
/// Real time: no allocation, bounded.
#[no_mangle]
pub unsafe extern "C" fn dfn_engine_model_size(
    engine: *mut dfn_engine,
    width: *mut u32,
    height: *mut u32,
) -> dfn_status {
    // SAFETY: per the contract.
    unsafe {
        with_engine(engine, |h| {
            if width.is_null() || height.is_null() {
                set_message(
                    &mut h.last_error,
                    format_args!("{} is NULL", if width.is_null() { "width" } else { "height" }),
                );
                return DFN_STATUS_NULL_ARGUMENT;
            }
            let (w, hh) = h.engine.depth_size();
            width.write(w);
            height.write(hh);
            DFN_STATUS_OK
        })
    }
}

/// Builds a runtime frame view over the C frame's buffers.
///
/// # Safety
/// The frame's pointers are valid for their stated lengths for the lifetime `'a`.
unsafe fn frame_view<'a>(f: &dfn_frame) -> Result<Frame<'a>, (dfn_status, &'static str)> {
    if f.rgb.is_null() {
        return Err((DFN_STATUS_NULL_ARGUMENT, "frame.rgb is NULL"));
    }
    if f.depth.is_null() {
        return Err((DFN_STATUS_NULL_ARGUMENT, "frame.depth is NULL"));
    }
    let unknown_format = (DFN_STATUS_INVALID_ARGUMENT, "frame.depth_format is neither DFN_DEPTH_U16 nor DFN_DEPTH_F32");
    let sample_bytes = DepthPixels::sample_bytes(f.depth_format).ok_or(unknown_format)?;
    // Alignment before any slice exists: even an unused misaligned one would be undefined behaviour.
    if !(f.depth as usize).is_multiple_of(sample_bytes) {
        return Err((DFN_STATUS_INVALID_ARGUMENT, "frame.depth is not aligned for its sample type"));
    }
    // A length beyond isize::MAX bytes cannot be true of any buffer (and no slice may claim it).
    let depth_bytes = f
        .depth_len
        .checked_mul(sample_bytes)
        .filter(|&n| isize::try_from(n).is_ok())
        .ok_or((DFN_STATUS_FRAME_BUFFER, "frame.depth_len is larger than any buffer can be"))?;
    if isize::try_from(f.rgb_len).is_err() {
        return Err((DFN_STATUS_FRAME_BUFFER, "frame.rgb_len is larger than any buffer can be"));
    }
    // SAFETY: per the contract, rgb_len readable bytes at rgb and depth_len readable samples
    // (depth_bytes bytes) at depth.
    let (rgb, depth) = unsafe {
        (std::slice::from_raw_parts(f.rgb, f.rgb_len), std::slice::from_raw_parts(f.depth.cast::<u8>(), depth_bytes))
    };
    let pixels = DepthPixels::from_bytes(f.depth_format, depth, f.depth_scale).map_err(|e| match e {
        DepthPlaneError::UnknownFormat(_) => unknown_format,
        DepthPlaneError::Misaligned => (DFN_STATUS_INVALID_ARGUMENT, "frame.depth is not aligned for its sample type"),
    })?;
    let geometry = FrameGeometry {
        timestamp_us: f.timestamp_us,
        width: f.width,
        height: f.height,
        rgb_stride_bytes: f.rgb_stride_bytes,
        depth_stride_px: f.depth_stride_px,
        intrinsics: Intrinsics { fx_px: f.fx_px, fy_px: f.fy_px, cx_px: f.cx_px, cy_px: f.cy_px },
    };
    Ok(Frame::from_planes(&geometry, rgb, pixels))
}

/// Runs both graphs on `frame`: depth into `depth_out`, poses and timings into `result`.
///
/// On any error nothing is written to `result`, the engine's state (previous frame,
/// trajectory, timestamps) is unchanged and the next good frame is processed; the reason is
/// available from `dfn_engine_last_error`.
///
/// # Safety
/// `engine` is NULL or a live handle; `frame`, `depth_out`, `result` NULL or valid; the
/// frame's and depth_out's buffers valid for their stated lengths during the call.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`, `DFN_STATUS_INVALID_ARGUMENT`, `DFN_STATUS_FRAME_SIZE`,
/// `DFN_STATUS_FRAME_STRIDE`, `DFN_STATUS_FRAME_BUFFER`, `DFN_STATUS_DEPTH_SCALE`,
/// `DFN_STATUS_DEPTH_SIZE_MISMATCH`, `DFN_STATUS_INTRINSICS`, `DFN_STATUS_TIMESTAMP`,
/// `DFN_STATUS_NO_VALID_DEPTH`, `DFN_STATUS_OUTPUT_SIZE`, `DFN_STATUS_INFERENCE`,
/// `DFN_STATUS_OUT_OF_FIXED_MEMORY`, `DFN_STATUS_PANIC`, `DFN_STATUS_POISONED`.
///
/// Real time: with fixed memory (the default) no call into the system allocator, tract's
/// per-op tensors included; no thread creation; blocks until both worker threads finish
/// (bounded by the graphs' run time). One thread at a time per handle.
#[no_mangle]
pub unsafe extern "C" fn dfn_engine_process(
    engine: *mut dfn_engine,
    frame: *const dfn_frame,
    depth_out: *const dfn_depth_out,
    result: *mut dfn_frame_result,
) -> dfn_status {
    // SAFETY: per the contract.
    unsafe {
        with_engine(engine, |h| {
            let refuse = |h: &mut dfn_engine, status: dfn_status, msg: &str| {
                set_message(&mut h.last_error, format_args!("{msg}"));
                status
            };
            if frame.is_null() {
                return refuse(h, DFN_STATUS_NULL_ARGUMENT, "frame is NULL");
            }
            if depth_out.is_null() {
                return refuse(h, DFN_STATUS_NULL_ARGUMENT, "depth_out is NULL");
            }
            if result.is_null() {
                return refuse(h, DFN_STATUS_NULL_ARGUMENT, "result is NULL");
            }
            let (f, out) = (&*frame, &*depth_out);
            if out.model_res.is_null() {
                return refuse(h, DFN_STATUS_NULL_ARGUMENT, "depth_out.model_res is NULL");
            }
            let view = match frame_view(f) {
                Ok(v) => v,
                Err((status, msg)) => return refuse(h, status, msg),
            };
            // SAFETY: per the contract on depth_out's buffers.
            let model_res = std::slice::from_raw_parts_mut(out.model_res, out.model_res_len);
            let sensor_res =
                (!out.sensor_res.is_null()).then(|| std::slice::from_raw_parts_mut(out.sensor_res, out.sensor_res_len));
            match h.engine.process(&view, &mut DepthOut { model_res, sensor_res }) {
                Ok(r) => {
                    result.write(r.to_c());
                    DFN_STATUS_OK
                }
                Err(e) => {
                    set_message(&mut h.last_error, format_args!("{e}"));
                    e.status()
                }
            }
        })
    }
}

/// Starts over: previous frame and timestamps forgotten, trajectory back to identity.
///
/// # Safety
/// `engine` is NULL or a live handle.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`, `DFN_STATUS_POISONED`, `DFN_STATUS_PANIC`.
///
/// Real time: no allocation, bounded.
#[no_mangle]
pub unsafe extern "C" fn dfn_engine_reset(engine: *mut dfn_engine) -> dfn_status {
    // SAFETY: per the contract.
    unsafe {
        with_engine(engine, |h| {
            h.engine.reset();
            DFN_STATUS_OK
        })
    }
}

/// Forgets the previous frame (e.g. after a camera gap): the next frame gets an identity
/// relative pose and chains from the current world pose.
///
/// # Safety
/// `engine` is NULL or a live handle.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`, `DFN_STATUS_POISONED`, `DFN_STATUS_PANIC`.
///
/// Real time: no allocation, bounded.
#[no_mangle]
pub unsafe extern "C" fn dfn_engine_drop_previous(engine: *mut dfn_engine) -> dfn_status {
    // SAFETY: per the contract.
    unsafe {
        with_engine(engine, |h| {
            h.engine.drop_previous_frame();
            DFN_STATUS_OK
        })
    }
}

/// Copies the message of the last failed call on this handle (NUL-terminated; empty when
/// none) into `buf`, and its length without the NUL into `*out_len`.
///
/// # Safety
/// `engine` is NULL or a live handle; `buf` NULL or valid for `buf_len` bytes; `out_len`
/// NULL or writable.
///
/// # Errors
/// `DFN_STATUS_NULL_ARGUMENT`; `DFN_STATUS_BUFFER_TOO_SMALL` when the message and its NUL do
/// not fit (nothing written; `DFN_ERROR_MAX_LEN` bytes always suffice). Works on a poisoned
/// handle too, so the panic's message can be read.
///
/// Real time: no allocation, bounded.
#[no_mangle]
pub unsafe extern "C" fn dfn_engine_last_error(
    engine: *const dfn_engine,
    buf: *mut c_char,
    buf_len: usize,
    out_len: *mut usize,
) -> dfn_status {
    if engine.is_null() || buf.is_null() || out_len.is_null() {
        return DFN_STATUS_NULL_ARGUMENT;
    }
    // SAFETY: a live handle (only read), and buf/out_len valid, per the contract.
    catch_unwind(AssertUnwindSafe(|| unsafe { copy_last_error(&(*engine).last_error, buf, buf_len, out_len) }))
        .unwrap_or(DFN_STATUS_PANIC)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Arms the test-only panic hook: the next call on the handle panics inside the guard.
    pub(crate) fn arm_panic(engine: *mut dfn_engine) {
        unsafe { (*engine).panic_on_next_call = true };
    }

    fn fixture(name: &str) -> std::ffi::CString {
        std::ffi::CString::new(dfinenet_test_support::model(name).to_str().unwrap()).unwrap()
    }

    #[test]
    fn depth_threads_come_from_the_config_and_zero_means_the_default() {
        let (d, p) = (fixture("depth.onnx"), fixture("pose.onnx"));
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let default = usize::from(DFN_DEFAULT_DEPTH_THREADS).min(cores);
        for (asked, expected) in [(None, default), (Some(0), default), (Some(1), 1), (Some(255), cores)] {
            let mut config = std::mem::MaybeUninit::<dfn_config>::uninit();
            unsafe {
                assert_eq!(dfn_config_init(config.as_mut_ptr()), DFN_STATUS_OK);
                let mut config = config.assume_init();
                assert_eq!(config.depth_threads, DFN_DEFAULT_DEPTH_THREADS);
                config.depth_model_path = d.as_ptr();
                config.pose_model_path = p.as_ptr();
                config.pin_workers = 0;
                config.memory_budget_bytes = 0;
                if let Some(n) = asked {
                    config.depth_threads = n;
                }
                let mut engine = std::ptr::null_mut();
                assert_eq!(dfn_engine_new(&config, &mut engine, std::ptr::null_mut(), 0), DFN_STATUS_OK);
                assert_eq!((*engine).engine.depth_threads(), expected, "asked for {asked:?}");
                dfn_engine_free(engine);
            }
        }
    }

    #[test]
    fn a_panic_returns_panic_then_poisoned_and_last_error_says_so() {
        let (d, p) = (fixture("depth.onnx"), fixture("pose.onnx"));
        let mut config = std::mem::MaybeUninit::<dfn_config>::uninit();
        unsafe {
            assert_eq!(dfn_config_init(config.as_mut_ptr()), DFN_STATUS_OK);
            let mut config = config.assume_init();
            config.depth_model_path = d.as_ptr();
            config.pose_model_path = p.as_ptr();
            config.pin_workers = 0;
            let mut engine = std::ptr::null_mut();
            assert_eq!(dfn_engine_new(&config, &mut engine, std::ptr::null_mut(), 0), DFN_STATUS_OK);
            arm_panic(engine);
            assert_eq!(dfn_engine_reset(engine), DFN_STATUS_PANIC);
            assert_eq!(dfn_engine_reset(engine), DFN_STATUS_POISONED);
            let (mut w, mut h) = (0, 0);
            assert_eq!(dfn_engine_model_size(engine, &mut w, &mut h), DFN_STATUS_POISONED);
            let mut buf = [0 as c_char; DFN_ERROR_MAX_LEN];
            let mut len = 0;
            assert_eq!(dfn_engine_last_error(engine, buf.as_mut_ptr(), buf.len(), &mut len), DFN_STATUS_OK);
            assert!(CStr::from_ptr(buf.as_ptr()).to_str().unwrap().contains("panic"));
            dfn_engine_free(engine);
        }
    }
}
