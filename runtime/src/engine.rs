//! [`Engine`]: one camera frame in, dense depth and camera ego-motion out.

use std::time::{Duration, Instant};

use dfinenet_abi as abi;
use nalgebra::Isometry3;
use tract_linalg::multithread::{multithread_tract_scope, Executor};

use crate::align::{AlignQuality, DirectAligner};
use crate::contract::ModelMetadata;
use crate::depth_pool::{self, DepthPool};
use crate::error::{EngineError, FrameError, GraphKind};
use crate::frame::{Frame, Intrinsics};
use crate::memory::{self, LaneLease, MemoryStats};
use crate::model::{GraphRunner, LoadedGraph, ModelSource};
use crate::pose::{isometry_from_vec6, Trajectory};
use crate::preprocess;
use crate::sample_pass_through::{PassThroughStats, SamplePassThrough};
use crate::thread_stats::{FrameThreads, Snapshot, ThreadCounters};
use crate::worker::{worker_cores, Job, Worker};

/// How to build an [`Engine`].
#[derive(Debug, Clone)]
pub struct EngineConfig {
    /// The depth graph (`rgb`, `sparse` → `depth`).
    pub depth_model: ModelSource,
    /// The pose graph (`frames` → `pose`).
    pub pose_model: ModelSource,
    /// Pin the depth worker to the first core and the pose worker to the second.
    pub pin_workers: bool,
    /// Threads for the depth graph: 1 runs it on the depth worker alone; more lets tract
    /// split its matrix products over a pool of that many threads, the depth worker being one
    /// of them and the others sharing the pose worker's core (docs/design.md §3, "Both cores
    /// for the depth graph").
    pub depth_threads: usize,
    /// A gap between frames longer than this drops the previous frame (no pose across a
    /// camera outage); `None` never does.
    pub max_frame_gap_us: Option<u64>,
    /// Refuse frames with no valid depth sample ([`FrameError::NoValidDepth`]). When
    /// false, such frames run on RGB alone and carry [`FrameFlags::NO_VALID_DEPTH`].
    pub require_valid_depth: bool,
    /// Pose of the first camera in the world (`T_world←first`); identity by default.
    pub world_from_first: Isometry3<f64>,
    /// Fixed memory (design §8): reserve this many bytes at init for tract's per-frame
    /// allocations; needs [`FixedMemory`](crate::memory::FixedMemory) as the global allocator.
    /// `None`: every allocation goes to whatever global allocator the binary has.
    pub memory_budget_bytes: Option<usize>,
    /// Frames run on blank inputs inside [`Engine::new`], so that tract's caches and the
    /// fixed pool's blocks exist before the first real frame (at least 2: the pose graph's
    /// allocations differ on the first run).
    pub warmup_frames: u32,
    /// Refine the pose graph's estimate by direct alignment of the previous frame, with its
    /// dense depth, onto the current one (docs/design.md §3, "Pose refinement").
    pub refine_pose: bool,
    /// At sensor resolution, pass accurate samples through and spread their residuals to
    /// their neighbours (docs/design.md §4, "Samples at sensor resolution"); noisy input keeps
    /// the net's depth either way.
    pub sample_pass_through: bool,
    /// Scale a scene whose samples lie beyond the depth range the net was trained on into it
    /// for the depth graph, and its answer back (docs/design.md §4, "Scenes beyond the
    /// training range"; `preprocess::RANGE_LIMIT`). Indoor scenes are not touched.
    pub scale_into_range: bool,
}

impl EngineConfig {
    /// Defaults (`dfinenet_abi::defaults`, the same as the C ABI's and the service's): pinned
    /// workers, [`DEFAULT_DEPTH_THREADS`] for the depth graph, a 1 s gap limit, valid depth
    /// required, fixed memory with [`memory::DEFAULT_BUDGET_BYTES`]; world = first camera,
    /// 3 warm-up frames, refinement on.
    pub fn new(depth_model: ModelSource, pose_model: ModelSource) -> Self {
        Self {
            depth_model,
            pose_model,
            pin_workers: abi::DFN_DEFAULT_PIN_WORKERS != 0,
            depth_threads: DEFAULT_DEPTH_THREADS,
            max_frame_gap_us: Some(abi::DFN_DEFAULT_MAX_FRAME_GAP_US),
            require_valid_depth: abi::DFN_DEFAULT_REQUIRE_VALID_DEPTH != 0,
            world_from_first: Isometry3::identity(),
            memory_budget_bytes: Some(memory::DEFAULT_BUDGET_BYTES),
            warmup_frames: 3,
            refine_pose: true,
            sample_pass_through: true,
            scale_into_range: true,
        }
    }
}

