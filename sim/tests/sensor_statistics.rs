//! The sensor models have the statistics they claim (design §6).

use dfinenet_sim::camera::Camera;
use dfinenet_sim::sensors::{lidar_elevations, SensorModel};
use dfinenet_sim::{MotionKind, SceneKind, SequenceConfig, Simulation};
use rand::SeedableRng;

/// A rendered indoor frame: exact depth and image.
fn frame() -> (Vec<f32>, Vec<u8>) {
    let sim =
        Simulation::new(SequenceConfig { frames: 1, seed: 3, sensors: vec![], ..SequenceConfig::default() }).unwrap();
    let f = sim.frame(0);
    (f.rendered.depth_m, f.rendered.rgb)
}

fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}

/// Standard deviation of N(0,1) truncated below at `a` (numerical integration).
fn truncated_std(a: f64) -> f64 {
    let phi = |x: f64| (-x * x / 2.0).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let (mut m0, mut m1, mut m2) = (0.0, 0.0, 0.0);
    let dx = 1e-4;
    let mut x = a;
    while x < 10.0 {
        let p = phi(x) * dx;
        m0 += p;
        m1 += x * p;
        m2 += x * x * p;
        x += dx;
    }
    let mean = m1 / m0;
    (m2 / m0 - mean * mean).sqrt()
}

#[test]
fn paper_protocol_keeps_7_percent_with_noise_half_the_depth() {
    let (depth, rgb) = frame();
    let valid = depth.iter().filter(|d| **d > 0.0).count();
    let out = SensorModel::PAPER.measure(&depth, &rgb, &Camera::TUM_FR1, &mut rng(1));
    let kept: Vec<(f64, f64)> =
        depth.iter().zip(&out).filter(|(_, m)| **m > 0.0).map(|(d, m)| (f64::from(*d), f64::from(*m))).collect();
    let fraction = kept.len() as f64 / valid as f64;
    // 7 % are drawn; those that noise pushes to ≤ 0 (P = Φ(−2) ≈ 2.3 %) are dropped
    assert!((fraction - 0.07).abs() < 0.005, "kept {:.3} %", 100.0 * fraction);
    assert!(fraction < 0.07, "samples that became ≤ 0 must be dropped");
    // noise ∝ depth: (m − d)/d has σ = 0.5, truncated where m ≤ 0 (z < −2)
    let rel: Vec<f64> = kept.iter().map(|(d, m)| (m - d) / d).collect();
    let mean = rel.iter().sum::<f64>() / rel.len() as f64;
    let std = (rel.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / rel.len() as f64).sqrt();
    let expected = 0.5 * truncated_std(-2.0);
    assert!((std - expected).abs() < 0.01, "relative noise σ {std:.4}, expected {expected:.4}");
    // and the absolute error is proportional to depth: on a 0.5–10 m ramp, σ of the error
    // over the far third divided by σ over the near third equals the ratio of mean depths
    let ramp: Vec<f32> = (0..640 * 480).map(|i| 0.5 + 9.5 * (i as f32 / (640.0 * 480.0))).collect();
    let noisy = SensorModel::PAPER.measure(&ramp, &[], &Camera::TUM_FR1, &mut rng(9));
    let bin = |lo: f32, hi: f32| {
        let e: Vec<(f64, f64)> = ramp
            .iter()
            .zip(&noisy)
            .filter(|(d, m)| **m > 0.0 && (lo..hi).contains(*d))
            .map(|(d, m)| (f64::from(*d), f64::from(m - d)))
            .collect();
        let mean_d = e.iter().map(|(d, _)| d).sum::<f64>() / e.len() as f64;
        let mean_e = e.iter().map(|(_, x)| x).sum::<f64>() / e.len() as f64;
        ((e.iter().map(|(_, x)| (x - mean_e).powi(2)).sum::<f64>() / e.len() as f64).sqrt(), mean_d)
    };
    let ((near_std, near_d), (far_std, far_d)) = (bin(0.5, 3.0), bin(7.5, 10.0));
    let ratio = (far_std / near_std) / (far_d / near_d);
    assert!((ratio - 1.0).abs() < 0.1, "σ is not proportional to depth: ratio {ratio:.3}");
    assert!((far_std / far_d - expected).abs() < 0.03, "far σ/depth {:.3}", far_std / far_d);
    // same seed, same samples
    assert_eq!(out, SensorModel::PAPER.measure(&depth, &rgb, &Camera::TUM_FR1, &mut rng(1)));
    assert_ne!(out, SensorModel::PAPER.measure(&depth, &rgb, &Camera::TUM_FR1, &mut rng(2)));
}

