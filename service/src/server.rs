//! The service loop: wait on the frames listener, run the engine on each received sample in
//! place, write depth + poses + status + timings into a loaned result sample, publish, notify.
//!
//! The iceoryx2 side (ports, QoS, pre-faulting) is `dfinenet_transport::ServicePorts`; this
//! file keeps the loop, the engine and the counters.
//!
//! Real time (design §8): everything is created in [`Server::new`] — engine, ports, the
//! result pool (pre-faulted: every page mapped), one warm-up loan — and [`Server::serve`] runs
//! inside a [`FixedScope`], so what iceoryx2 still allocates per loan comes from the fixed
//! arena; `fixed_memory_service` proves no call reaches the system allocator over 10 000
//! frames. A new client's frame pool is mapped in on its first frame.

use std::time::Duration;

use dfinenet_abi::{
    dfn_frame_result, dfn_shm_result_header, error_text, write_error, DFN_SHM_ERROR_LEN, DFN_SHM_PROTOCOL_VERSION,
    DFN_STATUS_OUT_OF_FIXED_MEMORY,
};
use dfinenet_runtime::memory::{self, FixedScope, MemoryStats};
use dfinenet_runtime::{DepthOut, Engine, EngineConfig, EngineError, ModelSource};
use dfinenet_transport::clock::monotonic_us;
use dfinenet_transport::services::{Capacity, ServiceError, MAX_FRAMES_HELD};
use dfinenet_transport::{FrameSample, PortFailure, ServicePorts};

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
    #[error("{0}")]
    Transport(#[from] PortFailure),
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
    last_refusal_log_us: u64,
    stats: ServiceStats,
    /// Frames taken per [`Server::serve`] at most (one per client), so that a loaded service
    /// still returns to its loop (termination, clean-up of dead peers, statistics).
    frames_per_serve: usize,
    /// Per client, the number of the last answer it got: a batch is answered longest-waiting
    /// client first, so no client starves when the engine is slower than the cameras.
    last_answer: heapless::LinearMap<u64, u64, MAX_FRAMES_HELD>,
    answers: u64,
    /// The last `serve` stopped at that cap: frames may be waiting, so do not wait for an event.
    backlog: bool,
    ports: ServicePorts,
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
        engine_config.depth_threads = config.depth_threads.max(1);
        engine_config.require_valid_depth = config.require_valid_depth;
        engine_config.max_frame_gap_us = (config.max_frame_gap_ms > 0).then_some(config.max_frame_gap_ms * 1_000);
        engine_config.memory_budget_bytes = (config.memory_budget_mib > 0).then_some(config.memory_budget_mib << 20);
        let fixed_memory = engine_config.memory_budget_bytes.is_some();
        let engine = Engine::new(engine_config)?;
        let depth_size = engine.depth_size();

        let capacity =
            Capacity { max_clients: config.max_clients, max_result_subscribers: config.max_result_subscribers };
        let ports =
            ServicePorts::create(&config.service_name, capacity, depth_size.0 as usize * depth_size.1 as usize)?;
        {
            let _scope = fixed_memory.then(FixedScope::enter);
            ports.warm_up()?;
        }
        Ok(Self {
            engine,
            fixed_memory,
            limits: Limits { max_width: config.max_width, max_height: config.max_height },
            budget_us: (config.latency_budget_ms * 1_000.0) as u64,
            depth_size,
            last_client: None,
            last_refusal_log_us: 0,
            stats: ServiceStats::default(),
            frames_per_serve: config.max_clients.clamp(1, MAX_FRAMES_HELD),
            last_answer: heapless::LinearMap::new(),
            answers: 0,
            backlog: false,
            ports,
        })
    }

    /// Waits up to `timeout` for a frame event (not at all when the last call left frames
    /// waiting), then takes the frames waiting — the latest of each client, at most
    /// `max_clients` of them, so that a service under sustained load still returns to its loop
    /// — and answers them, the client answered longest ago first. Returns how many were answered.
    ///
    /// # Errors
    /// [`ServerError::Transport`] when iceoryx2 refuses a wait, receive, loan or send; the
    /// server stays usable.
    pub fn serve(&mut self, timeout: Duration) -> Result<u32, ServerError> {
        let _scope = self.fixed_memory.then(FixedScope::enter);
        let wake = self.ports.wait_for_frames(if self.backlog { Duration::ZERO } else { timeout })?;
        if wake.interrupted {
            // SIGINT/SIGTERM woke the wait: not a failure; the caller checks for termination.
            return Ok(0);
        }
        // iceoryx2 hands out samples publisher by publisher in a fixed order: answering them
        // as they come would starve the last client whenever the first ones publish faster
        // than the engine runs. All waiting frames are taken first, then served in turn.
        let mut batch: heapless::Vec<FrameSample, MAX_FRAMES_HELD> = heapless::Vec::new();
        while batch.len() < self.frames_per_serve {
            match self.ports.receive()? {
                Some(sample) => {
                    let _ = batch.push(sample);
                }
                None => break,
            }
        }
        self.backlog = batch.len() == self.frames_per_serve;
        batch.sort_unstable_by_key(|s| self.last_answer.get(&s.header().client_id).copied().unwrap_or(0));
        for sample in &batch {
            self.answer(sample)?;
        }
        let answered = batch.len() as u32;
        if wake.subscriber_joined {
            self.ports.welcome_new_subscribers()?;
        }
        Ok(answered)
    }

    /// Runs the engine on one frame sample in place and publishes its result.
    fn answer(&mut self, sample: &FrameSample) -> Result<(), ServerError> {
        let received_us = monotonic_us();
        let overflows_before = memory::overflow_count();
        let h = sample.header();
        let mut out = self.ports.loan_result()?;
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
        let depth = out.depth_mut();
        match frame_in(h, sample.payload(), self.limits) {
            Err((status, why)) => {
                header.status = status;
                write_error(&mut header.error, format_args!("{why}"));
            }
            Ok(frame) => {
                if self.last_client != Some(h.client_id) {
                    // Another camera stream: no pose across the switch, its own clock.
                    self.engine.begin_new_stream();
                    self.last_client = Some(h.client_id);
                }
                match self.engine.process(&frame, &mut DepthOut { model_res: depth, sensor_res: None }) {
                    Ok(r) => header.result = r.to_c(),
                    Err(e) => {
                        header.status = e.status();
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
        header.result_published_us = monotonic_us();
        self.ports.publish(out, &header)?;
        self.answers += 1;
        if self.last_answer.insert(h.client_id, self.answers).is_err() {
            // More clients than the map holds (at most MAX_FRAMES_HELD publish at once):
            // forget the one answered longest ago.
            if let Some(oldest) = self.last_answer.iter().min_by_key(|(_, n)| **n).map(|(c, _)| *c) {
                self.last_answer.remove(&oldest);
            }
            let _ = self.last_answer.insert(h.client_id, self.answers);
        }
        self.count(&header);
        Ok(())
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
                    error_text(&header.error)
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
        self.ports.termination_requested()
    }

    /// Removes what dead peers (a client killed with -9) left in shared memory. Not on the
    /// frame path: allocates; [`Server::run`] calls it at most once a second.
    pub fn clean_up_dead_peers(&self) {
        self.ports.clean_up_dead_peers();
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
                self.ports.update_connections();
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
