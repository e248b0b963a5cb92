//! `dfinenet play`: a TUM-layout folder played at its recorded rate into a running
//! `dfinenet-service` over shared memory (the Rust twin of examples/live/camera.cpp), with the
//! results written like `dfinenet run` writes them.
//!
//! Writes into `--out`: `depth/<timestamp>.png` (16-bit, the sequence's depth factor, at the
//! model resolution the service answers with) listed in `depth.txt`, `trajectory.txt` (TUM
//! format, T_world←cam as the service chained it), `timings.csv` (per frame: the engine's
//! stages and the end-to-end latency from publish to result, ms, and the status) and
//! `play.json` (frames sent, answered, refused, superseded; latency percentiles).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Args;
use dfinenet_runtime::abi::{DFN_DEPTH_F32, DFN_STATUS_OK};
use dfinenet_runtime::isometry_from_c;
use dfinenet_runtime::pose::write_tum_line;
use dfinenet_sim::tum::write_gray16;
use dfinenet_transport::{Client, ClientConfig, ClientError, FrameInfo};
use serde::Serialize;

use crate::input::{SequenceFlags, SparseInput};
use crate::report::Latency;
use crate::run::{open_sequence, timestamp_name};

#[derive(Args, Debug)]
pub struct PlayArgs {
    /// TUM-layout folder (as for `dfinenet run`).
    #[arg(long)]
    pub input: PathBuf,
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// The service to play into (`dfinenet-service --service-name`).
    #[arg(long, default_value = dfinenet_transport::services::DEFAULT_SERVICE_NAME)]
    pub service_name: String,
    #[command(flatten)]
    pub seq: SequenceFlags,
    /// How long to wait for each frame's result, ms.
    #[arg(long, default_value_t = 1000)]
    pub timeout_ms: u64,
}

/// What `play.json` holds.
#[derive(Serialize)]
pub struct PlaySummary {
    pub input: String,
    pub service_name: String,
    pub sparse_input: SparseInput,
    pub frames_sent: usize,
    pub answered: usize,
    pub refused: usize,
    /// No result within the timeout while the service ran (a newer frame replaced it).
    pub superseded: usize,
    pub sensor_size: (u32, u32),
    pub model_size: (u32, u32),
    pub depth_factor: f64,
    /// Publish → result, ms, answered frames.
    pub end_to_end_ms: Latency,
    /// The engine's own time per answered frame, ms.
    pub engine_ms: Latency,
}

pub fn run(args: PlayArgs) -> Result<(), Box<dyn std::error::Error>> {
    let s = execute(&args)?;
    println!(
        "played {} frames into '{}': {} answered, {} refused, {} superseded; end-to-end p50 {:.1} ms, p99 {:.1} ms",
        s.frames_sent, s.service_name, s.answered, s.refused, s.superseded, s.end_to_end_ms.p50, s.end_to_end_ms.p99
    );
    println!("wrote {}", args.out.display());
    Ok(())
}

