//! Long-lived worker threads that run one graph each, so that the depth and pose graphs
//! of a frame run concurrently on the two cores (design §3).
//!
//! A job is a `Box` made at init that travels to the worker and back over two bounded
//! crossbeam channels; moving a `Box` allocates nothing, and the channels' slots are
//! allocated when they are created. Threads are created in [`Worker::spawn`], pinned to a
//! core where the OS allows, and joined on drop — never one per frame.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam::channel::{bounded, Receiver, Sender};

use crate::error::{EngineError, GraphKind};

/// Work a worker can do on its own data.
pub(crate) trait Job: Send + 'static {
    fn run(&mut self) -> Result<(), EngineError>;
}

/// How a dispatched job ended.
struct Done<J> {
    job: Box<J>,
    result: Result<(), EngineError>,
    elapsed: Duration,
}

/// A worker thread and its one job. The job is either idle here (the engine fills its
/// inputs and reads its outputs) or away on the thread.
pub(crate) struct Worker<J: Job> {
    graph: GraphKind,
    idle: Option<Box<J>>,
    to_worker: Option<Sender<Box<J>>>,
    from_worker: Receiver<Done<J>>,
    thread: Option<JoinHandle<()>>,
}

impl<J: Job> Worker<J> {
    /// Starts the thread `dfn-<graph>`, pinned to `core` when given and available.
    pub fn spawn(graph: GraphKind, core: Option<core_affinity::CoreId>, job: Box<J>) -> Result<Self, EngineError> {
        let (to_worker, jobs) = bounded::<Box<J>>(1);
        let (done, from_worker) = bounded::<Done<J>>(1);
        let thread = std::thread::Builder::new()
            .name(format!("dfn-{graph}"))
            .spawn(move || {
                if let Some(core) = core {
                    if core_affinity::set_for_current(core) {
                        log::debug!("{graph} worker pinned to core {}", core.id);
                    } else {
                        log::warn!("{graph} worker: could not pin to core {}", core.id);
                    }
                }
                for mut job in jobs {
                    let start = Instant::now();
                    let result = match catch_unwind(AssertUnwindSafe(|| job.run())) {
                        Ok(r) => r,
                        Err(_) => Err(EngineError::WorkerPanicked { graph }),
                    };
                    if done.send(Done { job, result, elapsed: start.elapsed() }).is_err() {
                        break;
                    }
                }
            })
            .map_err(|source| EngineError::Spawn { graph, source })?;
        Ok(Self { graph, idle: Some(job), to_worker: Some(to_worker), from_worker, thread: Some(thread) })
    }

    /// The idle job, to fill inputs or read outputs. Fails only if the job was lost with
    /// its thread (a panic the worker could not catch).
    pub fn job_mut(&mut self) -> Result<&mut J, EngineError> {
        self.idle.as_deref_mut().ok_or(EngineError::WorkerPanicked { graph: self.graph })
    }

    /// Sends the idle job to the thread.
    pub fn start(&mut self) -> Result<(), EngineError> {
        let gone = EngineError::WorkerPanicked { graph: self.graph };
        let (Some(job), Some(tx)) = (self.idle.take(), self.to_worker.as_ref()) else {
            return Err(gone);
        };
        tx.send(job).map_err(|e| {
            self.idle = Some(e.into_inner());
            gone
        })
    }

    /// Waits for the started job; it is idle again afterwards. Returns its run time.
    pub fn finish(&mut self) -> Result<Duration, EngineError> {
        let done = self.from_worker.recv().map_err(|_| EngineError::WorkerPanicked { graph: self.graph })?;
        self.idle = Some(done.job);
        done.result.map(|()| done.elapsed)
    }
}

impl<J: Job> Drop for Worker<J> {
    fn drop(&mut self) {
        // Closing the job channel ends the worker's loop.
        self.to_worker = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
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
