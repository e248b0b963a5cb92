//! Depth edges from colour where accurate samples disagree (docs/design.md §4, "Depth edges
//! from colour").
//!
//! The net's depth, enlarged and corrected by the spread residuals of the sample
//! pass-through, is smooth: where the samples around a pixel lie on two surfaces, its value
//! lies between them, and the depth edge is a ramp several pixels wide. Where a pixel's 9×9
//! window holds samples whose depths differ by more than [`STEP_START`] (relative), the pixel
//! is blended towards a colour-weighted mean of those samples — each weighted by the binomial
//! spatial taps times exp(−|ΔRGB|² / 2σ²) against the pixel's own colour — fully from
//! [`STEP_FULL`]: a pixel takes the depth of the samples that look like it, as a joint
//! bilateral filter does, so the step falls where the image has its edge.
//!
//! That holds only where colour edges are depth edges, at the same pixels: depth registered to
//! the colour camera (the simulator, TUM's registered Kinect maps, a RealSense's aligned
//! depth), not a depth camera offset from the colour one (7-Scenes' raw Kinect maps, where it
//! raised the RMSE). So each frame first checks it on its own samples: every
//! [`CHECK_EVERY`]-th row's samples inside a step are predicted from the other samples of their
//! window, once with the colour weights and once with the spatial taps alone, and the colour
//! gain falls from 1 to 0 as the ratio of the two mean absolute errors goes from
//! [`AGREEMENT_FULL`] to [`AGREEMENT_NONE`] (simulated rooms 0.2–0.5, 7-Scenes 0.96–1.05).
//! The blend is that gain times the pass-through's own gain, so noisy or dense input, which
//! the pass-through leaves to the net, is left alone here too; samples keep their value.
//!
//! The window's largest and smallest sample are taken down the nine rows first, then across
//! nine columns, the second from maxima of neighbouring pairs: a maximum is exact in any order,
//! so this gives the values of a plain 9×9 scan at a quarter of its comparisons, and a row
//! that is only checked (every [`CHECK_EVERY`]-th) costs its own window and nothing for the rows
//! around it.
//!
//! Memory: nine rows of samples (as they are, and with "none" as infinity, for the minima) and
//! of their bit masks, and a few row buffers, for the widest sensor, made once; a frame
//! allocates nothing.

use crate::cpu::avx2_available;
use crate::frame::RgbImage;
// the spread's binomial taps (σ = √2 pixels) and its window
use crate::sample_pass_through::{bit_mask, RADIUS, RING, TAPS};

/// Relative depth step (window's largest sample / smallest − 1) from which a pixel is blended
/// towards the colour-weighted samples.
pub const STEP_START: f32 = 0.05;
/// Relative step from which it takes them fully (as far as the gains allow).
pub const STEP_FULL: f32 = 0.15;
/// σ of the colour weight, in 8-bit units of the RGB distance (the three channels' squared
/// differences summed). On the training sequences (4 simulated rooms and corridors, clean 7 %
/// and LiDAR input, 8 frames each) σ = 10 kept more edges than 20 at a lower RMSE, 5 more edges
/// at a higher one.
pub const COLOUR_SIGMA: f32 = 10.0;
/// Ratio of the colour-weighted to the spatial prediction's mean absolute error at the checked
/// samples up to which the colour weights are trusted fully. A looser gate, 0.85 … 1, picked on
/// the training sequences (7-Scenes' training frames: RMSE 72.98 → 72.97 mm, edge F1 0.383 →
/// 0.429), raised the RMSE of the held-out real frames for their edges (7-Scenes validation
/// 52.46 → 53.57 mm, fr1_xyz 25.37 → 25.97, both then above IP-Basic's; the KITTI frame 1225 →
/// 1304) and was not kept.
pub const AGREEMENT_FULL: f32 = 0.6;
/// Ratio from which they are not used: colour predicts the samples no better than position.
pub const AGREEMENT_NONE: f32 = 0.9;
/// Every this many rows, the samples are checked (a quarter of them: the ratio is an average
/// over hundreds of samples, and the check reads as much per sample as the blend per pixel).
pub const CHECK_EVERY: usize = 4;
/// The colour weights are read off a table of exp(−d / 2σ²) over the integer squared RGB
/// distance d; from this distance on (e^−20 with σ = 10) the weight is 0.
const COLOUR_TABLE_LEN: usize = 4096;
/// Colour weight below which a window's samples give no depth (none of them looks like the
/// pixel): the pixel keeps the pass-through's value.
const MIN_WEIGHT: f32 = 1e-6;

