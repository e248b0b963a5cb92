//! Pinhole camera: intrinsics presets and camera poses (design §5). Camera frame: x right,
//! y down, z forward; integer pixel coordinates are pixel centres.

use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Intrinsics and image size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

impl Camera {
    /// TUM RGB-D freiburg1, 640×480.
    pub const TUM_FR1: Camera = Camera { width: 640, height: 480, fx: 517.3, fy: 516.5, cx: 318.6, cy: 255.3 };
    /// TUM RGB-D freiburg2, 640×480.
    pub const TUM_FR2: Camera = Camera { width: 640, height: 480, fx: 520.9, fy: 521.0, cx: 325.1, cy: 249.7 };
    /// TUM RGB-D freiburg3, 640×480.
    pub const TUM_FR3: Camera = Camera { width: 640, height: 480, fx: 535.4, fy: 539.2, cx: 320.1, cy: 247.6 };

    /// A preset by name: `fr1`, `fr2`, `fr3`.
    pub fn preset(name: &str) -> Option<Camera> {
        match name {
            "fr1" => Some(Self::TUM_FR1),
            "fr2" => Some(Self::TUM_FR2),
            "fr3" => Some(Self::TUM_FR3),
            _ => None,
        }
    }

    /// The camera-frame direction through pixel (u, v), scaled so that its z is 1.
    pub fn ray_dir(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }

    /// Projects a camera-frame point to pixel coordinates (None behind the camera).
    pub fn project(&self, p: &Vector3<f64>) -> Option<(f64, f64)> {
        (p.z > 1e-9).then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }
}

/// `T_world←cam` for a camera at `position` heading `yaw` (about world z, 0 = looking
/// along world +x), pitched up by `pitch` and rolled by `roll` (radians). World: z up.
pub fn camera_pose(position: Vector3<f64>, yaw: f64, pitch: f64, roll: f64) -> Isometry3<f64> {
    let forward = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let right = Vector3::new(yaw.sin(), -yaw.cos(), 0.0);
    let down = forward.cross(&right);
    let level = Rotation3::from_basis_unchecked(&[right, down, forward]);
    // pitch up = rotation about camera x by +pitch (turns z towards −y, which is up); roll about z
    let r = level
        * Rotation3::from_axis_angle(&Vector3::x_axis(), pitch)
        * Rotation3::from_axis_angle(&Vector3::z_axis(), roll);
    Isometry3::from_parts(Translation3::from(position), UnitQuaternion::from_rotation_matrix(&r))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_camera_axes() {
        let t = camera_pose(Vector3::zeros(), 0.0, 0.0, 0.0);
        // camera z (forward) is world +x, camera y (down) is world −z, camera x is world −y
        assert!((t.rotation * Vector3::z() - Vector3::x()).norm() < 1e-12);
        assert!((t.rotation * Vector3::y() + Vector3::z()).norm() < 1e-12);
        assert!((t.rotation * Vector3::x() + Vector3::y()).norm() < 1e-12);
        let up = camera_pose(Vector3::zeros(), 0.0, 0.3, 0.0);
        assert!((up.rotation * Vector3::z()).z > 0.29);
    }
}
