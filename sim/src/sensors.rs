//! Depth-sensor models (design §6), each turning exact z-depth into what a real sensor
//! would give, with explicit seeds. 0 = missing everywhere.
//!
//! - `paper`: the DFineNet protocol — keep a random 7 % of valid pixels, add N(0, (f·D)²)
//!   with f = 0.5, drop samples that became ≤ 0;
//! - `lidar16/32/64`: beams at fixed elevations (VLP-16, HDL-32E, HDL-64E-like), sampled at
//!   the sensor's azimuth step, with range noise;
//! - `stereo`: disparity noise (depth error ∝ depth²), holes at low texture and beyond range;
//! - `tof`: dense, noise growing with depth, limited range, flying pixels removed at edges;
//! - `vio`: a few hundred points where the image has texture (corners a visual-inertial
//!   odometry front end tracks and triangulates), with 5 % depth noise.

use rand::seq::index::sample;
use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::camera::Camera;

/// A sensor model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorModel {
    /// Random `keep` fraction of valid pixels, Gaussian noise σ = `noise_factor`·D.
    Paper {
        /// Fraction of valid pixels kept (paper: 0.07).
        keep: f64,
        /// σ / depth (paper: 0.5).
        noise_factor: f64,
    },
    /// Rotating LiDAR with `beams` scanlines.
    Lidar {
        /// 16, 32 or 64.
        beams: u32,
    },
    /// Stereo camera pair.
    Stereo {
        /// Baseline, m.
        baseline_m: f64,
        /// Disparity noise σ, pixels.
        disparity_sigma_px: f64,
    },
    /// Time-of-flight camera.
    Tof {
        /// Maximum range, m.
        max_range_m: f64,
    },
    /// Triangulated feature points of a visual-inertial odometry front end.
    Vio {
        /// Points per frame.
        points: u32,
        /// σ / depth.
        noise_factor: f64,
    },
}

impl SensorModel {
    /// The paper's protocol (7 %, f = 0.5).
    pub const PAPER: SensorModel = SensorModel::Paper { keep: 0.07, noise_factor: 0.5 };

    /// The paper's sampling without its noise (7 %, f = 0): "clean sparse input".
    pub const CLEAN: SensorModel = SensorModel::Paper { keep: 0.07, noise_factor: 0.0 };

    /// Every name [`SensorModel::parse`] accepts.
    pub const NAMES: [&'static str; 8] = ["paper", "clean", "lidar16", "lidar32", "lidar64", "stereo", "tof", "vio"];

    /// Parses `paper`, `clean`, `lidar16`, `lidar32`, `lidar64`, `stereo`, `tof`, `vio`.
    pub fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "paper" => Self::PAPER,
            "clean" => Self::CLEAN,
            "lidar16" => SensorModel::Lidar { beams: 16 },
            "lidar32" => SensorModel::Lidar { beams: 32 },
            "lidar64" => SensorModel::Lidar { beams: 64 },
            "stereo" => SensorModel::Stereo { baseline_m: 0.12, disparity_sigma_px: 0.25 },
            "tof" => SensorModel::Tof { max_range_m: 5.0 },
            "vio" => SensorModel::Vio { points: 400, noise_factor: 0.05 },
            _ => return None,
        })
    }

    /// Folder name in a sequence: `sparse_<name>`.
    pub fn name(&self) -> String {
        match *self {
            SensorModel::Paper { noise_factor: 0.0, .. } => "clean".into(),
            SensorModel::Paper { .. } => "paper".into(),
            SensorModel::Lidar { beams } => format!("lidar{beams}"),
            SensorModel::Stereo { .. } => "stereo".into(),
            SensorModel::Tof { .. } => "tof".into(),
            SensorModel::Vio { .. } => "vio".into(),
        }
    }

    /// Simulates the sensor on exact z-depth `depth_m` (0 = no surface) seen by `camera`;
    /// `rgb` is the rendered image (stereo needs its texture).
    pub fn measure(&self, depth_m: &[f32], rgb: &[u8], camera: &Camera, rng: &mut impl Rng) -> Vec<f32> {
        match *self {
            SensorModel::Paper { keep, noise_factor } => paper(depth_m, keep, noise_factor, rng),
            SensorModel::Lidar { beams } => lidar(depth_m, camera, beams, rng),
            SensorModel::Stereo { baseline_m, disparity_sigma_px } => {
                stereo(depth_m, rgb, camera, baseline_m, disparity_sigma_px, rng)
            }
            SensorModel::Tof { max_range_m } => tof(depth_m, camera, max_range_m, rng),
            SensorModel::Vio { points, noise_factor } => vio(depth_m, rgb, camera, points, noise_factor, rng),
        }
    }
}

