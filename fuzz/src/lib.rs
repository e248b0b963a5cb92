//! What the fuzz targets share: a reader that turns fuzz bytes into numbers (zeros once the
//! bytes run out, so every input decodes), the frame description the engine and C ABI targets
//! build their frames from, the fixture engine, and the checks every accepted frame must pass.
//!
//! The byte formats are documented here because `make_corpus.py` writes seeds in them; a
//! change to a format only makes the committed seeds less useful, never invalid.

use std::path::PathBuf;

use dfinenet_runtime::{DepthOut, DepthPixels, Engine, EngineConfig, Frame, FrameResult, Intrinsics, ModelSource};
use dfinenet_runtime::{RgbImage, SparseDepth};

/// Fuzz bytes read front to back; past the end every read is zero.
pub struct Input<'a> {
    data: &'a [u8],
}

impl<'a> Input<'a> {
    /// Reads `data` from its start.
    pub fn new(data: &'a [u8]) -> Self {
        Self { data }
    }

    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        let n = N.min(self.data.len());
        out[..n].copy_from_slice(&self.data[..n]);
        self.data = &self.data[n..];
        out
    }

    /// One byte.
    pub fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }

    /// Little-endian u16.
    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }

    /// Little-endian u32.
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }

    /// Little-endian u64.
    pub fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }

    /// Little-endian f32 (any bit pattern: NaN and infinities included).
    pub fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take())
    }

    /// Little-endian f64 (any bit pattern).
    pub fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }

    /// What is left; the reader is empty afterwards.
    pub fn rest(&mut self) -> &'a [u8] {
        std::mem::take(&mut self.data)
    }
}

/// Bits of [`FrameSpec`]'s leading u16.
pub mod flags {
    /// Width, height, strides, lengths and intrinsics start consistent (a frame the engine
    /// accepts); the `LIE_*` bits then replace single fields with raw values.
    pub const CONSISTENT: u16 = 1 << 0;
    /// Depth in f32 metres (else u16 with a scale).
    pub const F32_DEPTH: u16 = 1 << 1;
    /// The RGB stride is a raw u64.
    pub const LIE_RGB_STRIDE: u16 = 1 << 2;
    /// The depth stride is a raw u64.
    pub const LIE_DEPTH_STRIDE: u16 = 1 << 3;
    /// The RGB buffer is a raw u16 bytes long.
    pub const LIE_RGB_LEN: u16 = 1 << 4;
    /// The depth buffer is a raw u16 samples long.
    pub const LIE_DEPTH_LEN: u16 = 1 << 5;
    /// Width and height are raw u32s.
    pub const LIE_SIZE: u16 = 1 << 6;
    /// fx, fy, cx, cy are raw f64s.
    pub const LIE_INTRINSICS: u16 = 1 << 7;
    /// Ask for sensor-resolution depth too (of the right length when the frame is small).
    pub const SENSOR_OUT: u16 = 1 << 8;
    /// The sensor-resolution output is one float short.
    pub const SENSOR_OUT_WRONG: u16 = 1 << 9;
    /// The model-resolution output is one float short.
    pub const MODEL_OUT_WRONG: u16 = 1 << 10;
    /// Timestamps are raw u64s (else increasing steps from a raw start).
    pub const RAW_TIMESTAMPS: u16 = 1 << 11;
    /// C ABI: `rgb` is NULL.
    pub const NULL_RGB: u16 = 1 << 12;
    /// C ABI: `depth` is NULL.
    pub const NULL_DEPTH: u16 = 1 << 13;
    /// C ABI: the frame, the output or the result pointer is NULL (which one: next byte).
    pub const NULL_ARG: u16 = 1 << 14;
    /// C ABI: the depth pointer is one byte off its type's alignment; the depth format is a
    /// raw u32.
    pub const ODD_DEPTH: u16 = 1 << 15;
}

/// Largest consistent frame: small, so that an exec takes a millisecond.
pub const MAX_CONSISTENT_SIDE: u32 = 64;

/// A camera frame (or a few of one geometry) described by fuzz bytes, with its buffers.
///
/// Format: u16 flags ([`flags`]); u8 frames (1 + n % 3); u8 width, u8 height (1 + n % 64);
/// f32 depth scale; u8 ×4 intrinsics shape (consistent) — then the raw fields the flags
/// ask for, in flag order (u64 rgb stride, u64 depth stride, u16 rgb length, u16 depth length,
/// u32 ×2 size, f64 ×4 intrinsics), then u64 start time and u32 step per frame (or u64 per
/// frame), then the C ABI bytes (u8 NULL choice, u32 depth format); the rest is the sample
/// pool: RGB bytes and depth samples are taken from it in turn, cycling.
#[derive(Debug, Clone)]
pub struct FrameSpec {
    /// [`flags`] bits.
    pub flags: u16,
    /// Pixels.
    pub width: u32,
    /// Pixels.
    pub height: u32,
    /// Bytes.
    pub rgb_stride: usize,
    /// Samples.
    pub depth_stride: usize,
    /// u16 raw units per metre.
    pub depth_scale: f32,
    /// Pixels.
    pub intrinsics: Intrinsics,
    /// One per frame.
    pub timestamps_us: Vec<u64>,
    /// RGB8 rows.
    pub rgb: Vec<u8>,
    /// u16 depth (when not [`flags::F32_DEPTH`]).
    pub depth_u16: Vec<u16>,
    /// f32 depth (when [`flags::F32_DEPTH`]).
    pub depth_f32: Vec<f32>,
    /// C ABI: which pointer argument is NULL with [`flags::NULL_ARG`] (0 frame, 1 depth_out,
    /// 2 result, 3 engine).
    pub null_arg: u8,
    /// C ABI: `depth_format` with [`flags::ODD_DEPTH`].
    pub raw_depth_format: u32,
}