/// [`EngineConfig::depth_threads`] by default: two, which shortened the frame's p50 and p99 by
/// 1–2 ms on the 2-core target against one (`latency --depth-threads 1|2`, docs/latency.md).
/// Machines with one core get one (the engine never runs more threads than there are cores).
pub const DEFAULT_DEPTH_THREADS: usize = abi::DFN_DEFAULT_DEPTH_THREADS as usize;
/// The constant-velocity prior stretches the last motion over at most this many of its
/// intervals (a frame interval that long means frames were dropped).
const MAX_PRIOR_STRETCH: f64 = 4.0;

/// Where [`Engine::process`] writes depth (metres, row-major). The caller owns the memory.
#[derive(Debug)]
pub struct DepthOut<'a> {
    /// Depth at model resolution: exactly `W·H` values (see [`Engine::depth_size`]).
    pub model_res: &'a mut [f32],
    /// Optionally, depth resampled to the frame's resolution: exactly `width·height` values.
    pub sensor_res: Option<&'a mut [f32]>,
}

/// Facts about a processed frame, as bits: the C ABI's `DFN_FLAG_*` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameFlags(pub u32);

impl FrameFlags {
    /// No previous frame (first frame, after a reset or a drop): relative pose is identity.
    pub const NO_PREVIOUS_FRAME: u32 = abi::DFN_FLAG_NO_PREVIOUS_FRAME;
    /// The previous frame was dropped because of a time gap above `max_frame_gap_us`.
    pub const TIME_GAP: u32 = abi::DFN_FLAG_TIME_GAP;
    /// Some depth samples were NaN, ±inf or negative and were treated as missing.
    pub const REJECTED_DEPTH: u32 = abi::DFN_FLAG_REJECTED_DEPTH;
    /// No valid depth sample: depth comes from RGB alone (only when allowed by config).
    pub const NO_VALID_DEPTH: u32 = abi::DFN_FLAG_NO_VALID_DEPTH;
    /// The pose refinement ran but did not improve on its start (too few pixels warped, or a
    /// higher cost): the pose is that start — the pose graph's estimate, the constant-velocity
    /// prior or no motion, see [`FrameResult::pose_refine`].
    pub const POSE_NOT_REFINED: u32 = abi::DFN_FLAG_POSE_NOT_REFINED;

    /// Whether `bit` is set.
    pub fn contains(self, bit: u32) -> bool {
        self.0 & bit == bit
    }
}

/// Wall time of each stage of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StageTimings {
    /// Checks, resampling and normalisation of both graphs' inputs (calling thread; the
    /// depth worker's start included, the pose worker's not: see `Engine::process`).
    pub preprocess: Duration,
    /// Depth graph run (depth worker).
    pub depth_graph: Duration,
    /// Pose graph run (pose worker); zero when there was no previous frame.
    pub pose_graph: Duration,
    /// After both graphs: copy of depth out, resampling to sensor resolution, pose chaining.
    pub postprocess: Duration,
    /// The pose refinement (direct alignment), on the calling thread after the pose graph
    /// and while the depth graph runs; zero when it did not run.
    pub pose_refine: Duration,
    /// Whole call.
    pub total: Duration,
}

/// What [`Engine::process`] returns besides the depth in [`DepthOut`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameResult {
    /// Frames accepted since the engine was built or reset, this one included (1-based).
    pub seq: u64,
    /// The frame's capture time, µs.
    pub timestamp_us: u64,
    /// `T_prev←cur`: maps points from this camera frame into the previous one.
    pub prev_from_current: Isometry3<f64>,
    /// `T_world←cur`: this camera's pose in the world.
    pub world_from_current: Isometry3<f64>,
    /// The pose graph's raw `[tx,ty,tz,rx,ry,rz]` (zeros without a previous frame).
    pub pose_vec6: [f32; 6],
    /// See [`FrameFlags`].
    pub flags: FrameFlags,
    /// Per-stage wall time.
    pub timings: StageTimings,
    /// Valid depth samples in the input, at sensor resolution.
    pub valid_depth_px: u32,
    /// Samples rejected as NaN, ±inf or negative (treated as missing).
    pub rejected_depth_px: u32,
    /// Non-zero pixels of the sparse input at model resolution.
    pub model_valid_depth_px: u32,
    /// The frame's intrinsics scaled to the depth output's resolution.
    pub model_intrinsics: Intrinsics,
    /// Preemptions, page faults and migrations of the caller and both workers during this
    /// frame: where a slow frame's time went.
    pub threads: FrameThreads,
    /// How the pose refinement went (its `start` is `None` when it did not run).
    pub pose_refine: AlignQuality,
    /// What the sample pass-through did to the sensor-resolution depth (default, gain 0, when
    /// there was none: no sensor-resolution output, or the pass-through off).
    pub pass_through: PassThroughStats,
    /// The factor the scene was scaled by for the depth graph (1: within the training range,
    /// or [`EngineConfig::scale_into_range`] off; docs/design.md §4, "Scenes beyond the
    /// training range").
    pub depth_range_factor: f32,
}