fn paper(depth: &[f32], keep: f64, f: f64, rng: &mut impl Rng) -> Vec<f32> {
    let valid: Vec<usize> = depth.iter().enumerate().filter(|(_, d)| **d > 0.0).map(|(i, _)| i).collect();
    let n = (keep * valid.len() as f64).round() as usize;
    let mut out = vec![0.0f32; depth.len()];
    let mut chosen: Vec<usize> = sample(rng, valid.len(), n).into_iter().map(|k| valid[k]).collect();
    chosen.sort_unstable(); // noise drawn in pixel order: same seed, same samples
    let unit = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!());
    for i in chosen {
        let d = f64::from(depth[i]);
        let noisy = d + f * d * unit.sample(rng);
        if noisy > 0.0 {
            out[i] = noisy as f32;
        }
    }
    out
}

/// Beam elevations (radians, upward positive) of common LiDARs.
pub fn lidar_elevations(beams: u32) -> Vec<f64> {
    let (lo, hi) = match beams {
        16 => (-15.0f64, 15.0f64), // VLP-16: 2° steps
        32 => (-30.67, 10.67),     // HDL-32E: 1.33° steps
        _ => (-24.9, 2.0),         // HDL-64E: ~0.43° steps
    };
    let n = beams.max(2);
    (0..n).map(|i| (lo + (hi - lo) * f64::from(i) / f64::from(n - 1)).to_radians()).collect()
}

fn lidar(depth: &[f32], camera: &Camera, beams: u32, rng: &mut impl Rng) -> Vec<f32> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut out = vec![0.0f32; w * h];
    let azimuth_step = 0.2f64.to_radians();
    let noise = Normal::new(0.0, 0.02).unwrap_or_else(|_| unreachable!());
    let elevations = lidar_elevations(beams);
    // azimuths covering the image: α = atan((u − cx)/fx)
    let a0 = ((0.0 - camera.cx) / camera.fx).atan();
    let a1 = ((w as f64 - 1.0 - camera.cx) / camera.fx).atan();
    let mut a = (a0 / azimuth_step).ceil() * azimuth_step;
    while a <= a1 {
        let u = camera.fx * a.tan() + camera.cx;
        let col = u.round() as usize;
        for &e in &elevations {
            // a cone of constant elevation meets the image plane at v = cy − fy·tan(e)/cos(α)
            let v = camera.cy - camera.fy * e.tan() / a.cos();
            if v < -0.5 || v >= h as f64 - 0.5 || col >= w {
                continue;
            }
            let i = v.round() as usize * w + col;
            let z = f64::from(depth[i]);
            if z > 0.0 {
                // range noise along the beam, converted back to z-depth
                let range = z / (a.cos() * e.cos());
                let noisy = (range + noise.sample(rng)) * a.cos() * e.cos();
                if noisy > 0.0 && range < 120.0 {
                    out[i] = noisy as f32;
                }
            }
        }
        a += azimuth_step;
    }
    out
}

