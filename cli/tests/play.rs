//! `dfinenet play` against a running service: a simulated TUM folder played at its recorded
//! rate comes back as depth PNGs, a trajectory and timings with the end-to-end latency; with
//! no service it says how to start one. The service is this test program itself in a child
//! process (the ignored test `service_child`) on the fixture models.

use std::path::Path;
use std::process::{Command, Output};

use dfinenet_sim::{Camera, SequenceConfig};
use dfinenet_test_support::service_process::{start_self_as_service, unique_name};

// The service child's engine reserves fixed memory, as the service binary does.
#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

dfinenet_test_support::service_child_test!();

fn play(input: &Path, out: &Path, name: &str) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dfinenet"))
        .args(["play", "--service-name", name, "--corrupt", "paper", "--input"])
        .arg(input)
        .arg("--out")
        .arg(out)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap()
}

#[test]
fn play_writes_what_the_service_answered() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("seq");
    let camera = Camera { width: 160, height: 120, fx: 130.0, fy: 130.0, cx: 79.5, cy: 59.5 };
    let config = SequenceConfig { frames: 10, camera, sensors: vec![], threads: 1, ..Default::default() };
    dfinenet_sim::generate(config, &input, &|_| {}).unwrap();
    let name = unique_name("play");

    let absent = play(&input, &dir.path().join("absent"), &name);
    assert!(!absent.status.success());
    let err = String::from_utf8_lossy(&absent.stderr);
    assert!(err.contains("start it first"), "{err}");

    let _service = start_self_as_service(&name, None);
    let out = dir.path().join("out");
    let played = play(&input, &out, &name);
    let stdout = String::from_utf8_lossy(&played.stdout);
    assert!(played.status.success(), "{stdout}{}", String::from_utf8_lossy(&played.stderr));
    assert!(stdout.contains("played 10 frames") && stdout.contains("10 answered"), "{stdout}");

    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("play.json")).unwrap()).unwrap();
    assert_eq!(summary["answered"], 10);
    assert!(summary["end_to_end_ms"]["p50"].as_f64().unwrap() > 0.0);
    let trajectory = std::fs::read_to_string(out.join("trajectory.txt")).unwrap();
    assert_eq!(trajectory.lines().filter(|l| !l.starts_with('#')).count(), 10);
    let timings = std::fs::read_to_string(out.join("timings.csv")).unwrap();
    assert!(timings.starts_with("timestamp,status,") && timings.lines().count() == 11, "{timings}");
    let depth = std::fs::read_to_string(out.join("depth.txt")).unwrap();
    for line in depth.lines().filter(|l| !l.starts_with('#')) {
        let file = line.split_whitespace().nth(1).unwrap();
        assert!(out.join(file).exists(), "{file}");
    }
}
