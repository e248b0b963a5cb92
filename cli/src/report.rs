//! Metrics (design §7, computed by dfinenet-eval) and how they are printed and stored.

use dfinenet_eval::{depth, trajectory};
use dfinenet_runtime::nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

/// Depth errors, means over images.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct DepthMetrics {
    pub rmse_mm: f64,
    pub mae_mm: f64,
    pub irmse_per_km: f64,
    pub imae_per_km: f64,
    pub images: u64,
    /// Depth-boundary F1, precision and recall (design §7), means over the images whose
    /// ground truth has boundaries; `None` when none had.
    #[serde(default)]
    pub boundary_f1: Option<f64>,
    #[serde(default)]
    pub boundary_precision: Option<f64>,
    #[serde(default)]
    pub boundary_recall: Option<f64>,
}

impl From<depth::DepthErrors> for DepthMetrics {
    fn from(e: depth::DepthErrors) -> Self {
        Self {
            rmse_mm: e.rmse_mm,
            mae_mm: e.mae_mm,
            irmse_per_km: e.irmse_per_km,
            imae_per_km: e.imae_per_km,
            images: e.images,
            boundary_f1: e.boundaries.map(|b| b.f1),
            boundary_precision: e.boundaries.map(|b| b.precision),
            boundary_recall: e.boundaries.map(|b| b.recall),
        }
    }
}

/// Trajectory errors against ground truth.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct PoseMetrics {
    /// ATE: translation RMSE after a rigid (no scale) alignment, m.
    pub ate_rmse_m: f64,
    /// RPE over consecutive frames: translation RMSE, m.
    pub rpe_trans_rmse_m: f64,
    /// RPE over consecutive frames: rotation RMSE, degrees.
    pub rpe_rot_rmse_deg: f64,
    /// Matched poses.
    pub poses: usize,
    /// The estimate's path length over the true one (1 = right scale); 0 when unknown.
    #[serde(default)]
    pub path_scale: f64,
    /// ATE after a similarity alignment (rotation, translation and scale), m: the error of
    /// the trajectory's shape whatever its scale.
    #[serde(default)]
    pub ate_scaled_rmse_m: f64,
    /// RPE over 1 s (matched poses as many frames apart as the ground truth has per second):
    /// translation RMSE, m; `None` when the run is shorter than that.
    #[serde(default)]
    pub rpe_1s_trans_rmse_m: Option<f64>,
    /// RPE over 1 s: rotation RMSE, degrees.
    #[serde(default)]
    pub rpe_1s_rot_rmse_deg: Option<f64>,
}

/// What a run or an evaluation measured.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Metrics {
    pub depth: Option<DepthMetrics>,
    pub pose: Option<PoseMetrics>,
    /// The constant-identity baseline (the camera never moves) on the same timestamps.
    pub identity_pose: Option<PoseMetrics>,
    /// Constant velocity from the estimate's own past: each frame repeats the previous
    /// estimated motion (causal; what a motion prior alone would give).
    #[serde(default)]
    pub constant_velocity_pose: Option<PoseMetrics>,
    /// Constant velocity from the true past: each frame repeats the previous true motion
    /// (the bar a pose estimate must clear on a smoothly moving camera).
    #[serde(default)]
    pub constant_velocity_truth_pose: Option<PoseMetrics>,
}

/// The trajectory that starts where `poses` starts and repeats, at each step, the previous
/// step's motion of `poses` (the first step does not move).
fn constant_velocity(poses: &[trajectory::Stamped]) -> Vec<trajectory::Stamped> {
    let mut out: Vec<trajectory::Stamped> = Vec::with_capacity(poses.len());
    for (k, (t, _)) in poses.iter().enumerate() {
        let pose = match k {
            0 => poses[0].1,
            1 => out[0].1,
            _ => out[k - 1].1 * (poses[k - 2].1.inverse() * poses[k - 1].1),
        };
        out.push((*t, pose));
    }
    out
}

/// Latency percentiles of the engine's whole call, ms.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
pub struct Latency {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub max: f64,
    pub mean: f64,
    pub frames: usize,
}

impl Latency {
    /// Nearest-rank percentiles of `ms`.
    pub fn of(ms: &[f64]) -> Self {
        let mut v = ms.to_vec();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| {
            if v.is_empty() {
                return 0.0;
            }
            let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
            v[rank - 1]
        };
        let mean = if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 };
        Self { p50: at(0.5), p90: at(0.9), p99: at(0.99), max: at(1.0), mean, frames: v.len() }
    }
}

/// Frames per second of a trajectory: one over its median time step, rounded (1 when it
/// has fewer than two poses or does not advance).
fn frames_per_second(poses: &[trajectory::Stamped]) -> usize {
    let mut steps: Vec<f64> = poses.windows(2).map(|w| w[1].0 - w[0].0).filter(|dt| *dt > 0.0).collect();
    steps.sort_by(f64::total_cmp);
    match steps.get(steps.len() / 2) {
        Some(dt) => ((1.0 / dt).round() as usize).max(1),
        None => 1,
    }
}

