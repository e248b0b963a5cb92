//! `dfinenet run` → `dfinenet eval` on a simulated sequence, malformed folders, and the demo's
//! quick mode — through the real binary, the shipped model and the real files.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use dfinenet_sim::{generate, Camera, MotionKind, SceneKind, SensorModel, SequenceConfig};

fn dfinenet(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dfinenet")).args(args).env("RUST_LOG", "warn").output().unwrap()
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "stderr: {}\nstdout: {}",
        String::from_utf8_lossy(&o.stderr),
        String::from_utf8_lossy(&o.stdout)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn failed(o: &Output) -> String {
    assert!(!o.status.success(), "expected a failure, got: {}", String::from_utf8_lossy(&o.stdout));
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// 8 frames at 320×240 (the model's resolution, so resampling is exact), paper + lidar16.
fn sequence(dir: &Path) -> PathBuf {
    let out = dir.join("seq");
    let config = SequenceConfig {
        frames: 8,
        seed: 77,
        scene: SceneKind::Corridor,
        motion: MotionKind::Handheld,
        camera: Camera { width: 320, height: 240, fx: 260.0, fy: 260.0, cx: 159.5, cy: 119.5 },
        sensors: vec![SensorModel::PAPER, SensorModel::Lidar { beams: 16 }],
        ..SequenceConfig::default()
    };
    generate(config, &out, &|_| {}).unwrap();
    out
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn run_then_eval_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let seq = sequence(dir.path());
    let out = dir.path().join("run");
    let text = ok(&dfinenet(&["run", "--input", s(&seq), "--out", s(&out), "--sensor", "paper", "--quiet"]));
    assert!(text.contains("8 frames"), "{text}");
    // every output is there, in the documented formats
    assert_eq!(std::fs::read_dir(out.join("depth")).unwrap().count(), 8);
    let trajectory = std::fs::read_to_string(out.join("trajectory.txt")).unwrap();
    assert_eq!(trajectory.lines().filter(|l| !l.starts_with('#')).count(), 8);
    assert_eq!(std::fs::read_to_string(out.join("timings.csv")).unwrap().lines().count(), 9);
    let run = json(&out.join("run.json"));
    assert_eq!(run["sparse_input"]["kind"], "folder");
    let run_rmse = run["metrics"]["depth"]["rmse_mm"].as_f64().unwrap();
    assert!(run_rmse > 0.0 && run_rmse < 5000.0, "{run_rmse}");
    assert!(run["latency_ms"]["p99"].as_f64().unwrap() > 0.0);
    // the written PNGs decode to a full 320×240 map of positive depth
    let first = std::fs::read_dir(out.join("depth")).unwrap().next().unwrap().unwrap().path();
    let img = dfinenet_sim::tum::read_png(&first).unwrap();
    assert_eq!((img.width, img.height, img.bit_depth), (320, 240, 16));
    assert!(img.samples.iter().all(|&v| v > 0));

    // eval scores the files the run wrote: the same numbers up to the PNG's 0.2 mm steps
    let report = dir.path().join("eval.json");
    let text = ok(&dfinenet(&["eval", "--gt", s(&seq), "--pred", s(&out), "--baselines", "--json", s(&report)]));
    assert!(text.contains("kNN median") && text.contains("IP-Basic") && text.contains("identity (baseline)"), "{text}");
    let r = json(&report);
    let eval_rmse = r["ours"]["depth"]["rmse_mm"].as_f64().unwrap();
    assert!((eval_rmse - run_rmse).abs() < 0.5, "run {run_rmse} mm vs eval {eval_rmse} mm");
    // the trajectory file carries 9 decimals, the run scored the poses in memory
    for key in ["ate_rmse_m", "rpe_trans_rmse_m", "rpe_rot_rmse_deg"] {
        let (x, y) = (r["ours"]["pose"][key].as_f64().unwrap(), run["metrics"]["pose"][key].as_f64().unwrap());
        assert!((x - y).abs() < 1e-6, "{key}: eval {x} vs run {y}");
    }
    assert_eq!(r["baselines"].as_array().unwrap().len(), 3);
    // every depth row has its boundary score (a simulated room has depth steps), in [0, 1]
    let rows = std::iter::once(&r["ours"]["depth"]).chain(r["baselines"].as_array().unwrap().iter().map(|b| &b[1]));
    for d in rows {
        for key in ["boundary_f1", "boundary_precision", "boundary_recall"] {
            let v = d[key].as_f64().unwrap_or(f64::NAN);
            assert!((0.0..=1.0).contains(&v), "{key} {v} in {d}");
        }
    }
    assert!(text.contains("edge F1"), "{text}");
    // the baselines were fed the run's own input (read back from run.json)
    assert_eq!(r["sparse_input"], run["sparse_input"]);

    // on-the-fly corruption is reproducible by seed and differs between seeds
    let a = dir.path().join("a");
    let b = dir.path().join("b");
    for (o, seed) in [(&a, "5"), (&b, "6")] {
        ok(&dfinenet(&[
            "run",
            "--input",
            s(&seq),
            "--out",
            s(o),
            "--corrupt",
            "paper",
            "--seed",
            seed,
            "--quiet",
            "--frames",
            "2",
        ]));
    }
    let again = dir.path().join("a2");
    ok(&dfinenet(&[
        "run",
        "--input",
        s(&seq),
        "--out",
        s(&again),
        "--corrupt",
        "paper",
        "--seed",
        "5",
        "--quiet",
        "--frames",
        "2",
    ]));
    let depth_of = |d: &Path| json(&d.join("run.json"))["metrics"]["depth"]["rmse_mm"].as_f64().unwrap();
    assert_eq!(depth_of(&a), depth_of(&again));
    assert_ne!(depth_of(&a), depth_of(&b));
}

#[test]
fn saved_sparse_input_is_a_sensor_folder_that_gives_the_same_depth() {
    let dir = tempfile::tempdir().unwrap();
    let seq = sequence(dir.path());
    let (first, again) = (dir.path().join("first"), dir.path().join("again"));
    let run = |out: &Path, input: &[&str]| {
        let mut args = vec!["run", "--input", s(&seq), "--out", s(out), "--quiet", "--frames", "3"];
        args.extend_from_slice(input);
        ok(&dfinenet(&args));
    };
    run(&first, &["--corrupt", "stereo", "--seed", "3", "--save-sparse"]);
    let saved = first.join("sparse");
    assert_eq!(std::fs::read_dir(&saved).unwrap().count(), 3);
    // the frames' samples, 0 where there is none: the stereo model keeps most pixels, not all
    let image =
        dfinenet_sim::tum::read_png(&std::fs::read_dir(&saved).unwrap().next().unwrap().unwrap().path()).unwrap();
    let kept = image.samples.iter().filter(|&&v| v > 0).count() as f64 / image.samples.len() as f64;
    assert!((0.05..0.99).contains(&kept), "{kept}");
    std::fs::rename(&saved, seq.join("sparse_saved")).unwrap();
    run(&again, &["--sensor", "saved"]);
    // the same samples up to the PNG's 0.2 mm steps: the same depth within a millimetre
    for (a, b) in run_depths(&first).iter().zip(run_depths(&again)) {
        let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-3, "{worst} m");
    }
}

#[test]
fn malformed_folders_get_errors_that_name_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let seq = sequence(dir.path());
    let out = dir.path().join("run");
    let run = |input: &Path, extra: &[&str]| {
        let mut args = vec!["run", "--input", s(input), "--out", s(&out), "--quiet"];
        args.extend_from_slice(extra);
        dfinenet(&args)
    };

    // a missing image named in associations.txt
    let bad = dir.path().join("missing");
    copy_dir(&seq, &bad);
    let first_rgb = std::fs::read_dir(bad.join("rgb")).unwrap().map(|e| e.unwrap().path()).min().unwrap();
    std::fs::remove_file(&first_rgb).unwrap();
    let e = failed(&run(&bad, &[]));
    assert!(e.contains("associations.txt:1") && e.contains("does not exist"), "{e}");

    // a malformed line
    let bad = dir.path().join("badline");
    copy_dir(&seq, &bad);
    let assoc = bad.join("associations.txt");
    let text = std::fs::read_to_string(&assoc).unwrap();
    std::fs::write(&assoc, text + "1.9 rgb/x.png\n").unwrap(); // 2 fields where 4 belong
    let e = failed(&run(&bad, &[]));
    assert!(e.contains("associations.txt:9"), "{e}");

    // an unreadable image
    let bad = dir.path().join("garbage");
    copy_dir(&seq, &bad);
    let first_depth = std::fs::read_dir(bad.join("depth")).unwrap().map(|e| e.unwrap().path()).min().unwrap();
    std::fs::write(&first_depth, b"not a png").unwrap();
    let e = failed(&run(&bad, &[]));
    assert!(e.contains(first_depth.file_name().unwrap().to_str().unwrap()), "{e}");

    // a sensor folder that is not there, a bad model name, a missing model
    let e = failed(&run(&seq, &["--sensor", "tof"]));
    assert!(e.contains("sparse_tof") && e.contains("lidar16, paper"), "{e}");
    let e = failed(&run(&seq, &["--corrupt", "sonar"]));
    assert!(e.contains("--corrupt 'sonar'"), "{e}");
    let e = failed(&run(&seq, &["--model", s(&dir.path().join("nowhere"))]));
    assert!(e.contains("nowhere"), "{e}");
    // eval against a run folder without depth.txt
    let e = failed(&dfinenet(&["eval", "--gt", s(&seq), "--pred", s(&dir.path().join("nowhere"))]));
    assert!(e.contains("depth.txt"), "{e}");
    // a folder that is no sequence at all
    let e = failed(&run(dir.path(), &[]));
    assert!(e.contains("calibration") || e.contains("rgb.txt"), "{e}");
}

