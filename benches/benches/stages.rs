//! Per-stage benches (criterion): preprocessing, depth output resampling, the depth graph
//! alone and the whole frame, on the shipped real-time model (models/dfinenet-rt) and 640×480 frames.
//! `cargo bench -p dfinenet-benches --bench stages`

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};
use dfinenet_runtime::preprocess::{
    halve_chw, range_factor, resample_plane, rgb_to_normalised_chw, sparse_depth_to_input, RANGE_LIMIT,
};
use dfinenet_runtime::sample_pass_through::SamplePassThrough;
use dfinenet_runtime::see_through::MorphologicalFill;
use dfinenet_runtime::{DepthOut, Engine, EngineConfig, ModelSource, RgbImage, SparseDepth};
use dfinenet_test_support::SyntheticFrame;

// Engines reserve fixed memory by default (design §8).
#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

fn shipped(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join("models").join("dfinenet-rt").join(name)
}

fn preprocessing(c: &mut Criterion) {
    let frame = SyntheticFrame::new(640, 480, 1);
    let f = frame.frame(1);
    let mut rgb = vec![0.0f32; 3 * 320 * 240];
    let mut pose_rgb = vec![0.0f32; 3 * 160 * 120];
    let mut sparse = vec![0.0f32; 320 * 240];
    let mut sensor = vec![0.0f32; 640 * 480];
    let mut g = c.benchmark_group("preprocess");
    g.bench_function("rgb 640x480 -> 320x240 (depth input)", |b| {
        b.iter(|| rgb_to_normalised_chw(black_box(&f.rgb), 320, 240, &mut rgb))
    });
    g.bench_function("rgb 640x480 -> 160x120 (pose input)", |b| {
        b.iter(|| rgb_to_normalised_chw(black_box(&f.rgb), 160, 120, &mut pose_rgb))
    });
    g.bench_function("depth input 320x240 -> 160x120 (pose input, as the engine takes it)", |b| {
        b.iter(|| halve_chw(black_box(&rgb), 320, 240, 3, &mut pose_rgb))
    });
    g.bench_function("rgb 640x480 -> 300x225 (non-integer ratio)", |b| {
        let mut out = vec![0.0f32; 3 * 300 * 225];
        b.iter(|| rgb_to_normalised_chw(black_box(&f.rgb), 300, 225, &mut out))
    });
    g.bench_function("sparse depth 640x480 -> 320x240", |b| {
        b.iter(|| sparse_depth_to_input(black_box(&f.depth), 320, 240, 1.0 / 15.0, &mut sparse))
    });
    // the same samples as a Kinect/RealSense delivers them (u16, 5000 per metre)
    let raw: Vec<u16> = (0..640 * 480)
        .map(|i| {
            let (x, y) = (i % 640, i / 640);
            let d = match f.depth.pixels {
                dfinenet_runtime::DepthPixels::F32Metres { data } => data.get(y * f.depth.stride_px + x).copied(),
                dfinenet_runtime::DepthPixels::U16 { data, scale } => data.get(i).map(|&r| f32::from(r) / scale),
            };
            d.filter(|d| d.is_finite() && *d > 0.0).map_or(0, |d| (d * 5000.0).min(65535.0) as u16)
        })
        .collect();
    let raw_depth = SparseDepth::packed_u16(&raw, 5000.0, 640, 480);
    g.bench_function("sparse depth u16 640x480 -> 320x240", |b| {
        b.iter(|| sparse_depth_to_input(black_box(&raw_depth), 320, 240, 1.0 / 15.0, &mut sparse))
    });
    // The range check every frame makes on the reduced input (indoor: factor 1, no scaling).
    g.bench_function("range factor of the 320x240 sparse input", |b| {
        b.iter(|| range_factor(black_box(&sparse), RANGE_LIMIT))
    });
    g.finish();
    c.bench_function("postprocess/depth 320x240 -> 640x480 (sensor resolution)", |b| {
        b.iter(|| resample_plane(black_box(&sparse), 320, 240, &mut sensor, 640, 480))
    });
    // Its costly case: 7 % accurate samples, so the gain is 1 and every row is filtered.
    let (mut plane, samples) = accurate_samples(640, 480);
    let accurate = SparseDepth::packed_f32(&samples, 640, 480);
    let grey = vec![128u8; 640 * 480 * 3];
    let grey = RgbImage::packed(&grey, 640, 480);
    let mut pass = SamplePassThrough::new();
    assert_eq!(pass.apply(&mut plane, &accurate, &grey).gain, 1.0, "the bench must take the filtering path");
    c.bench_function("postprocess/sample pass-through 640x480 (7 % accurate samples)", |b| {
        b.iter(|| pass.apply(black_box(&mut plane), &accurate, &grey))
    });
    // Depth edges from colour at their costly case: boxes whose outlines are colour edges, so
    // every pixel near an outline is blended.
    let (mut boxed_plane, boxed, colours) = boxes(640, 480);
    let boxed = SparseDepth::packed_f32(&boxed, 640, 480);
    let colours = RgbImage::packed(&colours, 640, 480);
    let stats = pass.apply(&mut boxed_plane, &boxed, &colours);
    assert!(stats.gain == 1.0 && stats.colour_gain == 1.0, "the bench must take the colour path: {stats:?}");
    c.bench_function("postprocess/sample pass-through 640x480 (7 % accurate samples, boxes with colour edges)", |b| {
        b.iter(|| pass.apply(black_box(&mut boxed_plane), &boxed, &colours))
    });
    // Dense input with holes (stereo-like): the averaged residual and the hole fill's
    // nearest-sample map instead of the samples written through.
    let (mut dense_plane, dense) = holed_samples(640, 480);
    let holed = SparseDepth::packed_f32(&dense, 640, 480);
    let stats = pass.apply(&mut dense_plane, &holed, &grey);
    assert!(stats.gain == 0.0 && stats.hole_gain == 1.0, "the bench must take the hole path: {stats:?}");
    c.bench_function("postprocess/sample pass-through 640x480 (70 % accurate samples, 16x16 holes)", |b| {
        b.iter(|| pass.apply(black_box(&mut dense_plane), &holed, &grey))
    });
    // A far street from a LiDAR beside the camera (KITTI's 1242×375): the pass-through beyond
    // the training range with samples seen through the foreground, so the morphological fill
    // is checked for and blended in; and the fill's own check and blend alone.
    let (mut street_plane, street) = see_through_street(1242, 375);
    let street = SparseDepth::packed_f32(&street, 1242, 375);
    let street_grey = vec![128u8; 3 * 1242 * 375];
    let street_grey = RgbImage::packed(&street_grey, 1242, 375);
    let stats = pass.apply_beyond_range(&mut street_plane, &street, &street_grey, 1.0);
    assert!(stats.see_through.weight > 0.0, "the bench must blend the fill: {stats:?}");
    c.bench_function(
        "postprocess/sample pass-through 1242x375 beyond the range (LiDAR seen through the foreground)",
        |b| b.iter(|| pass.apply_beyond_range(black_box(&mut street_plane), &street, &street_grey, 1.0)),
    );
    let mut fill = MorphologicalFill::new();
    c.bench_function("postprocess/morphological fill 1242x375 (check and blend)", |b| {
        b.iter(|| fill.apply(black_box(&mut street_plane), &street, 1.0))
    });
    // What one 640×480 frame costs in our own code, outside the graphs (target: ≤ 1 ms).
    c.bench_function(
        "our stages/one 640x480 frame: depth + pose inputs, sparse reduction, range check, sensor-res output and pass-through",
        |b| {
            b.iter(|| {
                rgb_to_normalised_chw(black_box(&f.rgb), 320, 240, &mut rgb);
                halve_chw(&rgb, 320, 240, 3, &mut pose_rgb);
                sparse_depth_to_input(black_box(&f.depth), 320, 240, 1.0 / 15.0, &mut sparse);
                range_factor(&sparse, RANGE_LIMIT);
                resample_plane(black_box(&sparse), 320, 240, &mut sensor, 640, 480);
                pass.apply(black_box(&mut plane), &accurate, &grey)
            })
        },
    );
}