/// Writes row `y`'s samples in metres into `out`, 0 where none.
trait RowSamples: FnMut(usize, &mut [f32]) {}
impl<F: FnMut(usize, &mut [f32])> RowSamples for F {}

/// The image's width and height, pixels.
fn size(rgb: &RgbImage<'_>) -> (usize, usize) {
    (rgb.width as usize, rgb.height as usize)
}

/// The colour-weighted and the spatial mean of a window's samples, as sums.
#[derive(Debug, Clone, Copy, Default)]
struct WindowSums {
    colour: f32,
    colour_weight: f32,
    spatial: f32,
    spatial_weight: f32,
}

/// The step's buffers (see the module's documentation).
pub struct ColourEdges {
    max_width: usize,
    /// `RING` rows of samples in metres (0 = none), row `y` in slot `y % RING`.
    samples: Vec<f32>,
    /// The same rows with `f32::INFINITY` for none, for the minima.
    lows: Vec<f32>,
    /// `RING` rows of bit masks of where the samples are (bit `x % 64` of word `x / 64`), one
    /// zero word past each row's end.
    masks: Vec<u64>,
    /// Words per mask row.
    words: usize,
    /// The relative step of the 9×9 window around each pixel of the row at hand (its largest
    /// sample / its smallest − 1; −1 without samples).
    steps: Vec<f32>,
    /// The largest sample of each column of the window's nine rows, with `RADIUS` pixels of
    /// "none" each side (0), and the smallest (`f32::INFINITY` for none).
    padded_high: Vec<f32>,
    padded_low: Vec<f32>,
    /// The extremes of neighbouring pairs of a padded row (see [`window_steps`]).
    pairs: Vec<f32>,
    /// exp(−d / 2σ²) for d in `0..COLOUR_TABLE_LEN`.
    colour_weights: Vec<f32>,
    /// Rows `0..filled` have been put in the ring.
    filled: usize,
    /// Whether this CPU runs the AVX2 build (the same arithmetic, 8 lanes).
    avx2: bool,
}

impl ColourEdges {
    pub(crate) fn with_max_width(max_width: usize) -> Self {
        Self {
            max_width,
            samples: vec![0.0; RING * max_width],
            lows: vec![f32::INFINITY; RING * max_width],
            masks: vec![0; RING * (max_width / 64 + 2)],
            words: max_width / 64 + 2,
            steps: vec![0.0; max_width],
            padded_high: vec![0.0; max_width + 2 * RADIUS],
            padded_low: vec![f32::INFINITY; max_width + 2 * RADIUS],
            pairs: vec![0.0; max_width + 2 * RADIUS],
            colour_weights: colour_weight_table(),
            filled: 0,
            avx2: avx2_available(),
        }
    }

    /// Blends `depth` (`rgb`'s size, the pass-through's output) towards the colour-weighted samples
    /// at depth steps, by `gain` (the pass-through's) times the colour gain this frame's own
    /// samples give; returns that colour gain (0: nothing done). `row_samples(y, out)` writes
    /// row `y`'s samples in metres, 0 where none. A plane of another size is left alone.
    pub(crate) fn apply(
        &mut self,
        depth: &mut [f32],
        rgb: &RgbImage<'_>,
        gain: f32,
        mut row_samples: impl FnMut(usize, &mut [f32]),
    ) -> f32 {
        let (w, h) = size(rgb);
        if gain <= 0.0 || w == 0 || w > self.max_width || depth.len() != w * h {
            return 0.0;
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is true only where the CPU reports AVX2 (`avx2_available`).
            return unsafe { self.check_and_blend_avx2(depth, rgb, gain, &mut row_samples) };
        }
        self.check_and_blend(depth, rgb, gain, &mut row_samples)
    }

