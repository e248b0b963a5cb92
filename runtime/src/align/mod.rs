//! Direct image alignment (docs/design.md §3, "Pose refinement"): the previous frame, with
//! the dense depth the engine computed for it, is warped onto the current image and the
//! relative pose is refined by Gauss–Newton on the photometric error, coarse to fine, as
//! dense visual odometry does (DVO, Kerl et al. 2013).
//!
//! - **Inverse compositional**: the Jacobian of every reference pixel (previous image) is
//!   computed once per level; each iteration only warps, samples and accumulates the 6×6
//!   normal equations. Huber weights on the residual; a fixed number of iterations per level
//!   (early exit only on a negligible step), so the cost per frame is bounded.
//! - **Start**: the candidate with the lowest photometric cost after its own fit on the
//!   coarsest level, among the pose graph's estimate, the constant-velocity prior (the last
//!   motion at the same velocity), no motion and a rotation alone fitted from no motion (a
//!   fast turn).
//! - **Motion prior**: with a constant-velocity prior, its departure from the estimate is a
//!   term of the cost (Kerl et al. 2013), weighed against the photometric term by the
//!   residual variance, so what the image cannot fix comes from the last motion.
//! - **Depth term** (`depth_term.rs`): where the current frame's own depth samples fit the
//!   coarse answer, they join the finer levels, compared with the previous frame's depth
//!   where they land; each term's equations are weighed by its residual variance.
//! - **Answer**: the refined pose, unless it warps too few pixels or ends with a higher cost
//!   (the prior's and the depth term's included) than its start on the finest level; then
//!   the start is kept. Either way a quality figure (cost, inlier share, warped share,
//!   iterations, depth samples fitted) comes with it.
//!
//! Everything runs at the depth graph's input resolution and three halvings of it, on the
//! grey of the RGB the depth graph already got. Every buffer is made once at engine build; a
//! frame allocates nothing.

use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::cpu::avx2_available;
use crate::frame::{is_valid_metres, Intrinsics, SparseDepth};

mod depth_term;

/// Pyramid levels: the depth input resolution and three halvings (320×240 → … → 40×30). The
/// finest level is twice the pose graph's input: at 160×120 the rotation came out 4× worse
/// on a simulated hand-held room (0.117° against 0.029° per frame, 150 frames of a training
/// sequence; TUM fr1_xyz and 7-Scenes unchanged within 0.005°).
pub const LEVELS: usize = 4;
/// Gauss–Newton iterations per level, finest first (the loop runs coarsest first).
pub const ITERATIONS: [u32; LEVELS] = [4, 10, 6, 4];
/// The finest level takes every other pixel as a reference pixel, in a checkerboard, and
/// still warps them into its full image (its depth is the second level's median anyway): half
/// the finest level's cost. Measured on training sequences (100 frames each, simulated
/// hand-held rooms and corridor): within 0.1 mm and 0.001° per frame of all pixels; one pixel
/// per 2×2 block (a regular grid) instead was up to 2.4× worse in rotation (corridor 0.007° →
/// 0.017°) and 2.3× in translation on the simulated test room.
const FINEST_CHECKERBOARD: bool = true;
/// Huber threshold of the cost and its weights, in normalised intensity ((x/255 − 0.5)/0.5,
/// so 2 units span black to white): about 2.5 grey levels, nearly an absolute-value cost.
/// Chosen on the training sequences (`scripts/pose-training-eval.sh`: paper protocol, with
/// the motion prior) for the lowest worst ratio to identity's translation error: 0.08 (10
/// grey levels) gave 5.35 mm on 7-Scenes train and 5.23 on the simulated street (0.72 of
/// identity's), 0.04 gave 5.27 and 3.92, 0.02 gives 5.19 and 2.78 (0.64 and 0.38); the
/// simulated rooms and corridors, far below every target, lose a little (hand-held corridor
/// 0.49 → 0.82 mm).
pub const HUBER: f32 = 0.02;
/// A warped pixel is an inlier (for [`MIN_INLIER_SHARE`]) when its residual is within this:
/// about 10 grey levels.
pub const INLIER_RESIDUAL: f32 = 0.08;
/// Reference pixels with a smaller intensity gradient (per pixel) carry no information on
/// the motion and are skipped.
const MIN_GRADIENT: f32 = 0.01;
/// Radius of the median over the previous frame's depth at the second level (160×120), a row
/// pass then a column pass (see `DirectAligner::prepare_depth`): 3 = 7 pixels. Paper-protocol
/// fr1_xyz, 300 frames, path scale: none 0.63, 5×5 0.95, 7 + 7 0.97, 11 + 11 1.01 — but the
/// wider the median, the more it blurs depth edges and the rotation gets worse.
const DEPTH_MEDIAN_RADIUS: usize = 3;
/// Points closer than this (m) after the warp are not projected.
const MIN_DEPTH_M: f32 = 0.05;
/// The refined pose is kept only if at least this share of the reference pixels warps
/// inside the current image.
pub const MIN_WARPED_SHARE: f32 = 0.3;
/// … and at least this share of the warped pixels ends within [`INLIER_RESIDUAL`]: an image
/// unrelated to the previous one (a dropped stretch of frames, a camera switch) can still
/// lower the cost by a spurious fit, but leaves few residuals small (a random image: under
/// 0.25, the unit test). Real consecutive frames: median 0.84, 5th percentile 0.43, lowest
/// 0.28 over 300 frames of TUM fr1_xyz (hand-held, motion blur).
pub const MIN_INLIER_SHARE: f32 = 0.25;
/// How far (1 σ) one frame's motion departs from the last one's, for the motion prior,
/// against the photometric term's information (its normal equations over the residual
/// variance, which counts every pixel as independent: neighbours are not, so the figures are
/// smaller than a true motion's change). Chosen on training sequences (paper protocol, four
/// simulated 120-frame runs, a simulated street and 300 frames of 7-Scenes train; with
/// the Huber threshold at 0.08 then, before [`HUBER`] was chosen with the prior in): 0.5 mm
/// lowered the translation error on every one against no prior (7-Scenes 5.58 → 5.35 mm,
/// aerial room 2.67 → 2.40); 0.2 mm lowered 7-Scenes further (4.77) but doubled the
/// translation error of the aerial room and shortened the street's path to 0.68 of its
/// length. The rotation's σ changed nothing between 1 and 3 mrad; 0.1 mrad tripled the
/// hand-held corridor's rotation error.
const PRIOR_SIGMA_TRANSLATION_M: f64 = 0.0005;
const PRIOR_SIGMA_ROTATION_RAD: f64 = 0.002;
/// Gauss–Newton iterations of the rotation-only start on the coarsest level.
const ROTATION_START_ITERATIONS: u32 = 8;
/// A Gauss–Newton step smaller than this (translation m + rotation rad) ends a level early.
const NEGLIGIBLE_STEP: f64 = 1e-6;

/// Which estimate the refinement started from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum AlignStart {
    /// Not run (no previous frame, refinement off).
    #[default]
    None = dfinenet_abi::DFN_REFINE_START_NONE as u8,
    /// The pose graph's estimate.
    Network = dfinenet_abi::DFN_REFINE_START_NETWORK as u8,
    /// The constant-velocity prior: the previous frame's motion at the same velocity.
    ConstantVelocity = dfinenet_abi::DFN_REFINE_START_CONSTANT_VELOCITY as u8,
    /// No motion.
    Identity = dfinenet_abi::DFN_REFINE_START_IDENTITY as u8,
    /// A rotation fitted from no motion on the coarsest level (a fast turn).
    Rotation = dfinenet_abi::DFN_REFINE_START_ROTATION as u8,
}

/// How the refinement of one frame went.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AlignQuality {
    /// Which candidate it started from.
    pub start: AlignStart,
    /// Whether the refined pose was kept (else the start is the answer).
    pub refined: bool,
    /// Gauss–Newton iterations run, all levels.
    pub iterations: u32,
    /// Mean Huber cost per warped pixel on the finest level at the answer (0 when no pixel
    /// warped: see `warped_share`).
    pub cost: f32,
    /// Share of warped pixels whose residual is within [`INLIER_RESIDUAL`] (about 10 grey levels).
    pub inlier_share: f32,
    /// Share of reference pixels that warped inside the current image.
    pub warped_share: f32,
    /// Depth samples of the current frame that the depth term fitted on the finest level
    /// (0: the term was not used — too few samples, or too noisy to help).
    pub depth_samples: u32,
}

