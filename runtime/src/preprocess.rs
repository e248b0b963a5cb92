//! Frame → model input tensors, and model depth → sensor resolution. Allocation-free:
//! every function writes into a buffer its caller made at init.
//!
//! Resampling is separable in its weights but evaluated per output pixel, so no
//! intermediate buffer (whose size would depend on the sensor resolution) is needed.
//! - shrinking (the usual case, 640×480 → 320×240): exact area averaging; each output
//!   pixel is the coverage-weighted mean of the source pixels under it;
//! - enlarging: bilinear with pixel centres at `i + 0.5`.

use crate::frame::{RgbImage, SparseDepth};

/// Calls `tap(source_index, weight)` for output index `o` of an axis resampled from
/// `src_len` to `dst_len` samples. Weights sum to 1.
#[inline]
fn for_each_tap(o: usize, src_len: usize, dst_len: usize, mut tap: impl FnMut(usize, f32)) {
    let scale = src_len as f64 / dst_len as f64;
    if scale >= 1.0 {
        let start = o as f64 * scale;
        let end = start + scale;
        let first = start.floor() as usize;
        let last = (end.ceil() as usize).min(src_len);
        for i in first..last {
            let covered = end.min(i as f64 + 1.0) - start.max(i as f64);
            if covered > 1e-9 {
                tap(i, (covered / scale) as f32);
            }
        }
    } else {
        let centre = ((o as f64 + 0.5) * scale - 0.5).max(0.0);
        let i0 = (centre.floor() as usize).min(src_len - 1);
        let frac = (centre - i0 as f64) as f32;
        let i1 = (i0 + 1).min(src_len - 1);
        tap(i0, 1.0 - frac);
        if frac > 0.0 {
            tap(i1, frac);
        }
    }
}

/// The source range `[first, last)` an output sample of a shrinking axis covers, or the
/// nearest source sample when enlarging. Used where values must not be blended.
#[inline]
fn footprint(o: usize, src_len: usize, dst_len: usize) -> (usize, usize) {
    let scale = src_len as f64 / dst_len as f64;
    if scale >= 1.0 {
        let first = (o as f64 * scale).floor() as usize;
        let last = (((o + 1) as f64 * scale).ceil() as usize).clamp(first + 1, src_len);
        (first.min(src_len - 1), last)
    } else {
        let nearest = (((o as f64 + 0.5) * scale) as usize).min(src_len - 1);
        (nearest, nearest + 1)
    }
}

/// `(pixel/255 − 0.5)/0.5`, the contract's normalisation.
#[inline]
pub fn normalise(pixel: f32) -> f32 {
    (pixel / 255.0 - 0.5) / 0.5
}

/// Resamples `src` to `dst_w`×`dst_h` and writes it normalised, planar CHW
/// (`out.len() == 3·dst_w·dst_h`, R plane first).
pub fn rgb_to_normalised_chw(src: &RgbImage<'_>, dst_w: usize, dst_h: usize, out: &mut [f32]) {
    let (src_w, src_h) = (src.width as usize, src.height as usize);
    if let Some(k) = integer_ratio(src_w, src_h, dst_w, dst_h) {
        return rgb_box_to_normalised_chw(src, k, dst_w, dst_h, out);
    }
    let plane = dst_w * dst_h;
    let (r_plane, rest) = out.split_at_mut(plane.min(out.len()));
    let (g_plane, b_plane) = rest.split_at_mut(plane.min(rest.len()));
    let mut i = 0;
    for y in 0..dst_h {
        for x in 0..dst_w {
            let mut acc = [0.0f32; 3];
            for_each_tap(y, src_h, dst_h, |sy, wy| {
                let row = src.row(sy);
                for_each_tap(x, src_w, dst_w, |sx, wx| {
                    let w = wy * wx;
                    if let Some(px) = row.get(3 * sx..3 * sx + 3) {
                        for (a, &p) in acc.iter_mut().zip(px) {
                            *a += w * f32::from(p);
                        }
                    }
                });
            });
            for (plane, v) in [&mut *r_plane, &mut *g_plane, &mut *b_plane].into_iter().zip(acc) {
                if let Some(dst) = plane.get_mut(i) {
                    *dst = normalise(v);
                }
            }
            i += 1;
        }
    }
}

