//! Depth-boundary accuracy: does a depth map put its steps where the ground truth has them?
//!
//! RMSE barely notices a blurred edge (a few pixels per boundary), so a map can score well and
//! still show a box melted into the wall behind it. This scores the steps themselves, after
//! the scale-invariant boundary F1 of Depth Pro (Bochkovskii et al., 2024): two 4-neighbours
//! form a *boundary* at threshold `t` when the farther depth exceeds the nearer by more than
//! the factor `1 + t`. Ground-truth boundaries come from the ground truth, predicted ones from
//! the prediction, on the pairs whose two ground-truth pixels are both valid (a positive
//! finite number). A predicted boundary counts as right when the ground truth has a boundary
//! of the same direction (horizontal or vertical pair) within [`TOLERANCE_PX`] pixels, and a
//! ground-truth boundary counts as found when the prediction has one as near — so a step one
//! pixel off (a map enlarged from a lower resolution) is not scored as two mistakes. F1 is the
//! harmonic mean of the two shares, averaged over [`THRESHOLDS`] (design §7).

/// Relative depth steps scored, as fractions (5 % … 25 %, as Depth Pro).
pub const THRESHOLDS: [f32; 5] = [0.05, 0.10, 0.15, 0.20, 0.25];

/// How far (in pixels, along either axis) a matching boundary may lie.
pub const TOLERANCE_PX: usize = 1;

/// Boundary scores of one image, or means over images.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BoundaryScore {
    /// Share of predicted boundaries near a ground-truth one, mean over thresholds.
    pub precision: f64,
    /// Share of ground-truth boundaries near a predicted one, mean over thresholds.
    pub recall: f64,
    /// F1 of the two at each threshold, mean over thresholds.
    pub f1: f64,
}

/// Which pairs are boundaries in one map: `right[i]` for pixel `i` and its right neighbour,
/// `down[i]` for it and the pixel below.
struct Boundaries {
    right: Vec<bool>,
    down: Vec<bool>,
}

fn valid(d: f32) -> bool {
    d.is_finite() && d > 0.0
}

/// A step between `a` and `b` larger than the factor `1 + t`; a non-finite or non-positive
/// prediction next to a valid one counts as a step (it is no surface), two of them as none.
fn step(a: f32, b: f32, t: f32) -> bool {
    match (valid(a), valid(b)) {
        (true, true) => a.max(b) > a.min(b) * (1.0 + t),
        (x, y) => x != y,
    }
}

fn boundaries(depth: &[f32], gt: &[f32], width: usize, t: f32) -> Boundaries {
    let n = gt.len();
    let mut right = vec![false; n];
    let mut down = vec![false; n];
    for i in 0..n {
        let x = i % width;
        if x + 1 < width && valid(gt[i]) && valid(gt[i + 1]) {
            right[i] = step(depth[i], depth[i + 1], t);
        }
        if i + width < n && valid(gt[i]) && valid(gt[i + width]) {
            down[i] = step(depth[i], depth[i + width], t);
        }
    }
    Boundaries { right, down }
}

/// How many of `of`'s set pairs have a set pair of `near` within the tolerance.
fn matched(of: &[bool], near: &[bool], width: usize) -> (u64, u64) {
    let height = of.len() / width;
    let (mut hits, mut total) = (0u64, 0u64);
    for (i, _) in of.iter().enumerate().filter(|(_, &b)| b) {
        total += 1;
        let (x, y) = (i % width, i / width);
        let ys = y.saturating_sub(TOLERANCE_PX)..=(y + TOLERANCE_PX).min(height - 1);
        let hit = ys.into_iter().any(|yy| {
            let xs = x.saturating_sub(TOLERANCE_PX)..=(x + TOLERANCE_PX).min(width - 1);
            xs.into_iter().any(|xx| near[yy * width + xx])
        });
        hits += u64::from(hit);
    }
    (hits, total)
}

