//! The depth term of the direct alignment (docs/design.md §3, "Pose refinement"): the current
//! frame's own depth samples, moved into the previous camera by the estimate, against the
//! previous frame's dense depth where they land — the geometric half of RGB-D odometry (Kerl
//! et al. 2013), which holds the translation where the image has little texture and which
//! does not depend on the colour camera seeing what the depth sensor saw.
//!
//! - **Residual**: `(D_prev(π(Y)) − Y_z) / z` for a sample of depth `z` back-projected to `X`
//!   in the current camera and `Y = T_prev←cur · X`: relative, so a far sample's larger error
//!   weighs like a near one's smaller error. Huber weights on it.
//! - **Weight against the image**: each term's normal equations are divided by its own
//!   residual variance at the current estimate, so noisy samples (the paper protocol's
//!   σ = 0.5·D) weigh almost nothing and accurate ones (LiDAR, ToF, a clean 7 %) hold the fit.
//!   A frame where fewer than [`MIN_INLIER_SHARE`] of the samples fit within [`HUBER`]
//!   after the coarsest level's fit runs without the term: it would cost time and add nothing.
//! - **Bounded**: at most [`MAX_POINTS`] samples, taken at a fixed stride, so a dense depth
//!   map costs what a sparse one does.
//!
//! The samples are the frame's own, at the sensor's resolution; the previous depth they are
//! fitted to is the image term's at the coarse levels and, at the finest, the second level's
//! (the finest level's is that median taken up by nearest neighbour, in steps). Every buffer
//! is made once.

use nalgebra::Isometry3;

use super::{LaneSums, Normal, LANES, MIN_DEPTH_M};
use crate::cpu::avx2_available;
use crate::frame::{is_valid_metres, DepthPixels, Intrinsics, SparseDepth};

/// Huber threshold of the relative depth residual: 1 % of the sample's depth. On the
/// training sequences (`DFN_POSE_CORRUPT=clean scripts/pose-training-eval.sh`, [`WEIGHT`] 1)
/// 2 % was worse on five of six (7-Scenes train 5.01 → 5.04 mm, hand-held room 1.27 → 1.38).
pub(super) const HUBER: f32 = 0.01;
/// The term is dropped for the frame when fewer of its samples than this share fit within
/// [`HUBER`] after the coarsest level's fit. On the training sequences it ran on every frame
/// with clean 7 % input and on none under the paper protocol (σ = 0.5·D puts about 2 % of
/// the samples within 1 %), where the poses are the same as without the term.
pub(super) const MIN_INLIER_SHARE: f32 = 0.3;
/// Fewer samples than this landing on depth: the term is not used.
pub(super) const MIN_POINTS: usize = 32;
/// The depth term's information relative to the image's (both as the inverse of their
/// residual variance, which counts every pixel and sample as independent: they are not, and
/// not alike). Chosen on the training sequences with clean 7 % input (the script above;
/// translation RPE per frame, mm), with 6144 samples: 1 gave 7-Scenes train 5.01, the
/// simulated street 2.05 (path scale 0.88), the rooms and corridors 0.36–1.40; 4 gave 4.82
/// and 1.52 but 0.49–1.89 on the others; 2 gave 4.93, 1.74 (0.93) and 0.37–1.53. Without the
/// term: 5.12, 2.76 (0.81), 0.59–1.58. With [`MAX_POINTS`] halved, 2 gives 5.00, 2.01 (0.89)
/// and 0.37–1.42.
pub(super) const WEIGHT: f64 = 2.0;
/// At most this many samples (a stride over them when there are more): half the term's
/// work of 6144 for the small loss above (its cost: docs/latency.md, "The depth term").
pub(super) const MAX_POINTS: usize = 3072;
/// A landing pixel whose four depth neighbours differ by more than this share of the nearest
/// sits on a depth edge: its gradient says nothing about the surface, so it weighs 0.
const MAX_CORNER_SPREAD: f32 = 0.1;
/// Samples landing this close to the border of the previous depth are not used (its median's
/// radius).
const BORDER_PX: usize = super::DEPTH_MEDIAN_RADIUS;
/// The residual floor of the variance (relative depth², the image's is 1e-6 in grey units):
/// samples that fit better than 0.2 % cannot make the term infinitely sure.
const MIN_VARIANCE: f64 = 4e-6;

/// The current frame's samples, back-projected from their own pixels (a reduction to a
/// coarser grid would move each to its block's centre: on a sloped surface, an error in
/// depth the term would fit).
#[derive(Debug)]
pub(super) struct Samples {
    /// Points in the current camera (m) and 1 / their depth.
    points: Vec<[f32; 3]>,
    inverse_depth: Vec<f32>,
    used: usize,
}

impl Samples {
    pub(super) fn new() -> Self {
        Self { points: vec![[0.0; 3]; MAX_POINTS], inverse_depth: vec![0.0; MAX_POINTS], used: 0 }
    }

    /// How many samples are held.
    pub(super) fn used(&self) -> usize {
        self.used
    }

    pub(super) fn clear(&mut self) {
        self.used = 0;
    }

