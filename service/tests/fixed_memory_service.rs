//! Fixed memory, proven for the service loop (design §8): this process runs a `Server` (the
//! code `dfinenet-service` runs) and a child process — this same program in the client role —
//! publishes frames over iceoryx2 and waits for each result. After a warm-up, 10 000 frames
//! are received, run through the engine in place, answered with a loaned result sample and
//! notified, with **no** call into the system allocator (iceoryx2's loans and tract's tensors
//! come from the fixed arena), and the arena's high-water mark after 1 000 frames equals the
//! one after 10 000.

mod common;

use std::process::Command;
use std::time::Duration;

use dfinenet_runtime::memory::{CountingAllocator, FixedMemory};
use dfinenet_runtime::ModelSource;
use dfinenet_service::{Server, ServiceConfig};
use dfinenet_test_support::{model, Reference};

#[global_allocator]
static ALLOC: FixedMemory<CountingAllocator> = FixedMemory::new(CountingAllocator::system());

const WARMUP: u64 = 50;
const FRAMES: u64 = 10_000;
const ROLE: &str = "DFN_FIXED_MEMORY_SERVICE_CLIENT";

/// The child: publishes WARMUP + FRAMES frames, one at a time, each waited for.
fn client(name: &str) {
    let r = Reference::load();
    let mut client = common::connect(name);
    for k in 0..(WARMUP + FRAMES) as usize {
        let seq = common::publish(&mut client, &r, k);
        let got = client.wait_result(seq, Duration::from_secs(10)).unwrap_or_else(|e| panic!("frame {k}: {e}"));
        assert_eq!(got.header().status, 0, "frame {k}: {}", got.error());
    }
}

/// Minor page faults of this process so far (getrusage).
fn minor_page_faults() -> i64 {
    // SAFETY: getrusage writes one rusage into the zeroed local.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: valid pointer to a local rusage.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    usage.ru_minflt
}

fn main() {
    if let Ok(name) = std::env::var(ROLE) {
        client(&name);
        return;
    }
    let name = common::unique_name("fixed-memory");
    let config = ServiceConfig { service_name: name.clone(), pin_workers: false, ..Default::default() };
    let models = (ModelSource::path(model("depth.onnx")), ModelSource::path(model("pose.onnx")));
    let mut server = Server::new(&config, models).unwrap_or_else(|e| panic!("server: {e}"));
    let mut child = Command::new(std::env::current_exe().unwrap()).env(ROLE, &name).spawn().unwrap();

    let serve_until = |server: &mut Server, n: u64| {
        while server.stats().frames_ok + server.stats().frames_refused < n {
            server.serve(Duration::from_millis(100)).unwrap_or_else(|e| panic!("serve: {e}"));
        }
    };
    serve_until(&mut server, WARMUP);
    let after_warmup = server.memory_stats();

    let faults_before = minor_page_faults();
    CountingAllocator::arm();
    serve_until(&mut server, WARMUP + 1_000);
    let at_1000 = server.memory_stats();
    serve_until(&mut server, WARMUP + FRAMES);
    let counts = CountingAllocator::disarm();
    let faults = minor_page_faults() - faults_before;
    let at_end = server.memory_stats();

    assert!(child.wait().unwrap().success(), "the client process failed");
    let stats = server.stats();
    println!("system allocator calls over {FRAMES} served frames after warm-up: {counts:?}");
    println!("after warm-up:     {after_warmup:?}");
    println!("after 1000 frames: {at_1000:?}");
    println!("after {FRAMES} frames: {at_end:?}");
    println!("service stats: {stats:?}");
    println!("minor page faults of this process over the {FRAMES} frames: {faults} (pools pre-faulted at start-up)");
    assert_eq!((stats.frames_ok, stats.frames_refused), (WARMUP + FRAMES, 0));
    assert_eq!(counts.allocs, 0, "the service loop called the system allocator");
    assert_eq!(counts.frees, 0, "the service loop freed into the system allocator");
    assert_eq!(at_end.overflow_allocations, 0);
    assert_eq!(at_1000.high_water_bytes, at_end.high_water_bytes, "the pool kept growing after 1000 frames");
    assert!(at_end.pool_allocations > at_1000.pool_allocations, "nothing came from the pool");
    println!("fixed_memory_service: ok");
}