/// The boundary score of `pred_m` against `gt_m` (metres, row-major, `width` pixels a row).
/// `None` when the sizes differ or the ground truth has no boundary at the smallest threshold
/// (a flat wall says nothing about edges). At a threshold where the prediction has no
/// boundary at all its precision is taken as 0 (it found none of them).
pub fn image_boundaries(pred_m: &[f32], gt_m: &[f32], width: usize) -> Option<BoundaryScore> {
    if width == 0 || pred_m.len() != gt_m.len() || !gt_m.len().is_multiple_of(width) {
        return None;
    }
    let mut sum = BoundaryScore::default();
    for (k, &t) in THRESHOLDS.iter().enumerate() {
        let truth = boundaries(gt_m, gt_m, width, t);
        let pred = boundaries(pred_m, gt_m, width, t);
        let (found_r, truth_r) = matched(&truth.right, &pred.right, width);
        let (found_d, truth_d) = matched(&truth.down, &pred.down, width);
        let truths = truth_r + truth_d;
        if truths == 0 {
            // boundaries only thin out as the threshold grows
            if k == 0 {
                return None;
            }
            continue;
        }
        let (right_r, pred_r) = matched(&pred.right, &truth.right, width);
        let (right_d, pred_d) = matched(&pred.down, &truth.down, width);
        let preds = pred_r + pred_d;
        let precision = if preds == 0 { 0.0 } else { (right_r + right_d) as f64 / preds as f64 };
        let recall = (found_r + found_d) as f64 / truths as f64;
        let f1 = if precision + recall > 0.0 { 2.0 * precision * recall / (precision + recall) } else { 0.0 };
        sum.precision += precision;
        sum.recall += recall;
        sum.f1 += f1;
    }
    let k = THRESHOLDS.len() as f64;
    Some(BoundaryScore { precision: sum.precision / k, recall: sum.recall / k, f1: sum.f1 / k })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 16×8 map: 2 m on the left half, `far` m on the right half.
    fn step_map(far: f32, at: usize) -> Vec<f32> {
        (0..16 * 8).map(|i| if i % 16 < at { 2.0 } else { far }).collect()
    }

    #[test]
    fn the_truth_scores_one_and_a_blur_or_a_flat_map_less() {
        let gt = step_map(4.0, 8);
        let s = image_boundaries(&gt, &gt, 16).unwrap();
        assert_eq!((s.precision, s.recall, s.f1), (1.0, 1.0, 1.0));
        // a flat map finds no boundary: recall and F1 0
        let flat = vec![3.0f32; gt.len()];
        assert_eq!(image_boundaries(&flat, &gt, 16).unwrap().f1, 0.0);
        // the doubling spread over 8 pixels: each pair a 9 % step, a boundary at 5 % only,
        // and most of them further than the one-pixel tolerance from the true one
        let ramp: Vec<f32> =
            (0..16 * 8).map(|i| 2.0 * (2f32).powf(((i % 16) as f32 - 3.5).clamp(0.0, 8.0) / 8.0)).collect();
        let r = image_boundaries(&ramp, &gt, 16).unwrap();
        assert!(r.f1 > 0.0 && r.f1 < 0.5 && r.recall <= 0.4 + 1e-9, "{r:?}");
    }

    #[test]
    fn a_step_one_pixel_off_still_counts() {
        let gt = step_map(4.0, 8);
        let shifted = step_map(4.0, 9);
        assert_eq!(image_boundaries(&shifted, &gt, 16).unwrap().f1, 1.0);
        let two_off = step_map(4.0, 10);
        assert_eq!(image_boundaries(&two_off, &gt, 16).unwrap().f1, 0.0);
    }

    #[test]
    fn scale_does_not_matter_and_small_steps_only_count_at_small_thresholds() {
        let gt = step_map(4.0, 8);
        let scaled: Vec<f32> = gt.iter().map(|d| d * 1.7).collect();
        assert_eq!(image_boundaries(&scaled, &gt, 16).unwrap().f1, 1.0);
        // a 12 % step in the prediction is a boundary at 5 and 10 % only
        let weak = step_map(2.24, 8);
        let s = image_boundaries(&weak, &gt, 16).unwrap();
        assert!((s.f1 - 0.4).abs() < 1e-9, "{s:?}");
    }

    #[test]
    fn invalid_ground_truth_and_bad_input() {
        let mut gt = step_map(4.0, 8);
        // ground truth missing on the right: no valid pair crosses the step, nothing to score
        for (i, g) in gt.iter_mut().enumerate() {
            if i % 16 >= 8 {
                *g = 0.0;
            }
        }
        assert!(image_boundaries(&gt, &gt, 16).is_none());
        let gt = step_map(4.0, 8);
        assert!(image_boundaries(&gt[1..], &gt[1..], 16).is_none(), "length not a multiple of the width");
        assert!(image_boundaries(&gt, &gt[..16], 16).is_none(), "sizes differ");
        assert!(image_boundaries(&gt, &gt, 0).is_none());
        // a NaN prediction inside a flat region is a boundary where the truth has none
        let mut pred = gt.clone();
        pred[16 * 4 + 2] = f32::NAN;
        let s = image_boundaries(&pred, &gt, 16).unwrap();
        assert!(s.precision < 1.0 && s.recall == 1.0, "{s:?}");
    }
}