    /// The valid samples of `depth` (intrinsics `k` at its own size), of which there are
    /// about `valid` (the engine's census of the frame), every `stride`-th so that at most
    /// [`MAX_POINTS`] remain, in raster order (with too low a count, the first rows' only).
    pub(super) fn set(&mut self, depth: &SparseDepth<'_>, k: &Intrinsics, valid: usize) {
        let stride = valid.div_ceil(MAX_POINTS).max(1);
        let (fx, fy) = (1.0 / k.fx_px as f32, 1.0 / k.fy_px as f32);
        let (cx, cy) = (k.cx_px as f32, k.cy_px as f32);
        let (mut used, mut seen) = (0, 0usize);
        for y in 0..depth.height as usize {
            let ry = (y as f32 - cy) * fy;
            let (points, inverse) = (&mut self.points, &mut self.inverse_depth);
            depth_row(depth, y, |x, z| {
                seen += 1;
                if (seen - 1) % stride != 0 {
                    return;
                }
                if let (Some(p), Some(i)) = (points.get_mut(used), inverse.get_mut(used)) {
                    *p = [(x as f32 - cx) * fx * z, ry * z, z];
                    *i = 1.0 / z;
                    used += 1;
                }
            });
        }
        self.used = used;
    }
}

/// Calls `each(x, z)` for the valid samples of row `y` (farther than [`MIN_DEPTH_M`]; none
/// where the row is not in the plane).
fn depth_row(depth: &SparseDepth<'_>, y: usize, mut each: impl FnMut(usize, f32)) -> Option<()> {
    let (w, start) = (depth.width as usize, y * depth.stride_px);
    let mut visit = |x: usize, z: f32| {
        if z > MIN_DEPTH_M && is_valid_metres(z) {
            each(x, z);
        }
    };
    match depth.pixels {
        DepthPixels::U16 { data, scale } => {
            let inverse = 1.0 / scale;
            for (x, &raw) in data.get(start..start + w)?.iter().enumerate() {
                if raw != 0 {
                    visit(x, f32::from(raw) * inverse);
                }
            }
        }
        DepthPixels::F32Metres { data } => {
            for (x, &z) in data.get(start..start + w)?.iter().enumerate() {
                visit(x, z);
            }
        }
    }
    Some(())
}

/// The previous frame's depth a level of the term fits to (m, 0 = none), its size and the
/// intrinsics at that size.
pub(super) struct Reference<'a> {
    pub(super) depth: &'a [f32],
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) k: [f32; 4],
}

/// The term's equations at `cur_from_prev`: the samples against `reference`. `warped` counts the samples that landed
/// on valid depth, `inliers` those within [`HUBER`]. Signs: the step δ of the image's
/// equations moves a point of the previous camera by `Y + ω×Y + v`; this term's residual
/// grows by `J·δ`, so its `g` is `−Σ w·J·r` and both solve `(H_img + H_depth) δ = g_img + g_depth`.
pub(super) fn accumulate(
    samples: &Samples,
    at: &Reference<'_>,
    cur_from_prev: &Isometry3<f64>,
    normal: bool,
) -> Normal {
    #[cfg(target_arch = "x86_64")]
    if avx2_available() {
        // SAFETY: only where the CPU reports AVX2 (`avx2_available`).
        return unsafe { accumulate_avx2(samples, at, cur_from_prev, normal) };
    }
    accumulate_lanes(samples, at, cur_from_prev, normal)
}

/// [`accumulate_lanes`] compiled for AVX2 (no FMA: the SSE2 build's values).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn accumulate_avx2(
    samples: &Samples,
    at: &Reference<'_>,
    cur_from_prev: &Isometry3<f64>,
    normal: bool,
) -> Normal {
    accumulate_lanes(samples, at, cur_from_prev, normal)
}

