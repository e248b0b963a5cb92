//! Classical depth completion: what a learned model must beat. All take sparse depth in
//! metres (0 or non-finite = missing), row-major `w`×`h`, and return dense depth.

/// A row-major depth image.
#[derive(Debug, Clone, Copy)]
pub struct Sparse<'a> {
    /// Samples, metres; ≤ 0 or non-finite = missing.
    pub depth_m: &'a [f32],
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
}

impl Sparse<'_> {
    fn valid(&self, i: usize) -> bool {
        let d = self.depth_m[i];
        d.is_finite() && d > 0.0
    }
}

/// Exact 1-D squared distance transform of `f` (lower envelope of parabolas, Felzenszwalb &
/// Huttenlocher 2012), also returning for each position the index that attains it.
fn distance_1d(f: &[f64], d: &mut [f64], arg: &mut [usize]) {
    let n = f.len();
    let mut v = vec![0usize; n];
    let mut z = vec![0f64; n + 1];
    let mut k = 0usize;
    let first = f.iter().position(|x| x.is_finite());
    let Some(first) = first else {
        d.fill(f64::INFINITY);
        return;
    };
    v[0] = first;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in first + 1..n {
        if !f[q].is_finite() {
            continue;
        }
        loop {
            let p = v[k];
            let s = ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * (q as f64 - p as f64));
            if s <= z[k] && k > 0 {
                k -= 1;
                continue;
            }
            if s <= z[k] {
                // k == 0 and the new parabola dominates everywhere
                v[0] = q;
                z[1] = f64::INFINITY;
                break;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    let mut k = 0;
    for q in 0..n {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        d[q] = (q as f64 - p as f64).powi(2) + f[p];
        arg[q] = p;
    }
}

/// Nearest-neighbour fill: every pixel takes the value of the nearest valid sample
/// (Euclidean distance in pixels; exact, via a distance transform with feature indices).
/// All zeros when there is no sample.
pub fn nearest_fill(s: Sparse<'_>) -> Vec<f32> {
    let (w, h) = (s.width, s.height);
    // columns: nearest valid row in the same column
    let mut g = vec![f64::INFINITY; w * h];
    let mut row_of = vec![0usize; w * h];
    let (mut f, mut d, mut arg) = (vec![0.0; h], vec![0.0; h], vec![0usize; h]);
    for x in 0..w {
        for (y, fy) in f.iter_mut().enumerate() {
            *fy = if s.valid(y * w + x) { 0.0 } else { f64::INFINITY };
        }
        distance_1d(&f, &mut d, &mut arg);
        for y in 0..h {
            g[y * w + x] = d[y];
            row_of[y * w + x] = arg[y];
        }
    }
    // rows: nearest column given the column distances
    let mut out = vec![0.0f32; w * h];
    let (mut d, mut arg) = (vec![0.0; w], vec![0usize; w]);
    for y in 0..h {
        let f = &g[y * w..(y + 1) * w];
        distance_1d(f, &mut d, &mut arg);
        for x in 0..w {
            if d[x].is_finite() {
                let sx = arg[x];
                let sy = row_of[y * w + sx];
                out[y * w + x] = s.depth_m[sy * w + sx];
            }
        }
    }
    out
}

/// k-nearest-neighbour median: every pixel takes the median of the `k` nearest valid samples
/// (robust to single outliers, unlike [`nearest_fill`]). Uses a grid of 8×8-pixel cells.
pub fn knn_median(s: Sparse<'_>, k: usize) -> Vec<f32> {
    const CELL: usize = 8;
    let (w, h) = (s.width, s.height);
    let (gw, gh) = (w.div_ceil(CELL), h.div_ceil(CELL));
    let mut cells: Vec<Vec<(u32, u32, f32)>> = vec![Vec::new(); gw * gh];
    let mut total = 0;
    for y in 0..h {
        for x in 0..w {
            if s.valid(y * w + x) {
                cells[(y / CELL) * gw + x / CELL].push((x as u32, y as u32, s.depth_m[y * w + x]));
                total += 1;
            }
        }
    }
    let k = k.clamp(1, total.max(1));
    let mut out = vec![0.0f32; w * h];
    if total == 0 {
        return out;
    }
    let mut best: Vec<(u64, f32)> = Vec::with_capacity(k + 1);
    for y in 0..h {
        for x in 0..w {
            best.clear();
            let (cx, cy) = (x / CELL, y / CELL);
            for ring in 0..gw.max(gh) {
                // every cell at Chebyshev distance `ring` from the pixel's cell
                let (x0, x1) = (cx.saturating_sub(ring), (cx + ring).min(gw - 1));
                let (y0, y1) = (cy.saturating_sub(ring), (cy + ring).min(gh - 1));
                for gy in y0..=y1 {
                    for gx in x0..=x1 {
                        if gx.abs_diff(cx) != ring && gy.abs_diff(cy) != ring {
                            continue;
                        }
                        for &(sx, sy, v) in &cells[gy * gw + gx] {
                            let d2 = (sx as i64 - x as i64).pow(2) as u64 + (sy as i64 - y as i64).pow(2) as u64;
                            let pos = best.partition_point(|(bd, _)| *bd <= d2);
                            if pos < k {
                                best.insert(pos, (d2, v));
                                best.truncate(k);
                            }
                        }
                    }
                }
                // samples beyond this ring are at least `ring·CELL` pixels away
                let bound = (ring * CELL) as u64;
                if best.len() == k && best.last().is_some_and(|(d2, _)| *d2 <= bound * bound) {
                    break;
                }
            }
            let mut values: Vec<f32> = best.iter().map(|(_, v)| *v).collect();
            values.sort_by(|a, b| a.total_cmp(b));
            let m = values.len();
            out[y * w + x] = if m % 2 == 1 { values[m / 2] } else { 0.5 * (values[m / 2 - 1] + values[m / 2]) };
        }
    }
    out
}

/// Grey-level dilation (max) with a boolean `kernel` of odd side; out-of-image pixels are
/// ignored (OpenCV's default border for dilation).
fn dilate(img: &[f32], w: usize, h: usize, kernel: &[bool], side: usize) -> Vec<f32> {
    let r = side / 2;
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut m = f32::NEG_INFINITY;
            for ky in 0..side {
                let Some(sy) = (y + ky).checked_sub(r).filter(|v| *v < h) else { continue };
                for kx in 0..side {
                    if !kernel[ky * side + kx] {
                        continue;
                    }
                    if let Some(sx) = (x + kx).checked_sub(r).filter(|v| *v < w) {
                        m = m.max(img[sy * w + sx]);
                    }
                }
            }
            out[y * w + x] = m;
        }
    }
    out
}

