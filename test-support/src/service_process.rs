//! A `dfinenet-service` beside a test: a child process (killed with SIGKILL when dropped, like
//! a crash) whose log lines the test can wait for, a client for the reference frames, and
//! what the in-process engine makes of the same frames, to compare results against.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

use dfinenet_abi::{dfn_frame_result, DFN_DEPTH_U16};
use dfinenet_runtime::DepthOut;
use dfinenet_transport::{Client, ClientConfig, FrameInfo};

use crate::{fixture_engine, fixtures_dir, Reference};

/// A unique service name per test and process (tests run in parallel).
pub fn unique_name(test: &str) -> String {
    format!("dfinenet-test/{}/{test}", std::process::id())
}

/// The `dfinenet-service` flags that serve `name` from the fixture models, unpinned, quiet.
pub fn fixture_service_args(name: &str) -> Vec<String> {
    let models = fixtures_dir().join("models").display().to_string();
    ["--service-name", name, "--no-pin", "--stats-interval-s", "0", "--log-level", "info", "--model", &models]
        .map(str::to_owned)
        .to_vec()
}

/// A running service process; killed (SIGKILL) when dropped.
pub struct ServiceProcess {
    /// The process.
    pub child: Child,
    /// Its stderr, line by line.
    pub log: Receiver<String>,
    /// The service name it serves.
    pub name: String,
}

impl ServiceProcess {
    /// Spawns `command` (stderr captured) and waits until it logs "serving".
    pub fn start(mut command: Command, name: &str) -> Self {
        let mut child = command.stderr(Stdio::piped()).stdout(Stdio::null()).spawn().expect("spawn the service");
        let stderr = child.stderr.take().unwrap();
        let (tx, log) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                eprintln!("[service] {line}");
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let me = Self { child, log, name: name.to_string() };
        me.wait_for_log("serving", Duration::from_secs(60));
        me
    }

    /// Waits for a log line containing `needle`; panics after `timeout`.
    pub fn wait_for_log(&self, needle: &str, timeout: Duration) -> String {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.log.recv_timeout(left) {
                Ok(line) if line.contains(needle) => return line,
                Ok(_) => {}
                Err(e) => panic!("no log line with '{needle}' within {timeout:?}: {e}"),
            }
        }
    }

    /// SIGKILL, like a crash.
    pub fn kill_9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for ServiceProcess {
    fn drop(&mut self) {
        self.kill_9();
    }
}

/// A client for the reference frames' geometry, retried while the service starts.
pub fn connect(name: &str) -> Client {
    let r = Reference::load();
    let config = ClientConfig::new(name, r.width, r.height, DFN_DEPTH_U16);
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        match Client::connect(&config) {
            Ok(c) => return c,
            Err(e) if Instant::now() < deadline => {
                eprintln!("connect: {e}; retrying");
                std::thread::sleep(Duration::from_millis(50));
            }
            Err(e) => panic!("connect: {e}"),
        }
    }
}

/// The reference frame `k % 2`, stamped `k`·33 ms.
pub fn info(r: &Reference, k: usize) -> FrameInfo {
    let f = r.frame(k % 2);
    FrameInfo {
        timestamp_us: 1_000_000 + 33_333 * k as u64,
        fx_px: f.intrinsics.fx_px,
        fy_px: f.intrinsics.fy_px,
        cx_px: f.intrinsics.cx_px,
        cy_px: f.intrinsics.cy_px,
        depth_scale: r.depth_scale,
    }
}

/// Publishes reference frame `k` and returns its sequence number.
pub fn publish(client: &mut Client, r: &Reference, k: usize) -> u64 {
    let mut slot = client.loan().expect("loan");
    let frame = &r.frames[k % 2];
    slot.write_rgb(&frame.rgb).unwrap();
    slot.write_depth_u16(&frame.depth).unwrap();
    client.publish(slot, &info(r, k)).expect("publish")
}

/// What the in-process engine (fixture models) makes of reference frames 0..n in order, stamped
/// as [`info`] stamps them: depth and the C result of each.
pub fn in_process(r: &Reference, n: usize) -> Vec<(Vec<f32>, dfn_frame_result)> {
    let mut engine = fixture_engine();
    let (w, h) = engine.depth_size();
    (0..n)
        .map(|k| {
            let mut depth = vec![0.0; (w * h) as usize];
            let mut frame = r.frame(k % 2);
            frame.timestamp_us = info(r, k).timestamp_us;
            let result = engine.process(&frame, &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
            (depth, result.to_c())
        })
        .collect()
}

/// Poses, flags and counters equal; stage timings are wall times and may differ.
pub fn assert_same_result(got: &dfn_frame_result, expected: &dfn_frame_result, k: usize) {
    let (mut got, mut expected) = (*got, *expected);
    (got.timings, expected.timings) = (Default::default(), Default::default());
    assert_eq!(got, expected, "poses and flags of frame {k}");
}

/// The service name a child made by [`start_self_as_service`] serves.
pub const SERVICE_NAME_ENV: &str = "DFN_TEST_SERVICE_NAME";
/// The `max_width` such a child's service accepts (default: the service's).
pub const SERVICE_MAX_WIDTH_ENV: &str = "DFN_TEST_SERVICE_MAX_WIDTH";

/// This test program again, as a service serving `name` (optionally refusing frames wider than
/// `max_width`): it runs the ignored test `service_child` that [`service_child_test!`](crate::service_child_test)
/// defines in the calling test file. A real service process that the test can SIGKILL,
/// without the binary of another package.
pub fn start_self_as_service(name: &str, max_width: Option<u32>) -> ServiceProcess {
    let mut command = Command::new(std::env::current_exe().unwrap());
    command.args(["service_child", "--exact", "--ignored", "--nocapture", "--test-threads", "1"]);
    command.env(SERVICE_NAME_ENV, name);
    if let Some(w) = max_width {
        command.env(SERVICE_MAX_WIDTH_ENV, w.to_string());
    }
    ServiceProcess::start(command, name)
}

/// Defines the ignored test `service_child`: `dfinenet_service::Server` on the fixture models,
/// serving the name in [`SERVICE_NAME_ENV`] until killed — the child of
/// [`start_self_as_service`]. The calling crate depends on `dfinenet-service` and
/// `dfinenet-runtime` (this crate does not, so that the service can use it).
#[macro_export]
macro_rules! service_child_test {
    () => {
        #[test]
        #[ignore = "the dfinenet-service child of this program's tests (start_self_as_service)"]
        fn service_child() {
            use $crate::service_process::{SERVICE_MAX_WIDTH_ENV, SERVICE_NAME_ENV};
            let mut config = ::dfinenet_service::ServiceConfig {
                service_name: std::env::var(SERVICE_NAME_ENV).expect("run by start_self_as_service only"),
                pin_workers: false,
                stats_interval_s: 0.0,
                ..Default::default()
            };
            if let Ok(w) = std::env::var(SERVICE_MAX_WIDTH_ENV) {
                config.max_width = w.parse().expect("a width");
            }
            let models = (
                ::dfinenet_runtime::ModelSource::path($crate::model("depth.onnx")),
                ::dfinenet_runtime::ModelSource::path($crate::model("pose.onnx")),
            );
            let mut server = ::dfinenet_service::Server::new(&config, models).expect("service");
            eprintln!("serving {}", config.service_name);
            server.run(std::time::Duration::ZERO).expect("serve");
        }
    };
}