/// Eight samples at a time with no branch per sample, as the image's warp (its module doc).
#[inline(always)]
#[allow(clippy::indexing_slicing)] // lane indices run over 0..LANES of [_; LANES] arrays; corner indices are clamped into `reference`
fn accumulate_lanes(samples: &Samples, at: &Reference<'_>, cur_from_prev: &Isometry3<f64>, normal: bool) -> Normal {
    let (reference, w, h) = (at.depth, at.width, at.height);
    let [fx, fy, cx, cy] = at.k;
    let prev_from_cur = cur_from_prev.inverse();
    let r = prev_from_cur.rotation.to_rotation_matrix().matrix().map(|v| v as f32);
    let t = prev_from_cur.translation.vector.map(|v| v as f32);
    let mut out = Normal::default();
    if w < 2 || h < 2 || reference.len() < w * h {
        return out;
    }
    let last = w * h - 1;
    // the previous depth's median reaches fewer neighbours near the border (a plain mean of
    // them lies off the surface on a slope): no landing there
    let margin = BORDER_PX as f32;
    let (u_end, v_end) = ((w - 1) as f32 - margin, (h - 1) as f32 - margin);
    let n = samples.used.min(samples.points.len()).min(samples.inverse_depth.len());
    let blocks = samples.points[..n].chunks(LANES).zip(samples.inverse_depth[..n].chunks(LANES));
    let mut sums = LaneSums::ZERO;
    let (mut warped, mut inliers) = (0usize, 0usize);
    for (points, inverse_depth) in blocks {
        let mut x = [[0.0f32; LANES]; 3];
        let mut s = [0.0f32; LANES];
        for (l, (p, inv)) in points.iter().zip(inverse_depth).enumerate() {
            for (c, v) in p.iter().enumerate() {
                x[c][l] = *v;
            }
            s[l] = *inv;
        }
        // into the previous camera, projected; `inside` is 1 where it lands inside
        let mut y = [[0.0f32; LANES]; 3];
        let mut u = [0.0f32; LANES];
        let mut v = [0.0f32; LANES];
        let mut inside = [0.0f32; LANES];
        for l in 0..LANES {
            y[0][l] = r.m11 * x[0][l] + r.m12 * x[1][l] + r.m13 * x[2][l] + t.x;
            y[1][l] = r.m21 * x[0][l] + r.m22 * x[1][l] + r.m23 * x[2][l] + t.y;
            y[2][l] = r.m31 * x[0][l] + r.m32 * x[1][l] + r.m33 * x[2][l] + t.z;
            let inv_z = 1.0 / y[2][l].max(MIN_DEPTH_M);
            let (ul, vl) = (fx * y[0][l] * inv_z + cx, fy * y[1][l] * inv_z + cy);
            let ok = s[l] > 0.0 && y[2][l] >= MIN_DEPTH_M && ul >= margin && vl >= margin && ul < u_end && vl < v_end;
            inside[l] = if ok { 1.0 } else { 0.0 };
            u[l] = if ok { ul } else { 0.0 };
            v[l] = if ok { vl } else { 0.0 };
        }
        // the previous depth there, bilinear, and its gradient; a corner without depth or a
        // depth edge under the four corners weighs 0
        let mut res = [0.0f32; LANES];
        let mut grad = [[0.0f32; LANES]; 3];
        for l in 0..LANES {
            let (x0, y0) = (u[l] as usize, v[l] as usize);
            let i = y0 * w + x0;
            let at = |j: usize| reference[j.min(last)];
            let (a, b, c, d) = (at(i), at(i + 1), at(i + w), at(i + w + 1));
            let (lo, hi) = (a.min(b).min(c.min(d)), a.max(b).max(c.max(d)));
            let usable = lo > MIN_DEPTH_M && hi - lo <= MAX_CORNER_SPREAD * lo;
            inside[l] = if usable { inside[l] } else { 0.0 };
            let (fu, fv) = (u[l] - x0 as f32, v[l] - y0 as f32);
            let top = a + (b - a) * fu;
            let bottom = c + (d - c) * fu;
            let depth = top + (bottom - top) * fv;
            let du = (b - a) + ((d - c) - (b - a)) * fv;
            let dv = bottom - top;
            let inv_z = 1.0 / y[2][l].max(MIN_DEPTH_M);
            // ∂(D(π(Y)) − Y_z)/∂Y, relative (× s)
            let gx = du * fx * inv_z;
            let gy = dv * fy * inv_z;
            let gz = -(gx * y[0][l] + gy * y[1][l]) * inv_z - 1.0;
            grad[0][l] = gx * s[l];
            grad[1][l] = gy * s[l];
            grad[2][l] = gz * s[l];
            res[l] = (depth - y[2][l]) * s[l];
        }
        let mut weight = [0.0f32; LANES];
        for l in 0..LANES {
            let abs = res[l].abs();
            let quadratic = abs <= HUBER;
            let cost = if quadratic { 0.5 * res[l] * res[l] } else { HUBER * (abs - 0.5 * HUBER) };
            sums.cost[l] += cost * inside[l];
            weight[l] = inside[l] * if quadratic { 1.0 } else { HUBER / abs.max(HUBER) };
            inliers += usize::from(inside[l] > 0.0 && quadratic);
            warped += usize::from(inside[l] > 0.0);
        }
        if normal {
            // J = [g, Y × g]
            let mut jac = [[0.0f32; LANES]; 6];
            for l in 0..LANES {
                let (g0, g1, g2) = (grad[0][l], grad[1][l], grad[2][l]);
                let (y0, y1, y2) = (y[0][l], y[1][l], y[2][l]);
                jac[0][l] = g0;
                jac[1][l] = g1;
                jac[2][l] = g2;
                jac[3][l] = y1 * g2 - y2 * g1;
                jac[4][l] = y2 * g0 - y0 * g2;
                jac[5][l] = y0 * g1 - y1 * g0;
            }
            // g = −Σ w·J·r: the block's sums taken with the residual's sign turned
            sums.add_block(&jac, &weight, &res.map(|r| -r));
        }
        sums.end_block(&mut out);
    }
    sums.finish(out, warped, inliers, normal)
}

/// Residual variance of a fit from its mean Huber cost, floored ([`MIN_VARIANCE`]).
pub(super) fn residual_variance(n: &Normal) -> f64 {
    (2.0 * n.cost / n.warped.max(1) as f64).max(MIN_VARIANCE)
}
