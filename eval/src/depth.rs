//! Depth metrics, KITTI depth-completion devkit convention, and the boundary score beside
//! them.

use crate::boundary::{image_boundaries, BoundaryScore};

/// Errors of one image, or means over images.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DepthErrors {
    /// Root mean squared error, mm.
    pub rmse_mm: f64,
    /// Mean absolute error, mm.
    pub mae_mm: f64,
    /// RMSE of inverse depth, 1/km.
    pub irmse_per_km: f64,
    /// MAE of inverse depth, 1/km.
    pub imae_per_km: f64,
    /// Pixels evaluated (valid ground truth) — summed over images for means.
    pub pixels: u64,
    /// Images averaged (1 for one image).
    pub images: u64,
    /// Depth-boundary score ([`crate::boundary`]): of the image when its size was given and
    /// its ground truth has boundaries; for means, over the images that had one.
    pub boundaries: Option<BoundaryScore>,
}

/// Predictions below this are raised to it for the inverse metrics (1/0 is undefined);
/// the devkit expects strictly positive predictions.
pub const MIN_PREDICTION_M: f64 = 1e-3;

/// Errors of `pred_m` against `gt_m` (metres, same layout) on pixels where the ground truth
/// is a positive finite number. A prediction that is not finite counts as 0 m (the worst
/// answer, not a skipped pixel). `None` when no pixel has valid ground truth.
pub fn image_errors(pred_m: &[f32], gt_m: &[f32]) -> Option<DepthErrors> {
    let (mut se, mut ae, mut ise, mut iae, mut n) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0u64);
    for (&p, &g) in pred_m.iter().zip(gt_m) {
        if !(g.is_finite() && g > 0.0) {
            continue;
        }
        let p = if p.is_finite() { f64::from(p) } else { 0.0 };
        let g = f64::from(g);
        let e = (p - g).abs() * 1000.0; // mm
        se += e * e;
        ae += e;
        let ie = (1.0 / p.max(MIN_PREDICTION_M) - 1.0 / g).abs() * 1000.0; // 1/km
        ise += ie * ie;
        iae += ie;
        n += 1;
    }
    (n > 0).then(|| {
        let k = n as f64;
        DepthErrors {
            rmse_mm: (se / k).sqrt(),
            mae_mm: ae / k,
            irmse_per_km: (ise / k).sqrt(),
            imae_per_km: iae / k,
            pixels: n,
            images: 1,
            boundaries: None,
        }
    })
}

/// [`image_errors`] with the boundary score of the image, `width` pixels a row.
pub fn image_errors_2d(pred_m: &[f32], gt_m: &[f32], width: usize) -> Option<DepthErrors> {
    image_errors(pred_m, gt_m).map(|e| DepthErrors { boundaries: image_boundaries(pred_m, gt_m, width), ..e })
}

/// Running mean over images (each image weighs the same, as in the devkit).
#[derive(Debug, Clone, Copy, Default)]
pub struct DepthMean {
    sum: DepthErrors,
    boundary_sum: BoundaryScore,
    boundary_images: u64,
}

impl DepthMean {
    /// Adds one image's errors.
    pub fn add(&mut self, e: &DepthErrors) {
        self.sum.rmse_mm += e.rmse_mm;
        self.sum.mae_mm += e.mae_mm;
        self.sum.irmse_per_km += e.irmse_per_km;
        self.sum.imae_per_km += e.imae_per_km;
        self.sum.pixels += e.pixels;
        self.sum.images += 1;
        if let Some(b) = e.boundaries {
            self.boundary_sum.precision += b.precision;
            self.boundary_sum.recall += b.recall;
            self.boundary_sum.f1 += b.f1;
            self.boundary_images += 1;
        }
    }

    /// The means so far (`None` before any image).
    pub fn mean(&self) -> Option<DepthErrors> {
        let k = self.sum.images as f64;
        (self.sum.images > 0).then(|| DepthErrors {
            rmse_mm: self.sum.rmse_mm / k,
            mae_mm: self.sum.mae_mm / k,
            irmse_per_km: self.sum.irmse_per_km / k,
            imae_per_km: self.sum.imae_per_km / k,
            boundaries: (self.boundary_images > 0).then(|| {
                let b = self.boundary_images as f64;
                BoundaryScore {
                    precision: self.boundary_sum.precision / b,
                    recall: self.boundary_sum.recall / b,
                    f1: self.boundary_sum.f1 / b,
                }
            }),
            ..self.sum
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_errors() {
        let gt = [2.0f32, 4.0, 0.0, f32::NAN];
        let pred = [2.1f32, 3.9, 9.0, 9.0];
        let e = image_errors(&pred, &gt).unwrap();
        assert_eq!(e.pixels, 2);
        assert!((e.rmse_mm - 100.0).abs() < 1e-3 && (e.mae_mm - 100.0).abs() < 1e-3);
        let i1 = (1.0 / 2.1 - 1.0 / 2.0f64).abs() * 1000.0;
        let i2 = (1.0 / 3.9 - 1.0 / 4.0f64).abs() * 1000.0;
        assert!((e.imae_per_km - (i1 + i2) / 2.0).abs() < 1e-3);
        assert!((e.irmse_per_km - ((i1 * i1 + i2 * i2) / 2.0).sqrt()).abs() < 1e-3);
        assert!(image_errors(&pred, &[0.0; 4]).is_none());
        // a NaN prediction is scored as 0 m, not skipped
        let e = image_errors(&[f32::NAN], &[3.0]).unwrap();
        assert!((e.mae_mm - 3000.0).abs() < 1e-9);
    }

    #[test]
    fn mean_weighs_images_equally() {
        let mut m = DepthMean::default();
        m.add(&image_errors(&[1.1], &[1.0]).unwrap());
        m.add(&image_errors(&[1.3, 1.3, 1.3], &[1.0, 1.0, 1.0]).unwrap());
        let mean = m.mean().unwrap();
        assert!((mean.mae_mm - 200.0).abs() < 1e-3);
        assert_eq!((mean.images, mean.pixels), (2, 4));
        assert!(mean.boundaries.is_none(), "no image had a boundary score");
    }

    #[test]
    fn boundary_scores_average_over_the_images_that_have_one() {
        // 4×2 images: a 2 m | 4 m step scored against itself (F1 1) and against a flat map
        // (F1 0); a third image without any step has no boundary score
        let gt = [2.0f32, 2.0, 4.0, 4.0, 2.0, 2.0, 4.0, 4.0];
        let mut m = DepthMean::default();
        m.add(&image_errors_2d(&gt, &gt, 4).unwrap());
        m.add(&image_errors_2d(&[3.0; 8], &gt, 4).unwrap());
        let flat = image_errors_2d(&[3.0; 8], &[3.0; 8], 4).unwrap();
        assert!(flat.boundaries.is_none());
        m.add(&flat);
        let mean = m.mean().unwrap();
        assert_eq!(mean.images, 3);
        assert!((mean.boundaries.unwrap().f1 - 0.5).abs() < 1e-12, "{mean:?}");
    }
}