    /// [`Self::check_and_blend`] compiled for AVX2 (8 lanes for the window maxima and minima;
    /// the same values).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn check_and_blend_avx2(
        &mut self,
        depth: &mut [f32],
        rgb: &RgbImage<'_>,
        gain: f32,
        rows: &mut impl RowSamples,
    ) -> f32 {
        self.check_and_blend(depth, rgb, gain, rows)
    }

    #[inline(always)]
    fn check_and_blend(&mut self, depth: &mut [f32], rgb: &RgbImage<'_>, gain: f32, rows: &mut impl RowSamples) -> f32 {
        let colour_gain = self.colour_gain(rgb, rows);
        if colour_gain > 0.0 {
            self.blend(depth, rgb, gain * colour_gain, rows);
        }
        colour_gain
    }

    /// The colour gain from the leave-one-out check of every `CHECK_EVERY`-th row's samples.
    #[inline(always)]
    fn colour_gain(&mut self, rgb: &RgbImage<'_>, rows: &mut impl RowSamples) -> f32 {
        let (w, h) = size(rgb);
        let (mut colour_error, mut spatial_error) = (0.0f64, 0.0f64);
        self.filled = 0;
        for y in (0..h).step_by(CHECK_EVERY) {
            self.prepare_row(w, h, y, rows);
            let own = (y % RING) * w;
            for x in 0..w {
                let s = self.samples.get(own + x).copied().unwrap_or(0.0);
                if s <= 0.0 || self.steps.get(x).copied().unwrap_or(-1.0) <= STEP_START {
                    continue;
                }
                let sums = self.window_sums(rgb, x, y, true);
                if sums.colour_weight > MIN_WEIGHT && sums.spatial_weight > 0.0 {
                    colour_error += f64::from((sums.colour / sums.colour_weight - s).abs());
                    spatial_error += f64::from((sums.spatial / sums.spatial_weight - s).abs());
                }
            }
        }
        if spatial_error <= 0.0 {
            return 0.0;
        }
        let ratio = (colour_error / spatial_error) as f32;
        ((AGREEMENT_NONE - ratio) / (AGREEMENT_NONE - AGREEMENT_FULL)).clamp(0.0, 1.0)
    }

    /// Every pixel without a sample at a depth step blended by `gain` × its step's ramp.
    #[inline(always)]
    fn blend(&mut self, depth: &mut [f32], rgb: &RgbImage<'_>, gain: f32, rows: &mut impl RowSamples) {
        let (w, h) = size(rgb);
        self.filled = 0;
        for y in 0..h {
            self.prepare_row(w, h, y, rows);
            let own = (y % RING) * w;
            let row = depth.get_mut(y * w..(y + 1) * w).unwrap_or(&mut []);
            for (x, d) in row.iter_mut().enumerate() {
                let step = self.steps.get(x).copied().unwrap_or(-1.0);
                if step <= STEP_START || self.samples.get(own + x).copied().unwrap_or(0.0) > 0.0 {
                    continue;
                }
                let ramp = ((step - STEP_START) / (STEP_FULL - STEP_START)).min(1.0);
                let sums = self.window_sums(rgb, x, y, false);
                if sums.colour_weight > MIN_WEIGHT {
                    *d += (gain * ramp) * (sums.colour / sums.colour_weight - *d);
                }
            }
        }
    }

    /// Rings filled up to row `y + RADIUS`, and the window steps of row `y`.
    #[inline(always)]
    fn prepare_row(&mut self, w: usize, h: usize, y: usize, rows: &mut impl RowSamples) {
        while self.filled < h && self.filled <= y + RADIUS {
            let r = self.filled;
            if r + RADIUS >= y {
                self.fill_row(w, r, rows);
            }
            self.filled += 1;
        }
        // rows past the image's edge repeat its edge row: that changes no maximum or minimum
        let slots: [usize; RING] = std::array::from_fn(|k| ((y + k).saturating_sub(RADIUS).min(h - 1) % RING) * w);
        fn ring_rows(ring: &[f32], slots: [usize; RING], w: usize) -> [&[f32]; RING] {
            slots.map(|slot| ring.get(slot..slot + w).unwrap_or(&[]))
        }
        let high = self.padded_high.get_mut(RADIUS..RADIUS + w).unwrap_or(&mut []);
        let low = self.padded_low.get_mut(RADIUS..RADIUS + w).unwrap_or(&mut []);
        column_extremes(ring_rows(&self.samples, slots, w), ring_rows(&self.lows, slots, w), high, low);
        // "none" past the row's right end; the left padding is never written
        self.padded_high.get_mut(RADIUS + w..2 * RADIUS + w).unwrap_or(&mut []).fill(0.0);
        self.padded_low.get_mut(RADIUS + w..2 * RADIUS + w).unwrap_or(&mut []).fill(f32::INFINITY);
        let steps = self.steps.get_mut(..w).unwrap_or(&mut []);
        window_steps(&self.padded_high, &self.padded_low, &mut self.pairs, steps);
    }

    /// Row `r`'s samples into its ring slot, as they are and for the minima, and their bit mask.
    #[inline(always)]
    fn fill_row(&mut self, w: usize, r: usize, rows: &mut impl RowSamples) {
        let slot = (r % RING) * w;
        let samples = self.samples.get_mut(slot..slot + w).unwrap_or(&mut []);
        rows(r, samples);
        let lows = self.lows.get_mut(slot..slot + w).unwrap_or(&mut []);
        for (l, &s) in lows.iter_mut().zip(samples.iter()) {
            *l = if s > 0.0 { s } else { f32::INFINITY };
        }
        let words = self.words;
        let mask = self.masks.get_mut((r % RING) * words..(r % RING + 1) * words).unwrap_or(&mut []);
        mask.fill(0);
        for (word, chunk) in mask.iter_mut().zip(samples.chunks(64)) {
            *word = bit_mask(chunk, |&s| s > 0.0);
        }
    }

    /// The window sums around (`x`, `y`), without the pixel's own sample if `leave_out`: each
    /// of the window's rows visits only its samples, read off the row's bit mask.
    #[inline(always)]
    fn window_sums(&self, rgb: &RgbImage<'_>, x: usize, y: usize, leave_out: bool) -> WindowSums {
        let (w, h) = size(rgb);
        let centre = pixel(rgb.row(y), x);
        let mut sums = WindowSums::default();
        let (x0, x1) = (x.saturating_sub(RADIUS), (x + RADIUS).min(w - 1));
        let (word, shift) = (x0 / 64, x0 % 64);
        let span = (1u64 << (x1 - x0 + 1)) - 1;
        for r in y.saturating_sub(RADIUS)..=(y + RADIUS).min(h - 1) {
            let base = (r % RING) * self.words + word;
            let (low, high) =
                (self.masks.get(base).copied().unwrap_or(0), self.masks.get(base + 1).copied().unwrap_or(0));
            // the window's bits from x0 on; the next word's bits shifted in (none when aligned)
            let mut bits = ((low >> shift) | if shift == 0 { 0 } else { high << (64 - shift) }) & span;
            if leave_out && r == y {
                bits &= !(1u64 << (x - x0));
            }
            let slot = (r % RING) * w;
            let colours = rgb.row(r);
            let row_tap = TAPS.get(r + RADIUS - y).copied().unwrap_or(0.0);
            while bits != 0 {
                let xx = x0 + bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let s = self.samples.get(slot + xx).copied().unwrap_or(0.0);
                let spatial = row_tap * TAPS.get(xx + RADIUS - x).copied().unwrap_or(0.0);
                let colour = pixel(colours, xx);
                let distance: u32 = centre.iter().zip(&colour).map(|(&a, &b)| a.abs_diff(b).pow(2)).sum();
                let weight = spatial * self.colour_weights.get(distance as usize).copied().unwrap_or(0.0);
                sums.colour += weight * s;
                sums.colour_weight += weight;
                sums.spatial += spatial * s;
                sums.spatial_weight += spatial;
            }
        }
        sums
    }
}

