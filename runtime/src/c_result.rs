//! A [`FrameResult`] as the C ABI returns it and a result sample carries it
//! ([`dfn_frame_result`], defined in dfinenet-abi): the conversion lives with the runtime's
//! types so that the C ABI and the service make the same struct of the same result.

use std::time::Duration;

use dfinenet_abi::{dfn_frame_result, dfn_pose, dfn_pose_refine, dfn_timings};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use crate::align::AlignQuality;
use crate::engine::{FrameResult, StageTimings};
use crate::pose::{quaternion_xyzw, to_row_major};

/// `T` in the C ABI's three forms (row-major matrix, translation, quaternion `xyzw`).
fn c_pose(p: &Isometry3<f64>) -> dfn_pose {
    let t = p.translation.vector;
    dfn_pose { matrix_row_major: to_row_major(p), translation_m: [t.x, t.y, t.z], quaternion_xyzw: quaternion_xyzw(p) }
}

/// A pose as the C ABI carries it, back to `T` (from its translation and quaternion): what a
/// reader of result samples (`dfinenet play`) needs.
pub fn isometry_from_c(p: &dfn_pose) -> Isometry3<f64> {
    let [x, y, z, w] = p.quaternion_xyzw;
    let [tx, ty, tz] = p.translation_m;
    Isometry3::from_parts(Translation3::new(tx, ty, tz), UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)))
}

fn micros(d: Duration) -> u32 {
    u32::try_from(d.as_micros()).unwrap_or(u32::MAX)
}

impl StageTimings {
    /// Stage timings in µs (saturating).
    pub fn to_c(&self) -> dfn_timings {
        dfn_timings {
            preprocess_us: micros(self.preprocess),
            depth_graph_us: micros(self.depth_graph),
            pose_graph_us: micros(self.pose_graph),
            postprocess_us: micros(self.postprocess),
            pose_refine_us: micros(self.pose_refine),
            total_us: micros(self.total),
        }
    }
}

impl AlignQuality {
    /// The pose refinement's outcome as the C ABI carries it.
    pub fn to_c(&self) -> dfn_pose_refine {
        dfn_pose_refine {
            start: self.start as u32,
            refined: u32::from(self.refined),
            iterations: self.iterations,
            cost: self.cost,
            inlier_share: self.inlier_share,
            warped_share: self.warped_share,
        }
    }
}

impl FrameResult {
    /// This result as the C ABI (and a result sample) carries it.
    pub fn to_c(&self) -> dfn_frame_result {
        dfn_frame_result {
            seq: self.seq,
            timestamp_us: self.timestamp_us,
            prev_from_current: c_pose(&self.prev_from_current),
            world_from_current: c_pose(&self.world_from_current),
            pose_vec6: self.pose_vec6,
            flags: self.flags.0,
            valid_depth_px: self.valid_depth_px,
            rejected_depth_px: self.rejected_depth_px,
            model_valid_depth_px: self.model_valid_depth_px,
            timings: self.timings.to_c(),
            pose_refine: self.pose_refine.to_c(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pose_survives_the_c_form() {
        let t = crate::pose::isometry_from_vec6(&[0.1, -0.2, 0.3, 0.05, -0.4, 0.2]);
        let back = isometry_from_c(&c_pose(&t));
        assert!((back.translation.vector - t.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&t.rotation) < 1e-9);
    }
}
