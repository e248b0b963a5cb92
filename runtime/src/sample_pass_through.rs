//! Accurate depth samples passed through at sensor resolution (docs/design.md §4, "Samples at
//! sensor resolution").
//!
//! The depth graph answers at model resolution from block means of the samples, so when its
//! depth is enlarged to the sensor, an accurate sample's own value and position are lost (at a
//! depth edge the enlarged value lies between the two surfaces). Here, after the enlargement,
//! every sample's residual against the enlarged depth is spread to its neighbours by a
//! normalised 9×9 binomial filter and added, and the samples themselves are written through —
//! as far as the image's samples agree with the net: the gain falls from 1 to 0 as the median
//! relative residual goes from [`GATE_FULL`] to [`GATE_NONE`], so noisy input (the paper's
//! σ = 0.5·D: a median near 0.33) keeps the net's answer; and from 1 to 0 as the samples'
//! density goes from [`DENSE_FULL`] to [`DENSE_NONE`]: samples on most pixels (ToF, dense
//! stereo) carry their sensor's noise everywhere, so they are not written through (a
//! simulated training room, 8 frames of ToF: 57 mm RMSE without, 64 with). Dense input gets
//! the spread residual alone instead, everywhere: the local mean of many samples' residuals,
//! whose noise averages out, as far as the stricter gate of [`AVERAGED_FULL`] …
//! [`AVERAGED_NONE`] on the same median allows (ToF, about 1 % off, passes; noisier stereo
//! fades out). Input of more than [`HOLE_DENSE_NONE`] density (stereo, ToF) has holes, at
//! depth edges and low texture, that the net fills less well than the nearest sample does: a
//! pixel [`HOLE_START`] … [`HOLE_FULL`] pixels from any sample is blended towards its nearest
//! sample's value, and back towards the net from [`HOLE_FADE`] to [`HOLE_REACH`] pixels,
//! where on the training sequences the net did better than a copy from far away (sparser input
//! gets the same fill where its scene lies beyond the net's training range:
//! [`SamplePassThrough::apply_beyond_range`]); in near-full
//! input ([`EDGE_DENSE_NONE`] … [`EDGE_DENSE_FULL`]), whose holes are edge dropouts, the pixels
//! next to a sample take its value too. Where samples are passed through (gain > 0), pixels
//! at depth steps then take the depth of the samples whose colour they share, as far as the
//! frame's samples show its colour edges to be its depth edges (`crate::colour_edges`); and
//! beyond the training range, where samples show through the foreground, a morphological
//! fill of the samples is blended in last (`crate::see_through`).
//! Training's evaluation applies the same rule (`train/dfinenet_train/pass_through.py`).
//!
//! Memory: nine filtered rows of residuals and weights, the nearest-sample map's rows, the
//! colour step's rows and a few row buffers, made once for the widest sensor a frame may have;
//! a frame allocates nothing.

use crate::colour_edges::ColourEdges;
use crate::cpu::avx2_available;
use crate::frame::{is_valid_metres, DepthPixels, RgbImage, SparseDepth, MAX_SENSOR_SIDE_PX};
use crate::nearest_sample::{self, NearestSample};
use crate::see_through::{MorphologicalFill, SeeThroughStats};

/// Median relative residual |sample / depth − 1| at or below which samples pass fully.
pub const GATE_FULL: f32 = 0.02;
/// Median relative residual at or above which the net's depth is kept as it is.
pub const GATE_NONE: f32 = 0.05;
/// Sample density (share of pixels) up to which samples pass fully.
pub const DENSE_FULL: f32 = 0.25;
/// Sample density from which the samples are no longer written through.
pub const DENSE_NONE: f32 = 0.5;
/// Median relative residual at or below which dense input adds its averaged residual fully
/// (the share of the correction that [`DENSE_FULL`] … [`DENSE_NONE`] takes from the samples
/// written through). On the training sequences (4 simulated rooms and corridors of seeds
/// 100–110 and 7-Scenes redkitchen's training frames, 8 frames each, `dfinenet run --corrupt`)
/// ToF's RMSE fell 7–21 % and stereo's 0–9 % against keeping the net's depth; in a Python
/// copy of the rule with training's own sensor models a gate of 0.8 … 1.6 % or 1.2 … 2.4 % did
/// no better than this one.
pub const AVERAGED_FULL: f32 = 0.01;
/// Median relative residual from which dense input adds no averaged residual.
pub const AVERAGED_NONE: f32 = 0.02;
/// Sample density from which the hole fill starts (clean 7 % input, LiDAR and VIO points
/// stay below: between their samples the net does better than the nearest sample).
pub const HOLE_DENSE_NONE: f32 = 0.08;
/// Sample density from which the hole fill acts fully, as far as the residual gate
/// ([`GATE_FULL`] … [`GATE_NONE`]) allows. On the training sequences (`dfinenet run --corrupt
/// stereo|tof`, 4 simulated rooms and corridors and 7-Scenes redkitchen's training frames, 8
/// frames each) stereo's RMSE fell 2–41 % and ToF's rose by at most 0.07 %; in a Python copy of
/// the rule a ramp of 10 … 25 % did as well but on one sequence (corridor 106's simulated
/// stereo at 19–24 % density: 41 mm against 38).
pub const HOLE_DENSE_FULL: f32 = 0.16;
/// Sample density from which a pixel next to a sample takes its value as well, not only one
/// [`HOLE_START`] away. Input this dense (ToF, a depth camera's own map, 84–98 % on the training
/// sequences, where stereo had 22–72 %) loses pixels mostly at depth edges: a missing pixel's
/// neighbour lies on one of the two surfaces, the enlarged net between them. On the training
/// sequences (as for [`HOLE_DENSE_FULL`]) ToF's RMSE fell 15–54 %, stereo's did not move; the
/// fill from one pixel at every density did up to 7 % worse on stereo (in the Python copy).
pub const EDGE_DENSE_NONE: f32 = 0.75;
/// Sample density from which pixels next to a sample take its value fully.
pub const EDGE_DENSE_FULL: f32 = 0.85;
/// Distance to the nearest sample (pixels) from which a pixel starts taking its value.
pub const HOLE_START: f32 = 2.0;
/// Distance from which it takes the nearest sample's value fully.
pub const HOLE_FULL: f32 = 6.0;
/// Distance (pixels) from which the hole fill keeps the net's depth: how far the nearest-sample
/// map looks.
pub const HOLE_REACH: usize = nearest_sample::REACH;
/// Distance from which it goes back towards the net's depth, which it keeps from
/// [`HOLE_REACH`] on (in the Python copy a fade to 12 pixels did 7–22 % worse on the
/// simulator's stereo).
pub const HOLE_FADE: f32 = 8.0;
/// Added to the filtered sample weight before dividing: where samples are few (a few hundred
/// points over the image), the spread residual fades instead of reaching far.
pub const SPREAD_EPS: f32 = 0.02;
/// The separable binomial filter (σ = √2 pixels; the 5-tap one, σ = 1, was 0.2–1.1 % worse
/// in RMSE on the training sequences with clean 7 % and stereo input).
pub(crate) const TAPS: [f32; 9] = [
    1.0 / 256.0,
    8.0 / 256.0,
    28.0 / 256.0,
    56.0 / 256.0,
    70.0 / 256.0,
    56.0 / 256.0,
    28.0 / 256.0,
    8.0 / 256.0,
    1.0 / 256.0,
];
pub(crate) const RADIUS: usize = 4;
pub(crate) const RING: usize = TAPS.len();
/// The median is read off a histogram of relative residuals below [`GATE_NONE`] (one more bin
/// counts the rest): exact enough for the gain, with no buffer the size of the image.
const BINS: usize = 200;
/// Depth below which a residual is taken relative to this instead (the graph's floor).
const MIN_DEPTH_M: f32 = 0.05;