/// One level's images, depth and the reference pixels' precomputed terms.
#[derive(Debug)]
struct Level {
    width: usize,
    height: usize,
    current: Vec<f32>,
    previous: Vec<f32>,
    /// Depth of the reference pixels (m, 0 = none): the previous frame's depth, median-filtered
    /// at the second level and taken back up to the finest, valid means of it below.
    depth: Vec<f32>,
    /// Reference pixels: point in the previous camera (m), intensity, Jacobian row.
    points: Vec<[f32; 3]>,
    intensity: Vec<f32>,
    jacobian: Vec<[f32; 6]>,
    used: usize,
}

impl Level {
    fn new(width: usize, height: usize) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            current: vec![0.0; n],
            previous: vec![0.0; n],
            depth: vec![0.0; n],
            points: vec![[0.0; 3]; n],
            intensity: vec![0.0; n],
            jacobian: vec![[0.0; 6]; n],
            used: 0,
        }
    }
}

/// Per-iteration sums.
#[derive(Debug, Default)]
struct Normal {
    h: Matrix6<f64>,
    g: Vector6<f64>,
    cost: f64,
    warped: usize,
    inliers: usize,
}

/// The aligner: pyramids of the previous and current frame, fixed size.
#[derive(Debug)]
pub struct DirectAligner {
    levels: Vec<Level>,
    /// Depth of the current frame (m, 0 = none, finest level), for the next frame, and of the
    /// previous one as the engine gave it.
    current_depth: Vec<f32>,
    previous_depth: Vec<f32>,
    /// The row pass of the depth median.
    median_scratch: Vec<f32>,
    /// The current frame's depth samples, for the depth term.
    samples: depth_term::Samples,
    has_previous: bool,
}

impl DirectAligner {
    /// Buffers for images of `width`×`height` (the depth graph's input) and its halvings.
    pub fn new(width: usize, height: usize) -> Self {
        let levels: Vec<Level> = (0..LEVELS).map(|l| Level::new((width >> l).max(1), (height >> l).max(1))).collect();
        let n = levels.first().map_or(0, |l| l.width * l.height);
        Self {
            levels,
            current_depth: vec![0.0; n],
            previous_depth: vec![0.0; n],
            median_scratch: vec![0.0; n],
            samples: depth_term::Samples::new(),
            has_previous: false,
        }
    }

    /// Forgets the previous frame.
    pub fn forget_previous(&mut self) {
        self.has_previous = false;
    }

    /// Whether a previous frame (image and depth) is held.
    pub fn has_previous(&self) -> bool {
        self.has_previous
    }

    /// The current frame's grey pyramid from its normalised CHW RGB at the finest level's size
    /// ([`Self::set_current_grey`] then [`Self::finish_current_pyramid`]).
    pub fn set_current_image(&mut self, chw: &[f32]) {
        self.set_current_grey(chw);
        self.finish_current_pyramid();
    }

    /// The finest level of the current frame's grey from its normalised CHW RGB at that
    /// level's size: the depth graph's RGB input, read by the engine while it fills it.
    pub fn set_current_grey(&mut self, chw: &[f32]) {
        let Some(first) = self.levels.first_mut() else { return };
        let n = first.width * first.height;
        let (r, gb) = chw.split_at(n.min(chw.len()));
        let (g, b) = gb.split_at(n.min(gb.len()));
        for (((dst, r), g), b) in first.current.iter_mut().zip(r).zip(g).zip(b) {
            *dst = (r + g + b) * (1.0 / 3.0);
        }
    }

    /// The coarser levels of the current frame's grey, 2×2 means of the finest (beside the
    /// depth graph: that is when this core is free).
    pub fn finish_current_pyramid(&mut self) {
        for l in 1..self.levels.len() {
            let (finer, coarser) = self.levels.split_at_mut(l);
            let (Some(f), Some(c)) = (finer.last(), coarser.first_mut()) else { continue };
            crate::preprocess::resample_plane(&f.current, f.width, f.height, &mut c.current, c.width, c.height);
        }
    }

    /// The current frame's depth (m, at `width`×`height`, any size), kept for the next frame
    /// at the finest level's size. Its pyramid is built when it is the previous frame's, in
    /// [`Self::align`], which runs beside the depth graph, not after it.
    pub fn set_current_depth(&mut self, depth: &[f32], width: usize, height: usize) {
        let Some(first) = self.levels.first() else { return };
        crate::preprocess::resample_plane(depth, width, height, &mut self.current_depth, first.width, first.height);
    }

    /// The current frame's depth samples for the depth term, with `k` the intrinsics at
    /// their own resolution (any) and `valid` how many valid samples it has (the engine
    /// counts them when it admits the frame; it sets the stride over them). Until this is
    /// called for a frame, the alignment runs on the image alone.
    pub fn set_current_samples(&mut self, depth: &SparseDepth<'_>, k: &Intrinsics, valid: usize) {
        self.samples.set(depth, k, valid);
    }