/// A plane 20–30 m away and 64-beam-LiDAR-like samples on it (every fourth row, every other
/// pixel: 12 %), one in eight (a fixed hash) from 40 m farther: seen through the foreground.
fn see_through_street(w: usize, h: usize) -> (Vec<f32>, Vec<f32>) {
    let plane: Vec<f32> = (0..w * h).map(|i| 20.0 + 10.0 * (i % w) as f32 / w as f32).collect();
    let samples = plane
        .iter()
        .enumerate()
        .map(|(i, &d)| match ((i / w) % 4, i % 2) {
            (0, 0) if (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 61 == 0 => d + 40.0,
            (0, 0) => d,
            _ => 0.0,
        })
        .collect();
    (plane, samples)
}

/// A sloped plane and samples 1 % off it on 7 % of its pixels (a fixed hash, not random).
fn accurate_samples(w: usize, h: usize) -> (Vec<f32>, Vec<f32>) {
    let plane: Vec<f32> = (0..w * h).map(|i| 1.0 + 0.004 * (i % w) as f32 + 0.002 * (i / w) as f32).collect();
    let samples = plane
        .iter()
        .enumerate()
        .map(|(i, &d)| if (i as u64).wrapping_mul(2_654_435_761) % 100 < 7 { d * 1.01 } else { 0.0 })
        .collect();
    (plane, samples)
}

/// The plane of [`accurate_samples`] with a box at 0.7 × its depth in each 128×128 tile
/// (64×64, its own colour against a grey background), exact samples on 7 % of the pixels: 14 %
/// of the pixels lie within 4 of an outline, where the scenes of the training sequences had
/// 2–7 %.
fn boxes(w: usize, h: usize) -> (Vec<f32>, Vec<f32>, Vec<u8>) {
    let (plane, _) = accurate_samples(w, h);
    let inside = |i: usize| (i % w) % 128 >= 32 && (i % w) % 128 < 96 && (i / w) % 128 >= 32 && (i / w) % 128 < 96;
    let truth: Vec<f32> = plane.iter().enumerate().map(|(i, &d)| if inside(i) { 0.7 * d } else { d }).collect();
    let samples = truth
        .iter()
        .enumerate()
        .map(|(i, &d)| if (i as u64).wrapping_mul(2_654_435_761) % 100 < 7 { d } else { 0.0 })
        .collect();
    let colours = (0..w * h).flat_map(|i| if inside(i) { [200, 60, 40] } else { [120, 120, 120] }).collect();
    (plane, samples, colours)
}

/// The plane of [`accurate_samples`] and samples 0.5 % off it on about 70 % of its pixels, none
/// in a 16×16 block of every 48×48 (a stereo matcher's holes at low texture).
fn holed_samples(w: usize, h: usize) -> (Vec<f32>, Vec<f32>) {
    let (plane, _) = accurate_samples(w, h);
    let samples = plane
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            let (x, y) = (i % w, i / w);
            let hole = x % 48 < 16 && y % 48 < 16;
            let kept = (i as u64).wrapping_mul(2_654_435_761) % 100 < 78;
            if kept && !hole {
                d * 1.005
            } else {
                0.0
            }
        })
        .collect();
    (plane, samples)
}

