//! Frame latency of the engine on 2 cores: a simulated 640×480 sequence streamed through
//! the Rust API or the C API, paced at camera rate or flat out, after warm-up, in several
//! runs (default 5). Reports each run's p50/p90/p99/p99.9/max and jitter from an HDR
//! histogram, and for the Rust API where the slowest 1 % of frames lost their time
//! (preemption, page faults or migration of the caller and either worker); then the median
//! p50 and the worst p99/p99.9/max over the runs, CPU time per frame, peak RSS and the
//! machine; writes JSON; prints PASS only if every run's p99 is within
//! `benches/latency_budget.json`'s `pass_p99_ms` and exits 1 on FAIL (not in `--smoke`
//! mode, which only checks that everything runs).
//!
//! `$CARGO_TARGET_DIR/release/latency --api rust --pace flat` (after `cargo build --release --workspace --bins`;
//! `scripts/bench-report.sh` runs the whole set). Default graphs: the shipped model.

use std::ffi::CString;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::{Parser, ValueEnum};
use dfinenet_benches::machine::{peak_rss_mib, process_cpu_seconds, Machine};
use dfinenet_benches::recorded::{record_with, Recorded};
use dfinenet_runtime::{
    DepthOut, Engine, EngineConfig, Frame, FrameThreads, Intrinsics, ModelSource, RgbImage, SparseDepth,
};
use dfinenet_sim::SensorModel;
use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
enum Api {
    /// `Engine::process`.
    Rust,
    /// `dfn_engine_process` (the C ABI entry points, called from Rust).
    C,
}

/// Where tract's per-frame tensors come from.
#[derive(Clone, Copy, Debug, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
enum Memory {
    /// The fixed arena the engine reserves at init (the default config).
    Fixed,
    /// The system allocator (glibc malloc), for comparison.
    System,
}

// The product's allocator; `--memory system` simply reserves nothing, so it passes through.
#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

#[derive(Clone, Copy, Debug, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
enum Pace {
    /// One frame per camera period (the frame is issued on the tick).
    Camera,
    /// The next frame as soon as the previous one is done.
    Flat,
}

#[derive(Parser)]
#[command(about = "Frame latency of the DFineNet-RT engine against the budget")]
struct Args {
    /// Depth graph (default: the shipped model, models/dfinenet-rt/depth.onnx; the
    /// random-weight candidates are in benches/models/).
    #[arg(long)]
    depth: Option<PathBuf>,
    /// Pose graph (default: models/dfinenet-rt/pose.onnx).
    #[arg(long)]
    pose: Option<PathBuf>,
    /// Which API to drive.
    #[arg(long, value_enum, default_value = "rust")]
    api: Api,
    /// Camera rate or flat out.
    #[arg(long, value_enum, default_value = "flat")]
    pace: Pace,
    /// Fixed memory (the default engine config) or the system allocator.
    #[arg(long, value_enum, default_value = "fixed")]
    memory: Memory,
    /// Budget and defaults.
    #[arg(long, default_value_os_t = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/latency_budget.json")))]
    config: PathBuf,
    /// Measured frames per run (default from the config).
    #[arg(long)]
    frames: Option<u64>,
    /// Runs, each of `frames` frames (default from the config); PASS only if every run passes.
    #[arg(long)]
    runs: Option<u64>,
    /// Pin the engine's workers to cores.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    pin: bool,
    /// Threads for the depth graph (`EngineConfig::depth_threads`; the Rust API only, the C
    /// API takes the engine's default).
    #[arg(long, default_value_t = dfinenet_runtime::DEFAULT_DEPTH_THREADS)]
    depth_threads: usize,
    /// Check that it runs; do not judge the figures (CI on a shared machine).
    #[arg(long)]
    smoke: bool,
    /// Write the report as JSON here too.
    #[arg(long)]
    json: Option<PathBuf>,
    /// The frames' sparse depth: the simulator's sensor model (paper: the paper's 7 % with
    /// σ = 0.5·D; clean: 7 % exact, where the pose refinement's depth term runs).
    #[arg(long, default_value = "paper", value_parser = parse_sensor)]
    sensor: SensorModel,
}

fn parse_sensor(name: &str) -> Result<SensorModel, String> {
    SensorModel::parse(name).ok_or_else(|| format!("unknown sensor {name:?}: one of {:?}", SensorModel::NAMES))
}

