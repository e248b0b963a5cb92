//! Our own frame-path code allocates nothing: preprocessing, the range check, resampling, the sample
//! pass-through with its depth edges from colour, pose math and TUM-line formatting run thousands of times under a counting
//! global allocator.
//! (tract's allocations inside the graph runs are measured by `benches`' `alloc_census`;
//! `fixed_memory_*` prove the whole frame path with them.) A plain program, no test
//! harness: the counter is process-wide.

use dfinenet_runtime::memory::CountingAllocator;
use dfinenet_runtime::pose::{isometry_from_vec6, write_tum_line, Trajectory};
use dfinenet_runtime::preprocess::{range_factor, resample_plane, rgb_to_normalised_chw, sparse_depth_to_input};
use dfinenet_runtime::sample_pass_through::SamplePassThrough;
use dfinenet_runtime::{RgbImage, SparseDepth};
use dfinenet_test_support::SyntheticFrame;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator::system();

fn main() {
    let frame = SyntheticFrame::new(640, 480, 3);
    let f = frame.frame(1);
    let (w, h) = (80, 60);
    let mut rgb = vec![0.0f32; 3 * w * h];
    let mut sparse = vec![0.0f32; w * h];
    let mut sensor = vec![0.0f32; 640 * 480];
    let mut trajectory = Trajectory::default();
    let mut line = heapless::String::<160>::new();
    // samples 1 % off a plane on every seventh pixel: the pass-through's filtering path; and a
    // nearer band whose colour differs, so the depth edges from colour act too
    let mut plane = vec![2.0f32; 640 * 480];
    let band = |i: usize| (300..340).contains(&(i % 640));
    let samples: Vec<f32> = (0..640 * 480)
        .map(|i| {
            if i % 7 != 0 {
                0.0
            } else if band(i) {
                1.5
            } else {
                2.02
            }
        })
        .collect();
    let samples = SparseDepth::packed_f32(&samples, 640, 480);
    let colours: Vec<u8> = (0..640 * 480).flat_map(|i| if band(i) { [200, 40, 40] } else { [60, 60, 60] }).collect();
    let colours = RgbImage::packed(&colours, 640, 480);
    let mut pass = SamplePassThrough::new();
    let (mut gain, mut colour_gain) = (0.0, 0.0);
    // a far street seen by a LiDAR beside the camera: samples on a surface 20 m away, one in
    // eight (hashed) from 60 m behind it (see-through), for the morphological fill beyond the range
    let street: Vec<f32> = (0..640 * 480)
        .map(|i: usize| match i % 5 {
            0 if (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 60 < 2 => 60.0,
            0 => 20.0,
            _ => 0.0,
        })
        .collect();
    let street = SparseDepth::packed_f32(&street, 640, 480);
    let mut far = vec![20.0f32; 640 * 480];
    let mut see_through_weight = 0.0;
    let mut factor = 1.0;

    CountingAllocator::arm();
    for k in 0..2_000 {
        rgb_to_normalised_chw(&f.rgb, w, h, &mut rgb);
        sparse_depth_to_input(&f.depth, w, h, 1.0 / 15.0, &mut sparse);
        // a limit far below the plane's depth: the histogram's walk to a factor below 1
        factor = range_factor(&sparse, 1e-3);
        if k % 100 == 0 {
            resample_plane(&sparse, w, h, &mut sensor, 640, 480);
            let stats = pass.apply(&mut plane, &samples, &colours);
            (gain, colour_gain) = (stats.gain, stats.colour_gain);
            see_through_weight = pass.apply_beyond_range(&mut far, &street, &colours, 1.0).see_through.weight;
        }
        let rel = isometry_from_vec6(&[0.01, 0.0, 0.02, 0.001, 0.002, 0.003]);
        let world = trajectory.push(&rel);
        line.clear();
        write_tum_line(&mut line, f64::from(k) / 30.0, &world).unwrap();
    }
    let counts = CountingAllocator::disarm();
    assert_eq!(counts, Default::default(), "the frame path allocated");
    assert!(sparse.iter().any(|&d| d > 0.0) && !line.is_empty());
    assert_eq!(gain, 1.0, "the pass-through must have filtered");
    assert!(factor < 1.0, "the range check must have found a far scene: {factor}");
    assert!(colour_gain > 0.0, "the depth edges from colour must have acted");
    assert!(see_through_weight > 0.0, "the morphological fill must have been blended in");
}