/// What [`Engine::admit`] decided about a frame.
struct Admission {
    /// `FrameFlags` bits so far (the refinement may add one).
    flags: u32,
    /// Whether the previous frame is used (none, or dropped for a time gap).
    use_previous: bool,
    valid_depth_px: u32,
    rejected_depth_px: u32,
}

/// What [`Engine::prepare_and_start`] started, with its failures kept until both workers
/// are joined; `pose` is `None` when the pose graph had nothing to run on.
struct Started {
    depth: Result<(), EngineError>,
    pose: Option<Result<(), EngineError>>,
    model_valid_depth_px: u32,
    /// The factor the frame's scene was scaled by for the depth graph (1: not scaled).
    range_factor: f32,
    /// When both graphs' inputs were ready (the end of preprocessing).
    inputs_ready: Instant,
}

/// Copies as much of `src` as fits into the start of `dst`.
fn copy_prefix(dst: &mut [f32], src: &[f32]) {
    let n = dst.len().min(src.len());
    if let (Some(d), Some(s)) = (dst.get_mut(..n), src.get(..n)) {
        d.copy_from_slice(s);
    }
}

/// What the pose worker gave back.
struct PoseDone {
    elapsed: Duration,
    counters: ThreadCounters,
    vec6: [f32; 6],
}

/// What both graphs gave back.
struct Graphs {
    depth_graph: Duration,
    pose_graph: Duration,
    pose_vec6: [f32; 6],
    threads: FrameThreads,
}

/// A graph runner is the job its worker runs, with the executor tract splits its products
/// over (`None`: the worker's thread alone).
struct GraphJob {
    runner: GraphRunner,
    executor: Option<Executor>,
    /// On the next run, first run the graph once, alone, on each of the pool's other threads
    /// (warm-up: `depth_pool::warm_other_threads`).
    warm_pool_threads: bool,
}

impl GraphJob {
    fn new(runner: GraphRunner, executor: Option<Executor>) -> Box<Self> {
        Box::new(Self { runner, executor, warm_pool_threads: false })
    }
}

impl Job for GraphJob {
    fn run(&mut self) -> Result<(), EngineError> {
        if std::mem::take(&mut self.warm_pool_threads) && self.executor.is_some() {
            let runner = &mut self.runner;
            depth_pool::warm_other_threads(&mut || runner.run())?;
        }
        match &self.executor {
            // cloning an executor clones an `Arc`: no allocation
            Some(executor) => multithread_tract_scope(executor.clone(), || self.runner.run()),
            None => self.runner.run(),
        }
    }
}

/// The DFineNet inference engine: owns both graphs, their workers, every buffer, and the
/// trajectory. Build once at init; with fixed memory (the default), [`Engine::process`]
/// then makes no call into the system allocator, tract's per-op tensors included.
pub struct Engine {
    metadata: ModelMetadata,
    depth: Worker<GraphJob>,
    /// The depth worker's pool (with `depth_threads > 1`); after `depth`, so that it is
    /// dropped (kept for the next engine) once the worker's loop has ended.
    depth_pool: Option<DepthPool>,
    pose: Worker<GraphJob>,
    /// Normalised current / previous image at pose resolution, CHW.
    pose_current: Vec<f32>,
    pose_previous: Vec<f32>,
    has_previous: bool,
    /// Pose refinement; None when switched off.
    aligner: Option<DirectAligner>,
    pass_through: Option<SamplePassThrough>,
    /// `preprocess::RANGE_LIMIT` where [`EngineConfig::scale_into_range`] is on.
    range_limit: Option<f32>,
    /// The depth graph's answer at model resolution, scaled back, for frames scaled into range.
    rescaled_depth: Vec<f32>,
    /// `T_prev←cur` of the last frame that had a previous one and the interval it spans (µs):
    /// the constant-velocity prior of the next one (none after a first frame, a reset or a
    /// time gap).
    last_motion: Option<(Isometry3<f64>, u64)>,
    last_timestamp_us: Option<u64>,
    trajectory: Trajectory,
    seq: u64,
    poisoned: bool,
    max_frame_gap_us: Option<u64>,
    require_valid_depth: bool,
    fixed_memory: bool,
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine")
            .field("depth_size", &self.metadata.depth_size)
            .field("pose_size", &self.metadata.pose_size)
            .field("seq", &self.seq)
            .field("poisoned", &self.poisoned)
            .finish_non_exhaustive()
    }
}

