//! Fixed memory, proven for the in-process engine (design §8): after `Engine::new` (which
//! reserves the arena and runs the warm-up frames), 10 000 frames make **no** call into the
//! system allocator — tract's per-op tensors included — and the pool's high-water mark after
//! 1 000 frames is the same as after 10 000. The system allocator sits under `FixedMemory`
//! behind a counting allocator, so whatever the pool does not serve is counted.

use dfinenet_runtime::memory::{CountingAllocator, FixedMemory};
use dfinenet_runtime::{DepthOut, Frame};
use dfinenet_test_support::{fixture_engine, Reference};

#[global_allocator]
static ALLOC: FixedMemory<CountingAllocator> = FixedMemory::new(CountingAllocator::system());

const FRAMES: u64 = 10_000;

fn main() {
    let reference = Reference::load();
    // Frames alternate between the two reference images, 30 Hz timestamps.
    let frame = |k: u64| Frame { timestamp_us: 1_000_000 + 33_333 * k, ..reference.frame((k % 2) as usize) };
    let mut engine = fixture_engine();
    let mut depth = vec![0.0f32; (reference.width * reference.height) as usize];
    let after_init = engine.memory_stats();
    assert!(after_init.reserved_bytes > 0 && after_init.high_water_bytes > 0, "{after_init:?}");

    CountingAllocator::arm();
    let mut at_1000 = None;
    let mut last = None;
    for k in 0..FRAMES {
        let result = match engine.process(&frame(k), &mut DepthOut { model_res: &mut depth, sensor_res: None }) {
            Ok(r) => r,
            Err(e) => panic!("frame {k}: {e}"),
        };
        if k + 1 == 1_000 {
            at_1000 = Some(engine.memory_stats());
        }
        last = Some(result);
    }
    let counts = CountingAllocator::disarm();
    let at_end = engine.memory_stats();
    let at_1000 = at_1000.unwrap();
    println!("system allocator calls over {FRAMES} frames after warm-up: {counts:?}");
    println!("after init:        {after_init:?}");
    println!("after 1000 frames: {at_1000:?}");
    println!("after {FRAMES} frames: {at_end:?}");

    assert_eq!(counts.allocs, 0, "the frame path called the system allocator");
    assert_eq!(counts.frees, 0, "the frame path freed into the system allocator");
    assert_eq!(at_end.overflow_allocations, 0);
    assert_eq!(at_1000.high_water_bytes, at_end.high_water_bytes, "the pool kept growing after 1000 frames");
    assert_eq!(after_init.high_water_bytes, at_end.high_water_bytes, "the warm-up did not carve every block");
    assert!(
        at_end.pool_allocations > after_init.pool_allocations + FRAMES,
        "tract's tensors did not come from the pool"
    );

    // The answers are still right: the last frame (odd → reference frame 1) against onnxruntime.
    let last = last.unwrap();
    assert_eq!(last.seq, FRAMES);
    let diff = depth.iter().zip(&reference.frames[1].expected_depth_m).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(diff < reference.tolerance, "depth after {FRAMES} frames differs from onnxruntime by {diff}");
    println!("fixed_memory_engine: ok");
}
