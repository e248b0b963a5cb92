//! What shared memory costs: frames → `dfinenet-service`'s loop → results over iceoryx2, on
//! the shipped model at 640×480. A service thread runs the same `Server` the binary runs; the
//! client (this thread) writes each recorded frame into a loaned slot (as a camera would,
//! not timed), then times publish → result in hand. Transport overhead = that round trip
//! minus the engine's own time for the frame (`timings.total_us` in the result).
//! Runs several times (default 5); reports p50/p99/p99.9/max of all three over all runs from
//! HDR histograms and each run's p99s, writes JSON, and prints PASS only if in every run the
//! overhead's p99 is within `--budget-overhead-p99-ms` and the round trip's p99 (the latency
//! a client of the service sees) within `--pass-round-trip-p99-ms`.
//!
//! `$CARGO_TARGET_DIR/release/transport` (after `cargo build --release --workspace --bins`).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use clap::Parser;
use dfinenet_benches::machine::Machine;
use dfinenet_benches::recorded::record;
use dfinenet_runtime::ModelSource;
use dfinenet_service::{Server, ServiceConfig};
use dfinenet_transport::protocol::DFN_DEPTH_U16;
use dfinenet_transport::{Client, ClientConfig, FrameInfo};
use hdrhistogram::Histogram;
use serde::Serialize;

#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

#[derive(Parser)]
#[command(about = "Round trip frame → result over iceoryx2 shared memory, minus the engine's time")]
struct Args {
    /// Folder with depth.onnx and pose.onnx (default: the shipped model).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Frame size, pixels.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Frame size, pixels.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Warm-up frames (not measured).
    #[arg(long, default_value_t = 30)]
    warmup: u64,
    /// Measured frames per run.
    #[arg(long, default_value_t = 1000)]
    frames: u64,
    /// Runs of `frames` frames each.
    #[arg(long, default_value_t = 5)]
    runs: u64,
    /// Budget for the transport overhead's p99, ms.
    #[arg(long, default_value_t = 1.0)]
    budget_overhead_p99_ms: f64,
    /// Each run's round-trip p99 must be within this, ms (the frame budget of
    /// `benches/latency_budget.json` less its headroom).
    #[arg(long, default_value_t = 26.4)]
    pass_round_trip_p99_ms: f64,
    /// Check that it runs; do not judge the figures.
    #[arg(long)]
    smoke: bool,
    /// Write the report as JSON here too.
    #[arg(long)]
    json: Option<PathBuf>,
}

#[derive(Serialize)]
struct Quantiles {
    p50_ms: f64,
    p99_ms: f64,
    p999_ms: f64,
    max_ms: f64,
    mean_ms: f64,
}

impl Quantiles {
    fn of(h: &Histogram<u64>) -> Self {
        let ms = |v: u64| v as f64 / 1000.0;
        Self {
            p50_ms: ms(h.value_at_quantile(0.5)),
            p99_ms: ms(h.value_at_quantile(0.99)),
            p999_ms: ms(h.value_at_quantile(0.999)),
            max_ms: ms(h.max()),
            mean_ms: h.mean() / 1000.0,
        }
    }
}

#[derive(Serialize)]
struct RunP99 {
    round_trip_p99_ms: f64,
    overhead_p99_ms: f64,
    max_ms: f64,
    verdict: String,
}

#[derive(Serialize)]
struct Report {
    model: String,
    sensor: [u32; 2],
    warmup_frames: u64,
    frames: u64,
    round_trip: Quantiles,
    engine: Quantiles,
    overhead: Quantiles,
    /// Each run's p99s and verdict.
    runs: Vec<RunP99>,
    budget_overhead_p99_ms: f64,
    pass_round_trip_p99_ms: f64,
    verdict: String,
    machine: Machine,
    unix_time_s: u64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let name = format!("dfinenet-bench/{}", std::process::id());
    let models = move |m: &Option<PathBuf>| match m {
        Some(d) => (ModelSource::path(d.join("depth.onnx")), ModelSource::path(d.join("pose.onnx"))),
        None => dfinenet_service::shipped::model_sources(),
    };
    let model_name =
        args.model.as_ref().map_or("models/dfinenet-rt (embedded)".to_string(), |d| d.display().to_string());

    // The service: its own thread (iceoryx2 ports stay on the thread that made them).
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = mpsc::channel();
    let service = {
        let (stop, name, model) = (stop.clone(), name.clone(), args.model.clone());
        std::thread::spawn(move || {
            let config = ServiceConfig { service_name: name, max_width: 1920, max_height: 1080, ..Default::default() };
            let mut server = match Server::new(&config, models(&model)) {
                Ok(s) => s,
                Err(e) => return ready_tx.send(Err(e.to_string())).unwrap_or(()),
            };
            let _ = ready_tx.send(Ok(()));
            while !stop.load(Ordering::Relaxed) {
                if let Err(e) = server.serve(Duration::from_millis(50)) {
                    eprintln!("serve: {e}");
                }
            }
        })
    };
    ready_rx.recv()?.map_err(|e| format!("service: {e}"))?;

