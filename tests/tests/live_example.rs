//! The live example of examples/live: the C++ camera (`camera.cpp`, through `dfn_client_*`)
//! plays a simulated TUM folder at its recorded rate into a running service while the C
//! planner (`planner.c`, through `dfn_observer_*`) prints every result; both built against
//! libdfinenet.a as a user builds them. Then the bad cases a newcomer meets: no service,
//! frames larger than the service's sensor, and the service killed under the planner.
//!
//! The service is this test program itself in a child process (the ignored test
//! `service_child`), running `dfinenet_service::Server` on the fixture models.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use dfinenet_sim::{Camera, SequenceConfig};
use dfinenet_test_support::c_build::{compile, static_library, workspace};
use dfinenet_test_support::service_process::{start_self_as_service, unique_name};

// The service child's engine reserves fixed memory, as the service binary does.
#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

dfinenet_test_support::service_child_test!();

/// Both example programs, built once per test.
fn programs(dir: &Path) -> (PathBuf, PathBuf) {
    let lib = static_library();
    let examples = workspace().join("examples/live");
    let camera = dir.join("dfinenet_camera");
    let planner = dir.join("dfinenet_planner");
    let camera_src = examples.join("camera.cpp");
    let planner_src = examples.join("planner.c");
    compile("g++", "c++17", &[camera_src.to_str().unwrap()], &["-lstb"], &camera, &lib);
    compile("gcc", "c11", &[planner_src.to_str().unwrap()], &["-lm"], &planner, &lib);
    (camera, planner)
}

/// A simulated 12-frame, 160×120 TUM folder at 30 Hz.
fn sequence(dir: &Path) -> PathBuf {
    let out = dir.join("room");
    let camera = Camera { width: 160, height: 120, fx: 130.0, fy: 130.0, cx: 79.5, cy: 59.5 };
    let config = SequenceConfig { frames: 12, camera, sensors: vec![], threads: 1, ..Default::default() };
    dfinenet_sim::generate(config, &out, &|_| {}).unwrap();
    out
}

fn output(cmd: &mut Command) -> (bool, String, String) {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    let (stdout, stderr) =
        (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned());
    eprintln!("{cmd:?}: {}\n{stdout}{stderr}", out.status);
    (out.status.success(), stdout, stderr)
}

#[test]
fn camera_and_planner_run_against_a_live_service() {
    let dir = tempfile::tempdir().unwrap();
    let (camera, planner) = programs(dir.path());
    let folder = sequence(dir.path());
    let name = unique_name("live");

    // No service yet: a clear message, no hang.
    let (ok, _, err) = output(Command::new(&camera).arg(&name).arg(&folder));
    assert!(!ok && err.contains("cannot connect"), "{err}");

    let mut service = start_self_as_service(&name, None);
    let planner_run = Command::new(&planner).args([name.as_str(), "12"]).stdout(Stdio::piped()).spawn().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let (ok, out, _) = output(Command::new(&camera).arg(&name).arg(&folder));
    assert!(ok, "camera failed: {out}");
    assert!(out.contains("camera: 12 answered, 0 refused"), "{out}");
    assert!(out.contains("end-to-end"), "{out}");
    let planned = planner_run.wait_with_output().unwrap();
    let planned = String::from_utf8_lossy(&planned.stdout);
    eprintln!("planner:\n{planned}");
    assert!(planned.matches(": t = [").count() >= 10, "the planner saw too few results:\n{planned}");

    // The service dies under a waiting planner: it says so instead of timing out for ever.
    let planner_run = Command::new(&planner).args([name.as_str(), "1000"]).stderr(Stdio::piped()).spawn().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    service.kill_9();
    let gone = planner_run.wait_with_output().unwrap();
    let gone_err = String::from_utf8_lossy(&gone.stderr);
    assert_eq!(gone.status.code(), Some(3), "{gone_err}");
    assert!(gone_err.contains("stopped or died"), "{gone_err}");
}

#[test]
fn frames_larger_than_the_service_sensor_are_refused_with_a_reason() {
    let dir = tempfile::tempdir().unwrap();
    let (camera, _) = programs(dir.path());
    let folder = sequence(dir.path());
    let name = unique_name("live-small");
    let _service = start_self_as_service(&name, Some(100));
    let (ok, out, _) = output(Command::new(&camera).arg(&name).arg(&folder).args(["depth.txt", "3"]));
    assert!(ok, "{out}");
    assert!(out.contains("refused") && out.contains("max_width"), "{out}");
    assert!(out.contains("camera: 0 answered, 3 refused"), "{out}");
}