#[test]
fn demo_quick_runs_and_its_pictures_decode() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let text = ok(&dfinenet(&["demo", "--quick", "--out", s(&out)]));
    for needle in ["dfinenet", "nearest fill", "kNN median", "IP-Basic", "p50", "p99", "demo output folder"] {
        assert!(text.contains(needle), "demo output lacks '{needle}':\n{text}");
    }
    let pngs: Vec<PathBuf> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    assert!(pngs.len() >= 4, "{pngs:?}");
    for p in pngs {
        let img = dfinenet_sim::tum::read_png(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(img.width >= 600 && img.height >= 300 && img.channels == 3, "{}", p.display());
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

/// The same folder with every RGB frame re-encoded as a JPEG file (quality 95, the list
/// rewritten): what a robot's recorder or a downloaded dataset often holds.
fn as_jpeg(seq: &Path, dir: &Path) -> PathBuf {
    let out = dir.join("seq_jpeg");
    std::fs::create_dir_all(out.join("rgb")).unwrap();
    for entry in std::fs::read_dir(seq).unwrap() {
        let entry = entry.unwrap();
        if entry.file_type().unwrap().is_file() {
            std::fs::copy(entry.path(), out.join(entry.file_name())).unwrap();
        } else if entry.file_name() != "rgb" {
            let to = out.join(entry.file_name());
            std::fs::create_dir_all(&to).unwrap();
            for f in std::fs::read_dir(entry.path()).unwrap() {
                let f = f.unwrap();
                std::fs::copy(f.path(), to.join(f.file_name())).unwrap();
            }
        }
    }
    for f in std::fs::read_dir(seq.join("rgb")).unwrap() {
        let path = f.unwrap().path();
        let image = dfinenet_sim::tum::read_png(&path).unwrap();
        let rgb: Vec<u8> = image.samples.iter().map(|&v| v as u8).collect();
        let name = path.file_stem().unwrap().to_str().unwrap().to_owned() + ".jpg";
        let encoder = jpeg_encoder::Encoder::new_file(out.join("rgb").join(name), 95).unwrap();
        encoder.encode(&rgb, image.width as u16, image.height as u16, jpeg_encoder::ColorType::Rgb).unwrap();
    }
    let list = std::fs::read_to_string(seq.join("rgb.txt")).unwrap().replace(".png", ".jpg");
    std::fs::write(out.join("rgb.txt"), list).unwrap();
    if seq.join("associations.txt").exists() {
        let assoc = std::fs::read_to_string(seq.join("associations.txt")).unwrap();
        let assoc: String = assoc
            .lines()
            .map(|l| {
                let mut w: Vec<String> = l.split_whitespace().map(str::to_owned).collect();
                if !l.starts_with('#') && w.len() >= 2 {
                    w[1] = w[1].replace(".png", ".jpg");
                }
                w.join(" ") + "\n"
            })
            .collect();
        std::fs::write(out.join("associations.txt"), assoc).unwrap();
    }
    out
}

/// Predicted depth of one `run` output folder, metres, frame by frame.
fn run_depths(out: &Path) -> Vec<Vec<f32>> {
    let list = std::fs::read_to_string(out.join("depth.txt")).unwrap();
    list.lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let file = l.split_whitespace().nth(1).unwrap();
            let image = dfinenet_sim::tum::read_png(&out.join(file)).unwrap();
            image.samples.iter().map(|&v| f32::from(v) / 5000.0).collect()
        })
        .collect()
}

