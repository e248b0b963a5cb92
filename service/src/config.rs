//! What `dfinenet-service` runs with: a TOML file (every key optional, unknown keys refused),
//! overridden by command-line flags. `dfinenet-service --print-config` shows the result.

use std::path::{Path, PathBuf};

use dfinenet_transport::services::Capacity;
use serde::{Deserialize, Serialize};

/// The service's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServiceConfig {
    /// Base iceoryx2 service name; frames go to `<name>/frames`, results to `<name>/results`.
    pub service_name: String,
    /// Depth graph; none = the shipped model embedded in the binary.
    pub depth_model: Option<PathBuf>,
    /// Pose graph; none = the shipped model.
    pub pose_model: Option<PathBuf>,
    /// Sensor geometry: the largest frame accepted, pixels (larger frames get an error result).
    pub max_width: u32,
    /// See `max_width`.
    pub max_height: u32,
    /// Clients that may publish at once.
    pub max_clients: usize,
    /// Result subscribers (clients and observers).
    pub max_result_subscribers: usize,
    /// Pin the engine's depth and pose workers to the first two cores.
    pub pin_workers: bool,
    /// Threads for the depth graph (1: the depth worker alone; 2: tract splits its matrix
    /// products over both cores, the default).
    pub depth_threads: usize,
    /// Pin the service loop to this core (none: not pinned).
    pub service_cpu: Option<usize>,
    /// SCHED_FIFO priority 1–99 for the service loop (none: normal scheduling; needs
    /// CAP_SYS_NICE, a refusal is logged and the service goes on).
    pub realtime_priority: Option<i32>,
    /// Frame → result budget, ms; results over it are counted and logged.
    pub latency_budget_ms: f64,
    /// Fixed memory for the frame path, MiB (0: system allocator).
    pub memory_budget_mib: usize,
    /// Refuse frames with no valid depth sample.
    pub require_valid_depth: bool,
    /// A gap between frames above this drops the previous frame (no pose across it), ms.
    pub max_frame_gap_ms: u64,
    /// Seconds between statistics lines in the log (0: none).
    pub stats_interval_s: f64,
    /// Log filter (env_logger syntax; `RUST_LOG` wins when set).
    pub log_level: String,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        Self {
            service_name: dfinenet_transport::services::DEFAULT_SERVICE_NAME.to_string(),
            depth_model: None,
            pose_model: None,
            max_width: 1280,
            max_height: 720,
            max_clients: Capacity::default().max_clients,
            max_result_subscribers: Capacity::default().max_result_subscribers,
            pin_workers: dfinenet_abi::DFN_DEFAULT_PIN_WORKERS != 0,
            depth_threads: usize::from(dfinenet_abi::DFN_DEFAULT_DEPTH_THREADS),
            service_cpu: None,
            realtime_priority: None,
            latency_budget_ms: 40.0,
            memory_budget_mib: (dfinenet_abi::DFN_DEFAULT_MEMORY_BUDGET >> 20) as usize,
            require_valid_depth: dfinenet_abi::DFN_DEFAULT_REQUIRE_VALID_DEPTH != 0,
            max_frame_gap_ms: dfinenet_abi::DFN_DEFAULT_MAX_FRAME_GAP_US / 1_000,
            stats_interval_s: 10.0,
            log_level: "info".to_string(),
        }
    }
}

/// A config file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Unreadable file.
    #[error("config file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not TOML, an unknown key, or a value of the wrong type.
    #[error("config file {path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// toml's message (line and column included).
        message: String,
    },
    /// Parsed, but a value is out of range.
    #[error("config: {0}")]
    Invalid(String),
}

impl ServiceConfig {
    /// Reads a TOML config file (missing keys keep their defaults).
    ///
    /// # Errors
    /// [`ConfigError::Io`], [`ConfigError::Parse`].
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { path: path.into(), source })?;
        Self::from_toml(&text).map_err(|message| ConfigError::Parse { path: path.into(), message })
    }

    /// Parses TOML text.
    ///
    /// # Errors
    /// toml's message.
    pub fn from_toml(text: &str) -> Result<Self, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }

    /// The config as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot print config: {e}"))
    }

    /// Refuses values that cannot work.
    ///
    /// # Errors
    /// [`ConfigError::Invalid`] naming the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |m: &str| Err(ConfigError::Invalid(m.to_string()));
        if self.service_name.is_empty() {
            return bad("service_name is empty");
        }
        if self.max_width == 0 || self.max_height == 0 || self.max_width > 16_384 || self.max_height > 16_384 {
            return bad("max_width and max_height must be 1..=16384");
        }
        if self.max_clients == 0 || self.max_result_subscribers == 0 {
            return bad("max_clients and max_result_subscribers must be at least 1");
        }
        if !(self.latency_budget_ms.is_finite() && self.latency_budget_ms > 0.0) {
            return bad("latency_budget_ms must be a positive number");
        }
        if !(self.stats_interval_s.is_finite() && self.stats_interval_s >= 0.0) {
            return bad("stats_interval_s must be ≥ 0");
        }
        if let Some(p) = self.realtime_priority {
            if !(1..=99).contains(&p) {
                return bad("realtime_priority must be 1..=99");
            }
        }
        if self.depth_model.is_some() != self.pose_model.is_some() {
            return bad("give both depth_model and pose_model, or neither (the shipped model)");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_and_partial_files_keep_defaults() {
        let c = ServiceConfig::default();
        assert_eq!(ServiceConfig::from_toml(&c.to_toml()).unwrap(), c);
        let partial = ServiceConfig::from_toml("service_name = \"cam0\"\nmax_width = 640\n").unwrap();
        assert_eq!((partial.service_name.as_str(), partial.max_width, partial.max_height), ("cam0", 640, 720));
        partial.validate().unwrap();
    }

    #[test]
    fn unknown_keys_wrong_types_and_bad_values_are_refused() {
        assert!(ServiceConfig::from_toml("max_widht = 640").unwrap_err().contains("max_widht"));
        assert!(ServiceConfig::from_toml("max_width = \"big\"").is_err());
        let mut c = ServiceConfig { latency_budget_ms: f64::NAN, ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("latency_budget_ms"));
        c = ServiceConfig { depth_model: Some("d.onnx".into()), ..Default::default() };
        assert!(c.validate().unwrap_err().to_string().contains("pose_model"));
        c = ServiceConfig { realtime_priority: Some(0), ..Default::default() };
        assert!(c.validate().is_err());
    }
}
