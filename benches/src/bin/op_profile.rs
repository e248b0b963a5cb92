//! Per-op profile of both graphs in tract, as the engine loads and optimises them: time per
//! op type (nodes, ms, share) and the slowest nodes with their output shapes, on one thread.
//! Also flags what the model rules of the benchmark report forbid (a generic `Resize`, whose
//! output size is computed in the graph, or a 1-channel convolution at high resolution).
//! Prints Markdown; `--json` writes the numbers for `benches/ort/report.py`.
//!
//! Runs in the engine's fixed memory by default (docs/fixed-memory.md): with glibc malloc,
//! tract's large per-op outputs can be returned to the kernel and faulted in again on the next
//! run, which charges page faults to whichever op touches the fresh buffer first (a `Pad` or
//! a `Concat`) — a cost the engine does not pay. `--memory system` shows it.
//!
//! `$CARGO_TARGET_DIR/release/op_profile [--depth D --pose P] [--runs N] [--memory system] [--json out.json]`

use std::path::PathBuf;
use std::time::Duration;

use clap::{Parser, ValueEnum};
use dfinenet_benches::machine::Machine;
use dfinenet_runtime::memory::{FixedMemory, FixedScope, DEFAULT_BUDGET_BYTES};
use dfinenet_runtime::profile::{profile_graph, GraphProfile};
use dfinenet_runtime::{GraphKind, ModelSource};
use serde::Serialize;

// The product's allocator; `--memory system` reserves no arena, so it passes through.
#[global_allocator]
static ALLOC: FixedMemory = FixedMemory::system();

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Memory {
    /// The fixed arena, pre-faulted, as the engine runs by default.
    Fixed,
    /// The system allocator (glibc malloc).
    System,
}