/// Texture strength for block matching: mean absolute horizontal grey-level gradient over
/// a 5×5 window, via a summed-area table (O(1) per pixel).
fn texture_strength(rgb: &[u8], w: usize, h: usize) -> Vec<f32> {
    let grey: Vec<f32> =
        rgb.chunks_exact(3).map(|p| (f32::from(p[0]) + f32::from(p[1]) + f32::from(p[2])) / 3.0).collect();
    // sat[(y+1)*(w+1) + x+1] = Σ |g(x+1,y) − g(x,y)| over the rectangle up to (x, y)
    let mut sat = vec![0.0f64; (w + 1) * (h + 1)];
    for y in 0..h {
        let mut row = 0.0f64;
        for x in 0..w {
            let g = if x + 1 < w { (grey[y * w + x + 1] - grey[y * w + x]).abs() } else { 0.0 };
            row += f64::from(g);
            sat[(y + 1) * (w + 1) + x + 1] = sat[y * (w + 1) + x + 1] + row;
        }
    }
    let mut out = vec![0.0f32; w * h];
    for y in 2..h.saturating_sub(2) {
        for x in 2..w.saturating_sub(2) {
            let (x0, x1, y0, y1) = (x - 2, x + 2, y - 2, y + 3); // 4 gradients × 5 rows
            let sum = sat[y1 * (w + 1) + x1] - sat[y0 * (w + 1) + x1] - sat[y1 * (w + 1) + x0] + sat[y0 * (w + 1) + x0];
            out[y * w + x] = (sum / 20.0) as f32;
        }
    }
    out
}

fn stereo(depth: &[f32], rgb: &[u8], camera: &Camera, baseline: f64, sigma_px: f64, rng: &mut impl Rng) -> Vec<f32> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut out = vec![0.0f32; w * h];
    let noise = Normal::new(0.0, sigma_px).unwrap_or_else(|_| unreachable!());
    let fb = camera.fx * baseline;
    let texture = texture_strength(rgb, w, h);
    for (i, (&z, &tex)) in depth.iter().zip(&texture).enumerate() {
        // block matching fails without texture (and at the 2-pixel border, where tex = 0)
        if z <= 0.0 || tex < 2.0 {
            continue;
        }
        let disparity = fb / f64::from(z) + noise.sample(rng);
        if disparity < 1.0 {
            continue; // beyond the matcher's range
        }
        if rng.random_bool(0.03) {
            continue; // mismatches rejected by the left-right check
        }
        out[i] = (fb / disparity) as f32;
    }
    out
}

fn tof(depth: &[f32], camera: &Camera, max_range: f64, rng: &mut impl Rng) -> Vec<f32> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut out = vec![0.0f32; w * h];
    let unit = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!());
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let i = y * w + x;
            let z = f64::from(depth[i]);
            if z <= 0.0 || z > max_range {
                continue;
            }
            // mixed pixels at depth edges are filtered out, as ToF drivers do
            let edge = [i - 1, i + 1, i - w, i + w].iter().any(|&j| (f64::from(depth[j]) - z).abs() > 0.05 * z);
            if edge || rng.random_bool(0.01) {
                continue;
            }
            let sigma = 0.005 + 0.004 * z * z;
            out[i] = (z + sigma * unit.sample(rng)).max(0.0) as f32;
        }
    }
    out
}

/// `points` textured pixels drawn with probability ∝ texture² (weighted sampling without
/// replacement, Efraimidis–Spirakis keys), each with Gaussian noise σ = `f`·D.
fn vio(depth: &[f32], rgb: &[u8], camera: &Camera, points: u32, f: f64, rng: &mut impl Rng) -> Vec<f32> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    let texture = texture_strength(rgb, w, h);
    let mut keys: Vec<(f64, usize)> = depth
        .iter()
        .zip(&texture)
        .enumerate()
        .filter(|(_, (&z, &t))| z > 0.0 && t > 0.0)
        .map(|(i, (_, &t))| {
            let u: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
            (u.ln() / (f64::from(t) * f64::from(t)), i) // larger key = chosen
        })
        .collect();
    let n = (points as usize).min(keys.len());
    let mut out = vec![0.0f32; w * h];
    if n == 0 {
        return out;
    }
    keys.select_nth_unstable_by(n - 1, |a, b| b.0.total_cmp(&a.0));
    let mut chosen: Vec<usize> = keys[..n].iter().map(|&(_, i)| i).collect();
    chosen.sort_unstable(); // noise drawn in pixel order: same seed, same samples
    let unit = Normal::new(0.0, 1.0).unwrap_or_else(|_| unreachable!());
    for i in chosen {
        let d = f64::from(depth[i]);
        let noisy = d * (1.0 + f * unit.sample(rng));
        if noisy > 0.0 {
            out[i] = noisy as f32;
        }
    }
    out
}
