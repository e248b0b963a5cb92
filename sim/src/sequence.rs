//! Generating a whole sequence into a TUM-layout folder, frames in parallel. Every frame
//! draws its randomness from its own ChaCha stream of the seed, so the output is
//! byte-identical for a seed whatever the thread count.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use nalgebra::Isometry3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::camera::Camera;
use crate::motion::{Motion, MotionKind};
use crate::render::{render, Photometric, Rendered};
use crate::scene::{build, Scene, SceneKind, SceneOptions};
use crate::sensors::SensorModel;
use crate::tum::{write_gray16, write_gray8, write_rgb8, Calibration, TumError};

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceConfig {
    /// Number of frames.
    pub frames: usize,
    /// Seed: same seed, same bytes.
    pub seed: u64,
    /// Kind of place.
    pub scene: SceneKind,
    /// Camera platform.
    pub motion: MotionKind,
    /// Intrinsics and image size.
    pub camera: Camera,
    /// Simulated sensor inputs, one `sparse_<name>` folder each.
    pub sensors: Vec<SensorModel>,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Moving objects in the scene (the explainability mask's reason to exist).
    pub moving_objects: usize,
    /// Exposure changes, vignetting and sensor noise on (off: an exact Lambertian image).
    pub photometric_effects: bool,
    /// Depth PNG units per metre; None: the scene's default (5000 indoors, 256 outdoors).
    pub depth_factor: Option<f64>,
    /// Adaptive anti-aliasing of the colour image (4 extra samples at edges).
    pub anti_aliasing: bool,
    /// Worker threads (0: all cores).
    pub threads: usize,
}

impl Default for SequenceConfig {
    fn default() -> Self {
        Self {
            frames: 300,
            seed: 0,
            scene: SceneKind::Room,
            motion: MotionKind::Handheld,
            camera: Camera::TUM_FR1,
            sensors: ["paper", "lidar32", "stereo", "tof"].iter().filter_map(|s| SensorModel::parse(s)).collect(),
            rate_hz: 30.0,
            moving_objects: 0,
            photometric_effects: true,
            depth_factor: None,
            anti_aliasing: true,
            threads: 0,
        }
    }
}

/// Errors of [`generate`].
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// Writing failed.
    #[error(transparent)]
    Io(#[from] TumError),
    /// A bad configuration value.
    #[error("invalid configuration: {0}")]
    Config(String),
}

/// The scene, motion and per-frame renders of a configuration, without touching disk.
pub struct Simulation {
    config: SequenceConfig,
    scene: Scene,
    motion: Motion,
    exposure_phase: [f64; 2],
}

/// One simulated frame.
pub struct SimFrame {
    /// Time since the first frame, s.
    pub t_s: f64,
    /// `T_world←cam`.
    pub world_from_cam: Isometry3<f64>,
    /// Image, exact depth, moving-object mask.
    pub rendered: Rendered,
    /// One depth image per configured sensor, metres.
    pub sensors: Vec<Vec<f32>>,
}

fn stream(seed: u64, id: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(id);
    rng
}

impl Simulation {
    /// Builds the scene and motion of `config`.
    pub fn new(config: SequenceConfig) -> Result<Self, SimError> {
        if config.frames == 0
            || config.rate_hz.is_nan()
            || config.rate_hz <= 0.0
            || config.camera.width == 0
            || config.camera.height == 0
        {
            return Err(SimError::Config("frames, rate and image size must be positive".into()));
        }
        if let Some(f) = config.depth_factor.filter(|f| !(f.is_finite() && *f > 0.0)) {
            return Err(SimError::Config(format!("depth factor {f} must be positive")));
        }
        let mut rng = stream(config.seed, 0);
        let (scene, motion) =
            build(SceneOptions { kind: config.scene, moving_objects: config.moving_objects }, config.motion, &mut rng);
        let exposure_phase = [rng.random_range(0.0..6.3), rng.random_range(0.0..6.3)];
        Ok(Self { config, scene, motion, exposure_phase })
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The configuration.
    pub fn config(&self) -> &SequenceConfig {
        &self.config
    }

    /// Depth PNG units per metre.
    pub fn depth_factor(&self) -> f64 {
        self.config.depth_factor.unwrap_or_else(|| self.config.scene.default_depth_factor())
    }

    /// `T_world←cam` of frame `k`.
    pub fn pose(&self, k: usize) -> Isometry3<f64> {
        self.motion.pose(k as f64 / self.config.rate_hz)
    }

    /// Renders frame `k` and simulates its sensors.
    pub fn frame(&self, k: usize) -> SimFrame {
        let t_s = k as f64 / self.config.rate_hz;
        let world_from_cam = self.motion.pose(t_s);
        let mut rng = stream(self.config.seed, 1 + 64 * k as u64);
        let photometric = if self.config.photometric_effects {
            let [a, b] = self.exposure_phase;
            Photometric {
                exposure: (1.0 + 0.12 * (0.4 * t_s + a).sin() + 0.05 * (1.7 * t_s + b).sin()) as f32,
                vignetting: 0.35,
                noise_levels: 2.0,
            }
        } else {
            Photometric::CLEAN
        };
        let rendered = render(
            &self.scene,
            &self.config.camera,
            &world_from_cam,
            t_s,
            &photometric,
            self.config.anti_aliasing,
            &mut rng,
        );
        let sensors = self
            .config
            .sensors
            .iter()
            .enumerate()
            .map(|(i, s)| {
                s.measure(
                    &rendered.depth_m,
                    &rendered.rgb,
                    &self.config.camera,
                    &mut stream(self.config.seed, 2 + 64 * k as u64 + i as u64),
                )
            })
            .collect();
        SimFrame { t_s, world_from_cam, rendered, sensors }
    }
}

/// TUM timestamps: seconds, 6 decimals, starting at 1.0.
pub fn timestamp(k: usize, rate_hz: f64) -> String {
    format!("{:.6}", 1.0 + k as f64 / rate_hz)
}

/// Metres → PNG units; out-of-range or missing → 0.
pub fn encode_depth(depth_m: &[f32], factor: f64) -> Vec<u16> {
    depth_m
        .iter()
        .map(|&d| {
            let v = f64::from(d) * factor + 0.5; // rounds: v > 0 here, `as` truncates
            if d > 0.0 && (1.0..f64::from(u16::MAX) + 1.0).contains(&v) {
                v as u16
            } else {
                0
            }
        })
        .collect()
}

/// Metres → PNG units for a *prediction*: a depth beyond the format's range saturates at its
/// largest value (13.1 m at TUM's 5000 units per metre) instead of becoming "missing", which a
/// scorer reading the PNG would count as 0 m; below one unit it is one unit; missing, NaN and
/// depth ≤ 0 stay 0.
pub fn encode_prediction(depth_m: &[f32], factor: f64) -> Vec<u16> {
    depth_m
        .iter()
        .map(|&d| {
            let v = f64::from(d) * factor + 0.5;
            if d > 0.0 && v.is_finite() {
                v.clamp(1.0, f64::from(u16::MAX)) as u16
            } else if d == f32::INFINITY {
                u16::MAX
            } else {
                0
            }
        })
        .collect()
}

fn write_text(path: PathBuf, text: String) -> Result<(), SimError> {
    std::fs::write(&path, text).map_err(|source| SimError::Io(TumError::Io { path, source }))
}

fn mkdir(path: &Path) -> Result<(), SimError> {
    std::fs::create_dir_all(path).map_err(|source| SimError::Io(TumError::Io { path: path.to_path_buf(), source }))
}

/// Writes the sequence of `config` into `out`; `progress` is called with the number of
/// frames done so far (from worker threads).
pub fn generate(config: SequenceConfig, out: &Path, progress: &(dyn Fn(usize) + Sync)) -> Result<(), SimError> {
    let sim = Simulation::new(config)?;
    let cfg = sim.config().clone();
    let factor = sim.depth_factor();
    let sensor_names: Vec<String> = cfg.sensors.iter().map(SensorModel::name).collect();
    mkdir(&out.join("rgb"))?;
    mkdir(&out.join("depth"))?;
    for name in &sensor_names {
        mkdir(&out.join(format!("sparse_{name}")))?;
    }
    if cfg.moving_objects > 0 {
        mkdir(&out.join("moving"))?;
    }
    let threads =
        if cfg.threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { cfg.threads };
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let poses: Mutex<Vec<Option<Isometry3<f64>>>> = Mutex::new(vec![None; cfg.frames]);
    let first_error: Mutex<Option<SimError>> = Mutex::new(None);
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                if k >= cfg.frames || first_error.lock().map(|e| e.is_some()).unwrap_or(true) {
                    break;
                }
                let f = sim.frame(k);
                let ts = timestamp(k, cfg.rate_hz);
                let mut result = write_rgb8(&out.join("rgb").join(format!("{ts}.png")), w, h, &f.rendered.rgb)
                    .and_then(|()| {
                        write_gray16(
                            &out.join("depth").join(format!("{ts}.png")),
                            w,
                            h,
                            &encode_depth(&f.rendered.depth_m, factor),
                        )
                    });
                for (name, depth) in sensor_names.iter().zip(&f.sensors) {
                    result = result.and_then(|()| {
                        write_gray16(
                            &out.join(format!("sparse_{name}")).join(format!("{ts}.png")),
                            w,
                            h,
                            &encode_depth(depth, factor),
                        )
                    });
                }
                if cfg.moving_objects > 0 {
                    let mask: Vec<u8> = f.rendered.moving.iter().map(|&m| m * 255).collect();
                    result =
                        result.and_then(|()| write_gray8(&out.join("moving").join(format!("{ts}.png")), w, h, &mask));
                }
                match result {
                    Ok(()) => {
                        if let Ok(mut p) = poses.lock() {
                            p[k] = Some(f.world_from_cam);
                        }
                        progress(done.fetch_add(1, Ordering::SeqCst) + 1);
                    }
                    Err(e) => {
                        if let Ok(mut slot) = first_error.lock() {
                            slot.get_or_insert(SimError::Io(e));
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().ok().flatten() {
        return Err(e);
    }
    let poses = poses.into_inner().unwrap_or_default();

    let header =
        |what: &str| format!("# {what}\n# generated by dfinenet-sim, seed {}\n# timestamp filename\n", cfg.seed);
    let (mut rgb, mut depth, mut assoc) = (header("color images"), header("depth maps"), String::new());
    let mut gt = format!("# ground truth trajectory T_world<-cam\n# generated by dfinenet-sim, seed {}\n# timestamp tx ty tz qx qy qz qw\n", cfg.seed);
    let mut sensor_lists: Vec<String> =
        sensor_names.iter().map(|n| header(&format!("simulated sensor input '{n}'"))).collect();
    for (k, pose) in poses.iter().enumerate() {
        let ts = timestamp(k, cfg.rate_hz);
        rgb += &format!("{ts} rgb/{ts}.png\n");
        depth += &format!("{ts} depth/{ts}.png\n");
        assoc += &format!("{ts} rgb/{ts}.png {ts} depth/{ts}.png\n");
        for (list, name) in sensor_lists.iter_mut().zip(&sensor_names) {
            *list += &format!("{ts} sparse_{name}/{ts}.png\n");
        }
        if let Some(p) = pose {
            let t = p.translation.vector;
            let q = p.rotation.quaternion();
            let s = if q.w < 0.0 { -1.0 } else { 1.0 };
            gt += &format!(
                "{ts} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9}\n",
                t.x,
                t.y,
                t.z,
                s * q.i,
                s * q.j,
                s * q.k,
                s * q.w
            );
        }
    }
    write_text(out.join("rgb.txt"), rgb)?;
    write_text(out.join("depth.txt"), depth)?;
    write_text(out.join("associations.txt"), assoc)?;
    write_text(out.join("groundtruth.txt"), gt)?;
    for (list, name) in sensor_lists.into_iter().zip(&sensor_names) {
        write_text(out.join(format!("sparse_{name}.txt")), list)?;
    }
    write_text(out.join("calibration.txt"), Calibration { camera: cfg.camera, depth_factor: factor }.to_text())?;
    write_text(
        out.join("simulation.txt"),
        format!(
            "generator dfinenet-sim {}\nseed {}\nscene {}\nmotion {}\nframes {}\nrate_hz {}\nsensors {}\nmoving_objects {}\nphotometric_effects {}\nanti_aliasing {}\n",
            env!("CARGO_PKG_VERSION"),
            cfg.seed,
            cfg.scene.name(),
            cfg.motion.name(),
            cfg.frames,
            cfg.rate_hz,
            sensor_names.join(","),
            cfg.moving_objects,
            cfg.photometric_effects,
            cfg.anti_aliasing
        ),
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_prediction_beyond_the_png_range_saturates_where_ground_truth_goes_missing() {
        let depth = [0.5, 13.0, 13.2, 40.0, f32::INFINITY, 0.0, -1.0, f32::NAN, 1e-6];
        assert_eq!(encode_prediction(&depth, 5000.0), vec![2500, 65000, 65535, 65535, 65535, 0, 0, 0, 1]);
        assert_eq!(encode_depth(&depth, 5000.0), vec![2500, 65000, 0, 0, 0, 0, 0, 0, 0]);
    }
}