    let recorded = record(args.width, args.height, 16)?;
    let mut client = Client::connect(&ClientConfig::new(&name, args.width, args.height, DFN_DEPTH_U16))?;
    let (w, h) = (f64::from(args.width), f64::from(args.height));
    let mut round_trip = Histogram::<u64>::new(3)?;
    let mut engine = Histogram::<u64>::new(3)?;
    let mut overhead = Histogram::<u64>::new(3)?;
    let mut runs = Vec::new();
    let mut k = 0u64;
    for run in 0..=args.runs.max(1) {
        // run 0 is the warm-up
        let (frames, measured) = if run == 0 { (args.warmup, false) } else { (args.frames, true) };
        let (mut rt_run, mut oh_run) = (Histogram::<u64>::new(3)?, Histogram::<u64>::new(3)?);
        for _ in 0..frames {
            let frame = &recorded[k as usize % recorded.len()];
            let mut slot = client.loan()?;
            slot.write_rgb(&frame.rgb)?;
            slot.write_depth_u16(&frame.depth)?;
            let info = FrameInfo {
                timestamp_us: 1_000_000 + 33_333 * k,
                fx_px: 517.3 * w / 640.0,
                fy_px: 516.5 * h / 480.0,
                cx_px: 318.6 * w / 640.0,
                cy_px: 255.3 * h / 480.0,
                depth_scale: 5000.0,
            };
            k += 1;
            let t0 = Instant::now();
            let seq = client.publish(slot, &info)?;
            let result = client.wait_result(seq, Duration::from_secs(5))?;
            let rt_us = t0.elapsed().as_micros() as u64;
            let header = result.header();
            if header.status != 0 {
                return Err(format!("frame {k}: status {}: {}", header.status, result.error()).into());
            }
            if measured {
                let engine_us = u64::from(header.result.timings.total_us);
                rt_run.record(rt_us.max(1))?;
                engine.record(engine_us.max(1))?;
                oh_run.record(rt_us.saturating_sub(engine_us).max(1))?;
            }
        }
        if measured {
            let (rt, oh) = (Quantiles::of(&rt_run), Quantiles::of(&oh_run));
            let pass = oh.p99_ms <= args.budget_overhead_p99_ms && rt.p99_ms <= args.pass_round_trip_p99_ms;
            let verdict = if args.smoke {
                "SMOKE (not judged)"
            } else if pass {
                "PASS"
            } else {
                "FAIL"
            };
            println!("  run {run}: round trip p99 {:.3} ms, overhead p99 {:.3} ms: {verdict}", rt.p99_ms, oh.p99_ms);
            runs.push(RunP99 {
                round_trip_p99_ms: rt.p99_ms,
                overhead_p99_ms: oh.p99_ms,
                max_ms: rt.max_ms,
                verdict: verdict.into(),
            });
            round_trip.add(&rt_run)?;
            overhead.add(&oh_run)?;
        }
    }
    stop.store(true, Ordering::Relaxed);
    drop(client);
    let _ = service.join();

    let overhead_q = Quantiles::of(&overhead);
    let verdict = if args.smoke {
        "SMOKE (not judged)"
    } else if runs.iter().all(|r| r.verdict == "PASS") {
        "PASS"
    } else {
        "FAIL"
    };
    let report = Report {
        model: model_name,
        sensor: [args.width, args.height],
        warmup_frames: args.warmup,
        frames: args.frames,
        round_trip: Quantiles::of(&round_trip),
        engine: Quantiles::of(&engine),
        overhead: overhead_q,
        runs,
        budget_overhead_p99_ms: args.budget_overhead_p99_ms,
        pass_round_trip_p99_ms: args.pass_round_trip_p99_ms,
        verdict: verdict.into(),
        machine: Machine::probe(),
        unix_time_s: std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs()),
    };
    println!(
        "transport over iceoryx2, {}x{} frames, {}, {} runs of {} frames after {} warm-up, on {} ({} cores), all runs:",
        args.width,
        args.height,
        report.model,
        report.runs.len(),
        args.frames,
        args.warmup,
        report.machine.cpu_model,
        report.machine.cores
    );
    for (what, q) in [("round trip", &report.round_trip), ("engine", &report.engine), ("overhead", &report.overhead)] {
        println!(
            "  {what:<10} p50 {:.3} ms  p99 {:.3}  p99.9 {:.3}  max {:.3}  mean {:.3}",
            q.p50_ms, q.p99_ms, q.p999_ms, q.max_ms, q.mean_ms
        );
    }
    println!(
        "  every run: overhead p99 <= {:.2} ms and round trip p99 <= {:.1} ms: {verdict}",
        args.budget_overhead_p99_ms, args.pass_round_trip_p99_ms
    );
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")?;
    }
    if verdict == "FAIL" {
        std::process::exit(1);
    }
    Ok(())
}
