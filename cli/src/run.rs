//! `dfinenet run`: the engine over a TUM-layout folder (real TUM or `dfinenet sim` output).
//!
//! Writes into `--out`: `depth/<timestamp>.png` (16-bit, the sequence's depth factor — TUM's
//! 5000 per metre indoors —, sensor resolution)
//! listed in `depth.txt`, `trajectory.txt` (TUM format, T_world←cam), `timings.csv` (per
//! frame and stage, ms), and `run.json` (what ran on what, latency percentiles, and the
//! design §7 metrics when the folder has ground truth); with `--save-sparse`, `sparse/` (the
//! sparse input each frame was given).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Args;
use dfinenet_runtime::{pose::write_tum_line, DepthOut, Frame, RgbImage, SparseDepth};
use dfinenet_sim::tum::{write_gray16, TumSequence};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;

use crate::input::{intrinsics, SequenceFlags, SparseInput};
use crate::report::{self, Latency};
use crate::shipped;

/// PNG units per metre of written depth when nothing else is known (TUM's factor). A run
/// writes with its input sequence's factor (calibration.txt: 5000 indoors, 256 for KITTI-like
/// outdoor ranges up to 256 m) and records it in run.json.
pub const DEPTH_FACTOR: f64 = 5000.0;

#[derive(Args, Debug)]
pub struct RunArgs {
    /// TUM-layout folder (rgb.txt, depth.txt or associations.txt, optional groundtruth.txt
    /// and calibration.txt).
    #[arg(long)]
    pub input: PathBuf,
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Model folder with depth.onnx and pose.onnx (default: the shipped model, embedded).
    #[arg(long)]
    pub model: Option<PathBuf>,
    #[command(flatten)]
    pub seq: SequenceFlags,
    /// The pose graph's estimate as it is, without the direct-alignment refinement
    /// (docs/design.md §3, "Pose refinement"): for comparisons.
    #[arg(long)]
    pub no_pose_refine: bool,
    /// The net's depth enlarged to sensor resolution as it is, without the sample
    /// pass-through (docs/design.md §4, "Samples at sensor resolution"): for comparisons.
    #[arg(long)]
    pub no_sample_pass_through: bool,
    /// Also write the sparse input each frame was given into `sparse/`, named as the frame's
    /// depth map (16-bit, the sequence's depth factor, 0 = no sample): what `--corrupt` made,
    /// to inspect; copied into the sequence as `sparse_<name>/`, a sensor folder for
    /// `--sensor <name>`.
    #[arg(long)]
    pub save_sparse: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// What `run.json` holds.
#[derive(Serialize)]
pub struct RunSummary {
    pub input: String,
    pub model: String,
    pub sparse_input: SparseInput,
    pub frames: usize,
    pub sensor_size: (u32, u32),
    pub model_size: (u32, u32),
    /// PNG units per metre of depth/*.png.
    pub depth_factor: f64,
    pub latency_ms: Latency,
    pub metrics: Option<report::Metrics>,
}

pub fn open_sequence(input: &Path, intrinsics: Option<&str>) -> Result<TumSequence, String> {
    let camera = intrinsics.map(crate::sim::parse_intrinsics).transpose()?;
    TumSequence::open(input, camera).map_err(|e| e.to_string())
}

pub fn run(args: RunArgs) -> Result<(), Box<dyn std::error::Error>> {
    let summary = execute(&args)?;
    println!("{}", report::run_text(&summary));
    println!("wrote {}", args.out.display());
    Ok(())
}

/// Runs and writes everything; returns the summary (also in run.json).
pub fn execute(args: &RunArgs) -> Result<RunSummary, String> {
    let flags = &args.seq;
    let seq = open_sequence(&args.input, flags.intrinsics.as_deref())?;
    let input = SparseInput::from_flags(flags.sensor.as_deref(), flags.corrupt.as_deref(), flags.seed)?;
    input.check(&seq)?;
    let (mut engine, model_name) =
        shipped::engine(args.model.as_deref(), !args.no_pose_refine, !args.no_sample_pass_through)?;
    let cam = seq.calibration.camera;
    let (w, h) = (cam.width, cam.height);
    let n = flags.frames.unwrap_or(seq.frames.len()).min(seq.frames.len());
    let depth_dir = args.out.join("depth");
    std::fs::create_dir_all(&depth_dir).map_err(|e| format!("{}: {e}", depth_dir.display()))?;
    let sparse_dir = args.save_sparse.then(|| args.out.join("sparse"));
    if let Some(dir) = &sparse_dir {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }

    let (mw, mh) = engine.depth_size();
    let factor = seq.calibration.depth_factor;
    let mut model_depth = vec![0.0f32; (mw * mh) as usize];
    let mut sensor_depth = vec![0.0f32; (w * h) as usize];
    let mut depth_list =
        format!("# depth maps predicted by dfinenet run, {factor} PNG units per metre\n# timestamp filename\n");
    let mut trajectory =
        String::from("# dfinenet run: T_world<-cam, world = first camera\n# timestamp tx ty tz qx qy qz qw\n");
    let mut timings =
        String::from("timestamp,preprocess_ms,depth_graph_ms,pose_graph_ms,postprocess_ms,pose_refine_ms,total_ms,flags,refine_start,refined,refine_iterations,refine_cost,refine_inlier_share,refine_warped_share,refine_depth_samples,pass_through_gain,pass_through_averaged_gain,pass_through_hole_gain,pass_through_hole_edges,pass_through_median_residual,pass_through_colour_gain,see_through_share,see_through_weight,depth_range_factor\n");
    let mut totals_ms = Vec::with_capacity(n);
    let mut scores = report::Scorer::default();
    let bar = if args.quiet { ProgressBar::hidden() } else { ProgressBar::new(n as u64) };
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} frames {msg}")
            .map_err(|e| e.to_string())?
            .progress_chars("=> "),
    );
    bar.set_prefix("run");
    for k in 0..n {
        let f = &seq.frames[k];
        let rgb = seq.rgb(k).map_err(|e| e.to_string())?;
        let gt = seq.depth(k).map_err(|e| e.to_string())?;
        let sparse = input.depth(&seq, k, &gt, &rgb)?;
        if let (Some(dir), Some(name)) = (&sparse_dir, f.depth.file_name()) {
            let encoded = dfinenet_sim::sequence::encode_prediction(&sparse, factor);
            write_gray16(&dir.join(name), w, h, &encoded).map_err(|e| e.to_string())?;
        }
        let frame = Frame {
            timestamp_us: (f.timestamp_s * 1e6).round() as u64,
            rgb: RgbImage::packed(&rgb, w, h),
            depth: SparseDepth::packed_f32(&sparse, w, h),
            intrinsics: intrinsics(&cam),
        };
        let r = engine
            .process(&frame, &mut DepthOut { model_res: &mut model_depth, sensor_res: Some(&mut sensor_depth) })
            .map_err(|e| format!("{}: {e}", f.rgb.display()))?;
        let stamp = timestamp_name(f.timestamp_s);
        let name = format!("{stamp}.png");
        let png = depth_dir.join(&name);
        write_gray16(&png, w, h, &dfinenet_sim::sequence::encode_prediction(&sensor_depth, factor))
            .map_err(|e| e.to_string())?;
        let _ = writeln!(depth_list, "{stamp} depth/{name}");
        let _ = write_tum_line(&mut trajectory, f.timestamp_s, &r.world_from_current);
        trajectory.push('\n');
        let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
        let (t, q) = (r.timings, r.pose_refine);
        let _ = writeln!(
            timings,
            "{stamp},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{},{:?},{},{},{:.5},{:.3},{:.3},{},{:.3},{:.3},{:.3},{:.3},{:.5},{:.3},{:.4},{:.3},{:.4}",
            ms(t.preprocess),
            ms(t.depth_graph),
            ms(t.pose_graph),
            ms(t.postprocess),
            ms(t.pose_refine),
            ms(t.total),
            r.flags.0,
            q.start,
            u8::from(q.refined),
            q.iterations,
            q.cost,
            q.inlier_share,
            q.warped_share,
            q.depth_samples,
            r.pass_through.gain,
            r.pass_through.averaged_gain,
            r.pass_through.hole_gain,
            r.pass_through.hole_edges,
            r.pass_through.median_residual,
            r.pass_through.colour_gain,
            r.pass_through.see_through.share,
            r.pass_through.see_through.weight,
            r.depth_range_factor
        );
        totals_ms.push(ms(t.total));
        scores.add_depth(&sensor_depth, &gt, w as usize);
        scores.add_pose(f.timestamp_s, r.world_from_current, f.world_from_cam);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let write = |name: &str, text: &str| {
        let p = args.out.join(name);
        std::fs::write(&p, text).map_err(|e| format!("{}: {e}", p.display()))
    };
    write("depth.txt", &depth_list)?;
    write("trajectory.txt", &trajectory)?;
    write("timings.csv", &timings)?;
    let summary = RunSummary {
        input: seq.root.display().to_string(),
        model: model_name,
        sparse_input: input,
        frames: n,
        sensor_size: (w, h),
        model_size: (mw, mh),
        depth_factor: factor,
        latency_ms: Latency::of(&totals_ms),
        metrics: scores.finish(),
    };
    write("run.json", &(serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())? + "\n"))?;
    Ok(summary)
}

/// TUM names files by their timestamp with 6 decimals.
pub fn timestamp_name(t: f64) -> String {
    format!("{t:.6}")
}
