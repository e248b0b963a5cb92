//! Both cores for the depth graph (docs/design.md §3, "Both cores for the depth graph"):
//! tract splits its matrix products over a rayon pool, and the depth worker is one of that
//! pool's threads.
//!
//! Why inside the pool: a product dispatched from a thread outside it is injected through
//! rayon's shared queue, which allocates a block every few dozen jobs — a system-allocator
//! call on the frame path (design §8). From one of the pool's own threads, tract's `install`
//! runs inline and the split goes through that thread's deque, which rayon sizes at start-up.
//! The pool's other threads are pinned to the pose worker's core: they take their share of a
//! product whenever that core is free of the pose graph and the pose refinement.

use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use rayon::{ThreadPool, ThreadPoolBuilder};
use tract_linalg::multithread::Executor;

use crate::error::{EngineError, GraphKind};
use crate::memory::{FixedScope, LaneLease};

/// The pool the depth worker runs in, and the fixed-memory lanes of its threads.
pub(crate) struct DepthPool {
    pool: Option<Arc<ThreadPool>>,
    threads: usize,
    /// How many of the pool's threads have ended, for [`Drop`] to wait on.
    exited: Arc<(Mutex<usize>, Condvar)>,
    /// One per pool thread, released when the engine is dropped.
    _lanes: Vec<LaneLease>,
}

impl DepthPool {
    /// A pool of `threads` (≥ 2) threads, each pinned to `helper_core` until the depth worker
    /// takes one of them (and pins it to its own core), each in fixed memory when asked.
    pub fn new(
        threads: usize,
        helper_core: Option<core_affinity::CoreId>,
        fixed_memory: bool,
    ) -> Result<Self, EngineError> {
        let lanes: Vec<LaneLease> =
            if fixed_memory { (0..threads).map(|_| LaneLease::acquire()).collect() } else { Vec::new() };
        let lane_ids: Vec<_> = lanes.iter().map(LaneLease::id).collect();
        let exited = Arc::new((Mutex::new(0usize), Condvar::new()));
        let on_exit = Arc::clone(&exited);
        let pool = ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("dfn-depth-{i}"))
            .start_handler(move |i| {
                if let Some(core) = helper_core {
                    if !core_affinity::set_for_current(core) {
                        log::warn!("depth pool thread {i}: could not pin to core {}", core.id);
                    }
                }
                if let Some(&lane) = lane_ids.get(i) {
                    // for the thread's whole life: its share of tract's products, and the
                    // per-thread buffers tract keeps for them, come from the arena
                    std::mem::forget(FixedScope::enter_leased(lane));
                }
            })
            .exit_handler(move |_| {
                let (count, ended) = &*on_exit;
                *count.lock().unwrap_or_else(std::sync::PoisonError::into_inner) += 1;
                ended.notify_all();
            })
            .build()
            .map_err(|e| EngineError::Spawn {
                graph: GraphKind::Depth,
                source: std::io::Error::other(e.to_string()),
            })?;
        // Only the matrix products are split: tract would also split element-wise ops over
        // the pool, and on these maps (≤ 0.5 M values) that made each of them slower
        // (`op_profile --threads 2`, docs/latency.md). The setting is tract's, process-wide;
        // single-thread executors never split anything.
        tract_linalg::multithread::set_threading_element_threshold(usize::MAX);
        Ok(Self { pool: Some(Arc::new(pool)), threads, exited, _lanes: lanes })
    }

    /// The pool, for the depth worker to run in.
    pub fn pool(&self) -> Option<Arc<ThreadPool>> {
        self.pool.clone()
    }

    /// What tract runs its products on, inside [`tract_linalg::multithread::multithread_tract_scope`].
    pub fn executor(&self) -> Option<Executor> {
        self.pool.clone().map(Executor::MultiThread)
    }
}

impl Drop for DepthPool {
    /// Waits (at most a second) for the pool's threads to end before their lanes are given
    /// back: when an engine's drop returns, no thread of it still runs or holds blocks.
    fn drop(&mut self) {
        drop(self.pool.take()); // the last reference: rayon tells the threads to end
        let (count, ended) = &*self.exited;
        let guard = count.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let waited = ended.wait_timeout_while(guard, Duration::from_secs(1), |n| *n < self.threads);
        if waited.map_or(true, |(_, timeout)| timeout.timed_out()) {
            log::warn!("depth pool: its threads did not end within a second");
        }
    }
}
