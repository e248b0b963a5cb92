//! The TUM layout: same seed → byte-identical folder; real TUM folders (no calibration,
//! unaligned timestamps, 100 Hz ground truth) and simulated ones load through the same
//! reader; malformed folders get errors that name the file and line.

use std::path::Path;

use dfinenet_sim::tum::{write_gray16, write_rgb8, TumError, TumSequence};
use dfinenet_sim::{generate, Camera, SensorModel, SequenceConfig};

fn small(seed: u64, threads: usize) -> SequenceConfig {
    SequenceConfig {
        frames: 6,
        seed,
        threads,
        moving_objects: 1,
        camera: Camera { width: 160, height: 120, fx: 130.0, fy: 130.0, cx: 79.5, cy: 59.5 },
        sensors: ["paper", "lidar32", "stereo", "tof"].iter().map(|s| SensorModel::parse(s).unwrap()).collect(),
        ..SequenceConfig::default()
    }
}

fn files(root: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.strip_prefix(root).unwrap().display().to_string(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn same_seed_same_bytes_whatever_the_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b, c) = (dir.path().join("a"), dir.path().join("b"), dir.path().join("c"));
    generate(small(42, 1), &a, &|_| {}).unwrap();
    generate(small(42, 2), &b, &|_| {}).unwrap();
    generate(small(43, 2), &c, &|_| {}).unwrap();
    let (fa, fb, fc) = (files(&a), files(&b), files(&c));
    // per frame: rgb, depth, 4 sensors, moving mask; then rgb/depth/associations/groundtruth
    // lists, calibration, simulation and 4 sensor lists
    assert_eq!(fa.len(), 6 * 7 + 4 + 2 + 4);
    assert!(fa == fb, "same seed, different bytes");
    assert!(fa != fc, "different seeds, same bytes");
}

#[test]
fn simulated_folder_reads_back_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let config = small(7, 0);
    generate(config.clone(), dir.path(), &|_| {}).unwrap();
    let seq = TumSequence::open(dir.path(), None).unwrap();
    assert_eq!(seq.frames.len(), 6);
    assert_eq!(seq.calibration.camera, config.camera);
    assert_eq!(seq.calibration.depth_factor, 5000.0);
    assert_eq!(seq.sensors, vec!["lidar32", "paper", "stereo", "tof"]);
    let sim = dfinenet_sim::Simulation::new(config).unwrap();
    for k in [0, 5] {
        let f = sim.frame(k);
        assert_eq!(seq.rgb(k).unwrap(), f.rendered.rgb);
        let depth = seq.depth(k).unwrap();
        let max = depth.iter().zip(&f.rendered.depth_m).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(max <= 0.5 / 5000.0 + 1e-6, "depth PNG quantisation error {max}");
        let pose = seq.frames[k].world_from_cam.unwrap();
        assert!((pose.translation.vector - f.world_from_cam.translation.vector).norm() < 1e-8);
        assert!(pose.rotation.angle_to(&f.world_from_cam.rotation) < 1e-8);
        let paper = seq.sensor_depth(k, "paper").unwrap();
        assert_eq!(
            paper.iter().filter(|d| **d > 0.0).count(),
            f.sensors[0].iter().filter(|d| **d > 0.0 && **d * 5000.0 < 65_535.5).count()
        );
    }
}

/// A folder laid out like a real TUM download: no calibration.txt or associations.txt,
/// depth stamped a few ms off the RGB, ground truth at 100 Hz.
fn fake_real_tum(root: &Path) {
    std::fs::create_dir_all(root.join("rgb")).unwrap();
    std::fs::create_dir_all(root.join("depth")).unwrap();
    let (mut rgb_list, mut depth_list, mut gt) = (
        "# color images\n# file: 'rgbd_dataset_freiburg1_xyz.bag'\n# timestamp filename\n".to_string(),
        "# depth maps\n# timestamp filename\n".to_string(),
        "# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n".to_string(),
    );
    for k in 0..4 {
        let t = 1305031102.175304 + k as f64 / 30.0;
        let td = t + 0.0121;
        write_rgb8(&root.join(format!("rgb/{t:.6}.png")), 640, 480, &vec![(k * 40) as u8; 640 * 480 * 3]).unwrap();
        write_gray16(&root.join(format!("depth/{td:.6}.png")), 640, 480, &vec![5000 + k as u16; 640 * 480]).unwrap();
        rgb_list += &format!("{t:.6} rgb/{t:.6}.png\n");
        depth_list += &format!("{td:.6} depth/{td:.6}.png\n");
    }
    for i in 0..20 {
        let t = 1305031102.1 + i as f64 / 100.0;
        gt += &format!("{t:.4} {:.4} 0.0 0.0 0.0 0.0 0.0 1.0\n", i as f64 * 0.01);
    }
    std::fs::write(root.join("rgb.txt"), rgb_list).unwrap();
    std::fs::write(root.join("depth.txt"), depth_list).unwrap();
    std::fs::write(root.join("groundtruth.txt"), gt).unwrap();
}

