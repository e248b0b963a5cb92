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
//!
//! Why one lane for the whole pool (docs/fixed-memory.md): a freed block joins the freeing
//! thread's lane, and the pool's threads free each other's blocks. With a lane per thread,
//! rebuilt engines left blocks on lanes that never asked for them again.
//!
//! Why a dropped engine's pool is kept for the next one: rayon's deques reclaim memory through
//! crossbeam-epoch, which keeps a record for every thread that ever used them and frees it some
//! time after the thread ended, from whichever thread collects next. New threads for every
//! engine therefore left a backlog of those records in the arena whose size depended on timing
//! (the churn test's mark rose by 12 KiB more on a busy machine). The process keeps one idle
//! pool, its threads asleep, and the next engine that asks for the same pool takes it: engine
//! churn then starts no thread at all.
//!
//! Why the helpers run the graph once at warm-up ([`warm_other_threads`]): each thread keeps
//! a scratch buffer for tract's product kernels, made for the products it has computed a tile
//! of. A helper that first meets the largest one thousands of frames in would carve a block
//! on the frame path; one full run of the graph on each helper makes its buffer for every
//! product before the first frame. On a kept pool too: the next engine's graph may have
//! larger products than the last one's.
//!
//! What that run cannot make exact (docs/fixed-memory.md, "The depth pool's threads"): the
//! buffer is replaced, not only grown — a product that needs a stricter alignment (tract
//! aligns some to 128 bytes, others to 8) or more room gets one of exactly its own size — so
//! each pool thread frees and takes a buffer a few times a frame, partly through tract's own
//! per-thread block cache, and which sizes the two threads hold at the same moment depends on
//! which tiles each takes. On a loaded machine a two-thread engine's arena mark rose by one to
//! three 5–14 KiB blocks after warm-up, once, over 200 or 1 000 frames; never a system
//! allocator call (`tests/tests/depth_threads.rs` bounds the rise).

use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::Duration;

use rayon::{ThreadPool, ThreadPoolBuilder};
use tract_linalg::multithread::Executor;

use crate::error::{EngineError, GraphKind};
use crate::memory::{FixedScope, LaneLease};

/// What a pool is built for; a kept pool serves only an engine that asks for the same.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Shape {
    threads: usize,
    helper_core: Option<core_affinity::CoreId>,
    fixed_memory: bool,
}

/// The threads of a pool and the fixed-memory lane they all share.
struct PoolThreads {
    shape: Shape,
    pool: Arc<ThreadPool>,
    /// How many of the pool's threads have ended, for [`PoolThreads::shut_down`] to wait on.
    exited: Arc<(Mutex<usize>, Condvar)>,
    /// The lane every thread of the pool allocates on; released once they have ended.
    _lane: Option<LaneLease>,
}

/// The pool of the last engine dropped, idle, for the next engine of the same shape.
static KEPT: Mutex<Option<PoolThreads>> = Mutex::new(None);

/// The pool the depth worker runs in.
pub(crate) struct DepthPool {
    threads: Option<PoolThreads>,
}

impl DepthPool {
    /// A pool of `threads` (≥ 2) threads, each pinned to `helper_core` until the depth worker
    /// takes one of them (and pins it to its own core), all in fixed memory on one lane of
    /// their own when asked: the pool a dropped engine left, if it has this shape, else new.
    pub fn new(
        threads: usize,
        helper_core: Option<core_affinity::CoreId>,
        fixed_memory: bool,
    ) -> Result<Self, EngineError> {
        let shape = Shape { threads, helper_core, fixed_memory };
        let kept = KEPT.lock().unwrap_or_else(PoisonError::into_inner).take();
        let pool = match kept {
            Some(kept) if kept.shape == shape => {
                // the depth worker pinned one of them to its own core: all back to the helpers'
                if let Some(core) = helper_core {
                    kept.pool.broadcast(|_| core_affinity::set_for_current(core));
                }
                kept
            }
            other => {
                if let Some(other) = other {
                    other.shut_down();
                }
                PoolThreads::spawn(shape)?
            }
        };
        Ok(Self { threads: Some(pool) })
    }

