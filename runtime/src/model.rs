//! Loading the two graphs with tract and running them on preallocated input tensors.
//!
//! Loading (init, allowed to allocate): read bytes → decode protobuf → check the contract
//! (metadata, declared inputs/outputs) → parse with tract → fix the input shapes → prune
//! outputs the runtime does not use (the explainability mask) → optimise → check the
//! typed output shapes → build a plan and one reusable state.
//!
//! Running (frame path): the input tensors live in `Arc`s that the runner keeps; tract gets
//! a clone of each `Arc` (no copy, no allocation on our side) and drops it before `run`
//! returns, so the next frame writes into the same memory. The outputs tract allocates are
//! copied into a buffer made at init and dropped (design §8a); with fixed memory those
//! per-op allocations come from the arena (`memory`).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use tract_onnx::prelude::*;

use crate::contract::{self, names, ModelMetadata, TensorSpec};
use crate::error::{EngineError, GraphKind, ModelError};

/// Where a graph comes from: a file, or bytes already in memory (flight computers may have
/// no filesystem; the model can be linked into the binary with `include_bytes!`).
#[derive(Debug, Clone)]
pub enum ModelSource {
    /// An ONNX file.
    Path(PathBuf),
    /// ONNX bytes.
    Bytes(Arc<[u8]>),
}

impl ModelSource {
    /// From a file path.
    pub fn path(p: impl AsRef<Path>) -> Self {
        Self::Path(p.as_ref().to_path_buf())
    }

    /// From bytes (copied once into shared storage).
    pub fn bytes(b: impl AsRef<[u8]>) -> Self {
        Self::Bytes(Arc::from(b.as_ref()))
    }

    fn read(&self, graph: GraphKind) -> Result<Arc<[u8]>, ModelError> {
        let bytes = match self {
            Self::Path(path) => {
                std::fs::read(path).map_err(|source| ModelError::Io { graph, path: path.clone(), source })?.into()
            }
            Self::Bytes(b) => b.clone(),
        };
        if bytes.is_empty() {
            return Err(ModelError::Empty { graph });
        }
        Ok(bytes)
    }
}

fn tract_err(graph: GraphKind, stage: &'static str) -> impl FnOnce(TractError) -> ModelError {
    move |e| ModelError::Tract { graph, stage, detail: format!("{e:#}") }
}

/// A checked, optimised graph, ready to run.
pub(crate) struct LoadedGraph {
    pub metadata: ModelMetadata,
    pub plan: Arc<TypedSimplePlan>,
    /// For each contract input (in contract order), its index among the graph's inputs.
    pub input_slots: Vec<usize>,
    pub inputs: Vec<TensorSpec>,
    pub output: TensorSpec,
    /// The file declared the optional output (mask); it was pruned.
    pub pruned_optional_output: bool,
}

impl LoadedGraph {
    pub fn load(graph: GraphKind, source: &ModelSource) -> Result<Self, ModelError> {
        let bytes = source.read(graph)?;
        let onnx = tract_onnx::onnx();
        let proto = onnx
            .proto_model_for_read(&mut &bytes[..])
            .map_err(|e| ModelError::Decode { graph, detail: format!("{e:#}") })?;
        let metadata = ModelMetadata::from_proto(graph, &proto)?;
        let (inputs, output, optional) = match graph {
            GraphKind::Depth => (
                vec![
                    TensorSpec::nchw(names::RGB, 3, metadata.depth_size),
                    TensorSpec::nchw(names::SPARSE, 1, metadata.depth_size),
                ],
                TensorSpec::nchw(names::DEPTH, 1, metadata.depth_size),
                None,
            ),
            GraphKind::Pose => (
                vec![TensorSpec::nchw(names::FRAMES, 6, metadata.pose_size)],
                TensorSpec::vector(names::POSE, 6),
                Some(TensorSpec::nchw(names::MASK, 1, metadata.pose_size)),
            ),
        };
        let input_slots = contract::check_declared_inputs(graph, &proto, &inputs)?;
        let pruned_optional_output = contract::check_declared_outputs(graph, &proto, &output, optional.as_ref())?;

        let mut model = onnx.model_for_proto_model(&proto).map_err(tract_err(graph, "parse"))?;
        for (spec, &slot) in inputs.iter().zip(&input_slots) {
            model =
                model.with_input_fact(slot, f32::fact(spec.dims()).into()).map_err(tract_err(graph, "type-check"))?;
        }
        // Keep only the contract's required output: the mask decoder is training-only.
        let keep: Vec<OutletId> = model
            .output_outlets()
            .map_err(tract_err(graph, "type-check"))?
            .iter()
            .copied()
            .filter(|&o| model.outlet_label(o) == Some(output.name) || model.node(o.node).name == output.name)
            .collect();
        if keep.len() != 1 {
            return Err(ModelError::Contract {
                graph,
                what: format!("tract finds no single output '{}'", output.name),
            });
        }
        model.select_output_outlets(&keep).map_err(tract_err(graph, "type-check"))?;
        let typed = model.into_optimized().map_err(tract_err(graph, "optimise"))?;

        let fact = typed.output_fact(0).map_err(tract_err(graph, "type-check"))?;
        let concrete = fact.shape.as_concrete();
        if fact.datum_type != f32::datum_type() || concrete != Some(output.dims()) {
            return Err(ModelError::Contract {
                graph,
                what: format!(
                    "output '{}' is {:?} {:?} for the fixed inputs, expected f32 {:?}",
                    output.name,
                    fact.datum_type,
                    fact.shape,
                    output.dims()
                ),
            });
        }
        let plan = typed.into_runnable().map_err(tract_err(graph, "plan"))?;
        Ok(Self { metadata, plan, input_slots, inputs, output, pruned_optional_output })
    }
}

