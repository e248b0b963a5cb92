//! # dfinenet-sim
//!
//! Deterministic synthetic RGB-D sequences with exact ground truth, written in the TUM
//! RGB-D layout so that every tool reads real TUM sequences and ours through the same code
//! ([`tum::TumSequence`]). Analytic scenes (rooms, corridors, a street) are ray cast with
//! Lambertian shading; cameras move like a ground robot, a handheld camera or a small
//! aerial vehicle; sensor models turn exact depth into LiDAR-, stereo-, ToF-like or the
//! DFineNet paper's sparse, noisy input. Same seed, byte-identical output.
#![deny(missing_docs)]

pub mod camera;
pub mod geometry;
pub mod motion;
pub mod render;
pub mod scene;
pub mod sensors;
pub mod sequence;
pub mod texture;
pub mod tum;

pub use camera::Camera;
pub use motion::MotionKind;
pub use scene::SceneKind;
pub use sensors::SensorModel;
pub use sequence::{generate, SequenceConfig, SimError, Simulation};