    /// What the depth term fits at level `l` (`k`: the finest level's intrinsics): the
    /// samples against the previous depth of that level, or of the second at the finest.
    fn depth_fit(&self, l: usize, k: &Intrinsics) -> Option<DepthFit<'_>> {
        if self.samples.used() < depth_term::MIN_POINTS {
            return None;
        }
        let r = l.max(1).min(self.levels.len().saturating_sub(1));
        let level = self.levels.get(r)?;
        let reference = depth_term::Reference {
            depth: &level.depth,
            width: level.width,
            height: level.height,
            k: level_intrinsics(k, r),
        };
        Some(DepthFit { samples: &self.samples, reference })
    }

    /// The reference depth of every level from the previous frame's depth: a median at the
    /// second level, because a depth net fed noisy samples leaves outliers in its depth, and
    /// an outlier too near has a large inverse depth, so its Jacobian dominates the normal
    /// equations and biases the translation short (docs/design.md §3, "Pose refinement").
    /// The second level takes the mean of the valid depths under each pixel before the median
    /// (the engine's own sparse-depth reduction, so a missing depth is never averaged in as a
    /// zero), the finest level the median of its 2×2 block, the coarser ones valid means again.
    fn prepare_depth(&mut self) {
        let [first, second, ..] = self.levels.as_mut_slice() else { return };
        // the median at the second level (a quarter of the pixels: at the finest one it cost
        // more than the depth graph), then back up to the finest by nearest neighbour
        let plane = SparseDepth::packed_f32(&self.previous_depth, first.width as u32, first.height as u32);
        let (w, h) = (second.width, second.height);
        let scratch = self.median_scratch.get_mut(..w * h).unwrap_or(&mut []);
        crate::preprocess::sparse_depth_to_input(&plane, w, h, 1.0, &mut second.depth);
        let all_dense = median_rows(&second.depth, scratch, w, h);
        median_columns(scratch, &mut second.depth, w, h, all_dense);
        let fw = first.width;
        for (y, (row, raw)) in first.depth.chunks_exact_mut(fw).zip(self.previous_depth.chunks_exact(fw)).enumerate() {
            let start = (y / 2).min(h.saturating_sub(1)) * w;
            let coarse = second.depth.get(start..start + w).unwrap_or(&[]);
            // two finest pixels per coarse one; a last odd column takes the last coarse pixel
            let pairs = row.chunks_exact_mut(2).zip(raw.chunks_exact(2));
            for ((out, z), m) in pairs.zip(coarse) {
                if let ([o0, o1], [z0, z1]) = (out, z) {
                    *o0 = if is_valid_metres(*z0) { *m } else { 0.0 };
                    *o1 = if is_valid_metres(*z1) { *m } else { 0.0 };
                }
            }
            if fw % 2 == 1 {
                if let (Some(o), Some(z)) = (row.last_mut(), raw.last()) {
                    *o = if is_valid_metres(*z) { coarse.last().copied().unwrap_or(0.0) } else { 0.0 };
                }
            }
        }
        for l in 2..self.levels.len() {
            let (finer, coarser) = self.levels.split_at_mut(l);
            let (Some(f), Some(c)) = (finer.last(), coarser.first_mut()) else { continue };
            let plane = SparseDepth::packed_f32(&f.depth, f.width as u32, f.height as u32);
            crate::preprocess::sparse_depth_to_input(&plane, c.width, c.height, 1.0, &mut c.depth);
        }
    }

    /// The current frame becomes the previous one (after [`Self::set_current_image`] and
    /// [`Self::set_current_depth`]).
    pub fn commit(&mut self) {
        for level in &mut self.levels {
            std::mem::swap(&mut level.current, &mut level.previous);
        }
        self.samples.clear();
        std::mem::swap(&mut self.current_depth, &mut self.previous_depth);
        self.has_previous = true;
    }

    /// Refines `T_prev←cur`, starting from the candidate of lowest coarse cost, with
    /// `k` the intrinsics at the finest level. Needs a previous frame and the current image.
    pub fn align(
        &mut self,
        k: &Intrinsics,
        network: &Isometry3<f64>,
        constant_velocity: Option<&Isometry3<f64>>,
    ) -> (Isometry3<f64>, AlignQuality) {
        let mut quality = AlignQuality::default();
        if !self.has_previous {
            return (*network, quality);
        }
        self.prepare_depth();
        for (l, level) in self.levels.iter_mut().enumerate() {
            prepare_reference(level, &level_intrinsics(k, l), l == 0 && FINEST_CHECKERBOARD);
        }
        let coarsest = LEVELS - 1;
        let prior = constant_velocity.map(|p| MotionPrior::new(p.inverse()));
        // every candidate is refined on the coarsest level (a few hundred pixels) and the one
        // that ends lowest goes on: a start that fits worse before the fit can fit better after
        let mut best = (AlignStart::Network, network.inverse(), network.inverse(), f64::INFINITY);
        if let (Some(level), Some(&iterations)) = (self.levels.get(coarsest), ITERATIONS.get(coarsest)) {
            let kc = level_intrinsics(k, coarsest);
            let candidates = [
                Some((AlignStart::Network, *network)),
                constant_velocity.map(|cv| (AlignStart::ConstantVelocity, *cv)),
                Some((AlignStart::Identity, Isometry3::identity())),
                Some((AlignStart::Rotation, rotation_from_identity(level, &kc))),
            ];
            for (start, prev_from_cur) in candidates.into_iter().flatten() {
                let from = prev_from_cur.inverse();
                let mut at = from;
                quality.iterations += gauss_newton(level, &kc, &mut at, iterations, None, full_step(prior.as_ref()));
                let n = accumulate(level, &kc, &at, false);
                let cost = if n.warped * 4 >= level.used.max(1) { n.cost / n.warped as f64 } else { f64::INFINITY };
                if cost < best.3 {
                    best = (start, from, at, cost);
                }
            }
        }
        quality.start = best.0;
        let start = best.1;
        let mut cur_from_prev = best.2;
        // the depth term joins the finer levels if enough samples fit the coarse answer
        let with_depth = self
            .depth_fit(coarsest, k)
            .and_then(|fit| depth_normal(&fit, &cur_from_prev, false))
            .is_some_and(|d| d.inliers as f32 >= depth_term::MIN_INLIER_SHARE * d.warped as f32);
        for l in (0..coarsest).rev() {
            let (Some(level), Some(&iterations)) = (self.levels.get(l), ITERATIONS.get(l)) else { continue };
            let fit = if with_depth { self.depth_fit(l, k) } else { None };
            quality.iterations += gauss_newton(
                level,
                &level_intrinsics(k, l),
                &mut cur_from_prev,
                iterations,
                fit.as_ref(),
                full_step(prior.as_ref()),
            );
        }
        let Some(finest) = self.levels.first() else { return (*network, quality) };
        let kf = level_intrinsics(k, 0);
        let at_start = accumulate(finest, &kf, &start, false);
        let refined = accumulate(finest, &kf, &cur_from_prev, false);
        let finest_fit = if with_depth { self.depth_fit(0, k) } else { None };
        let depth_at = |at: &Isometry3<f64>| finest_fit.as_ref().and_then(|fit| depth_normal(fit, at, false));
        let depths = match (depth_at(&start), depth_at(&cur_from_prev)) {
            (Some(a), Some(b)) => Some((a, b)),
            _ => None,
        };
        quality.depth_samples = depths.as_ref().map_or(0, |(_, d)| d.warped as u32);
        let used = finest.used.max(1) as f32;
        let mean = |n: &Normal| if n.warped > 0 { n.cost / n.warped as f64 } else { f64::INFINITY };
        let inlier_share = |n: &Normal| if n.warped > 0 { n.inliers as f32 / n.warped as f32 } else { 0.0 };
        // with a prior or the depth term the refinement minimises the sum of the terms, each
        // on the refined fit's residual scale, so that is what it must have lowered
        let total = |n: &Normal, d: Option<&Normal>, at: &Isometry3<f64>| {
            if (prior.is_none() && depths.is_none()) || n.warped == 0 || refined.warped == 0 {
                return mean(n);
            }
            let depth = match (d, &depths) {
                (Some(d), Some((_, refined_depth))) => {
                    depth_term::WEIGHT * d.cost / depth_term::residual_variance(refined_depth)
                }
                _ => 0.0,
            };
            n.cost / MotionPrior::residual_variance(&refined) + depth + prior.as_ref().map_or(0.0, |p| p.cost(at))
        };
        let keep = refined.warped as f32 >= MIN_WARPED_SHARE * used
            && inlier_share(&refined) >= MIN_INLIER_SHARE
            && total(&refined, depths.as_ref().map(|(_, b)| b), &cur_from_prev)
                <= total(&at_start, depths.as_ref().map(|(a, _)| a), &start);
        let (answer, stats) = if keep { (cur_from_prev, &refined) } else { (start, &at_start) };
        quality.refined = keep;
        quality.cost = if stats.warped > 0 { mean(stats) as f32 } else { 0.0 };
        quality.inlier_share = inlier_share(stats);
        quality.warped_share = stats.warped as f32 / used;
        (answer.inverse(), quality)
    }
}

/// Up to `iterations` Gauss–Newton steps on `level`, each solved by `solve` from the
/// photometric normal equations at the current estimate and the depth term's where there is
/// one (fewer on a negligible step or a singular system); returns how many ran.
fn gauss_newton(
    level: &Level,
    k: &[f32; 4],
    cur_from_prev: &mut Isometry3<f64>,
    iterations: u32,
    depth: Option<&DepthFit<'_>>,
    solve: impl Fn(Normal, Option<Normal>, &Isometry3<f64>) -> Option<Vector6<f64>>,
) -> u32 {
    for ran in 1..=iterations {
        let n = accumulate(level, k, cur_from_prev, true);
        let d = depth.and_then(|fit| depth_normal(fit, cur_from_prev, true));
        let Some(step) = solve(n, d, cur_from_prev).filter(|s| s.iter().all(|v| v.is_finite())) else { return ran };
        // inverse compositional update: T ← T · exp(Δ)⁻¹
        *cur_from_prev *= exp_se3(&step).inverse();
        if step.norm() < NEGLIGIBLE_STEP {
            return ran;
        }
    }
    iterations
}

/// The depth term at one level: the current frame's samples against a level's previous
/// depth, with that level's intrinsics.
struct DepthFit<'a> {
    samples: &'a depth_term::Samples,
    reference: depth_term::Reference<'a>,
}

/// The depth term's equations (`None` where too few samples land on depth).
fn depth_normal(fit: &DepthFit<'_>, cur_from_prev: &Isometry3<f64>, normal: bool) -> Option<Normal> {
    let d = depth_term::accumulate(fit.samples, &fit.reference, cur_from_prev, normal);
    (d.warped >= depth_term::MIN_POINTS).then_some(d)
}

/// The image's equations and the depth term's as information: each divided by its residual
/// variance at the current estimate, so that they and the prior's can be summed. With the
/// image alone and no prior they are left as they are (the step is the same).
fn information(mut n: Normal, depth: Option<Normal>, with_prior: bool) -> Normal {
    if depth.is_none() && !with_prior {
        return n;
    }
    let s = 1.0 / MotionPrior::residual_variance(&n);
    n.h *= s;
    n.g *= s;
    if let Some(d) = depth {
        let sd = depth_term::WEIGHT / depth_term::residual_variance(&d);
        n.h += d.h * sd;
        n.g += d.g * sd;
    }
    n
}

/// The six-degree step, with the depth term's and the prior's equations where there are.
fn full_step(
    prior: Option<&MotionPrior>,
) -> impl Fn(Normal, Option<Normal>, &Isometry3<f64>) -> Option<Vector6<f64>> + '_ {
    move |n, depth, cur_from_prev| {
        let mut n = information(n, depth, prior.is_some());
        if let Some(prior) = prior {
            prior.add_to(&mut n, cur_from_prev);
        }
        n.h.cholesky().map(|c| c.solve(&n.g))
    }
}

/// The step of the rotation alone: the rotation block of the image's normal equations.
fn rotation_step(n: Normal, _: Option<Normal>, _: &Isometry3<f64>) -> Option<Vector6<f64>> {
    let h = n.h.fixed_view::<3, 3>(3, 3).into_owned();
    let g = n.g.fixed_rows::<3>(3).into_owned();
    let w = h.cholesky()?.solve(&g);
    Some(Vector6::new(0.0, 0.0, 0.0, w.x, w.y, w.z))
}

/// `T_prev←cur` of a pure rotation fitted on `level` from no motion. A fast turn moves the
/// image further than a six-degree fit from no motion can follow on the coarsest level (it
/// trades the turn for a sideways shift), a rotation-only fit has no such trade.
fn rotation_from_identity(level: &Level, k: &[f32; 4]) -> Isometry3<f64> {
    let mut cur_from_prev = Isometry3::identity();
    gauss_newton(level, k, &mut cur_from_prev, ROTATION_START_ITERATIONS, None, rotation_step);
    cur_from_prev.inverse()
}

