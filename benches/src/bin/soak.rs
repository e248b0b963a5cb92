//! Soak bench: `dfinenet-service` under hours-like abuse in minutes. The supervisor (this
//! process without `--client`/`--observer`) starts the service binary, N client processes
//! (this binary again in `--client` mode, publishing frames at `--hz` and waiting for each
//! result) and one observer process, then kills clients with SIGKILL at seeded random times
//! and restarts them, kills the service once half-way and restarts it, and samples the
//! service's RSS and its fixed-memory statistics lines all along. At the end it stops
//! everything cleanly and lists what iceoryx2 left in `/dev/shm` and `/tmp/iceoryx2`, then
//! writes a markdown report.
//!
//! Children report every event as one stdout line (`pub SEQ`, `ok SEQ E2E_US`,
//! `status CODE TEXT`, `err VARIANT`, …), so that a child killed with SIGKILL has already
//! told the supervisor everything but the frame it was holding.
//!
//! ```text
//! bash scripts/soak.sh --minutes 10            # shipped model, 3 clients at 30 Hz
//! $CARGO_TARGET_DIR/debug/soak --fixture --minutes 1 --report /tmp/soak.md
//! ```

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::io::{BufRead, BufReader, Read, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitCode, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use clap::Parser;
use dfinenet_benches::recorded::record;
use dfinenet_transport::clock::monotonic_us;
use dfinenet_transport::protocol::DFN_DEPTH_U16;
use dfinenet_transport::{Client, ClientConfig, ClientError, FrameInfo, Observer};
use hdrhistogram::Histogram;

#[derive(Parser, Debug)]
#[command(about = "Soak dfinenet-service: clients killed and restarted, the service killed once, RSS sampled")]
struct Args {
    /// How long the soak runs, minutes.
    #[arg(long, default_value_t = 10.0)]
    minutes: f64,
    /// Seed of the kill schedule.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Client processes.
    #[arg(long, default_value_t = 3)]
    clients: usize,
    /// Frames per second each client publishes at (it waits for each result first).
    #[arg(long, default_value_t = 30.0)]
    hz: f64,
    /// Frame width, pixels.
    #[arg(long, default_value_t = 640)]
    width: u32,
    /// Frame height, pixels.
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// How long a client waits for a result, ms.
    #[arg(long, default_value_t = 1000)]
    timeout_ms: u64,
    /// A client lives between this and `--client-life-max-s` seconds before it is killed.
    #[arg(long, default_value_t = 20.0)]
    client_life_min_s: f64,
    /// See `--client-life-min-s`.
    #[arg(long, default_value_t = 120.0)]
    client_life_max_s: f64,
    /// Seconds the service stays dead after its SIGKILL.
    #[arg(long, default_value_t = 2.0)]
    service_down_s: f64,
    /// The service's `--stats-interval-s` (its fixed-memory lines), seconds.
    #[arg(long, default_value_t = 10.0)]
    stats_interval_s: f64,
    /// Serve the fixture graphs (tests/fixtures/models) instead of the shipped model.
    #[arg(long, conflicts_with = "model")]
    fixture: bool,
    /// Folder with depth.onnx and pose.onnx (default: the shipped model, models/dfinenet-rt,
    /// embedded in the service binary).
    #[arg(long)]
    model: Option<PathBuf>,
    /// The service binary (default: `dfinenet-service` beside this binary).
    #[arg(long)]
    service_bin: Option<PathBuf>,
    /// At the end, SIGTERM the service while the clients still publish (and time its exit),
    /// instead of stopping the clients first.
    #[arg(long)]
    term_under_load: bool,
    /// Markdown report.
    #[arg(long, default_value = "benches/report/soak.md")]
    report: PathBuf,
    /// Folder for the service's log.
    #[arg(long, default_value = "/var/tmp/dfinenet-soak")]
    log_dir: PathBuf,
    /// Child mode: be client number N (started by the supervisor).
    #[arg(long, hide = true)]
    client: Option<usize>,
    /// Child mode: be the observer (started by the supervisor).
    #[arg(long, hide = true)]
    observer: bool,
    /// Child mode: the service name to connect to.
    #[arg(long, hide = true)]
    service_name: Option<String>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let outcome = match (&args.service_name, args.client, args.observer) {
        (Some(name), Some(index), false) => client_main(&args, name, index),
        (Some(name), None, true) => observer_main(name),
        (None, None, false) => supervise(&args),
        _ => Err("--client and --observer are child modes and need --service-name".into()),
    };
    match outcome {
        Ok(code) => code,
        Err(e) => {
            eprintln!("soak: {e}");
            ExitCode::FAILURE
        }
    }
}

type Res<T> = Result<T, Box<dyn std::error::Error>>;

// ---------------------------------------------------------------------------------------
// Children

/// Set when the supervisor closes the child's stdin: the child's cue to stop cleanly.
fn stop_on_stdin_eof() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    std::thread::spawn(move || {
        let mut sink = [0u8; 64];
        let mut stdin = std::io::stdin();
        while matches!(stdin.read(&mut sink), Ok(n) if n > 0) {}
        flag.store(true, Ordering::Relaxed);
    });
    stop
}

/// The variant's name: what the report groups client-side errors by.
fn variant(e: &ClientError) -> &'static str {
    match e {
        ClientError::InvalidConfig(_) => "InvalidConfig",
        ClientError::Connect(_) => "Connect",
        ClientError::Transport { .. } => "Transport",
        ClientError::WrongLength { .. } => "WrongLength",
        ClientError::WrongDepthFormat { .. } => "WrongDepthFormat",
        ClientError::Interrupted { .. } => "Interrupted",
        ClientError::Timeout { .. } => "Timeout",
        ClientError::ServiceGone { .. } => "ServiceGone",
    }
}