impl Engine {
    /// Loads and checks both graphs, then creates every buffer and both worker threads.
    ///
    /// # Errors
    /// [`EngineError::Model`] naming what is wrong with a model (unreadable, corrupt,
    /// breaking the contract, or the two graphs disagreeing); [`EngineError::Spawn`];
    /// [`EngineError::FixedMemory`] (allocator not installed, arena smaller than asked, no
    /// memory) and [`EngineError::FixedMemoryExhausted`] (the warm-up did not fit the budget).
    pub fn new(config: EngineConfig) -> Result<Self, EngineError> {
        let fixed_memory = config.memory_budget_bytes.is_some();
        let depth_graph = LoadedGraph::load(GraphKind::Depth, &config.depth_model)?;
        let pose_graph = LoadedGraph::load(GraphKind::Pose, &config.pose_model)?;
        depth_graph.metadata.check_pair(&pose_graph.metadata)?;
        if pose_graph.pruned_optional_output {
            log::info!("pose graph: 'mask' output pruned (training-only)");
        }
        let depth_runner = GraphRunner::new(GraphKind::Depth, &depth_graph)?;
        let pose_runner = GraphRunner::new(GraphKind::Pose, &pose_graph)?;
        // Reserved before the workers start, so that what they allocate from their first
        // instruction in a fixed scope comes from the arena, whatever the timing.
        if let Some(budget) = config.memory_budget_bytes {
            memory::reserve(budget)?;
        }
        let [depth_core, pose_core] = if config.pin_workers { worker_cores() } else { [None, None] };
        // never more threads than the machine has cores
        let depth_threads = config.depth_threads.min(std::thread::available_parallelism().map_or(1, |n| n.get()));
        // With a depth pool, the depth worker runs on the pool's lane (depth_pool.rs); the
        // pool is the one the last engine left, when it has the same shape.
        let depth_pool =
            (depth_threads > 1).then(|| DepthPool::new(depth_threads, pose_core, fixed_memory)).transpose()?;
        // The workers' lanes of the fixed pool are leased here, on this thread: lanes are
        // handed out again oldest-released first, and an engine gives them back in this order
        // (depth, pose), so the next engine's threads find the blocks their predecessors
        // carved (see memory/mod.rs).
        let depth_lane = (fixed_memory && depth_pool.is_none()).then(LaneLease::acquire);
        let pose_lane = fixed_memory.then(LaneLease::acquire);
        let depth_job = GraphJob::new(depth_runner, depth_pool.as_ref().and_then(DepthPool::executor));
        let depth = Worker::spawn(
            GraphKind::Depth,
            depth_core,
            depth_lane,
            depth_job,
            depth_pool.as_ref().and_then(DepthPool::pool),
        )?;
        let pose = Worker::spawn(GraphKind::Pose, pose_core, pose_lane, GraphJob::new(pose_runner, None), None)?;
        let (pw, ph) = pose_graph.metadata.pose_size;
        let pose_len = 3 * pw as usize * ph as usize;
        let metadata = depth_graph.metadata;
        let (dw, dh) = metadata.depth_size;
        let range_limit = config.scale_into_range.then_some(preprocess::RANGE_LIMIT);
        log::info!(
            "engine ready: depth {}x{} on {} thread(s), pose {}x{}, input_scale {}, trained on: {}",
            metadata.depth_size.0,
            metadata.depth_size.1,
            depth_threads.max(1),
            pw,
            ph,
            metadata.input_scale,
            metadata.training_data
        );
        let mut engine = Self {
            metadata,
            depth,
            pose,
            depth_pool,
            pose_current: vec![0.0; pose_len],
            pose_previous: vec![0.0; pose_len],
            has_previous: false,
            aligner: config.refine_pose.then(|| DirectAligner::new(dw as usize, dh as usize)),
            pass_through: config.sample_pass_through.then(SamplePassThrough::new),
            range_limit,
            rescaled_depth: vec![0.0; (dw * dh) as usize],
            last_motion: None,
            last_timestamp_us: None,
            trajectory: Trajectory::new(config.world_from_first),
            seq: 0,
            poisoned: false,
            max_frame_gap_us: config.max_frame_gap_us,
            require_valid_depth: config.require_valid_depth,
            fixed_memory,
        };
        engine.warm_up(config.warmup_frames)?;
        if engine.fixed_memory {
            let m = memory::stats();
            log::info!(
                "fixed memory after {} warm-up frames: {:.1} of {:.1} MiB carved (high-water), {:.1} MiB in use at peak",
                config.warmup_frames,
                m.high_water_bytes as f64 / 1048576.0,
                m.reserved_bytes as f64 / 1048576.0,
                m.peak_in_use_bytes as f64 / 1048576.0
            );
        }
        Ok(engine)
    }

    /// Runs both graphs `frames` times on their current (blank) inputs, so tract's caches
    /// and the pool's blocks exist before the first real frame. The first run is one graph
    /// after the other: each worker carves its blocks without the other interleaving, so the
    /// arena's layout (and its high-water mark) is the same on every run of the program; with
    /// a depth pool, that first depth run is preceded by one on each of the pool's other
    /// threads (`depth_pool.rs`). The others run concurrently, as in [`Engine::process`].
    /// Fails if the arena cannot hold a frame.
    fn warm_up(&mut self, frames: u32) -> Result<(), EngineError> {
        let overflows = memory::overflow_count();
        for k in 0..frames {
            if k == 0 {
                self.depth.job_mut()?.warm_pool_threads = true;
                self.depth.start()?;
                self.depth.finish()?;
                self.pose.start()?;
                self.pose.finish()?;
                continue;
            }
            self.depth.start()?;
            let pose_started = self.pose.start();
            let depth_done = self.depth.finish();
            let pose_done = pose_started.and_then(|()| self.pose.finish());
            depth_done?;
            pose_done?;
        }
        self.check_fixed_memory("warm-up", overflows)
    }

