//! # dfinenet-test-support — what the tests of every crate share
//!
//! Fixture paths, the onnxruntime reference frames (`tests/fixtures/reference/`, made by
//! `tests/fixtures/make_fixtures.py`), synthetic frames, building C programs against
//! libdfinenet.a ([`c_build`]) and running a `dfinenet-service` process beside a test
//! ([`service_process`]). It depends on the runtime and the transport only, so every crate —
//! the C ABI and the service included — can use it as a dev-dependency without a cycle.

use std::path::PathBuf;

pub mod c_build;
pub mod service_process;

use dfinenet_runtime::{Engine, EngineConfig, Frame, Intrinsics, ModelSource, RgbImage, SparseDepth};
use serde::Deserialize;

/// `tests/fixtures/`.
pub fn fixtures_dir() -> PathBuf {
    c_build::workspace().join("tests").join("fixtures")
}

/// `models/<name>/`: a shipped model (depth.onnx, pose.onnx, reference/ from PyTorch).
pub fn shipped_model_dir(name: &str) -> PathBuf {
    c_build::workspace().join("models").join(name)
}

/// A fixture model by file name.
pub fn model(name: &str) -> PathBuf {
    fixtures_dir().join("models").join(name)
}

/// Engine config on the fixture depth and pose graphs (workers unpinned: tests run in parallel).
pub fn fixture_config() -> EngineConfig {
    let mut config = EngineConfig::new(ModelSource::path(model("depth.onnx")), ModelSource::path(model("pose.onnx")));
    config.pin_workers = false;
    config
}

/// An engine on the fixture graphs.
pub fn fixture_engine() -> Engine {
    Engine::new(fixture_config()).unwrap_or_else(|e| panic!("fixture engine: {e}"))
}

#[derive(Deserialize)]
struct ManifestFrame {
    rgb: String,
    depth_u16: String,
    expected_depth_m: String,
}

#[derive(Deserialize)]
struct Manifest {
    width: u32,
    height: u32,
    depth_scale: f32,
    timestamps_us: Vec<u64>,
    frames: Vec<ManifestFrame>,
    expected_pose_frame1: Vec<f32>,
    tolerance: f32,
    #[serde(default)]
    reduction: Option<ManifestReduction>,
}

#[derive(Deserialize)]
struct ManifestReduction {
    width: u32,
    height: u32,
    depth_u16: String,
    expected_m: String,
}

/// Training's sparse-depth reduction of one sensor-resolution map (`dfinenet_train.data.
/// resize_depth`), for the runtime's to be compared with.
pub struct ReferenceReduction {
    /// Sensor width, pixels.
    pub width: u32,
    /// Sensor height, pixels.
    pub height: u32,
    /// u16 depth, packed, `depth_scale` units per metre.
    pub depth: Vec<u16>,
    /// Training's reduction to the reference's width × height, metres.
    pub expected_m: Vec<f32>,
}

/// One reference frame with onnxruntime's output for it.
pub struct ReferenceFrame {
    /// RGB8, packed.
    pub rgb: Vec<u8>,
    /// u16 depth, packed, `depth_scale` units per metre.
    pub depth: Vec<u16>,
    /// onnxruntime's depth output, metres.
    pub expected_depth_m: Vec<f32>,
    /// Capture time.
    pub timestamp_us: u64,
}

/// The reference sequence.
pub struct Reference {
    /// Width = depth graph width.
    pub width: u32,
    /// Height = depth graph height.
    pub height: u32,
    /// u16 units per metre.
    pub depth_scale: f32,
    /// Frames 0 and 1.
    pub frames: Vec<ReferenceFrame>,
    /// onnxruntime's pose for (frame 1, frame 0).
    pub expected_pose_frame1: [f32; 6],
    /// Allowed absolute difference.
    pub tolerance: f32,
    /// Training's reduction of a sensor-resolution map (shipped models' references).
    pub reduction: Option<ReferenceReduction>,
}

impl Reference {
    /// Loads `fixtures/reference/manifest.json` and its files (onnxruntime's outputs).
    pub fn load() -> Self {
        Self::load_from(&fixtures_dir().join("reference"))
    }

