//! Trajectory metrics: ATE after a rigid or a similarity alignment and RPE over a fixed
//! number of frames, defined as the `evo` package computes `evo_ape --align [--correct_scale]`
//! (translation part) and `evo_rpe --delta N --delta_unit f`, so the two can be cross-checked.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3, SVD};

/// A timestamped pose `T_world←cam`.
pub type Stamped = (f64, Isometry3<f64>);

/// Trajectory problems.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajectoryError {
    /// Fewer than the needed matched poses.
    #[error("only {found} poses matched by timestamp (within {max_dt} s); need at least {needed}")]
    TooFewMatches {
        /// Matched pairs.
        found: usize,
        /// Needed.
        needed: usize,
        /// Tolerance used.
        max_dt: f64,
    },
}

/// Pairs poses of `reference` and `estimate` whose timestamps differ by at most `max_dt`
/// seconds (each used once, nearest first), in time order. evo's default is 0.01 s.
pub fn associate(reference: &[Stamped], estimate: &[Stamped], max_dt: f64) -> Vec<(Isometry3<f64>, Isometry3<f64>)> {
    let mut est: Vec<&Stamped> = estimate.iter().collect();
    est.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut pairs = Vec::new();
    let mut used = vec![false; est.len()];
    for (t, r) in reference {
        let start = est.partition_point(|(te, _)| *te < t - max_dt);
        let best = (start..est.len())
            .take_while(|&j| est[j].0 <= t + max_dt)
            .filter(|&j| !used[j])
            .min_by(|&a, &b| (est[a].0 - t).abs().total_cmp(&(est[b].0 - t).abs()));
        if let Some(j) = best {
            used[j] = true;
            pairs.push((*r, est[j].1));
        }
    }
    pairs
}

/// The rigid transform (no scale) that best maps `from` onto `to` in the least-squares
/// sense (Umeyama 1991 with the scale fixed to 1; Horn's closed form).
pub fn align_rigid(from: &[Point3<f64>], to: &[Point3<f64>]) -> Isometry3<f64> {
    umeyama(from, to, false).0
}

/// The similarity — rigid transform and scale `s`, `to ≈ s·R·from + t` — that best maps
/// `from` onto `to` in the least-squares sense (Umeyama 1991). Returns the rigid part (with
/// the translation for the scaled points) and `s`.
pub fn align_similarity(from: &[Point3<f64>], to: &[Point3<f64>]) -> (Isometry3<f64>, f64) {
    umeyama(from, to, true)
}

fn umeyama(from: &[Point3<f64>], to: &[Point3<f64>], with_scale: bool) -> (Isometry3<f64>, f64) {
    let n = from.len().min(to.len()).max(1) as f64;
    let mean = |ps: &[Point3<f64>]| ps.iter().fold(Vector3::zeros(), |acc, p| acc + p.coords) / n;
    let (mf, mt) = (mean(from), mean(to));
    let mut cov = Matrix3::zeros();
    for (f, t) in from.iter().zip(to) {
        cov += (t.coords - mt) * (f.coords - mf).transpose();
    }
    cov /= n;
    let svd = SVD::new(cov, true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return (Isometry3::identity(), 1.0);
    };
    let mut s = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        s[(2, 2)] = -1.0; // a reflection is not a rotation
    }
    let r = Rotation3::from_matrix_unchecked(u * s * v_t);
    let variance = from.iter().map(|f| (f.coords - mf).norm_squared()).sum::<f64>() / n;
    let scale = if with_scale && variance > 0.0 {
        (svd.singular_values.component_mul(&s.diagonal())).sum() / variance
    } else {
        1.0
    };
    let t = mt - r * mf * scale;
    (Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_rotation_matrix(&r)), scale)
}

/// Summary statistics of per-pose errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    /// Root mean square.
    pub rmse: f64,
    /// Mean.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// Maximum.
    pub max: f64,
    /// Number of errors.
    pub count: usize,
}

impl ErrorStats {
    fn of(mut errors: Vec<f64>) -> Self {
        let count = errors.len();
        let k = count.max(1) as f64;
        let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / k).sqrt();
        let mean = errors.iter().sum::<f64>() / k;
        errors.sort_by(|a, b| a.total_cmp(b));
        let median = match count {
            0 => 0.0,
            c if c % 2 == 1 => errors[c / 2],
            c => (errors[c / 2 - 1] + errors[c / 2]) / 2.0,
        };
        Self { rmse, mean, median, max: errors.last().copied().unwrap_or(0.0), count }
    }
}

/// The camera positions of the reference and of the estimate; an ATE needs 3 of them.
type Positions = (Vec<Point3<f64>>, Vec<Point3<f64>>);
fn positions(pairs: &[(Isometry3<f64>, Isometry3<f64>)]) -> Result<Positions, TrajectoryError> {
    if pairs.len() < 3 {
        return Err(TrajectoryError::TooFewMatches { found: pairs.len(), needed: 3, max_dt: f64::NAN });
    }
    let reference = pairs.iter().map(|(r, _)| Point3::from(r.translation.vector)).collect();
    let estimate = pairs.iter().map(|(_, e)| Point3::from(e.translation.vector)).collect();
    Ok((reference, estimate))
}

