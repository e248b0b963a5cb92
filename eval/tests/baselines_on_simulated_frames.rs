//! The baselines on simulated frames under the paper's protocol (7 %, σ = 0.5·D) and with
//! clean 7 % samples: every baseline fills the whole image with finite depth, and the robust
//! ones beat nearest-neighbour fill under noise, as they should.

use dfinenet_eval::baselines::{ip_basic, knn_median, nearest_fill, Sparse};
use dfinenet_eval::depth::{image_errors, DepthErrors, DepthMean};
use dfinenet_sim::{Camera, SceneKind, SensorModel, SequenceConfig, Simulation};

fn evaluate(noise_factor: f64) -> [(String, DepthErrors); 3] {
    let camera = Camera { width: 320, height: 240, fx: 258.65, fy: 258.25, cx: 159.05, cy: 127.4 };
    let sensor = SensorModel::Paper { keep: 0.07, noise_factor };
    let mut means = [DepthMean::default(), DepthMean::default(), DepthMean::default()];
    for (seed, scene) in [(11, SceneKind::Room), (12, SceneKind::Corridor)] {
        let config =
            SequenceConfig { frames: 3, seed, scene, camera, sensors: vec![sensor], ..SequenceConfig::default() };
        let sim = Simulation::new(config).unwrap();
        for k in [0, 2] {
            let f = sim.frame(k);
            let s = Sparse { depth_m: &f.sensors[0], width: 320, height: 240 };
            let outputs = [nearest_fill(s), knn_median(s, 5), ip_basic(s, 100.0)];
            for (mean, out) in means.iter_mut().zip(&outputs) {
                assert!(out.iter().all(|d| d.is_finite() && *d > 0.0), "a baseline left holes");
                mean.add(&image_errors(out, &f.rendered.depth_m).unwrap());
            }
        }
    }
    let names = ["nearest", "knn5-median", "ip-basic"];
    core::array::from_fn(|i| (names[i].to_owned(), means[i].mean().unwrap()))
}

#[test]
fn baselines_complete_simulated_frames() {
    for (label, f) in [("clean 7 %", 0.0), ("paper protocol (7 %, σ = 0.5·D)", 0.5)] {
        let table = evaluate(f);
        println!("{label}");
        for (name, e) in &table {
            println!(
                "  {name:<12} RMSE {:8.1} mm  MAE {:8.1} mm  iRMSE {:7.1} /km  iMAE {:7.1} /km",
                e.rmse_mm, e.mae_mm, e.irmse_per_km, e.imae_per_km
            );
        }
        let (nn, knn) = (table[0].1, table[1].1);
        if f > 0.0 {
            assert!(knn.rmse_mm < nn.rmse_mm, "the kNN median must beat nearest fill on noisy input");
        } else {
            assert!(nn.mae_mm < 200.0, "clean samples: nearest fill within 20 cm on average, got {}", nn.mae_mm);
        }
    }
}