/// ATE and RPE of `estimate` against `reference`, both `T_world←cam` with timestamps.
pub fn pose_metrics(reference: &[trajectory::Stamped], estimate: &[trajectory::Stamped]) -> Option<PoseMetrics> {
    let pairs = trajectory::associate(reference, estimate, 0.01);
    let (ate, _) = trajectory::ate(&pairs).ok()?;
    let (ate_scaled, _) = trajectory::ate_scaled(&pairs).ok()?;
    let (t, r) = trajectory::rpe(&pairs).ok()?;
    let one_second = trajectory::rpe_over(&pairs, frames_per_second(reference)).ok();
    Some(PoseMetrics {
        ate_rmse_m: ate.rmse,
        rpe_trans_rmse_m: t.rmse,
        rpe_rot_rmse_deg: r.rmse,
        poses: pairs.len(),
        path_scale: trajectory::path_length_ratio(&pairs).unwrap_or(0.0),
        ate_scaled_rmse_m: ate_scaled.rmse,
        rpe_1s_trans_rmse_m: one_second.map(|(t, _)| t.rmse),
        rpe_1s_rot_rmse_deg: one_second.map(|(_, r)| r.rmse),
    })
}

/// Accumulates per-frame depth errors and poses.
#[derive(Default)]
pub struct Scorer {
    depth: depth::DepthMean,
    estimate: Vec<trajectory::Stamped>,
    reference: Vec<trajectory::Stamped>,
}

impl Scorer {
    /// One predicted depth map against its ground truth, `width` pixels a row (no-op without
    /// valid ground truth).
    pub fn add_depth(&mut self, pred_m: &[f32], gt_m: &[f32], width: usize) {
        if let Some(e) = depth::image_errors_2d(pred_m, gt_m, width) {
            self.depth.add(&e);
        }
    }

    /// One estimated pose and, when known, the true one.
    pub fn add_pose(&mut self, t: f64, estimate: Isometry3<f64>, truth: Option<Isometry3<f64>>) {
        self.estimate.push((t, estimate));
        if let Some(g) = truth {
            self.reference.push((t, g));
        }
    }

    /// The metrics, `None` when nothing could be scored.
    pub fn finish(&self) -> Option<Metrics> {
        let depth = self.depth.mean().map(DepthMetrics::from);
        let pose = pose_metrics(&self.reference, &self.estimate);
        let identity: Vec<trajectory::Stamped> =
            self.estimate.iter().map(|(t, _)| (*t, Isometry3::identity())).collect();
        let identity_pose = pose_metrics(&self.reference, &identity);
        let constant_velocity_pose = pose_metrics(&self.reference, &constant_velocity(&self.estimate));
        let constant_velocity_truth_pose = pose_metrics(&self.reference, &constant_velocity(&self.reference));
        (depth.is_some() || pose.is_some()).then_some(Metrics {
            depth,
            pose,
            identity_pose,
            constant_velocity_pose,
            constant_velocity_truth_pose,
        })
    }
}

/// `v` with `digits` decimals, "–" when unknown.
fn optional(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "–".to_string(), |v| format!("{v:.digits$}"))
}

/// A Markdown table row of depth metrics.
pub fn depth_row(name: &str, d: &DepthMetrics) -> String {
    format!(
        "| {name:<22} | {:>9.1} | {:>9.1} | {:>10.2} | {:>10.2} | {:>7} |",
        d.rmse_mm,
        d.mae_mm,
        d.irmse_per_km,
        d.imae_per_km,
        optional(d.boundary_f1, 3)
    )
}

/// Header of [`depth_row`] tables.
pub const DEPTH_HEADER: &str =
    "| depth                  | RMSE (mm) |  MAE (mm) | iRMSE 1/km |  iMAE 1/km | edge F1 |\n|---|---:|---:|---:|---:|---:|";

/// A Markdown table row of pose metrics.
pub fn pose_row(name: &str, p: &PoseMetrics) -> String {
    format!(
        "| {name:<22} | {:>10.4} | {:>9.4} | {:>12.4} | {:>13.3} | {:>12} | {:>12} | {:>10.3} |",
        p.ate_rmse_m,
        p.ate_scaled_rmse_m,
        p.rpe_trans_rmse_m,
        p.rpe_rot_rmse_deg,
        optional(p.rpe_1s_trans_rmse_m, 4),
        optional(p.rpe_1s_rot_rmse_deg, 3),
        p.path_scale
    )
}

/// Header of [`pose_row`] tables.
pub const POSE_HEADER: &str = "| pose                   | ATE RMSE (m) | ATE sim(3) (m) | RPE trans (m) | RPE rot (deg) | RPE 1 s trans (m) | RPE 1 s rot (deg) | path scale |\n|---|---:|---:|---:|---:|---:|---:|---:|";

