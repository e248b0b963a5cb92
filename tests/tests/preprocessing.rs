//! Preprocessing: normalisation, RGB resize, depth downsampling that keeps missing pixels
//! missing, and the depth encodings.

use dfinenet_runtime::preprocess::{normalise, resample_plane, rgb_to_normalised_chw, sparse_depth_to_input};
use dfinenet_runtime::{RgbImage, SparseDepth};

#[test]
fn normalisation_is_the_contracts() {
    let rgb = [0u8, 255, 51, 0, 255, 51];
    let img = RgbImage::packed(&rgb, 2, 1);
    let mut out = [0.0f32; 6];
    rgb_to_normalised_chw(&img, 2, 1, &mut out);
    // planar: R R G G B B
    assert_eq!(out, [-1.0, -1.0, 1.0, 1.0, normalise(51.0), normalise(51.0)]);
    assert!((normalise(51.0) - (51.0 / 255.0 - 0.5) / 0.5).abs() < 1e-7);
}

#[test]
fn rgb_halving_is_an_exact_box_average_and_respects_the_stride() {
    // 4×2 image with 2 bytes of row padding; halve to 2×1
    #[rustfmt::skip]
    let rgb: [u8; 28] = [
        0, 10, 20,   40, 50, 60,   100, 100, 100,   200, 0, 0,   9, 9,
        20, 30, 40,  60, 70, 80,   100, 100, 100,   0, 0, 200,   9, 9,
    ];
    let img = RgbImage { data: &rgb, width: 4, height: 2, stride_bytes: 14 };
    let mut out = [0.0f32; 6];
    rgb_to_normalised_chw(&img, 2, 1, &mut out);
    let expect = [30.0, 100.0, 40.0, 50.0, 50.0, 100.0].map(normalise); // R R G G B B
    for (a, b) in out.iter().zip(expect) {
        assert!((a - b).abs() < 1e-6, "{out:?} vs {expect:?}");
    }
}

#[test]
fn rgb_non_integer_shrink_weights_by_coverage() {
    // 3 pixels → 2: output 0 covers px0 fully and half of px1
    let rgb = [0u8, 0, 0, 90, 90, 90, 180, 180, 180];
    let img = RgbImage::packed(&rgb, 3, 1);
    let mut out = [0.0f32; 6];
    rgb_to_normalised_chw(&img, 2, 1, &mut out);
    let first = (0.0 * 1.0 + 90.0 * 0.5) / 1.5;
    let second = (90.0 * 0.5 + 180.0 * 1.0) / 1.5;
    assert!((out[0] - normalise(first)).abs() < 1e-6);
    assert!((out[1] - normalise(second)).abs() < 1e-6);
}

#[test]
fn depth_downsampling_averages_valid_samples_only() {
    #[rustfmt::skip]
    let d: [f32; 16] = [
        0.0, 2.0,   0.0, 0.0,
        0.0, 0.0,   0.0, 0.0,

        3.0, 5.0,   f32::NAN, 4.0,
        4.0, 0.0,   -1.0, f32::INFINITY,
    ];
    let depth = SparseDepth::packed_f32(&d, 4, 4);
    let mut out = [9.0f32; 4];
    let valid = sparse_depth_to_input(&depth, 2, 2, 0.5, &mut out);
    // one valid sample: kept as is (not 2.0/4); none valid: 0; several: their mean, with
    // NaN, negative and infinite samples left out like missing ones
    assert_eq!(out, [2.0 * 0.5, 0.0, 4.0 * 0.5, 4.0 * 0.5]);
    assert_eq!(valid, 3);
}

#[test]
fn depth_enlarging_takes_the_nearest_sample() {
    let d = [1.0f32, 0.0];
    let mut out = [7.0f32; 4];
    sparse_depth_to_input(&SparseDepth::packed_f32(&d, 2, 1), 4, 1, 1.0, &mut out);
    assert_eq!(out, [1.0, 1.0, 0.0, 0.0]);
}

#[test]
fn u16_scales_tum_and_kitti() {
    let tum = [5000u16, 0, 12_500, 65_535];
    let kitti = [256u16, 0, 640, 65_535];
    let mut out = [0.0f32; 4];
    sparse_depth_to_input(&SparseDepth::packed_u16(&tum, 5000.0, 4, 1), 4, 1, 1.0, &mut out);
    assert_eq!(out, [1.0, 0.0, 2.5, 65_535.0 / 5000.0]);
    sparse_depth_to_input(&SparseDepth::packed_u16(&kitti, 256.0, 4, 1), 4, 1, 1.0 / 15.0, &mut out);
    let expect = [1.0 / 15.0, 0.0, 2.5 / 15.0, 65_535.0 / 256.0 / 15.0];
    for (a, b) in out.iter().zip(expect) {
        assert!((a - b).abs() < 1e-6);
    }
}

#[test]
fn depth_stride_is_respected() {
    // 2×2 depth in rows of 3 samples; the padding holds values that must not leak in
    let d = [1.0f32, 2.0, 99.0, 3.0, 4.0, 99.0];
    let depth = SparseDepth { stride_px: 3, ..SparseDepth::packed_f32(&d, 2, 2) };
    let mut out = [0.0f32; 1];
    sparse_depth_to_input(&depth, 1, 1, 1.0, &mut out);
    assert_eq!(out, [2.5]);
}

#[test]
fn plane_resampling_keeps_constants_and_interpolates_linearly() {
    let src = [2.0f32; 6];
    let mut dst = [0.0f32; 20];
    resample_plane(&src, 3, 2, &mut dst, 5, 4);
    assert!(dst.iter().all(|&v| (v - 2.0).abs() < 1e-6));
    // enlarging a ramp 0,1 by 2 with half-pixel centres: 0, 0.25, 0.75, 1
    let ramp = [0.0f32, 1.0];
    let mut up = [0.0f32; 4];
    resample_plane(&ramp, 2, 1, &mut up, 4, 1);
    assert_eq!(up, [0.0, 0.25, 0.75, 1.0]);
}