    /// `FixedMemoryExhausted` if allocations overflowed the arena since `overflows_before`.
    fn check_fixed_memory(&self, during: &'static str, overflows_before: u64) -> Result<(), EngineError> {
        let overflows = memory::overflow_count() - overflows_before;
        if !self.fixed_memory || overflows == 0 {
            return Ok(());
        }
        let m = memory::stats();
        Err(EngineError::FixedMemoryExhausted {
            during,
            reserved_bytes: m.reserved_bytes,
            high_water_bytes: m.high_water_bytes,
            overflows,
        })
    }

    /// The fixed-memory pool's footprint (process-wide: engines share one pool).
    /// Real time: no allocation, bounded.
    pub fn memory_stats(&self) -> MemoryStats {
        memory::stats()
    }

    /// Threads the depth graph runs on: [`EngineConfig::depth_threads`], at most the number of
    /// cores the machine has, at least one.
    pub fn depth_threads(&self) -> usize {
        self.depth_pool.as_ref().map_or(1, DepthPool::threads)
    }

    /// Depth output resolution (W, H).
    pub fn depth_size(&self) -> (u32, u32) {
        self.metadata.depth_size
    }

    /// Pose graph input resolution (w, h).
    pub fn pose_size(&self) -> (u32, u32) {
        self.metadata.pose_size
    }

    /// The depth graph's metadata (both graphs agree on the shared entries).
    pub fn metadata(&self) -> &ModelMetadata {
        &self.metadata
    }

    /// `T_world←cur` of the last accepted frame (the seed before the first).
    pub fn world_from_current(&self) -> Isometry3<f64> {
        self.trajectory.world_from_current()
    }

    /// Frames accepted since the engine was built or reset.
    pub fn frames_processed(&self) -> u64 {
        self.seq
    }

    /// Whether a worker panic made this engine unusable.
    pub fn is_poisoned(&self) -> bool {
        self.poisoned
    }

    /// Forgets the previous frame (e.g. after a camera gap): the next frame gets an
    /// identity relative pose and chains from the current world pose.
    pub fn drop_previous_frame(&mut self) {
        self.has_previous = false;
        self.last_motion = None;
        if let Some(aligner) = self.aligner.as_mut() {
            aligner.forget_previous();
        }
    }

    /// Another camera stream follows (a second client, a restarted camera): the previous frame
    /// and its timestamp are forgotten — no pose across the switch, and the new stream's
    /// clock may start anywhere — while the trajectory and `seq` go on.
    pub fn begin_new_stream(&mut self) {
        self.drop_previous_frame();
        self.last_timestamp_us = None;
    }

    /// Starts over: previous frame and timestamps forgotten, trajectory back to its seed.
    pub fn reset(&mut self) {
        self.drop_previous_frame();
        self.last_timestamp_us = None;
        self.trajectory.reset();
        self.seq = 0;
    }

    /// Sets the current world pose (`T_world←cur`); later frames chain from it.
    pub fn seed_world_from_current(&mut self, world_from_current: Isometry3<f64>) {
        self.trajectory.seed(world_from_current);
    }

