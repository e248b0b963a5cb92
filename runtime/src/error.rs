//! Typed errors. Each bad input has its own variant so callers (and the C ABI's status
//! codes) can tell them apart; every message names what was wrong.

use std::path::PathBuf;

use dfinenet_abi::status::*;

use crate::frame::Intrinsics;

/// Which of the two graphs an error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GraphKind {
    /// The depth graph (`rgb`, `sparse` → `depth`).
    Depth,
    /// The pose graph (`frames` → `pose`, optional `mask`).
    Pose,
}

impl GraphKind {
    /// `"depth"` or `"pose"`, as written in the `dfinenet.graph` metadata entry.
    pub fn as_str(self) -> &'static str {
        match self {
            GraphKind::Depth => "depth",
            GraphKind::Pose => "pose",
        }
    }
}

impl core::fmt::Display for GraphKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A model file that could not be loaded or that breaks the model contract (design §4).
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read.
    #[error("{graph} graph: cannot read {path}: {source}")]
    Io {
        /// Graph being loaded.
        graph: GraphKind,
        /// File that failed.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// Zero bytes.
    #[error("{graph} graph: the model is empty (0 bytes)")]
    Empty {
        /// Graph being loaded.
        graph: GraphKind,
    },
    /// The bytes are not an ONNX protobuf (corrupt or truncated file).
    #[error("{graph} graph: not a valid ONNX file (corrupt or truncated?): {detail}")]
    Decode {
        /// Graph being loaded.
        graph: GraphKind,
        /// What the decoder said.
        detail: String,
    },
    /// The model breaks the contract; `what` names the input, output or metadata entry.
    #[error("{graph} graph breaks the model contract: {what}")]
    Contract {
        /// Graph being loaded.
        graph: GraphKind,
        /// What is wrong, naming the offending item and what was expected.
        what: String,
    },
    /// The two graphs were not exported together: a shared metadata entry differs.
    #[error("depth and pose graphs disagree on metadata '{key}': depth has '{depth}', pose has '{pose}'")]
    Mismatch {
        /// Metadata key.
        key: &'static str,
        /// Value in the depth graph.
        depth: String,
        /// Value in the pose graph.
        pose: String,
    },
    /// tract could not parse, type or optimise the graph.
    #[error("{graph} graph: tract could not {stage} the model: {detail}")]
    Tract {
        /// Graph being loaded.
        graph: GraphKind,
        /// `parse`, `type-check`, `optimise` or `plan`.
        stage: &'static str,
        /// tract's error chain.
        detail: String,
    },
}

/// A frame (or an output buffer) that the engine refuses; the engine state is unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// Width or height is 0.
    #[error("{plane}: zero dimension ({width}×{height})")]
    ZeroDimension {
        /// `rgb` or `depth`.
        plane: &'static str,
        /// Width given.
        width: u32,
        /// Height given.
        height: u32,
    },
    /// Width or height above [`crate::frame::MAX_SENSOR_SIDE_PX`].
    #[error("{plane}: {width}×{height} exceeds the maximum side of {max} px")]
    TooLarge {
        /// `rgb` or `depth`.
        plane: &'static str,
        /// Width given.
        width: u32,
        /// Height given.
        height: u32,
        /// Largest side accepted.
        max: u32,
    },
    /// Row stride shorter than a row.
    #[error("{plane}: stride {stride} is smaller than a row ({row_len})")]
    StrideTooSmall {
        /// `rgb` (bytes) or `depth` (samples).
        plane: &'static str,
        /// Stride given.
        stride: usize,
        /// Length of one row.
        row_len: usize,
    },
    /// Buffer shorter than the geometry says.
    #[error("{plane}: buffer holds {len} elements, the geometry needs {needed}")]
    BufferTooSmall {
        /// `rgb` (bytes) or `depth` (samples).
        plane: &'static str,
        /// Elements given.
        len: usize,
        /// Elements needed.
        needed: usize,
    },
    /// u16 depth scale not finite and positive.
    #[error("depth: scale {scale} raw units per metre is not a positive finite number")]
    BadDepthScale {
        /// Scale given.
        scale: f32,
    },
    /// Depth and RGB sizes differ.
    #[error("depth is {}×{} but rgb is {}×{}: depth must be registered to the rgb image", depth.0, depth.1, rgb.0, rgb.1)]
    DepthSizeMismatch {
        /// RGB (width, height).
        rgb: (u32, u32),
        /// Depth (width, height).
        depth: (u32, u32),
    },
    /// Intrinsics that cannot belong to this image.
    #[error("intrinsics {intrinsics:?} do not fit a {width}×{height} image: {reason}")]
    IntrinsicsDoNotFit {
        /// Why.
        reason: &'static str,
        /// Intrinsics given.
        intrinsics: Intrinsics,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
    },
    /// Timestamp not after the previous accepted frame's.
    #[error("timestamp {got_us} µs is not after the previous frame's {previous_us} µs")]
    TimestampNotIncreasing {
        /// Previous accepted timestamp.
        previous_us: u64,
        /// Timestamp given.
        got_us: u64,
    },
    /// No valid depth sample at all (and the engine is configured to require some).
    #[error("depth: no valid sample in the frame ({rejected} NaN/inf/negative, the rest 0 = missing)")]
    NoValidDepth {
        /// Samples rejected as NaN/inf/negative.
        rejected: u32,
    },
    /// An output buffer of the wrong size.
    #[error("output {which}: buffer holds {len} values, needs exactly {needed}")]
    OutputSize {
        /// `depth (model resolution)` or `depth (sensor resolution)`.
        which: &'static str,
        /// Values given.
        len: usize,
        /// Values needed.
        needed: usize,
    },
}