/// What the pass-through did to one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PassThroughStats {
    /// Valid samples in the frame.
    pub samples: u32,
    /// Median relative residual of the samples against the enlarged depth (upper bin edge;
    /// `f32::INFINITY` when at or above [`GATE_NONE`] or without samples).
    pub median_residual: f32,
    /// 0 (net kept) … 1 (samples passed through): the product of the residual gate and the
    /// sparseness gate.
    pub gain: f32,
    /// 0 … 1: the weight of the spread residual added without writing the samples through,
    /// the averaged gate times the density gate's complement (dense, accurate input).
    pub averaged_gain: f32,
    /// 0 … 1: the weight of the nearest sample in the holes of dense input, the residual gate
    /// times the hole density gate ([`HOLE_DENSE_NONE`] … [`HOLE_DENSE_FULL`]).
    pub hole_gain: f32,
    /// 0 … 1: how far the hole fill reaches pixels next to a sample too (near-full input:
    /// [`EDGE_DENSE_NONE`] … [`EDGE_DENSE_FULL`]).
    pub hole_edges: f32,
    /// 0 … 1: how far this frame's samples showed that colour edges are its depth edges, the
    /// weight of the depth edges from colour (`crate::colour_edges`) beside `gain`; 0 where
    /// `gain` is.
    pub colour_gain: f32,
    /// Samples seen through the foreground, and the morphological fill's weight in the depth
    /// (`crate::see_through`; checked where `gain` > 0 and the scene is beyond the range).
    pub see_through: SeeThroughStats,
}

impl PassThroughStats {
    /// A frame with no usable sample (none valid, or a plane of another size): nothing done.
    pub const NO_SAMPLES: Self = Self {
        samples: 0,
        median_residual: f32::INFINITY,
        gain: 0.0,
        averaged_gain: 0.0,
        hole_gain: 0.0,
        hole_edges: 0.0,
        colour_gain: 0.0,
        see_through: SeeThroughStats::NONE,
    };
}

/// The pass-through's buffers (see the module's documentation).
pub struct SamplePassThrough {
    max_width: usize,
    /// `RING` rows of horizontally filtered residual × weight, row `y` in slot `y % RING`.
    numerator: Vec<f32>,
    /// The same for the weights (1 at a sample, 0 elsewhere).
    denominator: Vec<f32>,
    /// One row with `RADIUS` replicated pixels each side; reused as the vertical sums.
    padded_residual: Vec<f32>,
    padded_weight: Vec<f32>,
    /// `RING` rows of samples in metres (0 = none), row `y` in slot `y % RING`.
    samples: Vec<f32>,
    /// Each pixel's nearest sample, for the hole fill (its rows pushed `REACH` ahead of the
    /// row written).
    nearest: NearestSample,
    /// The depth edges from colour, after the spread.
    edges: ColourEdges,
    /// The morphological fill beyond the training range, last.
    see_through: MorphologicalFill,
    /// Whether this CPU runs the AVX2 build of the filtering (the same arithmetic, 8 lanes).
    avx2: bool,
}

impl SamplePassThrough {
    /// Buffers for sensors up to [`MAX_SENSOR_SIDE_PX`] wide.
    pub fn new() -> Self {
        Self::with_max_width(MAX_SENSOR_SIDE_PX as usize)
    }

    fn with_max_width(max_width: usize) -> Self {
        Self {
            max_width,
            numerator: vec![0.0; RING * max_width],
            denominator: vec![0.0; RING * max_width],
            padded_residual: vec![0.0; max_width + 2 * RADIUS],
            padded_weight: vec![0.0; max_width + 2 * RADIUS],
            samples: vec![0.0; RING * max_width],
            nearest: NearestSample::with_max_width(max_width),
            edges: ColourEdges::with_max_width(max_width),
            see_through: MorphologicalFill::with_max_width(max_width.min(crate::see_through::MAX_WIDTH_PX)),
            avx2: avx2_available(),
        }
    }

    /// Corrects `depth` (the enlarged net depth, the sparse input's width × height, row-major)
    /// in place with the samples of `sparse`, and at depth steps with the colours of `rgb`
    /// (the frame's image, registered to the samples). A plane of another size is left as it
    /// is; an image of another size gets no depth edges from colour.
    pub fn apply(&mut self, depth: &mut [f32], sparse: &SparseDepth<'_>, rgb: &RgbImage<'_>) -> PassThroughStats {
        self.apply_beyond_range(depth, sparse, rgb, 0.0)
    }

    /// [`Self::apply`] for a scene `beyond` (0 … 1) the net's training range, as far as the
    /// engine scaled it into range (docs/design.md §4, "Scenes beyond the training range"):
    /// there the net between the samples is out of its domain, and the hole fill reaches sparse
    /// input too, by `beyond` where the density gate ([`HOLE_DENSE_NONE`] …) gives less.
    pub fn apply_beyond_range(
        &mut self,
        depth: &mut [f32],
        sparse: &SparseDepth<'_>,
        rgb: &RgbImage<'_>,
        beyond: f32,
    ) -> PassThroughStats {
        let (w, h) = (sparse.width as usize, sparse.height as usize);
        if w == 0 || h == 0 || w > self.max_width || depth.len() != w * h {
            return PassThroughStats::NO_SAMPLES;
        }
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `avx2` is true only where the CPU reports AVX2 (`avx2_available`).
        let mut stats = if self.avx2 {
            unsafe { self.gate_and_spread_avx2(depth, sparse, w, h, beyond) }
        } else {
            self.gate_and_spread(depth, sparse, w, h, beyond)
        };
        #[cfg(not(target_arch = "x86_64"))]
        let mut stats = self.gate_and_spread(depth, sparse, w, h, beyond);
        if stats.gain > 0.0 && (rgb.width, rgb.height) == (sparse.width, sparse.height) {
            stats.colour_gain = self.edges.apply(depth, rgb, stats.gain, |y, out| sample_row(sparse, y, out));
        }
        if stats.gain > 0.0 && beyond > 0.0 {
            stats.see_through = self.see_through.apply(depth, sparse, stats.gain * beyond);
        }
        stats
    }