    /// Runs both graphs on `frame`; writes depth into `out` and returns the poses.
    ///
    /// Real time: no call into the system allocator with fixed memory (none in our code
    /// either way), no thread creation; blocks until both workers are done. On any error the
    /// engine's state (previous frame, trajectory, timestamps) is exactly as before the call,
    /// and the next good frame is processed.
    ///
    /// The phases, each its own private method: `admit` (every check, no state touched),
    /// `prepare_and_start` (inputs, both workers started), `collect_pose`, `refine_pose`
    /// (while the depth graph runs), `collect_depth`, `graphs` (failures of either),
    /// `depth_out`, `commit` (the only state change).
    ///
    /// # Errors
    /// [`EngineError::Frame`] for a frame or buffer that breaks a rule (each rule has its
    /// own [`FrameError`] variant); [`EngineError::Inference`] when tract fails;
    /// [`EngineError::FixedMemoryExhausted`] when the frame did not fit the fixed arena;
    /// [`EngineError::WorkerPanicked`] / [`EngineError::Poisoned`] after a panic.
    pub fn process(&mut self, frame: &Frame<'_>, out: &mut DepthOut<'_>) -> Result<FrameResult, EngineError> {
        let start = Instant::now();
        let caller = Snapshot::now();
        let _fixed_memory = self.fixed_memory.then(memory::FixedScope::enter);
        let overflows_before = memory::overflow_count();
        let mut admission = self.admit(frame, out)?;
        let started = self.prepare_and_start(frame, &admission);
        let preprocessed = started.inputs_ready;
        let model_valid_depth_px = started.model_valid_depth_px;
        // The pose graph is joined first: the refinement needs its answer and the previous
        // frame's depth, not this frame's, so it runs on the caller's core while the depth
        // graph is still running on its own (docs/design.md §3, "In process").
        let pose = self.collect_pose(started.pose);
        let refine_started = Instant::now();
        let (prev_from_current, pose_refine) =
            self.refine_pose(frame, &mut admission, pose.as_ref().ok().and_then(Option::as_ref));
        let pose_refine_time = refine_started.elapsed();
        let depth = self.collect_depth(started.depth);
        let mut graphs = self.graphs(depth, pose)?;
        let collected = Instant::now();
        let pass_through = self.depth_out(frame, out, started.range_factor)?;
        // A frame that needed more than the fixed arena fails loudly (design §8).
        self.check_fixed_memory("a frame", overflows_before)?;
        let world_from_current = self.commit(frame, &prev_from_current, admission.use_previous);
        graphs.threads.caller = caller.since();
        let end = Instant::now();
        Ok(FrameResult {
            seq: self.seq,
            timestamp_us: frame.timestamp_us,
            prev_from_current,
            world_from_current,
            pose_vec6: graphs.pose_vec6,
            flags: FrameFlags(admission.flags),
            timings: StageTimings {
                preprocess: preprocessed - start,
                depth_graph: graphs.depth_graph,
                pose_graph: graphs.pose_graph,
                postprocess: end - collected,
                pose_refine: pose_refine_time,
                total: end - start,
            },
            valid_depth_px: admission.valid_depth_px,
            rejected_depth_px: admission.rejected_depth_px,
            model_valid_depth_px,
            model_intrinsics: frame.intrinsics.scaled(frame.size(), self.metadata.depth_size),
            threads: graphs.threads,
            pose_refine,
            pass_through,
            depth_range_factor: started.range_factor,
        })
    }

    /// Phase 1: every check of the frame, the outputs and the engine's state, and what follows
    /// from them (flags, whether the previous frame is used). Changes nothing.
    fn admit(&self, frame: &Frame<'_>, out: &DepthOut<'_>) -> Result<Admission, EngineError> {
        if self.poisoned {
            return Err(EngineError::Poisoned);
        }
        frame.check()?;
        self.check_outputs(frame, out)?;
        if let Some(previous_us) = self.last_timestamp_us {
            if frame.timestamp_us <= previous_us {
                return Err(FrameError::TimestampNotIncreasing { previous_us, got_us: frame.timestamp_us }.into());
            }
        }
        let (valid_depth_px, rejected_depth_px) = frame.depth.census();
        let mut flags = 0;
        if rejected_depth_px > 0 {
            flags |= FrameFlags::REJECTED_DEPTH;
        }
        if valid_depth_px == 0 {
            if self.require_valid_depth {
                return Err(FrameError::NoValidDepth { rejected: rejected_depth_px }.into());
            }
            flags |= FrameFlags::NO_VALID_DEPTH;
        }
        let mut use_previous = self.has_previous;
        if let (true, Some(gap), Some(prev)) = (use_previous, self.max_frame_gap_us, self.last_timestamp_us) {
            if frame.timestamp_us - prev > gap {
                use_previous = false;
                flags |= FrameFlags::TIME_GAP;
            }
        }
        if !use_previous {
            flags |= FrameFlags::NO_PREVIOUS_FRAME;
        }
        Ok(Admission { flags, use_previous, valid_depth_px, rejected_depth_px })
    }