/// Buffers are capped here whatever the lengths claim, so that an exec stays small.
const MAX_PLANE_ELEMENTS: usize = 1 << 16;

impl FrameSpec {
    /// Decodes any bytes (see the type's documentation for the format).
    pub fn decode(data: &[u8]) -> Self {
        let mut r = Input::new(data);
        let flags = r.u16();
        let has = |bit: u16| flags & bit != 0;
        let frames = 1 + usize::from(r.u8() % 3);
        let mut width = 1 + u32::from(r.u8()) % MAX_CONSISTENT_SIDE;
        let mut height = 1 + u32::from(r.u8()) % MAX_CONSISTENT_SIDE;
        let depth_scale = r.f32();
        let shape = [r.u8(), r.u8(), r.u8(), r.u8()];
        let consistent = has(flags::CONSISTENT);
        let raw_rgb_stride = has(flags::LIE_RGB_STRIDE).then(|| r.u64());
        let raw_depth_stride = has(flags::LIE_DEPTH_STRIDE).then(|| r.u64());
        let raw_rgb_len = has(flags::LIE_RGB_LEN).then(|| r.u16());
        let raw_depth_len = has(flags::LIE_DEPTH_LEN).then(|| r.u16());
        if has(flags::LIE_SIZE) {
            (width, height) = (r.u32(), r.u32());
        }
        let raw_intrinsics = has(flags::LIE_INTRINSICS).then(|| [r.f64(), r.f64(), r.f64(), r.f64()]);
        let timestamps_us = if has(flags::RAW_TIMESTAMPS) {
            (0..frames).map(|_| r.u64()).collect()
        } else {
            let mut t = r.u64() >> 8;
            (0..frames)
                .map(|_| {
                    t = t.saturating_add(u64::from(r.u32() % 2_000_000));
                    t
                })
                .collect()
        };
        let null_arg = r.u8() % 4;
        let raw_depth_format = r.u32();
        let pool = r.rest();

        // Consistent geometry unless lied about; without CONSISTENT every field is raw-ish.
        let (w, h) = (width as usize, height as usize);
        let packed_rgb = 3usize.saturating_mul(w);
        let rgb_stride = raw_rgb_stride.map_or(if consistent { packed_rgb } else { packed_rgb / 2 }, |s| s as usize);
        let depth_stride = raw_depth_stride.map_or(if consistent { w } else { w / 2 }, |s| s as usize);
        let rgb_len = raw_rgb_len.map_or(rgb_stride.saturating_mul(h), usize::from).min(MAX_PLANE_ELEMENTS);
        let depth_len = raw_depth_len.map_or(depth_stride.saturating_mul(h), usize::from).min(MAX_PLANE_ELEMENTS);
        let intrinsics = match raw_intrinsics {
            Some([fx_px, fy_px, cx_px, cy_px]) => Intrinsics { fx_px, fy_px, cx_px, cy_px },
            None => {
                let (wf, hf) = (f64::from(width), f64::from(height));
                Intrinsics {
                    fx_px: wf * (0.25 + f64::from(shape[0]) / 128.0),
                    fy_px: hf * (0.25 + f64::from(shape[1]) / 128.0),
                    cx_px: wf * f64::from(shape[2]) / 255.0,
                    cy_px: hf * f64::from(shape[3]) / 255.0,
                }
            }
        };
        let byte = |i: usize| if pool.is_empty() { 0 } else { pool[i % pool.len()] };
        let rgb: Vec<u8> = (0..rgb_len).map(byte).collect();
        let (mut depth_u16, mut depth_f32) = (Vec::new(), Vec::new());
        if has(flags::F32_DEPTH) {
            depth_f32 = (0..depth_len)
                .map(|i| f32::from_le_bytes([byte(4 * i), byte(4 * i + 1), byte(4 * i + 2), byte(4 * i + 3)]))
                .collect();
        } else {
            depth_u16 = (0..depth_len).map(|i| u16::from_le_bytes([byte(2 * i + 1), byte(2 * i)])).collect();
        }
        Self {
            flags,
            width,
            height,
            rgb_stride,
            depth_stride,
            depth_scale,
            intrinsics,
            timestamps_us,
            rgb,
            depth_u16,
            depth_f32,
            null_arg,
            raw_depth_format,
        }
    }