    /// [`Self::gate_and_spread`] compiled for AVX2: its loops vectorise 8 lanes wide instead
    /// of SSE2's 4; no operation is reordered, so the same values (a test).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn gate_and_spread_avx2(
        &mut self,
        depth: &mut [f32],
        sparse: &SparseDepth<'_>,
        w: usize,
        h: usize,
        beyond: f32,
    ) -> PassThroughStats {
        self.gate_and_spread(depth, sparse, w, h, beyond)
    }

    #[inline(always)]
    fn gate_and_spread(
        &mut self,
        depth: &mut [f32],
        sparse: &SparseDepth<'_>,
        w: usize,
        h: usize,
        beyond: f32,
    ) -> PassThroughStats {
        let stats = self.gate(depth, sparse, w, h, beyond);
        if stats.gain > 0.0 || stats.averaged_gain > 0.0 || stats.hole_gain > 0.0 {
            self.spread(depth, sparse, w, h, &stats);
        }
        stats
    }

    /// The median relative residual and the gains it gives.
    #[inline(always)]
    fn gate(&mut self, depth: &[f32], sparse: &SparseDepth<'_>, w: usize, h: usize, beyond: f32) -> PassThroughStats {
        let mut histogram = [0u32; BINS + 1];
        let bin_width = GATE_NONE / BINS as f32;
        for (y, row) in depth.chunks_exact(w).take(h).enumerate() {
            for_each_sample(sparse, y, w, |x, s| {
                let d = row.get(x).copied().unwrap_or(f32::NAN);
                let relative = (s / d.max(MIN_DEPTH_M) - 1.0).abs();
                // a NaN depth counts as the floor (`max` ignores NaN), as training's `fmax`
                let bin = if relative < GATE_NONE { ((relative / bin_width) as usize).min(BINS - 1) } else { BINS };
                if let Some(count) = histogram.get_mut(bin) {
                    *count += 1;
                }
            });
        }
        let total: u32 = histogram.iter().sum();
        if total == 0 {
            return PassThroughStats::NO_SAMPLES;
        }
        let half = total.div_ceil(2);
        let mut seen = 0;
        let mut median_bin = BINS;
        for (bin, &count) in histogram.iter().enumerate() {
            seen += count;
            if seen >= half {
                median_bin = bin;
                break;
            }
        }
        let median_residual = if median_bin < BINS { (median_bin + 1) as f32 * bin_width } else { f32::INFINITY };
        let agreement = ((GATE_NONE - median_residual) / (GATE_NONE - GATE_FULL)).clamp(0.0, 1.0);
        let density = total as f32 / (w * h) as f32;
        let sparseness = ((DENSE_NONE - density) / (DENSE_NONE - DENSE_FULL)).clamp(0.0, 1.0);
        let averaged = ((AVERAGED_NONE - median_residual) / (AVERAGED_NONE - AVERAGED_FULL)).clamp(0.0, 1.0);
        let gain = agreement * sparseness;
        let averaged_gain = averaged * (1.0 - sparseness);
        let holes = ((density - HOLE_DENSE_NONE) / (HOLE_DENSE_FULL - HOLE_DENSE_NONE))
            .clamp(0.0, 1.0)
            .max(beyond.clamp(0.0, 1.0));
        let hole_gain = agreement * holes;
        let hole_edges = ((density - EDGE_DENSE_NONE) / (EDGE_DENSE_FULL - EDGE_DENSE_NONE)).clamp(0.0, 1.0);
        PassThroughStats {
            samples: total,
            median_residual,
            gain,
            averaged_gain,
            hole_gain,
            hole_edges,
            colour_gain: 0.0,
            see_through: SeeThroughStats::NONE,
        }
    }

    /// Adds the spread residuals (× `gain + averaged`) and blends the samples in (× `gain`,
    /// the spread residual × `averaged` beside), then the holes' nearest samples
    /// (× `hole_gain`), row by row: a row is written only after every filtered row it reads
    /// (`RADIUS` below it) was made from the depth as enlarged, and after the samples of the
    /// rows `REACH` below it are in the nearest-sample map.
    #[inline(always)]
    fn spread(&mut self, depth: &mut [f32], sparse: &SparseDepth<'_>, w: usize, h: usize, stats: &PassThroughStats) {
        let holes = stats.hole_gain > 0.0;
        if holes {
            self.nearest.start(w);
        }
        let mut filtered = 0; // rows 0..filtered are in the ring
        for y in 0..h {
            while filtered < h && filtered <= y + RADIUS {
                self.filter_row(depth, sparse, w, filtered);
                filtered += 1;
            }
            if stats.gain > 0.0 || stats.averaged_gain > 0.0 {
                self.write_row(depth, w, h, y, stats.gain, stats.averaged_gain);
            }
            if holes {
                while self.nearest.pushed() < h && self.nearest.pushed() <= y + HOLE_REACH {
                    let r = self.nearest.pushed();
                    self.nearest.push_row(|row| sample_row(sparse, r, row));
                }
                self.fill_holes_row(depth, w, y, stats.hole_gain, stats.hole_edges);
            }
        }
    }

    /// Row `y` of the output blended towards each pixel's nearest sample, as far as its
    /// distance's weight (`HOLE_START` … `HOLE_FULL`, or from one pixel by `edges`; then
    /// `HOLE_FADE` … `REACH`) × `hole_gain`.
    #[inline(always)]
    fn fill_holes_row(&mut self, depth: &mut [f32], w: usize, y: usize, hole_gain: f32, edges: f32) {
        let (d2, nearest) = self.nearest.row(y);
        let row = depth.get_mut(y * w..(y + 1) * w).unwrap_or(&mut []);
        let reach = HOLE_REACH as f32;
        for ((d, &d2), &near) in row.iter_mut().zip(d2).zip(nearest) {
            let distance = d2.sqrt();
            // at a sample the distance is 0; every other pixel is at least 1 from its nearest
            let from_edges = edges * distance.min(1.0);
            let weight = ((distance - HOLE_START) / (HOLE_FULL - HOLE_START)).clamp(0.0, 1.0).max(from_edges)
                * ((reach - distance) / (reach - HOLE_FADE)).clamp(0.0, 1.0);
            // no sample within reach: weight 0, the depth (even a NaN one) as it was
            *d = if weight > 0.0 { *d + (hole_gain * weight) * (near - *d) } else { *d };
        }
    }

    /// Row `y`'s samples into ring slot `y % RING`, and its residuals and weights, filtered
    /// horizontally, into the same slot of theirs.
    #[inline(always)]
    fn filter_row(&mut self, depth: &[f32], sparse: &SparseDepth<'_>, w: usize, y: usize) {
        let row = depth.get(y * w..(y + 1) * w).unwrap_or(&[]);
        let slot = (y % RING) * w;
        let samples = self.samples.get_mut(slot..slot + w).unwrap_or(&mut []);
        sample_row(sparse, y, samples);
        let residual = self.padded_residual.get_mut(RADIUS..RADIUS + w).unwrap_or(&mut []);
        let weight = self.padded_weight.get_mut(RADIUS..RADIUS + w).unwrap_or(&mut []);
        for (((r, m), &s), &d) in residual.iter_mut().zip(weight.iter_mut()).zip(samples.iter()).zip(row) {
            let valid = s > 0.0;
            *r = if valid { s - d } else { 0.0 };
            *m = f32::from(u8::from(valid));
        }
        replicate_edges(&mut self.padded_residual, w);
        replicate_edges(&mut self.padded_weight, w);
        let numerator = self.numerator.get_mut(slot..slot + w).unwrap_or(&mut []);
        convolve_row(&self.padded_residual, numerator);
        let denominator = self.denominator.get_mut(slot..slot + w).unwrap_or(&mut []);
        convolve_row(&self.padded_weight, denominator);
    }

    /// Row `y` of the output: the vertical filter over the ring, then the correction.
    #[inline(always)]
    fn write_row(&mut self, depth: &mut [f32], w: usize, h: usize, y: usize, gain: f32, averaged: f32) {
        let slots: [usize; RING] = std::array::from_fn(|k| ((y + k).saturating_sub(RADIUS).min(h - 1) % RING) * w);
        fn rows(ring: &[f32], slots: [usize; RING], w: usize) -> [&[f32]; RING] {
            slots.map(|slot| ring.get(slot..slot + w).unwrap_or(&[]))
        }
        let numerator = self.padded_residual.get_mut(..w).unwrap_or(&mut []);
        weighted_sum(rows(&self.numerator, slots, w), numerator);
        let denominator = self.padded_weight.get_mut(..w).unwrap_or(&mut []);
        weighted_sum(rows(&self.denominator, slots, w), denominator);
        let own = (y % RING) * w;
        let samples = self.samples.get(own..own + w).unwrap_or(&[]);
        let row = depth.get_mut(y * w..(y + 1) * w).unwrap_or(&mut []);
        let both = gain + averaged;
        // sparse input (`averaged` 0) adds no averaged term at a sample, not even 0 × it: a
        // NaN among a sample's neighbours must not reach the sample itself
        let with_averaged = averaged > 0.0;
        for (((d, &n), &m), &s) in row.iter_mut().zip(numerator.iter()).zip(denominator.iter()).zip(samples.iter()) {
            let spread = *d + both * n / (m + SPREAD_EPS);
            let sampled = *d + gain * (s - *d);
            let sampled = if with_averaged { sampled + averaged * n / (m + SPREAD_EPS) } else { sampled };
            let corrected = if s > 0.0 { sampled } else { spread };
            // a sample far nearer than the depth around it (a pole against the sky) can pull
            // its neighbours below zero; the graph's floor holds, a NaN stays a NaN
            *d = if corrected < MIN_DEPTH_M { MIN_DEPTH_M } else { corrected };
        }
    }
}

