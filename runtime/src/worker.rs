//! Long-lived worker threads that run one graph each, so that the depth and pose graphs
//! of a frame run concurrently on the two cores (design §3).
//!
//! A job is a `Box` made at init that travels to the worker and back through two one-value
//! [`Slot`]s (a mutex and a condition variable each, made at init); moving a `Box` allocates
//! nothing and neither does waiting. crossbeam's channels were used here first, but a blocking
//! `recv` allocates a waiter context the first time a thread blocks and a waiter list the
//! first time two parties wait: whether that happened during warm-up or thousands of frames
//! later depended on timing, which the fixed-memory proof caught. Threads are created in
//! [`Worker::spawn`], pinned to a core where the OS allows, and joined on drop — never one per
//! frame.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::error::{EngineError, GraphKind};
use crate::memory::{FixedScope, LaneLease};
use crate::thread_stats::{Snapshot, ThreadCounters};

/// A one-value handoff between two threads that can be closed. Waiting is a futex wait:
/// no allocation, ever.
struct Slot<T> {
    state: Mutex<SlotState<T>>,
    changed: Condvar,
}

struct SlotState<T> {
    value: Option<T>,
    closed: bool,
}

impl<T> Slot<T> {
    fn new() -> Self {
        Self { state: Mutex::new(SlotState { value: None, closed: false }), changed: Condvar::new() }
    }

    /// A panic while holding this lock cannot leave the state half-written (it is one
    /// assignment), so a poisoned lock is used as is.
    fn lock(&self) -> MutexGuard<'_, SlotState<T>> {
        self.state.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Puts `value` in the empty slot; gives it back if the slot is closed or full.
    fn put(&self, value: T) -> Result<(), T> {
        let mut state = self.lock();
        if state.closed || state.value.is_some() {
            return Err(value);
        }
        state.value = Some(value);
        drop(state);
        self.changed.notify_one();
        Ok(())
    }

    /// Waits for a value; `None` once the slot is closed and empty.
    fn take(&self) -> Option<T> {
        let mut state = self.lock();
        loop {
            if let Some(value) = state.value.take() {
                return Some(value);
            }
            if state.closed {
                return None;
            }
            state = self.changed.wait(state).unwrap_or_else(std::sync::PoisonError::into_inner);
        }
    }

    fn close(&self) {
        self.lock().closed = true;
        self.changed.notify_all();
    }
}

/// What the engine sends a worker: its job to run, or to drop on the worker's own thread
/// when the engine goes (so the blocks the job's graph state holds go back to the worker's
/// lane of the fixed pool, for the next engine's worker).
enum ToWorker<J> {
    Run(Box<J>),
    Retire(Box<J>),
}

/// The two slots between the engine and one worker.
struct Handoff<J> {
    to_worker: Slot<ToWorker<J>>,
    from_worker: Slot<Done<J>>,
}

/// Closes `from_worker` when the worker thread ends, however it ends, so the engine's wait
/// returns instead of hanging.
struct CloseOnExit<J>(Arc<Handoff<J>>);

impl<J> Drop for CloseOnExit<J> {
    fn drop(&mut self) {
        self.0.from_worker.close();
    }
}

/// Work a worker can do on its own data.
pub(crate) trait Job: Send + 'static {
    fn run(&mut self) -> Result<(), EngineError>;
}

/// How a dispatched job ended.
struct Done<J> {
    job: Box<J>,
    result: Result<(), EngineError>,
    elapsed: Duration,
    counters: ThreadCounters,
}

/// A worker thread and its one job. The job is either idle here (the engine fills its
/// inputs and reads its outputs) or away on the thread.
pub(crate) struct Worker<J: Job> {
    graph: GraphKind,
    idle: Option<Box<J>>,
    handoff: Arc<Handoff<J>>,
    thread: Option<JoinHandle<()>>,
    /// The pool one of whose threads runs the loop instead (the depth worker with both cores
    /// for the depth graph); kept until the loop has ended.
    pool: Option<Arc<rayon::ThreadPool>>,
    /// The thread's lane of the fixed pool; given back after the thread has ended (fields
    /// drop after `Drop::drop`, which joins it).
    _lane: Option<LaneLease>,
}