#[test]
fn real_tum_layout_goes_through_the_same_reader() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("rgbd_dataset_freiburg1_xyz");
    fake_real_tum(&root);
    let seq = TumSequence::open(&root, None).unwrap();
    assert_eq!(seq.calibration.camera, Camera::TUM_FR1, "intrinsics from the folder name");
    assert_eq!(seq.frames.len(), 4);
    for (k, f) in seq.frames.iter().enumerate() {
        assert!(f.depth.to_string_lossy().contains(&format!("{:.6}", 1305031102.175304 + k as f64 / 30.0 + 0.0121)));
        // ground truth interpolated at the RGB time: x = (t − t0)·1 m/s
        let x = f.world_from_cam.unwrap().translation.x;
        assert!((x - (f.timestamp_s - 1305031102.1)).abs() < 1e-6, "{x}");
    }
    assert_eq!(seq.depth(2).unwrap()[0], 5002.0 / 5000.0);
    assert_eq!(seq.rgb(1).unwrap()[0], 40);
    assert!(seq.sensors.is_empty());
    // without a recognisable name and no calibration, intrinsics must be given
    let plain = dir.path().join("mine");
    fake_real_tum(&plain);
    assert!(matches!(TumSequence::open(&plain, None), Err(TumError::Calibration(_))));
    assert_eq!(TumSequence::open(&plain, Some(Camera::TUM_FR3)).unwrap().calibration.camera, Camera::TUM_FR3);
}

/// A two-frame 16×16 sequence whose RGB files are JPEGs: `tests/data/quadrants_16x16.jpg`
/// (four solid quadrants, made once with Pillow at quality 95 without chroma subsampling) and
/// `grey_16x16.jpg` (its red channel as an 8-bit grey JPEG), named `.png` on purpose for the
/// second frame: the content decides the format, not the name.
#[test]
fn jpeg_and_grey_rgb_frames_are_read() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    std::fs::create_dir_all(root.join("rgb")).unwrap();
    std::fs::create_dir_all(root.join("depth")).unwrap();
    std::fs::copy(data.join("quadrants_16x16.jpg"), root.join("rgb/0.jpg")).unwrap();
    std::fs::copy(data.join("grey_16x16.jpg"), root.join("rgb/1.png")).unwrap();
    for k in 0..2 {
        write_gray16(&root.join(format!("depth/{k}.png")), 16, 16, &[5000; 256]).unwrap();
    }
    std::fs::write(root.join("rgb.txt"), "0.0 rgb/0.jpg\n0.033 rgb/1.png\n").unwrap();
    std::fs::write(root.join("depth.txt"), "0.0 depth/0.png\n0.033 depth/1.png\n").unwrap();
    let calibration = "width 16\nheight 16\nfx 20\nfy 20\ncx 7.5\ncy 7.5\n";
    std::fs::write(root.join("calibration.txt"), calibration).unwrap();
    let seq = TumSequence::open(root, None).unwrap();
    let colour = seq.rgb(0).unwrap();
    let px =
        |img: &[u8], x: usize, y: usize| [img[(y * 16 + x) * 3], img[(y * 16 + x) * 3 + 1], img[(y * 16 + x) * 3 + 2]];
    let near = |a: [u8; 3], b: [u8; 3]| a.iter().zip(b).all(|(&p, q)| p.abs_diff(q) <= 4);
    for (x, y, want) in
        [(0, 0, [200, 30, 30]), (15, 0, [30, 200, 30]), (0, 15, [30, 30, 200]), (15, 15, [128, 128, 128])]
    {
        assert!(near(px(&colour, x, y), want), "({x},{y}): {:?} vs {want:?}", px(&colour, x, y));
    }
    let grey = seq.rgb(1).unwrap();
    assert_eq!(grey.len(), 16 * 16 * 3, "grey is repeated into RGB");
    assert!(near(px(&grey, 0, 0), [200; 3]) && near(px(&grey, 15, 15), [128; 3]), "{:?}", px(&grey, 0, 0));
    // a truncated JPEG names its file
    std::fs::write(root.join("rgb/0.jpg"), &std::fs::read(data.join("quadrants_16x16.jpg")).unwrap()[..40]).unwrap();
    let err = seq.rgb(0).unwrap_err().to_string();
    assert!(err.contains("0.jpg"), "{err}");
}

