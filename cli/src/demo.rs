//! `dfinenet demo`: the main job on an embedded default. Simulates a short held-out sequence
//! (a room the model never saw: its own seed, a moving object, TUM fr1 camera, the paper's
//! 7 % / σ = 0.5·D sensor), runs the shipped model on it through the engine, prints ours vs
//! the classical baselines and the latency, and writes a picture panel per sampled frame and
//! a trajectory plot into the output folder.

use std::path::PathBuf;

use clap::Args;
use dfinenet_eval::trajectory::{self, parse_tum};
use dfinenet_sim::{generate, Camera, MotionKind, SceneKind, SensorModel, SequenceConfig};

use crate::evaluate::{self, EvalArgs};
use crate::input::SequenceFlags;
use crate::pictures::{self, PanelInput};
use crate::run::{self, open_sequence, RunArgs};

/// The demo sequence's seed: not among the training seeds (100–111) nor the model card's
/// test seeds (900+).
const DEMO_SEED: u64 = 4242;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Output folder (created; the sample sequence is kept there and reused).
    #[arg(long, default_value = "dfinenet-demo")]
    pub out: PathBuf,
    /// 12 frames instead of 60 (CI's smoke run).
    #[arg(long)]
    pub quick: bool,
    /// Model folder instead of the embedded shipped model.
    #[arg(long)]
    pub model: Option<PathBuf>,
}

pub fn run(args: DemoArgs) -> Result<(), Box<dyn std::error::Error>> {
    let frames = if args.quick { 12 } else { 60 };
    let seq_dir = args.out.join(format!("sequence_room_seed{DEMO_SEED}_{frames}f"));
    if !seq_dir.join("groundtruth.txt").exists() {
        eprintln!("demo: simulating {frames} frames of a held-out room into {}", seq_dir.display());
        let config = SequenceConfig {
            frames,
            seed: DEMO_SEED,
            scene: SceneKind::Room,
            motion: MotionKind::Handheld,
            camera: Camera::TUM_FR1,
            sensors: vec![SensorModel::PAPER],
            moving_objects: 1,
            ..SequenceConfig::default()
        };
        generate(config, &seq_dir, &|_| {})?;
    }
    let run_dir = args.out.join("run");
    let summary = run::execute(&RunArgs {
        input: seq_dir.clone(),
        out: run_dir.clone(),
        model: args.model.clone(),
        seq: SequenceFlags { sensor: Some("paper".into()), ..SequenceFlags::default() },
        no_pose_refine: false,
        no_sample_pass_through: false,
        save_sparse: false,
        quiet: false,
    })?;
    let report = evaluate::evaluate(&EvalArgs {
        gt: seq_dir.clone(),
        pred: Some(run_dir.clone()),
        trajectory: None,
        baselines: true,
        seq: SequenceFlags::default(),
        json: None,
    })?;
    std::fs::write(args.out.join("report.json"), serde_json::to_string_pretty(&report)? + "\n")?;

    // pictures
    let seq = open_sequence(&seq_dir, None)?;
    let cam = seq.calibration.camera;
    let n = seq.frames.len();
    let mut written = Vec::new();
    for k in [1, n / 2, n - 1] {
        let f = &seq.frames[k];
        let rgb = seq.rgb(k)?;
        let gt = seq.depth(k)?;
        let sparse = seq.sensor_depth(k, "paper")?;
        let ours_png = run_dir.join("depth").join(format!("{}.png", run::timestamp_name(f.timestamp_s)));
        let ours = dfinenet_sim::tum::read_depth(&ours_png, (cam.width, cam.height), summary.depth_factor)?;
        let errors = dfinenet_eval::depth::image_errors_2d(&ours, &gt, cam.width as usize);
        let path = args.out.join(format!("frame_{k:03}.png"));
        pictures::panel(
            &PanelInput {
                title: format!(
                    "frame {k} of {} (t = {:.3} s), paper-protocol input",
                    seq.root.display(),
                    f.timestamp_s
                ),
                w: cam.width,
                h: cam.height,
                rgb: &rgb,
                sparse: &sparse,
                ours: &ours,
                gt: &gt,
                rmse_mm: errors.map(|e| e.rmse_mm),
                edge_f1: errors.and_then(|e| e.boundaries).map(|b| b.f1),
            },
            &path,
        )?;
        written.push(path);
    }
    let est = parse_tum(&std::fs::read_to_string(run_dir.join("trajectory.txt"))?, "trajectory.txt")?;
    let reference: Vec<trajectory::Stamped> =
        seq.frames.iter().filter_map(|f| f.world_from_cam.map(|p| (f.timestamp_s, p))).collect();
    let pairs = trajectory::associate(&reference, &est, 0.01);
    if let Ok((ate, align)) = trajectory::ate(&pairs) {
        let gt_xz: Vec<(f64, f64)> = pairs.iter().map(|(g, _)| (g.translation.x, g.translation.z)).collect();
        let est_xz: Vec<(f64, f64)> = pairs
            .iter()
            .map(|(_, e)| {
                let p = align * dfinenet_runtime::nalgebra::Point3::from(e.translation.vector);
                (p.x, p.z)
            })
            .collect();
        let path = args.out.join("trajectory.png");
        pictures::trajectory_plot(
            &gt_xz,
            &est_xz,
            &format!("top view, ATE RMSE {:.3} m over {} poses", ate.rmse, pairs.len()),
            &path,
        )?;
        written.push(path);
    }

    println!("{}", evaluate::text(&report));
    let l = summary.latency_ms;
    println!(
        "latency per frame, {}×{} in → depth {}×{} + sensor-res depth + pose (engine call, {} frames): p50 {:.1} ms, p99 {:.1} ms{}",
        summary.sensor_size.0,
        summary.sensor_size.1,
        summary.model_size.0,
        summary.model_size.1,
        l.frames,
        l.p50,
        l.p99,
        if cfg!(debug_assertions) { "  (debug build: not representative; scripts/demo.sh builds release)" } else { "" }
    );
    println!("pictures: {}", written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "));
    println!("demo output folder: {}", args.out.display());
    Ok(())
}
