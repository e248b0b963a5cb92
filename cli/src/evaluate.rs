//! `dfinenet eval`: design §7 metrics of a run's depth maps and trajectory against ground
//! truth, and the same metrics for the classical baselines (nearest-neighbour fill, k-nearest
//! median, IP-Basic) fed the very same sparse input — one evaluation code for all of them.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use clap::Args;
use dfinenet_eval::baselines::{ip_basic, knn_median, nearest_fill, Sparse};
use dfinenet_eval::trajectory::{parse_tum, Stamped};
use dfinenet_runtime::nalgebra::Isometry3;
use dfinenet_sim::tum::read_depth;
use serde::{Deserialize, Serialize};

use crate::input::{SequenceFlags, SparseInput};
use crate::report::{self, DepthMetrics, Metrics};
use crate::run::{open_sequence, DEPTH_FACTOR};

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Ground-truth TUM-layout folder (depth maps, groundtruth.txt).
    #[arg(long)]
    pub gt: PathBuf,
    /// A `dfinenet run` output folder (depth.txt + depth/, trajectory.txt, run.json).
    #[arg(long)]
    pub pred: Option<PathBuf>,
    /// A TUM trajectory to score instead of <pred>/trajectory.txt.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// Also score the classical baselines on the same sparse input.
    #[arg(long)]
    pub baselines: bool,
    /// The baselines' sparse input (default: what the run used), reading, frame limit.
    #[command(flatten)]
    pub seq: SequenceFlags,
    /// Write the report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// One evaluation.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalReport {
    pub gt: String,
    pub pred: Option<String>,
    pub sparse_input: Option<SparseInput>,
    pub ours: Option<Metrics>,
    pub baselines: Vec<(String, DepthMetrics)>,
}

#[derive(Deserialize)]
struct RunJson {
    sparse_input: SparseInput,
    #[serde(default = "default_factor")]
    depth_factor: f64,
}

fn default_factor() -> f64 {
    DEPTH_FACTOR
}

fn read_run_json(pred: &Path) -> Result<Option<RunJson>, String> {
    let p = pred.join("run.json");
    if !p.exists() {
        return Ok(None);
    }
    serde_json::from_str(&read_text(&p)?).map(Some).map_err(|e| format!("{}: {e}", p.display()))
}

pub fn run(args: EvalArgs) -> Result<(), Box<dyn std::error::Error>> {
    let report = evaluate(&args)?;
    println!("{}", text(&report));
    if let Some(p) = &args.json {
        std::fs::write(p, serde_json::to_string_pretty(&report)? + "\n")
            .map_err(|e| format!("{}: {e}", p.display()))?;
    }
    Ok(())
}

fn read_text(p: &Path) -> Result<String, String> {
    std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))
}

/// Predicted depth files of a run, by timestamp name.
fn predicted_depth_files(pred: &Path) -> Result<HashMap<String, PathBuf>, String> {
    let list = pred.join("depth.txt");
    let mut out = HashMap::new();
    for (n, line) in read_text(&list)?.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        let [t, file] = f[..] else {
            return Err(format!("{}:{}: expected 'timestamp filename', got {} fields", list.display(), n + 1, f.len()));
        };
        let t: f64 = t.parse().map_err(|_| format!("{}:{}: '{t}' is not a timestamp", list.display(), n + 1))?;
        out.insert(crate::run::timestamp_name(t), pred.join(file));
    }
    Ok(out)
}

pub fn evaluate(args: &EvalArgs) -> Result<EvalReport, String> {
    let flags = &args.seq;
    let seq = open_sequence(&args.gt, flags.intrinsics.as_deref())?;
    let n = flags.frames.unwrap_or(seq.frames.len()).min(seq.frames.len());
    let cam = seq.calibration.camera;
    let run_json = args.pred.as_deref().map(read_run_json).transpose()?.flatten();
    let factor = run_json.as_ref().map_or(DEPTH_FACTOR, |r| r.depth_factor);
    let input = match (&flags.sensor, &flags.corrupt, run_json) {
        (None, None, Some(run)) => Some(run.sparse_input),
        (None, None, _) if !args.baselines => None,
        (s, c, _) => Some(SparseInput::from_flags(s.as_deref(), c.as_deref(), flags.seed)?),
    };
    if let Some(i) = &input {
        i.check(&seq)?;
    }

    let pred_files = args.pred.as_deref().map(predicted_depth_files).transpose()?;
    let mut ours = report::Scorer::default();
    let names = ["nearest fill", "kNN median (k=5)", "IP-Basic"];
    let mut base: Vec<dfinenet_eval::depth::DepthMean> = vec![Default::default(); names.len()];
    for k in 0..n {
        let f = &seq.frames[k];
        let gt = seq.depth(k).map_err(|e| e.to_string())?;
        if let Some(files) = &pred_files {
            let name = crate::run::timestamp_name(f.timestamp_s);
            let path = files.get(&name).ok_or_else(|| {
                format!(
                    "{}: no predicted depth for frame {name} ({})",
                    args.pred.as_deref().unwrap_or(Path::new("")).join("depth.txt").display(),
                    f.depth.display()
                )
            })?;
            ours.add_depth(
                &read_depth(path, (cam.width, cam.height), factor).map_err(|e| e.to_string())?,
                &gt,
                cam.width as usize,
            );
        }
        if let (true, Some(i)) = (args.baselines, &input) {
            let rgb = seq.rgb(k).map_err(|e| e.to_string())?;
            let sparse = i.depth(&seq, k, &gt, &rgb)?;
            let s = Sparse { depth_m: &sparse, width: cam.width as usize, height: cam.height as usize };
            let outputs = [nearest_fill(s), knn_median(s, 5), ip_basic(s, 100.0)];
            for (mean, out) in base.iter_mut().zip(&outputs) {
                if let Some(e) = dfinenet_eval::depth::image_errors_2d(out, &gt, s.width) {
                    mean.add(&e);
                }
            }
        }
    }
    let trajectory_file = args.trajectory.clone().or_else(|| args.pred.as_ref().map(|p| p.join("trajectory.txt")));
    if let Some(t) = trajectory_file.filter(|t| t.exists()) {
        let est: Vec<Stamped> = parse_tum(&read_text(&t)?, &t.display().to_string())?;
        let gt_time: HashMap<String, Isometry3<f64>> = seq
            .frames
            .iter()
            .filter_map(|f| f.world_from_cam.map(|p| (crate::run::timestamp_name(f.timestamp_s), p)))
            .collect();
        for (ts, pose) in est {
            ours.add_pose(ts, pose, gt_time.get(&crate::run::timestamp_name(ts)).copied());
        }
    }
    let baselines = if args.baselines {
        names.iter().zip(&base).filter_map(|(n, m)| m.mean().map(|e| ((*n).to_owned(), e.into()))).collect()
    } else {
        Vec::new()
    };
    Ok(EvalReport {
        gt: seq.root.display().to_string(),
        pred: args.pred.as_ref().map(|p| p.display().to_string()),
        sparse_input: input,
        ours: ours.finish(),
        baselines,
    })
}

/// The report as Markdown tables.
pub fn text(r: &EvalReport) -> String {
    let mut out = format!("ground truth: {}\n", r.gt);
    if let Some(i) = &r.sparse_input {
        out += &format!("sparse input: {}\n", i.describe());
    }
    out + &report::tables(r.ours.as_ref(), &r.baselines)
}