/// `Some(k)` when the source is exactly `k` times the destination on both axes (the usual
/// case: 640×480 → 320×240 or 160×120), where area averaging is a plain k×k box.
fn integer_ratio(src_w: usize, src_h: usize, dst_w: usize, dst_h: usize) -> Option<usize> {
    let k = src_w / dst_w.max(1);
    ((1..=16).contains(&k) && dst_w * k == src_w && dst_h * k == src_h).then_some(k)
}

/// The k×k box average with integer sums: the same values as the general area path (up to
/// f32 rounding), several times faster.
fn rgb_box_to_normalised_chw(src: &RgbImage<'_>, k: usize, dst_w: usize, dst_h: usize, out: &mut [f32]) {
    let plane = dst_w * dst_h;
    let (r_plane, rest) = out.split_at_mut(plane.min(out.len()));
    let (g_plane, b_plane) = rest.split_at_mut(plane.min(rest.len()));
    let area = (k * k) as f32;
    for y in 0..dst_h {
        let row_start = y * dst_w;
        for x in 0..dst_w {
            let mut acc = [0u32; 3];
            for sy in y * k..y * k + k {
                let row = src.row(sy);
                if let Some(px) = row.get(3 * x * k..3 * (x * k + k)) {
                    for p in px.chunks_exact(3) {
                        for (a, &v) in acc.iter_mut().zip(p) {
                            *a += u32::from(v);
                        }
                    }
                }
            }
            let i = row_start + x;
            for (plane, sum) in [&mut *r_plane, &mut *g_plane, &mut *b_plane].into_iter().zip(acc) {
                if let Some(dst) = plane.get_mut(i) {
                    // sum/k² is exact in f32 (sum < 2²⁴), so k = 1 gives exactly normalise(pixel)
                    *dst = normalise(sum as f32 / area);
                }
            }
        }
    }
}

/// Downsamples sparse depth to `dst_w`×`dst_h` without ever blending a missing sample
/// into a valid one: each output pixel takes the nearest surface (minimum valid depth)
/// among the samples under it, or 0 when none is valid. Writes `depth_m × input_scale`.
///
/// The minimum, not the mean, because averaging across a depth edge invents a surface
/// that is not there ("flying pixels"), and for obstacle avoidance the near side is the
/// one that matters. Returns the number of valid output pixels.
pub fn sparse_depth_to_input(
    src: &SparseDepth<'_>,
    dst_w: usize,
    dst_h: usize,
    input_scale: f32,
    out: &mut [f32],
) -> u32 {
    let (src_w, src_h) = (src.width as usize, src.height as usize);
    let mut valid = 0;
    let mut cells = out.iter_mut();
    for y in 0..dst_h {
        let (y0, y1) = footprint(y, src_h, dst_h);
        for x in 0..dst_w {
            let (x0, x1) = footprint(x, src_w, dst_w);
            let mut nearest = f32::INFINITY;
            for sy in y0..y1 {
                for sx in x0..x1 {
                    if let Some(d) = src.metres_at(sx, sy) {
                        nearest = nearest.min(d);
                    }
                }
            }
            let value = if nearest.is_finite() {
                valid += 1;
                nearest * input_scale
            } else {
                0.0
            };
            if let Some(cell) = cells.next() {
                *cell = value;
            }
        }
    }
    valid
}

