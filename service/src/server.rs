//! The service loop: wait on the frames listener, run the engine on each received sample in
//! place, write depth + poses + status + timings into a loaned result sample, publish, notify.
//!
//! Real time (design §8): everything is created in [`Server::new`] — engine, ports, the
//! result pool (pre-faulted: every page mapped), one warm-up loan — and [`Server::serve`] runs
//! inside a [`FixedScope`], so what iceoryx2 still allocates per loan comes from the fixed
//! arena; `fixed_memory_service` proves no call reaches the system allocator over 10 000
//! frames. A new client's frame pool is mapped in on its first frame.

use std::mem::MaybeUninit;
use std::time::Duration;

use dfinenet_ffi::{c_frame_result, status_of, DFN_STATUS_OUT_OF_FIXED_MEMORY};
use dfinenet_runtime::memory::{self, FixedScope, MemoryStats};
use dfinenet_runtime::{DepthOut, Engine, EngineConfig, EngineError, ModelSource};
use dfinenet_transport::clock::monotonic_us;
use dfinenet_transport::iceoryx2::port::listener::{Listener, ListenerWaitError};
use dfinenet_transport::iceoryx2::port::notifier::Notifier;
use dfinenet_transport::iceoryx2::port::publisher::Publisher;
use dfinenet_transport::iceoryx2::port::subscriber::Subscriber;
use dfinenet_transport::iceoryx2::port::update_connections::UpdateConnections;
use dfinenet_transport::iceoryx2::prelude::*;
use dfinenet_transport::iceoryx2::sample::Sample;
use dfinenet_transport::prefault::{map_in_own_pool, populate_mapping_of};
use dfinenet_transport::protocol::{
    dfn_frame_result, dfn_shm_frame_header, dfn_shm_result_header, write_error, DFN_SHM_ERROR_LEN,
    DFN_SHM_PROTOCOL_VERSION,
};
use dfinenet_transport::services::{
    node, port_error, Capacity, Ipc, ServiceError, Services, EVENT_SUBSCRIBER_JOINED, FRAME_BUFFER,
};

use crate::config::ServiceConfig;
use crate::frame_view::{frame_in, Limits};

/// Why the service could not start, or a frame could not be answered at all.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// The engine could not be built (model, fixed memory, threads).
    #[error("engine: {0}")]
    Engine(#[from] EngineError),
    /// A service or port could not be created or opened.
    #[error("{0}")]
    Service(#[from] ServiceError),
    /// A panic inside the engine poisoned it: every later frame would fail.
    #[error("the engine is poisoned by a panic; restart the service")]
    EnginePoisoned,
    /// iceoryx2 refused a wait, receive, loan or send.
    #[error("transport: {0} failed (iceoryx2's message is in the log)")]
    Transport(&'static str),
}

fn transport<E: core::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> ServerError {
    move |e| {
        log::error!("{what}: {e:?}");
        ServerError::Transport(what)
    }
}

/// Counters since start (no allocation to keep them).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServiceStats {
    /// Frames answered with status OK.
    pub frames_ok: u64,
    /// Frames answered with an error status.
    pub frames_refused: u64,
    /// Results whose publish → result time exceeded the latency budget.
    pub over_budget: u64,
    /// Sum of publish → result times, µs (for the mean).
    pub latency_sum_us: u64,
    /// Largest publish → result time, µs.
    pub latency_max_us: u64,
}

/// The running service: engine, ports and counters. Not `Send` (iceoryx2 ports).
pub struct Server {
    engine: Engine,
    fixed_memory: bool,
    limits: Limits,
    budget_us: u64,
    depth_size: (u32, u32),
    last_client: Option<u64>,
    /// Clients whose frame pools are mapped in (the oldest forgotten beyond 16).
    mapped_clients: heapless::Vec<u64, 16>,
    last_refusal_log_us: u64,
    stats: ServiceStats,
    // Ports before services before node: the drop order iceoryx2 expects.
    frames: Subscriber<Ipc, [u8], dfn_shm_frame_header>,
    frames_listener: Listener<Ipc>,
    results: Publisher<Ipc, [f32], dfn_shm_result_header>,
    results_notifier: Notifier<Ipc>,
    _services: Services,
    node: Node<Ipc>,
}

impl std::fmt::Debug for Server {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Server").field("engine", &self.engine).field("stats", &self.stats).finish_non_exhaustive()
    }
}