fn graphs(c: &mut Criterion) {
    let config = EngineConfig::new(ModelSource::path(shipped("depth.onnx")), ModelSource::path(shipped("pose.onnx")));
    let mut engine = Engine::new(config).unwrap_or_else(|e| panic!("shipped model: {e}"));
    let (w, h) = engine.depth_size();
    let mut out = vec![0.0f32; (w * h) as usize];
    let frames: Vec<SyntheticFrame> = (0..4).map(|k| SyntheticFrame::new(640, 480, k)).collect();
    let mut ts = 0u64;
    let mut g = c.benchmark_group("engine (shipped model, 640x480 in)");
    g.sample_size(30);
    g.bench_function("depth graph only (no previous frame)", |b| {
        b.iter(|| {
            ts += 33_333;
            engine.drop_previous_frame();
            let f = &frames[(ts / 33_333 % 4) as usize];
            engine.process(&f.frame(ts), &mut DepthOut { model_res: &mut out, sensor_res: None }).map(|r| r.seq)
        })
    });
    g.bench_function("whole frame (depth and pose concurrently)", |b| {
        b.iter(|| {
            ts += 33_333;
            let f = &frames[(ts / 33_333 % 4) as usize];
            engine.process(&f.frame(ts), &mut DepthOut { model_res: &mut out, sensor_res: None }).map(|r| r.seq)
        })
    });
    g.finish();
}

criterion_group!(benches, preprocessing, graphs);
criterion_main!(benches);