/// One event line; stdout is line-buffered, so each line reaches the supervisor at once.
macro_rules! event {
    ($($t:tt)*) => {{
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, $($t)*);
        let _ = out.flush();
    }};
}

fn client_main(args: &Args, name: &str, index: usize) -> Res<ExitCode> {
    let stop = stop_on_stdin_eof();
    let frames = record(args.width, args.height, 8)?;
    let config = ClientConfig::new(name, args.width, args.height, DFN_DEPTH_U16);
    let mut client = loop {
        if stop.load(Ordering::Relaxed) {
            return Ok(ExitCode::SUCCESS);
        }
        match Client::connect(&config) {
            Ok(c) => break c,
            Err(e) => {
                event!("connect_err {}", variant(&e));
                std::thread::sleep(Duration::from_millis(200));
            }
        }
    };
    event!("connected {index} {:#x}", client.id());
    let (w, h) = (f64::from(args.width), f64::from(args.height));
    let period = Duration::from_secs_f64(1.0 / args.hz);
    let timeout = Duration::from_millis(args.timeout_ms);
    let mut next = Instant::now();
    let mut k = 0usize;
    while !stop.load(Ordering::Relaxed) {
        let frame = &frames[k % frames.len()];
        k += 1;
        match client.loan() {
            Ok(mut slot) => {
                if let Err(e) = slot.write_rgb(&frame.rgb).and_then(|()| slot.write_depth_u16(&frame.depth)) {
                    event!("err {}", variant(&e));
                    continue;
                }
                let info = FrameInfo {
                    timestamp_us: monotonic_us(),
                    fx_px: 517.3 * w / 640.0,
                    fy_px: 516.5 * h / 480.0,
                    cx_px: 318.6 * w / 640.0,
                    cy_px: 255.3 * h / 480.0,
                    depth_scale: 5000.0,
                };
                match client.publish(slot, &info) {
                    Ok(seq) => {
                        event!("pub {seq}");
                        match client.wait_result(seq, timeout) {
                            Ok(r) if r.header().status == 0 => event!("ok {seq} {}", r.end_to_end_us()),
                            Ok(r) => event!("status {} {}", r.header().status, r.error()),
                            Err(e) => event!("err {}", variant(&e)),
                        }
                    }
                    Err(e) => event!("err {}", variant(&e)),
                }
            }
            Err(e) => event!("err {}", variant(&e)),
        }
        // Paced at `hz` at most: a tick missed while waiting is skipped, not caught up.
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            let missed = ((now - next).as_secs_f64() / period.as_secs_f64()) as u64;
            if missed > 0 {
                event!("late {missed}");
            }
            next = now;
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn observer_main(name: &str) -> Res<ExitCode> {
    let stop = stop_on_stdin_eof();
    let mut observer = loop {
        if stop.load(Ordering::Relaxed) {
            return Ok(ExitCode::SUCCESS);
        }
        match Observer::connect(name) {
            Ok(o) => break o,
            Err(e) => {
                event!("connect_err {}", variant(&e));
                std::thread::sleep(Duration::from_millis(200));
            }
        }
    };
    event!("connected observer");
    while !stop.load(Ordering::Relaxed) {
        match observer.wait_next(Duration::from_millis(500)) {
            Ok(r) if r.header().status == 0 => event!("seen {:#x}", r.header().client_id),
            Ok(r) => event!("status {} {}", r.header().status, r.error()),
            Err(e) => event!("err {}", variant(&e)),
        }
    }
    Ok(ExitCode::SUCCESS)
}

// ---------------------------------------------------------------------------------------
// The supervisor's bookkeeping

/// What one client slot (all its incarnations) or the observer reported.
struct Tally {
    published: u64,
    ok: u64,
    /// Non-zero `dfn_status` results: count and the first message.
    by_status: BTreeMap<i32, (u64, String)>,
    /// `ClientError` variants of failed calls after connecting.
    errors: BTreeMap<String, u64>,
    /// `ClientError` variants of failed connects (the service down or starting).
    connect_errors: BTreeMap<String, u64>,
    /// Results (ok) while service incarnation i ran.
    ok_by_service: BTreeMap<u32, u64>,
    late_ticks: u64,
    starts: u64,
    connects: u64,
    kills: u64,
    unexpected_exits: Vec<String>,
    e2e_us: Histogram<u64>,
    /// When this incarnation connected or last got an ok result.
    last_answer: Option<Instant>,
    /// The longest time a connected client went without an ok result, seconds.
    longest_gap_s: f64,
}

impl Tally {
    fn new() -> Self {
        Self {
            published: 0,
            ok: 0,
            by_status: BTreeMap::new(),
            errors: BTreeMap::new(),
            connect_errors: BTreeMap::new(),
            ok_by_service: BTreeMap::new(),
            late_ticks: 0,
            starts: 0,
            connects: 0,
            kills: 0,
            unexpected_exits: Vec::new(),
            last_answer: None,
            longest_gap_s: 0.0,
            e2e_us: Histogram::new_with_bounds(1, 600_000_000, 3).unwrap(),
        }
    }

    fn note_answer(&mut self) {
        let now = Instant::now();
        if let Some(last) = self.last_answer {
            self.longest_gap_s = self.longest_gap_s.max((now - last).as_secs_f64());
        }
        self.last_answer = Some(now);
    }

    fn answered(&self) -> u64 {
        self.ok + self.by_status.values().map(|(n, _)| n).sum::<u64>()
    }
}

/// A `served …` statistics line of the service.
#[derive(Clone, Copy, Debug, Default)]
struct ServiceStats {
    t_s: f64,
    incarnation: u32,
    served: u64,
    ok: u64,
    refused: u64,
    mean_ms: f64,
    max_ms: f64,
    over_budget: u64,
    high_water_mib: f64,
    reserved_mib: f64,
    overflows: u64,
}

#[derive(Clone, Copy, Debug)]
struct RssSample {
    t_s: f64,
    incarnation: u32,
    rss_mib: f64,
    hwm_mib: f64,
    /// The part of VmRSS that is shared memory (iceoryx2's segments count here).
    shmem_mib: f64,
    /// The part that is the process's own heap and stacks.
    anon_mib: f64,
    /// Mappings of files under /dev/shm: grows if segments of dead peers stay mapped.
    shm_maps: usize,
}

struct State {
    clients: Vec<Tally>,
    observer: Tally,
    incarnation: u32,
    stats: Vec<ServiceStats>,
    serving_lines: Vec<String>,
    warnings: BTreeMap<String, u64>,
    stopped_cleanly: bool,
    started: Instant,
}

type Shared = Arc<Mutex<State>>;

fn lock(s: &Shared) -> MutexGuard<'_, State> {
    s.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Which tally a child's lines go to.
#[derive(Clone, Copy)]
enum Role {
    Client(usize),
    Observer,
}

fn tally(state: &mut State, role: Role) -> &mut Tally {
    match role {
        Role::Client(i) => &mut state.clients[i],
        Role::Observer => &mut state.observer,
    }
}

fn count(map: &mut BTreeMap<String, u64>, key: &str) {
    *map.entry(key.to_string()).or_default() += 1;
}

/// Reads a child's event lines into its tally until the child's stdout closes.
fn read_events(stdout: impl Read + Send + 'static, role: Role, state: Shared) {
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let mut s = lock(&state);
            let incarnation = s.incarnation;
            let t = tally(&mut s, role);
            let mut words = line.splitn(3, ' ');
            match (words.next(), words.next(), words.next()) {
                (Some("pub"), _, _) => t.published += 1,
                (Some("ok"), _, Some(us)) => {
                    t.ok += 1;
                    t.note_answer();
                    *t.ok_by_service.entry(incarnation).or_default() += 1;
                    let _ = t.e2e_us.record(us.parse::<u64>().unwrap_or(1).clamp(1, 600_000_000));
                }
                (Some("seen"), _, _) => {
                    t.ok += 1;
                    *t.ok_by_service.entry(incarnation).or_default() += 1;
                }
                (Some("status"), Some(code), text) => {
                    let e = t.by_status.entry(code.parse().unwrap_or(i32::MIN)).or_insert((0, String::new()));
                    e.0 += 1;
                    if e.1.is_empty() {
                        e.1 = text.unwrap_or("").to_string();
                    }
                }
                (Some("err"), Some(v), _) => count(&mut t.errors, v),
                (Some("connect_err"), Some(v), _) => count(&mut t.connect_errors, v),
                (Some("connected"), _, _) => {
                    t.connects += 1;
                    t.last_answer = Some(Instant::now());
                }
                (Some("late"), Some(n), _) => t.late_ticks += n.parse::<u64>().unwrap_or(0),
                _ => count(&mut t.errors, &format!("unparsed line: {line}")),
            }
        }
    });
}

