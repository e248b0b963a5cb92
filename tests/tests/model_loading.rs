//! Models that cannot be read or that break the contract are refused at `Engine::new` with
//! an error naming what is wrong.

use dfinenet_runtime::{Engine, EngineConfig, EngineError, GraphKind, ModelError, ModelSource};
use dfinenet_test_support::{fixture_config, model};

// The product's allocator: engines reserve fixed memory by default (design §8).
#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

fn load(depth: ModelSource, pose: ModelSource) -> Result<Engine, EngineError> {
    let mut config = EngineConfig::new(depth, pose);
    config.pin_workers = false;
    Engine::new(config)
}

fn depth_error(depth: ModelSource) -> ModelError {
    match load(depth, ModelSource::path(model("pose.onnx"))) {
        Err(EngineError::Model(e)) => e,
        other => panic!("expected a model error, got {other:?}"),
    }
}

fn contract_violation(file: &str, graph: GraphKind, needle: &str) {
    let (depth, pose) = match graph {
        GraphKind::Depth => (model(file), model("pose.onnx")),
        GraphKind::Pose => (model("depth.onnx"), model(file)),
    };
    match load(ModelSource::path(depth), ModelSource::path(pose)) {
        Err(EngineError::Model(e @ ModelError::Contract { graph: g, .. })) if g == graph => {
            let msg = e.to_string();
            assert!(msg.contains(needle), "{file}: message '{msg}' does not name '{needle}'");
        }
        other => panic!("{file}: expected a contract error on the {graph} graph, got {other:?}"),
    }
}

#[test]
fn missing_file_names_the_path() {
    let e = depth_error(ModelSource::path("/nonexistent/depth.onnx"));
    assert!(matches!(e, ModelError::Io { graph: GraphKind::Depth, .. }));
    assert!(e.to_string().contains("/nonexistent/depth.onnx"), "{e}");
}

#[test]
fn empty_model() {
    assert!(matches!(depth_error(ModelSource::bytes([])), ModelError::Empty { graph: GraphKind::Depth }));
}

#[test]
fn corrupt_model() {
    let mut bytes = std::fs::read(model("depth.onnx")).unwrap();
    for b in bytes.iter_mut().take(64) {
        *b ^= 0xA5;
    }
    let e = depth_error(ModelSource::bytes(&bytes));
    assert!(matches!(e, ModelError::Decode { .. } | ModelError::Contract { .. } | ModelError::Tract { .. }), "{e:?}");
    let garbage: Vec<u8> = (0..4096u32).map(|i| (i.wrapping_mul(2654435761) >> 24) as u8).collect();
    let e = depth_error(ModelSource::bytes(&garbage));
    assert!(matches!(e, ModelError::Decode { .. } | ModelError::Contract { .. }), "{e:?}");
}

#[test]
fn truncated_model() {
    let bytes = std::fs::read(model("depth.onnx")).unwrap();
    for cut in [bytes.len() / 3, bytes.len() / 2, bytes.len() - 7] {
        let e = depth_error(ModelSource::bytes(&bytes[..cut]));
        assert!(!e.to_string().is_empty());
        assert!(
            matches!(e, ModelError::Decode { .. } | ModelError::Contract { .. } | ModelError::Tract { .. }),
            "cut at {cut}: {e:?}"
        );
    }
}

#[test]
fn wrong_input_name() {
    contract_violation("bad_depth_input_name.onnx", GraphKind::Depth, "'image'");
}

#[test]
fn wrong_input_shape() {
    contract_violation("bad_depth_sparse_shape.onnx", GraphKind::Depth, "input 'sparse' has shape [1,2,48,64]");
}

#[test]
fn wrong_output_name() {
    contract_violation("bad_depth_output_name.onnx", GraphKind::Depth, "'disparity'");
}

#[test]
fn missing_contract_version() {
    contract_violation("bad_depth_no_contract_version.onnx", GraphKind::Depth, "dfinenet.contract_version");
}

#[test]
fn unknown_contract_version() {
    contract_violation("bad_depth_contract_version_99.onnx", GraphKind::Depth, "'99'");
}

#[test]
fn sparse_reduction_the_runtime_does_not_implement() {
    // version 1's nearest-surface minimum: a model trained on it would get biased input
    contract_violation("bad_depth_sparse_reduction.onnx", GraphKind::Depth, "'block-min'");
}

#[test]
fn depth_file_that_is_a_pose_graph_by_metadata() {
    contract_violation("bad_depth_graph_kind.onnx", GraphKind::Depth, "dfinenet.graph");
}

#[test]
fn wrong_pose_output_shape() {
    contract_violation("bad_pose_output_shape.onnx", GraphKind::Pose, "output 'pose' has shape [1,7]");
}

#[test]
fn swapped_graphs() {
    // The depth file given as the pose graph: refused by its metadata, naming it.
    contract_violation("depth.onnx", GraphKind::Pose, "dfinenet.graph");
}

#[test]
fn graphs_from_different_exports() {
    let mut config = fixture_config();
    config.pose_model = ModelSource::path(model("bad_pose_metadata_mismatch.onnx"));
    match Engine::new(config) {
        Err(EngineError::Model(e @ ModelError::Mismatch { key: "dfinenet.depth_height", .. })) => {
            assert!(e.to_string().contains("'48'") && e.to_string().contains("'50'"), "{e}");
        }
        other => panic!("expected a metadata mismatch, got {other:?}"),
    }
}

#[test]
fn a_good_pair_still_loads_after_refusals() {
    let _ = depth_error(ModelSource::bytes([1, 2, 3]));
    Engine::new(fixture_config()).unwrap();
}