fn erode(img: &[f32], w: usize, h: usize, kernel: &[bool], side: usize) -> Vec<f32> {
    let neg: Vec<f32> = img.iter().map(|v| -v).collect();
    dilate(&neg, w, h, kernel, side).into_iter().map(|v| -v).collect()
}

/// Square max filter of side `side`, separable (rows then columns).
fn dilate_square(img: &[f32], w: usize, h: usize, side: usize) -> Vec<f32> {
    let r = side / 2;
    let mut tmp = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let (a, b) = (x.saturating_sub(r), (x + r).min(w - 1));
            tmp[y * w + x] = img[y * w + a..=y * w + b].iter().copied().fold(f32::NEG_INFINITY, f32::max);
        }
    }
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        let (a, b) = (y.saturating_sub(r), (y + r).min(h - 1));
        for x in 0..w {
            out[y * w + x] = (a..=b).map(|yy| tmp[yy * w + x]).fold(f32::NEG_INFINITY, f32::max);
        }
    }
    out
}

fn median_5x5(img: &[f32], w: usize, h: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; w * h];
    let mut v = [0.0f32; 25];
    for y in 0..h {
        for x in 0..w {
            let mut n = 0;
            for dy in -2i64..=2 {
                for dx in -2i64..=2 {
                    // replicated border, as OpenCV's medianBlur
                    let sy = (y as i64 + dy).clamp(0, h as i64 - 1) as usize;
                    let sx = (x as i64 + dx).clamp(0, w as i64 - 1) as usize;
                    v[n] = img[sy * w + sx];
                    n += 1;
                }
            }
            v.sort_by(|a, b| a.total_cmp(b));
            out[y * w + x] = v[12];
        }
    }
    out
}

