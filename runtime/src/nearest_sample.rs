//! The nearest valid sample of every pixel within [`REACH`] pixels, streamed row by row
//! (docs/design.md §4, "Samples at sensor resolution": the hole fill of dense input).
//!
//! Exact Euclidean distance within the reach, in two separable steps: per column the nearest
//! sample at most [`REACH`] rows away, then per row the least `dx² + dy²` over the columns at
//! most [`REACH`] away. Ties go to the sample above, then to the smaller |dx|, then to the
//! left: training's copy (`train/dfinenet_train/pass_through.py`) takes the same order, so both
//! pick the same sample.
//!
//! The column step needs the rows below a pixel before the pixel's own row is answered: rows
//! are pushed into a ring [`REACH`] ahead of the row asked for; the nearest sample above is a
//! running state per column. Both steps take [`LANES`] pixels at a time and stop looking as
//! soon as no farther candidate can be nearer for any of them, so inside dense samples a pixel
//! costs a step or two and only holes cost more. Memory: `REACH + 1` rows of samples and a few
//! rows, made once for the widest sensor; a frame allocates nothing.

/// How far a pixel looks for its nearest sample, in pixels.
pub const REACH: usize = 16;
/// Rows of samples kept: the row asked for and the `REACH` pushed below it.
const RING: usize = REACH + 1;
/// Pixels taken together (one AVX2 vector of f32); rows are padded to a multiple of it with
/// columns of no sample.
const LANES: usize = 8;
/// Rows to the nearest sample where none lies within [`REACH`].
const OUT: f32 = (REACH + 1) as f32;
/// The squared distance of "no sample within reach".
const FAR: f32 = f32::INFINITY;

/// The map's buffers and its place in the frame (see the module's documentation).
pub struct NearestSample {
    max_width: usize,
    width: usize,
    /// `width` rounded up to [`LANES`]: the row length every buffer is walked with.
    padded: usize,
    /// Rows pushed so far this frame.
    pushed: usize,
    /// `RING` rows of `padded` samples (metres, 0 = none), row `r` in slot `r % RING`.
    ring: Vec<f32>,
    /// Per column: rows up from the row last asked for to its nearest sample at or above it
    /// (at most [`OUT`]), and that sample's value.
    above_rows: Vec<f32>,
    above_values: Vec<f32>,
    /// The column step's answer for the row asked for, `REACH` entries of no sample each side:
    /// squared distance in rows (`FAR` if none within reach) and value.
    column_d2: Vec<f32>,
    column_values: Vec<f32>,
    /// The answer: squared distance in pixels (`FAR` if none within reach) and value.
    d2: Vec<f32>,
    values: Vec<f32>,
}

impl NearestSample {
    /// Buffers for rows up to `max_width` pixels wide (the pass-through makes them for its widest
    /// sensor).
    pub(crate) fn with_max_width(max_width: usize) -> Self {
        let padded = max_width.next_multiple_of(LANES);
        Self {
            max_width,
            width: 0,
            padded: 0,
            pushed: 0,
            ring: vec![0.0; RING * padded],
            above_rows: vec![OUT; padded],
            above_values: vec![0.0; padded],
            column_d2: vec![FAR; padded + 2 * REACH],
            column_values: vec![0.0; padded + 2 * REACH],
            d2: vec![FAR; padded],
            values: vec![0.0; padded],
        }
    }

    /// Starts a frame of rows `width` pixels wide (at most the width made for; a wider frame
    /// gets a map of no samples).
    pub fn start(&mut self, width: usize) {
        self.width = if width <= self.max_width { width } else { 0 };
        self.padded = self.width.next_multiple_of(LANES);
        self.pushed = 0;
        self.above_rows.get_mut(..self.padded).unwrap_or(&mut []).fill(OUT);
        // a wider frame before may have answered where this one's right margin lies
        self.column_d2.get_mut(REACH + self.padded..).unwrap_or(&mut []).fill(FAR);
    }

    /// Rows pushed so far this frame.
    pub fn pushed(&self) -> usize {
        self.pushed
    }

    /// Pushes the next row's samples (metres, 0 = none), written by `fill` straight into the
    /// ring's slot of `start`'s width. A row may be asked for once the `REACH` rows below it
    /// (or all the frame's rows) are pushed.
    #[inline(always)]
    pub fn push_row(&mut self, fill: impl FnOnce(&mut [f32])) {
        let (w, p) = (self.width, self.padded);
        let slot = (self.pushed % RING) * p;
        self.pushed += 1;
        let Some(row) = self.ring.get_mut(slot..slot + p) else { return };
        let (own, pad) = row.split_at_mut(w.min(p));
        fill(own);
        pad.fill(0.0);
    }

