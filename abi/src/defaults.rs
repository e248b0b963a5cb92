//! Versions, formats and the engine's default settings: one definition each, read by the
//! runtime (`EngineConfig::new`), the C ABI (`dfn_config_init`) and the service's config.

/// Version of the C ABI (structs and function signatures). Bumped on any incompatible change.
pub const DFN_ABI_VERSION: u32 = 3;
/// Version of the shared-memory layout (`dfn_shm_frame_header`, `dfn_shm_result_header`); a
/// service answers a frame of another version with `DFN_STATUS_PROTOCOL` instead of reading it.
pub const DFN_SHM_PROTOCOL_VERSION: u32 = 3;
/// Bytes `dfn_engine_last_error` (and the other `_last_error` calls) may need, NUL included.
pub const DFN_ERROR_MAX_LEN: usize = 512;

/// Depth samples are `uint16_t`, `depth_m = raw / depth_scale` (TUM 5000, KITTI 256); 0 = missing.
pub const DFN_DEPTH_U16: u32 = 1;
/// Depth samples are `float` metres; 0, NaN, ±inf and negative values are missing.
pub const DFN_DEPTH_F32: u32 = 2;
/// `dfn_shm_frame_header.rgb_format`: interleaved 8-bit R, G, B.
pub const DFN_RGB8: u32 = 1;

/// Default fixed memory for the frame path, bytes (64 MiB): reserved and pre-faulted by the
/// first engine of a process (docs/design.md §8).
pub const DFN_DEFAULT_MEMORY_BUDGET: u64 = 67_108_864;
/// Default gap between frames above which the previous frame is dropped (1 s), µs.
pub const DFN_DEFAULT_MAX_FRAME_GAP_US: u64 = 1_000_000;
/// Default `dfn_config.pin_workers`: the depth and pose workers pinned to the first two cores.
pub const DFN_DEFAULT_PIN_WORKERS: u8 = 1;
/// Default `dfn_config.depth_threads`: tract splits the depth graph's matrix products over both
/// cores (docs/design.md §3, "Both cores for the depth graph").
pub const DFN_DEFAULT_DEPTH_THREADS: u8 = 2;
/// Default `dfn_config.require_valid_depth`: frames without a valid depth sample are refused.
pub const DFN_DEFAULT_REQUIRE_VALID_DEPTH: u8 = 1;
