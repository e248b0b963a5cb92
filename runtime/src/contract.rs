//! The model contract shared by `train/` (export) and the runtime (design §4): graph input
//! and output names, layouts, dtypes, and the `metadata_props` the runtime must not guess.
//! Everything here is checked once, at load time; a model that breaks it is refused with a
//! message naming what is wrong.

use tract_onnx::pb::{self, tensor_shape_proto::dimension, type_proto};

use crate::error::{GraphKind, ModelError};

/// Contract version the runtime implements (`dfinenet.contract_version`).
pub const CONTRACT_VERSION: &str = "2";
/// The only sparse-depth reduction the runtime implements (`dfinenet.sparse_reduction`): the
/// mean of the valid samples under each model pixel ([`crate::preprocess::sparse_depth_to_input`]).
pub const SPARSE_REDUCTION: &str = "block-mean";
/// The only input normalisation the runtime implements (`dfinenet.normalisation`).
pub const NORMALISATION: &str = "(pixel/255-0.5)/0.5";
/// Prefix of the pose convention the runtime implements (`dfinenet.pose_convention`).
pub const POSE_CONVENTION_PREFIX: &str = "sfmlearner-xyz;T_prev_from_cur";
/// Largest model side accepted from metadata.
pub const MAX_MODEL_SIDE_PX: u32 = 4096;

/// Graph input and output names.
pub mod names {
    /// Depth graph input: normalised RGB, f32 `[1,3,H,W]`.
    pub const RGB: &str = "rgb";
    /// Depth graph input: sparse depth × input_scale, f32 `[1,1,H,W]`.
    pub const SPARSE: &str = "sparse";
    /// Depth graph output: dense depth in metres, f32 `[1,1,H,W]`.
    pub const DEPTH: &str = "depth";
    /// Pose graph input: current (channels 0–2) and previous (3–5) image, f32 `[1,6,h,w]`.
    pub const FRAMES: &str = "frames";
    /// Pose graph output: `[tx,ty,tz,rx,ry,rz]`, f32 `[1,6]`.
    pub const POSE: &str = "pose";
    /// Optional pose graph output: explainability mask, f32 `[1,1,h,w]`; the runtime prunes it.
    pub const MASK: &str = "mask";
}

/// `metadata_props` keys.
pub mod keys {
    /// Contract version, must equal [`super::CONTRACT_VERSION`].
    pub const CONTRACT_VERSION: &str = "dfinenet.contract_version";
    /// `depth` or `pose`.
    pub const GRAPH: &str = "dfinenet.graph";
    /// Depth graph height H, pixels.
    pub const DEPTH_HEIGHT: &str = "dfinenet.depth_height";
    /// Depth graph width W, pixels.
    pub const DEPTH_WIDTH: &str = "dfinenet.depth_width";
    /// Pose graph height h, pixels.
    pub const POSE_HEIGHT: &str = "dfinenet.pose_height";
    /// Pose graph width w, pixels.
    pub const POSE_WIDTH: &str = "dfinenet.pose_width";
    /// Factor applied to metres before the sparse input.
    pub const INPUT_SCALE: &str = "dfinenet.input_scale";
    /// Input normalisation formula.
    pub const NORMALISATION: &str = "dfinenet.normalisation";
    /// How sparse depth is reduced to the model resolution.
    pub const SPARSE_REDUCTION: &str = "dfinenet.sparse_reduction";
    /// Pose convention.
    pub const POSE_CONVENTION: &str = "dfinenet.pose_convention";
    /// What the model was trained on.
    pub const TRAINING_DATA: &str = "dfinenet.training_data";
    /// Git revision of `train/` at export.
    pub const GIT_REVISION: &str = "dfinenet.git_revision";

    /// Entries both graphs must carry with equal values.
    pub const SHARED: [&str; 11] = [
        CONTRACT_VERSION,
        SPARSE_REDUCTION,
        DEPTH_HEIGHT,
        DEPTH_WIDTH,
        POSE_HEIGHT,
        POSE_WIDTH,
        INPUT_SCALE,
        NORMALISATION,
        POSE_CONVENTION,
        TRAINING_DATA,
        GIT_REVISION,
    ];
}