#[test]
fn jpeg_rgb_gives_the_depth_of_png_rgb() {
    let dir = tempfile::tempdir().unwrap();
    let seq = sequence(dir.path());
    let jpeg = as_jpeg(&seq, dir.path());
    assert!(std::fs::read_to_string(jpeg.join("rgb.txt")).unwrap().contains(".jpg"));
    let (out_png, out_jpeg) = (dir.path().join("run_png"), dir.path().join("run_jpeg"));
    ok(&dfinenet(&["run", "--input", s(&seq), "--out", s(&out_png), "--sensor", "paper", "--quiet"]));
    ok(&dfinenet(&["run", "--input", s(&jpeg), "--out", s(&out_jpeg), "--sensor", "paper", "--quiet"]));
    let (a, b) = (run_depths(&out_png), run_depths(&out_jpeg));
    assert_eq!(a.len(), 8);
    assert_eq!(a.len(), b.len());
    for (k, (a, b)) in a.iter().zip(&b).enumerate() {
        let mean = a.iter().sum::<f32>() / a.len() as f32;
        let mean_abs_diff = a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32;
        // JPEG at quality 95 moves pixels by a few levels; the depth may follow the image a
        // little, never by more than 2 % of the scene's depth on average.
        assert!(mean_abs_diff < 0.02 * mean, "frame {k}: mean |png - jpeg| {mean_abs_diff} m, mean depth {mean} m");
    }
}