    /// Loads a reference folder in the same format: `fixtures/reference/`, or a shipped
    /// model's `reference/` written by `dfinenet_train.export` (PyTorch's outputs).
    pub fn load_from(dir: &std::path::Path) -> Self {
        let read = |name: &str| {
            let path = dir.join(name);
            std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        };
        let m: Manifest = serde_json::from_slice(&read("manifest.json")).unwrap_or_else(|e| panic!("manifest: {e}"));
        let u16s = |bytes: Vec<u8>| bytes.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])).collect::<Vec<_>>();
        let f32s = |bytes: Vec<u8>| {
            bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect::<Vec<_>>()
        };
        let frames = m
            .frames
            .iter()
            .zip(&m.timestamps_us)
            .map(|(f, &timestamp_us)| ReferenceFrame {
                rgb: read(&f.rgb),
                depth: u16s(read(&f.depth_u16)),
                expected_depth_m: f32s(read(&f.expected_depth_m)),
                timestamp_us,
            })
            .collect();
        let mut pose = [0.0; 6];
        pose.copy_from_slice(&m.expected_pose_frame1);
        Self {
            width: m.width,
            height: m.height,
            depth_scale: m.depth_scale,
            frames,
            expected_pose_frame1: pose,
            tolerance: m.tolerance,
            reduction: m.reduction.map(|r| ReferenceReduction {
                width: r.width,
                height: r.height,
                depth: u16s(read(&r.depth_u16)),
                expected_m: f32s(read(&r.expected_m)),
            }),
        }
    }

    /// Reference frame `k` as an engine [`Frame`].
    pub fn frame(&self, k: usize) -> Frame<'_> {
        let f = &self.frames[k];
        Frame {
            timestamp_us: f.timestamp_us,
            rgb: RgbImage::packed(&f.rgb, self.width, self.height),
            depth: SparseDepth::packed_u16(&f.depth, self.depth_scale, self.width, self.height),
            intrinsics: Intrinsics { fx_px: 50.0, fy_px: 50.0, cx_px: 31.5, cy_px: 23.5 },
        }
    }
}

/// Owned pixels of a synthetic frame of any size: textured RGB, ~10 % depth samples on a
/// slanted plane.
pub struct SyntheticFrame {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// RGB8 packed.
    pub rgb: Vec<u8>,
    /// Depth in metres, 0 = missing.
    pub depth_m: Vec<f32>,
}

impl SyntheticFrame {
    /// Deterministic frame number `k` of size `width`×`height`.
    pub fn new(width: u32, height: u32, k: u32) -> Self {
        let (w, h) = (width as usize, height as usize);
        let mut rgb = vec![0u8; w * h * 3];
        let mut depth_m = vec![0.0f32; w * h];
        let mut state = 0x9E37_79B9u32 ^ k;
        for y in 0..h {
            for x in 0..w {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                let i = y * w + x;
                let xf = x as f32 + 2.0 * k as f32;
                rgb[3 * i] = (128.0 + 100.0 * (xf / 7.0).sin()) as u8;
                rgb[3 * i + 1] = (128.0 + 90.0 * (y as f32 / 5.0).cos()) as u8;
                rgb[3 * i + 2] = (state & 0xff) as u8;
                if state.is_multiple_of(10) {
                    depth_m[i] = 1.5 + 0.01 * x as f32 + 0.02 * y as f32;
                }
            }
        }
        Self { width, height, rgb, depth_m }
    }

    /// As an engine frame with f32 depth and centred intrinsics.
    pub fn frame(&self, timestamp_us: u64) -> Frame<'_> {
        Frame {
            timestamp_us,
            rgb: RgbImage::packed(&self.rgb, self.width, self.height),
            depth: SparseDepth::packed_f32(&self.depth_m, self.width, self.height),
            intrinsics: Intrinsics {
                fx_px: self.width as f64,
                fy_px: self.width as f64,
                cx_px: self.width as f64 / 2.0,
                cy_px: self.height as f64 / 2.0,
            },
        }
    }
}