impl<J: Job> Worker<J> {
    /// Starts the thread `dfn-<graph>`, pinned to `core` when given and available; with a
    /// `lane` of the fixed pool its allocations (tract's tensors) come from the fixed arena. With
    /// `pool`, the loop runs on one of that pool's threads instead of a thread of its own
    /// (`depth_pool.rs`); those are in fixed memory on the pool's lane already, so `lane` is
    /// then none.
    pub fn spawn(
        graph: GraphKind,
        core: Option<core_affinity::CoreId>,
        lane: Option<LaneLease>,
        job: Box<J>,
        pool: Option<Arc<rayon::ThreadPool>>,
    ) -> Result<Self, EngineError> {
        let handoff = Arc::new(Handoff::<J> { to_worker: Slot::new(), from_worker: Slot::new() });
        let theirs = CloseOnExit(Arc::clone(&handoff));
        let lane_id = lane.as_ref().map(LaneLease::id);
        let body = move || {
            if let Some(core) = core {
                if core_affinity::set_for_current(core) {
                    log::debug!("{graph} worker pinned to core {}", core.id);
                } else {
                    log::warn!("{graph} worker: could not pin to core {}", core.id);
                }
            }
            let _fixed_memory = lane_id.map(FixedScope::enter_leased);
            let handoff = &theirs.0;
            while let Some(message) = handoff.to_worker.take() {
                let mut job = match message {
                    ToWorker::Run(job) => job,
                    ToWorker::Retire(job) => {
                        let _ = catch_unwind(AssertUnwindSafe(move || drop(job)));
                        break;
                    }
                };
                let start = Instant::now();
                let counters = Snapshot::now();
                let result = match catch_unwind(AssertUnwindSafe(|| job.run())) {
                    Ok(r) => r,
                    Err(_) => Err(EngineError::WorkerPanicked { graph }),
                };
                if handoff
                    .from_worker
                    .put(Done { job, result, elapsed: start.elapsed(), counters: counters.since() })
                    .is_err()
                {
                    break;
                }
            }
        };
        let thread = match &pool {
            Some(pool) => {
                pool.spawn(body);
                None
            }
            None => Some(
                std::thread::Builder::new()
                    .name(format!("dfn-{graph}"))
                    .spawn(body)
                    .map_err(|source| EngineError::Spawn { graph, source })?,
            ),
        };
        Ok(Self { graph, idle: Some(job), handoff, thread, pool, _lane: lane })
    }

    /// The idle job, to fill inputs or read outputs. Fails only if the job was lost with
    /// its thread (a panic the worker could not catch).
    pub fn job_mut(&mut self) -> Result<&mut J, EngineError> {
        self.idle.as_deref_mut().ok_or(EngineError::WorkerPanicked { graph: self.graph })
    }

    /// Sends the idle job to the thread.
    pub fn start(&mut self) -> Result<(), EngineError> {
        let gone = EngineError::WorkerPanicked { graph: self.graph };
        let Some(job) = self.idle.take() else {
            return Err(gone);
        };
        self.handoff.to_worker.put(ToWorker::Run(job)).map_err(|message| {
            let (ToWorker::Run(job) | ToWorker::Retire(job)) = message;
            self.idle = Some(job);
            gone
        })
    }

    /// Waits for the started job; it is idle again afterwards. Returns its run time and
    /// what happened to the worker thread meanwhile.
    pub fn finish(&mut self) -> Result<(Duration, ThreadCounters), EngineError> {
        let done = self.handoff.from_worker.take().ok_or(EngineError::WorkerPanicked { graph: self.graph })?;
        self.idle = Some(done.job);
        done.result.map(|()| (done.elapsed, done.counters))
    }
}

impl<J: Job> Drop for Worker<J> {
    fn drop(&mut self) {
        // The job is dropped on the worker's thread; closing the slot ends the loop either way
        // (a worker that already ended gives the job back, and it is dropped here).
        if let Some(job) = self.idle.take() {
            drop(self.handoff.to_worker.put(ToWorker::Retire(job)));
        }
        self.handoff.to_worker.close();
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        } else if self.pool.is_some() {
            // a pool's thread cannot be joined: the loop has ended once it closed this slot
            while self.handoff.from_worker.take().is_some() {}
        }
    }
}

/// The cores the two workers are pinned to: the first two the OS reports, if any.
pub(crate) fn worker_cores() -> [Option<core_affinity::CoreId>; 2] {
    let ids = core_affinity::get_core_ids().unwrap_or_default();
    let mut it = ids.into_iter();
    let first = it.next();
    let second = it.next().or(first);
    [first, second]
}