#[derive(Parser)]
#[command(about = "Per-op time of the DFineNet-RT graphs in tract")]
struct Args {
    /// Depth graph (default: the shipped model).
    #[arg(long)]
    depth: Option<PathBuf>,
    /// Pose graph (default: the shipped model).
    #[arg(long)]
    pose: Option<PathBuf>,
    /// Untimed runs first.
    #[arg(long, default_value_t = 20)]
    warmup: usize,
    /// Timed runs (medians over these).
    #[arg(long, default_value_t = 100)]
    runs: usize,
    /// Slowest nodes listed per graph.
    #[arg(long, default_value_t = 12)]
    top: usize,
    /// Pin the profiling thread to this core.
    #[arg(long, default_value_t = 0)]
    core: usize,
    /// Threads tract splits its matrix products over (a pool of this many; 1: none).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Where tract's tensors live while profiling.
    #[arg(long, value_enum, default_value_t = Memory::Fixed)]
    memory: Memory,
    /// Write the profile as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

#[derive(Serialize)]
struct NodeJson {
    name: String,
    op: String,
    output_shape: String,
    median_ms: f64,
    min_ms: f64,
}

#[derive(Serialize)]
struct OpJson {
    op: String,
    nodes: usize,
    ms: f64,
    share: f64,
}

#[derive(Serialize)]
struct GraphJson {
    graph: String,
    runs: usize,
    run_median_ms: f64,
    node_total_ms: f64,
    by_op: Vec<OpJson>,
    nodes: Vec<NodeJson>,
    warnings: Vec<String>,
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn shipped(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join("models").join("dfinenet-rt").join(name)
}

/// What the graph-shape rules of the report forbid, found in the optimised graph.
fn warnings(p: &GraphProfile) -> Vec<String> {
    let mut w = Vec::new();
    for n in &p.nodes {
        // tract lowers a Resize with constant scales to its own upsampling op; a node still
        // called "Resize" after optimisation is the generic, slow path.
        if n.op == "Resize" {
            w.push(format!(
                "{}: generic Resize ({} , {:.2} ms): export with constant scales",
                n.name,
                n.output_shape,
                ms(n.median)
            ));
        }
        // A convolution lowered to a matrix product has output [1, 1, channels, pixels]; a
        // direct one keeps NCHW.
        let dims: Vec<usize> = n.output_shape.split(',').filter_map(|d| d.parse().ok()).collect();
        let (channels, pixels) = match dims[..] {
            [1, 1, c, p] if n.op.contains("MatMul") => (c, p),
            [1, c, h, w_] if n.op.contains("Conv") => (c, h * w_),
            _ => (0, 0),
        };
        if channels == 1 && pixels >= 120 * 160 {
            w.push(format!("{}: 1-channel {} over {pixels} pixels ({:.2} ms)", n.name, n.op, ms(n.median)));
        }
    }
    w
}

fn to_json(p: &GraphProfile) -> GraphJson {
    let total = ms(p.node_total());
    GraphJson {
        graph: p.graph.to_string(),
        runs: p.runs,
        run_median_ms: ms(p.run_median),
        node_total_ms: total,
        by_op: p
            .by_op()
            .into_iter()
            .map(|(op, nodes, d)| OpJson { op, nodes, ms: ms(d), share: if total > 0.0 { ms(d) / total } else { 0.0 } })
            .collect(),
        nodes: p
            .nodes
            .iter()
            .map(|n| NodeJson {
                name: n.name.clone(),
                op: n.op.clone(),
                output_shape: n.output_shape.clone(),
                median_ms: ms(n.median),
                min_ms: ms(n.min),
            })
            .collect(),
        warnings: warnings(p),
    }
}

fn print_markdown(g: &GraphJson, top: usize) {
    println!(
        "### {} graph: {:.2} ms per run (median of {}), nodes sum to {:.2} ms\n",
        g.graph, g.run_median_ms, g.runs, g.node_total_ms
    );
    println!("| op | nodes | ms | share |\n|---|---:|---:|---:|");
    for o in &g.by_op {
        println!("| {} | {} | {:.2} | {:.0} % |", o.op, o.nodes, o.ms, 100.0 * o.share);
    }
    let mut slowest: Vec<&NodeJson> = g.nodes.iter().collect();
    slowest.sort_by(|a, b| b.median_ms.total_cmp(&a.median_ms));
    println!("\nslowest nodes:\n\n| node | op | output | ms | share |\n|---|---|---|---:|---:|");
    for n in slowest.into_iter().take(top) {
        let share = if g.node_total_ms > 0.0 { 100.0 * n.median_ms / g.node_total_ms } else { 0.0 };
        println!("| {} | {} | {} | {:.3} | {:.1} % |", n.name, n.op, n.output_shape, n.median_ms, share);
    }
    if g.warnings.is_empty() {
        println!("\nshape rules: no generic Resize, no high-resolution 1-channel convolution\n");
    } else {
        println!("\nshape rules broken:\n");
        for w in &g.warnings {
            println!("- {w}");
        }
        println!();
    }
}

/// Pins the calling thread (`sched_setaffinity`), so the profile is one core's.
fn pin_to_core(core: usize) {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET stays inside it for core < 1024.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(core % 1024, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            eprintln!("op_profile: could not pin to core {core}; profiling unpinned");
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let machine = Machine::probe(); // before pinning, which narrows the CPUs it sees
                                    // before pinning too: threads inherit the CPUs of the thread that starts them
    let pool = (args.threads > 1).then(|| tract_linalg::multithread::Executor::multithread(args.threads));
    if pool.is_some() {
        // as the engine's depth pool does (runtime/src/depth_pool.rs): products only
        tract_linalg::multithread::set_threading_element_threshold(usize::MAX);
    }
    pin_to_core(args.core);
    let depth = args.depth.unwrap_or_else(|| shipped("depth.onnx"));
    let pose = args.pose.unwrap_or_else(|| shipped("pose.onnx"));
    println!(
        "{} ({} cores, {}), kernel {}\n",
        machine.cpu_model,
        machine.cores,
        machine.simd_flags.join(" "),
        machine.kernel
    );
    let _scope = match args.memory {
        Memory::Fixed => {
            dfinenet_runtime::memory::reserve(DEFAULT_BUDGET_BYTES)?;
            Some(FixedScope::enter())
        }
        Memory::System => None,
    };
    println!("memory: {:?}, tract threads: {}\n", args.memory, args.threads);
    let mut graphs = Vec::new();
    for (kind, path) in [(GraphKind::Depth, &depth), (GraphKind::Pose, &pose)] {
        let profile = || profile_graph(kind, &ModelSource::path(path), args.warmup, args.runs);
        let p = if let Some(pool) = &pool {
            tract_linalg::multithread::multithread_tract_scope(pool.clone(), profile)?
        } else {
            profile()?
        };
        let g = to_json(&p);
        print_markdown(&g, args.top);
        graphs.push(g);
    }
    if let Some(out) = args.json {
        std::fs::write(&out, serde_json::to_string_pretty(&graphs)?)?;
    }
    Ok(())
}