/// Absolute trajectory error: translation error after aligning the estimate to the
/// reference with [`align_rigid`], metres. Needs 3 matched poses.
pub fn ate(pairs: &[(Isometry3<f64>, Isometry3<f64>)]) -> Result<(ErrorStats, Isometry3<f64>), TrajectoryError> {
    let (reference, estimate) = positions(pairs)?;
    let align = align_rigid(&estimate, &reference);
    let errors = reference.iter().zip(&estimate).map(|(r, e)| (r - align * e).norm()).collect();
    Ok((ErrorStats::of(errors), align))
}

/// Absolute trajectory error after aligning the estimate to the reference with
/// [`align_similarity`] (rotation, translation and scale), metres: the error of the
/// trajectory's shape whatever its scale. Returns the scale too. Needs 3 matched poses.
pub fn ate_scaled(pairs: &[(Isometry3<f64>, Isometry3<f64>)]) -> Result<(ErrorStats, f64), TrajectoryError> {
    let (reference, estimate) = positions(pairs)?;
    let (align, scale) = align_similarity(&estimate, &reference);
    let errors = reference
        .iter()
        .zip(&estimate)
        .map(|(r, e)| (r.coords - (align.rotation * e.coords * scale + align.translation.vector)).norm())
        .collect();
    Ok((ErrorStats::of(errors), scale))
}

/// Trajectory scale: the estimate's path length over the reference's, over the matched
/// poses (1 = right scale; a monocular-like estimate that halves every step gives 0.5).
/// `None` when the reference does not move.
pub fn path_length_ratio(pairs: &[(Isometry3<f64>, Isometry3<f64>)]) -> Option<f64> {
    let (mut reference, mut estimate) = (0.0, 0.0);
    for w in pairs.windows(2) {
        if let [(r0, e0), (r1, e1)] = w {
            reference += (r1.translation.vector - r0.translation.vector).norm();
            estimate += (e1.translation.vector - e0.translation.vector).norm();
        }
    }
    (reference > 0.0).then(|| estimate / reference)
}

/// Relative pose error over consecutive matched poses: [`rpe_over`] one frame.
pub fn rpe(pairs: &[(Isometry3<f64>, Isometry3<f64>)]) -> Result<(ErrorStats, ErrorStats), TrajectoryError> {
    rpe_over(pairs, 1)
}

/// Relative pose error over matched poses `delta` frames apart (at least 1): for each i,
/// `E = (Q_i⁻¹ Q_{i+δ})⁻¹ (P_i⁻¹ P_{i+δ})`; returns (translation errors in m, rotation
/// errors in degrees). Needs `delta + 1` matched poses.
pub fn rpe_over(
    pairs: &[(Isometry3<f64>, Isometry3<f64>)],
    delta: usize,
) -> Result<(ErrorStats, ErrorStats), TrajectoryError> {
    let delta = delta.max(1);
    if pairs.len() <= delta {
        return Err(TrajectoryError::TooFewMatches { found: pairs.len(), needed: delta + 1, max_dt: f64::NAN });
    }
    let (mut t, mut r) = (Vec::new(), Vec::new());
    for (&(q0, p0), &(q1, p1)) in pairs.iter().zip(&pairs[delta..]) {
        let e = (q0.inverse() * q1).inverse() * (p0.inverse() * p1);
        t.push(e.translation.vector.norm());
        r.push(e.rotation.angle().to_degrees());
    }
    Ok((ErrorStats::of(t), ErrorStats::of(r)))
}