/// The constant-velocity prior as a term of the Gauss–Newton cost (Kerl et al. 2013):
/// ½·eᵀΛe with e the motion from the prior to the estimate, Λ the inverse of how far a
/// frame's motion departs from the last one. The photometric normal equations are scaled to
/// information by the level's residual variance at the current estimate ([`information`]),
/// so a blurred or badly fitting frame leans on the prior and a sharp one hardly at all.
struct MotionPrior {
    cur_from_prev: Isometry3<f64>,
    information: Vector6<f64>,
}

impl MotionPrior {
    fn new(cur_from_prev: Isometry3<f64>) -> Self {
        let t = PRIOR_SIGMA_TRANSLATION_M.powi(-2);
        let r = PRIOR_SIGMA_ROTATION_RAD.powi(-2);
        Self { cur_from_prev, information: Vector6::new(t, t, t, r, r, r) }
    }

    /// e: the estimate relative to the prior, in the coordinates of a step.
    fn departure(&self, cur_from_prev: &Isometry3<f64>) -> Vector6<f64> {
        let d = self.cur_from_prev.inverse() * cur_from_prev;
        let w = d.rotation.scaled_axis();
        let v = d.translation.vector;
        Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
    }

    fn cost(&self, cur_from_prev: &Isometry3<f64>) -> f64 {
        let e = self.departure(cur_from_prev);
        0.5 * e.component_mul(&self.information).dot(&e)
    }

    /// Mean squared residual of a fit (2 × its mean Huber cost), floored so a perfect fit
    /// cannot make the photometric term infinitely sure.
    fn residual_variance(n: &Normal) -> f64 {
        (2.0 * n.cost / n.warped.max(1) as f64).max(1e-6)
    }

    /// Adds the prior to the step's equations, already scaled to information: with the
    /// update T·exp(δ)⁻¹, the departure after the step is e − δ to first order, so Λ joins H
    /// and Λe joins g.
    fn add_to(&self, n: &mut Normal, cur_from_prev: &Isometry3<f64>) {
        if n.warped == 0 {
            return;
        }
        let e = self.departure(cur_from_prev);
        n.h += Matrix6::from_diagonal(&self.information);
        n.g += e.component_mul(&self.information);
    }
}

/// Intrinsics at pyramid level `l` (2×2 means: pixel centres move by half a pixel).
fn level_intrinsics(k: &Intrinsics, l: usize) -> [f32; 4] {
    let s = 1.0 / f64::from(1u32 << l);
    [(k.fx_px * s) as f32, (k.fy_px * s) as f32, ((k.cx_px + 0.5) * s - 0.5) as f32, ((k.cy_px + 0.5) * s - 0.5) as f32]
}

/// Pixels in the depth median's window.
const MEDIAN_TAPS: usize = 2 * DEPTH_MEDIAN_RADIUS + 1;

/// The median of seven values by a sorting network (16 compare-exchanges, Knuth's; the
/// compiler drops the ones that do not reach the middle): no branch, so it vectorises
/// across pixels. An insertion sort, with a branch per comparison on the data, had made
/// this median about a third of the refinement's time (docs/latency.md, "Pose refinement").
#[inline(always)]
fn median_of_7(v: [f32; MEDIAN_TAPS]) -> f32 {
    #[inline(always)]
    fn exchange(lo: &mut f32, hi: &mut f32) {
        // compare-and-select, not f32::min/max: those also order NaN, which cannot be here,
        // and their extra instructions kept the loop from being one minps/maxps per exchange
        let (a, b) = (*lo, *hi);
        *lo = if b < a { b } else { a };
        *hi = if b < a { a } else { b };
    }
    let [mut a, mut b, mut c, mut d, mut e, mut f, mut g] = v;
    exchange(&mut a, &mut g);
    exchange(&mut c, &mut d);
    exchange(&mut e, &mut f);
    exchange(&mut a, &mut c);
    exchange(&mut b, &mut e);
    exchange(&mut d, &mut g);
    exchange(&mut a, &mut b);
    exchange(&mut c, &mut f);
    exchange(&mut d, &mut e);
    exchange(&mut b, &mut c);
    exchange(&mut e, &mut g);
    exchange(&mut c, &mut d);
    exchange(&mut e, &mut f);
    exchange(&mut b, &mut c);
    exchange(&mut d, &mut e);
    exchange(&mut f, &mut g);
    d
}

/// `dst[i]` = the median of the seven slices' `i`-th values (as far as the shortest goes).
fn median_of_7_slices(taps: [&[f32]; MEDIAN_TAPS], dst: &mut [f32]) {
    let [a, b, c, d, e, f, g] = taps;
    let values = a.iter().zip(b).zip(c).zip(d).zip(e).zip(f).zip(g);
    for (o, ((((((a, b), c), d), e), f), g)) in dst.iter_mut().zip(values) {
        *o = median_of_7([*a, *b, *c, *d, *e, *f, *g]);
    }
}

/// `median_at` of every pixel along rows, `src` and `dst` `w`×`h`. A row whose pixels all
/// have depth (the net's depth is dense, so nearly every row) takes its inner pixels from
/// the sorting network in a loop that vectorises; the rest from the general rule. Returns
/// whether every pixel had depth: `dst` has depth exactly where `src` had (a median of valid
/// values, or none), so that holds for it too and the column pass need not look again.
fn median_rows(src: &[f32], dst: &mut [f32], w: usize, h: usize) -> bool {
    let r = DEPTH_MEDIAN_RADIUS;
    let mut all_dense = src.len() >= w * h;
    for (y, (row, out)) in src.chunks_exact(w).zip(dst.chunks_exact_mut(w)).take(h).enumerate() {
        let dense = row.iter().all(|v| is_valid_metres(*v));
        all_dense &= dense;
        let fast = w >= MEDIAN_TAPS && dense;
        if fast {
            let inner = w - 2 * r;
            let taps = std::array::from_fn(|k| row.get(k..k + inner).unwrap_or(&[]));
            median_of_7_slices(taps, out.get_mut(r..r + inner).unwrap_or(&mut []));
        }
        for (x, o) in out.iter_mut().enumerate() {
            if !fast || x < r || x + r >= w {
                *o = median_at(src, y * w, x, w, 1);
            }
        }
    }
    all_dense
}

/// `median_at` of every pixel along columns, as `median_rows`: an output row whose seven
/// source rows all have depth comes from the sorting network, the loop running along the
/// rows' pixels. `all_dense`: every pixel of `src` has depth (the row pass's answer; the
/// net's depth is dense, so usually true and no row is looked at again).
fn median_columns(src: &[f32], dst: &mut [f32], w: usize, h: usize, all_dense: bool) {
    let r = DEPTH_MEDIAN_RADIUS;
    let row = |y: usize| src.get(y * w..(y + 1) * w).unwrap_or(&[]);
    let dense = |y: usize| row(y).len() == w && row(y).iter().all(|v| is_valid_metres(*v));
    for (y, out) in dst.chunks_exact_mut(w).take(h).enumerate() {
        if y >= r && y + r < h && (all_dense || (y - r..=y + r).all(dense)) {
            median_of_7_slices(std::array::from_fn(|k| row(y + k - r)), out);
        } else {
            for (x, o) in out.iter_mut().enumerate() {
                *o = median_at(src, x, y, h, w);
            }
        }
    }
}

/// The depth median at one pixel, the general rule: the median of the valid (positive,
/// finite) values among the 2r+1 pixels around pixel `x` of the line that starts at `base`
/// in `src` (`len` pixels, `step` apart: 1 along a row, the row length along a column),
/// the window cut at the line's ends; a pixel without depth stays without (the median does
/// not fill holes). A row pass then a column pass is the separable approximation of the
/// (2r+1)² median: nearly as robust to outliers, and linear instead of quadratic in r.
fn median_at(src: &[f32], base: usize, x: usize, len: usize, step: usize) -> f32 {
    let r = DEPTH_MEDIAN_RADIUS;
    let at = |k: usize| src.get(base + k * step).copied().filter(|v| is_valid_metres(*v));
    if at(x).is_none() {
        return 0.0;
    }
    let mut window = [0.0f32; MEDIAN_TAPS];
    let mut n = 0;
    for v in (x.saturating_sub(r)..(x + r + 1).min(len)).filter_map(at) {
        if let Some(slot) = window.get_mut(n) {
            *slot = v;
            n += 1;
        }
    }
    let valid = window.get_mut(..n).unwrap_or(&mut []);
    valid.sort_unstable_by(f32::total_cmp);
    valid.get(n / 2).copied().unwrap_or(0.0)
}