/// Where one frame's time went, from the stage timings the Rust API reports.
struct Inside {
    /// The whole call minus our pre- and postprocessing.
    graphs: Duration,
    refine: Duration,
    preprocess: Duration,
    postprocess: Duration,
    threads: FrameThreads,
}

#[derive(Deserialize)]
struct Budget {
    budget_p99_ms: f64,
    pass_p99_ms: f64,
    runs: u64,
    sensor_width: u32,
    sensor_height: u32,
    warmup_frames: u64,
    frames: u64,
    camera_rate_hz: f64,
}

/// Processes one frame through the chosen API.
enum Driver {
    Rust(Box<Engine>),
    C(*mut dfinenet_ffi::dfn_engine),
}

impl Driver {
    fn new(
        api: Api,
        memory: Memory,
        depth: &PathBuf,
        pose: &PathBuf,
        pin: bool,
        depth_threads: usize,
    ) -> Result<Self, Box<dyn std::error::Error>> {
        let fixed = matches!(memory, Memory::Fixed);
        match api {
            Api::Rust => {
                let mut config = EngineConfig::new(ModelSource::path(depth), ModelSource::path(pose));
                config.pin_workers = pin;
                config.depth_threads = depth_threads;
                if !fixed {
                    config.memory_budget_bytes = None;
                }
                Ok(Driver::Rust(Box::new(Engine::new(config)?)))
            }
            Api::C => {
                let (d, p) = (
                    CString::new(depth.to_string_lossy().as_bytes())?,
                    CString::new(pose.to_string_lossy().as_bytes())?,
                );
                let mut config = std::mem::MaybeUninit::<dfinenet_ffi::dfn_config>::uninit();
                let mut engine = std::ptr::null_mut();
                let mut err = [0 as std::ffi::c_char; dfinenet_ffi::DFN_ERROR_MAX_LEN];
                // SAFETY: valid pointers to local storage; strings NUL-terminated and alive.
                let status = unsafe {
                    dfinenet_ffi::dfn_config_init(config.as_mut_ptr());
                    let mut config = config.assume_init();
                    config.depth_model_path = d.as_ptr();
                    config.pose_model_path = p.as_ptr();
                    config.pin_workers = u8::from(pin);
                    if !fixed {
                        config.memory_budget_bytes = 0;
                    }
                    dfinenet_ffi::dfn_engine_new(&config, &mut engine, err.as_mut_ptr(), err.len())
                };
                if status != dfinenet_ffi::DFN_STATUS_OK {
                    // SAFETY: dfn_engine_new NUL-terminates the message.
                    let msg = unsafe { std::ffi::CStr::from_ptr(err.as_ptr()) };
                    return Err(format!("dfn_engine_new: {}", msg.to_string_lossy()).into());
                }
                Ok(Driver::C(engine))
            }
        }
    }

    fn model_size(&self) -> (u32, u32) {
        match self {
            Driver::Rust(e) => e.depth_size(),
            Driver::C(e) => {
                let (mut w, mut h) = (0, 0);
                // SAFETY: a live handle; valid out-pointers.
                unsafe { dfinenet_ffi::dfn_engine_model_size(*e, &mut w, &mut h) };
                (w, h)
            }
        }
    }