    /// Row `y`'s nearest samples: (squared distance in pixels, `f32::INFINITY` where none lies
    /// within [`REACH`]; value). Rows are asked for in order.
    #[allow(clippy::indexing_slicing)] // every buffer holds `RING` or one padded row and is cut to it first
    #[inline(always)]
    pub fn row(&mut self, y: usize) -> (&[f32], &[f32]) {
        let (w, p) = (self.width, self.padded);
        if w == 0 || self.pushed <= y {
            return (&[], &[]);
        }
        // the rows below that are pushed
        let below = (self.pushed - 1 - y).min(REACH);
        let ring = &self.ring[..RING * p];
        let own = (y % RING) * p;
        let (above_rows, above_values) = (&mut self.above_rows[..p], &mut self.above_values[..p]);
        let column_d2 = &mut self.column_d2[REACH..REACH + p];
        let column_values = &mut self.column_values[REACH..REACH + p];
        for x in (0..p).step_by(LANES) {
            let lanes = x..x + LANES;
            let samples = &ring[own + x..own + x + LANES];
            let (rows, values) = (&mut above_rows[lanes.clone()], &mut above_values[lanes.clone()]);
            let mut best = [0.0f32; LANES];
            let mut value = [0.0f32; LANES];
            for k in 0..LANES {
                let here = samples[k] > 0.0;
                rows[k] = if here { 0.0 } else { (rows[k] + 1.0).min(OUT) };
                values[k] = if here { samples[k] } else { values[k] };
                (best[k], value[k]) = (rows[k], values[k]);
            }
            // a sample `down` rows below is taken only if strictly nearer (ties go above)
            for down in 1..=below {
                let rows_down = down as f32;
                if !any_above(&best, rows_down) {
                    break;
                }
                let slot = ((y + down) % RING) * p + x;
                let samples = &ring[slot..slot + LANES];
                for k in 0..LANES {
                    let nearer = samples[k] > 0.0 && rows_down < best[k];
                    best[k] = if nearer { rows_down } else { best[k] };
                    value[k] = if nearer { samples[k] } else { value[k] };
                }
            }
            for k in 0..LANES {
                column_d2[x + k] = if best[k] <= REACH as f32 { best[k] * best[k] } else { FAR };
                column_values[x + k] = value[k];
            }
        }
        nearest_across(
            &self.column_d2[..p + 2 * REACH],
            &self.column_values[..p + 2 * REACH],
            &mut self.d2[..p],
            &mut self.values[..p],
        );
        (&self.d2[..w], &self.values[..w])
    }
}

/// Whether any of `values` is greater than `bound` (without a branch per value, so that it
/// stays one vector compare).
#[inline(always)]
fn any_above(values: &[f32], bound: f32) -> bool {
    values.iter().fold(false, |any, &v| any | (v > bound))
}

