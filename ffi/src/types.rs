//! `#[repr(C)]` structs that only the C ABI's functions take (the ones shared with shared
//! memory and the runtime are in dfinenet-abi).

use std::ffi::c_char;

/// How to build an engine. Fill with `dfn_config_init`, then set the model sources.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct dfn_config {
    /// `sizeof(dfn_config)`, set by `dfn_config_init`; checked by `dfn_engine_new`.
    pub struct_size: u32,
    /// `DFN_ABI_VERSION` of the header the caller was compiled with; set by `dfn_config_init`.
    pub abi_version: u32,
    /// Depth graph file (NUL-terminated path), or NULL to load from `depth_model_data`.
    pub depth_model_path: *const c_char,
    /// Pose graph file, or NULL to load from `pose_model_data`.
    pub pose_model_path: *const c_char,
    /// Depth graph ONNX bytes (used when `depth_model_path` is NULL); copied by `dfn_engine_new`.
    pub depth_model_data: *const u8,
    /// Length of `depth_model_data`, bytes.
    pub depth_model_len: usize,
    /// Pose graph ONNX bytes (used when `pose_model_path` is NULL); copied by `dfn_engine_new`.
    pub pose_model_data: *const u8,
    /// Length of `pose_model_data`, bytes.
    pub pose_model_len: usize,
    /// A gap between frames above this drops the previous frame; 0 = never. Default 1 000 000 µs.
    pub max_frame_gap_us: u64,
    /// Fixed memory for the frame path, bytes (default `DFN_DEFAULT_MEMORY_BUDGET`): reserved
    /// and pre-faulted by the first engine; the library serves every allocation from it from
    /// then on (0: the system allocator serves tract's per-frame tensors).
    pub memory_budget_bytes: u64,
    /// 1: pin the two worker threads to the first two cores (default); 0: leave them to the OS.
    pub pin_workers: u8,
    /// 1: refuse frames without valid depth (default); 0: run them on RGB alone, flagged.
    pub require_valid_depth: u8,
    /// Threads for the depth graph (default `DFN_DEFAULT_DEPTH_THREADS`, 2; 0 also means the
    /// default): 1 runs it on the depth worker alone; more let tract split its matrix products
    /// over that many threads, never more than the machine has cores.
    pub depth_threads: u8,
    /// Reserved, zero.
    pub reserved: [u8; 5],
}

/// The fixed-memory pool's footprint (one pool per process, shared by every engine).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct dfn_memory_stats {
    /// Size of the arena reserved at init, bytes (0: no fixed memory).
    pub reserved_bytes: u64,
    /// Bytes of the arena carved into blocks so far (the high-water mark; constant after
    /// warm-up).
    pub high_water_bytes: u64,
    /// Bytes in blocks handed out now.
    pub in_use_bytes: u64,
    /// Most bytes handed out at once.
    pub peak_in_use_bytes: u64,
    /// Allocations served from the arena since it was reserved.
    pub pool_allocations: u64,
    /// Allocations the arena could not hold (each failed its frame with
    /// `DFN_STATUS_OUT_OF_FIXED_MEMORY`).
    pub overflow_allocations: u64,
}

impl From<dfinenet_runtime::memory::MemoryStats> for dfn_memory_stats {
    fn from(m: dfinenet_runtime::memory::MemoryStats) -> Self {
        Self {
            reserved_bytes: m.reserved_bytes as u64,
            high_water_bytes: m.high_water_bytes as u64,
            in_use_bytes: m.in_use_bytes as u64,
            peak_in_use_bytes: m.peak_in_use_bytes as u64,
            pool_allocations: m.pool_allocations,
            overflow_allocations: m.overflow_allocations,
        }
    }
}

/// One camera frame. Pointers are borrowed for the duration of the call only.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct dfn_frame {
    /// Capture time, µs on a monotonic clock; must increase from frame to frame.
    pub timestamp_us: u64,
    /// Interleaved RGB8, rows `rgb_stride_bytes` apart.
    pub rgb: *const u8,
    /// Bytes readable at `rgb`.
    pub rgb_len: usize,
    /// Distance between row starts, bytes (≥ 3·width).
    pub rgb_stride_bytes: usize,
    /// Image width, pixels (RGB and depth).
    pub width: u32,
    /// Image height, pixels (RGB and depth).
    pub height: u32,
    /// `DFN_DEPTH_U16` or `DFN_DEPTH_F32`.
    pub depth_format: u32,
    /// u16 raw units per metre (`DFN_DEPTH_U16` only).
    pub depth_scale: f32,
    /// Depth samples registered to the RGB image (`uint16_t*` or `float*` per `depth_format`).
    pub depth: *const core::ffi::c_void,
    /// Samples readable at `depth` (elements, not bytes).
    pub depth_len: usize,
    /// Distance between row starts, samples (≥ width).
    pub depth_stride_px: usize,
    /// Focal length x, pixels of this image.
    pub fx_px: f64,
    /// Focal length y, pixels.
    pub fy_px: f64,
    /// Principal point x, pixels.
    pub cx_px: f64,
    /// Principal point y, pixels.
    pub cy_px: f64,
}

/// Where depth goes (metres, row-major, tightly packed). Caller-owned.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct dfn_depth_out {
    /// Depth at model resolution: exactly W·H floats (`dfn_engine_model_size`). Required.
    pub model_res: *mut f32,
    /// Length of `model_res`, floats.
    pub model_res_len: usize,
    /// Depth at the frame's resolution (width·height floats): the model's depth enlarged,
    /// with accurate input samples passed through (docs/design.md §4, "Samples at sensor
    /// resolution"); or NULL for none.
    pub sensor_res: *mut f32,
    /// Length of `sensor_res`, floats.
    pub sensor_res_len: usize,
}

// The same sizes are asserted with _Static_assert in tests/c/dfinenet_roundtrip.c.
const _: () = {
    assert!(std::mem::size_of::<dfn_config>() == 80);
    assert!(std::mem::size_of::<dfn_memory_stats>() == 48);
    assert!(std::mem::size_of::<dfn_frame>() == 104);
    assert!(std::mem::size_of::<dfn_depth_out>() == 32);
};
