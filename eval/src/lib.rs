//! # dfinenet-eval
//!
//! One definition of every metric (design §7), used by the CLI, the demo and the model
//! cards, and the classical baselines a learned model must beat:
//! - [`depth`]: per-image RMSE and MAE in mm, iRMSE and iMAE in 1/km (KITTI devkit), on
//!   pixels with valid ground truth; means over images;
//! - [`boundary`]: whether the depth steps lie where the ground truth's do (boundary
//!   precision, recall and F1, scale-invariant);
//! - [`trajectory`]: ATE, the translation RMSE after a rigid Horn/Umeyama alignment (no scale),
//!   and RPE over consecutive frames (translation m, rotation deg), evo-compatible;
//! - [`baselines`]: nearest-neighbour fill, k-nearest-neighbour median, and an
//!   IP-Basic-style morphological completion (Ku et al., 2018).
#![deny(missing_docs)]

pub mod baselines;
pub mod boundary;
pub mod depth;
pub mod trajectory;