impl Server {
    /// Builds the engine on `models` (depth, pose), then creates or opens the services and this
    /// side's ports, and warms the result path once.
    ///
    /// # Errors
    /// [`ServerError::Engine`], [`ServerError::Service`], [`ServerError::Transport`].
    pub fn new(config: &ServiceConfig, models: (ModelSource, ModelSource)) -> Result<Self, ServerError> {
        let mut engine_config = EngineConfig::new(models.0, models.1);
        engine_config.pin_workers = config.pin_workers;
        engine_config.require_valid_depth = config.require_valid_depth;
        engine_config.max_frame_gap_us = (config.max_frame_gap_ms > 0).then_some(config.max_frame_gap_ms * 1_000);
        engine_config.memory_budget_bytes = (config.memory_budget_mib > 0).then_some(config.memory_budget_mib << 20);
        let fixed_memory = engine_config.memory_budget_bytes.is_some();
        let engine = Engine::new(engine_config)?;
        let depth_size = engine.depth_size();

        let name = config.service_name.as_str();
        let node = node("dfinenet-service")?;
        let capacity =
            Capacity { max_clients: config.max_clients, max_result_subscribers: config.max_result_subscribers };
        let services = Services::open_or_create(&node, name, capacity)?;
        let frames = services
            .frames
            .subscriber_builder()
            .buffer_size(FRAME_BUFFER)
            .create()
            .map_err(port_error("create frames subscriber", name))?;
        let frames_listener =
            services.frames_event.listener_builder().create().map_err(port_error("create frames listener", name))?;
        let results = services
            .results
            .publisher_builder()
            .initial_max_slice_len(depth_size.0 as usize * depth_size.1 as usize)
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(1)
            .create()
            .map_err(port_error("create results publisher", name))?;
        let results_notifier =
            services.results_event.notifier_builder().create().map_err(port_error("create results notifier", name))?;
        let server = Self {
            engine,
            fixed_memory,
            limits: Limits { max_width: config.max_width, max_height: config.max_height },
            budget_us: (config.latency_budget_ms * 1_000.0) as u64,
            depth_size,
            last_client: None,
            mapped_clients: heapless::Vec::new(),
            last_refusal_log_us: 0,
            stats: ServiceStats::default(),
            frames,
            frames_listener,
            results,
            results_notifier,
            _services: services,
            node,
        };
        // A loan returned unsent: iceoryx2's per-port lazy state exists before the first frame,
        // and through it the result pool's pages are mapped in now rather than on first use.
        {
            let _scope = server.fixed_memory.then(FixedScope::enter);
            let mut loan = server.results.loan_slice_uninit(server.depth_len()).map_err(transport("warm-up loan"))?;
            map_in_own_pool("result pool", loan.payload_mut().as_ptr().cast::<u8>());
        }
        Ok(server)
    }

    fn depth_len(&self) -> usize {
        self.depth_size.0 as usize * self.depth_size.1 as usize
    }

    /// Waits up to `timeout` for a frame event, then answers every frame waiting (one per
    /// client at most: the latest wins). Returns how many were answered.
    ///
    /// # Errors
    /// [`ServerError::Transport`] when iceoryx2 refuses a wait, receive, loan or send; the
    /// server stays usable.
    pub fn serve(&mut self, timeout: Duration) -> Result<u32, ServerError> {
        let _scope = self.fixed_memory.then(FixedScope::enter);
        let mut subscriber_joined = false;
        match self.frames_listener.timed_wait(|e| subscriber_joined |= e.id == EVENT_SUBSCRIBER_JOINED, timeout) {
            Ok(_) => {}
            // SIGINT/SIGTERM woke the wait: not a failure; the caller checks for termination.
            Err(ListenerWaitError::InterruptSignal) => return Ok(0),
            Err(e) => return Err(transport("wait for a frame")(e)),
        }
        let mut answered = 0;
        while let Some(sample) = self.frames.receive().map_err(transport("receive a frame"))? {
            self.answer(&sample)?;
            answered += 1;
        }
        if subscriber_joined {
            // Hand the history (the last result) to the newcomer and wake it.
            self.results.update_connections().map_err(transport("update result connections"))?;
            self.results_notifier.notify().map_err(transport("notify result subscribers"))?;
        }
        Ok(answered)
    }