impl Default for SamplePassThrough {
    fn default() -> Self {
        Self::new()
    }
}

/// Calls `f(x, metres)` for every valid sample of row `y` (`w` pixels) of `sparse`, in order.
#[inline(always)]
fn for_each_sample(sparse: &SparseDepth<'_>, y: usize, w: usize, mut f: impl FnMut(usize, f32)) {
    let start = y * sparse.stride_px;
    match sparse.pixels {
        DepthPixels::U16 { data, scale } => {
            let per_raw = 1.0 / scale;
            let row = data.get(start..start + w).unwrap_or(&[]);
            for_each_where(row, |&raw| raw != 0, |x, &raw| f(x, f32::from(raw) * per_raw));
        }
        DepthPixels::F32Metres { data } => {
            let row = data.get(start..start + w).unwrap_or(&[]);
            for_each_where(row, |&d| is_valid_metres(d), |x, &d| f(x, d));
        }
    }
}

/// Calls `f(x, &row[x])` wherever `valid(&row[x])`, in order: a mask of 64 pixels at a time,
/// then its set bits. A branch per pixel would be a coin toss on sparse input (the gate's loop
/// took a third of the pass-through's time with one).
#[inline(always)]
fn for_each_where<T>(row: &[T], valid: impl Fn(&T) -> bool, mut f: impl FnMut(usize, &T)) {
    for (c, chunk) in row.chunks(64).enumerate() {
        let mut mask = bit_mask(chunk, &valid);
        while mask != 0 {
            let k = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            if let Some(v) = chunk.get(k) {
                f(c * 64 + k, v);
            }
        }
    }
}

/// Bit `k` set where `valid(&chunk[k])`, for up to 64 values: bytes of 0 or 1, eight at a
/// time, times a constant that gathers their low bits into its top byte (a shift and an or
/// per value did not vectorise).
#[inline(always)]
pub(crate) fn bit_mask<T>(chunk: &[T], valid: impl Fn(&T) -> bool) -> u64 {
    const GATHER: u64 = 0x0102_0408_1020_4080;
    let mut flags = [0u8; 64];
    for (flag, v) in flags.iter_mut().zip(chunk) {
        *flag = u8::from(valid(v));
    }
    let mut mask = 0u64;
    for (j, bytes) in flags.chunks_exact(8).enumerate() {
        let mut word = [0u8; 8];
        word.copy_from_slice(bytes);
        mask |= (u64::from_le_bytes(word).wrapping_mul(GATHER) >> 56) << (8 * j);
    }
    mask
}

/// Row `y` of the sparse input in metres, 0 where there is no valid sample (the whole row
/// where the plane is shorter than its stride says).
#[inline(always)]
pub(crate) fn sample_row(sparse: &SparseDepth<'_>, y: usize, out: &mut [f32]) {
    let start = y * sparse.stride_px;
    let end = start + out.len();
    match sparse.pixels {
        DepthPixels::U16 { data, scale } => match data.get(start..end) {
            Some(row) => {
                let per_raw = 1.0 / scale;
                for (o, &raw) in out.iter_mut().zip(row) {
                    *o = f32::from(raw) * per_raw;
                }
            }
            None => out.fill(0.0),
        },
        DepthPixels::F32Metres { data } => match data.get(start..end) {
            Some(row) => {
                for (o, &d) in out.iter_mut().zip(row) {
                    *o = if is_valid_metres(d) { d } else { 0.0 };
                }
            }
            None => out.fill(0.0),
        },
    }
}

/// The `RADIUS` pixels each side of a padded row of `w` copy its first and last pixel (only
/// those: the buffer is as wide as the widest sensor).
#[inline(always)]
fn replicate_edges(padded: &mut [f32], w: usize) {
    let (first, last) =
        (padded.get(RADIUS).copied().unwrap_or(0.0), padded.get(RADIUS + w - 1).copied().unwrap_or(0.0));
    padded.get_mut(..RADIUS).unwrap_or(&mut []).fill(first);
    padded.get_mut(RADIUS + w..2 * RADIUS + w).unwrap_or(&mut []).fill(last);
}