/// The number just before `suffix` in `line` (e.g. "12.5" in "12.5 MiB high-water").
fn number_before(line: &str, suffix: &str) -> Option<f64> {
    let head = &line[..line.find(suffix)?];
    head.rsplit([' ', '(']).next()?.trim_end_matches(',').parse().ok()
}

/// The number just after `prefix` in `line`.
fn number_after(line: &str, prefix: &str) -> Option<f64> {
    let tail = &line[line.find(prefix)? + prefix.len()..];
    tail.split([' ', ',']).next()?.parse().ok()
}

fn parse_stats(line: &str) -> Option<ServiceStats> {
    if !line.contains("served ") || !line.contains("MiB high-water of") {
        return None;
    }
    Some(ServiceStats {
        served: number_before(line, " frames (")? as u64,
        ok: number_before(line, " ok,")? as u64,
        refused: number_before(line, " refused)")? as u64,
        mean_ms: number_after(line, "mean ")?,
        max_ms: number_after(line, "max ")?,
        over_budget: number_before(line, " over budget")? as u64,
        high_water_mib: number_before(line, " MiB high-water")?,
        reserved_mib: number_before(line, " MiB reserved")?,
        overflows: number_before(line, " overflows")? as u64,
        ..Default::default()
    })
}

/// Reads the service's log: stats lines into the series, the rest to the log file.
fn read_service_log(
    stderr: impl Read + Send + 'static,
    log: PathBuf,
    state: Shared,
    ready: std::sync::mpsc::Sender<()>,
) {
    std::thread::spawn(move || {
        let mut file = std::fs::OpenOptions::new().create(true).append(true).open(&log).ok();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(f) = file.as_mut() {
                let _ = writeln!(f, "{line}");
            }
            let mut s = lock(&state);
            if line.contains("serving '") {
                s.serving_lines.push(line.clone());
                let _ = ready.send(());
            } else if line.contains("stopped on request") {
                s.stopped_cleanly = true;
            }
            if let Some(mut st) = parse_stats(&line) {
                st.t_s = s.started.elapsed().as_secs_f64();
                st.incarnation = s.incarnation;
                s.stats.push(st);
            }
            if line.contains(" WARN ") || line.contains(" ERROR ") {
                // group by the text after the module path, digits blanked, so that repeats count once
                let text = line.split_once("] ").map_or(line.as_str(), |(_, t)| t);
                let key: String = text.chars().map(|c| if c.is_ascii_digit() { '#' } else { c }).take(160).collect();
                count(&mut s.warnings, &key);
            }
        }
    });
}

