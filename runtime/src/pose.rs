//! Pose math: the model contract's 6-vector, SE(3) chaining and the TUM trajectory line.
//!
//! Convention (design §4, SfMLearner's): the pose graph returns `[tx, ty, tz, rx, ry, rz]`
//! in metres and radians; `R = Rx(rx)·Ry(ry)·Rz(rz)` and `[R|t]` maps points from the
//! current camera frame into the previous one (`T_prev←cur`). Poses chain as
//! `T_w←k = T_w←(k−1) · T_(k−1)←k`; the world frame is the first camera frame unless seeded.

use core::fmt;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Builds `T_prev←cur` from the pose graph's 6-vector `[tx, ty, tz, rx, ry, rz]`.
///
/// Computed in f64 so that thousands of chained frames do not drift from rounding.
pub fn isometry_from_vec6(v: &[f32; 6]) -> Isometry3<f64> {
    let [tx, ty, tz, rx, ry, rz] = v.map(f64::from);
    Isometry3::from_parts(Translation3::new(tx, ty, tz), rotation_xyz(rx, ry, rz))
}

/// `Rx(rx) · Ry(ry) · Rz(rz)` as a unit quaternion (angles in radians).
pub fn rotation_xyz(rx: f64, ry: f64, rz: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rx)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), ry)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rz)
}

/// `motion` at the same velocity over `factor` times its interval: rotation angle and
/// translation scaled alike (the constant-velocity prior across an uneven frame interval).
pub fn stretch_motion(motion: &Isometry3<f64>, factor: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(motion.translation.vector * factor),
        UnitQuaternion::from_scaled_axis(motion.rotation.scaled_axis() * factor),
    )
}

/// The pose's 4×4 homogeneous matrix, row-major (`m[row*4 + col]`).
pub fn to_row_major(pose: &Isometry3<f64>) -> [f64; 16] {
    // nalgebra stores column-major; the transpose's storage is the row-major order.
    let mut out = [0.0; 16];
    for (dst, src) in out.iter_mut().zip(pose.to_homogeneous().transpose().iter()) {
        *dst = *src;
    }
    out
}

/// Quaternion `[qx, qy, qz, qw]` (scalar last, as TUM writes it), sign chosen so `qw ≥ 0`.
pub fn quaternion_xyzw(pose: &Isometry3<f64>) -> [f64; 4] {
    let q = pose.rotation.quaternion();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.i, s * q.j, s * q.k, s * q.w]
}

/// Writes one TUM trajectory line `timestamp tx ty tz qx qy qz qw` (no newline) for the
/// pose of the camera in the world (`T_w←c`). Writes through `fmt::Write`, so a
/// fixed-capacity `heapless::String` keeps it allocation-free.
pub fn write_tum_line(out: &mut impl fmt::Write, timestamp_s: f64, pose: &Isometry3<f64>) -> fmt::Result {
    let t = pose.translation.vector;
    let [qx, qy, qz, qw] = quaternion_xyzw(pose);
    write!(out, "{timestamp_s:.6} {:.9} {:.9} {:.9} {qx:.9} {qy:.9} {qz:.9} {qw:.9}", t.x, t.y, t.z)
}

/// Accumulated camera trajectory `T_world←cur`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trajectory {
    seed: Isometry3<f64>,
    world_from_current: Isometry3<f64>,
}

impl Default for Trajectory {
    fn default() -> Self {
        Self::new(Isometry3::identity())
    }
}

impl Trajectory {
    /// A trajectory whose first camera sits at `world_from_first` (identity: the first
    /// camera frame is the world frame).
    pub fn new(world_from_first: Isometry3<f64>) -> Self {
        Self { seed: world_from_first, world_from_current: world_from_first }
    }

    /// Appends `T_prev←cur` and returns the new `T_world←cur`.
    pub fn push(&mut self, prev_from_current: &Isometry3<f64>) -> Isometry3<f64> {
        self.world_from_current *= prev_from_current;
        self.world_from_current
    }

    /// The current camera pose in the world, `T_world←cur`.
    pub fn world_from_current(&self) -> Isometry3<f64> {
        self.world_from_current
    }

    /// Back to the seed pose.
    pub fn reset(&mut self) {
        self.world_from_current = self.seed;
    }

    /// Re-seeds: the next pose chains from `world_from_current`, and `reset` returns here.
    pub fn seed(&mut self, world_from_current: Isometry3<f64>) {
        self.seed = world_from_current;
        self.world_from_current = world_from_current;
    }
}
