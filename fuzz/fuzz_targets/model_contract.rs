//! The model contract check on mutated ONNX: `Engine::new` with one fixture graph replaced by
//! the fuzz input (first byte even: the depth graph, odd: the pose graph; the rest: ONNX
//! bytes, seeded with the fixture graphs) must return an error or an engine — never panic,
//! abort or hang. An engine that loads must also take a small frame without panicking.
#![no_main]

use dfinenet_fuzz::{fixture_models, fuzz_config, process_checked};
use dfinenet_runtime::{Engine, Frame, Intrinsics, ModelSource, RgbImage, SparseDepth};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&which, onnx)) = data.split_first() else { return };
    let dir = fixture_models();
    let (mut depth, mut pose) = (ModelSource::path(dir.join("depth.onnx")), ModelSource::path(dir.join("pose.onnx")));
    if which % 2 == 0 {
        depth = ModelSource::bytes(onnx);
    } else {
        pose = ModelSource::bytes(onnx);
    }
    let mut config = fuzz_config(depth, pose);
    config.refine_pose = false;
    let mut engine = match Engine::new(config) {
        Ok(engine) => engine,
        Err(e) => {
            assert!(!e.to_string().is_empty());
            return;
        }
    };
    let (w, h) = (16u32, 12u32);
    let rgb = vec![128u8; (3 * w * h) as usize];
    let depth: Vec<u16> = (0..w * h).map(|i| if i % 3 == 0 { 5000 + i as u16 } else { 0 }).collect();
    let (dw, dh) = engine.depth_size();
    let mut out = vec![0.0f32; (dw * dh) as usize];
    for k in 0..2u64 {
        let frame = Frame {
            timestamp_us: 1_000_000 + 33_333 * k,
            rgb: RgbImage::packed(&rgb, w, h),
            depth: SparseDepth::packed_u16(&depth, 5000.0, w, h),
            intrinsics: Intrinsics { fx_px: 13.0, fy_px: 13.0, cx_px: 7.5, cy_px: 5.5 },
        };
        process_checked(&mut engine, &frame, &mut out, None);
    }
});
