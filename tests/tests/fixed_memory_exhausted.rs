//! When the fixed arena cannot hold what a frame or a warm-up needs, the call fails with a
//! clear error — nothing falls back silently — the engine's state is untouched, and a
//! warmed-up engine keeps working whatever other threads do to the arena. The arena is
//! filled on purpose by a "hog" on the test thread (in a fixed scope).

use dfinenet_runtime::memory::{self, FixedMemory, FixedScope};
use dfinenet_runtime::{DepthOut, Engine, EngineConfig, EngineError, Frame, FrameResult};
use dfinenet_test_support::{fixture_config, Reference};

#[global_allocator]
static ALLOC: FixedMemory = FixedMemory::system();

const BUDGET: usize = 4 << 20;

fn config(warmup_frames: u32) -> EngineConfig {
    let mut config = fixture_config();
    config.memory_budget_bytes = Some(BUDGET);
    config.warmup_frames = warmup_frames;
    config
}

/// Allocates from the arena until it overflows at every block size: the arena is then
/// fully carved and the hog's lane holds everything that was not carved before.
fn fill_the_arena(hog: &mut Vec<Box<[u8]>>) {
    let _scope = FixedScope::enter();
    for size in [1 << 20, 1 << 16, 1 << 12, 1 << 8, 16] {
        loop {
            let before = memory::overflow_count();
            hog.push(vec![1u8; size].into_boxed_slice());
            if memory::overflow_count() > before {
                break;
            }
        }
    }
}

fn main() {
    let reference = Reference::load();
    let frame = |k: u64| Frame { timestamp_us: 1_000_000 + 33_333 * k, ..reference.frame((k % 2) as usize) };
    let mut depth = vec![0.0f32; (reference.width * reference.height) as usize];
    let mut run = |engine: &mut Engine, k: u64| -> Result<FrameResult, EngineError> {
        engine.process(&frame(k), &mut DepthOut { model_res: &mut depth, sensor_res: None })
    };
    let mut hog: Vec<Box<[u8]>> = Vec::with_capacity(1 << 20);

    let mut warmed = Engine::new(config(3)).unwrap();
    assert_eq!(warmed.memory_stats().reserved_bytes, BUDGET);
    run(&mut warmed, 0).unwrap();
    fill_the_arena(&mut hog);
    println!("arena filled: {:?}", memory::stats());

    // A warmed-up engine does not notice: its blocks are on its own lanes.
    let r = run(&mut warmed, 1).unwrap();
    assert_eq!(r.seq, 2);

    // An engine that skipped warm-up fails its frame, clearly, and stays as it was.
    let mut cold = Engine::new(config(0)).unwrap();
    for _ in 0..2 {
        match run(&mut cold, 0) {
            Err(e @ EngineError::FixedMemoryExhausted { during: "a frame", reserved_bytes: BUDGET, .. }) => {
                println!("frame in a full arena: {e}");
            }
            other => panic!("expected FixedMemoryExhausted during a frame, got {other:?}"),
        }
        assert_eq!(cold.frames_processed(), 0, "a failed frame changed the engine's state");
    }

    // A new engine cannot warm up in the full arena, nor ask for a larger one.
    match Engine::new(config(3)) {
        Err(e @ EngineError::FixedMemoryExhausted { during: "warm-up", .. }) => {
            println!("warm-up in a full arena: {e}")
        }
        other => panic!("expected FixedMemoryExhausted during warm-up, got {other:?}"),
    }
    match Engine::new(fixture_config()) {
        Err(EngineError::FixedMemory(e)) => println!("larger budget than reserved: {e}"),
        other => panic!("expected AlreadyReserved, got {other:?}"),
    }

    // The warmed-up engine still gives the right answers.
    run(&mut warmed, 2).unwrap();
    let r1 = run(&mut warmed, 3).unwrap();
    let pose_diff =
        r1.pose_vec6.iter().zip(&reference.expected_pose_frame1).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(pose_diff < reference.tolerance, "pose in the full arena differs from onnxruntime by {pose_diff}");
    assert_eq!(r1.seq, 4);
    drop(cold);
    drop(warmed);
    drop(hog);
    println!("fixed_memory_exhausted: ok");
}
