//! The shipped real-time model (models/dfinenet-rt/), embedded so that the service runs with
//! no files beside it; `depth_model`/`pose_model` in the config replace it.

use dfinenet_runtime::ModelSource;

const DEPTH: &[u8] = include_bytes!("../../models/dfinenet-rt/depth.onnx");
const POSE: &[u8] = include_bytes!("../../models/dfinenet-rt/pose.onnx");

/// Depth and pose graph sources of the embedded model.
pub fn model_sources() -> (ModelSource, ModelSource) {
    (ModelSource::bytes(DEPTH), ModelSource::bytes(POSE))
}
