//! `dfinenet sim`: write a synthetic sequence.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use dfinenet_sim::{generate, Camera, MotionKind, SceneKind, SensorModel, SequenceConfig};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Args)]
pub struct SimArgs {
    /// Output folder (created; existing files are overwritten).
    #[arg(long)]
    out: PathBuf,
    /// Number of frames.
    #[arg(long, default_value_t = 300)]
    frames: usize,
    /// Seed: same seed, byte-identical output.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Scene: room, corridor or street.
    #[arg(long, default_value = "room", value_parser = ["room", "corridor", "street"])]
    scene: String,
    /// Camera motion: ground, handheld or aerial.
    #[arg(long, default_value = "handheld", value_parser = ["ground", "handheld", "aerial"])]
    motion: String,
    /// Simulated sensor inputs, comma-separated: paper, lidar16, lidar32, lidar64, stereo, tof.
    #[arg(long, default_value = "paper,lidar32,stereo,tof", value_delimiter = ',')]
    sensor: Vec<String>,
    /// Intrinsics preset (fr1, fr2, fr3) or custom "W,H,fx,fy,cx,cy".
    #[arg(long, default_value = "fr1")]
    intrinsics: String,
    /// Frame rate, Hz.
    #[arg(long, default_value_t = 30.0)]
    rate: f64,
    /// Moving objects in the scene.
    #[arg(long, default_value_t = 0)]
    moving: usize,
    /// Exact Lambertian images: no exposure changes, vignetting or sensor noise.
    #[arg(long)]
    clean: bool,
    /// No anti-aliasing (faster; point-sampled textures alias).
    #[arg(long)]
    no_aa: bool,
    /// Depth PNG units per metre (default: 5000 indoors, 256 for the street).
    #[arg(long)]
    depth_factor: Option<f64>,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

pub fn parse_intrinsics(s: &str) -> Result<Camera, String> {
    if let Some(c) = Camera::preset(s) {
        return Ok(c);
    }
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("--intrinsics '{s}': not a preset (fr1, fr2, fr3) nor 'W,H,fx,fy,cx,cy'"))?;
    match v[..] {
        [w, h, fx, fy, cx, cy] if w >= 1.0 && h >= 1.0 && fx > 0.0 && fy > 0.0 => {
            Ok(Camera { width: w as u32, height: h as u32, fx, fy, cx, cy })
        }
        _ => {
            Err(format!("--intrinsics '{s}': expected 6 numbers W,H,fx,fy,cx,cy with positive size and focal lengths"))
        }
    }
}

pub fn run(args: SimArgs) -> Result<(), Box<dyn std::error::Error>> {
    let sensors = args
        .sensor
        .iter()
        .filter(|s| !s.is_empty())
        .map(|s| {
            SensorModel::parse(s)
                .ok_or_else(|| format!("--sensor '{s}': expected one of {}", SensorModel::NAMES.join(", ")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let config = SequenceConfig {
        frames: args.frames,
        seed: args.seed,
        scene: SceneKind::parse(&args.scene).ok_or("unknown scene")?,
        motion: MotionKind::parse(&args.motion).ok_or("unknown motion")?,
        camera: parse_intrinsics(&args.intrinsics)?,
        sensors,
        rate_hz: args.rate,
        moving_objects: args.moving,
        photometric_effects: !args.clean,
        depth_factor: args.depth_factor,
        anti_aliasing: !args.no_aa,
        threads: args.threads,
    };
    let bar = ProgressBar::new(args.frames as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} rendering [{bar:40}] {pos}/{len} frames, {per_sec}, eta {eta}")?
            .progress_chars("=> "),
    );
    let start = Instant::now();
    generate(config, &args.out, &|done| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    println!(
        "wrote {} frames to {} in {secs:.1} s ({:.1} frames/s)",
        args.frames,
        args.out.display(),
        args.frames as f64 / secs
    );
    Ok(())
}