    /// Runs one frame; returns the time inside the graphs (the whole call minus our pre- and
    /// postprocessing), the pose refinement's time and our own stages' (pre- plus
    /// postprocessing), when the API reports stage timings (the Rust API).
    fn process(&mut self, f: &Recorded, w: u32, h: u32, ts: u64, out: &mut [f32]) -> Result<Option<Inside>, String> {
        let intrinsics = Intrinsics {
            fx_px: 517.3 * f64::from(w) / 640.0,
            fy_px: 516.5 * f64::from(h) / 480.0,
            cx_px: 318.6 * f64::from(w) / 640.0,
            cy_px: 255.3 * f64::from(h) / 480.0,
        };
        match self {
            Driver::Rust(e) => {
                let frame = Frame {
                    timestamp_us: ts,
                    rgb: RgbImage::packed(&f.rgb, w, h),
                    depth: SparseDepth::packed_u16(&f.depth, 5000.0, w, h),
                    intrinsics,
                };
                e.process(&frame, &mut DepthOut { model_res: out, sensor_res: None })
                    .map(|r| {
                        let t = r.timings;
                        Some(Inside {
                            graphs: t.total.saturating_sub(t.preprocess + t.postprocess),
                            refine: t.pose_refine,
                            preprocess: t.preprocess,
                            postprocess: t.postprocess,
                            threads: r.threads,
                        })
                    })
                    .map_err(|e| e.to_string())
            }
            Driver::C(e) => {
                let frame = dfinenet_ffi::dfn_frame {
                    timestamp_us: ts,
                    rgb: f.rgb.as_ptr(),
                    rgb_len: f.rgb.len(),
                    rgb_stride_bytes: 3 * w as usize,
                    width: w,
                    height: h,
                    depth_format: dfinenet_ffi::DFN_DEPTH_U16,
                    depth_scale: 5000.0,
                    depth: f.depth.as_ptr().cast(),
                    depth_len: f.depth.len(),
                    depth_stride_px: w as usize,
                    fx_px: intrinsics.fx_px,
                    fy_px: intrinsics.fy_px,
                    cx_px: intrinsics.cx_px,
                    cy_px: intrinsics.cy_px,
                };
                let dout = dfinenet_ffi::dfn_depth_out {
                    model_res: out.as_mut_ptr(),
                    model_res_len: out.len(),
                    sensor_res: std::ptr::null_mut(),
                    sensor_res_len: 0,
                };
                let mut result = std::mem::MaybeUninit::<dfinenet_ffi::dfn_frame_result>::uninit();
                // SAFETY: all pointers valid for the call.
                let status = unsafe { dfinenet_ffi::dfn_engine_process(*e, &frame, &dout, result.as_mut_ptr()) };
                if status == dfinenet_ffi::DFN_STATUS_OK {
                    Ok(None)
                } else {
                    // SAFETY: static string.
                    Err(unsafe { std::ffi::CStr::from_ptr(dfinenet_ffi::dfn_status_str(status)) }
                        .to_string_lossy()
                        .into_owned())
                }
            }
        }
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        if let Driver::C(e) = self {
            // SAFETY: a live handle, freed once.
            unsafe { dfinenet_ffi::dfn_engine_free(*e) };
        }
    }
}

/// Quantiles of one run.
#[derive(Serialize, Clone)]
struct RunStats {
    p50_ms: f64,
    p90_ms: f64,
    p99_ms: f64,
    p999_ms: f64,
    max_ms: f64,
    mean_ms: f64,
    jitter_std_ms: f64,
    /// Inside the two graphs (run concurrently), Rust API only.
    graphs_p50_ms: Option<f64>,
    graphs_p99_ms: Option<f64>,
    /// The pose refinement (direct alignment, on the calling thread), Rust API only.
    pose_refine_p50_ms: Option<f64>,
    pose_refine_p99_ms: Option<f64>,
    /// Our own stages: checks, resampling, normalisation, depth copy out, pose chaining; and
    /// the part of them before the graphs start.
    stages_p50_ms: Option<f64>,
    stages_p99_ms: Option<f64>,
    preprocess_p50_ms: Option<f64>,
    cpu_ms_per_frame: f64,
    /// Where the slow frames' time went (Rust API only).
    tail: Option<TailCauses>,
    verdict: String,
}

/// How often a thread of the frame was preempted, faulted or migrated: over the frames above
/// the run's p99, and over all frames, as fractions.
#[derive(Serialize, Clone, Default)]
struct TailCauses {
    slow_frames: usize,
    slow: ThreadShares,
    all: ThreadShares,
}

#[derive(Serialize, Clone, Default)]
struct ThreadShares {
    depth_preempted: f64,
    pose_preempted: f64,
    caller_preempted: f64,
    any_page_fault: f64,
    any_migrated: f64,
}

impl ThreadShares {
    fn of<'a>(frames: impl Iterator<Item = &'a FrameThreads>) -> Self {
        let (mut n, mut s) = (0usize, [0usize; 5]);
        for t in frames {
            n += 1;
            let all = [t.caller, t.depth, t.pose];
            let hits = [
                t.depth.involuntary_switches > 0,
                t.pose.involuntary_switches > 0,
                t.caller.involuntary_switches > 0,
                all.iter().any(|c| c.minor_faults + c.major_faults > 0),
                all.iter().any(|c| c.migrated),
            ];
            for (count, hit) in s.iter_mut().zip(hits) {
                *count += usize::from(hit);
            }
        }
        let f = |k: usize| if n == 0 { 0.0 } else { k as f64 / n as f64 };
        Self {
            depth_preempted: f(s[0]),
            pose_preempted: f(s[1]),
            caller_preempted: f(s[2]),
            any_page_fault: f(s[3]),
            any_migrated: f(s[4]),
        }
    }

    fn describe(&self) -> String {
        format!(
            "depth worker preempted {:.0} %, pose worker {:.0} %, caller {:.0} %, page faults {:.0} %, migrations {:.0} %",
            100.0 * self.depth_preempted,
            100.0 * self.pose_preempted,
            100.0 * self.caller_preempted,
            100.0 * self.any_page_fault,
            100.0 * self.any_migrated
        )
    }
}

