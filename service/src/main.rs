//! `dfinenet-service`: the DFineNet engine as a process beside the camera driver and the
//! planners. Frames in and results out over iceoryx2 shared memory (no daemon needed);
//! exits cleanly on SIGTERM/SIGINT within a second.
//!
//! ```text
//! dfinenet-service                          # shipped model, service "dfinenet/default"
//! dfinenet-service --config service.toml --service-name cam0 --cpu 1
//! dfinenet-service --print-config > service.toml
//! ```

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use dfinenet_runtime::memory::FixedMemory;
use dfinenet_runtime::ModelSource;
use dfinenet_service::{config::ConfigError, shipped, Server, ServiceConfig};

// The product's allocator: the frame path draws from the fixed arena (design §8).
#[global_allocator]
static ALLOC: FixedMemory = FixedMemory::system();

/// Command line; every flag overrides the config file's key of the same name.
#[derive(Debug, Parser)]
#[command(name = "dfinenet-service", version, about = "DFineNet depth and ego-motion over iceoryx2 shared memory")]
struct Args {
    /// TOML config file (keys as printed by --print-config).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Base service name (frames: <name>/frames, results: <name>/results).
    #[arg(long)]
    service_name: Option<String>,
    /// Folder holding depth.onnx and pose.onnx (default: the shipped model, embedded).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Largest frame accepted, pixels: WIDTHxHEIGHT.
    #[arg(long, value_parser = parse_size)]
    max_size: Option<(u32, u32)>,
    /// Clients that may publish at once.
    #[arg(long)]
    max_clients: Option<usize>,
    /// Do not pin the engine's two workers.
    #[arg(long)]
    no_pin: bool,
    /// Threads for the depth graph (1: the depth worker alone; default 2, both cores).
    #[arg(long)]
    depth_threads: Option<usize>,
    /// Pin the service loop to this core.
    #[arg(long)]
    cpu: Option<usize>,
    /// SCHED_FIFO priority (1–99) for the service loop.
    #[arg(long)]
    rt_priority: Option<i32>,
    /// Frame → result latency budget, ms.
    #[arg(long)]
    latency_budget_ms: Option<f64>,
    /// Fixed memory, MiB (0: system allocator).
    #[arg(long)]
    memory_budget_mib: Option<usize>,
    /// Seconds between statistics lines (0: none).
    #[arg(long)]
    stats_interval_s: Option<f64>,
    /// Log filter, e.g. "info" or "debug" (RUST_LOG wins when set).
    #[arg(long)]
    log_level: Option<String>,
    /// Print the effective config as TOML and exit.
    #[arg(long)]
    print_config: bool,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s.split_once(['x', 'X']).ok_or("expected WIDTHxHEIGHT, e.g. 640x480")?;
    Ok((w.parse().map_err(|e| format!("width: {e}"))?, h.parse().map_err(|e| format!("height: {e}"))?))
}

fn effective_config(args: &Args) -> Result<ServiceConfig, ConfigError> {
    let mut c = match &args.config {
        Some(path) => ServiceConfig::from_file(path)?,
        None => ServiceConfig::default(),
    };
    if let Some(v) = &args.service_name {
        c.service_name.clone_from(v);
    }
    if let Some(dir) = &args.model {
        c.depth_model = Some(dir.join("depth.onnx"));
        c.pose_model = Some(dir.join("pose.onnx"));
    }
    if let Some((w, h)) = args.max_size {
        (c.max_width, c.max_height) = (w, h);
    }
    if let Some(v) = args.max_clients {
        c.max_clients = v;
    }
    if args.no_pin {
        c.pin_workers = false;
    }
    if let Some(v) = args.depth_threads {
        c.depth_threads = v;
    }
    if args.cpu.is_some() {
        c.service_cpu = args.cpu;
    }
    if args.rt_priority.is_some() {
        c.realtime_priority = args.rt_priority;
    }
    if let Some(v) = args.latency_budget_ms {
        c.latency_budget_ms = v;
    }
    if let Some(v) = args.memory_budget_mib {
        c.memory_budget_mib = v;
    }
    if let Some(v) = args.stats_interval_s {
        c.stats_interval_s = v;
    }
    if let Some(v) = &args.log_level {
        c.log_level.clone_from(v);
    }
    c.validate()?;
    Ok(c)
}

/// Pins the calling thread and raises its priority as configured; refusals are logged, the
/// service runs on without them.
fn apply_scheduling(config: &ServiceConfig) {
    if let Some(cpu) = config.service_cpu {
        let core = core_affinity::CoreId { id: cpu };
        if core_affinity::set_for_current(core) {
            log::info!("service loop pinned to core {cpu}");
        } else {
            log::warn!("could not pin the service loop to core {cpu}; running unpinned");
        }
    }
    if let Some(priority) = config.realtime_priority {
        let param = libc::sched_param { sched_priority: priority };
        // SAFETY: plain syscall on this thread (pid 0) with a valid sched_param.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc == 0 {
            log::info!("service loop runs SCHED_FIFO priority {priority}");
        } else {
            log::warn!(
                "SCHED_FIFO priority {priority} refused ({}); needs CAP_SYS_NICE or an rtprio limit",
                std::io::Error::last_os_error()
            );
        }
    }
}

fn main() -> ExitCode {
    let args = Args::parse();
    let config = match effective_config(&args) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("dfinenet-service: {e}");
            return ExitCode::from(2);
        }
    };
    if args.print_config {
        print!("{}", config.to_toml());
        return ExitCode::SUCCESS;
    }
    env_logger::Builder::new().parse_filters(&config.log_level).parse_default_env().format_timestamp_millis().init();

    apply_scheduling(&config);
    let models = match (&config.depth_model, &config.pose_model) {
        (Some(d), Some(p)) => (ModelSource::path(d), ModelSource::path(p)),
        _ => shipped::model_sources(),
    };
    let started = Instant::now();
    let mut server = match Server::new(&config, models) {
        Ok(s) => s,
        Err(e) => {
            log::error!("cannot start: {e}");
            return ExitCode::FAILURE;
        }
    };
    let (dw, dh) = server.engine().depth_size();
    let m = server.memory_stats();
    log::info!(
        "serving '{}' (frames up to {}x{}, depth {dw}x{dh}, budget {} ms) after {:.1} s; fixed memory {} MiB \
         reserved, {:.2} MiB high-water after warm-up",
        config.service_name,
        config.max_width,
        config.max_height,
        config.latency_budget_ms,
        started.elapsed().as_secs_f64(),
        m.reserved_bytes >> 20,
        m.high_water_bytes as f64 / (1 << 20) as f64
    );
    let outcome = server.run(Duration::from_secs_f64(config.stats_interval_s));
    let stop = Instant::now();
    server.log_stats();
    drop(server);
    match outcome {
        Ok(()) => {
            log::info!("stopped on request ({:.0} ms to shut down)", stop.elapsed().as_secs_f64() * 1e3);
            ExitCode::SUCCESS
        }
        Err(e) => {
            log::error!("stopping: {e}");
            ExitCode::FAILURE
        }
    }
}