/// What `dfinenet run` prints.
pub fn run_text(s: &crate::run::RunSummary) -> String {
    let out = format!(
        "{} frames of {} ({}×{}) through {} ({}×{}), sparse input: {}\nlatency per frame (engine call, ms): p50 {:.1}  p90 {:.1}  p99 {:.1}  max {:.1}\n",
        s.frames,
        s.input,
        s.sensor_size.0,
        s.sensor_size.1,
        s.model,
        s.model_size.0,
        s.model_size.1,
        s.sparse_input.describe(),
        s.latency_ms.p50,
        s.latency_ms.p90,
        s.latency_ms.p99,
        s.latency_ms.max
    );
    out + &tables(s.metrics.as_ref(), &[])
}

/// Our depth row and the baselines' in one table, then our pose against the identity
/// baseline: what `run`, `eval` and the demo print.
pub fn tables(ours: Option<&Metrics>, baselines: &[(String, DepthMetrics)]) -> String {
    let mut out = String::new();
    let depth_rows: Vec<String> = ours
        .and_then(|m| m.depth.as_ref())
        .map(|d| depth_row("dfinenet", d))
        .into_iter()
        .chain(baselines.iter().map(|(n, d)| depth_row(n, d)))
        .collect();
    if !depth_rows.is_empty() {
        out += &format!("\n{DEPTH_HEADER}\n{}\n", depth_rows.join("\n"));
    }
    if let Some(p) = ours.and_then(|m| m.pose.as_ref()) {
        out += &format!("\n{POSE_HEADER}\n{}\n", pose_row("dfinenet", p));
        let baselines = ours.map(|m| {
            [
                ("identity (baseline)", m.identity_pose),
                ("const. vel., own past", m.constant_velocity_pose),
                ("const. vel., true past", m.constant_velocity_truth_pose),
            ]
        });
        for (name, b) in baselines.into_iter().flatten() {
            if let Some(b) = b {
                out += &format!("{}\n", pose_row(name, &b));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use dfinenet_runtime::nalgebra::{Translation3, UnitQuaternion, Vector3};

    /// A camera moving 1 cm and turning 1° per frame, then stopping.
    fn moving(n: usize, stop_at: usize) -> Vec<trajectory::Stamped> {
        let step = Isometry3::from_parts(
            Translation3::new(0.01, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 1f64.to_radians()),
        );
        let mut pose = Isometry3::identity();
        (0..n)
            .map(|k| {
                if k > 0 && k < stop_at {
                    pose *= step;
                }
                (k as f64 / 30.0, pose)
            })
            .collect()
    }

    #[test]
    fn constant_velocity_repeats_the_previous_motion() {
        let truth = moving(20, 20);
        let cv = constant_velocity(&truth);
        assert_eq!(cv[1].1, truth[0].1, "the first step does not move");
        // from the third frame on, a constant motion is predicted exactly
        for k in 2..20 {
            let step_true = truth[k - 1].1.inverse() * truth[k].1;
            let step_cv = cv[k - 1].1.inverse() * cv[k].1;
            assert!((step_true.translation.vector - step_cv.translation.vector).norm() < 1e-12, "frame {k}");
        }
        // a camera that stops: the prior overshoots once, then is right again
        let stopping = moving(20, 10);
        let m = pose_metrics(&stopping, &constant_velocity(&stopping)).unwrap();
        let i = pose_metrics(&stopping, &stopping.iter().map(|(t, _)| (*t, Isometry3::identity())).collect::<Vec<_>>())
            .unwrap();
        assert!(m.rpe_trans_rmse_m < i.rpe_trans_rmse_m, "{m:?} vs identity {i:?}");
    }

    #[test]
    fn rpe_over_one_second_needs_a_second_of_poses() {
        // 30 Hz: a second is 30 frames apart, so 31 poses give one pair and 30 none
        let halved = |poses: &[trajectory::Stamped]| -> Vec<trajectory::Stamped> {
            poses
                .iter()
                .map(|(t, p)| (*t, Isometry3::from_parts((p.translation.vector * 0.5).into(), p.rotation)))
                .collect()
        };
        let long = moving(31, 31);
        let m = pose_metrics(&long, &halved(&long)).unwrap();
        // half of a 30 cm second is missing; the shape is right, so only the scaled ATE is ~0
        assert!((m.rpe_1s_trans_rmse_m.unwrap() - 0.15).abs() < 0.01, "{m:?}");
        assert!(m.rpe_1s_rot_rmse_deg.unwrap() < 1e-6 && m.ate_scaled_rmse_m < 1e-9 && m.ate_rmse_m > 0.01, "{m:?}");
        let short = moving(30, 30);
        let m = pose_metrics(&short, &short).unwrap();
        assert_eq!((m.rpe_1s_trans_rmse_m, m.rpe_1s_rot_rmse_deg), (None, None));
        assert_eq!(frames_per_second(&short), 30);
    }
}