    /// Runs the engine on one frame sample in place and publishes its result.
    fn answer(&mut self, sample: &Sample<Ipc, [u8], dfn_shm_frame_header>) -> Result<(), ServerError> {
        let received_us = monotonic_us();
        let overflows_before = memory::overflow_count();
        let h = *sample.user_header();
        let mut out = self.results.loan_slice_uninit(self.depth_len()).map_err(transport("loan a result"))?;
        let mut header = dfn_shm_result_header {
            protocol_version: DFN_SHM_PROTOCOL_VERSION,
            status: 0,
            client_id: h.client_id,
            frame_seq: h.seq,
            timestamp_us: h.timestamp_us,
            frame_published_us: h.published_us,
            frame_received_us: received_us,
            result_published_us: 0,
            depth_width: self.depth_size.0,
            depth_height: self.depth_size.1,
            result: dfn_frame_result::EMPTY,
            error: [0; DFN_SHM_ERROR_LEN],
        };
        {
            let payload: &mut [MaybeUninit<f32>] = out.payload_mut();
            // SAFETY: the result pool is a new POSIX shared-memory object, which the kernel
            // zero-fills, and this publisher only ever writes f32 into it, so every element is
            // an initialised f32; MaybeUninit<f32> has f32's layout.
            let depth = unsafe { &mut *(payload as *mut [MaybeUninit<f32>] as *mut [f32]) };
            match frame_in(&h, sample.payload(), self.limits) {
                Err((status, why)) => {
                    header.status = status;
                    write_error(&mut header.error, format_args!("{why}"));
                }
                Ok(frame) => {
                    if self.last_client != Some(h.client_id) {
                        // Another camera stream: no pose across the switch, its own clock.
                        self.engine.begin_new_stream();
                        self.last_client = Some(h.client_id);
                        self.map_in_new_client(h.client_id, sample.payload().as_ptr());
                    }
                    match self.engine.process(&frame, &mut DepthOut { model_res: depth, sensor_res: None }) {
                        Ok(r) => header.result = c_frame_result(&r),
                        Err(e) => {
                            header.status = status_of(&e);
                            write_error(&mut header.error, format_args!("{e}"));
                        }
                    }
                }
            }
            // The engine fails its own frame when the arena overflows; iceoryx2's loan above
            // allocates too, outside the engine: nothing may fall back silently (design §8).
            if self.fixed_memory && header.status == 0 && memory::overflow_count() > overflows_before {
                header.status = DFN_STATUS_OUT_OF_FIXED_MEMORY;
                write_error(&mut header.error, format_args!("the fixed-memory arena is full; raise memory_budget_mib"));
            }
            if header.status != 0 {
                depth.fill(0.0);
            }
        }
        header.result_published_us = monotonic_us();
        *out.user_header_mut() = header;
        // SAFETY: every element was written above (by the engine or by fill).
        let out = unsafe { out.assume_init() };
        out.send().map_err(transport("send a result"))?;
        self.results_notifier.notify().map_err(transport("notify result subscribers"))?;
        self.count(&header);
        Ok(())
    }

    /// Maps in the frame pool of a client seen for the first time (its first frame pays one
    /// `/proc/self/maps` read and an madvise; later frames find every page mapped).
    fn map_in_new_client(&mut self, client_id: u64, payload: *const u8) {
        if self.mapped_clients.contains(&client_id) {
            return;
        }
        if self.mapped_clients.is_full() {
            self.mapped_clients.remove(0);
        }
        let _ = self.mapped_clients.push(client_id);
        if let Err(e) = populate_mapping_of(payload, false) {
            log::debug!("frame pool of client {client_id:#x} not pre-faulted: {e}");
        }
    }