    /// Phase 2: both graphs' inputs, then the depth worker started, then the pose worker (when
    /// there is a previous frame). Every input is ready before either worker starts: once the
    /// depth graph runs, its pool has both cores, and preparing the pose inputs after that
    /// start left this thread waiting for a core (docs/latency.md, "Our stages").
    /// The pose image is the 2×2 mean of the depth graph's RGB when that is exactly twice its
    /// size (`preprocess::pose_input_from_depth_input`), else resampled from the frame.
    /// Failures are kept, not returned: whatever started must be joined first.
    fn prepare_and_start(&mut self, frame: &Frame<'_>, admission: &Admission) -> Started {
        let (dw, dh) = (self.metadata.depth_size.0 as usize, self.metadata.depth_size.1 as usize);
        let input_scale = self.metadata.input_scale;
        let mut model_valid_depth_px = 0;
        let mut range_factor = 1.0;
        let range_limit = self.range_limit;
        let (pw, ph) = (self.metadata.pose_size.0 as usize, self.metadata.pose_size.1 as usize);
        let (sw, sh) = (frame.rgb.width as usize, frame.rgb.height as usize);
        let pose_from_depth = preprocess::pose_input_from_depth_input(sw, sh, dw, dh, pw, ph);
        let pose_current = &mut self.pose_current;
        let aligner = &mut self.aligner;
        let depth = self.depth.job_mut().and_then(|job| {
            job.runner.with_input_mut(0, |rgb| {
                preprocess::rgb_to_normalised_chw(&frame.rgb, dw, dh, rgb);
                if pose_from_depth {
                    preprocess::halve_chw(rgb, dw, dh, 3, pose_current);
                }
                // the finest level of the aligner's grey (its pyramid waits for the refinement)
                if let Some(aligner) = aligner.as_mut() {
                    aligner.set_current_grey(rgb);
                }
            })?;
            (model_valid_depth_px, range_factor) = job.runner.with_input_mut(1, |sparse| {
                let valid = preprocess::sparse_depth_to_input(&frame.depth, dw, dh, input_scale, sparse);
                let factor = range_limit.map_or(1.0, |limit| preprocess::range_factor(sparse, limit));
                if factor < 1.0 {
                    for v in sparse.iter_mut() {
                        *v *= factor;
                    }
                }
                (valid, factor)
            })?;
            Ok(())
        });

        if !pose_from_depth {
            preprocess::rgb_to_normalised_chw(&frame.rgb, pw, ph, &mut self.pose_current);
        }
        let (current, previous) = (&self.pose_current, &self.pose_previous);
        let filled = admission.use_previous.then(|| {
            self.pose.job_mut().and_then(|job| {
                job.runner.with_input_mut(0, |frames| {
                    // channels 0–2: current (target) image, 3–5: previous (source) image
                    let (cur, prev) = frames.split_at_mut(current.len().min(frames.len()));
                    copy_prefix(cur, current);
                    copy_prefix(prev, previous);
                })
            })
        });
        // Our stages end here: starting a worker can hand this core to it before this thread
        // runs again, which is waiting, not preprocessing.
        let inputs_ready = Instant::now();
        let depth = depth.and_then(|()| self.depth.start());
        let pose = filled.map(|filled| filled.and_then(|()| self.pose.start()));
        Started { depth, pose, model_valid_depth_px, range_factor, inputs_ready }
    }

    /// Phase 3: joins the pose worker, if it was started, and reads the pose vector. A failure
    /// is kept, not returned, until the depth worker is joined too (see [`graphs`](Self::graphs)).
    fn collect_pose(&mut self, started: Option<Result<(), EngineError>>) -> Result<Option<PoseDone>, EngineError> {
        let Some(started) = started else { return Ok(None) };
        let (elapsed, counters) = started.and_then(|()| self.pose.finish())?;
        let mut vec6 = [0.0f32; 6];
        for (dst, src) in vec6.iter_mut().zip(self.pose.job_mut()?.runner.output()) {
            *dst = *src;
        }
        if !vec6.iter().all(|v| v.is_finite()) {
            return Err(EngineError::Inference {
                graph: GraphKind::Pose,
                detail: "the pose graph returned non-finite values".into(),
            });
        }
        Ok(Some(PoseDone { elapsed, counters, vec6 }))
    }

    /// Phase 4, while the depth graph runs: the pose graph's estimate (`None`: no previous
    /// frame, or the pose graph failed and the frame will too) refined by direct alignment
    /// when there is a previous frame. Returns `T_prev←cur` and how the refinement went.
    fn refine_pose(
        &mut self,
        frame: &Frame<'_>,
        admission: &mut Admission,
        pose: Option<&PoseDone>,
    ) -> (Isometry3<f64>, AlignQuality) {
        let network = match (admission.use_previous, pose) {
            (true, Some(pose)) => isometry_from_vec6(&pose.vec6),
            _ => Isometry3::identity(),
        };
        let mut quality = AlignQuality::default();
        let mut prev_from_current = network;
        if let Some(aligner) = self.aligner.as_mut() {
            aligner.finish_current_pyramid();
        }
        let prior = self.constant_velocity(frame.timestamp_us);
        if let (Some(aligner), true, Some(_)) = (self.aligner.as_mut(), admission.use_previous, pose) {
            if aligner.has_previous() {
                let k = frame.intrinsics.scaled(frame.size(), self.metadata.depth_size);
                aligner.set_current_samples(&frame.depth, &frame.intrinsics, admission.valid_depth_px as usize);
                (prev_from_current, quality) = aligner.align(&k, &network, prior.as_ref());
                if !quality.refined {
                    admission.flags |= FrameFlags::POSE_NOT_REFINED;
                }
            }
        }
        (prev_from_current, quality)
    }

    /// The last motion at the same velocity over this frame's interval, stretched at most
    /// [`MAX_PRIOR_STRETCH`] times (a few dropped frames; beyond, velocity is a guess).
    fn constant_velocity(&self, timestamp_us: u64) -> Option<Isometry3<f64>> {
        let ((motion, interval_us), previous_us) = (self.last_motion?, self.last_timestamp_us?);
        let factor = timestamp_us.saturating_sub(previous_us) as f64 / interval_us.max(1) as f64;
        Some(crate::pose::stretch_motion(&motion, factor.min(MAX_PRIOR_STRETCH)))
    }