/// Resamples a single-channel plane (`src_w`×`src_h`, row-major) to `dst_w`×`dst_h`
/// (area when shrinking, bilinear when enlarging). Used for depth at sensor resolution.
pub fn resample_plane(src: &[f32], src_w: usize, src_h: usize, dst: &mut [f32], dst_w: usize, dst_h: usize) {
    let mut cells = dst.iter_mut();
    for y in 0..dst_h {
        for x in 0..dst_w {
            let mut acc = 0.0f32;
            for_each_tap(y, src_h, dst_h, |sy, wy| {
                for_each_tap(x, src_w, dst_w, |sx, wx| {
                    acc += wy * wx * src.get(sy * src_w + sx).copied().unwrap_or(0.0);
                });
            });
            if let Some(cell) = cells.next() {
                *cell = acc;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn taps(o: usize, src: usize, dst: usize) -> Vec<(usize, f32)> {
        let mut v = Vec::new();
        for_each_tap(o, src, dst, |i, w| v.push((i, w)));
        v
    }

    #[test]
    fn taps_sum_to_one_for_any_ratio() {
        for (src, dst) in [(640, 320), (480, 240), (640, 160), (641, 320), (100, 7), (7, 100), (5, 5), (1, 9)] {
            for o in 0..dst {
                let t = taps(o, src, dst);
                let sum: f32 = t.iter().map(|(_, w)| w).sum();
                assert!((sum - 1.0).abs() < 1e-5, "{src}->{dst} o={o}: {t:?}");
                assert!(t.iter().all(|&(i, _)| i < src), "{src}->{dst} o={o}: {t:?}");
            }
        }
    }

    #[test]
    fn halving_is_a_two_by_two_box() {
        assert_eq!(taps(3, 640, 320), vec![(6, 0.5), (7, 0.5)]);
        assert_eq!(taps(0, 5, 5), vec![(0, 1.0)]);
    }

    #[test]
    fn footprints_tile_the_source() {
        for (src, dst) in [(640, 320), (480, 240), (641, 320), (100, 7)] {
            assert_eq!(footprint(0, src, dst).0, 0);
            assert_eq!(footprint(dst - 1, src, dst).1, src);
            for o in 1..dst {
                assert!(footprint(o, src, dst).0 <= footprint(o - 1, src, dst).1);
            }
        }
        assert_eq!(footprint(9, 5, 10), (4, 5));
    }

    #[test]
    fn box_fast_path_equals_the_general_area_path() {
        let (w, h) = (24usize, 18usize);
        let data: Vec<u8> = (0..w * h * 3).map(|i| ((i * 37) % 251) as u8).collect();
        let img = RgbImage::packed(&data, w as u32, h as u32);
        for k in [1usize, 2, 3] {
            let (dw, dh) = (w / k, h / k);
            let mut fast = vec![0.0f32; 3 * dw * dh];
            rgb_to_normalised_chw(&img, dw, dh, &mut fast);
            // the general path, forced: taps per pixel
            let mut general = vec![0.0f32; 3 * dw * dh];
            let plane = dw * dh;
            for y in 0..dh {
                for x in 0..dw {
                    let mut acc = [0.0f32; 3];
                    for_each_tap(y, h, dh, |sy, wy| {
                        for_each_tap(x, w, dw, |sx, wx| {
                            for c in 0..3 {
                                acc[c] += wy * wx * f32::from(data[3 * (sy * w + sx) + c]);
                            }
                        })
                    });
                    for c in 0..3 {
                        general[c * plane + y * dw + x] = normalise(acc[c]);
                    }
                }
            }
            let max = fast.iter().zip(&general).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(max < 1e-5, "k={k}: {max}");
        }
    }

    #[test]
    fn normalisation_values() {
        assert_eq!(normalise(0.0), -1.0);
        assert_eq!(normalise(255.0), 1.0);
        assert!((normalise(127.5)).abs() < 1e-7);
        assert!((normalise(51.0) - (51.0 / 255.0 - 0.5) / 0.5).abs() < 1e-7);
    }
}