/// What a model's metadata says, parsed and checked.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelMetadata {
    /// Depth graph resolution (width W, height H), pixels.
    pub depth_size: (u32, u32),
    /// Pose graph resolution (width w, height h), pixels.
    pub pose_size: (u32, u32),
    /// Sparse input = depth_m × input_scale.
    pub input_scale: f32,
    /// Pose convention string.
    pub pose_convention: String,
    /// Training data description.
    pub training_data: String,
    /// Git revision of `train/` at export.
    pub git_revision: String,
    /// Every `metadata_props` entry, in file order.
    pub entries: Vec<(String, String)>,
}

impl ModelMetadata {
    /// The value of `key`, if present.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.entries.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    /// Parses and checks the metadata of a graph of kind `graph`.
    pub fn from_proto(graph: GraphKind, proto: &pb::ModelProto) -> Result<Self, ModelError> {
        let entries: Vec<(String, String)> =
            proto.metadata_props.iter().map(|e| (e.key.clone(), e.value.clone())).collect();
        let fail = |what: String| ModelError::Contract { graph, what };
        let get = |key: &str| {
            entries
                .iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v.as_str())
                .ok_or_else(|| fail(format!("metadata_props has no '{key}' entry")))
        };
        let version = get(keys::CONTRACT_VERSION)?;
        if version != CONTRACT_VERSION {
            return Err(fail(format!(
                "metadata '{}' is '{version}', this runtime implements '{CONTRACT_VERSION}'",
                keys::CONTRACT_VERSION
            )));
        }
        let kind = get(keys::GRAPH)?;
        if kind != graph.as_str() {
            return Err(fail(format!("metadata '{}' is '{kind}', expected '{graph}'", keys::GRAPH)));
        }
        let side = |key: &str| -> Result<u32, ModelError> {
            let raw = get(key)?;
            match raw.trim().parse::<u32>() {
                Ok(v) if (1..=MAX_MODEL_SIDE_PX).contains(&v) => Ok(v),
                _ => Err(fail(format!("metadata '{key}' is '{raw}', expected an integer in 1..={MAX_MODEL_SIDE_PX}"))),
            }
        };
        let depth_size = (side(keys::DEPTH_WIDTH)?, side(keys::DEPTH_HEIGHT)?);
        let pose_size = (side(keys::POSE_WIDTH)?, side(keys::POSE_HEIGHT)?);
        let raw_scale = get(keys::INPUT_SCALE)?;
        let input_scale = match raw_scale.trim().parse::<f32>() {
            Ok(v) if v.is_finite() && v > 0.0 => v,
            _ => {
                return Err(fail(format!(
                    "metadata '{}' is '{raw_scale}', expected a positive number",
                    keys::INPUT_SCALE
                )))
            }
        };
        let normalisation = get(keys::NORMALISATION)?;
        if normalisation != NORMALISATION {
            return Err(fail(format!(
                "metadata '{}' is '{normalisation}', this runtime implements '{NORMALISATION}'",
                keys::NORMALISATION
            )));
        }
        let reduction = get(keys::SPARSE_REDUCTION)?;
        if reduction != SPARSE_REDUCTION {
            return Err(fail(format!(
                "metadata '{}' is '{reduction}', this runtime implements '{SPARSE_REDUCTION}'",
                keys::SPARSE_REDUCTION
            )));
        }
        let pose_convention = get(keys::POSE_CONVENTION)?;
        if !pose_convention.starts_with(POSE_CONVENTION_PREFIX) {
            return Err(fail(format!(
                "metadata '{}' is '{pose_convention}', this runtime implements '{POSE_CONVENTION_PREFIX}…'",
                keys::POSE_CONVENTION
            )));
        }
        Ok(Self {
            depth_size,
            pose_size,
            input_scale,
            pose_convention: pose_convention.to_owned(),
            training_data: get(keys::TRAINING_DATA)?.to_owned(),
            git_revision: get(keys::GIT_REVISION)?.to_owned(),
            entries,
        })
    }

    /// Checks that the depth graph's metadata (`self`) and the pose graph's agree.
    pub fn check_pair(&self, pose: &ModelMetadata) -> Result<(), ModelError> {
        for key in keys::SHARED {
            let (d, p) = (self.get(key).unwrap_or(""), pose.get(key).unwrap_or(""));
            if d != p {
                return Err(ModelError::Mismatch { key, depth: d.to_owned(), pose: p.to_owned() });
            }
        }
        Ok(())
    }
}

/// One declared graph input or output: name and expected f32 shape.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TensorSpec {
    pub name: &'static str,
    pub shape: [usize; 4],
    pub rank: usize,
}

