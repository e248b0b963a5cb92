//! # dfinenet-runtime
//!
//! The DFineNet inference engine (Zhang et al., 2019): dense depth in metres and camera
//! ego-motion from an RGB image plus sparse, noisy depth (LiDAR, ToF, stereo), running two
//! ONNX graphs with tract. See docs/design.md §3–§5 for the data flow, the model contract,
//! units and the pose convention.
//!
//! By default an engine reserves fixed memory at init (design §8): the binary installs
//! [`memory::FixedMemory`] as its global allocator
//! (`#[global_allocator] static A: FixedMemory = FixedMemory::system();`), or sets
//! `EngineConfig::memory_budget_bytes = None` to keep the system allocator on the frame path.
//!
//! ```no_run
//! use dfinenet_runtime::{DepthOut, Engine, EngineConfig, Frame, Intrinsics, ModelSource, RgbImage, SparseDepth};
//!
//! let mut engine = Engine::new(EngineConfig::new(
//!     ModelSource::path("models/depth.onnx"),
//!     ModelSource::path("models/pose.onnx"),
//! ))?;
//! let (w, h) = engine.depth_size();
//! let mut depth_m = vec![0.0f32; (w * h) as usize]; // made once, reused every frame
//! # let (rgb, depth) = (vec![0u8; 640 * 480 * 3], vec![0u16; 640 * 480]);
//! let frame = Frame {
//!     timestamp_us: 1_000_000,
//!     rgb: RgbImage::packed(&rgb, 640, 480),
//!     depth: SparseDepth::packed_u16(&depth, 5000.0, 640, 480),
//!     intrinsics: Intrinsics::TUM_FR1,
//! };
//! let result = engine.process(&frame, &mut DepthOut { model_res: &mut depth_m, sensor_res: None })?;
//! println!("camera at {}", result.world_from_current.translation.vector);
//! # Ok::<(), dfinenet_runtime::EngineError>(())
//! ```
#![deny(missing_docs)]
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing))]

pub mod align;
mod c_result;
mod colour_edges;
pub mod contract;
mod cpu;
mod depth_pool;
mod engine;
mod error;
mod frame;
pub mod memory;
mod model;
mod nearest_sample;
pub mod pose;
pub mod preprocess;
pub mod profile;
pub mod sample_pass_through;
pub mod see_through;
mod thread_stats;
mod worker;

pub use c_result::isometry_from_c;
pub use dfinenet_abi as abi;
pub use engine::{DepthOut, Engine, EngineConfig, FrameFlags, FrameResult, StageTimings, DEFAULT_DEPTH_THREADS};
pub use error::{EngineError, FrameError, GraphKind, ModelError};
pub use frame::{
    DepthPixels, DepthPlaneError, Frame, FrameGeometry, Intrinsics, RgbImage, SparseDepth, MAX_SENSOR_SIDE_PX,
};
pub use model::ModelSource;
pub use nalgebra;
pub use thread_stats::{FrameThreads, ThreadCounters};