/// Runs one graph on input tensors made at init. Owned by one worker thread at a time.
pub(crate) struct GraphRunner {
    graph: GraphKind,
    state: TypedSimpleState,
    /// Input tensors in the graph's input order.
    inputs: Vec<Arc<Tensor>>,
    /// For each contract input, its index in `inputs`.
    slots: Vec<usize>,
    /// The output, copied out of tract's tensor.
    output: Vec<f32>,
}

impl GraphRunner {
    pub fn new(graph: GraphKind, loaded: &LoadedGraph) -> Result<Self, ModelError> {
        let state = TypedSimpleState::new(&loaded.plan).map_err(tract_err(graph, "plan"))?;
        let mut inputs: Vec<Arc<Tensor>> = Vec::with_capacity(loaded.inputs.len());
        for slot in 0..loaded.inputs.len() {
            let spec =
                loaded.input_slots.iter().position(|&s| s == slot).and_then(|i| loaded.inputs.get(i)).ok_or_else(
                    || ModelError::Contract { graph, what: format!("graph input {slot} is not in the contract") },
                )?;
            inputs.push(Arc::new(Tensor::zero::<f32>(spec.dims()).map_err(tract_err(graph, "plan"))?));
        }
        let output = vec![0.0; loaded.output.dims().iter().product()];
        Ok(Self { graph, state, inputs, slots: loaded.input_slots.clone(), output })
    }

    /// Lets `fill` write contract input `index` (0 = the contract's first input) in place.
    pub fn with_input_mut<R>(&mut self, index: usize, fill: impl FnOnce(&mut [f32]) -> R) -> Result<R, EngineError> {
        let graph = self.graph;
        let fail = |detail: &str| EngineError::Inference { graph, detail: detail.to_owned() };
        let slot = *self.slots.get(index).ok_or_else(|| fail("no such input"))?;
        let tensor = self
            .inputs
            .get_mut(slot)
            .and_then(Arc::get_mut)
            .ok_or_else(|| fail("input tensor still shared with tract"))?;
        let mut view = tensor.as_plain_ram_mut().ok_or_else(|| fail("input tensor is not in plain memory"))?;
        let values = view.as_slice_mut::<f32>().map_err(|_| fail("input tensor is not f32"))?;
        Ok(fill(values))
    }

    /// The last output, copied out of tract.
    pub fn output(&self) -> &[f32] {
        &self.output
    }

    /// Runs the graph on the current input tensors.
    pub fn run(&mut self) -> Result<(), EngineError> {
        let graph = self.graph;
        let err = |e: TractError| EngineError::Inference { graph, detail: format!("{e:#}") };
        // `TVec` holds up to 4 values inline: no allocation for our two inputs.
        let inputs: TVec<TValue> = self.inputs.iter().map(|t| TValue::from_const(Arc::clone(t))).collect();
        let outputs = self.state.run(inputs).map_err(err)?;
        let out = outputs.first().ok_or(EngineError::Inference { graph, detail: "no output".into() })?;
        let view = out.as_plain_ram().ok_or(EngineError::Inference { graph, detail: "output not plain".into() })?;
        let values = view.as_slice::<f32>().map_err(err)?;
        if values.len() != self.output.len() {
            return Err(EngineError::Inference {
                graph,
                detail: format!("output has {} values, expected {}", values.len(), self.output.len()),
            });
        }
        self.output.copy_from_slice(values);
        Ok(())
    }
}
