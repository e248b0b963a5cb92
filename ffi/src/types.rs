//! `#[repr(C)]` structs of the C ABI, and their conversion to and from the runtime's types.

use std::ffi::c_char;

use dfinenet_runtime::align::{AlignQuality, AlignStart};
use dfinenet_runtime::nalgebra::Isometry3;
use dfinenet_runtime::pose::{quaternion_xyzw, to_row_major};
use dfinenet_runtime::{FrameResult, StageTimings};

/// Version of the C ABI (structs and function signatures). Bumped on any incompatible change.
pub const DFN_ABI_VERSION: u32 = 3;
/// Bytes `dfn_engine_last_error` may need, terminating NUL included.
pub const DFN_ERROR_MAX_LEN: usize = 512;

/// Depth samples are `uint16_t`, `depth_m = raw / depth_scale` (TUM 5000, KITTI 256); 0 = missing.
pub const DFN_DEPTH_U16: u32 = 1;
/// Depth samples are `float` metres; 0, NaN, ±inf and negative values are missing.
pub const DFN_DEPTH_F32: u32 = 2;
/// Version of the shared-memory layout (`dfn_shm_frame_header`, `dfn_shm_result_header`).
pub const DFN_SHM_PROTOCOL_VERSION: u32 = 2;
/// `dfn_shm_frame_header.rgb_format`: interleaved 8-bit R, G, B.
pub const DFN_RGB8: u32 = 1;
/// Alignment of a frame payload and of the depth plane inside it, bytes.
pub const DFN_SHM_PAYLOAD_ALIGNMENT: usize = 64;
/// Bytes of `dfn_shm_result_header.error` (NUL-terminated).
pub const DFN_SHM_ERROR_LEN: usize = 256;

// cbindgen emits constants of this crate only: the shared-memory protocol's are repeated
// here as literals and held equal to dfinenet-transport's, which the service and clients use.
const _: () = {
    use dfinenet_transport::protocol as shm;
    assert!(DFN_DEPTH_U16 == shm::DFN_DEPTH_U16 && DFN_DEPTH_F32 == shm::DFN_DEPTH_F32);
    assert!(DFN_SHM_PROTOCOL_VERSION == shm::DFN_SHM_PROTOCOL_VERSION && DFN_RGB8 == shm::DFN_RGB8);
    assert!(DFN_SHM_PAYLOAD_ALIGNMENT == shm::DFN_SHM_PAYLOAD_ALIGNMENT);
    assert!(DFN_SHM_ERROR_LEN == shm::DFN_SHM_ERROR_LEN);
};

/// `dfn_pose_refine.start`: the refinement did not run (no previous frame, or switched off).
pub const DFN_REFINE_START_NONE: u32 = 0;
/// `dfn_pose_refine.start`: it started from the pose graph's estimate.
pub const DFN_REFINE_START_NETWORK: u32 = 1;
/// `dfn_pose_refine.start`: it started from the constant-velocity prior (the last motion again).
pub const DFN_REFINE_START_CONSTANT_VELOCITY: u32 = 2;
/// `dfn_pose_refine.start`: it started from no motion.
pub const DFN_REFINE_START_IDENTITY: u32 = 3;

const _: () = {
    assert!(DFN_REFINE_START_NONE == AlignStart::None as u32 && DFN_REFINE_START_NETWORK == AlignStart::Network as u32);
    assert!(DFN_REFINE_START_CONSTANT_VELOCITY == AlignStart::ConstantVelocity as u32);
    assert!(DFN_REFINE_START_IDENTITY == AlignStart::Identity as u32);
};