/// The row step: `d2[x]`, `values[x]` = the least `column_d2[x + dx] + dx²` over |dx| ≤ REACH
/// and its value, `dx` tried as 0, −1, +1, −2, +2, … with a strict `<` (the first least wins).
/// `column_*` hold `REACH` entries of no sample each side of the row's `d2.len()` (a multiple
/// of [`LANES`]).
///
/// A group of pixels stops at the first |dx| whose dx² is no less than every one's least so far
/// (no later candidate can be strictly less), and a group with no sample within reach of any of
/// its columns keeps "none" without a step (a ToF camera's out-of-range wall).
#[allow(clippy::indexing_slicing)] // `column_*` are `d2.len() + 2·REACH` long, `values` as `d2`
#[inline(always)]
fn nearest_across(column_d2: &[f32], column_values: &[f32], d2: &mut [f32], values: &mut [f32]) {
    let n = d2.len();
    d2.copy_from_slice(&column_d2[REACH..REACH + n]);
    values.copy_from_slice(&column_values[REACH..REACH + n]);
    for x in (0..n).step_by(LANES) {
        // columns x − REACH … x + LANES + REACH of the row are at column_*[x …]
        if !column_d2[x..x + LANES + 2 * REACH].iter().fold(false, |any, &c| any | (c < FAR)) {
            continue;
        }
        let (best, value) = (&mut d2[x..x + LANES], &mut values[x..x + LANES]);
        for step in 1..=REACH {
            let offset = (step * step) as f32;
            if !any_above(best, offset) {
                break;
            }
            for start in [x + REACH - step, x + REACH + step] {
                let (cd, cv) = (&column_d2[start..start + LANES], &column_values[start..start + LANES]);
                for k in 0..LANES {
                    let candidate = cd[k] + offset;
                    let nearer = candidate < best[k];
                    best[k] = if nearer { candidate } else { best[k] };
                    value[k] = if nearer { cv[k] } else { value[k] };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every row's answer for a `w × h` plane of samples (0 = none).
    fn map(samples: &[f32], w: usize, h: usize) -> (Vec<f32>, Vec<f32>) {
        map_with(&mut NearestSample::with_max_width(64), samples, w, h)
    }

    fn map_with(nearest: &mut NearestSample, samples: &[f32], w: usize, h: usize) -> (Vec<f32>, Vec<f32>) {
        nearest.start(w);
        let (mut d2, mut values) = (Vec::new(), Vec::new());
        for y in 0..h {
            while nearest.pushed() < h && nearest.pushed() <= y + REACH {
                let r = nearest.pushed();
                nearest.push_row(|row| row.copy_from_slice(&samples[r * w..(r + 1) * w]));
            }
            let (d, v) = nearest.row(y);
            d2.extend_from_slice(d);
            values.extend_from_slice(v);
        }
        (d2, values)
    }

    /// The same by brute force over every sample, ties broken as the module says.
    fn brute_force(samples: &[f32], w: usize, h: usize) -> (Vec<f32>, Vec<f32>) {
        let mut d2 = vec![FAR; w * h];
        let mut values = vec![0.0; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut best: Option<(i64, i64, i64, f32)> = None; // (d², dy rank, dx rank, value)
                for sy in 0..h {
                    for sx in 0..w {
                        let s = samples[sy * w + sx];
                        let (dy, dx) = (sy as i64 - y as i64, sx as i64 - x as i64);
                        if s <= 0.0 || dy.abs() > REACH as i64 || dx.abs() > REACH as i64 {
                            continue;
                        }
                        // the column step keeps one sample per column: nearest, above first;
                        // the row step then takes the least d², smaller |dx| first, left first
                        let rank = |d: i64| 2 * d.abs() + i64::from(d > 0);
                        let key = (dx * dx + dy * dy, rank(dy), rank(dx), s);
                        let column_best = (0..h).all(|oy| {
                            let o = samples[oy * w + sx];
                            let ody = oy as i64 - y as i64;
                            o <= 0.0 || ody.abs() > REACH as i64 || rank(ody) >= rank(dy)
                        });
                        if column_best && best.is_none_or(|b| (key.0, key.2) < (b.0, b.2)) {
                            best = Some(key);
                        }
                    }
                }
                if let Some((d, _, _, s)) = best {
                    d2[y * w + x] = d as f32;
                    values[y * w + x] = s;
                }
            }
        }
        (d2, values)
    }

    #[test]
    fn the_streamed_map_is_the_exact_nearest_sample_within_reach() {
        let (w, h) = (47, 53);
        for (pattern, every) in [(7usize, 5usize), (3, 41), (11, 97), (1, 1), (13, 600)] {
            let samples: Vec<f32> = (0..w * h)
                .map(|i| if (i * pattern + i / w) % every == 0 { 1.0 + (i % 17) as f32 } else { 0.0 })
                .collect();
            let (d2, values) = map(&samples, w, h);
            let (want_d2, want_values) = brute_force(&samples, w, h);
            assert_eq!(d2, want_d2, "pattern {pattern}/{every}");
            // a value means something only where a sample lies within reach
            let within = |values: &[f32]| -> Vec<f32> {
                values.iter().zip(&d2).map(|(&v, &d)| if d < FAR { v } else { 0.0 }).collect()
            };
            assert_eq!(within(&values), want_values, "pattern {pattern}/{every}");
        }
    }

    #[test]
    fn a_narrower_frame_after_a_wider_one_sees_nothing_of_it() {
        let mut nearest = NearestSample::with_max_width(64);
        map_with(&mut nearest, &[3.0; 64 * 20], 64, 20);
        let (w, h) = (21, 30);
        let samples: Vec<f32> = (0..w * h).map(|i| if i % 37 == 0 { 1.0 + (i % 5) as f32 } else { 0.0 }).collect();
        assert_eq!(map_with(&mut nearest, &samples, w, h).0, brute_force(&samples, w, h).0);
    }

    #[test]
    fn a_lone_sample_reaches_reach_pixels_and_no_further() {
        let (w, h) = (40, 40);
        let mut samples = vec![0.0f32; w * h];
        samples[20 * w + 20] = 2.5;
        let (d2, values) = map(&samples, w, h);
        for y in 0..h {
            for x in 0..w {
                let (dy, dx) = (y.abs_diff(20), x.abs_diff(20));
                let i = y * w + x;
                if dy <= REACH && dx <= REACH {
                    assert_eq!((d2[i], values[i]), ((dx * dx + dy * dy) as f32, 2.5), "({y}, {x})");
                } else {
                    assert_eq!(d2[i], FAR, "({y}, {x})");
                }
            }
        }
    }

    #[test]
    fn no_samples_and_a_frame_too_wide_give_no_sample_anywhere() {
        let (d2, _) = map(&[0.0; 30 * 20], 30, 20);
        assert!(d2.iter().all(|&d| d == FAR));
        let mut nearest = NearestSample::with_max_width(8);
        nearest.start(9);
        nearest.push_row(|row| row.fill(1.0));
        assert!(nearest.row(0).0.is_empty());
    }
}
