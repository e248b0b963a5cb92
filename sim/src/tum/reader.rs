//! Reading a TUM-layout folder.

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use super::{png_io, TumError};
use crate::camera::Camera;

/// Intrinsics and depth encoding of a sequence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Intrinsics and image size.
    pub camera: Camera,
    /// Depth PNG units per metre (TUM 5000, KITTI 256).
    pub depth_factor: f64,
}

impl Calibration {
    /// The `calibration.txt` text.
    pub fn to_text(&self) -> String {
        let c = &self.camera;
        format!(
            "# DFineNet-RT sequence calibration: pinhole intrinsics in pixels, depth PNG units per metre\n\
             width {}\nheight {}\nfx {}\nfy {}\ncx {}\ncy {}\ndepth_factor {}\n",
            c.width, c.height, c.fx, c.fy, c.cx, c.cy, self.depth_factor
        )
    }

    fn parse(path: &Path, text: &str) -> Result<Self, TumError> {
        let mut v = [None::<f64>; 7];
        const KEYS: [&str; 7] = ["width", "height", "fx", "fy", "cx", "cy", "depth_factor"];
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let err = |message: String| TumError::Parse { path: path.to_path_buf(), line: n + 1, message };
            let mut parts = line.split_whitespace();
            let (Some(key), Some(value), None) = (parts.next(), parts.next(), parts.next()) else {
                return Err(err(format!("expected 'key value', got '{line}'")));
            };
            let slot = KEYS.iter().position(|k| *k == key).ok_or_else(|| err(format!("unknown key '{key}'")))?;
            let x: f64 = value.parse().map_err(|_| err(format!("'{value}' is not a number")))?;
            if !(x.is_finite() && x > 0.0) {
                return Err(err(format!("{key} must be positive, got {value}")));
            }
            v[slot] = Some(x);
        }
        let get = |i: usize| {
            v[i].ok_or_else(|| TumError::Parse {
                path: path.to_path_buf(),
                line: 0,
                message: format!("missing '{}'", KEYS[i]),
            })
        };
        Ok(Self {
            camera: Camera {
                width: get(0)? as u32,
                height: get(1)? as u32,
                fx: get(2)?,
                fy: get(3)?,
                cx: get(4)?,
                cy: get(5)?,
            },
            depth_factor: v[6].unwrap_or(5000.0),
        })
    }
}

/// One RGB–depth pair.
#[derive(Debug, Clone, PartialEq)]
pub struct TumFrame {
    /// RGB timestamp, seconds.
    pub timestamp_s: f64,
    /// RGB image.
    pub rgb: PathBuf,
    /// Depth image.
    pub depth: PathBuf,
    /// `T_world←cam` at the RGB timestamp, when groundtruth.txt covers it.
    pub world_from_cam: Option<Isometry3<f64>>,
}

/// An opened TUM-layout folder.
#[derive(Debug, Clone)]
pub struct TumSequence {
    /// Folder.
    pub root: PathBuf,
    /// Intrinsics and depth encoding.
    pub calibration: Calibration,
    /// Frames in time order.
    pub frames: Vec<TumFrame>,
    /// Sensor folders present (`sparse_<name>` → `name`).
    pub sensors: Vec<String>,
}

/// Parsed lines of a list file: (line number, fields).
fn read_list(path: &Path) -> Result<Vec<(usize, Vec<String>)>, TumError> {
    let text = std::fs::read_to_string(path).map_err(|source| TumError::Io { path: path.to_path_buf(), source })?;
    Ok(text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .map(|(n, l)| (n + 1, l.split_whitespace().map(str::to_owned).collect()))
        .collect())
}

fn parse_time(path: &Path, line: usize, s: &str) -> Result<f64, TumError> {
    s.parse::<f64>().ok().filter(|t| t.is_finite()).ok_or_else(|| TumError::Parse {
        path: path.to_path_buf(),
        line,
        message: format!("'{s}' is not a timestamp"),
    })
}

/// A list line must have exactly `n` fields laid out as `shape`.
fn expect_fields(path: &Path, line: usize, fields: &[String], n: usize, shape: &str) -> Result<(), TumError> {
    if fields.len() == n {
        return Ok(());
    }
    Err(TumError::Parse {
        path: path.to_path_buf(),
        line,
        message: format!("expected '{shape}', got {} fields", fields.len()),
    })
}

/// `timestamp file` lists (rgb.txt, depth.txt).
fn read_timed_files(root: &Path, list: &Path) -> Result<Vec<(f64, PathBuf, usize)>, TumError> {
    let mut out = Vec::new();
    for (line, fields) in read_list(list)? {
        expect_fields(list, line, &fields, 2, "timestamp filename")?;
        out.push((parse_time(list, line, &fields[0])?, root.join(&fields[1]), line));
    }
    Ok(out)
}