/// No previous frame (first frame, after reset or drop): relative pose is identity.
pub const DFN_FLAG_NO_PREVIOUS_FRAME: u32 = 1;
/// The previous frame was dropped because of a time gap above `max_frame_gap_us`.
pub const DFN_FLAG_TIME_GAP: u32 = 2;
/// Some depth samples were NaN, ±inf or negative and were treated as missing.
pub const DFN_FLAG_REJECTED_DEPTH: u32 = 4;
/// No valid depth sample: depth from RGB alone (only with `require_valid_depth = 0`).
pub const DFN_FLAG_NO_VALID_DEPTH: u32 = 8;
/// The pose refinement ran but did not improve on its start; the pose is that start
/// (`dfn_frame_result.pose_refine.start` says which).
pub const DFN_FLAG_POSE_NOT_REFINED: u32 = 16;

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
    /// Reserved, zero.
    pub reserved: [u8; 6],
}

/// Default `dfn_config.memory_budget_bytes` (64 MiB). A literal, because cbindgen silently
/// drops constants it cannot evaluate; the assertion below keeps it equal to the runtime's.
pub const DFN_DEFAULT_MEMORY_BUDGET: u64 = 67_108_864;
const _: () = assert!(DFN_DEFAULT_MEMORY_BUDGET == dfinenet_runtime::memory::DEFAULT_BUDGET_BYTES as u64);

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
    /// Depth at the frame's resolution (width·height floats), or NULL for none.
    pub sensor_res: *mut f32,
    /// Length of `sensor_res`, floats.
    pub sensor_res_len: usize,
}

// The result structs are shared with the shared-memory protocol (a result sample carries a
// dfn_frame_result), so they are defined once, in dfinenet-transport, and re-exported here.
pub use dfinenet_transport::protocol::{dfn_frame_result, dfn_pose, dfn_pose_refine, dfn_timings};

/// `T` in the C ABI's three forms.
pub fn c_pose(p: &Isometry3<f64>) -> dfn_pose {
    let t = p.translation.vector;
    dfn_pose { matrix_row_major: to_row_major(p), translation_m: [t.x, t.y, t.z], quaternion_xyzw: quaternion_xyzw(p) }
}

fn micros(d: std::time::Duration) -> u32 {
    u32::try_from(d.as_micros()).unwrap_or(u32::MAX)
}

/// Stage timings in µs (saturating).
pub fn c_timings(t: &StageTimings) -> dfn_timings {
    dfn_timings {
        preprocess_us: micros(t.preprocess),
        depth_graph_us: micros(t.depth_graph),
        pose_graph_us: micros(t.pose_graph),
        postprocess_us: micros(t.postprocess),
        pose_refine_us: micros(t.pose_refine),
        total_us: micros(t.total),
    }
}

/// The pose refinement's outcome as the C ABI carries it.
pub fn c_pose_refine(q: &AlignQuality) -> dfn_pose_refine {
    dfn_pose_refine {
        start: q.start as u32,
        refined: u32::from(q.refined),
        iterations: q.iterations,
        cost: q.cost,
        inlier_share: q.inlier_share,
        warped_share: q.warped_share,
    }
}

/// An engine result as the C ABI (and a result sample) carries it.
pub fn c_frame_result(r: &FrameResult) -> dfn_frame_result {
    dfn_frame_result {
        seq: r.seq,
        timestamp_us: r.timestamp_us,
        prev_from_current: c_pose(&r.prev_from_current),
        world_from_current: c_pose(&r.world_from_current),
        pose_vec6: r.pose_vec6,
        flags: r.flags.0,
        valid_depth_px: r.valid_depth_px,
        rejected_depth_px: r.rejected_depth_px,
        model_valid_depth_px: r.model_valid_depth_px,
        timings: c_timings(&r.timings),
        pose_refine: c_pose_refine(&r.pose_refine),
    }
}

// The same sizes are asserted with _Static_assert in tests/c/dfinenet_roundtrip.c.
const _: () = {
    assert!(std::mem::size_of::<dfn_config>() == 80);
    assert!(std::mem::size_of::<dfn_memory_stats>() == 48);
    assert!(std::mem::size_of::<dfn_frame>() == 104);
    assert!(std::mem::size_of::<dfn_depth_out>() == 32);
    assert!(std::mem::size_of::<dfn_pose>() == 184);
    assert!(std::mem::size_of::<dfn_frame_result>() == 472);
};
