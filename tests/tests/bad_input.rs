//! Every kind of bad frame gets its own error, leaves the engine state as it was, and the
//! next good frame is processed exactly as if the bad one never came.

use dfinenet_runtime::{
    DepthOut, DepthPixels, Engine, EngineError, Frame, FrameError, Intrinsics, RgbImage, SparseDepth,
};
use dfinenet_test_support::{fixture_config, fixture_engine, Reference};

// The product's allocator: engines reserve fixed memory by default (design §8).
#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

/// Runs reference frame 0, then `bad`, then reference frame 1, and checks that frame 1's
/// outputs are bitwise those of an engine that never saw the bad frame.
fn refused_without_side_effects(bad: impl Fn(&Reference) -> (Frame<'_>, bool), expect: impl Fn(&EngineError) -> bool) {
    let reference = Reference::load();
    let n = (reference.width * reference.height) as usize;
    let (mut clean, mut hit) = (fixture_engine(), fixture_engine());
    let mut depth = vec![0.0f32; n];
    let mut sensor = vec![0.0f32; n];
    clean.process(&reference.frame(0), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
    hit.process(&reference.frame(0), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
    let before = hit.world_from_current();

    let (frame, with_sensor_out) = bad(&reference);
    let mut scratch = vec![0.0f32; n];
    let out = DepthOut { model_res: &mut scratch, sensor_res: with_sensor_out.then_some(&mut sensor[..]) };
    let err = hit.process(&frame, &mut { out }).expect_err("bad frame accepted");
    assert!(expect(&err), "unexpected error: {err:?}");
    assert!(!err.to_string().is_empty());
    assert_eq!(hit.world_from_current(), before);
    assert_eq!(hit.frames_processed(), 1);

    let mut a = vec![0.0f32; n];
    let mut b = vec![0.0f32; n];
    let ra = clean.process(&reference.frame(1), &mut DepthOut { model_res: &mut a, sensor_res: None }).unwrap();
    let rb = hit.process(&reference.frame(1), &mut DepthOut { model_res: &mut b, sensor_res: None }).unwrap();
    assert_eq!(a, b);
    assert_eq!(ra.pose_vec6, rb.pose_vec6);
    assert_eq!(ra.world_from_current, rb.world_from_current);
}

fn later(r: &Reference) -> Frame<'_> {
    Frame { timestamp_us: r.frame(1).timestamp_us - 1, ..r.frame(1) }
}

#[test]
fn zero_width_or_height() {
    refused_without_side_effects(
        |r| (Frame { rgb: RgbImage { width: 0, ..later(r).rgb }, ..later(r) }, false),
        |e| matches!(e, EngineError::Frame(FrameError::ZeroDimension { plane: "rgb", .. })),
    );
    refused_without_side_effects(
        |r| (Frame { depth: SparseDepth { height: 0, ..later(r).depth }, ..later(r) }, false),
        |e| matches!(e, EngineError::Frame(FrameError::ZeroDimension { plane: "depth", .. })),
    );
}

#[test]
fn rgb_buffer_too_small() {
    refused_without_side_effects(
        |r| {
            let f = later(r);
            (Frame { rgb: RgbImage { data: &f.rgb.data[..f.rgb.data.len() - 1], ..f.rgb }, ..f }, false)
        },
        |e| matches!(e, EngineError::Frame(FrameError::BufferTooSmall { plane: "rgb", .. })),
    );
}

#[test]
fn rgb_stride_smaller_than_a_row() {
    refused_without_side_effects(
        |r| {
            let f = later(r);
            (Frame { rgb: RgbImage { stride_bytes: 3 * f.rgb.width as usize - 1, ..f.rgb }, ..f }, false)
        },
        |e| matches!(e, EngineError::Frame(FrameError::StrideTooSmall { plane: "rgb", .. })),
    );
}

#[test]
fn depth_buffer_too_small_and_stride_too_small() {
    refused_without_side_effects(
        |r| {
            let f = later(r);
            let DepthPixels::U16 { data, scale } = f.depth.pixels else { unreachable!() };
            let short = DepthPixels::U16 { data: &data[..data.len() - 5], scale };
            (Frame { depth: SparseDepth { pixels: short, ..f.depth }, ..f }, false)
        },
        |e| matches!(e, EngineError::Frame(FrameError::BufferTooSmall { plane: "depth", .. })),
    );
    refused_without_side_effects(
        |r| (Frame { depth: SparseDepth { stride_px: 3, ..later(r).depth }, ..later(r) }, false),
        |e| matches!(e, EngineError::Frame(FrameError::StrideTooSmall { plane: "depth", .. })),
    );
}

/// Strides whose size computation `stride·(height − 1) + row` wraps around `usize`: before the
/// checked arithmetic, `SIZE_MAX` (or `SIZE_MAX/(height − 1) + 1`) on a correctly sized buffer
/// was accepted and rows ≥ 1 read as empty.
fn overflowing_strides(height: u32) -> [usize; 3] {
    let rows = height as usize - 1;
    [usize::MAX, usize::MAX / rows + 1, usize::MAX / 2 + 1]
}

#[test]
fn rgb_stride_that_overflows_the_size_computation() {
    for stride in overflowing_strides(Reference::load().height) {
        refused_without_side_effects(
            |r| (Frame { rgb: RgbImage { stride_bytes: stride, ..later(r).rgb }, ..later(r) }, false),
            |e| matches!(e, EngineError::Frame(FrameError::BufferTooSmall { plane: "rgb", needed: usize::MAX, .. })),
        );
    }
}

#[test]
fn depth_stride_that_overflows_the_size_computation() {
    for stride in overflowing_strides(Reference::load().height) {
        refused_without_side_effects(
            |r| (Frame { depth: SparseDepth { stride_px: stride, ..later(r).depth }, ..later(r) }, false),
            |e| matches!(e, EngineError::Frame(FrameError::BufferTooSmall { plane: "depth", needed: usize::MAX, .. })),
        );
    }
}

#[test]
fn depth_not_registered_to_rgb() {
    refused_without_side_effects(
        |r| (Frame { depth: SparseDepth { width: later(r).depth.width - 1, ..later(r).depth }, ..later(r) }, false),
        |e| matches!(e, EngineError::Frame(FrameError::DepthSizeMismatch { .. })),
    );
}

#[test]
fn bad_u16_depth_scale() {
    for scale in [0.0, -5000.0, f32::NAN, f32::INFINITY] {
        refused_without_side_effects(
            |r| {
                let f = later(r);
                let DepthPixels::U16 { data, .. } = f.depth.pixels else { unreachable!() };
                (Frame { depth: SparseDepth { pixels: DepthPixels::U16 { data, scale }, ..f.depth }, ..f }, false)
            },
            |e| matches!(e, EngineError::Frame(FrameError::BadDepthScale { .. })),
        );
    }
}

#[test]
fn intrinsics_that_do_not_fit_the_image() {
    let bad = [
        Intrinsics { fx_px: 0.0, ..Intrinsics::TUM_FR1 },
        Intrinsics { fy_px: -1.0, ..Intrinsics::TUM_FR1 },
        Intrinsics { fx_px: f64::NAN, ..Intrinsics::TUM_FR1 },
        // TUM fr1's principal point (318.6, 255.3) lies outside a 64×48 image
        Intrinsics::TUM_FR1,
    ];
    for intrinsics in bad {
        refused_without_side_effects(
            |r| (Frame { intrinsics, ..later(r) }, false),
            |e| matches!(e, EngineError::Frame(FrameError::IntrinsicsDoNotFit { .. })),
        );
    }
}

#[test]
fn non_increasing_timestamps() {
    for ts in [0, 1_000_000] {
        // before, and equal to, frame 0's timestamp
        refused_without_side_effects(
            |r| (Frame { timestamp_us: ts, ..r.frame(1) }, false),
            |e| matches!(e, EngineError::Frame(FrameError::TimestampNotIncreasing { previous_us: 1_000_000, .. })),
        );
    }
}

#[test]
fn all_missing_depth_is_refused_by_default() {
    let zeros = vec![0u16; 64 * 48];
    let zeros: &'static [u16] = Box::leak(zeros.into_boxed_slice());
    refused_without_side_effects(
        move |r| (Frame { depth: SparseDepth::packed_u16(zeros, 5000.0, r.width, r.height), ..later(r) }, false),
        |e| matches!(e, EngineError::Frame(FrameError::NoValidDepth { rejected: 0 })),
    );
    let nans: &'static [f32] = Box::leak(vec![f32::NAN; 64 * 48].into_boxed_slice());
    refused_without_side_effects(
        move |r| (Frame { depth: SparseDepth::packed_f32(nans, r.width, r.height), ..later(r) }, false),
        |e| matches!(e, EngineError::Frame(FrameError::NoValidDepth { rejected: 3072 })),
    );
}

#[test]
fn all_missing_depth_runs_on_rgb_alone_when_allowed() {
    let reference = Reference::load();
    let mut config = fixture_config();
    config.require_valid_depth = false;
    let mut engine = Engine::new(config).unwrap();
    let zeros = vec![0u16; 64 * 48];
    let f = Frame { depth: SparseDepth::packed_u16(&zeros, 5000.0, 64, 48), ..reference.frame(0) };
    let mut depth = vec![0.0f32; 64 * 48];
    let r = engine.process(&f, &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
    assert!(r.flags.contains(dfinenet_runtime::FrameFlags::NO_VALID_DEPTH));
    assert_eq!(r.valid_depth_px, 0);
    assert!(depth.iter().all(|d| d.is_finite()));
}

#[test]
fn nan_inf_and_negative_depth_are_treated_as_missing() {
    // The same frame with its missing samples written as 0, NaN, ±inf or negative gives
    // bitwise the same depth and pose; the rejected ones are counted and flagged.
    let reference = Reference::load();
    let metres: Vec<f32> = reference.frames[0].depth.iter().map(|&d| f32::from(d) / reference.depth_scale).collect();
    let garbage = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1.0, -0.0];
    let dirty: Vec<f32> =
        metres.iter().enumerate().map(|(i, &d)| if d > 0.0 { d } else { garbage[i % garbage.len()] }).collect();
    let run = |depth: &[f32]| {
        let mut engine = fixture_engine();
        let mut out = vec![0.0f32; metres.len()];
        let f =
            Frame { depth: SparseDepth::packed_f32(depth, reference.width, reference.height), ..reference.frame(0) };
        let r = engine.process(&f, &mut DepthOut { model_res: &mut out, sensor_res: None }).unwrap();
        (out, r)
    };
    let (clean_out, clean) = run(&metres);
    let (dirty_out, dirty_r) = run(&dirty);
    assert_eq!(clean_out, dirty_out);
    assert_eq!(clean.valid_depth_px, dirty_r.valid_depth_px);
    assert_eq!(clean.rejected_depth_px, 0);
    let zeros_as_neg_zero = metres.iter().enumerate().filter(|&(i, &d)| d == 0.0 && i % 5 == 4).count() as u32;
    assert_eq!(dirty_r.rejected_depth_px, (metres.len() as u32 - clean.valid_depth_px) - zeros_as_neg_zero);
    assert!(dirty_r.flags.contains(dfinenet_runtime::FrameFlags::REJECTED_DEPTH));
    // u16 and f32 encodings of the same depth agree (scale applied)
    let (u16_out, _) = {
        let mut engine = fixture_engine();
        let mut out = vec![0.0f32; metres.len()];
        let r = engine.process(&reference.frame(0), &mut DepthOut { model_res: &mut out, sensor_res: None }).unwrap();
        (out, r)
    };
    let max = u16_out.iter().zip(&clean_out).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(max < 1e-5, "u16 and f32 inputs differ by {max}");
}

#[test]
fn output_buffers_of_the_wrong_size() {
    let reference = Reference::load();
    let n = (reference.width * reference.height) as usize;
    let mut engine = fixture_engine();
    for len in [0, n - 1, n + 1] {
        let mut depth = vec![0.0f32; len];
        let err =
            engine.process(&reference.frame(0), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap_err();
        assert!(
            matches!(err, EngineError::Frame(FrameError::OutputSize { which: "depth (model resolution)", .. })),
            "{err}"
        );
    }
    let mut depth = vec![0.0f32; n];
    let mut sensor = vec![0.0f32; n - 1];
    let err = engine
        .process(&reference.frame(0), &mut DepthOut { model_res: &mut depth, sensor_res: Some(&mut sensor) })
        .unwrap_err();
    assert!(matches!(err, EngineError::Frame(FrameError::OutputSize { which: "depth (sensor resolution)", .. })));
    assert_eq!(engine.frames_processed(), 0);
    engine.process(&reference.frame(0), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
}

#[test]
fn sensor_side_above_the_limit() {
    let err = fixture_engine()
        .process(
            &Frame {
                rgb: RgbImage { data: &[], width: 20_000, height: 1, stride_bytes: 60_000 },
                ..Reference::load().frame(0)
            },
            &mut DepthOut { model_res: &mut [], sensor_res: None },
        )
        .unwrap_err();
    assert!(matches!(err, EngineError::Frame(FrameError::TooLarge { .. })), "{err}");
}

/// Reference frame 0's geometry and intrinsics with other planes, `k` frames later.
fn with_planes<'a>(r: &'a Reference, k: u64, rgb: &'a [u8], depth: &'a [u16]) -> Frame<'a> {
    let base = r.frame(0);
    Frame {
        timestamp_us: base.timestamp_us + k * 33_333,
        rgb: RgbImage { data: rgb, ..base.rgb },
        depth: SparseDepth { pixels: DepthPixels::U16 { data: depth, scale: r.depth_scale }, ..base.depth },
        ..base
    }
}

/// The pose refinement under input it cannot use — black frames, a frame that has nothing to
/// do with the previous one, frames without any depth sample — gives a finite rigid pose,
/// says it kept its start, and the next good frame is refined as usual.
#[test]
fn pose_refinement_on_black_unrelated_and_depthless_frames_stays_finite_and_says_so() {
    use dfinenet_runtime::align::AlignStart;
    let reference = Reference::load();
    let n = (reference.width * reference.height) as usize;
    let mut engine =
        Engine::new(dfinenet_runtime::EngineConfig { require_valid_depth: false, ..fixture_config() }).unwrap();
    let mut depth = vec![0.0f32; n];
    let black = vec![0u8; 3 * n];
    let noise: Vec<u8> = (0..3 * n).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
    let no_depth = vec![0u16; n];
    let (good_rgb, good_depth) = (&reference.frames[0].rgb[..], &reference.frames[0].depth[..]);
    let frames = [
        (&black[..], good_depth),
        (&black, good_depth),
        (&noise, good_depth),
        (good_rgb, &no_depth),
        (good_rgb, good_depth),
    ];
    for (k, (rgb, d)) in frames.into_iter().enumerate() {
        let frame = with_planes(&reference, k as u64, rgb, d);
        let r = engine.process(&frame, &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
        let p = r.prev_from_current;
        assert!(p.translation.vector.iter().all(|v| v.is_finite()), "frame {k}: {p:?}");
        assert!((p.rotation.norm() - 1.0).abs() < 1e-9, "frame {k}: rotation not unit");
        if k == 0 {
            assert_eq!(r.pose_refine.start, AlignStart::None);
        } else {
            assert_ne!(r.pose_refine.start, AlignStart::None, "frame {k}");
        }
        if k == 1 {
            // two black images: no pixel carries information, the start is the answer
            assert!(!r.pose_refine.refined, "frame {k}: {:?}", r.pose_refine);
            assert!(r.flags.contains(dfinenet_runtime::FrameFlags::POSE_NOT_REFINED));
        }
        let q = r.pose_refine;
        assert!(q.cost.is_finite() && q.inlier_share.is_finite() && q.warped_share.is_finite(), "frame {k}: {q:?}");
    }
}