    /// How many threads the pool has.
    pub fn threads(&self) -> usize {
        self.threads.as_ref().map_or(0, |t| t.shape.threads)
    }

    /// The pool, for the depth worker to run in.
    pub fn pool(&self) -> Option<Arc<ThreadPool>> {
        self.threads.as_ref().map(|t| Arc::clone(&t.pool))
    }

    /// What tract runs its products on, inside [`tract_linalg::multithread::multithread_tract_scope`].
    pub fn executor(&self) -> Option<Executor> {
        self.pool().map(Executor::MultiThread)
    }
}

impl Drop for DepthPool {
    /// Keeps the pool for the next engine (the depth worker's loop has ended: the pool is
    /// idle); a pool kept before is ended instead.
    fn drop(&mut self) {
        let Some(threads) = self.threads.take() else { return };
        let previous = KEPT.lock().unwrap_or_else(PoisonError::into_inner).replace(threads);
        if let Some(previous) = previous {
            previous.shut_down();
        }
    }
}

impl PoolThreads {
    fn spawn(shape: Shape) -> Result<Self, EngineError> {
        let lane = shape.fixed_memory.then(LaneLease::acquire);
        let lane_id = lane.as_ref().map(LaneLease::id);
        let exited = Arc::new((Mutex::new(0usize), Condvar::new()));
        let on_exit = Arc::clone(&exited);
        let helper_core = shape.helper_core;
        let pool = ThreadPoolBuilder::new()
            .num_threads(shape.threads)
            .thread_name(|i| format!("dfn-depth-{i}"))
            .start_handler(move |i| {
                if let Some(core) = helper_core {
                    if !core_affinity::set_for_current(core) {
                        log::warn!("depth pool thread {i}: could not pin to core {}", core.id);
                    }
                }
                if let Some(lane) = lane_id {
                    // for the thread's whole life: its share of tract's products, and the
                    // per-thread buffers tract keeps for them, come from the arena
                    std::mem::forget(FixedScope::enter_leased(lane));
                }
            })
            .exit_handler(move |_| {
                let (count, ended) = &*on_exit;
                *count.lock().unwrap_or_else(PoisonError::into_inner) += 1;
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
        Ok(Self { shape, pool: Arc::new(pool), exited, _lane: lane })
    }

    /// Ends the threads, waiting (at most a second) for them before their lane is given back.
    fn shut_down(self) {
        let Self { shape, pool, exited, _lane } = self;
        drop(pool); // the last reference: rayon tells the threads to end
        let (count, ended) = &*exited;
        let guard = count.lock().unwrap_or_else(PoisonError::into_inner);
        let waited = ended.wait_timeout_while(guard, Duration::from_secs(1), |n| *n < shape.threads);
        if waited.map_or(true, |(_, timeout)| timeout.timed_out()) {
            log::warn!("depth pool: its threads did not end within a second");
        }
    }
}

/// Runs `run` once on every thread of the current pool but this one, one thread at a time;
/// the first error is returned. Called by the depth worker (a pool thread) during warm-up.
pub(crate) fn warm_other_threads<R>(run: &mut R) -> Result<(), EngineError>
where
    R: FnMut() -> Result<(), EngineError> + Send,
{
    let this_thread = rayon::current_thread_index();
    let run = Mutex::new(run);
    let first_error = Mutex::new(Ok(()));
    rayon::broadcast(|ctx| {
        if Some(ctx.index()) == this_thread {
            return;
        }
        let mut run = run.lock().unwrap_or_else(PoisonError::into_inner);
        let result = run();
        let mut first = first_error.lock().unwrap_or_else(PoisonError::into_inner);
        if first.is_ok() {
            *first = result;
        }
    });
    first_error.into_inner().unwrap_or_else(PoisonError::into_inner)
}