/// Parses a TUM trajectory (`timestamp tx ty tz qx qy qz qw` per line, `#` comments);
/// errors name the line. `source` names the file in messages.
pub fn parse_tum(text: &str, source: &str) -> Result<Vec<Stamped>, String> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|x| x.parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect::<Option<_>>()
            .ok_or_else(|| format!("{source}:{}: not a number in '{line}'", n + 1))?;
        let [t, x, y, z, qx, qy, qz, qw] = v[..] else {
            return Err(format!(
                "{source}:{}: expected 'timestamp tx ty tz qx qy qz qw', got {} fields",
                n + 1,
                v.len()
            ));
        };
        let q = nalgebra::Quaternion::new(qw, qx, qy, qz);
        if (q.norm() - 1.0).abs() > 1e-3 {
            return Err(format!("{source}:{}: quaternion norm {} is not 1", n + 1, q.norm()));
        }
        out.push((t, Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_quaternion(q))));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(n: usize) -> Vec<Stamped> {
        (0..n)
            .map(|k| {
                let t = k as f64 / 30.0;
                let p = Isometry3::from_parts(
                    Translation3::new(t.sin(), 0.3 * t, (2.0 * t).cos()),
                    UnitQuaternion::from_euler_angles(0.1 * t, 0.2 * t.sin(), 0.7 * t),
                );
                (1.0 + t, p)
            })
            .collect()
    }

    #[test]
    fn a_rigidly_moved_copy_has_zero_ate_and_rpe() {
        let reference = path(60);
        let moved =
            Isometry3::from_parts(Translation3::new(3.0, -1.0, 0.5), UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1));
        let estimate: Vec<Stamped> = reference.iter().map(|(t, p)| (t + 0.002, moved * p)).collect();
        let pairs = associate(&reference, &estimate, 0.01);
        assert_eq!(pairs.len(), 60);
        let (ate, align) = ate(&pairs).unwrap();
        assert!(ate.rmse < 1e-9, "{ate:?}");
        assert!((align * moved).translation.vector.norm() < 1e-9);
        let (rt, rr) = rpe(&pairs).unwrap();
        assert!(rt.rmse < 1e-9 && rr.rmse < 1e-6);
    }

    #[test]
    fn known_offsets() {
        let reference = path(40);
        // every estimate 0.1 m off along its own camera x: the offset survives alignment only
        // as its spread, and RPE sees the change of that offset between frames
        let estimate: Vec<Stamped> = reference
            .iter()
            .enumerate()
            .map(|(k, (t, p))| (*t, Isometry3::translation(if k % 2 == 0 { 0.1 } else { -0.1 }, 0.0, 0.0) * p))
            .collect();
        let pairs = associate(&reference, &estimate, 0.01);
        let (ate, _) = ate(&pairs).unwrap();
        assert!((ate.rmse - 0.1).abs() < 0.01, "{ate:?}");
        let (rt, _) = rpe(&pairs).unwrap();
        assert!(rt.mean > 0.15, "{rt:?}");
        assert!(matches!(super::ate(&pairs[..2]), Err(TrajectoryError::TooFewMatches { .. })));
    }

    #[test]
    fn path_scale_is_one_for_a_moved_copy_and_a_half_for_a_halved_path() {
        let reference = path(50);
        let moved =
            Isometry3::from_parts(Translation3::new(1.0, -2.0, 0.5), UnitQuaternion::from_euler_angles(0.3, 0.0, 1.0));
        let copy: Vec<Stamped> = reference.iter().map(|(t, p)| (*t, moved * p)).collect();
        let half: Vec<Stamped> = reference
            .iter()
            .map(|(t, p)| (*t, Isometry3::from_parts(Translation3::from(p.translation.vector * 0.5), p.rotation)))
            .collect();
        let ratio = |e: &[Stamped]| path_length_ratio(&associate(&reference, e, 0.01)).unwrap();
        assert!((ratio(&copy) - 1.0).abs() < 1e-9);
        assert!((ratio(&half) - 0.5).abs() < 1e-9);
        let still: Vec<Stamped> = reference.iter().map(|(t, _)| (*t, Isometry3::identity())).collect();
        assert_eq!(path_length_ratio(&associate(&still, &still, 0.01)), None);
    }

    #[test]
    fn a_scaled_copy_has_zero_ate_after_a_similarity_alignment_only() {
        let reference = path(60);
        let moved =
            Isometry3::from_parts(Translation3::new(0.5, 2.0, -1.0), UnitQuaternion::from_euler_angles(0.2, 0.4, -0.9));
        let scaled: Vec<Stamped> = reference
            .iter()
            .map(|(t, p)| {
                (*t, moved * Isometry3::from_parts(Translation3::from(p.translation.vector * 0.6), p.rotation))
            })
            .collect();
        let pairs = associate(&reference, &scaled, 0.01);
        let (ate_sim, scale) = ate_scaled(&pairs).unwrap();
        assert!(ate_sim.rmse < 1e-9 && (scale - 1.0 / 0.6).abs() < 1e-9, "{ate_sim:?} scale {scale}");
        assert!(ate(&pairs).unwrap().0.rmse > 0.05);
        assert!(matches!(ate_scaled(&pairs[..2]), Err(TrajectoryError::TooFewMatches { .. })));
    }

    #[test]
    fn rpe_over_a_gap_sees_a_drift_that_one_frame_hides() {
        // a drift of 1 mm per frame along the world's x: 1 mm over one frame, 30 mm over 30
        let reference = path(61);
        let estimate: Vec<Stamped> = reference
            .iter()
            .enumerate()
            .map(|(k, (t, p))| (*t, Isometry3::translation(0.001 * k as f64, 0.0, 0.0) * p))
            .collect();
        let pairs = associate(&reference, &estimate, 0.01);
        let (one, _) = rpe_over(&pairs, 1).unwrap();
        assert_eq!(rpe(&pairs).unwrap().0, one);
        let (thirty, _) = rpe_over(&pairs, 30).unwrap();
        assert_eq!(thirty.count, 31);
        assert!((one.rmse - 0.001).abs() < 1e-9 && (thirty.rmse - 0.030).abs() < 1e-9, "{one:?} {thirty:?}");
        assert!(matches!(rpe_over(&pairs[..30], 30), Err(TrajectoryError::TooFewMatches { needed: 31, .. })));
    }

    #[test]
    fn association_respects_the_tolerance() {
        let reference = path(10);
        let estimate: Vec<Stamped> = reference.iter().map(|(t, p)| (t + 0.02, *p)).collect();
        assert!(associate(&reference, &estimate, 0.01).is_empty());
        assert_eq!(associate(&reference, &estimate, 0.025).len(), 10);
    }
}
