//! Per-op time of a graph exactly as the engine runs it: the same loading, contract checks,
//! input facts, output pruning and optimisation as [`crate::Engine::new`], then each node's
//! evaluation timed on its own (design §8a). A measurement tool for the benchmark report,
//! not a frame-path function: it allocates freely.

use std::time::{Duration, Instant};

use tract_onnx::prelude::*;

use crate::error::{EngineError, GraphKind, ModelError};
use crate::model::{LoadedGraph, ModelSource};

/// One node of the optimised graph and its run time.
#[derive(Debug, Clone)]
pub struct NodeTime {
    /// tract's node name (derived from the ONNX node it came from).
    pub name: String,
    /// tract's op after optimisation (`OptMatMul`, `Resize`, `Pad`, …).
    pub op: String,
    /// Shape of the node's first output, e.g. `1,24,120,160`.
    pub output_shape: String,
    /// Median over the timed runs.
    pub median: Duration,
    /// Fastest timed run.
    pub min: Duration,
}

/// A graph's per-node times and its whole-run time.
#[derive(Debug, Clone)]
pub struct GraphProfile {
    /// Which graph.
    pub graph: GraphKind,
    /// Nodes in execution order (inputs and constants, which take no time, left out).
    pub nodes: Vec<NodeTime>,
    /// Median of the whole run (one `run_plan_with_eval`, timers included).
    pub run_median: Duration,
    /// Timed runs.
    pub runs: usize,
}

impl GraphProfile {
    /// Sum of the node medians.
    pub fn node_total(&self) -> Duration {
        self.nodes.iter().map(|n| n.median).sum()
    }

    /// `(op, nodes, summed median)` per op type, largest first.
    pub fn by_op(&self) -> Vec<(String, usize, Duration)> {
        let mut ops: Vec<(String, usize, Duration)> = Vec::new();
        for n in &self.nodes {
            match ops.iter_mut().find(|(op, _, _)| *op == n.op) {
                Some(entry) => {
                    entry.1 += 1;
                    entry.2 += n.median;
                }
                None => ops.push((n.op.clone(), 1, n.median)),
            }
        }
        ops.sort_by_key(|op| std::cmp::Reverse(op.2));
        ops
    }
}

fn median(samples: &mut [Duration]) -> Duration {
    samples.sort_unstable();
    samples.get(samples.len() / 2).copied().unwrap_or_default()
}

/// Loads `source` as the engine would and times every node over `runs` runs after `warmup`,
/// on the calling thread, with deterministic inputs (an RGB ramp; for the depth graph a sparse
/// map with about 7 % of pixels set, as in the paper's protocol).
///
/// # Errors
/// Whatever [`crate::Engine::new`] reports for this graph, and [`EngineError::Inference`]
/// when tract fails to run it.
pub fn profile_graph(
    graph: GraphKind,
    source: &ModelSource,
    warmup: usize,
    runs: usize,
) -> Result<GraphProfile, EngineError> {
    let loaded = LoadedGraph::load(graph, source)?;
    let fail = |e: TractError| EngineError::Inference { graph, detail: format!("{e:#}") };
    let mut inputs: Vec<Option<TValue>> = vec![None; loaded.inputs.len()];
    for (spec, &slot) in loaded.inputs.iter().zip(&loaded.input_slots) {
        let n: usize = spec.dims().iter().product();
        let values: Vec<f32> = if spec.name == crate::contract::names::SPARSE {
            (0..n).map(|i| if i % 14 == 0 { 0.1 + (i % 97) as f32 * 0.002 } else { 0.0 }).collect()
        } else {
            (0..n).map(|i| ((i * 7919) % 511) as f32 / 255.0 - 1.0).collect()
        };
        let tensor = Tensor::from_shape(spec.dims(), &values).map_err(fail)?;
        if let Some(cell) = inputs.get_mut(slot) {
            *cell = Some(tensor.into_tvalue());
        }
    }
    let inputs: TVec<TValue> = inputs
        .into_iter()
        .map(|v| v.ok_or_else(|| ModelError::Contract { graph, what: "an input has no contract slot".into() }))
        .collect::<Result<_, _>>()?;

    let model = loaded.plan.model();
    let mut samples: Vec<Vec<Duration>> = vec![Vec::with_capacity(runs); model.nodes().len()];
    let mut whole = Vec::with_capacity(runs);
    let mut state = TypedSimpleState::new(&loaded.plan).map_err(fail)?;
    for run in 0..warmup + runs {
        let timed = run >= warmup;
        let start = Instant::now();
        state
            .run_plan_with_eval(inputs.clone(), |ctx, op_state, node, input| {
                let t = Instant::now();
                let out = tract_core::plan::eval(ctx, op_state, node, input);
                if timed {
                    if let Some(s) = samples.get_mut(node.id) {
                        s.push(t.elapsed());
                    }
                }
                out
            })
            .map_err(fail)?;
        if timed {
            whole.push(start.elapsed());
        }
    }

    let mut nodes = Vec::new();
    for &id in loaded.plan.order_without_consts() {
        let node = model.node(id);
        let Some(times) = samples.get_mut(id) else { continue };
        if times.is_empty() || node.op_is::<tract_core::ops::source::TypedSource>() {
            continue;
        }
        let min = times.iter().min().copied().unwrap_or_default();
        let shape = node.outputs.first().map(|o| format!("{:?}", o.fact.shape)).unwrap_or_default();
        nodes.push(NodeTime {
            name: node.name.clone(),
            op: node.op().name().to_string(),
            output_shape: shape.trim_matches(|c| c == '[' || c == ']').replace(' ', ""),
            median: median(times),
            min,
        });
    }
    Ok(GraphProfile { graph, nodes, run_median: median(&mut whole), runs })
}