/// Reference points, intensities and Jacobians of the previous image at one level, from
/// every pixel or, with `checkerboard`, from those with x + y even.
fn prepare_reference(level: &mut Level, k: &[f32; 4], checkerboard: bool) {
    let [fx, fy, cx, cy] = *k;
    let (w, h) = (level.width, level.height);
    let mut used = 0;
    let mut slots = level.points.iter_mut().zip(level.intensity.iter_mut()).zip(level.jacobian.iter_mut());
    for y in 1..h.saturating_sub(1) {
        // with the checkerboard, the first x of row y with x + y even, then every other one
        let (first_x, step) = if checkerboard { (2 - y % 2, 2) } else { (1, 1) };
        for x in (first_x..w.saturating_sub(1)).step_by(step) {
            let at = |dx: isize, dy: isize| -> f32 {
                let i = (y as isize + dy) as usize * w + (x as isize + dx) as usize;
                level.previous.get(i).copied().unwrap_or(0.0)
            };
            let z = level.depth.get(y * w + x).copied().unwrap_or(0.0);
            if !z.is_finite() || z <= MIN_DEPTH_M {
                continue;
            }
            let gx = 0.5 * (at(1, 0) - at(-1, 0));
            let gy = 0.5 * (at(0, 1) - at(0, -1));
            if gx.abs() + gy.abs() < MIN_GRADIENT {
                continue;
            }
            let Some(((point, intensity), jac)) = slots.next() else { return };
            let p = [(x as f32 - cx) / fx * z, (y as f32 - cy) / fy * z, z];
            // ∂I/∂(translation) = ∇I · ∂π/∂X; ∂I/∂(rotation) = X × that (for X' = X + ω × X + v)
            let a = gx * fx / z;
            let b = gy * fy / z;
            let c = -(a * p[0] + b * p[1]) / z;
            *point = p;
            *intensity = at(0, 0);
            *jac = [a, b, c, p[1] * c - p[2] * b, p[2] * a - p[0] * c, p[0] * b - p[1] * a];
            used += 1;
        }
    }
    level.used = used;
}

/// Reference pixels warped together: the loops over a block's lanes have no branch (a pixel
/// that warps outside the image or behind the camera gets weight 0, its lookup clamped into
/// the image), so they vectorise — 8 lanes in the AVX2 build, two SSE2 halves otherwise —
/// where a loop with an exit per pixel ran one pixel at a time.
const LANES: usize = 8;

/// Blocks of [`LANES`] pixels summed per lane in f32 before the sums join the f64 totals:
/// short f32 sums keep the precision the step needs (32 pixels a lane per flush).
const BLOCKS_PER_FLUSH: usize = 32;

/// Per-lane sums of a run of blocks: JᵀWJ (lower triangle, row by row), JᵀWr and the cost.
struct LaneSums {
    h: [[f32; LANES]; 21],
    g: [[f32; LANES]; 6],
    cost: [f32; LANES],
    blocks: usize,
}

impl LaneSums {
    const ZERO: Self = Self { h: [[0.0; LANES]; 21], g: [[0.0; LANES]; 6], cost: [0.0; LANES], blocks: 0 };

    fn flush_into(&mut self, out: &mut Normal) {
        let lanes = |v: &[f32; LANES]| v.iter().map(|x| f64::from(*x)).sum::<f64>();
        let mut h = self.h.iter();
        for a in 0..6 {
            for b in 0..=a {
                if let (Some(v), Some(dst)) = (h.next(), out.h.get_mut((a, b))) {
                    *dst += lanes(v);
                }
            }
        }
        for (dst, v) in out.g.iter_mut().zip(&self.g) {
            *dst += lanes(v);
        }
        out.cost += lanes(&self.cost);
        *self = Self::ZERO;
    }

    /// Adds one block's JᵀWJ (lower triangle) and JᵀW·`res` (the image's and the depth term's
    /// loops; inlined into each, so into their AVX2 builds).
    #[inline(always)]
    #[allow(clippy::indexing_slicing)] // lane indices run over 0..LANES of [_; LANES] arrays, `a` over 0..6 of [_; 6]
    fn add_block(&mut self, jac: &[[f32; LANES]; 6], weight: &[f32; LANES], res: &[f32; LANES]) {
        let mut slot = 0;
        for a in 0..6 {
            let mut wa = [0.0f32; LANES];
            for l in 0..LANES {
                wa[l] = jac[a][l] * weight[l];
                self.g[a][l] += wa[l] * res[l];
            }
            for jb in jac.iter().take(a + 1) {
                if let Some(hs) = self.h.get_mut(slot) {
                    for l in 0..LANES {
                        hs[l] += wa[l] * jb[l];
                    }
                }
                slot += 1;
            }
        }
    }

    /// Ends a block: every [`BLOCKS_PER_FLUSH`] blocks the f32 sums join `out`.
    #[inline(always)]
    fn end_block(&mut self, out: &mut Normal) {
        self.blocks += 1;
        if self.blocks == BLOCKS_PER_FLUSH {
            self.flush_into(out);
        }
    }

    /// The last sums joined to `out`, with the counts; `normal`: the upper triangle of H filled.
    fn finish(mut self, mut out: Normal, warped: usize, inliers: usize, normal: bool) -> Normal {
        self.flush_into(&mut out);
        (out.warped, out.inliers) = (warped, inliers);
        if normal {
            out.h.fill_upper_triangle_with_lower_triangle();
        }
        out
    }
}

/// Warps every reference pixel with `cur_from_prev`; sums the Huber cost and, when
/// `normal`, the weighted normal equations.
fn accumulate(level: &Level, k: &[f32; 4], cur_from_prev: &Isometry3<f64>, normal: bool) -> Normal {
    accumulate_with(level, k, cur_from_prev, normal, avx2_available())
}

fn accumulate_with(level: &Level, k: &[f32; 4], cur_from_prev: &Isometry3<f64>, normal: bool, avx2: bool) -> Normal {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: `avx2` is true only where the CPU reports AVX2 (`avx2_available`).
        return unsafe { accumulate_avx2(level, k, cur_from_prev, normal) };
    }
    let _ = avx2;
    accumulate_lanes(level, k, cur_from_prev, normal)
}

/// [`accumulate_lanes`] compiled for AVX2 (no FMA: the same operations, so the same values as
/// the SSE2 build, a test).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn accumulate_avx2(level: &Level, k: &[f32; 4], cur_from_prev: &Isometry3<f64>, normal: bool) -> Normal {
    accumulate_lanes(level, k, cur_from_prev, normal)
}

