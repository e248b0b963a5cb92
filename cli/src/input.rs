//! Where a run's sparse depth comes from: a sensor folder of the sequence (`sparse_<name>/`),
//! or the ground-truth depth corrupted on the fly by a sensor model (design §6) with a seed —
//! the way to feed a real TUM sequence, whose depth folder is the Kinect's dense map.

use dfinenet_sim::{tum::TumSequence, Camera, SensorModel};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The flags that choose a sequence's reading and its sparse input, shared by `run` and `eval`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct SequenceFlags {
    /// Sparse input: the sequence's sparse_<SENSOR>/ folder (eval: default what the run used).
    #[arg(long)]
    pub sensor: Option<String>,
    /// Sparse input: the depth maps corrupted on the fly by this sensor model (paper, clean,
    /// lidar16, lidar32, lidar64, stereo, tof); run's default without --sensor: paper.
    #[arg(long)]
    pub corrupt: Option<String>,
    /// Seed of --corrupt.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Intrinsics for folders without calibration.txt: fr1, fr2, fr3 or W,H,fx,fy,cx,cy.
    #[arg(long)]
    pub intrinsics: Option<String>,
    /// At most this many frames.
    #[arg(long)]
    pub frames: Option<usize>,
}

/// A sparse-input choice, recorded in run.json so `dfinenet eval` feeds the baselines the
/// very same samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum SparseInput {
    /// `sparse_<sensor>/` files of the sequence.
    Folder {
        /// Sensor name.
        sensor: String,
    },
    /// The sequence's depth maps corrupted by a sensor model.
    Corrupt {
        /// Model name ([`SensorModel::NAMES`]).
        model: String,
        /// Seed; frame k uses a stream derived from (seed, k).
        seed: u64,
    },
}

impl SparseInput {
    /// From the CLI flags: `--sensor NAME` or `--corrupt MODEL` (default `paper`) + `--seed`.
    pub fn from_flags(sensor: Option<&str>, corrupt: Option<&str>, seed: u64) -> Result<Self, String> {
        match (sensor, corrupt) {
            (Some(_), Some(_)) => Err("give --sensor or --corrupt, not both".into()),
            (Some(s), None) => Ok(Self::Folder { sensor: s.to_owned() }),
            (None, c) => {
                let model = c.unwrap_or("paper");
                SensorModel::parse(model)
                    .ok_or_else(|| format!("--corrupt '{model}': expected one of {}", SensorModel::NAMES.join(", ")))?;
                Ok(Self::Corrupt { model: model.to_owned(), seed })
            }
        }
    }

    /// Checks the choice against a sequence before any frame is processed.
    pub fn check(&self, seq: &TumSequence) -> Result<(), String> {
        match self {
            Self::Folder { sensor } if !seq.sensors.iter().any(|s| s == sensor) => Err(format!(
                "{}: no sparse_{sensor}/ folder (this sequence has: {})",
                seq.root.display(),
                if seq.sensors.is_empty() { "none; use --corrupt".to_owned() } else { seq.sensors.join(", ") }
            )),
            _ => Ok(()),
        }
    }

    /// One line for people.
    pub fn describe(&self) -> String {
        match self {
            Self::Folder { sensor } => format!("sensor folder sparse_{sensor}/"),
            Self::Corrupt { model, seed } => format!("ground truth corrupted on the fly by '{model}' (seed {seed})"),
        }
    }

    /// Sparse depth (metres, 0 = missing) of frame `k`. `gt` is the frame's depth map and
    /// `rgb` its image (the stereo model needs texture).
    pub fn depth(&self, seq: &TumSequence, k: usize, gt: &[f32], rgb: &[u8]) -> Result<Vec<f32>, String> {
        match self {
            Self::Folder { sensor } => seq.sensor_depth(k, sensor).map_err(|e| e.to_string()),
            Self::Corrupt { model, seed } => {
                let m = SensorModel::parse(model).ok_or_else(|| format!("unknown sensor model '{model}'"))?;
                let mut rng = ChaCha8Rng::seed_from_u64(*seed);
                rng.set_stream(k as u64);
                Ok(m.measure(gt, rgb, &seq.calibration.camera, &mut rng))
            }
        }
    }
}

/// The runtime's intrinsics from the simulator's camera type.
pub fn intrinsics(c: &Camera) -> dfinenet_runtime::Intrinsics {
    dfinenet_runtime::Intrinsics { fx_px: c.fx, fy_px: c.fy, cx_px: c.cx, cy_px: c.cy }
}