/// The larger of two samples (never NaN here: a compare, which vectorises, not `f32::max`).
#[inline(always)]
fn larger(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// The smaller of two samples.
#[inline(always)]
fn smaller(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// exp(−d / 2σ²) for the integer squared RGB distances d below [`COLOUR_TABLE_LEN`].
fn colour_weight_table() -> Vec<f32> {
    let inverse = -0.5 / (COLOUR_SIGMA * COLOUR_SIGMA);
    (0..COLOUR_TABLE_LEN).map(|d| (d as f32 * inverse).exp()).collect()
}

/// Pixel `x` of an RGB row (black past the row's end).
#[inline(always)]
fn pixel(row: &[u8], x: usize) -> [u32; 3] {
    let rgb = row.get(3 * x..3 * x + 3).unwrap_or(&[0, 0, 0]);
    std::array::from_fn(|c| u32::from(rgb.get(c).copied().unwrap_or(0)))
}

/// `high[x]` = the largest of `highs[k][x]`, `low[x]` the smallest of `lows[k][x]`: all nine
/// rows of a pixel at once, so the compiler vectorises it (a pass per row, keeping the running
/// extremes, compiled to masked stores, slow ones).
#[allow(clippy::indexing_slicing)] // every row is cut to `n`, the shortest length, first
#[inline(always)]
fn column_extremes(highs: [&[f32]; RING], lows: [&[f32]; RING], high: &mut [f32], low: &mut [f32]) {
    let n = highs.iter().chain(lows.iter()).map(|r| r.len()).fold(high.len().min(low.len()), usize::min);
    let (highs, lows) = (highs.map(|r| &r[..n]), lows.map(|r| &r[..n]));
    let (high, low) = (&mut high[..n], &mut low[..n]);
    for i in 0..n {
        high[i] = nine(larger, highs.map(|r| r[i]));
        low[i] = nine(smaller, lows.map(|r| r[i]));
    }
}

/// `steps[x]` = the largest of `high[x ..= x + 2·RADIUS]` / the smallest of
/// `low[x ..= x + 2·RADIUS]` − 1 (−1 where all lows are infinite: no sample), for the rows
/// padded by `RADIUS` each side. Each window's extreme is that of four neighbouring pairs and
/// its last value, the pairs made once for the row (`pairs`): five comparisons a pixel instead
/// of eight.
#[allow(clippy::indexing_slicing)] // every slice is cut to `n + 2·RADIUS` or `n`, the shortest, first
#[inline(always)]
fn window_steps(high: &[f32], low: &[f32], pairs: &mut [f32], steps: &mut [f32]) {
    let n = [high.len(), low.len(), pairs.len()].into_iter().fold(steps.len() + 2 * RADIUS, usize::min);
    let n = n.saturating_sub(2 * RADIUS);
    let (high, low, pairs, steps) =
        (&high[..n + 2 * RADIUS], &low[..n + 2 * RADIUS], &mut pairs[..n + 2 * RADIUS], &mut steps[..n]);
    pairs_of(high, pairs, larger);
    for i in 0..n {
        steps[i] =
            larger(larger(larger(pairs[i], pairs[i + 2]), larger(pairs[i + 4], pairs[i + 6])), high[i + 2 * RADIUS]);
    }
    pairs_of(low, pairs, smaller);
    for i in 0..n {
        let smallest =
            smaller(smaller(smaller(pairs[i], pairs[i + 2]), smaller(pairs[i + 4], pairs[i + 6])), low[i + 2 * RADIUS]);
        steps[i] = steps[i] / smallest - 1.0;
    }
}

// The pairs at offsets 0, 2, 4, 6 and the value at 8 cover a window of nine.
const _: () = assert!(RADIUS == 4);

/// `pairs[x]` = `pick(row[x], row[x + 1])` (the last one is the row's last value).
#[allow(clippy::indexing_slicing)] // both are cut to the shorter length first
#[inline(always)]
fn pairs_of(row: &[f32], pairs: &mut [f32], pick: impl Fn(f32, f32) -> f32) {
    let n = row.len().min(pairs.len());
    let (row, pairs) = (&row[..n], &mut pairs[..n]);
    if let Some((last, rest)) = pairs.split_last_mut() {
        for (i, p) in rest.iter_mut().enumerate() {
            *p = pick(row[i], row[i + 1]);
        }
        *last = row[n - 1];
    }
}

/// `pick` over nine values, as a tree.
#[inline(always)]
fn nine(pick: impl Fn(f32, f32) -> f32, v: [f32; RING]) -> f32 {
    pick(pick(pick(v[0], v[1]), pick(v[2], v[3])), pick(pick(v[4], v[5]), pick(pick(v[6], v[7]), v[8])))
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 40;
    const H: usize = 30;

    /// A wall at 2 m left of column `edge` and one at 3 m from it; samples on every third pixel
    /// of every other row, exact.
    fn two_walls(edge: usize) -> (Vec<f32>, Vec<f32>) {
        let truth: Vec<f32> = (0..W * H).map(|i| if i % W < edge { 2.0 } else { 3.0 }).collect();
        let samples = truth
            .iter()
            .enumerate()
            .map(|(i, &d)| if (i % W).is_multiple_of(3) && (i / W).is_multiple_of(2) { d } else { 0.0 })
            .collect();
        (truth, samples)
    }

    /// Dark left of column `edge`, bright from it, with a little texture on each side.
    fn two_colours(edge: usize) -> Vec<u8> {
        (0..W * H)
            .flat_map(|i| {
                let texture = ((i * 7) % 5) as u8;
                let base = if i % W < edge { 40 } else { 200 };
                [base + texture, base, base - texture]
            })
            .collect()
    }

    /// The pass-through's smooth answer across the step: a ramp from 2 to 3 m over 8 pixels.
    fn ramp(edge: usize) -> Vec<f32> {
        (0..W * H).map(|i| 2.0 + ((i % W) as f32 - edge as f32 + 4.0).clamp(0.0, 8.0) / 8.0).collect()
    }

    fn run(depth: &mut [f32], samples: &[f32], colours: &[u8], gain: f32) -> f32 {
        let mut edges = ColourEdges::with_max_width(64);
        let rgb = RgbImage::packed(colours, W as u32, H as u32);
        edges.apply(depth, &rgb, gain, |y, out| out.copy_from_slice(&samples[y * W..(y + 1) * W]))
    }

    fn rmse(a: &[f32], b: &[f32]) -> f32 {
        (a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>() / a.len() as f32).sqrt()
    }

    #[test]
    fn a_colour_edge_at_the_depth_edge_makes_a_step() {
        let (truth, samples) = two_walls(20);
        let mut depth = ramp(20);
        let before = rmse(&depth, &truth);
        let colour_gain = run(&mut depth, &samples, &two_colours(20), 1.0);
        assert_eq!(colour_gain, 1.0);
        // the pixels either side of the edge are on their own wall, not between them
        for y in 0..H {
            assert!((depth[y * W + 19] - 2.0).abs() < 0.01, "row {y}: {}", depth[y * W + 19]);
            assert!((depth[y * W + 20] - 3.0).abs() < 0.01, "row {y}: {}", depth[y * W + 20]);
        }
        // pixels whose window holds one wall only (x = 23: samples at 21, 24, 27) keep the ramp
        assert!(rmse(&depth, &truth) < 0.5 * before, "{} against {before}", rmse(&depth, &truth));
        // far from the step the window holds one wall: nothing changes there
        assert_eq!(depth[5 * W + 2], ramp(20)[5 * W + 2]);
    }

    #[test]
    fn colour_edges_off_the_depth_edges_are_not_trusted() {
        // the camera sees the edge 4 pixels right of where the samples have it (depth not
        // registered to the colour image)
        let (_, samples) = two_walls(20);
        let mut depth = ramp(20);
        assert_eq!(run(&mut depth, &samples, &two_colours(24), 1.0), 0.0);
        assert_eq!(depth, ramp(20));
    }

    #[test]
    fn one_colour_everywhere_tells_nothing() {
        let (_, samples) = two_walls(20);
        let mut depth = ramp(20);
        assert_eq!(run(&mut depth, &samples, &vec![90; 3 * W * H], 1.0), 0.0);
        assert_eq!(depth, ramp(20));
    }

    #[test]
    fn the_pass_through_gain_scales_the_blend_and_zero_does_nothing() {
        let (_, samples) = two_walls(20);
        let colours = two_colours(20);
        let mut none = ramp(20);
        assert_eq!(run(&mut none, &samples, &colours, 0.0), 0.0);
        assert_eq!(none, ramp(20));
        let mut half = ramp(20);
        run(&mut half, &samples, &colours, 0.5);
        let mut full = ramp(20);
        run(&mut full, &samples, &colours, 1.0);
        let start = ramp(20);
        for i in [3 * W + 19, 8 * W + 21] {
            assert!(((half[i] - start[i]) - 0.5 * (full[i] - start[i])).abs() < 1e-5, "pixel {i}");
        }
    }

    #[test]
    fn samples_keep_their_value_and_a_nan_depth_stays_where_it_was() {
        let (_, samples) = two_walls(20);
        let mut depth = ramp(20);
        for (d, &s) in depth.iter_mut().zip(&samples) {
            if s > 0.0 {
                *d = s;
            }
        }
        depth[7 * W + 30] = f32::NAN; // far from the step
        let before = depth.clone();
        run(&mut depth, &samples, &two_colours(20), 1.0);
        for (i, (&d, &s)) in depth.iter().zip(&samples).enumerate() {
            if s > 0.0 {
                assert_eq!(d, s, "sample {i}");
            }
        }
        assert!(depth[7 * W + 30].is_nan());
        assert_eq!(depth.iter().filter(|d| d.is_nan()).count(), 1);
        assert_ne!(depth, before);
    }

    #[test]
    fn planes_of_other_sizes_are_left_alone() {
        let (_, samples) = two_walls(20);
        let colours = two_colours(20);
        let mut edges = ColourEdges::with_max_width(64);
        let mut depth = ramp(20);
        let small = RgbImage::packed(&colours[..3 * W * (H - 1)], W as u32, H as u32 - 1);
        let rows = |y: usize, out: &mut [f32]| out.copy_from_slice(&samples[y * W..(y + 1) * W]);
        assert_eq!(edges.apply(&mut depth, &small, 1.0, rows), 0.0);
        assert_eq!(
            edges.apply(&mut depth[..W * (H - 1)], &RgbImage::packed(&colours, W as u32, H as u32), 1.0, rows),
            0.0
        );
        let mut narrow = ColourEdges::with_max_width(W - 1);
        assert_eq!(narrow.apply(&mut depth, &RgbImage::packed(&colours, W as u32, H as u32), 1.0, rows), 0.0);
        assert_eq!(depth, ramp(20));
    }

    /// The case `train/tests/test_pass_through.py` computes with training's copy of the step:
    /// both must give these numbers (a faint colour edge, so the colour gain is fractional).
    #[test]
    fn the_shared_case_gives_trainings_numbers() {
        let (_, samples) = two_walls(20);
        let colours: Vec<u8> = (0..W * H)
            .flat_map(|i| {
                let texture = ((i * 7) % 5) as u8;
                let base = if i % W < 20 { 97 } else { 103 };
                [base + texture, base, base - texture]
            })
            .collect();
        let mut depth: Vec<f32> = (0..W * H)
            .map(|i| (2.0 + ((i % W) as f64 - 16.0).clamp(0.0, 8.0) / 8.0 + 0.01 * ((i * 5) % 7) as f64) as f32)
            .collect();
        let colour_gain = run(&mut depth, &samples, &colours, 0.8);
        assert!((colour_gain - 0.910_791_9).abs() < 1e-6, "{colour_gain}");
        let sum: f64 = depth.iter().map(|&d| f64::from(d)).sum();
        assert!((sum - 3024.5402).abs() < 1e-3, "{sum}");
        for ((y, x), want) in
            [((3, 19), 2.273_273_2), ((8, 21), 2.665), ((0, 17), 2.042_030_8), ((29, 22), 2.932_856_6)]
        {
            assert!((depth[y * W + x] - want).abs() < 1e-5, "({y}, {x}): {}", depth[y * W + x]);
        }
    }

    #[test]
    fn the_avx2_build_gives_the_same_values() {
        let (_, samples) = two_walls(20);
        let colours = two_colours(20);
        let rgb = RgbImage::packed(&colours, W as u32, H as u32);
        let rows = |y: usize, out: &mut [f32]| out.copy_from_slice(&samples[y * W..(y + 1) * W]);
        let (mut portable, mut native) = (ramp(20), ramp(20));
        let mut plain = ColourEdges::with_max_width(64);
        plain.avx2 = false;
        let a = plain.apply(&mut portable, &rgb, 0.9, rows);
        let avx2 = avx2_available();
        let b = ColourEdges::with_max_width(64).apply(&mut native, &rgb, 0.9, rows);
        assert_eq!((a, portable), (b, native), "avx2 here: {avx2}");
    }
}