/// splitmix64: a seeded schedule needs no crate.
struct Rng(u64);

impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

/// VmRSS, VmHWM, RssShmem and RssAnon of a process (MiB), and its mappings of /dev/shm files.
fn memory_of(pid: u32) -> Option<(f64, f64, f64, f64, usize)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb = |key: &str| -> Option<f64> {
        status.lines().find(|l| l.starts_with(key))?.split_whitespace().nth(1)?.parse::<f64>().ok()
    };
    let maps = std::fs::read_to_string(format!("/proc/{pid}/maps")).unwrap_or_default();
    let shm_maps = maps.lines().filter(|l| l.contains("/dev/shm/")).count();
    Some((
        kb("VmRSS:")? / 1024.0,
        kb("VmHWM:")? / 1024.0,
        kb("RssShmem:")? / 1024.0,
        kb("RssAnon:")? / 1024.0,
        shm_maps,
    ))
}

/// Every entry under `/dev/shm` and `/tmp/iceoryx2` (recursively), as paths.
fn shm_entries() -> BTreeSet<String> {
    fn walk(dir: &Path, out: &mut BTreeSet<String>) {
        if let Ok(rd) = std::fs::read_dir(dir) {
            for e in rd.flatten() {
                let p = e.path();
                out.insert(p.display().to_string());
                if e.file_type().is_ok_and(|t| t.is_dir()) {
                    walk(&p, out);
                }
            }
        }
    }
    let mut out = BTreeSet::new();
    walk(Path::new("/dev/shm"), &mut out);
    walk(Path::new("/tmp/iceoryx2"), &mut out);
    out
}

/// The `n` largest files under /dev/shm, bytes and path, largest first.
fn largest_shm_files(n: usize) -> Vec<(u64, String)> {
    let mut files: Vec<(u64, String)> = std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.flatten().filter_map(|e| Some((e.metadata().ok()?.len(), e.path().display().to_string()))).collect()
        })
        .unwrap_or_default();
    files.sort_by(|a, b| b.cmp(a));
    files.truncate(n);
    files
}

/// This process's nice value (field 19 of /proc/self/stat); the children inherit it.
fn own_nice() -> String {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after_comm = stat.rsplit(')').next().unwrap_or("");
    after_comm.split_whitespace().nth(16).unwrap_or("unknown").to_string()
}

fn lscpu_model() -> String {
    Command::new("lscpu")
        .output()
        .ok()
        .and_then(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .find(|l| l.starts_with("Model name:"))
                .map(|l| l.trim_start_matches("Model name:").trim().to_string())
        })
        .unwrap_or_else(|| dfinenet_benches::machine::Machine::probe().cpu_model)
}

/// A child process of this binary and the pipe whose closing stops it.
struct Kid {
    child: Child,
    stdin: Option<ChildStdin>,
}

impl Kid {
    fn spawn(args: &[String], role: Role, state: &Shared) -> Res<Self> {
        let mut child = Command::new(std::env::current_exe()?)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()?;
        let stdout = child.stdout.take().ok_or("no stdout pipe")?;
        read_events(stdout, role, state.clone());
        let stdin = child.stdin.take();
        Ok(Self { child, stdin })
    }