    fn count(&mut self, header: &dfn_shm_result_header) {
        let latency_us = header.result_published_us.saturating_sub(header.frame_published_us);
        if header.status == 0 {
            self.stats.frames_ok += 1;
        } else {
            self.stats.frames_refused += 1;
            // One line per second at most: a misbehaving client must not flood the log.
            if header.result_published_us.saturating_sub(self.last_refusal_log_us) > 1_000_000 {
                self.last_refusal_log_us = header.result_published_us;
                log::warn!(
                    "frame {} of client {:#x} refused ({}): {}",
                    header.frame_seq,
                    header.client_id,
                    header.status,
                    dfinenet_transport::protocol::error_text(&header.error)
                );
            }
        }
        if latency_us > self.budget_us {
            self.stats.over_budget += 1;
        }
        self.stats.latency_sum_us += latency_us;
        self.stats.latency_max_us = self.stats.latency_max_us.max(latency_us);
    }

    /// Whether SIGTERM or SIGINT arrived (iceoryx2's handler records them; checking is how a
    /// loop honours them — otherwise they are swallowed).
    pub fn termination_requested(&self) -> bool {
        self.node.wait(Duration::ZERO).is_err()
    }

    /// Removes what dead peers (a client killed with -9) left in shared memory. Not on the
    /// frame path: allocates; [`Server::run`] calls it at most once a second.
    pub fn clean_up_dead_peers(&self) {
        let _ = self.node.try_cleanup_dead_nodes();
    }

    /// Serves until SIGTERM/SIGINT, waking at least every 100 ms to check for it; logs
    /// statistics every `stats_interval` (none when zero).
    ///
    /// # Errors
    /// [`ServerError::EnginePoisoned`]: a panic in the engine left it unusable; the process
    /// should exit non-zero so that its supervisor restarts it (every later frame would fail).
    pub fn run(&mut self, stats_interval: Duration) -> Result<(), ServerError> {
        let tick = Duration::from_millis(100);
        let mut last_housekeeping = monotonic_us();
        let mut last_stats = last_housekeeping;
        let stats_us = u64::try_from(stats_interval.as_micros()).unwrap_or(u64::MAX);
        while !self.termination_requested() {
            let answered = self.serve(tick).unwrap_or_else(|e| {
                log::error!("{e}; going on");
                std::thread::sleep(tick);
                0
            });
            if self.engine.is_poisoned() {
                return Err(ServerError::EnginePoisoned);
            }
            // Subscribers that did not announce themselves get the history (the last result)
            // on an idle tick too; sending a result updates the connections by itself.
            if answered == 0 {
                if let Err(e) = self.results.update_connections() {
                    log::debug!("results: update_connections: {e:?}");
                }
            }
            let now = monotonic_us();
            if now - last_housekeeping > 1_000_000 {
                last_housekeeping = now;
                self.clean_up_dead_peers();
            }
            if stats_us > 0 && now - last_stats > stats_us {
                last_stats = now;
                self.log_stats();
            }
        }
        Ok(())
    }

    /// One log line: counters, latency, fixed-memory footprint.
    pub fn log_stats(&self) {
        let s = &self.stats;
        let served = s.frames_ok + s.frames_refused;
        let m = self.memory_stats();
        log::info!(
            "served {served} frames ({} ok, {} refused); publish→result mean {:.2} ms, max {:.2} ms, {} over budget; \
             fixed memory {:.2} MiB high-water of {} MiB reserved, {} overflows",
            s.frames_ok,
            s.frames_refused,
            s.latency_sum_us as f64 / served.max(1) as f64 / 1e3,
            s.latency_max_us as f64 / 1e3,
            s.over_budget,
            m.high_water_bytes as f64 / (1 << 20) as f64,
            m.reserved_bytes >> 20,
            m.overflow_allocations
        );
    }

    /// Counters since start.
    pub fn stats(&self) -> ServiceStats {
        self.stats
    }

    /// The fixed-memory footprint (reserved, high-water, overflows).
    pub fn memory_stats(&self) -> MemoryStats {
        memory::stats()
    }

    /// The engine (model sizes, metadata, trajectory).
    pub fn engine(&self) -> &Engine {
        &self.engine
    }
}