/// Greedy nearest-timestamp association, as TUM's associate.py (max difference `max_dt`).
fn associate(a: &[(f64, PathBuf, usize)], b: &[(f64, PathBuf, usize)], max_dt: f64) -> Vec<(usize, usize)> {
    let mut candidates: Vec<(f64, usize, usize)> = Vec::new();
    for (i, (ta, ..)) in a.iter().enumerate() {
        // b is time-sorted in TUM lists; a window search keeps this near-linear
        let start = b.partition_point(|(tb, ..)| *tb < ta - max_dt);
        for (j, (tb, ..)) in b.iter().enumerate().skip(start) {
            if *tb > ta + max_dt {
                break;
            }
            candidates.push(((ta - tb).abs(), i, j));
        }
    }
    candidates.sort_by(|x, y| x.0.total_cmp(&y.0));
    let (mut used_a, mut used_b) = (vec![false; a.len()], vec![false; b.len()]);
    let mut pairs = Vec::new();
    for (_, i, j) in candidates {
        if !used_a[i] && !used_b[j] {
            used_a[i] = true;
            used_b[j] = true;
            pairs.push((i, j));
        }
    }
    pairs.sort_unstable();
    pairs
}

fn read_groundtruth(path: &Path) -> Result<Vec<(f64, Isometry3<f64>)>, TumError> {
    let mut out = Vec::new();
    for (line, f) in read_list(path)? {
        expect_fields(path, line, &f, 8, "timestamp tx ty tz qx qy qz qw")?;
        let mut v = [0.0f64; 8];
        for (slot, s) in v.iter_mut().zip(&f) {
            *slot = s.parse().ok().filter(|x: &f64| x.is_finite()).ok_or_else(|| TumError::Parse {
                path: path.to_path_buf(),
                line,
                message: format!("'{s}' is not a number"),
            })?;
        }
        let q = Quaternion::new(v[7], v[4], v[5], v[6]);
        if (q.norm() - 1.0).abs() > 1e-3 {
            return Err(TumError::Parse {
                path: path.to_path_buf(),
                line,
                message: format!("quaternion norm {} is not 1", q.norm()),
            });
        }
        out.push((
            v[0],
            Isometry3::from_parts(Translation3::new(v[1], v[2], v[3]), UnitQuaternion::from_quaternion(q)),
        ));
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(out)
}

/// The ground-truth pose at `t`: exact match, or interpolated between samples at most
/// 0.1 s apart (TUM's motion capture runs at 100 Hz, the camera at 30 Hz).
fn pose_at(gt: &[(f64, Isometry3<f64>)], t: f64) -> Option<Isometry3<f64>> {
    let k = gt.partition_point(|(tg, _)| *tg < t);
    if let Some((tg, p)) = gt.get(k) {
        if (tg - t).abs() < 1e-6 {
            return Some(*p);
        }
    }
    let ((t0, p0), (t1, p1)) = (gt.get(k.checked_sub(1)?)?, gt.get(k)?);
    if t1 - t0 > 0.1 {
        return None;
    }
    let s = (t - t0) / (t1 - t0);
    let translation = p0.translation.vector.lerp(&p1.translation.vector, s);
    let rotation = p0.rotation.slerp(&p1.rotation, s);
    Some(Isometry3::from_parts(translation.into(), rotation))
}

impl TumSequence {
    /// Opens `root`. Intrinsics come from `calibration.txt`, else from `camera`, else
    /// from a TUM folder name (`freiburg1/2/3`).
    pub fn open(root: impl AsRef<Path>, camera: Option<Camera>) -> Result<Self, TumError> {
        let root = root.as_ref().to_path_buf();
        let calibration_path = root.join("calibration.txt");
        let calibration = if calibration_path.exists() {
            let text = std::fs::read_to_string(&calibration_path)
                .map_err(|source| TumError::Io { path: calibration_path.clone(), source })?;
            Calibration::parse(&calibration_path, &text)?
        } else {
            let name = root.to_string_lossy();
            let camera = camera
                .or_else(|| {
                    ["fr1", "fr2", "fr3"]
                        .iter()
                        .zip(["freiburg1", "freiburg2", "freiburg3"])
                        .find(|(_, n)| name.contains(n))
                        .and_then(|(p, _)| Camera::preset(p))
                })
                .ok_or_else(|| {
                    TumError::Calibration(format!("{}: no calibration.txt and no intrinsics given", root.display()))
                })?;
            Calibration { camera, depth_factor: 5000.0 }
        };

        let associations = root.join("associations.txt");
        // (time, rgb, depth, where each was listed: (list file, line))
        type Listed = (PathBuf, usize);
        let mut pairs: Vec<(f64, PathBuf, PathBuf, Listed, Listed)> = Vec::new();
        if associations.exists() {
            for (line, f) in read_list(&associations)? {
                expect_fields(&associations, line, &f, 4, "t rgb t depth")?;
                parse_time(&associations, line, &f[2])?;
                let at = (associations.clone(), line);
                pairs.push((
                    parse_time(&associations, line, &f[0])?,
                    root.join(&f[1]),
                    root.join(&f[3]),
                    at.clone(),
                    at,
                ));
            }
        } else {
            let (rgb_list, depth_list) = (root.join("rgb.txt"), root.join("depth.txt"));
            let rgb = read_timed_files(&root, &rgb_list)?;
            let depth = read_timed_files(&root, &depth_list)?;
            for (i, j) in associate(&rgb, &depth, 0.02) {
                pairs.push((
                    rgb[i].0,
                    rgb[i].1.clone(),
                    depth[j].1.clone(),
                    (rgb_list.clone(), rgb[i].2),
                    (depth_list.clone(), depth[j].2),
                ));
            }
        }
        for (_, rgb, depth, rgb_at, depth_at) in &pairs {
            for (f, (list, line)) in [(rgb, rgb_at), (depth, depth_at)] {
                if !f.exists() {
                    return Err(TumError::Missing { list: list.clone(), line: *line, missing: f.clone() });
                }
            }
        }
        if pairs.is_empty() {
            return Err(TumError::NoFrames(root));
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let gt_path = root.join("groundtruth.txt");
        let gt = if gt_path.exists() { read_groundtruth(&gt_path)? } else { Vec::new() };
        let frames = pairs
            .into_iter()
            .map(|(t, rgb, depth, ..)| TumFrame { timestamp_s: t, rgb, depth, world_from_cam: pose_at(&gt, t) })
            .collect();
        let mut sensors: Vec<String> = std::fs::read_dir(&root)
            .map_err(|source| TumError::Io { path: root.clone(), source })?
            .filter_map(|e| e.ok())
            .filter(|e| e.path().is_dir())
            .filter_map(|e| e.file_name().to_str().and_then(|n| n.strip_prefix("sparse_")).map(str::to_owned))
            .collect();
        sensors.sort();
        Ok(Self { root, calibration, frames, sensors })
    }

    /// RGB8 of frame `k` (checked against the calibration's size): 8-bit RGB or grey, PNG or
    /// JPEG; grey is repeated into the three channels.
    pub fn rgb(&self, k: usize) -> Result<Vec<u8>, TumError> {
        let path = &self.frames[k].rgb;
        let img = png_io::read(path)?;
        self.check_size(path, &img)?;
        if !matches!(img.channels, 1 | 3) || img.bit_depth != 8 {
            return Err(TumError::Image {
                path: path.clone(),
                message: format!(
                    "expected 8-bit RGB or grey, got {} channel(s) at {} bits",
                    img.channels, img.bit_depth
                ),
            });
        }
        let repeat = 4 - img.channels; // 1 → 3 copies, 3 → 1
        Ok(img.samples.iter().flat_map(|&v| std::iter::repeat_n(v as u8, repeat)).collect())
    }

    /// Ground-truth depth of frame `k`, metres (0 = missing).
    pub fn depth(&self, k: usize) -> Result<Vec<f32>, TumError> {
        self.depth_png(&self.frames[k].depth.clone())
    }

    /// Sensor input `sensor` (a `sparse_<sensor>` folder) of frame `k`, metres.
    pub fn sensor_depth(&self, k: usize, sensor: &str) -> Result<Vec<f32>, TumError> {
        let name = self.frames[k].depth.file_name().map(PathBuf::from).unwrap_or_default();
        self.depth_png(&self.root.join(format!("sparse_{sensor}")).join(name))
    }

    fn depth_png(&self, path: &Path) -> Result<Vec<f32>, TumError> {
        let c = &self.calibration.camera;
        read_depth(path, (c.width, c.height), self.calibration.depth_factor)
    }

    fn check_size(&self, path: &Path, img: &png_io::Image) -> Result<(), TumError> {
        let c = &self.calibration.camera;
        check_size(path, img, (c.width, c.height))
    }
}

/// A 16-bit depth PNG of `size` (width, height) in metres, `factor` units per metre
/// (0 = missing): the sequence's depth maps and sensor folders, and predictions written in
/// the same encoding (`dfinenet run`).
pub fn read_depth(path: &Path, size: (u32, u32), factor: f64) -> Result<Vec<f32>, TumError> {
    let img = png_io::read(path)?;
    check_size(path, &img, size)?;
    if img.channels != 1 || img.bit_depth != 16 {
        return Err(TumError::Image {
            path: path.to_path_buf(),
            message: format!("expected 16-bit depth, got {} channel(s) at {} bits", img.channels, img.bit_depth),
        });
    }
    Ok(img.samples.iter().map(|&v| (f64::from(v) / factor) as f32).collect())
}

fn check_size(path: &Path, img: &png_io::Image, (width, height): (u32, u32)) -> Result<(), TumError> {
    if (img.width, img.height) != (width, height) {
        return Err(TumError::Image {
            path: path.to_path_buf(),
            message: format!("is {}×{}, the sequence is {}×{}", img.width, img.height, width, height),
        });
    }
    Ok(())
}
