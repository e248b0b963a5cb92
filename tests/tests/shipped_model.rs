//! The shipped real-time model (`models/dfinenet-rt/`) in the Rust runtime gives what
//! PyTorch gave at export for the same two frames (< 1e-4): the third leg of the export
//! parity check (PyTorch ↔ onnxruntime is `train/tests/test_export.py`).

use dfinenet_runtime::preprocess::{sparse_depth_to_input, RANGE_LIMIT};
use dfinenet_runtime::{DepthOut, Engine, EngineConfig, Intrinsics, ModelSource, SparseDepth};
use dfinenet_test_support::{shipped_model_dir, Reference};

// The product's allocator: engines reserve fixed memory by default (design §8).
#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

#[test]
fn shipped_model_matches_pytorch() {
    let dir = shipped_model_dir("dfinenet-rt");
    let reference = Reference::load_from(&dir.join("reference"));
    let mut config =
        EngineConfig::new(ModelSource::path(dir.join("depth.onnx")), ModelSource::path(dir.join("pose.onnx")));
    config.pin_workers = false;
    let mut engine = Engine::new(config).unwrap();
    assert_eq!(engine.depth_size(), (reference.width, reference.height), "reference frames are at model resolution");
    let mut depth = vec![0.0f32; (reference.width * reference.height) as usize];
    let mut pose = [0.0f32; 6];
    for k in 0..2 {
        let mut frame = reference.frame(k);
        // intrinsics do not enter the graphs; any valid ones do
        frame.intrinsics = Intrinsics { fx_px: 260.0, fy_px: 260.0, cx_px: 159.5, cy_px: 119.5 };
        let r = engine.process(&frame, &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
        let expected = &reference.frames[k].expected_depth_m;
        let diff = depth.iter().zip(expected).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(diff < reference.tolerance, "frame {k}: depth differs from PyTorch by {diff} m");
        assert!(depth.iter().all(|d| d.is_finite() && *d > 0.0), "depth must be positive metres");
        pose = r.pose_vec6;
    }
    let diff = pose.iter().zip(&reference.expected_pose_frame1).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(diff < reference.tolerance, "pose differs from PyTorch by {diff}: {pose:?}");
}

/// The runtime reduces sparse depth exactly as training did (contract version 2's block mean):
/// the reference holds a sensor-resolution map and `dfinenet_train`'s reduction of it.
#[test]
fn sparse_reduction_matches_training() {
    let reference = Reference::load_from(&shipped_model_dir("dfinenet-rt").join("reference"));
    let r = reference.reduction.as_ref().expect("the shipped reference must carry a reduction case");
    let (w, h) = (reference.width as usize, reference.height as usize);
    let mut out = vec![-1.0f32; w * h];
    let depth = SparseDepth::packed_u16(&r.depth, reference.depth_scale, r.width, r.height);
    let valid = sparse_depth_to_input(&depth, w, h, 1.0, &mut out);
    assert_eq!(valid as usize, r.expected_m.iter().filter(|&&d| d > 0.0).count());
    assert!(r.height as usize > h, "the case must be at a higher resolution than the model's");
    for (i, (a, b)) in out.iter().zip(&r.expected_m).enumerate() {
        assert!((a - b).abs() <= 1e-6 * b.max(1.0), "pixel {i}: runtime {a} m, training {b} m");
    }
}

/// A scene beyond the training range (the reference frame 12× as deep) is scaled into it for
/// the depth graph, and its answer back: the depth equals that of the frame already scaled
/// into range, run without the rule, times the factor's inverse; a frame within the range is
/// left as it is.
#[test]
fn a_scene_beyond_the_training_range_is_scaled_into_it_and_back() {
    let dir = shipped_model_dir("dfinenet-rt");
    let reference = Reference::load_from(&dir.join("reference"));
    let engine = |scale_into_range: bool| {
        let mut config =
            EngineConfig::new(ModelSource::path(dir.join("depth.onnx")), ModelSource::path(dir.join("pose.onnx")));
        config.pin_workers = false;
        config.scale_into_range = scale_into_range;
        Engine::new(config).unwrap()
    };
    let (w, h) = (reference.width, reference.height);
    let f = &reference.frames[0];
    let metres: Vec<f32> = f.depth.iter().map(|&raw| f32::from(raw) / reference.depth_scale).collect();
    let run = |engine: &mut Engine, samples: &[f32]| {
        let mut depth = vec![0.0f32; (w * h) as usize];
        let mut frame = reference.frame(0);
        frame.depth = SparseDepth::packed_f32(samples, w, h);
        frame.intrinsics = Intrinsics { fx_px: 260.0, fy_px: 260.0, cx_px: 159.5, cy_px: 119.5 };
        let r = engine.process(&frame, &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
        engine.reset();
        (r.depth_range_factor, depth)
    };
    let (mut on, mut off) = (engine(true), engine(false));
    let (factor, _) = run(&mut on, &metres);
    assert_eq!(factor, 1.0, "the reference frame is indoors");
    assert_eq!(run(&mut on, &metres).1, run(&mut off, &metres).1, "within the range nothing changes");

    let deep: Vec<f32> = metres.iter().map(|&d| 12.0 * d).collect();
    let (factor, depth) = run(&mut on, &deep);
    assert!(factor < 1.0, "12× as deep must be scaled: {factor}");
    let scaled: Vec<f32> = deep.iter().map(|&d| d * factor).collect();
    let (unscaled_factor, in_range) = run(&mut off, &scaled);
    assert_eq!(unscaled_factor, 1.0);
    for (i, (&a, &b)) in depth.iter().zip(&in_range).enumerate() {
        let want = b / factor;
        assert!((a - want).abs() <= 1e-3 * want, "pixel {i}: {a} m, want {want} m");
    }
    // its 90th percentile sits at the limit (within a histogram bin)
    let mut input = vec![0.0f32; (w * h) as usize];
    sparse_depth_to_input(&SparseDepth::packed_f32(&scaled, w, h), w as usize, h as usize, 1.0 / 15.0, &mut input);
    let mut valid: Vec<f32> = input.into_iter().filter(|&v| v > 0.0).collect();
    valid.sort_by(f32::total_cmp);
    let p90 = valid[(valid.len() as f32 * 0.9) as usize];
    assert!((RANGE_LIMIT * 0.99..=RANGE_LIMIT * 1.07).contains(&p90), "90th percentile {p90} against {RANGE_LIMIT}");
}