/// Everything [`crate::Engine`] can fail with.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// Loading or checking a model failed.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The frame was refused; nothing changed.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// tract failed while running a graph; the frame is dropped, the engine keeps working.
    #[error("{graph} graph failed to run: {detail}")]
    Inference {
        /// Graph that failed.
        graph: GraphKind,
        /// tract's error chain.
        detail: String,
    },
    /// A worker thread panicked; the engine is poisoned and must be rebuilt.
    #[error("the {graph} worker panicked; the engine is poisoned")]
    WorkerPanicked {
        /// Graph whose worker panicked.
        graph: GraphKind,
    },
    /// An earlier panic poisoned this engine.
    #[error("the engine is poisoned by an earlier panic; build a new one")]
    Poisoned,
    /// Fixed memory was asked for and could not be set up (see [`crate::memory`]).
    #[error(transparent)]
    FixedMemory(#[from] crate::memory::MemoryError),
    /// The fixed-memory arena could not hold what a warm-up or a frame needed: the frame
    /// is dropped (engine state unchanged); raise the budget.
    #[error(
        "fixed memory exhausted during {during}: the {reserved_bytes}-byte arena is full \
         ({high_water_bytes} bytes carved, {overflows} allocation(s) did not fit); raise the memory budget"
    )]
    FixedMemoryExhausted {
        /// `warm-up` or `a frame`.
        during: &'static str,
        /// Arena size.
        reserved_bytes: usize,
        /// Bytes carved into blocks when it ran out.
        high_water_bytes: usize,
        /// Allocations that did not fit during that run.
        overflows: u64,
    },
    /// A worker thread could not be started.
    #[error("cannot start the {graph} worker thread: {source}")]
    Spawn {
        /// Graph whose worker failed to start.
        graph: GraphKind,
        /// OS error.
        source: std::io::Error,
    },
}

impl EngineError {
    /// The `dfn_status` the C ABI and the service answer this error with.
    pub fn status(&self) -> dfn_status {
        match self {
            Self::Model(ModelError::Io { .. }) => DFN_STATUS_MODEL_IO,
            Self::Model(ModelError::Contract { .. } | ModelError::Mismatch { .. }) => DFN_STATUS_MODEL_CONTRACT,
            Self::Model(ModelError::Empty { .. } | ModelError::Decode { .. } | ModelError::Tract { .. }) => {
                DFN_STATUS_MODEL_INVALID
            }
            Self::Frame(f) => match f {
                FrameError::ZeroDimension { .. } | FrameError::TooLarge { .. } => DFN_STATUS_FRAME_SIZE,
                FrameError::StrideTooSmall { .. } => DFN_STATUS_FRAME_STRIDE,
                FrameError::BufferTooSmall { .. } => DFN_STATUS_FRAME_BUFFER,
                FrameError::BadDepthScale { .. } => DFN_STATUS_DEPTH_SCALE,
                FrameError::DepthSizeMismatch { .. } => DFN_STATUS_DEPTH_SIZE_MISMATCH,
                FrameError::IntrinsicsDoNotFit { .. } => DFN_STATUS_INTRINSICS,
                FrameError::TimestampNotIncreasing { .. } => DFN_STATUS_TIMESTAMP,
                FrameError::NoValidDepth { .. } => DFN_STATUS_NO_VALID_DEPTH,
                FrameError::OutputSize { .. } => DFN_STATUS_OUTPUT_SIZE,
            },
            Self::Inference { .. } => DFN_STATUS_INFERENCE,
            Self::Spawn { .. } => DFN_STATUS_THREAD,
            Self::FixedMemory(_) => DFN_STATUS_FIXED_MEMORY,
            Self::FixedMemoryExhausted { .. } => DFN_STATUS_OUT_OF_FIXED_MEMORY,
            Self::WorkerPanicked { .. } => DFN_STATUS_PANIC,
            Self::Poisoned => DFN_STATUS_POISONED,
        }
    }
}