impl TensorSpec {
    pub fn nchw(name: &'static str, c: usize, (w, h): (u32, u32)) -> Self {
        Self { name, shape: [1, c, h as usize, w as usize], rank: 4 }
    }
    pub fn vector(name: &'static str, n: usize) -> Self {
        Self { name, shape: [1, n, 0, 0], rank: 2 }
    }
    pub fn dims(&self) -> &[usize] {
        self.shape.get(..self.rank).unwrap_or(&[])
    }
}

const ONNX_FLOAT: i32 = 1;

/// Checks the declared graph inputs against `expected` (by name, any order) and returns,
/// for each expected input, its position among the graph's inputs.
pub(crate) fn check_declared_inputs(
    graph: GraphKind,
    proto: &pb::ModelProto,
    expected: &[TensorSpec],
) -> Result<Vec<usize>, ModelError> {
    let fail = |what: String| ModelError::Contract { graph, what };
    let g = proto.graph.as_ref().ok_or_else(|| fail("the file holds no graph".into()))?;
    // Old exporters list initialisers among the inputs; they are not model inputs.
    let inputs: Vec<&pb::ValueInfoProto> =
        g.input.iter().filter(|i| !g.initializer.iter().any(|t| t.name == i.name)).collect();
    for i in &inputs {
        if !expected.iter().any(|e| e.name == i.name) {
            let names: Vec<&str> = expected.iter().map(|e| e.name).collect();
            return Err(fail(format!("unexpected input '{}' (the contract's inputs are {names:?})", i.name)));
        }
    }
    expected
        .iter()
        .map(|spec| {
            let pos = inputs
                .iter()
                .position(|i| i.name == spec.name)
                .ok_or_else(|| fail(format!("missing input '{}'", spec.name)))?;
            let info = inputs.get(pos).ok_or_else(|| fail(format!("missing input '{}'", spec.name)))?;
            check_value_info(graph, "input", info, spec)?;
            Ok(pos)
        })
        .collect()
}

/// Checks that every declared output is in `allowed` and that `required` is there.
pub(crate) fn check_declared_outputs(
    graph: GraphKind,
    proto: &pb::ModelProto,
    required: &TensorSpec,
    optional: Option<&TensorSpec>,
) -> Result<bool, ModelError> {
    let fail = |what: String| ModelError::Contract { graph, what };
    let g = proto.graph.as_ref().ok_or_else(|| fail("the file holds no graph".into()))?;
    let mut has_optional = false;
    for o in &g.output {
        if o.name == required.name {
            check_value_info(graph, "output", o, required)?;
        } else if let Some(opt) = optional.filter(|opt| opt.name == o.name) {
            check_value_info(graph, "output", o, opt)?;
            has_optional = true;
        } else {
            return Err(fail(format!("unexpected output '{}'", o.name)));
        }
    }
    if !g.output.iter().any(|o| o.name == required.name) {
        return Err(fail(format!("missing output '{}'", required.name)));
    }
    Ok(has_optional)
}

/// dtype must be f32; each declared dimension must be the expected number (a symbolic or
/// absent dimension is accepted: the runtime fixes it).
fn check_value_info(
    graph: GraphKind,
    role: &str,
    info: &pb::ValueInfoProto,
    spec: &TensorSpec,
) -> Result<(), ModelError> {
    let fail = |what: String| ModelError::Contract { graph, what };
    let Some(type_proto::Value::TensorType(t)) = info.r#type.as_ref().and_then(|t| t.value.as_ref()) else {
        return Ok(()); // undeclared type: tract's type check after fixing inputs decides
    };
    if t.elem_type != ONNX_FLOAT {
        return Err(fail(format!(
            "{role} '{}' has ONNX element type {}, expected 1 (float32)",
            spec.name, t.elem_type
        )));
    }
    if let Some(shape) = &t.shape {
        let declared: Vec<Option<i64>> = shape
            .dim
            .iter()
            .map(|d| match d.value {
                Some(dimension::Value::DimValue(v)) => Some(v),
                _ => None,
            })
            .collect();
        let expected = spec.dims();
        let matches = declared.len() == expected.len()
            && declared.iter().zip(expected).all(|(d, &e)| d.is_none_or(|d| d == e as i64));
        if !matches {
            let shown: Vec<String> = declared.iter().map(|d| d.map_or("?".into(), |v| v.to_string())).collect();
            return Err(fail(format!("{role} '{}' has shape [{}], expected {expected:?}", spec.name, shown.join(","))));
        }
    }
    Ok(())
}