/// `out[x] = Σ_k TAPS[k] · padded[x + k]`.
#[inline(always)]
fn convolve_row(padded: &[f32], out: &mut [f32]) {
    let w = out.len();
    weighted_sum(std::array::from_fn(|k| padded.get(k..k + w).unwrap_or(&[])), out);
}

/// `out[x] = Σ_k TAPS[k] · rows[k][x]`, all taps of a pixel at once and the symmetric pairs
/// added before their product: one pass, the compiler vectorises it (a pass per tap, each
/// reading and writing the sums again, took 3× as long).
#[allow(clippy::indexing_slicing)] // every row is cut to `n`, the shortest length, first
#[inline(always)]
fn weighted_sum(rows: [&[f32]; RING], out: &mut [f32]) {
    let n = rows.iter().map(|r| r.len()).fold(out.len(), usize::min);
    let [r0, r1, r2, r3, r4, r5, r6, r7, r8] = rows.map(|r| &r[..n]);
    let out = &mut out[..n];
    let [t0, t1, t2, t3, t4, ..] = TAPS;
    for i in 0..n {
        out[i] = t0 * (r0[i] + r8[i]) + t1 * (r1[i] + r7[i]) + t2 * (r2[i] + r6[i]) + t3 * (r3[i] + r5[i]) + t4 * r4[i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(depth: &mut [f32], samples: &[f32], w: u32, h: u32) -> PassThroughStats {
        let mut pass = SamplePassThrough::with_max_width(64);
        pass.apply(depth, &SparseDepth::packed_f32(samples, w, h), &RgbImage::packed(&grey(w, h), w, h))
    }

    /// One colour everywhere: colour tells no edge, so the depth edges from colour do nothing.
    fn grey(w: u32, h: u32) -> Vec<u8> {
        vec![128; 3 * (w * h) as usize]
    }

    #[test]
    fn an_image_of_another_shape_gets_no_depth_edges_from_colour() {
        // two walls whose colours differ, seen by an image of the samples' pixel count but
        // transposed: the colour step must not read it as if it were the samples' geometry
        let (w, h) = (40usize, 30usize);
        let samples: Vec<f32> = (0..w * h)
            .map(|i| {
                if (i % w).is_multiple_of(3) && (i / w).is_multiple_of(2) {
                    if i % w < 20 {
                        2.0
                    } else {
                        3.0
                    }
                } else {
                    0.0
                }
            })
            .collect();
        let colours: Vec<u8> =
            (0..w * h).flat_map(|i| if i % w < 20 { [40, 40, 40] } else { [200, 200, 200] }).collect();
        let sparse = SparseDepth::packed_f32(&samples, w as u32, h as u32);
        let mut pass = SamplePassThrough::with_max_width(64);
        // the net's smooth answer: a ramp from one wall to the other over 8 pixels
        let ramp: Vec<f32> = (0..w * h).map(|i| 2.0 + ((i % w) as f32 - 16.0).clamp(0.0, 8.0) / 8.0).collect();
        let mut registered = ramp.clone();
        let stats = pass.apply(&mut registered, &sparse, &RgbImage::packed(&colours, w as u32, h as u32));
        assert!(stats.gain == 1.0 && stats.colour_gain > 0.0, "{stats:?}");
        let mut transposed = ramp.clone();
        let stats = pass.apply(&mut transposed, &sparse, &RgbImage::packed(&colours, h as u32, w as u32));
        assert!(stats.gain == 1.0 && stats.colour_gain == 0.0, "{stats:?}");
    }

    /// A plane at 2 m, samples at 2.02 m (1 % off) on every third column of every other row.
    fn accurate(w: usize, h: usize) -> (Vec<f32>, Vec<f32>) {
        let depth = vec![2.0f32; w * h];
        let samples: Vec<f32> = (0..w * h)
            .map(|i| if (i % w).is_multiple_of(3) && (i / w).is_multiple_of(2) { 2.02 } else { 0.0 })
            .collect();
        (depth, samples)
    }

    #[test]
    fn accurate_samples_pass_through_and_pull_their_neighbours() {
        let (w, h) = (40, 30);
        let (mut depth, samples) = accurate(w, h);
        let stats = run(&mut depth, &samples, w as u32, h as u32);
        assert_eq!(stats.samples, (w.div_ceil(3) * h.div_ceil(2)) as u32);
        assert_eq!(stats.gain, 1.0);
        for (i, (&d, &s)) in depth.iter().zip(&samples).enumerate() {
            if s > 0.0 {
                assert_eq!(d, s, "sample {i} not passed through");
            } else {
                assert!(d > 2.0 && d < 2.02, "pixel {i}: {d}");
            }
        }
    }

    #[test]
    fn noisy_samples_leave_the_depth_as_it_was() {
        let (w, h) = (40, 30);
        let mut depth = vec![2.0f32; w * h];
        // every other sample 30 % high, the rest 30 % low: median residual 0.3
        let samples: Vec<f32> = (0..w * h)
            .map(|i| {
                if i % 5 == 0 {
                    if i % 10 == 0 {
                        2.6
                    } else {
                        1.4
                    }
                } else {
                    0.0
                }
            })
            .collect();
        let stats = run(&mut depth, &samples, w as u32, h as u32);
        assert_eq!(stats.gain, 0.0);
        assert_eq!(stats.median_residual, f32::INFINITY);
        assert!(depth.iter().all(|&d| d == 2.0));
    }

    #[test]
    fn the_gain_falls_between_the_gate_thresholds() {
        let (w, h) = (20, 10);
        let mut depth = vec![1.0f32; w * h];
        // every tenth pixel, 3.5 % high: half way through the residual gate
        let samples: Vec<f32> = (0..w * h).map(|i| if i % 10 == 0 { 1.035 } else { 0.0 }).collect();
        let stats = run(&mut depth, &samples, w as u32, h as u32);
        assert!(stats.gain > 0.4 && stats.gain < 0.6, "{stats:?}");
        for (&d, &s) in depth.iter().zip(&samples) {
            if s > 0.0 {
                assert!((d - (1.0 + stats.gain * 0.035)).abs() < 1e-6);
            }
        }
        // the same samples on every pixel: too dense, nothing passes
        let mut depth = vec![1.0f32; w * h];
        let stats = run(&mut depth, &vec![1.035f32; w * h], w as u32, h as u32);
        assert_eq!((stats.gain, stats.averaged_gain), (0.0, 0.0));
        assert!(depth.iter().all(|&d| d == 1.0));
    }

    #[test]
    fn dense_accurate_samples_add_their_averaged_residual_without_being_written() {
        let (w, h) = (40, 30);
        // dense: every pixel but every third has a sample (67 %, below the edge fill's
        // density: no hole pixel is as far as HOLE_START), 0.5 % high
        let samples: Vec<f32> = (0..w * h).map(|i| if i % 3 == 0 { 0.0 } else { 2.01 }).collect();
        let mut depth = vec![2.0f32; w * h];
        let stats = run(&mut depth, &samples, w as u32, h as u32);
        assert_eq!((stats.gain, stats.averaged_gain), (0.0, 1.0), "{stats:?}");
        // every pixel moves towards the samples by their averaged residual (less the
        // weight's epsilon), none takes a sample's own value
        assert!(depth.iter().all(|&d| d > 2.009 && d < 2.01), "{depth:?}");
        // noisier, 1.5 % high: half way through the averaged gate
        let samples: Vec<f32> = samples.iter().map(|&s| if s > 0.0 { 2.03 } else { 0.0 }).collect();
        let mut depth = vec![2.0f32; w * h];
        let stats = run(&mut depth, &samples, w as u32, h as u32);
        assert!(stats.averaged_gain > 0.4 && stats.averaged_gain < 0.6, "{stats:?}");
        let want = 2.0 + stats.averaged_gain * 0.03;
        assert!(depth.iter().all(|&d| d < want && d > want - 0.002), "{depth:?}");
        // between the density gates both terms act, and a sample's pixel gets both
        let samples: Vec<f32> = (0..w * h).map(|i| if i % 8 < 3 { 2.01 } else { 0.0 }).collect();
        let mut depth = vec![2.0f32; w * h];
        let stats = run(&mut depth, &samples, w as u32, h as u32);
        assert!(
            stats.gain > 0.4 && stats.gain < 0.6 && (stats.gain + stats.averaged_gain - 1.0).abs() < 1e-6,
            "{stats:?}"
        );
        for (i, (&d, &s)) in depth.iter().zip(&samples).enumerate() {
            // the last column is 5 pixels from the nearest sample, beyond the filter's reach,
            // and gets the hole fill's 3/4 of the nearest sample's value
            let reached = if i % w == w - 1 { (d - (2.0 + 0.75 * 0.01)).abs() < 1e-6 } else { d > 2.0 };
            assert!(reached && d < 2.01 && (s == 0.0 || d > 2.0 + 0.01 * stats.gain), "pixel {i}: {d}");
        }
    }

    /// A dense `w × h` plane of samples with no sample on rows `hole`: 2 m above the band,
    /// 3 m below, and a net that agrees with them but says 5 m inside the band.
    fn banded(w: usize, h: usize, hole: std::ops::Range<usize>) -> (Vec<f32>, Vec<f32>) {
        let samples: Vec<f32> = (0..w * h)
            .map(|i| {
                let y = i / w;
                if hole.contains(&y) {
                    0.0
                } else if y < hole.start {
                    2.0
                } else {
                    3.0
                }
            })
            .collect();
        let depth = samples.iter().map(|&s| if s > 0.0 { s } else { 5.0 }).collect();
        (depth, samples)
    }

    /// The hole fill's weight at `distance` pixels from the nearest sample.
    fn hole_weight(distance: f32) -> f32 {
        let reach = HOLE_REACH as f32;
        ((distance - HOLE_START) / (HOLE_FULL - HOLE_START)).clamp(0.0, 1.0)
            * ((reach - distance) / (reach - HOLE_FADE)).clamp(0.0, 1.0)
    }

    #[test]
    fn holes_in_dense_input_take_their_nearest_samples_value_by_distance() {
        let (w, h) = (24, 80);
        let hole = 10..44; // 34 rows: the middle ones are beyond the map's reach
        let (mut depth, samples) = banded(w, h, hole.clone());
        let stats = run(&mut depth, &samples, w as u32, h as u32);
        assert_eq!((stats.gain, stats.averaged_gain, stats.hole_gain), (0.0, 1.0, 1.0), "{stats:?}");
        for y in hole.clone() {
            // the nearest sample is straight above or below (above on a tie)
            let (up, down) = (y + 1 - hole.start, hole.end - y);
            let (distance, near) = if up <= down { (up, 2.0) } else { (down, 3.0) };
            let want = 5.0 + hole_weight(distance as f32) * (near - 5.0);
            for x in 0..w {
                let got = depth[y * w + x];
                assert!((got - want).abs() < 1e-6, "({y}, {x}) at {distance} px: {got}, want {want}");
            }
        }
        assert_eq!(depth[26 * w], 5.0, "17 pixels from the nearest sample: the net's");
        assert_eq!(depth[16 * w], 2.0, "7 pixels: the nearest sample's");
        // the samples and the rows outside the band keep their values
        assert!(depth.iter().zip(&samples).all(|(&d, &s)| s == 0.0 || d == s));
    }

    #[test]
    fn beyond_the_training_range_the_hole_fill_reaches_sparse_input() {
        let (w, h) = (24, 80);
        // a sample on every fourth pixel of every fourth row (6 %): below the hole fill's
        // density gate, so within range the gaps keep the net's depth
        let (depth, samples) = banded(w, h, 10..44);
        let sparse: Vec<f32> =
            samples.iter().enumerate().map(|(i, &s)| if (i / w) % 4 == 0 && i % 4 == 0 { s } else { 0.0 }).collect();
        let plane = SparseDepth::packed_f32(&sparse, w as u32, h as u32);
        let grey = grey(w as u32, h as u32);
        let rgb = RgbImage::packed(&grey, w as u32, h as u32);
        let mut pass = SamplePassThrough::with_max_width(64);
        let (mut within, mut zero) = (depth.clone(), depth.clone());
        let stats = pass.apply(&mut within, &plane, &rgb);
        assert!(stats.samples as f32 / ((w * h) as f32) < HOLE_DENSE_NONE && stats.hole_gain == 0.0, "{stats:?}");
        assert_eq!((pass.apply_beyond_range(&mut zero, &plane, &rgb, 0.0), &zero), (stats, &within));
        // fully beyond: the hole fill acts as the residual gate allows, and a gap's pixels
        // take their nearest sample's value as for dense input
        let mut beyond = depth.clone();
        let stats = pass.apply_beyond_range(&mut beyond, &plane, &rgb, 1.0);
        assert_eq!(stats.hole_gain, 1.0, "{stats:?}");
        let y = 20; // 12 rows below the nearest sampled row (8), in the fill's fade
        let want = 5.0 + hole_weight(12.0) * (2.0 - 5.0);
        assert!((beyond[y * w] - want).abs() < 1e-5, "{} against {want}", beyond[y * w]);
        // half way: half the gain, and a NaN share counts as none
        let stats = pass.apply_beyond_range(&mut depth.clone(), &plane, &rgb, 0.5);
        assert_eq!(stats.hole_gain, 0.5, "{stats:?}");
        let stats = pass.apply_beyond_range(&mut depth.clone(), &plane, &rgb, f32::NAN);
        assert_eq!(stats.hole_gain, 0.0, "{stats:?}");
    }

    #[test]
    fn beyond_the_training_range_see_through_samples_bring_in_the_morphological_fill() {
        // a surface 20 m away sampled on every fifth pixel, one sample in eight (hashed) from 60 m behind
        let (w, h) = (100, 60);
        let street: Vec<f32> = (0..w * h)
            .map(|i: usize| match i % 5 {
                0 if (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 60 < 2 => 60.0,
                0 => 20.0,
                _ => 0.0,
            })
            .collect();
        let plane = SparseDepth::packed_f32(&street, w as u32, h as u32);
        let grey = grey(w as u32, h as u32);
        let rgb = RgbImage::packed(&grey, w as u32, h as u32);
        let mut pass = SamplePassThrough::with_max_width(128);
        let net = vec![20.0f32; w * h];
        let mut within = net.clone();
        let stats = pass.apply_beyond_range(&mut within, &plane, &rgb, 0.0);
        assert!(stats.gain > 0.0 && stats.see_through == SeeThroughStats::NONE, "{stats:?}");
        let mut beyond = net.clone();
        let stats = pass.apply_beyond_range(&mut beyond, &plane, &rgb, 1.0);
        assert!(stats.see_through.share > 0.05, "{stats:?}");
        assert_eq!(stats.see_through.weight, stats.gain * crate::see_through::BLEND, "{stats:?}");
        // the see-through samples pull the depth towards 60 m less where the fill keeps the surface
        let pulled = |d: &[f32]| d.iter().map(|&v| (v - 20.0).abs()).sum::<f32>();
        assert!(pulled(&beyond) < 0.75 * pulled(&within), "{} against {}", pulled(&beyond), pulled(&within));
        // noisy samples (the gate keeps the net): no fill either
        let noisy: Vec<f32> =
            street.iter().enumerate().map(|(i, &s)| if s > 0.0 && i % 2 == 0 { 1.5 * s } else { s }).collect();
        let stats =
            pass.apply_beyond_range(&mut net.clone(), &SparseDepth::packed_f32(&noisy, w as u32, h as u32), &rgb, 1.0);
        assert!(stats.gain == 0.0 && stats.see_through == SeeThroughStats::NONE, "{stats:?}");
    }

    #[test]
    fn the_hole_fill_rises_with_density_and_stays_off_for_sparse_or_noisy_input() {
        let (w, h) = (24, 80);
        // a sample on every second pixel of every second row: 14 % of the pixels
        let thin = |samples: &[f32]| -> Vec<f32> {
            samples.iter().enumerate().map(|(i, &s)| if (i / w) % 2 == 0 && i % 2 == 0 { s } else { 0.0 }).collect()
        };
        let (depth, samples) = banded(w, h, 10..44);
        let sparse = thin(&samples);
        let mut out = depth.clone();
        let stats = run(&mut out, &sparse, w as u32, h as u32);
        let density = stats.samples as f32 / (w * h) as f32;
        let want = (density - HOLE_DENSE_NONE) / (HOLE_DENSE_FULL - HOLE_DENSE_NONE);
        assert!(want > 0.0 && (stats.hole_gain - want).abs() < 1e-6, "{stats:?}");
        // half of those, below the density gate: no hole fill
        let fewer: Vec<f32> = sparse.iter().enumerate().map(|(i, &s)| if i % 4 == 0 { s } else { 0.0 }).collect();
        let stats = run(&mut depth.clone(), &fewer, w as u32, h as u32);
        assert!(stats.samples as f32 / ((w * h) as f32) < HOLE_DENSE_NONE && stats.hole_gain == 0.0, "{stats:?}");
        // noisy dense input (the samples 10 % off the net): no hole fill either, nothing changes
        let mut out = depth.iter().map(|&d| d * 1.1).collect::<Vec<f32>>();
        let before = out.clone();
        let stats = run(&mut out, &samples, w as u32, h as u32);
        assert_eq!(stats.hole_gain, 0.0, "{stats:?}");
        assert_eq!(out, before);
    }

    #[test]
    fn no_samples_bad_samples_and_wrong_sizes_change_nothing() {
        let (w, h) = (16, 8);
        let mut depth = vec![3.0f32; w * h];
        let bad = [f32::NAN, -1.0, f32::INFINITY, 0.0].repeat(w * h / 4);
        let stats = run(&mut depth, &bad, w as u32, h as u32);
        assert_eq!((stats.samples, stats.gain), (0, 0.0));
        assert!(depth.iter().all(|&d| d == 3.0));
        let samples = vec![3.0f32; w * h];
        let mut short = vec![3.0f32; w * h - 1];
        assert_eq!(run(&mut short, &samples, w as u32, h as u32).gain, 0.0);
        let mut wide = vec![3.0f32; 65 * 2];
        assert_eq!(run(&mut wide, &vec![3.0; 65 * 2], 65, 2).gain, 0.0);
    }

    #[test]
    fn a_sample_far_nearer_than_its_surroundings_leaves_no_depth_below_the_floor() {
        let (w, h) = (30, 30);
        let (mut depth, mut samples) = accurate(w, h);
        // the net far off at one sample's pixel: its residual, −48 m, is spread to neighbours at 2 m
        depth[14 * w + 15] = 50.0;
        samples[14 * w + 15] = 2.0;
        let stats = run(&mut depth, &samples, w as u32, h as u32);
        assert_eq!(stats.gain, 1.0);
        assert_eq!(depth[14 * w + 16], MIN_DEPTH_M, "the neighbour is pulled to the floor");
        assert!(depth.iter().all(|&d| d >= MIN_DEPTH_M), "{:?}", depth.iter().copied().fold(f32::INFINITY, f32::min));
    }

    #[test]
    fn a_nan_depth_does_not_spread_beyond_its_neighbourhood() {
        let (w, h) = (30, 30);
        let (mut depth, samples) = accurate(w, h);
        depth[14 * w + 15] = f32::NAN; // a sample's pixel
        let stats = run(&mut depth, &samples, w as u32, h as u32);
        assert_eq!(stats.gain, 1.0);
        let nan: Vec<usize> = depth.iter().enumerate().filter(|(_, d)| d.is_nan()).map(|(i, _)| i).collect();
        assert!(nan.iter().all(|&i| (i / w).abs_diff(14) <= RADIUS && (i % w).abs_diff(15) <= RADIUS), "{nan:?}");
    }

    /// The case `train/tests/test_pass_through.py` computes with training's copy of the rule:
    /// both must give these numbers.
    #[test]
    fn the_shared_case_gives_trainings_numbers() {
        let (w, h) = (40usize, 30usize);
        let mut depth = vec![0.0f32; w * h];
        let mut samples = vec![0.0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let d = (1.0 + 0.02 * x as f64 + if y > 15 { 0.5 } else { 0.0 }) as f32;
                depth[y * w + x] = d;
                if (x * 7 + y * 3) % 11 == 0 {
                    let offset = ((x + y) % 3) as f64 - 1.0;
                    samples[y * w + x] = (f64::from(d) * (1.0 + 0.0271 * offset)) as f32;
                }
            }
        }
        let stats = run(&mut depth, &samples, w as u32, h as u32);
        assert!((stats.gain - 0.758_333_3).abs() < 1e-6, "{stats:?}");
        // one sample in 11: just past the hole fill's density gate
        assert!((stats.hole_gain - 0.094_791_66).abs() < 1e-6, "{stats:?}");
        assert!((stats.median_residual - 0.027_25).abs() < 1e-7);
        let sum: f64 = depth.iter().map(|&d| f64::from(d)).sum();
        assert!((sum - 1948.1657).abs() < 1e-3, "{sum}");
        for ((y, x), want) in
            [((16, 3), 1.556_816), ((15, 20), 1.414_132_5), ((0, 0), 0.979_449_15), ((29, 39), 2.276_124)]
        {
            assert!((depth[y * w + x] - want).abs() < 1e-5, "({y}, {x}): {}", depth[y * w + x]);
        }
    }

    #[test]
    fn the_mask_walk_visits_exactly_the_valid_pixels_in_order() {
        // lengths around the 64-pixel chunks, patterns from none to every pixel
        for len in [0usize, 1, 7, 8, 63, 64, 65, 130, 640] {
            for modulus in [1usize, 2, 3, 13, 64, 1000] {
                let row: Vec<u32> = (0..len).map(|i| u32::from((i * 7 + 3) % modulus == 0)).collect();
                let mut seen = Vec::new();
                for_each_where(&row, |&v| v != 0, |x, &v| seen.push((x, v)));
                let want: Vec<(usize, u32)> = row.iter().copied().enumerate().filter(|&(_, v)| v != 0).collect();
                assert_eq!(seen, want, "len {len}, every {modulus}th");
            }
        }
    }

    #[test]
    fn the_avx2_build_gives_the_same_values() {
        let (w, h) = (40, 30);
        let (depth, samples) = accurate(w, h);
        let (banded_depth, banded_samples) = banded(w, h, 5..25);
        let colours = grey(w as u32, h as u32);
        let rgb = RgbImage::packed(&colours, w as u32, h as u32);
        for (depth, samples) in [(depth, samples), (banded_depth, banded_samples)] {
            let depth: Vec<f32> = depth.iter().enumerate().map(|(i, &d)| d + (i % 13) as f32 * 0.003).collect();
            let sparse = SparseDepth::packed_f32(&samples, w as u32, h as u32);
            let mut portable = SamplePassThrough::with_max_width(64);
            portable.avx2 = false;
            let mut a = depth.clone();
            let stats_a = portable.apply(&mut a, &sparse, &rgb);
            let mut native = SamplePassThrough::with_max_width(64);
            let mut b = depth.clone();
            let stats_b = native.apply(&mut b, &sparse, &rgb);
            assert_eq!((stats_a, a), (stats_b, b), "avx2 here: {}", native.avx2);
        }
    }

    #[test]
    fn near_full_input_fills_its_one_pixel_holes_from_the_next_sample() {
        let (w, h) = (40, 30);
        // samples everywhere but on every tenth column (90 %): 2 m left of it, 3 m right, and
        // a net that agrees with them but says 2.5 m in the gaps (an enlarged depth edge)
        let gap = |i: usize| (i % w) % 10 == 5;
        let samples: Vec<f32> = (0..w * h)
            .map(|i| {
                if gap(i) {
                    0.0
                } else if (i % w) % 10 < 5 {
                    2.0
                } else {
                    3.0
                }
            })
            .collect();
        let depth: Vec<f32> = samples.iter().map(|&s| if s > 0.0 { s } else { 2.5 }).collect();
        let mut out = depth.clone();
        let stats = run(&mut out, &samples, w as u32, h as u32);
        assert_eq!((stats.hole_gain, stats.hole_edges), (1.0, 1.0), "{stats:?}");
        for (i, (&d, &s)) in out.iter().zip(&samples).enumerate() {
            // a gap's nearest sample is its left neighbour (ties go left)
            let want = if gap(i) { 2.0 } else { s };
            assert_eq!(d, want, "pixel {i}");
        }
        // at 60 % (every tenth column and its three right neighbours gone) the pixels next to a
        // sample keep the net's depth: stereo-like input, whose holes are not edges
        let sparser: Vec<f32> =
            samples.iter().enumerate().map(|(i, &s)| if (5..9).contains(&((i % w) % 10)) { 0.0 } else { s }).collect();
        let mut out = depth.clone();
        let stats = run(&mut out, &sparser, w as u32, h as u32);
        assert!(stats.hole_gain == 1.0 && stats.hole_edges == 0.0, "{stats:?}");
        for (i, &d) in out.iter().enumerate() {
            if (5..9).contains(&((i % w) % 10)) {
                // 1 or 2 pixels from a sample: below HOLE_START, the net's (its residual is 0)
                assert_eq!(d, depth[i], "pixel {i}");
            }
        }
    }

    #[test]
    fn a_sample_plane_shorter_than_its_size_counts_its_missing_rows_as_empty() {
        let (w, h) = (24, 80);
        let (depth, samples) = banded(w, h, 10..44);
        let mut short = depth.clone();
        let stats = run(&mut short, &samples[..w * h / 2 + 7], w as u32, h as u32);
        let mut cut = samples.clone();
        cut[w * h / 2..].fill(0.0);
        let mut want = depth.clone();
        assert_eq!((stats, short), (run(&mut want, &cut, w as u32, h as u32), want));
    }

    #[test]
    fn u16_and_f32_samples_and_a_stride_give_the_same_answer() {
        let (w, h) = (24, 12);
        let depth: Vec<f32> = (0..w * h).map(|i| 1.0 + (i % 7) as f32 * 0.01).collect();
        let raw: Vec<u16> = (0..w * h).map(|i| if i % 3 == 0 { 5000 + (i % 11) as u16 * 10 } else { 0 }).collect();
        let metres: Vec<f32> = raw.iter().map(|&r| f32::from(r) / 5000.0).collect();
        let mut strided = vec![0u16; (w + 5) * h];
        for y in 0..h {
            strided[y * (w + 5)..y * (w + 5) + w].copy_from_slice(&raw[y * w..(y + 1) * w]);
        }
        let mut pass = SamplePassThrough::with_max_width(64);
        let colours = grey(w as u32, h as u32);
        let rgb = RgbImage::packed(&colours, w as u32, h as u32);
        let mut a = depth.clone();
        pass.apply(&mut a, &SparseDepth::packed_u16(&raw, 5000.0, w as u32, h as u32), &rgb);
        let mut b = depth.clone();
        pass.apply(&mut b, &SparseDepth::packed_f32(&metres, w as u32, h as u32), &rgb);
        let mut c = depth.clone();
        let sparse = SparseDepth {
            pixels: DepthPixels::U16 { data: &strided, scale: 5000.0 },
            width: w as u32,
            height: h as u32,
            stride_px: w + 5,
        };
        pass.apply(&mut c, &sparse, &rgb);
        for ((x, y), z) in a.iter().zip(&b).zip(&c) {
            assert!((x - y).abs() < 1e-6 && x == z);
        }
        assert_ne!(a, depth);
    }
}
