//! The shipped real-time model, embedded in the binary so that `dfinenet run` and
//! `dfinenet demo` work from anywhere with no files beside them (models/dfinenet-rt/,
//! MODEL_CARD.md there). `--model DIR` replaces it with any folder holding depth.onnx and
//! pose.onnx.

use std::path::Path;

use dfinenet_runtime::{Engine, EngineConfig, ModelSource};

const DEPTH: &[u8] = include_bytes!("../../models/dfinenet-rt/depth.onnx");
const POSE: &[u8] = include_bytes!("../../models/dfinenet-rt/pose.onnx");

/// Name shown in reports for the embedded model.
pub const NAME: &str = "models/dfinenet-rt (embedded)";

/// An engine on `dir`'s graphs, or on the embedded model; `refine_pose` and
/// `sample_pass_through` as in [`EngineConfig`].
pub fn engine(dir: Option<&Path>, refine_pose: bool, sample_pass_through: bool) -> Result<(Engine, String), String> {
    let (depth, pose, name) = match dir {
        Some(d) => {
            (ModelSource::path(d.join("depth.onnx")), ModelSource::path(d.join("pose.onnx")), d.display().to_string())
        }
        None => (ModelSource::bytes(DEPTH), ModelSource::bytes(POSE), NAME.to_owned()),
    };
    let config = EngineConfig { refine_pose, sample_pass_through, ..EngineConfig::new(depth, pose) };
    let engine = Engine::new(config).map_err(|e| format!("model {name}: {e}"))?;
    Ok((engine, name))
}
