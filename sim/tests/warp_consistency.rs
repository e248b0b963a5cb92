//! Warping frame k+1 into frame k with ground-truth depth and pose gives near-zero
//! photometric error on in-view, non-occluded pixels (static scene, no noise). The data go
//! through the TUM files (PNG, groundtruth.txt, calibration.txt) and the same reader real
//! sequences use, so this pins the pose convention and the intrinsics end to end.

use dfinenet_sim::tum::TumSequence;
use dfinenet_sim::{generate, MotionKind, SceneKind, SequenceConfig};
use nalgebra::{Isometry3, Point3};

fn bilinear(img: &[u8], w: usize, h: usize, x: f64, y: f64, c: usize) -> Option<f64> {
    if x < 0.0 || y < 0.0 || x > (w - 1) as f64 || y > (h - 1) as f64 {
        return None;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let p = |xx: usize, yy: usize| f64::from(img[3 * (yy * w + xx) + c]);
    Some((p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx) * (1.0 - fy) + (p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx) * fy)
}

/// Absolute photometric error per pixel (8-bit levels, mean of the channels) of frame `b`
/// warped into frame `a` with the point transfer `b_from_a` = T_b←a: (mean, median, pixels).
fn warp_error(seq: &TumSequence, a: usize, b: usize, b_from_a: &Isometry3<f64>) -> (f64, f64, usize) {
    let cam = seq.calibration.camera;
    let (w, h) = (cam.width as usize, cam.height as usize);
    let (rgb_a, rgb_b) = (seq.rgb(a).unwrap(), seq.rgb(b).unwrap());
    let (depth_a, depth_b) = (seq.depth(a).unwrap(), seq.depth(b).unwrap());
    let mut errors = Vec::new();
    for v in (0..h).step_by(2) {
        for u in (0..w).step_by(2) {
            let z = f64::from(depth_a[v * w + u]);
            if z <= 0.0 {
                continue;
            }
            let p_a = Point3::new((u as f64 - cam.cx) / cam.fx * z, (v as f64 - cam.cy) / cam.fy * z, z);
            let p_b = b_from_a * p_a;
            if p_b.z <= 0.05 {
                continue;
            }
            let (ub, vb) = (cam.fx * p_b.x / p_b.z + cam.cx, cam.fy * p_b.y / p_b.z + cam.cy);
            if ub < 1.0 || vb < 1.0 || ub > (w - 2) as f64 || vb > (h - 2) as f64 {
                continue;
            }
            // occlusion test: the surface seen at that pixel of b must be this point
            let zb = f64::from(depth_b[vb.round() as usize * w + ub.round() as usize]);
            if (zb - p_b.z).abs() > 0.01 * p_b.z {
                continue;
            }
            let mut e = 0.0;
            for c in 0..3 {
                let warped = bilinear(&rgb_b, w, h, ub, vb, c).unwrap();
                e += (warped - f64::from(rgb_a[3 * (v * w + u) + c])).abs();
            }
            errors.push(e / 3.0);
        }
    }
    errors.sort_by(|x, y| x.total_cmp(y));
    let n = errors.len().max(1);
    (errors.iter().sum::<f64>() / n as f64, errors[errors.len() / 2], errors.len())
}

#[test]
fn ground_truth_warp_is_photometrically_consistent() {
    let dir = tempfile::tempdir().unwrap();
    for (scene, motion) in [(SceneKind::Room, MotionKind::Handheld), (SceneKind::Street, MotionKind::Ground)] {
        let out = dir.path().join(scene.name());
        let config = SequenceConfig {
            frames: 3,
            seed: 5,
            scene,
            motion,
            sensors: vec![],
            photometric_effects: false,
            ..SequenceConfig::default()
        };
        generate(config, &out, &|_| {}).unwrap();
        let seq = TumSequence::open(&out, None).unwrap();
        let world_from = |k: usize| seq.frames[k].world_from_cam.unwrap();
        // T_(k+1)←k = (T_w←(k+1))⁻¹ · T_w←k
        let truth = world_from(1).inverse() * world_from(0);
        let (mean, median, n) = warp_error(&seq, 0, 1, &truth);
        let wrong = world_from(1) * world_from(0).inverse(); // the other convention
        let (wrong_mean, wrong_median, _) = warp_error(&seq, 0, 1, &wrong);
        let (two_mean, two_median, _) = warp_error(&seq, 0, 2, &(world_from(2).inverse() * world_from(0)));
        eprintln!(
            "{scene:?}: {n} px; true pose mean {mean:.2} median {median:.2}; 2 frames mean {two_mean:.2} median {two_median:.2}; \
             wrong convention mean {wrong_mean:.2} median {wrong_median:.2}"
        );
        assert!(n > 10_000, "{scene:?}: only {n} pixels compared");
        // Geometry is exact: the typical pixel matches to a fraction of a level. What is
        // left sits at texture edges finer than a pixel (5 samples per edge pixel).
        assert!(median < 0.5, "{scene:?}: median warp error {median:.2} levels");
        assert!(mean < 5.0 && two_mean < 6.0, "{scene:?}: mean warp error {mean:.2} / {two_mean:.2} levels");
        assert!(two_median < 0.75, "{scene:?}: two-frame median warp error {two_median:.2}");
        assert!(
            wrong_median > 5.0 * median.max(0.2) && wrong_mean > 2.0 * mean,
            "{scene:?}: the wrong convention is not clearly worse"
        );
    }
}