#[test]
fn the_shared_kitti_frame_reads_as_16_bit_depth() {
    // Real data (CC BY-NC-SA, read from shared/, never copied into the repo).
    let root =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/kitti_dc_2011_09_26_drive_0001_sync_0000000005");
    if !root.exists() {
        eprintln!("skipped: {} not present", root.display());
        return;
    }
    let lidar = root
        .join("data_depth_velodyne/train/2011_09_26_drive_0001_sync/proj_depth/velodyne_raw/image_02/0000000005.png");
    let img = dfinenet_sim::tum::read_png(&lidar).unwrap();
    assert_eq!((img.channels, img.bit_depth), (1, 16));
    let valid: Vec<f64> = img.samples.iter().filter(|v| **v > 0).map(|v| f64::from(*v) / 256.0).collect();
    let fraction = valid.len() as f64 / img.samples.len() as f64;
    assert!((0.02..0.1).contains(&fraction), "KITTI LiDAR density {fraction}");
    assert!(valid.iter().all(|d| (0.5..120.0).contains(d)));
}

#[test]
fn malformed_folders_name_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("freiburg1_bad");
    fake_real_tum(&root);
    // a missing image: the error names the list, the line and the file
    let third = root.join(format!("depth/{:.6}.png", 1305031102.175304 + 2.0 / 30.0 + 0.0121));
    std::fs::remove_file(&third).unwrap();
    let e = TumSequence::open(&root, None).unwrap_err();
    assert!(matches!(e, TumError::Missing { .. }), "{e}");
    assert!(e.to_string().contains("depth.txt:5:") && e.to_string().contains(&third.display().to_string()), "{e}");
    // a malformed line
    fake_real_tum(&root);
    std::fs::write(root.join("depth.txt"), "# depth\n1305031102.18 depth/x.png extra\n").unwrap();
    let e = TumSequence::open(&root, None).unwrap_err();
    assert!(e.to_string().contains("depth.txt:2:"), "{e}");
    // a bad timestamp and a bad ground-truth line
    std::fs::write(root.join("depth.txt"), "abc depth/x.png\n").unwrap();
    assert!(TumSequence::open(&root, None).unwrap_err().to_string().contains("depth.txt:1: 'abc' is not a timestamp"));
    fake_real_tum(&root);
    std::fs::write(root.join("groundtruth.txt"), "# gt\n1.0 0 0 0 0 0 0\n").unwrap();
    assert!(TumSequence::open(&root, None).unwrap_err().to_string().contains("groundtruth.txt:2:"));
    // an unreadable image
    fake_real_tum(&root);
    let first_rgb = std::fs::read_dir(root.join("rgb")).unwrap().next().unwrap().unwrap().path();
    std::fs::write(&first_rgb, b"not a png").unwrap();
    let seq = TumSequence::open(&root, None).unwrap();
    let k = seq.frames.iter().position(|f| f.rgb == first_rgb).unwrap();
    let e = seq.rgb(k).unwrap_err();
    assert!(matches!(e, TumError::Image { .. }) && e.to_string().contains(&first_rgb.display().to_string()), "{e}");
    // an empty folder
    let empty = dir.path().join("freiburg2_empty");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(empty.join("rgb.txt"), "").unwrap();
    std::fs::write(empty.join("depth.txt"), "").unwrap();
    assert!(matches!(TumSequence::open(&empty, None), Err(TumError::NoFrames(_))));
}
