//! Both cores for the depth graph (`EngineConfig::depth_threads`, docs/design.md §3): on the
//! shipped model, whose convolutions are large enough for tract to split, an engine with a
//! two-thread depth pool gives the single-thread engine's depth and pose, and its frames make
//! no call into the system allocator (design §8) — the pool's second thread included — and
//! carve at most a few blocks of the fixed arena after warm-up (tract's kernel scratch, whose
//! sizes in flight depend on which thread takes which tiles: `runtime/src/depth_pool.rs`).

use dfinenet_runtime::memory::{CountingAllocator, FixedMemory};
use dfinenet_runtime::{DepthOut, Engine, EngineConfig, Frame, ModelSource};
use dfinenet_test_support::{shipped_model_dir, Reference};

#[global_allocator]
static ALLOC: FixedMemory<CountingAllocator> = FixedMemory::new(CountingAllocator::system());

const FRAMES: u64 = 200;

/// What the arena's mark may rise after warm-up: a few kernel scratch blocks. Measured with a
/// busy loop on one of the two cores: one to three 5–14 KiB blocks (up to 31 KiB) in 200 or
/// 1 000 frames; on an idle machine none.
const SCRATCH_RISE_BYTES: usize = 64 << 10;

fn engine(depth_threads: usize) -> Engine {
    let dir = shipped_model_dir("dfinenet-rt");
    let mut config =
        EngineConfig::new(ModelSource::path(dir.join("depth.onnx")), ModelSource::path(dir.join("pose.onnx")));
    config.pin_workers = false;
    config.depth_threads = depth_threads;
    Engine::new(config).unwrap_or_else(|e| panic!("shipped model, {depth_threads} depth threads: {e}"))
}

fn main() {
    let reference = Reference::load_from(&shipped_model_dir("dfinenet-rt").join("reference"));
    let frame = |k: u64| Frame { timestamp_us: 1_000_000 + 33_333 * k, ..reference.frame((k % 2) as usize) };
    let n = (reference.width * reference.height) as usize;
    let (mut one, mut two) = (engine(1), engine(2));
    let (mut depth_one, mut depth_two) = (vec![0.0f32; n], vec![0.0f32; n]);

    let carved_before = two.memory_stats().high_water_bytes;
    CountingAllocator::arm();
    let mut worst = 0.0f32;
    for k in 0..FRAMES {
        let a = one.process(&frame(k), &mut DepthOut { model_res: &mut depth_one, sensor_res: None });
        let b = two.process(&frame(k), &mut DepthOut { model_res: &mut depth_two, sensor_res: None });
        let (a, b) = match (a, b) {
            (Ok(a), Ok(b)) => (a, b),
            (a, b) => panic!("frame {k}: one thread {:?}, two {:?}", a.err(), b.err()),
        };
        worst = depth_one.iter().zip(&depth_two).map(|(x, y)| (x - y).abs()).fold(worst, f32::max);
        let motion = (a.prev_from_current.inverse() * b.prev_from_current).translation.vector.norm();
        assert!(motion < 1e-6, "frame {k}: the poses differ by {motion} m");
    }
    let counts = CountingAllocator::disarm();
    println!(
        "system allocator calls over {FRAMES} frames of each engine: {counts:?}; largest depth difference {worst} m"
    );
    assert_eq!(counts.allocs, 0, "the frame path called the system allocator");
    assert_eq!(counts.frees, 0, "the frame path freed into the system allocator");
    assert!(worst <= 1e-5, "two depth threads changed the depth by {worst} m");
    let after = two.memory_stats();
    assert_eq!(after.overflow_allocations, 0);
    // the pool's second thread computes its share of every product from the first frame on:
    // its kernels' scratch was made at warm-up, so frames carve a few blocks at most
    let rise = after.high_water_bytes - carved_before;
    println!("arena mark after warm-up {carved_before} bytes, rise over {FRAMES} frames {rise} bytes");
    assert!(rise <= SCRATCH_RISE_BYTES, "the arena grew by {rise} bytes after warm-up");
    println!("depth_threads: ok");
}