    /// Phase 5: joins the depth worker.
    fn collect_depth(&mut self, started: Result<(), EngineError>) -> Result<(Duration, ThreadCounters), EngineError> {
        started.and_then(|()| self.depth.finish())
    }

    /// Both workers are joined: their failures, depth first, else what both gave back.
    fn graphs(
        &mut self,
        depth: Result<(Duration, ThreadCounters), EngineError>,
        pose: Result<Option<PoseDone>, EngineError>,
    ) -> Result<Graphs, EngineError> {
        let (depth_graph, depth_counters) = depth.map_err(|e| self.note_failure(e))?;
        let pose = pose.map_err(|e| self.note_failure(e))?;
        let threads = FrameThreads {
            depth: depth_counters,
            pose: pose.as_ref().map(|p| p.counters).unwrap_or_default(),
            ..FrameThreads::default()
        };
        Ok(Graphs {
            depth_graph,
            pose_graph: pose.as_ref().map_or(Duration::ZERO, |p| p.elapsed),
            pose_vec6: pose.map_or([0.0; 6], |p| p.vec6),
            threads,
        })
    }

    /// Phase 6: depth copied (and resampled to sensor resolution, with the samples passed
    /// through) into `out`; the aligner gets this frame's model-resolution depth, staged for
    /// the next frame, not yet committed.
    fn depth_out(
        &mut self,
        frame: &Frame<'_>,
        out: &mut DepthOut<'_>,
        range_factor: f32,
    ) -> Result<PassThroughStats, EngineError> {
        let (dw, dh) = (self.metadata.depth_size.0 as usize, self.metadata.depth_size.1 as usize);
        let mut stats = PassThroughStats::default();
        let mut depth = self.depth.job_mut()?.runner.output();
        if range_factor < 1.0 {
            let back = 1.0 / range_factor;
            for (r, &d) in self.rescaled_depth.iter_mut().zip(depth) {
                *r = d * back;
            }
            depth = &self.rescaled_depth;
        }
        for (dst, src) in out.model_res.iter_mut().zip(depth) {
            *dst = *src;
        }
        if let Some(sensor) = out.sensor_res.as_deref_mut() {
            let (sw, sh) = (frame.rgb.width as usize, frame.rgb.height as usize);
            preprocess::resample_plane(depth, dw, dh, sensor, sw, sh);
            if let Some(pass) = self.pass_through.as_mut() {
                let beyond = preprocess::beyond_range(range_factor);
                stats = pass.apply_beyond_range(sensor, &frame.depth, &frame.rgb, beyond);
            }
        }
        if let Some(aligner) = self.aligner.as_mut() {
            aligner.set_current_depth(depth, dw, dh);
        }
        Ok(stats)
    }

    /// Phase 7, the only one that changes the engine's state: this frame becomes the previous
    /// one, its motion the next prior, the trajectory grows. Returns `T_world←cur`.
    fn commit(&mut self, frame: &Frame<'_>, prev_from_current: &Isometry3<f64>, had_previous: bool) -> Isometry3<f64> {
        if let Some(aligner) = self.aligner.as_mut() {
            aligner.commit();
        }
        let interval_us = self.last_timestamp_us.map(|previous_us| frame.timestamp_us.saturating_sub(previous_us));
        self.last_motion = interval_us.filter(|_| had_previous).map(|us| (*prev_from_current, us));
        let world_from_current = self.trajectory.push(prev_from_current);
        std::mem::swap(&mut self.pose_current, &mut self.pose_previous);
        self.has_previous = true;
        self.last_timestamp_us = Some(frame.timestamp_us);
        self.seq += 1;
        world_from_current
    }

    fn check_outputs(&self, frame: &Frame<'_>, out: &DepthOut<'_>) -> Result<(), FrameError> {
        let (dw, dh) = self.metadata.depth_size;
        let needed = dw as usize * dh as usize;
        if out.model_res.len() != needed {
            return Err(FrameError::OutputSize { which: "depth (model resolution)", len: out.model_res.len(), needed });
        }
        if let Some(sensor) = out.sensor_res.as_deref() {
            let needed = frame.rgb.width as usize * frame.rgb.height as usize;
            if sensor.len() != needed {
                return Err(FrameError::OutputSize { which: "depth (sensor resolution)", len: sensor.len(), needed });
            }
        }
        Ok(())
    }

    /// A panicked or vanished worker poisons the engine; other failures do not.
    fn note_failure(&mut self, e: EngineError) -> EngineError {
        if matches!(e, EngineError::WorkerPanicked { .. } | EngineError::Poisoned) {
            self.poisoned = true;
        }
        e
    }
}
