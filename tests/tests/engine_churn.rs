//! Engines can be rebuilt for ever (a camera reconfiguration, the header's advice after
//! `DFN_STATUS_POISONED`): 1 000 cycles of build → process frames → free in one process, with
//! the fixed arena's high-water mark the same after the last cycle as after the second, no
//! overflow, and no system-allocator call on any engine's frame path. Before engines
//! gave their workers' lanes back, each cycle left its warm-up's blocks carved for ever and
//! the fifth engine failed its warm-up with "fixed memory exhausted".
//! Also: a larger budget after the first reservation is refused with what to do instead.
//!
//! The same with two depth threads (docs/design.md §3), where the engines take turns with one
//! depth pool: a dropped engine leaves its pool idle for the next (runtime/src/depth_pool.rs).
//! When every engine started a pool of its own, crossbeam-epoch's records of the ended threads
//! (freed some engines later) kept a timing-dependent share of the arena: the mark rose during
//! the first engines and, on a busy machine, again after the hundredth.

use dfinenet_runtime::memory::{CountingAllocator, FixedMemory, MemoryError, MemoryStats};
use dfinenet_runtime::{DepthOut, Engine, EngineConfig, EngineError, Frame};
use dfinenet_test_support::{fixture_config, Reference};

#[global_allocator]
static ALLOC: FixedMemory<CountingAllocator> = FixedMemory::new(CountingAllocator::system());

const CYCLES: u64 = 1_000;
const FRAMES_PER_ENGINE: u64 = 3;

const TWO_THREAD_CYCLES: u64 = 300;
/// With two depth threads, the mark is compared from this engine on (the first makes the pool).
const TWO_THREAD_SETTLED: u64 = 1;

/// `cycles` engines built, run and dropped; the pool's stats after engine `settled` and the
/// last, and the last engine's depth.
fn churn(
    reference: &Reference,
    depth_threads: usize,
    cycles: u64,
    settled: u64,
    ts: &mut u64,
) -> (MemoryStats, MemoryStats, Vec<f32>) {
    let mut depth = vec![0.0f32; (reference.width * reference.height) as usize];
    let mut after_settled = None;
    for cycle in 0..cycles {
        let config = EngineConfig { depth_threads, ..fixture_config() };
        let mut engine = Engine::new(config).unwrap_or_else(|e| panic!("cycle {cycle}: engine: {e}"));
        CountingAllocator::arm();
        for k in 0..FRAMES_PER_ENGINE {
            *ts += 33_333;
            let frame = Frame { timestamp_us: *ts, ..reference.frame((k % 2) as usize) };
            if let Err(e) = engine.process(&frame, &mut DepthOut { model_res: &mut depth, sensor_res: None }) {
                panic!("cycle {cycle}, frame {k}: {e}");
            }
        }
        let counts = CountingAllocator::disarm();
        assert_eq!((counts.allocs, counts.frees), (0, 0), "cycle {cycle}: the frame path used the system allocator");
        let stats = engine.memory_stats();
        assert_eq!(stats.overflow_allocations, 0, "cycle {cycle}: {stats:?}");
        if cycle + 1 == settled {
            after_settled = Some(stats);
        }
        if cycle == 0 || cycle + 1 == settled || cycle + 1 == cycles {
            println!("{depth_threads} depth thread(s), after cycle {}: {stats:?}", cycle + 1);
        }
        drop(engine);
    }
    (after_settled.unwrap(), dfinenet_runtime::memory::stats(), depth)
}

fn main() {
    let reference = Reference::load();
    let mut ts = 1_000_000u64;
    let (second, last, depth) = churn(&reference, 1, CYCLES, 2, &mut ts);
    assert_eq!(second.high_water_bytes, last.high_water_bytes, "the arena grew with engine churn");
    let diff = depth.iter().zip(&reference.frames[0].expected_depth_m).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(diff < reference.tolerance, "the last engine's depth differs from onnxruntime by {diff}");

    // A larger budget than the arena the first engine reserved: refused, and the message says
    // what to do.
    let mut larger = fixture_config();
    larger.memory_budget_bytes = Some(last.reserved_bytes * 2);
    match Engine::new(larger) {
        Err(EngineError::FixedMemory(e @ MemoryError::AlreadyReserved { .. })) => {
            let msg = e.to_string();
            assert!(msg.contains("first engine") && msg.contains("memory_budget_bytes"), "{msg}");
        }
        other => panic!("a larger budget after the first reservation: {other:?}"),
    }
    println!("engine_churn: ok ({CYCLES} engines, high-water {} bytes)", last.high_water_bytes);

    let (settled, last, _) = churn(&reference, 2, TWO_THREAD_CYCLES, TWO_THREAD_SETTLED, &mut ts);
    assert_eq!(
        settled.high_water_bytes, last.high_water_bytes,
        "two depth threads: the arena grew between engine {TWO_THREAD_SETTLED} and {TWO_THREAD_CYCLES}"
    );
    assert_eq!(last.overflow_allocations, 0);
    println!(
        "engine_churn: ok with two depth threads ({TWO_THREAD_CYCLES} engines, high-water {} bytes)",
        last.high_water_bytes
    );
}