#[derive(Serialize)]
struct Report {
    api: Api,
    pace: Pace,
    memory: Memory,
    /// The fixed arena (0 with `--memory system`) and how much of it was carved.
    fixed_memory_reserved_bytes: usize,
    fixed_memory_high_water_bytes: usize,
    depth_model: String,
    pose_model: String,
    /// The frames' sparse depth (`--sensor`).
    sparse_input: String,
    sensor: [u32; 2],
    depth_size: [u32; 2],
    warmup_frames: u64,
    frames: u64,
    /// Every run of `frames` frames, in order (one engine, warmed up once).
    runs: Vec<RunStats>,
    /// Median over the runs.
    p50_ms: f64,
    graphs_p50_ms: Option<f64>,
    p90_ms: f64,
    /// Worst over the runs.
    p99_ms: f64,
    graphs_p99_ms: Option<f64>,
    /// The pose refinement: median of the runs' p50, worst of their p99.
    pose_refine_p50_ms: Option<f64>,
    pose_refine_p99_ms: Option<f64>,
    /// Our own stages (pre- plus postprocessing): median of the runs' p50, worst of their p99.
    stages_p50_ms: Option<f64>,
    stages_p99_ms: Option<f64>,
    p999_ms: f64,
    max_ms: f64,
    /// Median over the runs.
    mean_ms: f64,
    jitter_std_ms: f64,
    jitter_p99_minus_p50_ms: f64,
    cpu_ms_per_frame: f64,
    peak_rss_mib: f64,
    budget_p99_ms: f64,
    /// Each run's p99 must be at most this for PASS (the budget less its headroom).
    pass_p99_ms: f64,
    verdict: String,
    machine: Machine,
    unix_time_s: u64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

fn worst(v: impl Iterator<Item = f64>) -> f64 {
    v.fold(0.0, f64::max)
}
/// A quantile of a stage histogram in ms; `None` when the API reported no stage timings.
fn quantile_ms(h: &Histogram<u64>, q: f64) -> Option<f64> {
    (!h.is_empty()).then(|| h.value_at_quantile(q) as f64 / 1000.0)
}

/// One measured run of `frames` frames.
fn measure(
    driver: &mut Driver,
    args: &Args,
    budget: &Budget,
    recorded: &[Recorded],
    ts: &mut u64,
    out: &mut [f32],
    frames: u64,
) -> Result<RunStats, Box<dyn std::error::Error>> {
    let (w, h) = (budget.sensor_width, budget.sensor_height);
    let period = Duration::from_secs_f64(1.0 / budget.camera_rate_hz);
    let mut hist = Histogram::<u64>::new_with_bounds(1, 60_000_000, 3)?;
    let mut graphs = Histogram::<u64>::new_with_bounds(1, 60_000_000, 3)?;
    let mut refine = Histogram::<u64>::new_with_bounds(1, 60_000_000, 3)?;
    let mut stages = Histogram::<u64>::new_with_bounds(1, 60_000_000, 3)?;
    let mut pre = Histogram::<u64>::new_with_bounds(1, 60_000_000, 3)?;
    let mut per_frame: Vec<(u64, FrameThreads)> = Vec::with_capacity(frames as usize);
    let cpu0 = process_cpu_seconds();
    let start = Instant::now();
    for k in 0..frames {
        if let Pace::Camera = args.pace {
            let due = start + period * k as u32;
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        *ts += period.as_micros() as u64;
        let t0 = Instant::now();
        let inside = driver.process(&recorded[k as usize % recorded.len()], w, h, *ts, out)?;
        let us = t0.elapsed().as_micros().max(1) as u64;
        hist.record(us)?;
        if let Some(Inside { graphs: g, refine: r, preprocess, postprocess, threads }) = inside {
            graphs.record(g.as_micros().max(1) as u64)?;
            refine.record(r.as_micros().max(1) as u64)?;
            stages.record((preprocess + postprocess).as_micros().max(1) as u64)?;
            pre.record(preprocess.as_micros().max(1) as u64)?;
            per_frame.push((us, threads));
        }
    }
    let cpu = process_cpu_seconds() - cpu0;
    let ms = |q: f64| hist.value_at_quantile(q) as f64 / 1000.0;
    let p99 = ms(0.99);
    let tail = (!per_frame.is_empty()).then(|| {
        let cut = hist.value_at_quantile(0.99);
        let slow: Vec<&FrameThreads> = per_frame.iter().filter(|(us, _)| *us > cut).map(|(_, t)| t).collect();
        TailCauses {
            slow_frames: slow.len(),
            slow: ThreadShares::of(slow.into_iter()),
            all: ThreadShares::of(per_frame.iter().map(|(_, t)| t)),
        }
    });
    let verdict = if args.smoke {
        "SMOKE (not judged)"
    } else if p99 <= budget.pass_p99_ms {
        "PASS"
    } else {
        "FAIL"
    };
    Ok(RunStats {
        p50_ms: ms(0.5),
        p90_ms: ms(0.9),
        p99_ms: p99,
        p999_ms: ms(0.999),
        max_ms: hist.max() as f64 / 1000.0,
        mean_ms: hist.mean() / 1000.0,
        jitter_std_ms: hist.stdev() / 1000.0,
        graphs_p50_ms: quantile_ms(&graphs, 0.5),
        graphs_p99_ms: quantile_ms(&graphs, 0.99),
        pose_refine_p50_ms: quantile_ms(&refine, 0.5),
        pose_refine_p99_ms: quantile_ms(&refine, 0.99),
        stages_p50_ms: quantile_ms(&stages, 0.5),
        stages_p99_ms: quantile_ms(&stages, 0.99),
        preprocess_p50_ms: quantile_ms(&pre, 0.5),
        cpu_ms_per_frame: 1000.0 * cpu / frames.max(1) as f64,
        tail,
        verdict: verdict.into(),
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let budget: Budget = serde_json::from_str(&std::fs::read_to_string(&args.config)?)?;
    let shipped = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join("models").join("dfinenet-rt");
    let depth = args.depth.clone().unwrap_or_else(|| shipped.join("depth.onnx"));
    let pose = args.pose.clone().unwrap_or_else(|| shipped.join("pose.onnx"));
    let (w, h) = (budget.sensor_width, budget.sensor_height);
    let frames = args.frames.unwrap_or(budget.frames);
    let runs = args.runs.unwrap_or(budget.runs).max(1);
    let recorded = record_with(w, h, 16, args.sensor)?;
    let mut driver = Driver::new(args.api, args.memory, &depth, &pose, args.pin, args.depth_threads)?;
    let (mw, mh) = driver.model_size();
    let mut out = vec![0.0f32; (mw * mh) as usize];
    let period = Duration::from_secs_f64(1.0 / budget.camera_rate_hz);
    let mut ts = 1_000_000u64;
    for k in 0..budget.warmup_frames {
        ts += period.as_micros() as u64;
        driver.process(&recorded[k as usize % recorded.len()], w, h, ts, &mut out)?;
    }
    let machine = Machine::probe();
    println!(
        "latency {:?} API, {:?} pace, {:?} memory, {}x{} -> depth {}x{}, {} runs of {} frames after {} warm-up, on {} ({} cores, {})",
        args.api,
        args.pace,
        args.memory,
        w,
        h,
        mw,
        mh,
        runs,
        frames,
        budget.warmup_frames,
        machine.cpu_model,
        machine.cores,
        machine.simd_flags.join(" ")
    );
    let mut all = Vec::with_capacity(runs as usize);
    for run in 1..=runs {
        let r = measure(&mut driver, &args, &budget, &recorded, &mut ts, &mut out, frames)?;
        println!(
            "  run {run}: p50 {:.2} ms  p90 {:.2}  p99 {:.2}  p99.9 {:.2}  max {:.2}  jitter σ {:.2}  CPU {:.2} ms/frame  {}",
            r.p50_ms, r.p90_ms, r.p99_ms, r.p999_ms, r.max_ms, r.jitter_std_ms, r.cpu_ms_per_frame, r.verdict
        );
        if let Some(t) = &r.tail {
            println!("    {} frames above p99: {}", t.slow_frames, t.slow.describe());
            println!("    all frames:            {}", t.all.describe());
        }
        all.push(r);
    }
    let med = |f: fn(&RunStats) -> f64| median(all.iter().map(f).collect());
    // a stage figure exists in every run or in none (it depends on the API only)
    let med_opt = |f: fn(&RunStats) -> Option<f64>| all.iter().map(f).collect::<Option<Vec<f64>>>().map(median);
    let worst_opt =
        |f: fn(&RunStats) -> Option<f64>| all.iter().map(f).collect::<Option<Vec<f64>>>().map(|v| worst(v.into_iter()));
    let p50 = med(|r| r.p50_ms);
    let p99 = worst(all.iter().map(|r| r.p99_ms));
    let judged = all.iter().all(|r| r.verdict == "PASS");
    let verdict = if args.smoke {
        "SMOKE (not judged)"
    } else if judged {
        "PASS"
    } else {
        "FAIL"
    };
    let graphs_p50 = med_opt(|r| r.graphs_p50_ms);
    let graphs_p99 = worst_opt(|r| r.graphs_p99_ms);
    let refine_p50 = med_opt(|r| r.pose_refine_p50_ms);
    let refine_p99 = worst_opt(|r| r.pose_refine_p99_ms);
    let preprocess_p50 = med_opt(|r| r.preprocess_p50_ms);
    let stages_p50 = med_opt(|r| r.stages_p50_ms);
    let stages_p99 = worst_opt(|r| r.stages_p99_ms);
    let report = Report {
        api: args.api,
        pace: args.pace,
        memory: args.memory,
        fixed_memory_reserved_bytes: dfinenet_runtime::memory::stats().reserved_bytes,
        fixed_memory_high_water_bytes: dfinenet_runtime::memory::stats().high_water_bytes,
        depth_model: depth.display().to_string(),
        pose_model: pose.display().to_string(),
        sparse_input: args.sensor.name(),
        sensor: [w, h],
        depth_size: [mw, mh],
        warmup_frames: budget.warmup_frames,
        frames,
        p50_ms: p50,
        graphs_p50_ms: graphs_p50,
        p90_ms: med(|r| r.p90_ms),
        p99_ms: p99,
        graphs_p99_ms: graphs_p99,
        pose_refine_p50_ms: refine_p50,
        pose_refine_p99_ms: refine_p99,
        stages_p50_ms: stages_p50,
        stages_p99_ms: stages_p99,
        p999_ms: worst(all.iter().map(|r| r.p999_ms)),
        max_ms: worst(all.iter().map(|r| r.max_ms)),
        mean_ms: med(|r| r.mean_ms),
        jitter_std_ms: med(|r| r.jitter_std_ms),
        jitter_p99_minus_p50_ms: p99 - p50,
        cpu_ms_per_frame: med(|r| r.cpu_ms_per_frame),
        peak_rss_mib: peak_rss_mib(),
        budget_p99_ms: budget.budget_p99_ms,
        pass_p99_ms: budget.pass_p99_ms,
        verdict: verdict.into(),
        machine,
        unix_time_s: std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs()),
        runs: all,
    };
    println!(
        "  over {} runs: p50 {:.2} ms (median)  p99 {:.2}  p99.9 {:.2}  max {:.2} (worst)",
        runs, report.p50_ms, report.p99_ms, report.p999_ms, report.max_ms
    );
    println!("  CPU {:.2} ms/frame, peak RSS {:.1} MiB", report.cpu_ms_per_frame, report.peak_rss_mib);
    if let (Some(p50), Some(p99)) = (report.pose_refine_p50_ms, report.pose_refine_p99_ms) {
        println!(
            "  of which pose refinement (direct alignment, beside the depth graph): p50 {p50:.2} ms, p99 {p99:.2} ms (worst run)"
        );
    }
    if let (Some(p50), Some(p99)) = (report.stages_p50_ms, report.stages_p99_ms) {
        let pre = preprocess_p50.unwrap_or(0.0);
        println!(
            "  of which our own stages (pre- and postprocessing): p50 {p50:.2} ms (preprocessing {pre:.2}), p99 {p99:.2} ms (worst run)"
        );
    }
    if report.fixed_memory_reserved_bytes > 0 {
        println!(
            "  fixed memory {:.1} MiB reserved, high-water {:.2} MiB",
            report.fixed_memory_reserved_bytes as f64 / 1048576.0,
            report.fixed_memory_high_water_bytes as f64 / 1048576.0
        );
    }
    println!(
        "  every run's p99 <= {:.1} ms (budget {:.1} ms less 20 % headroom): {}",
        budget.pass_p99_ms, budget.budget_p99_ms, verdict
    );
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")?;
    }
    if verdict == "FAIL" {
        std::process::exit(1);
    }
    Ok(())
}
