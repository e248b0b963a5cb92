//! What a processed frame returns besides depth, as the C ABI and a result sample carry it:
//! the two poses, the pose graph's raw vector, flags, counters, stage timings and how the
//! pose refinement went (docs/design.md §3 and §5 for the conventions).

/// `dfn_pose_refine.start`: the refinement did not run (no previous frame, or switched off).
pub const DFN_REFINE_START_NONE: u32 = 0;
/// `dfn_pose_refine.start`: it started from the pose graph's estimate.
pub const DFN_REFINE_START_NETWORK: u32 = 1;
/// `dfn_pose_refine.start`: it started from the constant-velocity prior (the last motion at the
/// same velocity over this frame's interval).
pub const DFN_REFINE_START_CONSTANT_VELOCITY: u32 = 2;
/// `dfn_pose_refine.start`: it started from no motion.
pub const DFN_REFINE_START_IDENTITY: u32 = 3;
/// `dfn_pose_refine.start`: it started from a rotation fitted from no motion on the coarsest
/// pyramid level (a fast turn, which a fit from no motion mistakes for a sideways shift).
pub const DFN_REFINE_START_ROTATION: u32 = 4;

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

/// A rigid transform in three forms.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct dfn_pose {
    /// 4×4 homogeneous matrix, row-major: `m[row*4 + col]`.
    pub matrix_row_major: [f64; 16],
    /// Translation, metres.
    pub translation_m: [f64; 3],
    /// Rotation as a unit quaternion `[qx, qy, qz, qw]` (scalar LAST, as TUM), `qw ≥ 0`.
    pub quaternion_xyzw: [f64; 4],
}

impl dfn_pose {
    /// The identity transform.
    pub const IDENTITY: Self = Self {
        matrix_row_major: [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
        translation_m: [0.0; 3],
        quaternion_xyzw: [0.0, 0.0, 0.0, 1.0],
    };
}

/// Stage wall times of one frame, µs (saturating).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct dfn_timings {
    /// Checks, resampling, normalisation.
    pub preprocess_us: u32,
    /// Depth graph run.
    pub depth_graph_us: u32,
    /// Pose graph run (0 without a previous frame).
    pub pose_graph_us: u32,
    /// After both graphs: depth copy/resampling and pose chaining.
    pub postprocess_us: u32,
    /// The pose refinement, run while the depth graph runs (0 when it did not run).
    pub pose_refine_us: u32,
    /// The whole call.
    pub total_us: u32,
}

/// How the pose refinement (direct alignment of the previous frame onto this one) went.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct dfn_pose_refine {
    /// `DFN_REFINE_START_*`: the estimate it started from (`DFN_REFINE_START_NONE`: not run).
    pub start: u32,
    /// 1: the refined pose is the answer; 0: the start is (the refinement did not improve it).
    pub refined: u32,
    /// Gauss–Newton iterations, all pyramid levels.
    pub iterations: u32,
    /// Mean Huber cost per warped pixel at the answer (normalised intensity; 0 when none warped).
    pub cost: f32,
    /// Share of warped pixels whose residual is within 0.08 in normalised intensity (about 10 grey levels).
    pub inlier_share: f32,
    /// Share of the previous frame's pixels that warped into this image.
    pub warped_share: f32,
}

/// What `dfn_engine_process` returns besides depth (and what a result sample carries).
///
/// Pose convention: `prev_from_current` = T_prev←cur maps points from the current camera
/// frame into the previous one; `world_from_current` = T_world←cur, chained as
/// T_w←k = T_w←(k−1)·T_(k−1)←k; camera frame x right, y down, z forward.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct dfn_frame_result {
    /// Frames accepted since creation or reset, this one included.
    pub seq: u64,
    /// The frame's timestamp, µs.
    pub timestamp_us: u64,
    /// T_prev←cur.
    pub prev_from_current: dfn_pose,
    /// T_world←cur.
    pub world_from_current: dfn_pose,
    /// The pose graph's raw `[tx, ty, tz, rx, ry, rz]` (m, rad); zeros without a previous frame.
    pub pose_vec6: [f32; 6],
    /// `DFN_FLAG_*` bits.
    pub flags: u32,
    /// Valid depth samples in the input.
    pub valid_depth_px: u32,
    /// Input samples rejected as NaN, ±inf or negative.
    pub rejected_depth_px: u32,
    /// Non-zero pixels of the sparse input at model resolution.
    pub model_valid_depth_px: u32,
    /// Stage timings.
    pub timings: dfn_timings,
    /// The pose refinement's outcome.
    pub pose_refine: dfn_pose_refine,
}

impl dfn_frame_result {
    /// All zeros, identity poses: what an error result carries.
    pub const EMPTY: Self = Self {
        seq: 0,
        timestamp_us: 0,
        prev_from_current: dfn_pose::IDENTITY,
        world_from_current: dfn_pose::IDENTITY,
        pose_vec6: [0.0; 6],
        flags: 0,
        valid_depth_px: 0,
        rejected_depth_px: 0,
        model_valid_depth_px: 0,
        timings: dfn_timings {
            preprocess_us: 0,
            depth_graph_us: 0,
            pose_graph_us: 0,
            postprocess_us: 0,
            pose_refine_us: 0,
            total_us: 0,
        },
        pose_refine: dfn_pose_refine {
            start: 0,
            refined: 0,
            iterations: 0,
            cost: 0.0,
            inlier_share: 0.0,
            warped_share: 0.0,
        },
    };
}

// The same sizes are asserted with _Static_assert in tests/c/dfinenet_roundtrip.c and
// tests/c/dfinenet_client.c.
const _: () = {
    assert!(core::mem::size_of::<dfn_pose>() == 184);
    assert!(core::mem::size_of::<dfn_timings>() == 24);
    assert!(core::mem::size_of::<dfn_pose_refine>() == 24);
    assert!(core::mem::size_of::<dfn_frame_result>() == 472);
};