    fn kill_9(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Closes stdin and waits up to `grace` for a clean exit; SIGKILL after that.
    fn stop(&mut self, grace: Duration) -> Option<std::process::ExitStatus> {
        self.stdin = None;
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.kill_9();
        None
    }
}

/// The service process and where its log goes.
struct Service {
    child: Child,
}

impl Service {
    fn start(bin: &Path, extra: &[String], log: &Path, state: &Shared) -> Res<Self> {
        let mut child = Command::new(bin).args(extra).stdout(Stdio::null()).stderr(Stdio::piped()).spawn()?;
        let stderr = child.stderr.take().ok_or("no stderr pipe")?;
        let (tx, rx) = std::sync::mpsc::channel();
        read_service_log(stderr, log.to_path_buf(), state.clone(), tx);
        rx.recv_timeout(Duration::from_secs(120)).map_err(|_| "the service did not log 'serving' within 120 s")?;
        Ok(Self { child })
    }
}

struct ClientSlot {
    kid: Option<Kid>,
    kill_at_s: f64,
    restart_at_s: f64,
}

#[derive(Default)]
struct Events {
    lines: Vec<String>,
}

impl Events {
    fn push(&mut self, t: f64, what: String) {
        eprintln!("soak [{t:7.1} s] {what}");
        self.lines.push(format!("{t:.1} s: {what}"));
    }
}

fn supervise(args: &Args) -> Res<ExitCode> {
    let total_s = args.minutes * 60.0;
    let name = format!("dfinenet-soak/{}", std::process::id());
    let service_bin = match &args.service_bin {
        Some(p) => p.clone(),
        None => std::env::current_exe()?.with_file_name("dfinenet-service"),
    };
    let model_dir = if args.fixture {
        Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/models"))
    } else {
        args.model.clone()
    };
    let model_name = model_dir
        .as_ref()
        .map_or("models/dfinenet-rt (shipped, embedded in the service)".into(), |d| d.display().to_string());
    let mut service_args: Vec<String> = [
        "--service-name",
        &name,
        "--no-pin",
        "--stats-interval-s",
        &args.stats_interval_s.to_string(),
        "--log-level",
        "info",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    if let Some(d) = &model_dir {
        service_args.extend(["--model".to_string(), d.display().to_string()]);
    }
    std::fs::create_dir_all(&args.log_dir)?;
    let log = args.log_dir.join(format!("service-{}.log", std::process::id()));
    let child_args = |mode: &[String]| -> Vec<String> {
        let mut v = vec!["--service-name".to_string(), name.clone()];
        v.extend(mode.iter().cloned());
        v.extend([
            "--width".into(),
            args.width.to_string(),
            "--height".into(),
            args.height.to_string(),
            "--hz".into(),
            args.hz.to_string(),
            "--timeout-ms".into(),
            args.timeout_ms.to_string(),
        ]);
        v
    };

    let shm_before = shm_entries();
    let state: Shared = Arc::new(Mutex::new(State {
        clients: (0..args.clients).map(|_| Tally::new()).collect(),
        observer: Tally::new(),
        incarnation: 1,
        stats: Vec::new(),
        serving_lines: Vec::new(),
        warnings: BTreeMap::new(),
        stopped_cleanly: false,
        started: Instant::now(),
    }));
    let mut events = Events::default();
    let mut rng = Rng(args.seed);
    let started = Instant::now();
    let now_s = || started.elapsed().as_secs_f64();
    lock(&state).started = started;

    let mut service = Some(Service::start(&service_bin, &service_args, &log, &state)?);
    events.push(now_s(), format!("service started (pid {})", service.as_ref().map_or(0, |s| s.child.id())));
    let mut observer = Kid::spawn(&child_args(&["--observer".into()]), Role::Observer, &state)?;
    lock(&state).observer.starts += 1;
    let mut slots: Vec<ClientSlot> =
        (0..args.clients).map(|_| ClientSlot { kid: None, kill_at_s: 0.0, restart_at_s: 0.0 }).collect();
    let service_kill_s = total_s / 2.0;
    let mut service_killed_at: Option<f64> = None;
    let mut service_restarted = false;
    let mut rss: Vec<RssSample> = Vec::new();
    let mut last_rss_s = -1.0;
    let mut service_failures: Vec<String> = Vec::new();
    let mut shm_mid_run: Vec<(u64, String)> = Vec::new();

    while now_s() < total_s {
        let t = now_s();
        // The service: one SIGKILL half-way, a restart `service_down_s` later.
        if service_killed_at.is_none() && t >= service_kill_s {
            shm_mid_run = largest_shm_files(5);
            if let Some(mut s) = service.take() {
                let pid = s.child.id();
                let _ = s.child.kill();
                let _ = s.child.wait();
                events.push(t, format!("service SIGKILL (pid {pid})"));
            }
            service_killed_at = Some(t);
        }
        if let Some(killed) = service_killed_at {
            if !service_restarted && t >= killed + args.service_down_s {
                lock(&state).incarnation = 2;
                let s = Service::start(&service_bin, &service_args, &log, &state)?;
                events.push(now_s(), format!("service restarted (pid {}, serving)", s.child.id()));
                service = Some(s);
                service_restarted = true;
            }
        }
        if let Some(s) = service.as_mut() {
            if let Ok(Some(status)) = s.child.try_wait() {
                let msg = format!("service exited by itself: {status}");
                events.push(t, msg.clone());
                service_failures.push(msg);
                service = None;
                break;
            }
            if t - last_rss_s >= 1.0 {
                last_rss_s = t;
                if let Some((rss_mib, hwm_mib, shmem_mib, anon_mib, shm_maps)) = memory_of(s.child.id()) {
                    let incarnation = lock(&state).incarnation;
                    rss.push(RssSample { t_s: t, incarnation, rss_mib, hwm_mib, shmem_mib, anon_mib, shm_maps });
                }
            }
        }
        // Clients: SIGKILL at a random time, restarted after a random pause.
        for (i, slot) in slots.iter_mut().enumerate() {
            match slot.kid.as_mut() {
                Some(kid) => {
                    if let Ok(Some(status)) = kid.child.try_wait() {
                        events.push(t, format!("client {i} exited by itself: {status}"));
                        lock(&state).clients[i].unexpected_exits.push(format!("{t:.1} s: {status}"));
                        slot.kid = None;
                        slot.restart_at_s = t + 1.0;
                    } else if t >= slot.kill_at_s {
                        kid.kill_9();
                        events.push(t, format!("client {i} SIGKILL"));
                        lock(&state).clients[i].kills += 1;
                        slot.kid = None;
                        slot.restart_at_s = t + rng.uniform(0.2, 3.0);
                    }
                }
                None if t >= slot.restart_at_s => {
                    slot.kid =
                        Some(Kid::spawn(&child_args(&["--client".into(), i.to_string()]), Role::Client(i), &state)?);
                    slot.kill_at_s = t + rng.uniform(args.client_life_min_s, args.client_life_max_s);
                    lock(&state).clients[i].starts += 1;
                    events.push(t, format!("client {i} started, to be killed at {:.1} s", slot.kill_at_s));
                }
                None => {}
            }
        }
        if let Ok(Some(status)) = observer.child.try_wait() {
            events.push(t, format!("observer exited by itself: {status}; restarted"));
            let mut s = lock(&state);
            s.observer.unexpected_exits.push(format!("{t:.1} s: {status}"));
            s.observer.starts += 1;
            drop(s);
            observer = Kid::spawn(&child_args(&["--observer".into()]), Role::Observer, &state)?;
        }
        std::thread::sleep(Duration::from_millis(50));
    }

    // Stop: clients and observer first (stdin closed), then the service (SIGTERM) — or, with
    // --term-under-load, the service first while the clients still publish.
    let t_end = now_s();
    let order = if args.term_under_load {
        "the service (SIGTERM, clients still publishing), then clients and observer (stdin closed)"
    } else {
        "clients and observer (stdin closed), then the service (SIGTERM)"
    };
    events.push(t_end, format!("stopping: {order}"));
    let mut service_exit = None;
    let mut term_to_exit_s = None;
    let mut stop_service = |service: &mut Option<Service>, failures: &mut Vec<String>| {
        if let Some(mut s) = service.take() {
            let sent = Instant::now();
            // SAFETY: plain syscall on our own child's pid.
            unsafe { libc::kill(s.child.id() as libc::pid_t, libc::SIGTERM) };
            while sent.elapsed() < Duration::from_secs(10) {
                if let Ok(Some(status)) = s.child.try_wait() {
                    service_exit = Some(status);
                    term_to_exit_s = Some(sent.elapsed().as_secs_f64());
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            if service_exit.is_none() {
                let _ = s.child.kill();
                let _ = s.child.wait();
                failures.push("the service did not stop within 10 s of SIGTERM (SIGKILLed)".into());
            }
        }
    };
    if args.term_under_load {
        stop_service(&mut service, &mut service_failures);
    }
    let mut clean_child_exits = 0;
    let mut child_stops = 0;
    for kid in slots.iter_mut().filter_map(|s| s.kid.as_mut()).chain(std::iter::once(&mut observer)) {
        child_stops += 1;
        if kid.stop(Duration::from_secs(5)).is_some_and(|s| s.success()) {
            clean_child_exits += 1;
        }
    }
    stop_service(&mut service, &mut service_failures);
    std::thread::sleep(Duration::from_millis(500)); // log readers drain
    let shm_after = shm_entries();
    let left: Vec<&String> = shm_after.difference(&shm_before).collect();
    let gone: usize = shm_before.difference(&shm_after).count();

    let s = lock(&state);
    let mut md = String::new();
    let cmd: Vec<String> = std::env::args().collect();
    let _ = writeln!(md, "# Soak: dfinenet-service under client and service kills\n");
    let _ = writeln!(
        md,
        "Written by `benches/src/bin/soak.rs` (run through `scripts/soak.sh`). Command: `{}`.\n",
        cmd.join(" ")
    );
    let _ = writeln!(
        md,
        "Machine: {} ({} logical CPUs), kernel {}. Binaries: `{}` (service: `{}`). Model: {model_name}. \
         {} client processes at ≤ {} Hz, {}×{} u16 depth, each waiting ≤ {} ms for its result before the next tick; \
         one observer process. Ran {:.1} min (seed {}) at nice {}; the machine was not reserved for the soak \
         (whatever else ran shared its CPUs).\n",
        lscpu_model(),
        std::thread::available_parallelism().map_or(1, |n| n.get()),
        std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default().trim(),
        std::env::current_exe().map(|p| p.display().to_string()).unwrap_or_default(),
        service_bin.display(),
        args.clients,
        args.hz,
        args.width,
        args.height,
        args.timeout_ms,
        t_end / 60.0,
        args.seed,
        own_nice(),
    );
    let verdict_ok = service_failures.is_empty()
        && service_exit.is_some_and(|e| e.success())
        && s.clients.iter().all(|c| c.unexpected_exits.is_empty() && c.ok_by_service.len() >= 2)
        && s.observer.unexpected_exits.is_empty()
        && left.is_empty();
    let _ = writeln!(
        md,
        "**Verdict: {}** (a pass needs: every client served before and after the service restart, no process \
         dying by itself, the service exiting 0 within 10 s of SIGTERM, nothing new left in `/dev/shm` or \
         `/tmp/iceoryx2`).\n",
        if verdict_ok { "PASS" } else { "FAIL" }
    );
    let _ = writeln!(md, "## Clients\n");
    let _ = writeln!(
        md,
        "\"answered\": a result for the client's own frame (ok or an error status); \"ok\" per service \
         incarnation (1: before the SIGKILL, 2: after the restart); errors are the `ClientError` variant of \
         the failed call; connect errors are retries while the service was down or starting; late ticks are ticks of the `--hz` clock \
         skipped because the wait for the result outlasted the period; the longest time without an \
         answer is measured between connecting or an ok result and the next ok result of one incarnation. \
         The frame a client held when it was killed is published but never answered.\n"
    );
    let _ = writeln!(
        md,
        "| client | starts | SIGKILLs | published | answered | ok | ok (svc 1 / 2) | error statuses | client errors | connect retries | late ticks | longest without an answer (s) | end-to-end p50 / p99 / max (ms) |"
    );
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---|---|---|---:|---:|---|");
    let fmt_map = |m: &BTreeMap<String, u64>| {
        if m.is_empty() {
            "none".to_string()
        } else {
            m.iter().map(|(k, v)| format!("{k} {v}")).collect::<Vec<_>>().join(", ")
        }
    };
    let fmt_status = |m: &BTreeMap<i32, (u64, String)>| {
        if m.is_empty() {
            "none".to_string()
        } else {
            m.iter().map(|(k, (n, _))| format!("{k}: {n}")).collect::<Vec<_>>().join(", ")
        }
    };
    let ms = |h: &Histogram<u64>, q: f64| if h.is_empty() { 0.0 } else { h.value_at_quantile(q) as f64 / 1e3 };
    let mut total = Tally::new();
    for (i, c) in s.clients.iter().enumerate() {
        let _ = writeln!(
            md,
            "| {i} | {} | {} | {} | {} | {} | {} / {} | {} | {} | {} | {} | {:.1} | {:.1} / {:.1} / {:.1} |",
            c.starts,
            c.kills,
            c.published,
            c.answered(),
            c.ok,
            c.ok_by_service.get(&1).unwrap_or(&0),
            c.ok_by_service.get(&2).unwrap_or(&0),
            fmt_status(&c.by_status),
            fmt_map(&c.errors),
            fmt_map(&c.connect_errors),
            c.late_ticks,
            c.longest_gap_s,
            ms(&c.e2e_us, 0.5),
            ms(&c.e2e_us, 0.99),
            if c.e2e_us.is_empty() { 0.0 } else { c.e2e_us.max() as f64 / 1e3 },
        );
        total.published += c.published;
        total.ok += c.ok;
        for (k, v) in &c.by_status {
            total.by_status.entry(*k).or_insert((0, v.1.clone())).0 += v.0;
        }
        for (k, v) in &c.errors {
            *total.errors.entry(k.clone()).or_default() += v;
        }
        let _ = total.e2e_us.add(&c.e2e_us);
    }
    let _ = writeln!(
        md,
        "| all | {} | {} | {} | {} | {} | | {} | {} | | | | {:.1} / {:.1} / {:.1} |\n",
        s.clients.iter().map(|c| c.starts).sum::<u64>(),
        s.clients.iter().map(|c| c.kills).sum::<u64>(),
        total.published,
        total.answered(),
        total.ok,
        fmt_status(&total.by_status),
        fmt_map(&total.errors),
        ms(&total.e2e_us, 0.5),
        ms(&total.e2e_us, 0.99),
        if total.e2e_us.is_empty() { 0.0 } else { total.e2e_us.max() as f64 / 1e3 },
    );
    let messages: BTreeMap<i32, &String> = total.by_status.iter().map(|(k, (_, m))| (*k, m)).collect();
    for (k, m) in messages {
        let _ = writeln!(md, "- status {k} ({}), first message: \"{m}\"", status_name(k));
    }
    let published_rate = total.published as f64 / t_end.max(1.0);
    let _ = writeln!(
        md,
        "\nAll clients together published {published_rate:.1} frames/s (≤ {:.0} asked); the service answers \
         one frame at a time, so a client waiting for its result publishes no faster than the service serves it.\n",
        args.hz * args.clients as f64
    );
    let o = &s.observer;
    let _ = writeln!(
        md,
        "Observer: {} start(s), {} results seen (svc 1 / 2: {} / {}), error statuses: {}, errors: {}, connect retries: {}, exits by itself: {}.\n",
        o.starts,
        o.answered(),
        o.ok_by_service.get(&1).unwrap_or(&0),
        o.ok_by_service.get(&2).unwrap_or(&0),
        fmt_status(&o.by_status),
        fmt_map(&o.errors),
        fmt_map(&o.connect_errors),
        o.unexpected_exits.len()
    );
    let _ = writeln!(md, "## The service\n");
    for l in &s.serving_lines {
        let _ = writeln!(md, "- start: `{}`", l.split_once("] ").map_or(l.as_str(), |(_, t)| t));
    }
    let _ = writeln!(
        md,
        "- shutdown ({order}): SIGTERM → {} after {}; \"stopped on request\" logged: {}",
        service_exit.map_or("no exit, SIGKILLed".to_string(), |e| e.to_string()),
        term_to_exit_s.map_or("more than 10 s".to_string(), |t| format!("{:.0} ms", t * 1e3)),
        s.stopped_cleanly
    );
    let lines: Vec<&ServiceStats> = s.stats.iter().collect();
    let longest = lines.windows(2).filter(|w| w[0].incarnation == w[1].incarnation).map(|w| w[1].t_s - w[0].t_s);
    let _ = writeln!(
        md,
        "- statistics lines: {} logged in {:.0} s, asked every {} s; longest gap between two of one incarnation \
         {:.0} s (the service logs them, like its once-a-second clean-up of dead peers, between two `serve` calls)",
        lines.len(),
        t_end,
        args.stats_interval_s,
        longest.fold(0.0, f64::max)
    );
    for (size, path) in &shm_mid_run {
        let _ = writeln!(
            md,
            "- `/dev/shm` mid-run (just before the service SIGKILL), largest: {:.1} MiB `{path}`",
            *size as f64 / 1048576.0
        );
    }
    for f in &service_failures {
        let _ = writeln!(md, "- failure: {f}");
    }
    for inc in 1..=2u32 {
        let samples: Vec<&RssSample> = rss.iter().filter(|r| r.incarnation == inc).collect();
        if let (Some(first), Some(last)) = (samples.first(), samples.last()) {
            let max = samples.iter().map(|r| r.rss_mib).fold(0.0, f64::max);
            let min = samples.iter().map(|r| r.rss_mib).fold(f64::INFINITY, f64::min);
            let after_1min = samples.iter().find(|r| r.t_s >= first.t_s + 60.0).map_or(first.rss_mib, |r| r.rss_mib);
            let _ = writeln!(
                md,
                "- incarnation {inc}: VmRSS {:.1} MiB at first sample ({:.0} s), {after_1min:.1} MiB a minute later, \
                 {:.1} MiB last ({:.0} s); min {min:.1}, max {max:.1}; VmHWM {:.1} MiB; of the last sample \
                 {:.1} MiB shared memory (RssShmem) and {:.1} MiB own (RssAnon), {} mappings of /dev/shm files \
                 (first sample: {:.1} / {:.1} MiB, {} mappings); {} samples (1 s apart)",
                first.rss_mib,
                first.t_s,
                last.rss_mib,
                last.t_s,
                last.hwm_mib,
                last.shmem_mib,
                last.anon_mib,
                last.shm_maps,
                first.shmem_mib,
                first.anon_mib,
                first.shm_maps,
                samples.len()
            );
        }
    }
    let _ = writeln!(
        md,
        "\nOver time (a sample every 30 s and at each service start; fixed memory and counters from the service's last `served …` \
         line before it, every {} s; counters restart with the service):\n",
        args.stats_interval_s
    );
    let _ = writeln!(
        md,
        "| t (s) | svc | VmRSS (MiB) | RssShmem | RssAnon | /dev/shm maps | served | ok | refused | mean / max publish→result (ms) | over budget | fixed-memory high-water (MiB) | reserved (MiB) | overflows |"
    );
    let _ = writeln!(md, "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|");
    let mut shown: Option<(u32, u64)> = None;
    for r in &rss {
        let bucket = (r.incarnation, (r.t_s / 30.0) as u64);
        if shown == Some(bucket) {
            continue;
        }
        shown = Some(bucket);
        let st = s.stats.iter().rev().find(|st| st.t_s <= r.t_s && st.incarnation == r.incarnation);
        match st {
            Some(st) => {
                let _ = writeln!(
                    md,
                    "| {:.0} | {} | {:.1} | {:.1} | {:.1} | {} | {} | {} | {} | {:.1} / {:.1} | {} | {:.2} | {:.0} | {} |",
                    r.t_s,
                    r.incarnation,
                    r.rss_mib,
                    r.shmem_mib,
                    r.anon_mib,
                    r.shm_maps,
                    st.served,
                    st.ok,
                    st.refused,
                    st.mean_ms,
                    st.max_ms,
                    st.over_budget,
                    st.high_water_mib,
                    st.reserved_mib,
                    st.overflows
                );
            }
            None => {
                let _ = writeln!(
                    md,
                    "| {:.0} | {} | {:.1} | {:.1} | {:.1} | {} | | | | | | | | |",
                    r.t_s, r.incarnation, r.rss_mib, r.shmem_mib, r.anon_mib, r.shm_maps
                );
            }
        }
    }
    if let Some(last) = s.stats.last() {
        let hw_max = s.stats.iter().map(|st| st.high_water_mib).fold(0.0, f64::max);
        let _ = writeln!(
            md,
            "\nLast stats line ({:.0} s, incarnation {}): served {} ({} ok, {} refused), fixed-memory high-water {:.2} MiB of {:.0} MiB, {} overflows; highest high-water over the run {hw_max:.2} MiB.",
            last.t_s,
            last.incarnation,
            last.served,
            last.ok,
            last.refused,
            last.high_water_mib,
            last.reserved_mib,
            last.overflows
        );
    }
    let _ = writeln!(md, "\nWarnings and errors the service logged (digits as #), with counts:\n");
    if s.warnings.is_empty() {
        let _ = writeln!(md, "- none");
    }
    for (w, n) in &s.warnings {
        let _ = writeln!(md, "- {n} × `{w}`");
    }
    let _ = writeln!(md, "\n## Left in shared memory\n");
    let _ = writeln!(
        md,
        "Entries of `/dev/shm` and `/tmp/iceoryx2` after everything stopped that were not there before the \
         soak ({} before, {} after, {gone} of the earlier ones gone). Other iceoryx2 users on the machine \
         (tests running at the same time) would show here too.\n",
        shm_before.len(),
        shm_after.len()
    );
    if left.is_empty() {
        let _ = writeln!(md, "- none");
    }
    for l in &left {
        let _ = writeln!(md, "- `{l}`");
    }
    let _ = writeln!(
        md,
        "\nChildren stopped at the end: {clean_child_exits} of {child_stops} exited 0 after their stdin closed.\n"
    );
    let _ = writeln!(md, "## Events\n");
    for l in &events.lines {
        let _ = writeln!(md, "- {l}");
    }
    let _ = writeln!(md, "\nService log: `{}`.", log.display());
    drop(s);
    if let Some(dir) = args.report.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&args.report, &md)?;
    println!("{md}");
    eprintln!("soak: report written to {}", args.report.display());
    Ok(if verdict_ok { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// The library's description of a `dfn_status` code.
fn status_name(code: i32) -> String {
    let ptr = dfinenet_ffi::dfn_status_str(code);
    if ptr.is_null() {
        return format!("status {code}");
    }
    // SAFETY: dfn_status_str returns a static NUL-terminated string for every code.
    unsafe { std::ffi::CStr::from_ptr(ptr) }.to_string_lossy().into_owned()
}