fn gaussian_5x5(img: &[f32], w: usize, h: usize) -> Vec<f32> {
    // OpenCV's 5-tap kernel for sigma = 0: [1 4 6 4 1]/16, reflect-101 border
    const K: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];
    let reflect = |i: i64, n: usize| -> usize {
        let n = n as i64;
        let mut i = i;
        if n == 1 {
            return 0;
        }
        while i < 0 || i >= n {
            i = if i < 0 { -i } else { 2 * n - 2 - i };
        }
        i as usize
    };
    let mut tmp = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            tmp[y * w + x] = (0..5).map(|t| K[t] * img[y * w + reflect(x as i64 + t as i64 - 2, w)]).sum();
        }
    }
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            out[y * w + x] = (0..5).map(|t| K[t] * tmp[reflect(y as i64 + t as i64 - 2, h) * w + x]).sum();
        }
    }
    out
}

fn diamond5() -> Vec<bool> {
    (0..25usize).map(|i| (i % 5).abs_diff(2) + (i / 5).abs_diff(2) <= 2).collect()
}

/// IP-Basic-style completion (Ku, Harakeh, Waslander 2018, "fill_in_fast" with Gaussian
/// blur, no top extrapolation): invert depth (`max_depth_m − d`) so that dilation prefers
/// near surfaces, dilate with a 5×5 diamond, close with a 5×5 square, fill holes from a 7×7
/// and then a 31×31 dilation, 5×5 median, 5×5 Gaussian on valid pixels, invert back.
/// `max_depth_m` must exceed every depth (IP-Basic uses 100 m).
pub fn ip_basic(s: Sparse<'_>, max_depth_m: f32) -> Vec<f32> {
    let (w, h) = (s.width, s.height);
    let mut d: Vec<f32> =
        (0..w * h).map(|i| if s.valid(i) && s.depth_m[i] > 0.1 { max_depth_m - s.depth_m[i] } else { 0.0 }).collect();
    let full5 = vec![true; 25];
    d = dilate(&d, w, h, &diamond5(), 5);
    d = erode(&dilate(&d, w, h, &full5, 5), w, h, &full5, 5); // closing
    let fill = |d: &mut Vec<f32>, side: usize| {
        let dilated = dilate_square(d, w, h, side);
        for (v, dv) in d.iter_mut().zip(dilated) {
            if *v < 0.1 {
                *v = dv;
            }
        }
    };
    fill(&mut d, 7);
    fill(&mut d, 31);
    d = median_5x5(&d, w, h);
    let blurred = gaussian_5x5(&d, w, h);
    for (v, b) in d.iter_mut().zip(blurred) {
        if *v > 0.1 {
            *v = b;
        }
    }
    d.into_iter().map(|v| if v > 0.1 { max_depth_m - v } else { 0.0 }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plane(w: usize, h: usize) -> Vec<f32> {
        (0..w * h).map(|i| 2.0 + 0.01 * (i % w) as f32 + 0.02 * (i / w) as f32).collect()
    }

    fn sparse_of(dense: &[f32], every: usize) -> Vec<f32> {
        dense.iter().enumerate().map(|(i, &d)| if (i * 7919) % every == 0 { d } else { 0.0 }).collect()
    }

    #[test]
    fn nearest_fill_is_exact() {
        let (w, h) = (37, 23);
        let mut s = vec![0.0f32; w * h];
        s[5 * w + 3] = 1.0;
        s[20 * w + 30] = 2.0;
        s[0] = 3.0;
        let out = nearest_fill(Sparse { depth_m: &s, width: w, height: h });
        let samples = [(3usize, 5usize, 1.0f32), (30, 20, 2.0), (0, 0, 3.0)];
        for y in 0..h {
            for x in 0..w {
                let d2 = |(sx, sy, _): &(usize, usize, f32)| (sx.abs_diff(x).pow(2) + sy.abs_diff(y).pow(2)) as u64;
                let best = samples.iter().map(d2).min().unwrap();
                let ok: Vec<f32> = samples.iter().filter(|s| d2(s) == best).map(|s| s.2).collect();
                assert!(ok.contains(&out[y * w + x]), "({x},{y}) got {} expected one of {ok:?}", out[y * w + x]);
            }
        }
        assert!(nearest_fill(Sparse { depth_m: &[0.0; 4], width: 2, height: 2 }).iter().all(|v| *v == 0.0));
    }

    #[test]
    fn nearest_fill_matches_brute_force_on_random_samples() {
        let (w, h) = (53, 41);
        let mut state = 12345u64;
        let mut s = vec![0.0f32; w * h];
        for v in s.iter_mut() {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            if (state >> 33).is_multiple_of(23) {
                *v = 1.0 + ((state >> 40) % 1000) as f32 / 100.0;
            }
        }
        let out = nearest_fill(Sparse { depth_m: &s, width: w, height: h });
        let samples: Vec<(usize, usize, f32)> =
            (0..w * h).filter(|&i| s[i] > 0.0).map(|i| (i % w, i / w, s[i])).collect();
        for y in 0..h {
            for x in 0..w {
                let d2 = |&(sx, sy, _): &(usize, usize, f32)| sx.abs_diff(x).pow(2) + sy.abs_diff(y).pow(2);
                let best = samples.iter().map(d2).min().unwrap();
                assert!(samples.iter().any(|smp| d2(smp) == best && smp.2 == out[y * w + x]), "({x},{y})");
            }
        }
        // kNN with k = 1 is the nearest sample too (ties aside, the distance is the same)
        let k1 = knn_median(Sparse { depth_m: &s, width: w, height: h }, 1);
        for y in 0..h {
            for x in 0..w {
                let d2 = |&(sx, sy, _): &(usize, usize, f32)| sx.abs_diff(x).pow(2) + sy.abs_diff(y).pow(2);
                let best = samples.iter().map(d2).min().unwrap();
                assert!(samples.iter().any(|smp| d2(smp) == best && smp.2 == k1[y * w + x]), "k=1 ({x},{y})");
            }
        }
    }

    #[test]
    fn knn_median_rejects_a_single_outlier() {
        let (w, h) = (40, 30);
        let dense = plane(w, h);
        let mut s = sparse_of(&dense, 9);
        let i = 15 * w + 20;
        s[i] = 50.0; // outlier
        let out = knn_median(Sparse { depth_m: &s, width: w, height: h }, 5);
        assert!((out[i] - dense[i]).abs() < 0.1, "{}", out[i]);
        let nn = nearest_fill(Sparse { depth_m: &s, width: w, height: h });
        assert_eq!(nn[i], 50.0);
    }

    #[test]
    fn ip_basic_recovers_a_plane() {
        let (w, h) = (64, 48);
        let dense = plane(w, h);
        let s = sparse_of(&dense, 14);
        let out = ip_basic(Sparse { depth_m: &s, width: w, height: h }, 100.0);
        let mae: f32 = out.iter().zip(&dense).map(|(a, b)| (a - b).abs()).sum::<f32>() / dense.len() as f32;
        assert!(out.iter().all(|v| *v > 0.0), "holes left");
        assert!(mae < 0.05, "mae {mae}");
        // dilation of inverted depth prefers the nearer surface at an edge
        let mut s = vec![0.0f32; 9 * 9];
        s[4 * 9 + 3] = 1.0;
        s[4 * 9 + 5] = 5.0;
        let out = ip_basic(Sparse { depth_m: &s, width: 9, height: 9 }, 100.0);
        assert!(out[4 * 9 + 4] < 2.0);
    }
}