/// Plays and writes everything; returns the summary (also in play.json).
pub fn execute(args: &PlayArgs) -> Result<PlaySummary, String> {
    let flags = &args.seq;
    let seq = open_sequence(&args.input, flags.intrinsics.as_deref())?;
    let input = SparseInput::from_flags(flags.sensor.as_deref(), flags.corrupt.as_deref(), flags.seed)?;
    input.check(&seq)?;
    let cam = seq.calibration.camera;
    let (w, h) = (cam.width, cam.height);
    let n = flags.frames.unwrap_or(seq.frames.len()).min(seq.frames.len());
    let mut client = Client::connect(&ClientConfig::new(&args.service_name, w, h, DFN_DEPTH_F32))
        .map_err(|e| format!("{e} (start it first: dfinenet-service --service-name {})", args.service_name))?;
    let depth_dir = args.out.join("depth");
    std::fs::create_dir_all(&depth_dir).map_err(|e| format!("{}: {e}", depth_dir.display()))?;
    let factor = seq.calibration.depth_factor;
    let mut depth_list = format!("# depth maps from dfinenet-service via dfinenet play, {factor} PNG units per metre, model resolution\n# timestamp filename\n");
    let mut trajectory =
        String::from("# dfinenet play: T_world<-cam as the service chained it\n# timestamp tx ty tz qx qy qz qw\n");
    let mut timings = String::from("timestamp,status,preprocess_ms,depth_graph_ms,pose_graph_ms,postprocess_ms,pose_refine_ms,total_ms,end_to_end_ms,flags\n");
    let (mut answered, mut refused, mut superseded) = (0, 0, 0);
    let (mut end_to_end, mut engine_ms) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut model_size = (0, 0);
    let start = Instant::now();
    let t0 = seq.frames.first().map_or(0.0, |f| f.timestamp_s);
    for k in 0..n {
        let f = &seq.frames[k];
        let rgb = seq.rgb(k).map_err(|e| e.to_string())?;
        let gt = seq.depth(k).map_err(|e| e.to_string())?;
        let sparse = input.depth(&seq, k, &gt, &rgb)?;
        // The recorded rate: frame k leaves (t_k − t_0) after the first.
        if let Some(wait) = Duration::from_secs_f64((f.timestamp_s - t0).max(0.0)).checked_sub(start.elapsed()) {
            std::thread::sleep(wait);
        }
        let mut slot = client.loan().map_err(|e| e.to_string())?;
        slot.write_rgb(&rgb).map_err(|e| e.to_string())?;
        slot.write_depth_f32(&sparse).map_err(|e| e.to_string())?;
        let info = FrameInfo {
            timestamp_us: (f.timestamp_s * 1e6).round() as u64,
            fx_px: cam.fx,
            fy_px: cam.fy,
            cx_px: cam.cx,
            cy_px: cam.cy,
            depth_scale: 1.0,
        };
        let frame_seq = client.publish(slot, &info).map_err(|e| e.to_string())?;
        let result = match client.wait_result(frame_seq, Duration::from_millis(args.timeout_ms)) {
            Ok(r) => r,
            Err(ClientError::Timeout { .. }) => {
                superseded += 1;
                continue;
            }
            Err(e) => return Err(format!("frame {k}: {e}")),
        };
        let hd = result.header();
        let stamp = timestamp_name(f.timestamp_s);
        let t = hd.result.timings;
        let e2e_ms = result.end_to_end_us() as f64 / 1e3;
        let ms = |us: u32| f64::from(us) / 1e3;
        let _ = writeln!(
            timings,
            "{stamp},{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{e2e_ms:.3},{}",
            hd.status,
            ms(t.preprocess_us),
            ms(t.depth_graph_us),
            ms(t.pose_graph_us),
            ms(t.postprocess_us),
            ms(t.pose_refine_us),
            ms(t.total_us),
            hd.result.flags
        );
        if hd.status != DFN_STATUS_OK {
            refused += 1;
            log::warn!("frame {k} refused ({}): {}", hd.status, result.error());
            continue;
        }
        answered += 1;
        end_to_end.push(e2e_ms);
        engine_ms.push(ms(t.total_us));
        model_size = (hd.depth_width, hd.depth_height);
        let name = format!("{stamp}.png");
        let encoded = dfinenet_sim::sequence::encode_prediction(result.depth(), factor);
        write_gray16(&depth_dir.join(&name), hd.depth_width, hd.depth_height, &encoded).map_err(|e| e.to_string())?;
        let _ = writeln!(depth_list, "{stamp} depth/{name}");
        let _ = write_tum_line(&mut trajectory, f.timestamp_s, &isometry_from_c(&hd.result.world_from_current));
        trajectory.push('\n');
    }
    let write = |name: &str, text: &str| {
        let p = args.out.join(name);
        std::fs::write(&p, text).map_err(|e| format!("{}: {e}", p.display()))
    };
    write("depth.txt", &depth_list)?;
    write("trajectory.txt", &trajectory)?;
    write("timings.csv", &timings)?;
    let summary = PlaySummary {
        input: seq.root.display().to_string(),
        service_name: args.service_name.clone(),
        sparse_input: input,
        frames_sent: n,
        answered,
        refused,
        superseded,
        sensor_size: (w, h),
        model_size,
        depth_factor: factor,
        end_to_end_ms: Latency::of(&end_to_end),
        engine_ms: Latency::of(&engine_ms),
    };
    write("play.json", &(serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())? + "\n"))?;
    Ok(summary)
}
