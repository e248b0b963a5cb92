//! What machine a measurement ran on, and what the process used (Linux /proc).

use serde::Serialize;

/// CPU and OS facts printed with every figure.
#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    /// `model name` from /proc/cpuinfo.
    pub cpu_model: String,
    /// Logical CPUs available to this process.
    pub cores: usize,
    /// SIMD flags that matter to tract (subset of /proc/cpuinfo flags).
    pub simd_flags: Vec<String>,
    /// `uname -r`-like kernel release.
    pub kernel: String,
}

impl Machine {
    /// Reads /proc; unknown fields are "unknown".
    pub fn probe() -> Self {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let field = |name: &str| {
            cpuinfo
                .lines()
                .find(|l| l.starts_with(name))
                .and_then(|l| l.split(':').nth(1))
                .map(|v| v.trim().to_owned())
                .unwrap_or_else(|| "unknown".into())
        };
        let flags = field("flags");
        let simd_flags = ["sse4_1", "sse4_2", "avx", "avx2", "fma", "f16c", "avx512f", "avx512vnni"]
            .iter()
            .filter(|f| flags.split_whitespace().any(|x| x == **f))
            .map(|f| f.to_string())
            .collect();
        Self {
            cpu_model: field("model name"),
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            simd_flags,
            kernel: std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default().trim().to_owned(),
        }
    }
}

/// User + system CPU time of the whole process (all threads), seconds.
pub fn process_cpu_seconds() -> f64 {
    // fields 14 and 15 of /proc/self/stat, in clock ticks (100 Hz on Linux)
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after_comm = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after_comm.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// Peak resident set size, MiB (VmHWM).
pub fn peak_rss_mib() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<f64>().ok())
        .map_or(0.0, |kb| kb / 1024.0)
}