    /// Whether a [`flags`] bit is set.
    pub fn has(&self, bit: u16) -> bool {
        self.flags & bit != 0
    }

    /// The engine frame of this spec stamped `timestamp_us`.
    pub fn frame(&self, timestamp_us: u64) -> Frame<'_> {
        let pixels = if self.has(flags::F32_DEPTH) {
            DepthPixels::F32Metres { data: &self.depth_f32 }
        } else {
            DepthPixels::U16 { data: &self.depth_u16, scale: self.depth_scale }
        };
        Frame {
            timestamp_us,
            rgb: RgbImage { data: &self.rgb, width: self.width, height: self.height, stride_bytes: self.rgb_stride },
            depth: SparseDepth { pixels, width: self.width, height: self.height, stride_px: self.depth_stride },
            intrinsics: self.intrinsics,
        }
    }

    /// Sensor-resolution output length the flags ask for, if any.
    pub fn sensor_out_len(&self) -> Option<usize> {
        let exact = (self.width as usize).checked_mul(self.height as usize).filter(|&n| n <= MAX_PLANE_ELEMENTS)?;
        self.has(flags::SENSOR_OUT).then(|| {
            if self.has(flags::SENSOR_OUT_WRONG) {
                exact.saturating_sub(1)
            } else {
                exact
            }
        })
    }
}

/// The fixture graphs (`tests/fixtures/models`): tiny, so that an exec takes a millisecond.
pub fn fixture_models() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/fixtures/models"))
}

/// Engine options for fuzzing: the system allocator (a fuzz binary installs no fixed-memory
/// allocator), workers unpinned, the pose refinement on (its code runs on every frame).
pub fn fuzz_config(depth: ModelSource, pose: ModelSource) -> EngineConfig {
    EngineConfig { pin_workers: false, memory_budget_bytes: None, warmup_frames: 2, ..EngineConfig::new(depth, pose) }
}

/// The engine on the fixture graphs.
///
/// # Panics
/// If the fixtures do not load: the fuzz run cannot start without them.
pub fn fixture_engine() -> Engine {
    let dir = fixture_models();
    Engine::new(fuzz_config(ModelSource::path(dir.join("depth.onnx")), ModelSource::path(dir.join("pose.onnx"))))
        .unwrap_or_else(|e| panic!("fixture engine from {}: {e}", dir.display()))
}

/// Finite rigid poses: what design §9 promises for every accepted frame.
///
/// # Panics
/// When the promise is broken (the fuzzer's finding).
pub fn check_result(r: &FrameResult, depth_m: &[f32]) {
    for p in [&r.prev_from_current, &r.world_from_current] {
        let t = p.translation.vector;
        let q = p.rotation.coords;
        assert!(t.iter().chain(q.iter()).all(|v| v.is_finite()), "non-finite pose in an accepted frame: {p:?}");
        assert!((q.norm() - 1.0).abs() < 1e-6, "pose rotation is not a unit quaternion: {q:?}");
    }
    assert!(depth_m.iter().all(|d| d.is_finite()), "non-finite depth in an accepted frame");
}

/// Runs every frame of `spec` through `engine` (reset first, so that an input's outcome does
/// not depend on the inputs before it) and checks design §9's promises: an accepted frame has
/// finite poses and depth; a refused one leaves the trajectory and the frame count as they were.
///
/// # Panics
/// When a promise is broken.
pub fn run_frames(engine: &mut Engine, spec: &FrameSpec) {
    engine.reset();
    let (dw, dh) = engine.depth_size();
    let model_len = (dw * dh) as usize - usize::from(spec.has(flags::MODEL_OUT_WRONG));
    let mut model_res = vec![0.0f32; model_len];
    let mut sensor = spec.sensor_out_len().map(|n| vec![0.0f32; n]);
    for &t in &spec.timestamps_us {
        let frame = spec.frame(t);
        process_checked(engine, &frame, &mut model_res, sensor.as_deref_mut());
    }
}

/// One frame through the engine with the checks of [`run_frames`].
///
/// # Panics
/// When a promise of design §9 is broken.
pub fn process_checked(engine: &mut Engine, frame: &Frame<'_>, model_res: &mut [f32], sensor_res: Option<&mut [f32]>) {
    let before = (engine.frames_processed(), engine.world_from_current());
    match engine.process(frame, &mut DepthOut { model_res, sensor_res }) {
        Ok(r) => check_result(&r, model_res),
        Err(e) => {
            assert!(!engine.is_poisoned(), "engine poisoned by a frame: {e}");
            assert!(!e.to_string().is_empty());
            assert_eq!(
                before,
                (engine.frames_processed(), engine.world_from_current()),
                "refused frame changed state: {e}"
            );
        }
    }
}
