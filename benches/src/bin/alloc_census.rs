//! How many times the frame path calls the system allocator, and how much it asks for:
//! the whole `Engine::process`, and the depth graph alone (frames after
//! `drop_previous_frame` run no pose graph). Our own code allocates nothing (see the
//! `no_alloc_frame_path` test), so with `--memory system` what this counts is tract's per-op
//! output tensors; with `--memory fixed` (the engine's default) it counts what still reaches
//! the system allocator — zero is the claim (design §8).
//!
//! `alloc_census --frames 200 --memory system` (binary in the shared target's release/ or debug/)

use std::path::PathBuf;

use clap::Parser;
use clap::ValueEnum;
use dfinenet_runtime::memory::{AllocCounts, CountingAllocator, FixedMemory};
use dfinenet_runtime::{DepthOut, Engine, EngineConfig, ModelSource};
use dfinenet_test_support::{model, SyntheticFrame};

/// The product's allocator over a counter: what the pool does not serve is counted.
#[global_allocator]
static GLOBAL: FixedMemory<CountingAllocator> = FixedMemory::new(CountingAllocator::system());

/// Where tract's per-frame tensors come from.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum Memory {
    /// The fixed arena the engine reserves at init (the default engine config).
    Fixed,
    /// The system allocator (no reservation).
    System,
}

#[derive(Parser)]
#[command(about = "Counts system-allocator calls per frame on the engine's frame path")]
struct Args {
    /// Depth graph (default: the test fixture).
    #[arg(long)]
    depth: Option<PathBuf>,
    /// Pose graph (default: the test fixture).
    #[arg(long)]
    pose: Option<PathBuf>,
    /// Sensor width, pixels.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Sensor height, pixels.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Frames measured (after 10 warm-up frames).
    #[arg(long, default_value_t = 100)]
    frames: u64,
    /// Fixed memory (the engine's default) or the system allocator.
    #[arg(long, value_enum, default_value = "system")]
    memory: Memory,
    /// Threads for the depth graph (`EngineConfig::depth_threads`).
    #[arg(long, default_value_t = dfinenet_runtime::DEFAULT_DEPTH_THREADS)]
    depth_threads: usize,
    /// Write the figures as JSON here too.
    #[arg(long)]
    json: Option<PathBuf>,
}

fn per_frame(c: AllocCounts, frames: u64) -> serde_json::Value {
    let f = frames.max(1) as f64;
    serde_json::json!({
        "allocs_per_frame": c.allocs as f64 / f,
        "frees_per_frame": c.frees as f64 / f,
        "bytes_per_frame": c.bytes as f64 / f,
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let depth = args.depth.unwrap_or_else(|| model("depth.onnx"));
    let pose = args.pose.unwrap_or_else(|| model("pose.onnx"));
    let mut config = EngineConfig::new(ModelSource::path(&depth), ModelSource::path(&pose));
    config.depth_threads = args.depth_threads;
    if let Memory::System = args.memory {
        config.memory_budget_bytes = None;
    }
    let mut engine = Engine::new(config)?;
    let (w, h) = engine.depth_size();
    let mut out = vec![0.0f32; (w * h) as usize];
    let frames: Vec<SyntheticFrame> = (0..8).map(|k| SyntheticFrame::new(args.width, args.height, k)).collect();
    let mut ts = 0u64;
    let mut run = |engine: &mut Engine, n: u64, depth_only: bool| -> Result<(), Box<dyn std::error::Error>> {
        for k in 0..n {
            ts += 33_333;
            if depth_only {
                engine.drop_previous_frame();
            }
            let f = &frames[(k % frames.len() as u64) as usize];
            engine.process(&f.frame(ts), &mut DepthOut { model_res: &mut out, sensor_res: None })?;
        }
        Ok(())
    };
    run(&mut engine, 10, false)?;
    CountingAllocator::arm();
    run(&mut engine, args.frames, false)?;
    let whole = CountingAllocator::disarm();
    run(&mut engine, 10, true)?;
    CountingAllocator::arm();
    run(&mut engine, args.frames, true)?;
    let depth_only = CountingAllocator::disarm();

    let report = serde_json::json!({
        "depth_model": depth.display().to_string(),
        "pose_model": pose.display().to_string(),
        "sensor": [args.width, args.height],
        "depth_size": [w, h],
        "pose_size": engine.pose_size(),
        "frames": args.frames,
        "memory": format!("{:?}", args.memory).to_lowercase(),
        "fixed_memory_reserved_bytes": engine.memory_stats().reserved_bytes,
        "fixed_memory_high_water_bytes": engine.memory_stats().high_water_bytes,
        "whole_frame": per_frame(whole, args.frames),
        "depth_graph_frame": per_frame(depth_only, args.frames),
    });
    println!(
        "allocation census, {} frames after 10 warm-up, sensor {}x{}, {:?} memory: system-allocator calls",
        args.frames, args.width, args.height, args.memory
    );
    println!("  depth {}  pose {}", depth.display(), pose.display());
    for (name, c) in [("whole frame (depth + pose)", whole), ("depth graph only", depth_only)] {
        let f = args.frames.max(1) as f64;
        println!(
            "  {name:<28} {:>8.1} allocs/frame {:>8.1} frees/frame {:>12.0} bytes/frame",
            c.allocs as f64 / f,
            c.frees as f64 / f,
            c.bytes as f64 / f
        );
    }
    let m = engine.memory_stats();
    if m.reserved_bytes > 0 {
        println!(
            "  fixed memory: {:.1} MiB reserved, high-water {:.2} MiB, peak in use {:.2} MiB, {} overflow(s)",
            m.reserved_bytes as f64 / 1048576.0,
            m.high_water_bytes as f64 / 1048576.0,
            m.peak_in_use_bytes as f64 / 1048576.0,
            m.overflow_allocations
        );
    }
    if let Some(path) = args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")?;
    }
    Ok(())
}