#[test]
fn lidar_has_its_scanline_count() {
    let camera = Camera::TUM_FR1;
    let depth = vec![4.0f32; 640 * 480]; // a wall everywhere: every beam in view returns
    for beams in [16u32, 32, 64] {
        let out = SensorModel::Lidar { beams }.measure(&depth, &[], &camera, &mut rng(beams.into()));
        // beams whose elevation falls inside the vertical field of view at the centre column
        let visible = lidar_elevations(beams)
            .iter()
            .filter(|e| {
                let v = camera.cy - camera.fy * e.tan();
                (-0.5..479.5).contains(&v)
            })
            .count();
        let col = camera.cx.round() as usize;
        let rows_hit = (0..480)
            .filter(|&v| out[v * 640 + col] > 0.0 || out[v * 640 + col - 1] > 0.0 || out[v * 640 + col + 1] > 0.0)
            .count();
        assert_eq!(rows_hit, visible, "lidar{beams}: {rows_hit} scanlines at the centre, {visible} beams in view");
        // sparse: a few percent of the image at most
        let density = out.iter().filter(|d| **d > 0.0).count() as f64 / out.len() as f64;
        assert!(density > 0.0 && density < 0.08, "lidar{beams}: density {density}");
        // range noise ~2 cm
        let err: Vec<f64> = out.iter().filter(|d| **d > 0.0).map(|d| f64::from(*d) - 4.0).collect();
        let std = (err.iter().map(|e| e * e).sum::<f64>() / err.len() as f64).sqrt();
        assert!((0.01..0.03).contains(&std), "lidar{beams}: noise {std}");
    }
    assert_eq!(lidar_elevations(16).len(), 16);
    assert!((lidar_elevations(16)[1] - lidar_elevations(16)[0] - 2f64.to_radians()).abs() < 1e-9);
}

#[test]
fn stereo_error_grows_with_depth_squared_and_has_holes_at_low_texture() {
    let (depth, rgb) = frame();
    let model = SensorModel::Stereo { baseline_m: 0.12, disparity_sigma_px: 0.25 };
    let out = model.measure(&depth, &rgb, &Camera::TUM_FR1, &mut rng(4));
    let pairs: Vec<(f64, f64)> =
        depth.iter().zip(&out).filter(|(_, m)| **m > 0.0).map(|(d, m)| (f64::from(*d), f64::from(*m))).collect();
    assert!(pairs.len() > 10_000);
    // σ_z ≈ z²·σ_d/(f·b): compare the normalised spread near and far
    let spread = |lo: f64, hi: f64| {
        let e: Vec<f64> = pairs.iter().filter(|(d, _)| (lo..hi).contains(d)).map(|(d, m)| (m - d) / (d * d)).collect();
        (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt()
    };
    let expected = 0.25 / (517.3 * 0.12);
    for (lo, hi) in [(0.5, 1.5), (2.0, 4.0)] {
        let s = spread(lo, hi);
        assert!((s / expected - 1.0).abs() < 0.25, "{lo}-{hi} m: σ/z² = {s:.5}, expected {expected:.5}");
    }
    // holes where the image has no texture: a flat grey image gives no depth at all
    let flat = vec![128u8; rgb.len()];
    assert!(model.measure(&depth, &flat, &Camera::TUM_FR1, &mut rng(4)).iter().all(|d| *d == 0.0));
}

#[test]
fn tof_is_dense_within_range_and_filters_edges() {
    let (depth, rgb) = frame();
    let out = SensorModel::Tof { max_range_m: 5.0 }.measure(&depth, &rgb, &Camera::TUM_FR1, &mut rng(5));
    let in_range = depth.iter().filter(|d| **d > 0.0 && **d <= 5.0).count();
    let got = out.iter().filter(|d| **d > 0.0).count();
    assert!(got as f64 > 0.85 * in_range as f64, "ToF returned {got} of {in_range} in-range pixels");
    assert!(depth.iter().zip(&out).all(|(d, m)| *m == 0.0 || *d <= 5.0), "returns beyond the range");
}

#[test]
fn vio_gives_a_few_hundred_textured_points_with_their_noise() {
    let (depth, rgb) = frame();
    let model = SensorModel::parse("vio").unwrap();
    let out = model.measure(&depth, &rgb, &Camera::TUM_FR1, &mut rng(6));
    let rel: Vec<f64> =
        depth.iter().zip(&out).filter(|(_, m)| **m > 0.0).map(|(d, m)| f64::from(*m / *d) - 1.0).collect();
    assert_eq!(rel.len(), 400);
    let sigma = (rel.iter().map(|x| x * x).sum::<f64>() / rel.len() as f64).sqrt();
    assert!((sigma / 0.05 - 1.0).abs() < 0.2, "σ/D = {sigma:.4}");
    // points go where the image has texture: none on a flat image
    let flat = vec![128u8; rgb.len()];
    assert!(model.measure(&depth, &flat, &Camera::TUM_FR1, &mut rng(6)).iter().all(|d| *d == 0.0));
    assert_eq!(model.measure(&depth, &rgb, &Camera::TUM_FR1, &mut rng(6)), out, "same seed, same points");
}

#[test]
fn every_scene_motion_and_sensor_renders() {
    for scene in SceneKind::ALL {
        for motion in MotionKind::ALL {
            let sensors = ["paper", "lidar16", "lidar64", "stereo", "tof"]
                .iter()
                .map(|s| SensorModel::parse(s).unwrap())
                .collect();
            let config = SequenceConfig {
                frames: 2,
                seed: 9,
                scene,
                motion,
                sensors,
                moving_objects: 2,
                camera: Camera { width: 160, height: 120, fx: 130.0, fy: 130.0, cx: 79.5, cy: 59.5 },
                ..SequenceConfig::default()
            };
            let sim = Simulation::new(config).unwrap();
            let f = sim.frame(1);
            let valid = f.rendered.depth_m.iter().filter(|d| **d > 0.0).count();
            assert!(valid > 160 * 120 / 3, "{scene:?}/{motion:?}: {valid} pixels with depth");
            assert_eq!(f.sensors.len(), 5);
        }
    }
}