#[inline(always)]
#[allow(clippy::indexing_slicing)] // lane indices run over 0..LANES of [_; LANES] arrays; `n` is the shortest buffer's length
fn accumulate_lanes(level: &Level, k: &[f32; 4], cur_from_prev: &Isometry3<f64>, normal: bool) -> Normal {
    let [fx, fy, cx, cy] = *k;
    let r = cur_from_prev.rotation.to_rotation_matrix().matrix().map(|v| v as f32);
    let t = cur_from_prev.translation.vector.map(|v| v as f32);
    let mut out = Normal::default();
    let (w, h) = (level.width, level.height);
    if w < 2 || h < 2 {
        return out;
    }
    let (u_end, v_end) = ((w - 1) as f32, (h - 1) as f32);
    let n = level.used.min(level.points.len()).min(level.intensity.len()).min(level.jacobian.len());
    let blocks =
        level.points[..n].chunks(LANES).zip(level.intensity[..n].chunks(LANES)).zip(level.jacobian[..n].chunks(LANES));
    let mut sums = LaneSums::ZERO;
    let (mut warped, mut inliers) = (0usize, 0usize);
    for ((points, intensity), jacobian) in blocks {
        // the block as lanes; lanes past the end of the last block stay empty (weight 0)
        let mut p = [[0.0f32; LANES]; 3];
        let mut i_prev = [0.0f32; LANES];
        let mut present = [0.0f32; LANES];
        let mut jac = [[0.0f32; LANES]; 6];
        for (l, ((point, i), j)) in points.iter().zip(intensity).zip(jacobian).enumerate() {
            for (c, v) in point.iter().enumerate() {
                p[c][l] = *v;
            }
            for (c, v) in j.iter().enumerate() {
                jac[c][l] = *v;
            }
            i_prev[l] = *i;
            present[l] = 1.0;
        }
        // warp and project; `inside` is 1 for a pixel that lands inside the image
        let mut u = [0.0f32; LANES];
        let mut v = [0.0f32; LANES];
        let mut inside = [0.0f32; LANES];
        for l in 0..LANES {
            let x = r.m11 * p[0][l] + r.m12 * p[1][l] + r.m13 * p[2][l] + t.x;
            let y = r.m21 * p[0][l] + r.m22 * p[1][l] + r.m23 * p[2][l] + t.y;
            let z = r.m31 * p[0][l] + r.m32 * p[1][l] + r.m33 * p[2][l] + t.z;
            let inv_z = 1.0 / z.max(MIN_DEPTH_M);
            let (ul, vl) = (fx * x * inv_z + cx, fy * y * inv_z + cy);
            let ok = present[l] > 0.0 && z >= MIN_DEPTH_M && ul >= 0.0 && vl >= 0.0 && ul < u_end && vl < v_end;
            inside[l] = if ok { 1.0 } else { 0.0 };
            u[l] = if ok { ul } else { 0.0 };
            v[l] = if ok { vl } else { 0.0 };
        }
        // bilinear lookup: four loads a lane (a gather), the blend in lanes
        let mut i_cur = [0.0f32; LANES];
        for l in 0..LANES {
            let (x0, y0) = (u[l] as usize, v[l] as usize);
            let i = y0 * w + x0;
            let at = |j: usize| level.current.get(j).copied().unwrap_or(0.0);
            let (a, b, c, d) = (at(i), at(i + 1), at(i + w), at(i + w + 1));
            let (fu, fv) = (u[l] - x0 as f32, v[l] - y0 as f32);
            let top = a + (b - a) * fu;
            let bottom = c + (d - c) * fu;
            i_cur[l] = top + (bottom - top) * fv;
        }
        // residual, Huber cost and weight; a pixel outside weighs 0
        let mut res = [0.0f32; LANES];
        let mut weight = [0.0f32; LANES];
        for l in 0..LANES {
            let rl = i_cur[l] - i_prev[l];
            let abs = rl.abs();
            let quadratic = abs <= HUBER;
            let cost = if quadratic { 0.5 * rl * rl } else { HUBER * (abs - 0.5 * HUBER) };
            sums.cost[l] += cost * inside[l];
            weight[l] = inside[l] * if quadratic { 1.0 } else { HUBER / abs.max(HUBER) };
            res[l] = rl;
            inliers += usize::from(inside[l] > 0.0 && abs <= INLIER_RESIDUAL);
            warped += usize::from(inside[l] > 0.0);
        }
        if normal {
            sums.add_block(&jac, &weight, &res);
        }
        sums.end_block(&mut out);
    }
    sums.finish(out, warped, inliers, normal)
}

