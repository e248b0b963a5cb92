//! The engine on the fixture graphs gives what onnxruntime gives for the same frames,
//! deterministically, with the documented first-frame behaviour.

use dfinenet_runtime::sample_pass_through::{PassThroughStats, SamplePassThrough};
use dfinenet_runtime::{DepthOut, Engine, EngineConfig, Frame, FrameFlags, ModelSource, SparseDepth};
use dfinenet_test_support::{fixture_config, fixture_engine, model, Reference, SyntheticFrame};

// The product's allocator: engines reserve fixed memory by default (design §8).
#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

/// Every test here builds engines, whose workers are threads of this process; one of them
/// counts the process's threads, so they run one at a time.
fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn depth_and_pose_match_onnxruntime() {
    let _serial = one_at_a_time();
    let reference = Reference::load();
    // the graphs' own outputs: the pose refinement (tested in runtime/src/align/ and
    // bad_input.rs) would replace the graph's pose
    let mut engine = Engine::new(EngineConfig { refine_pose: false, ..fixture_config() }).unwrap();
    assert_eq!(engine.depth_size(), (reference.width, reference.height));
    let mut depth = vec![0.0f32; (reference.width * reference.height) as usize];

    let r0 = engine.process(&reference.frame(0), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
    let d0 = max_abs_diff(&depth, &reference.frames[0].expected_depth_m);
    assert!(d0 < reference.tolerance, "frame 0 depth differs from onnxruntime by {d0}");
    assert!(r0.flags.contains(FrameFlags::NO_PREVIOUS_FRAME));
    assert_eq!(r0.pose_vec6, [0.0; 6]);
    assert_eq!(r0.prev_from_current, dfinenet_runtime::nalgebra::Isometry3::identity());
    assert_eq!(r0.seq, 1);

    let r1 = engine.process(&reference.frame(1), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
    let d1 = max_abs_diff(&depth, &reference.frames[1].expected_depth_m);
    assert!(d1 < reference.tolerance, "frame 1 depth differs from onnxruntime by {d1}");
    assert!(!r1.flags.contains(FrameFlags::NO_PREVIOUS_FRAME));
    let dp = max_abs_diff(&r1.pose_vec6, &reference.expected_pose_frame1);
    assert!(dp < reference.tolerance, "pose differs from onnxruntime by {dp}: {:?}", r1.pose_vec6);
    // the returned isometries are built from that 6-vector, and chained from the first frame
    let expected = dfinenet_runtime::pose::isometry_from_vec6(&r1.pose_vec6);
    assert_eq!(r1.prev_from_current, expected);
    assert_eq!(r1.world_from_current, expected);
    assert!(r1.timings.depth_graph > std::time::Duration::ZERO);
    assert!(r1.timings.pose_graph > std::time::Duration::ZERO);
    assert!(r1.timings.total >= r1.timings.preprocess);
}

#[test]
fn same_input_twice_gives_bitwise_same_output() {
    let _serial = one_at_a_time();
    let reference = Reference::load();
    let run = |engine: &mut Engine| {
        let mut out = Vec::new();
        for k in 0..2 {
            let mut depth = vec![0.0f32; (reference.width * reference.height) as usize];
            let r =
                engine.process(&reference.frame(k), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
            out.push((depth.iter().map(|v| v.to_bits()).collect::<Vec<_>>(), r.pose_vec6.map(f32::to_bits)));
        }
        out
    };
    let mut engine = fixture_engine();
    let first = run(&mut engine);
    engine.reset();
    let again = run(&mut engine);
    let other_engine = run(&mut fixture_engine());
    assert!(first == again, "same engine, same input, different bits");
    assert!(first == other_engine, "two engines, same input, different bits");
}

#[test]
fn pose_graph_with_mask_output_gives_the_same_pose() {
    let _serial = one_at_a_time();
    // pose_with_mask.onnx shares pose.onnx's pose branch; the mask branch is pruned.
    let reference = Reference::load();
    let mut config = fixture_config();
    config.pose_model = ModelSource::path(model("pose_with_mask.onnx"));
    let mut engine = Engine::new(config).unwrap();
    let mut depth = vec![0.0f32; (reference.width * reference.height) as usize];
    engine.process(&reference.frame(0), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
    let r1 = engine.process(&reference.frame(1), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
    assert!(max_abs_diff(&r1.pose_vec6, &reference.expected_pose_frame1) < reference.tolerance);
}

#[test]
fn models_load_from_bytes_exactly_as_from_files() {
    let _serial = one_at_a_time();
    let reference = Reference::load();
    let bytes = |name: &str| ModelSource::bytes(std::fs::read(model(name)).unwrap());
    let mut config = EngineConfig::new(bytes("depth.onnx"), bytes("pose.onnx"));
    config.pin_workers = false;
    let mut from_bytes = Engine::new(config).unwrap();
    let mut from_files = fixture_engine();
    for k in 0..2 {
        let mut a = vec![0.0f32; (reference.width * reference.height) as usize];
        let mut b = a.clone();
        let ra =
            from_bytes.process(&reference.frame(k), &mut DepthOut { model_res: &mut a, sensor_res: None }).unwrap();
        let rb =
            from_files.process(&reference.frame(k), &mut DepthOut { model_res: &mut b, sensor_res: None }).unwrap();
        assert_eq!(a, b);
        assert_eq!(ra.pose_vec6, rb.pose_vec6);
    }
}

#[test]
fn sensor_resolution_frames_are_resized_and_depth_comes_back_at_both_resolutions() {
    let _serial = one_at_a_time();
    // the enlargement alone (the sample pass-through after it is the next test's)
    let mut engine = Engine::new(EngineConfig { sample_pass_through: false, ..fixture_config() }).unwrap();
    let (w, h) = engine.depth_size();
    // 640×480-like: a sensor at a non-integer multiple of the model resolution
    let sensor = SyntheticFrame::new(200, 150, 0);
    let mut model_res = vec![0.0f32; (w * h) as usize];
    let mut sensor_res = vec![f32::NAN; 200 * 150];
    let r = engine
        .process(&sensor.frame(1_000), &mut DepthOut { model_res: &mut model_res, sensor_res: Some(&mut sensor_res) })
        .unwrap();
    assert!(model_res.iter().all(|d| d.is_finite() && *d >= 0.1), "the fixture's head floors depth at 0.1 m");
    assert!(sensor_res.iter().all(|d| d.is_finite() && *d >= 0.1 - 1e-6));
    // resampling preserves the mean (area-preserving up to the borders)
    let mean = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64;
    assert!((mean(&model_res) - mean(&sensor_res)).abs() < 0.02 * mean(&model_res));
    // the sensor-resolution picture is the model-resolution one enlarged: compare one pixel
    let (mx, my) = (20usize, 30usize); // model pixel
    let (sx, sy) = ((mx as f64 + 0.5) * 200.0 / w as f64, (my as f64 + 0.5) * 150.0 / h as f64);
    let s = sensor_res[sy as usize * 200 + sx as usize];
    let m = model_res[my * w as usize + mx];
    let neighbourhood = (-1i32..=1)
        .flat_map(|dy| (-1i32..=1).map(move |dx| (dx, dy)))
        .map(|(dx, dy)| model_res[(my as i32 + dy) as usize * w as usize + (mx as i32 + dx) as usize]);
    let (lo, hi) = neighbourhood.fold((f32::MAX, f32::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
    assert!(s >= lo - 1e-5 && s <= hi + 1e-5, "sensor {s} outside model neighbourhood [{lo}, {hi}] around {m}");
    // intrinsics scaled to the model resolution
    assert!((r.model_intrinsics.fx_px - 200.0 * w as f64 / 200.0).abs() < 1e-9);
    assert!(r.valid_depth_px > 0 && r.model_valid_depth_px > 0);
}

/// End to end through the engine (docs/design.md §4, "Samples at sensor resolution"): the
/// sensor-resolution depth is the net's enlarged depth with the frame's samples passed through
/// by the rule (`SamplePassThrough`, unit-tested in the runtime, with the frame's colours for
/// the depth edges from colour), the model-resolution depth is
/// the net's, and the result reports what the pass-through did. The fixture net's depth does
/// not follow its samples, so whether the gain is 1 or 0 is set up on the rule's own terms.
#[test]
fn the_sensor_resolution_depth_has_the_samples_passed_through() {
    let _serial = one_at_a_time();
    let (sw, sh) = (200usize, 150usize);
    let scene = SyntheticFrame::new(sw as u32, sh as u32, 0);
    let run = |pass_through: bool, samples: &[f32]| {
        let mut engine = Engine::new(EngineConfig { sample_pass_through: pass_through, ..fixture_config() }).unwrap();
        let (w, h) = engine.depth_size();
        let mut model_res = vec![0.0f32; (w * h) as usize];
        let mut sensor_res = vec![0.0f32; sw * sh];
        let frame = Frame { depth: SparseDepth::packed_f32(samples, sw as u32, sh as u32), ..scene.frame(1_000) };
        let r = engine
            .process(&frame, &mut DepthOut { model_res: &mut model_res, sensor_res: Some(&mut sensor_res) })
            .unwrap();
        (sensor_res, model_res, r.pass_through)
    };
    // samples 1 % off what the net answers for the scene's own samples, kept where the
    // scene has one: a valid input, whatever the gain comes out as
    let (enlarged, _, off) = run(false, &scene.depth_m);
    assert_eq!(off, PassThroughStats::default(), "no pass-through, nothing reported");
    let near: Vec<f32> =
        scene.depth_m.iter().zip(&enlarged).map(|(&s, &d)| if s > 0.0 { d * 1.01 } else { 0.0 }).collect();
    let noisy: Vec<f32> = scene
        .depth_m
        .iter()
        .zip(&enlarged)
        .enumerate()
        .map(|(i, (&s, &d))| if s > 0.0 { d * if i % 2 == 0 { 1.4 } else { 0.6 } } else { 0.0 })
        .collect();
    for samples in [&scene.depth_m, &near, &noisy] {
        let (baseline, model_base, _) = run(false, samples);
        let (out, model_out, stats) = run(true, samples);
        assert_eq!(model_out, model_base, "the model-resolution depth is the net's");
        let mut expected = baseline.clone();
        let direct = SamplePassThrough::new().apply(
            &mut expected,
            &SparseDepth::packed_f32(samples, sw as u32, sh as u32),
            &scene.frame(1_000).rgb,
        );
        assert_eq!(stats, direct);
        assert_eq!(out, expected);
        assert_eq!(stats.samples as usize, samples.iter().filter(|&&s| s > 0.0).count());
        if stats.gain == 1.0 {
            assert!(samples.iter().zip(&out).all(|(&s, &d)| s == 0.0 || d == s), "a trusted sample is the output");
        }
        if stats.gain == 0.0 {
            assert_eq!(out, baseline);
        }
    }
}

#[test]
fn trajectory_chains_relative_poses_and_can_be_reset_seeded_and_cut() {
    let _serial = one_at_a_time();
    let mut engine = fixture_engine();
    let (w, h) = engine.depth_size();
    let mut depth = vec![0.0f32; (w * h) as usize];
    let frames: Vec<SyntheticFrame> = (0..4).map(|k| SyntheticFrame::new(w, h, k)).collect();
    let mut expected = dfinenet_runtime::nalgebra::Isometry3::identity();
    for (k, f) in frames.iter().enumerate() {
        let r = engine
            .process(&f.frame(33_333 * (k as u64 + 1)), &mut DepthOut { model_res: &mut depth, sensor_res: None })
            .unwrap();
        expected *= r.prev_from_current;
        assert!((r.world_from_current.translation.vector - expected.translation.vector).norm() < 1e-12);
        assert!(r.world_from_current.rotation.angle_to(&expected.rotation) < 1e-12);
        if k > 0 {
            assert_ne!(r.pose_vec6, [0.0; 6]);
        }
    }
    assert_eq!(engine.frames_processed(), 4);

    // dropping the previous frame: identity relative pose, world pose carried on
    let before = engine.world_from_current();
    engine.drop_previous_frame();
    let r =
        engine.process(&frames[0].frame(200_000), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
    assert!(r.flags.contains(FrameFlags::NO_PREVIOUS_FRAME));
    assert_eq!(r.world_from_current, before);

    // a time gap above the configured limit does the same, flagged
    let r =
        engine.process(&frames[1].frame(5_000_000), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
    assert!(r.flags.contains(FrameFlags::TIME_GAP) && r.flags.contains(FrameFlags::NO_PREVIOUS_FRAME));

    // seed, then reset returns to the seed and forgets timestamps
    let seed = dfinenet_runtime::nalgebra::Isometry3::translation(1.0, 2.0, 3.0);
    engine.seed_world_from_current(seed);
    engine.reset();
    assert_eq!(engine.world_from_current(), seed);
    let r = engine.process(&frames[0].frame(10), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
    assert_eq!(r.seq, 1);
    assert_eq!(r.world_from_current, seed);
}

#[test]
fn workers_are_created_at_init_not_per_frame() {
    let _serial = one_at_a_time();
    fn threads() -> usize {
        std::fs::read_dir("/proc/self/task").map(|d| d.count()).unwrap_or(0)
    }
    let reference = Reference::load();
    let mut engine = fixture_engine();
    let mut depth = vec![0.0f32; (reference.width * reference.height) as usize];
    engine.process(&reference.frame(0), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
    let after_first = threads();
    let f = SyntheticFrame::new(reference.width, reference.height, 1);
    for k in 0..50 {
        engine
            .process(&f.frame(2_000_000 + k * 33_333), &mut DepthOut { model_res: &mut depth, sensor_res: None })
            .unwrap();
        assert!(threads() <= after_first, "a frame created a thread");
    }
}
