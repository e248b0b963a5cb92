//! Camera motions (30 Hz by default): a ground robot (planar, yaw only, like TUM
//! fr2/pioneer), a handheld camera (smooth 6-DoF), and a small aerial vehicle (fast yaw,
//! roll and pitch). Each is a smooth, seeded function of time, so any frame's pose is
//! exact and independent of the others.

use std::f64::consts::TAU;

use nalgebra::{Isometry3, Vector2, Vector3};
use rand::Rng;

use crate::camera::camera_pose;

/// Which platform carries the camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MotionKind {
    /// Planar, yaw only, camera 0.45 m above the floor.
    Ground,
    /// Walking with a camera in hand: 6-DoF, moderate rates.
    Handheld,
    /// Small aerial vehicle: fast yaw, roll and pitch, height changes.
    Aerial,
}

impl MotionKind {
    /// All kinds, for CLI help and tests.
    pub const ALL: [MotionKind; 3] = [MotionKind::Ground, MotionKind::Handheld, MotionKind::Aerial];

    /// Parses `ground`, `handheld`, `aerial`.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// CLI name.
    pub fn name(self) -> &'static str {
        match self {
            MotionKind::Ground => "ground",
            MotionKind::Handheld => "handheld",
            MotionKind::Aerial => "aerial",
        }
    }
}

/// The region the camera may move in: a rectangle in the xy-plane and a height range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeSpace {
    /// Minimum x, y.
    pub min: Vector2<f64>,
    /// Maximum x, y.
    pub max: Vector2<f64>,
    /// Lowest camera height, m.
    pub z_min: f64,
    /// Highest camera height, m.
    pub z_max: f64,
}

/// A seeded camera motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    kind: MotionKind,
    centre: Vector2<f64>,
    radii: Vector2<f64>,
    z_mid: f64,
    z_amp: f64,
    angular_rate: f64,
    phases: [f64; 8],
}

impl Motion {
    /// A motion of `kind` inside `space` at a typical speed for the platform.
    pub fn new(kind: MotionKind, space: FreeSpace, rng: &mut impl Rng) -> Self {
        let centre = (space.min + space.max) / 2.0;
        let radii = (space.max - space.min) / 2.0 * 0.85;
        let speed = match kind {
            MotionKind::Ground => 0.4,
            MotionKind::Handheld => 0.5,
            MotionKind::Aerial => 1.2,
        };
        let mean_radius = (radii.x + radii.y) / 2.0;
        let (z_mid, z_amp) = match kind {
            MotionKind::Ground => (space.z_min.max(0.45).min(space.z_max), 0.0),
            MotionKind::Handheld => ((1.45f64).clamp(space.z_min, space.z_max), 0.06),
            MotionKind::Aerial => {
                ((space.z_min + space.z_max) / 2.0, ((space.z_max - space.z_min) / 2.0 - 0.05).clamp(0.0, 0.6))
            }
        };
        let phases = core::array::from_fn(|_| rng.random_range(0.0..TAU));
        Self { kind, centre, radii, z_mid, z_amp, angular_rate: speed / mean_radius.max(0.5), phases }
    }

    /// Which platform this is.
    pub fn kind(&self) -> MotionKind {
        self.kind
    }

    /// Position on the loop (xy) at time `t` seconds.
    pub fn xy(&self, t: f64) -> Vector2<f64> {
        let s = self.angular_rate * t + self.phases[0];
        let wobble = 1.0 + 0.08 * (3.0 * s + self.phases[1]).sin();
        // keep within the radii: wobble ≤ 1.08 on radii that are 0.85 of the half-size
        self.centre + Vector2::new(self.radii.x * s.cos(), self.radii.y * s.sin()) * (wobble / 1.08)
    }

    /// `T_world←cam` at time `t` seconds.
    pub fn pose(&self, t: f64) -> Isometry3<f64> {
        let p = self.xy(t);
        let ahead = self.xy(t + 0.05) - p;
        let heading = ahead.y.atan2(ahead.x);
        let ph = &self.phases;
        let (yaw, pitch, roll, z) = match self.kind {
            MotionKind::Ground => (heading + 0.15 * (0.7 * t + ph[2]).sin(), 0.0, 0.0, self.z_mid),
            MotionKind::Handheld => (
                heading + 0.35 * (0.5 * t + ph[2]).sin() + 0.12 * (1.3 * t + ph[3]).sin(),
                -0.1 + 0.12 * (0.6 * t + ph[4]).sin(),
                0.06 * (0.9 * t + ph[5]).sin(),
                self.z_mid + self.z_amp * (1.1 * t + ph[6]).sin() + 0.004 * (19.0 * t + ph[7]).sin(),
            ),
            MotionKind::Aerial => (
                heading + 0.9 * (1.4 * t + ph[2]).sin() + 0.5 * (3.1 * t + ph[3]).sin(),
                0.25 * (1.7 * t + ph[4]).sin(),
                0.3 * (2.1 * t + ph[5]).sin(),
                self.z_mid + self.z_amp * (0.5 * t + ph[6]).sin(),
            ),
        };
        camera_pose(Vector3::new(p.x, p.y, z), yaw, pitch, roll)
    }

    /// `n` points along one full loop of the xy path (the path is closed, so this covers
    /// any sequence length); used to keep objects off the path.
    pub fn path_samples(&self, n: usize) -> Vec<Vector2<f64>> {
        let loop_s = TAU / self.angular_rate;
        (0..n).map(|i| self.xy(loop_s * i as f64 / n as f64)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn space() -> FreeSpace {
        FreeSpace { min: Vector2::new(-2.0, -3.0), max: Vector2::new(2.0, 3.0), z_min: 0.3, z_max: 2.2 }
    }

    #[test]
    fn motions_stay_in_free_space_and_ground_is_planar() {
        for kind in MotionKind::ALL {
            let m = Motion::new(kind, space(), &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
            for k in 0..900 {
                let pose = m.pose(k as f64 / 30.0);
                let p = pose.translation.vector;
                assert!(p.x.abs() <= 2.0 && p.y.abs() <= 3.0, "{kind:?} {p}");
                assert!((0.3..=2.2).contains(&p.z), "{kind:?} {p}");
                if kind == MotionKind::Ground {
                    // camera y axis (down) stays world −z: no roll, no pitch
                    assert!((pose.rotation * Vector3::y() + Vector3::z()).norm() < 1e-9);
                    assert!((p.z - 0.45).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn aerial_rotates_faster_than_ground() {
        let rate = |kind| {
            let m = Motion::new(kind, space(), &mut rand_chacha::ChaCha8Rng::seed_from_u64(2));
            (0..300)
                .map(|k| {
                    let (a, b) = (m.pose(k as f64 / 30.0), m.pose((k + 1) as f64 / 30.0));
                    a.rotation.angle_to(&b.rotation) * 30.0
                })
                .fold(0.0, f64::max)
        };
        assert!(rate(MotionKind::Aerial) > 2.0 * rate(MotionKind::Ground));
        assert!(rate(MotionKind::Aerial) > 1.5, "peak aerial rate {} rad/s", rate(MotionKind::Aerial));
    }
}