/// The first-order exponential of a motion [v, ω]: rotation by ω, then translation by v
/// (its derivative at zero is the one the Jacobians use).
fn exp_se3(step: &Vector6<f64>) -> Isometry3<f64> {
    let v: Vector3<f64> = step.fixed_rows::<3>(0).into_owned();
    let w: Vector3<f64> = step.fixed_rows::<3>(3).into_owned();
    Isometry3::from_parts(Translation3::from(v), UnitQuaternion::from_scaled_axis(w))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::rotation_xyz;

    const W: usize = 160;
    const H: usize = 120;
    const K: Intrinsics = Intrinsics { fx_px: 130.0, fy_px: 130.0, cx_px: 79.5, cy_px: 59.5 };
    const PLANE_Z_M: f64 = 2.0;

    fn texture(x: f64, y: f64) -> f32 {
        (0.4 * (7.0 * x).sin() + 0.3 * (9.0 * y + 1.0).cos() + 0.2 * (13.0 * (x + y)).sin()) as f32
    }

    /// A textured plane Z = 2 m in the first camera, seen from a camera at `prev_from_cur`
    /// (identity: the first camera), as normalised CHW grey-in-RGB.
    fn render(prev_from_cur: &Isometry3<f64>) -> Vec<f32> {
        render_textured(prev_from_cur, texture)
    }

    fn render_textured(prev_from_cur: &Isometry3<f64>, texture: fn(f64, f64) -> f32) -> Vec<f32> {
        render_slanted(prev_from_cur, texture, 0.0).0
    }

    /// The surface Z = 2 m + `slope`·|Y| of the first camera (a plane for 0, else a valley
    /// along X), textured, seen from `prev_from_cur`: the image as normalised CHW
    /// grey-in-RGB and each pixel's depth in that camera (m).
    fn render_slanted(
        prev_from_cur: &Isometry3<f64>,
        texture: fn(f64, f64) -> f32,
        slope: f64,
    ) -> (Vec<f32>, Vec<f32>) {
        let mut grey = vec![0.0f32; W * H];
        let mut depth = vec![0.0f32; W * H];
        let centre = prev_from_cur.translation.vector;
        for y in 0..H {
            for x in 0..W {
                let ray = Vector3::new((x as f64 - K.cx_px) / K.fx_px, (y as f64 - K.cy_px) / K.fy_px, 1.0);
                let d = prev_from_cur.rotation * ray;
                // the half Y ≥ 0 (sign 1) or Y < 0 (sign −1) the ray meets
                let hit = |sign: f64| {
                    let s = (PLANE_Z_M + sign * slope * centre.y - centre.z) / (d.z - sign * slope * d.y);
                    let y = centre.y + d.y * s;
                    (s > 0.0 && (y >= 0.0) == (sign > 0.0)).then_some(s)
                };
                let s = match (hit(1.0), hit(-1.0)) {
                    (Some(a), Some(b)) => a.min(b),
                    (a, b) => a.or(b).unwrap_or(PLANE_Z_M),
                };
                let p = centre + d * s;
                grey[y * W + x] = texture(p.x, p.y);
                depth[y * W + x] = s as f32;
            }
        }
        (grey.iter().chain(&grey).chain(&grey).copied().collect(), depth)
    }

    /// Every `n`-th pixel of a depth map, the others without a sample, plus a relative error
    /// of `noise` × a fixed pseudo-random value in [−1, 1].
    fn sampled(depth: &[f32], n: usize, noise: f32) -> Vec<f32> {
        let mut state = 0x2545_f491_u32;
        depth
            .iter()
            .enumerate()
            .map(|(i, &z)| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                let e = (state as f32 / u32::MAX as f32) * 2.0 - 1.0;
                if i % n == 0 {
                    z * (1.0 + noise * e)
                } else {
                    0.0
                }
            })
            .collect()
    }

    fn aligner_with_previous(previous: &[f32], depth_m: f32) -> DirectAligner {
        let mut a = DirectAligner::new(W, H);
        a.set_current_image(previous);
        a.set_current_depth(&vec![depth_m; W * H], W, H);
        a.commit();
        a
    }

    fn errors(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
        let d = a.inverse() * b;
        (d.translation.vector.norm(), d.rotation.angle().to_degrees())
    }

    /// The sums by their definition, one pixel at a time in f64: what the lane-wise loops
    /// must give.
    fn accumulate_reference(level: &Level, k: &[f32; 4], cur_from_prev: &Isometry3<f64>) -> Normal {
        let [fx, fy, cx, cy] = *k;
        let m = cur_from_prev.rotation.to_rotation_matrix().matrix().map(|v| v as f32);
        let t = cur_from_prev.translation.vector.map(|v| v as f32);
        let mut out = Normal::default();
        for ((p, i_prev), jac) in level.points.iter().zip(&level.intensity).zip(&level.jacobian).take(level.used) {
            let x = m.m11 * p[0] + m.m12 * p[1] + m.m13 * p[2] + t.x;
            let y = m.m21 * p[0] + m.m22 * p[1] + m.m23 * p[2] + t.y;
            let z = m.m31 * p[0] + m.m32 * p[1] + m.m33 * p[2] + t.z;
            if z < MIN_DEPTH_M {
                continue;
            }
            let (u, v) = (fx * x * (1.0 / z) + cx, fy * y * (1.0 / z) + cy);
            let (w, h) = (level.width, level.height);
            if !(u >= 0.0 && v >= 0.0 && u < (w - 1) as f32 && v < (h - 1) as f32) {
                continue;
            }
            let (x0, y0) = (u as usize, v as usize);
            let img = &level.current;
            let (a, b, c, d) = (img[y0 * w + x0], img[y0 * w + x0 + 1], img[y0 * w + w + x0], img[y0 * w + w + x0 + 1]);
            let (fu, fv) = (u - x0 as f32, v - y0 as f32);
            let top = a + (b - a) * fu;
            let res = top + (c + (d - c) * fu - top) * fv - i_prev;
            let abs = res.abs();
            out.warped += 1;
            out.inliers += usize::from(abs <= INLIER_RESIDUAL);
            let (cost, weight) =
                if abs <= HUBER { (0.5 * res * res, 1.0) } else { (HUBER * (abs - 0.5 * HUBER), HUBER / abs) };
            out.cost += f64::from(cost);
            let j = Vector6::from_iterator(jac.iter().map(|v| f64::from(*v)));
            out.h += j * j.transpose() * f64::from(weight);
            out.g += j * f64::from(weight * res);
        }
        out
    }

    #[test]
    fn the_lane_wise_sums_equal_the_definition_and_the_avx2_build_the_portable_one() {
        // a motion that takes part of the image outside, on every level; the reference pixel
        // counts are not multiples of the lane count
        let truth = Isometry3::from_parts(Translation3::new(0.15, -0.08, 0.1), rotation_xyz(0.02, -0.03, 0.05));
        let mut a = aligner_with_previous(&render(&Isometry3::identity()), PLANE_Z_M as f32);
        a.set_current_image(&render(&truth));
        a.prepare_depth();
        for (l, level) in a.levels.iter_mut().enumerate() {
            prepare_reference(level, &level_intrinsics(&K, l), l == 0);
        }
        let mut partly_outside = 0;
        for (l, level) in a.levels.iter().enumerate() {
            let k = level_intrinsics(&K, l);
            for at in [
                Isometry3::identity(),
                truth.inverse(),
                Isometry3::from_parts(Translation3::new(0.0, 0.0, -1.9), rotation_xyz(0.0, 0.0, 0.0)),
            ] {
                let want = accumulate_reference(level, &k, &at);
                let got = accumulate_with(level, &k, &at, true, false);
                assert_eq!((got.warped, got.inliers), (want.warped, want.inliers), "level {l}");
                partly_outside += usize::from(want.warped < level.used && want.warped > 0);
                // within 1e-4 of the largest entry: f32 sums in another order
                let close = |got: &[f64], want: &[f64]| {
                    let scale = want.iter().fold(1e-9f64, |m, v| m.max(v.abs()));
                    got.iter().zip(want).all(|(a, b)| (a - b).abs() <= 1e-4 * scale)
                };
                assert!(close(&[got.cost], &[want.cost]), "level {l}: cost {} vs {}", got.cost, want.cost);
                assert!(close(got.h.as_slice(), want.h.as_slice()), "level {l}: {} vs {}", got.h, want.h);
                assert!(close(got.g.as_slice(), want.g.as_slice()), "level {l}: {} vs {}", got.g, want.g);
                // the cost alone gives the same cost and counts
                let cost_only = accumulate_with(level, &k, &at, false, false);
                assert_eq!((cost_only.cost, cost_only.warped), (got.cost, got.warped));
                if avx2_available() {
                    let wide = accumulate_with(level, &k, &at, true, true);
                    assert_eq!(
                        (wide.h, wide.g, wide.cost, wide.warped, wide.inliers),
                        (got.h, got.g, got.cost, got.warped, got.inliers)
                    );
                }
            }
        }
        assert!(partly_outside >= 4, "the motions must take some pixels outside: {partly_outside}");
    }

    #[test]
    fn recovers_a_known_motion_from_no_motion() {
        let truth = Isometry3::from_parts(Translation3::new(0.03, -0.02, 0.04), rotation_xyz(0.01, -0.015, 0.02));
        let mut a = aligner_with_previous(&render(&Isometry3::identity()), PLANE_Z_M as f32);
        a.set_current_image(&render(&truth));
        let (got, q) = a.align(&K, &Isometry3::identity(), None);
        let (t_err, r_err) = errors(&got, &truth);
        assert!(q.refined, "{q:?}");
        assert!(t_err < 0.003 && r_err < 0.1, "error {:.1} mm {:.3}°, {q:?}", t_err * 1e3, r_err);
        assert!(q.inlier_share > 0.9 && q.warped_share > 0.8, "{q:?}");
    }

    #[test]
    fn depth_outliers_too_near_do_not_shorten_the_motion() {
        // One pixel in seven placed at a quarter of its depth: without the median the
        // translation came out 0.2 of the truth on this plane.
        let truth = Isometry3::from_parts(Translation3::new(0.04, 0.0, 0.02), rotation_xyz(0.0, 0.01, 0.0));
        let mut a = DirectAligner::new(W, H);
        a.set_current_image(&render(&Isometry3::identity()));
        let depth: Vec<f32> = (0..W * H)
            .map(|i| if i.wrapping_mul(2_654_435_761) % 7 == 0 { PLANE_Z_M as f32 / 4.0 } else { PLANE_Z_M as f32 })
            .collect();
        a.set_current_depth(&depth, W, H);
        a.commit();
        a.set_current_image(&render(&truth));
        let (got, q) = a.align(&K, &Isometry3::identity(), None);
        let scale = got.translation.vector.norm() / truth.translation.vector.norm();
        assert!(q.refined && (scale - 1.0).abs() < 0.05, "scale {scale:.3}, {q:?}");
    }

    #[test]
    fn a_far_off_network_estimate_loses_to_a_candidate_that_fits() {
        let truth = Isometry3::from_parts(Translation3::new(0.05, 0.0, 0.0), rotation_xyz(0.0, 0.02, 0.0));
        let mut a = aligner_with_previous(&render(&Isometry3::identity()), PLANE_Z_M as f32);
        a.set_current_image(&render(&truth));
        let far_off = Isometry3::from_parts(Translation3::new(-0.3, 0.2, 0.0), rotation_xyz(0.1, 0.0, 0.0));
        let (got, q) = a.align(&K, &far_off, Some(&truth));
        assert_ne!(q.start, AlignStart::Network, "{q:?}");
        assert!(errors(&got, &truth).0 < 0.003, "{q:?}");
    }

    #[test]
    fn a_fast_turn_is_found_from_no_motion() {
        // a 20° turn in one frame, 48 px at the finest level: a six-degree fit from no motion
        // (the network's estimate is no motion here too) ended 20° off without the
        // rotation-only start; a low-frequency texture, since the plain one repeats every
        // 0.9 m, less than this turn sweeps over the plane
        fn aperiodic(x: f64, y: f64) -> f32 {
            (0.5 * (2.3 * x + 0.7).sin() * (1.7 * y).cos() + 0.3 * (3.1 * (x - y)).sin() + 0.2 * (4.3 * x * y).cos())
                as f32
        }
        let truth = Isometry3::from_parts(Translation3::new(0.01, 0.0, 0.0), rotation_xyz(0.02, 0.35, 0.0));
        let mut a = aligner_with_previous(&render_textured(&Isometry3::identity(), aperiodic), PLANE_Z_M as f32);
        a.set_current_image(&render_textured(&truth, aperiodic));
        let (got, q) = a.align(&K, &Isometry3::identity(), None);
        let (t_err, r_err) = errors(&got, &truth);
        assert!(q.refined && t_err < 0.003 && r_err < 0.1, "error {:.1} mm {:.3}°, {q:?}", t_err * 1e3, r_err);
    }

    #[test]
    fn the_prior_holds_the_motion_the_image_cannot_see() {
        // vertical stripes: a vertical shift changes no pixel, so the image fixes the
        // sideways motion and the prior the vertical one
        let truth = Isometry3::from_parts(Translation3::new(0.02, 0.0, 0.0), rotation_xyz(0.0, 0.0, 0.0));
        let prior = Isometry3::from_parts(Translation3::new(0.0, 0.01, 0.0), rotation_xyz(0.0, 0.0, 0.0));
        let mut a = aligner_with_previous(&render_textured(&Isometry3::identity(), stripes), PLANE_Z_M as f32);
        a.set_current_image(&render_textured(&truth, stripes));
        let (got, q) = a.align(&K, &Isometry3::identity(), Some(&prior));
        let t = got.translation.vector;
        assert!(q.refined, "{q:?}");
        assert!((t.x - 0.02).abs() < 0.002 && (t.y - 0.01).abs() < 0.001, "got {t:?}, {q:?}");
    }

    /// Vertical stripes (on the valley: its depth shows what they do not).
    fn stripes(x: f64, _y: f64) -> f32 {
        (0.5 * (9.0 * x).sin() + 0.3 * (23.0 * x + 1.0).cos()) as f32
    }

    const SLOPE: f64 = 0.5;

    fn set_samples(a: &mut DirectAligner, plane: &[f32]) {
        let depth = SparseDepth::packed_f32(plane, W as u32, H as u32);
        a.set_current_samples(&depth, &K, depth.census().0 as usize);
    }

    /// An aligner holding the valley from the first camera and, from `truth`, the
    /// current image and (with `samples`, every third pixel, relative error `noise`) its depth.
    fn slanted_pair(truth: &Isometry3<f64>, samples: bool, noise: f32) -> DirectAligner {
        let (previous, previous_depth) = render_slanted(&Isometry3::identity(), stripes, SLOPE);
        let mut a = DirectAligner::new(W, H);
        a.set_current_image(&previous);
        a.set_current_depth(&previous_depth, W, H);
        a.commit();
        let (current, current_depth) = render_slanted(truth, stripes, SLOPE);
        a.set_current_image(&current);
        if samples {
            let plane = sampled(&current_depth, 3, noise);
            set_samples(&mut a, &plane);
        }
        a
    }

    #[test]
    fn the_depth_term_steadies_a_noisy_image() {
        // grey noise of ±0.5 (a quarter of black to white) on the current image
        let truth = Isometry3::from_parts(Translation3::new(0.02, 0.015, 0.01), rotation_xyz(0.01, 0.0, 0.0));
        let run = |samples: bool| {
            let mut a = slanted_pair(&truth, samples, 0.0);
            let noise = sampled(&vec![1.0; W * H], 1, 1.0);
            if let Some(first) = a.levels.first_mut() {
                for (v, e) in first.current.iter_mut().zip(&noise) {
                    *v += 0.5 * (e - 1.0);
                }
            }
            a.finish_current_pyramid();
            a.align(&K, &Isometry3::identity(), None)
        };
        let ((image_only, q0), (with_depth, q1)) = (run(false), run(true));
        assert!(q0.refined && q0.depth_samples == 0, "{q0:?}");
        assert!(q1.refined && q1.depth_samples > 1000, "{q1:?}");
        let ((t0, r0), (t1, r1)) = (errors(&image_only, &truth), errors(&with_depth, &truth));
        assert!(t1 < 0.0015 && r1 < 0.02, "with the depth term: {t1} m, {r1}°");
        assert!(t0 > 3.0 * t1 && r0 > 3.0 * r1, "the image alone {t0} m, {r0}° against {t1} m, {r1}°");
    }

    #[test]
    fn noisy_samples_leave_the_image_alone() {
        let truth = Isometry3::from_parts(Translation3::new(0.02, 0.015, 0.0), rotation_xyz(0.0, 0.0, 0.0));
        let (image_only, _) = slanted_pair(&truth, false, 0.0).align(&K, &Isometry3::identity(), None);
        let (noisy, q) = slanted_pair(&truth, true, 0.5).align(&K, &Isometry3::identity(), None);
        assert_eq!(q.depth_samples, 0, "{q:?}");
        assert_eq!(noisy, image_only);
    }

    #[test]
    fn the_depth_terms_gradient_is_the_cost_s() {
        // the term's g against central differences of its Huber cost near the truth (the
        // weights are the cost's derivative over the residual, so g is the gradient)
        let truth = Isometry3::from_parts(Translation3::new(0.003, -0.002, 0.004), rotation_xyz(0.002, -0.001, 0.003));
        let mut a = slanted_pair(&truth, true, 0.0);
        // samples well inside the image only: one that leaves it changes the cost by a step
        let (_, depth) = render_slanted(&truth, stripes, SLOPE);
        let mut inner = sampled(&depth, 3, 0.0);
        for (i, z) in inner.iter_mut().enumerate() {
            let (x, y) = (i % W, i / W);
            if !(12..W - 12).contains(&x) || !(12..H - 12).contains(&y) {
                *z = 0.0;
            }
        }
        set_samples(&mut a, &inner);
        a.prepare_depth();
        let fit = a.depth_fit(1, &K).expect("samples");
        let at = truth.inverse()
            * Isometry3::from_parts(Translation3::new(0.0005, 0.0003, -0.0004), rotation_xyz(0.0002, 0.0, -0.0001));
        let n = depth_normal(&fit, &at, true).expect("samples land on depth");
        assert!(n.warped > 500, "{} samples", n.warped);
        let eps = 2e-4;
        for i in 0..6 {
            let mut step = Vector6::zeros();
            step[i] = eps;
            let cost = |s: &Vector6<f64>| {
                let moved = at * exp_se3(s).inverse();
                depth_term::accumulate(fit.samples, &fit.reference, &moved, false).cost
            };
            let numeric = (cost(&step) - cost(&-step)) / (2.0 * eps);
            let analytic = -n.g[i];
            assert!(
                (numeric - analytic).abs() <= 0.05 * analytic.abs().max(1e-3),
                "component {i}: {numeric} against {analytic}"
            );
        }
    }

    #[test]
    fn an_unrelated_image_keeps_the_start() {
        let mut a = aligner_with_previous(&render(&Isometry3::identity()), PLANE_Z_M as f32);
        let noise: Vec<f32> =
            (0..3 * W * H).map(|i| ((i / 3).wrapping_mul(2_654_435_761) % 1000) as f32 / 500.0 - 1.0).collect();
        a.set_current_image(&noise);
        let network = Isometry3::from_parts(Translation3::new(0.01, 0.0, 0.0), rotation_xyz(0.0, 0.0, 0.0));
        let (got, q) = a.align(&K, &network, None);
        assert!(!q.refined, "{q:?}");
        assert!(q.inlier_share < MIN_INLIER_SHARE, "{q:?}");
        assert!(got.translation.vector.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn a_textureless_frame_keeps_the_start_and_stays_finite() {
        let flat = vec![0.0f32; 3 * W * H];
        let network = Isometry3::from_parts(Translation3::new(0.01, 0.0, 0.0), rotation_xyz(0.0, 0.0, 0.01));
        let mut a = aligner_with_previous(&flat, PLANE_Z_M as f32);
        a.set_current_image(&flat);
        let (got, q) = a.align(&K, &network, None);
        assert!(!q.refined && got.translation.vector.iter().all(|v| v.is_finite()), "{q:?}");
        assert!(errors(&got, &network).0 < 1e-9 || errors(&got, &Isometry3::identity()).0 < 1e-9);
    }

    #[test]
    fn no_depth_for_the_previous_frame_keeps_the_start() {
        let network = Isometry3::from_parts(Translation3::new(0.02, 0.0, 0.0), rotation_xyz(0.0, 0.0, 0.0));
        let mut a = aligner_with_previous(&render(&Isometry3::identity()), 0.0);
        a.set_current_image(&render(&network));
        let (got, q) = a.align(&K, &network, None);
        assert!(!q.refined, "{q:?}");
        assert!(errors(&got, &network).0 < 1e-9, "{q:?}");
    }

    #[test]
    fn the_median_network_sorts_every_order() {
        // the zero-one principle: a comparator network that sorts every 0/1 input sorts all
        for bits in 0u32..1 << MEDIAN_TAPS {
            let v: [f32; MEDIAN_TAPS] = std::array::from_fn(|k| ((bits >> k) & 1) as f32);
            let ones = bits.count_ones() as usize;
            assert_eq!(median_of_7(v), if ones > MEDIAN_TAPS / 2 { 1.0 } else { 0.0 }, "{v:?}");
        }
    }

    #[test]
    fn the_fast_median_passes_equal_the_general_rule() {
        let (w, h): (usize, usize) = (37, 23);
        let mut depth: Vec<f32> =
            (0..w * h).map(|i| 0.5 + (i.wrapping_mul(2_654_435_761) % 1000) as f32 / 250.0).collect();
        // holes and bad values in a few rows, so both paths run
        for (i, bad) in [(5 * w + 3, 0.0), (11 * w + 20, f32::NAN), (12 * w, -1.0), (22 * w + 36, f32::INFINITY)] {
            depth[i] = bad;
        }
        let general = |src: &[f32], along_rows: bool| -> Vec<f32> {
            (0..w * h)
                .map(|i| {
                    let (x, y) = (i % w, i / w);
                    if along_rows {
                        median_at(src, y * w, x, w, 1)
                    } else {
                        median_at(src, x, y, h, w)
                    }
                })
                .collect()
        };
        let mut rows = vec![0.0; w * h];
        assert!(!median_rows(&depth, &mut rows, w, h), "the holes are seen");
        assert_eq!(rows, general(&depth, true));
        let mut columns = vec![0.0; w * h];
        median_columns(&rows, &mut columns, w, h, false);
        assert_eq!(columns, general(&rows, false));
        // without holes: every pass takes the network, and still equals the general rule
        let dense: Vec<f32> = depth.iter().map(|&d| if is_valid_metres(d) { d } else { 1.0 }).collect();
        assert!(median_rows(&dense, &mut rows, w, h));
        assert_eq!(rows, general(&dense, true));
        median_columns(&rows, &mut columns, w, h, true);
        assert_eq!(columns, general(&rows, false));
    }

    #[test]
    fn without_a_previous_frame_it_returns_the_network_estimate() {
        let mut a = DirectAligner::new(W, H);
        a.set_current_image(&render(&Isometry3::identity()));
        let network = Isometry3::from_parts(Translation3::new(0.02, 0.0, 0.0), rotation_xyz(0.0, 0.0, 0.0));
        let (got, q) = a.align(&K, &network, None);
        assert_eq!((got, q.start), (network, AlignStart::None));
    }
}
