//! Accurate depth samples passed through at sensor resolution (docs/design.md §4, "Samples at
//! sensor resolution").
//!
//! The depth graph answers at model resolution from block means of the samples, so when its
//! depth is enlarged to the sensor, an accurate sample's own value and position are lost (at a
//! depth edge the enlarged value lies between the two surfaces). Here, after the enlargement,
//! every sample's residual against the enlarged depth is spread to its neighbours and added,
//! and the samples themselves are written through — as far as the image's samples agree with
//! the net: the gain falls from 1 to 0 as the median relative residual goes from
//! [`GATE_FULL`] to [`GATE_NONE`], so noisy input (the paper's σ = 0.5·D: a median near 0.33)
//! keeps the net's answer; and from 1 to 0 as the samples' density goes from [`DENSE_FULL`]
//! to [`DENSE_NONE`]: samples on most pixels (ToF, dense stereo) carry their sensor's noise
//! everywhere, and the net, which sees their block means, is then the better estimate (a
//! simulated training room, 8 frames of ToF: 57 mm RMSE without, 64 with). Training's
//! evaluation applies the same rule (`train/dfinenet_train/pass_through.py`).
//!
//! The spread is computed on 2×2 blocks of the sensor: each sample's residual and weight
//! splatted to the blocks around it (¾ to its own block, ¼ to the neighbour on its side, each
//! way: the transpose of the bilinear enlargement, so a sample keeps its position within its
//! block), a [1, 14, 1] / 16 filter across blocks each way, their ratio, and that correction
//! enlarged bilinearly to the pixels (the depth's exact-2× weights). Together a kernel of
//! σ = √2 pixels centred on the sample, as the 9×9 binomial at the pixels it replaced (with a
//! quarter of the pixels to filter; RMSE within 0.2 % of it on the training sequences,
//! docs/latency.md, "Our stages").
//!
//! Memory: eight rows of samples and a few rows of block sums and corrections, made once for
//! the widest sensor a frame may have; a frame allocates nothing.

use crate::frame::{is_valid_metres, DepthPixels, SparseDepth, MAX_SENSOR_SIDE_PX};

/// Median relative residual |sample / depth − 1| at or below which samples pass fully.
pub const GATE_FULL: f32 = 0.02;
/// Median relative residual at or above which the net's depth is kept as it is.
pub const GATE_NONE: f32 = 0.05;
/// Sample density (share of pixels) up to which samples pass fully.
pub const DENSE_FULL: f32 = 0.25;
/// Sample density from which the net's depth is kept as it is.
pub const DENSE_NONE: f32 = 0.5;
/// Added to the filtered sample density before dividing: where samples are few (a few
/// hundred points over the image), the spread residual fades instead of reaching far.
pub const SPREAD_EPS: f32 = 0.02;
/// How far a residual reaches, in pixels each way: the splat's neighbouring block, the
/// filter's and the enlargement's quarter, 5 pixels at most.
pub const REACH: usize = 5;
/// The filter across blocks, [1, CENTRE, 1] / (CENTRE + 2): its variance (1/8 block², ½ pixel²)
/// added to the splat's and the enlargement's (¾ pixel² each) gives the 9×9 binomial's 2 pixel².
const CENTRE: f32 = 14.0;
/// Decoded sample rows kept: a row is written four or five rows after it was splatted (its
/// correction row needs the next block row, complete two pixel rows after its own).
const SAMPLE_RING: usize = 8;
/// Block rows being splatted into (a pixel row feeds its own and one neighbour), and filtered
/// block rows kept (the vertical filter reads three).
const BLOCK_RING: usize = 3;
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
    /// 0 (net kept) … 1 (samples passed through): the product of the two gates.
    pub gain: f32,
}

impl PassThroughStats {
    /// A frame with no usable sample (none valid, or a plane of another size): nothing done.
    pub const NO_SAMPLES: Self = Self { samples: 0, median_residual: f32::INFINITY, gain: 0.0 };
}

/// The pass-through's buffers (see the module's documentation).
pub struct SamplePassThrough {
    max_width: usize,
    /// `SAMPLE_RING` rows of samples in metres (0 = none), row `y` in slot `y % SAMPLE_RING`.
    samples: Vec<f32>,
    /// One pixel row's residuals and weights (1 at a sample), one pixel of padding on the
    /// left and two on the right.
    pixel_residual: Vec<f32>,
    pixel_weight: Vec<f32>,
    /// The same splatted across to its blocks.
    row_residual: Vec<f32>,
    row_weight: Vec<f32>,
    /// `BLOCK_RING` block rows being summed, with one replicated block each side; block row
    /// `j` in slot `j % BLOCK_RING`.
    sum_residual: Vec<f32>,
    sum_weight: Vec<f32>,
    /// `BLOCK_RING` block rows of them filtered across, block row `j` in slot `j % BLOCK_RING`.
    residual_rows: Vec<f32>,
    weight_rows: Vec<f32>,
    /// Two block rows of the correction (× gain), block row `j` in slot `j % 2`.
    correction: Vec<f32>,
    /// One block row of the correction blended between two, with one replicated block each
    /// side, and that row enlarged to the pixels.
    blend: Vec<f32>,
    change: Vec<f32>,
    /// Whether this CPU runs the AVX2 build of the loops (the same arithmetic, 8 lanes).
    avx2: bool,
}

impl SamplePassThrough {
    /// Buffers for sensors up to [`MAX_SENSOR_SIDE_PX`] wide.
    pub fn new() -> Self {
        Self::with_max_width(MAX_SENSOR_SIDE_PX as usize)
    }

    fn with_max_width(max_width: usize) -> Self {
        let blocks = max_width.div_ceil(2);
        Self {
            max_width,
            samples: vec![0.0; SAMPLE_RING * max_width],
            pixel_residual: vec![0.0; max_width + 3],
            pixel_weight: vec![0.0; max_width + 3],
            row_residual: vec![0.0; blocks],
            row_weight: vec![0.0; blocks],
            sum_residual: vec![0.0; BLOCK_RING * (blocks + 2)],
            sum_weight: vec![0.0; BLOCK_RING * (blocks + 2)],
            residual_rows: vec![0.0; BLOCK_RING * blocks],
            weight_rows: vec![0.0; BLOCK_RING * blocks],
            correction: vec![0.0; 2 * blocks],
            blend: vec![0.0; blocks + 2],
            change: vec![0.0; max_width],
            avx2: avx2_available(),
        }
    }

    /// Corrects `depth` (the enlarged net depth, the sparse input's width × height, row-major)
    /// in place with the samples of `sparse`. A plane of another size is left as it is.
    pub fn apply(&mut self, depth: &mut [f32], sparse: &SparseDepth<'_>) -> PassThroughStats {
        let (w, h) = (sparse.width as usize, sparse.height as usize);
        if w == 0 || h == 0 || w > self.max_width || depth.len() != w * h {
            return PassThroughStats::NO_SAMPLES;
        }
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: `avx2` is true only where the CPU reports AVX2 (`avx2_available`).
            return unsafe { self.gate_and_spread_avx2(depth, sparse, w, h) };
        }
        self.gate_and_spread(depth, sparse, w, h)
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
    ) -> PassThroughStats {
        self.gate_and_spread(depth, sparse, w, h)
    }

    #[inline(always)]
    fn gate_and_spread(&mut self, depth: &mut [f32], sparse: &SparseDepth<'_>, w: usize, h: usize) -> PassThroughStats {
        let stats = self.gate(depth, sparse, w, h);
        if stats.gain > 0.0 {
            self.spread(depth, sparse, w, h, stats.gain);
        }
        stats
    }

    /// The median relative residual and the gain it gives.
    #[inline(always)]
    fn gate(&mut self, depth: &[f32], sparse: &SparseDepth<'_>, w: usize, h: usize) -> PassThroughStats {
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
        let gain = agreement * sparseness;
        PassThroughStats { samples: total, median_residual, gain }
    }

    /// Adds the spread residuals (× `gain`) and blends the samples in, row by row. Block row
    /// `j` is complete once pixel row `2j + 2` is splatted, correction row `k` once block row
    /// `k + 1` is, and pixel rows `2k − 1` and `2k` are then written: every row is splatted
    /// from the depth as enlarged, before it is written.
    #[inline(always)]
    fn spread(&mut self, depth: &mut [f32], sparse: &SparseDepth<'_>, w: usize, h: usize, gain: f32) {
        let (bw, bh) = (w.div_ceil(2), h.div_ceil(2));
        let (mut blocks, mut corrections, mut written) = (0, 0, 0);
        for y in 0..h {
            self.splat_row(depth, sparse, w, bh, y);
            let complete = if y + 1 == h { bh } else { y / 2 };
            while blocks < complete {
                self.filter_block_row(bw, blocks);
                blocks += 1;
                // before the next filtered row takes the oldest slot of the ring
                while corrections < bh && (corrections + 2 <= blocks || blocks == bh) {
                    let k = corrections;
                    self.correction_row(bw, bh, k, gain);
                    corrections += 1;
                    let last = if k + 1 == bh { h } else { (2 * k + 1).min(h) };
                    while written < last {
                        self.write_row(depth, w, bh, written, gain);
                        written += 1;
                    }
                }
            }
        }
    }

    /// Pixel row `y`'s residuals and weights (as means per pixel: ¼) splatted across to its
    /// blocks, then down: ¾ to block row `y / 2`, ¼ to the neighbour on its side (all to its
    /// own at the image's edge).
    #[inline(always)]
    fn splat_row(&mut self, depth: &[f32], sparse: &SparseDepth<'_>, w: usize, bh: usize, y: usize) {
        let bw = w.div_ceil(2);
        let slot = (y % SAMPLE_RING) * w;
        let samples = self.samples.get_mut(slot..slot + w).unwrap_or(&mut []);
        sample_row(sparse, y, samples);
        let row = depth.get(y * w..(y + 1) * w).unwrap_or(&[]);
        let residual = self.pixel_residual.get_mut(1..w + 1).unwrap_or(&mut []);
        let weight = self.pixel_weight.get_mut(1..w + 1).unwrap_or(&mut []);
        residuals_and_weights(samples, row, residual, weight);
        splat_across(&mut self.pixel_residual, w, self.row_residual.get_mut(..bw).unwrap_or(&mut []));
        splat_across(&mut self.pixel_weight, w, self.row_weight.get_mut(..bw).unwrap_or(&mut []));
        let (residual, weight) = (self.row_residual.get(..bw).unwrap_or(&[]), self.row_weight.get(..bw).unwrap_or(&[]));
        // ¾ and ¼, times the ¼ that makes the sums means per pixel (powers of two: the same
        // values as scaling each residual first)
        for (block, share) in [(y / 2, 0.1875), (neighbour(y, bh), 0.0625)] {
            let slot = (block % BLOCK_RING) * (bw + 2) + 1;
            let sums = self.sum_residual.get_mut(slot..slot + bw).unwrap_or(&mut []);
            for (sum, &r) in sums.iter_mut().zip(residual) {
                *sum += share * r;
            }
            let counts = self.sum_weight.get_mut(slot..slot + bw).unwrap_or(&mut []);
            for (count, &m) in counts.iter_mut().zip(weight) {
                *count += share * m;
            }
        }
    }

    /// Block row `j`, complete, filtered [1, CENTRE, 1] across into the ring of filtered rows;
    /// its slot of sums is cleared for block row `j + BLOCK_RING`.
    #[inline(always)]
    fn filter_block_row(&mut self, bw: usize, j: usize) {
        let sums = (j % BLOCK_RING) * (bw + 2);
        let slot = (j % BLOCK_RING) * bw;
        for (ring, filtered) in
            [(&mut self.sum_residual, &mut self.residual_rows), (&mut self.sum_weight, &mut self.weight_rows)]
        {
            let padded = ring.get_mut(sums..sums + bw + 2).unwrap_or(&mut []);
            filter_across(padded, bw, filtered.get_mut(slot..slot + bw).unwrap_or(&mut []));
            padded.fill(0.0);
        }
    }

    /// Correction row `k` (× `gain`): filtered block rows `k − 1`, `k`, `k + 1` (edges
    /// replicated) filtered [1, CENTRE, 1] down, their ratio.
    #[inline(always)]
    fn correction_row(&mut self, bw: usize, bh: usize, k: usize, gain: f32) {
        let slots = [k.saturating_sub(1), k, (k + 1).min(bh - 1)].map(|j| (j % BLOCK_RING) * bw);
        fn rows(ring: &[f32], slots: [usize; 3], bw: usize) -> [&[f32]; 3] {
            slots.map(|slot| ring.get(slot..slot + bw).unwrap_or(&[]))
        }
        let [r0, r1, r2] = rows(&self.residual_rows, slots, bw);
        let [m0, m1, m2] = rows(&self.weight_rows, slots, bw);
        let own = (k % 2) * bw;
        let out = self.correction.get_mut(own..own + bw).unwrap_or(&mut []);
        let residual = r0.iter().zip(r1).zip(r2).map(|((a, b), c)| a + CENTRE * b + c);
        let weight = m0.iter().zip(m1).zip(m2).map(|((a, b), c)| a + CENTRE * b + c);
        // the filter's two divisions by CENTRE + 2 cancel in the ratio but for the floor
        let floor = (CENTRE + 2.0) * (CENTRE + 2.0) * SPREAD_EPS;
        for ((o, r), m) in out.iter_mut().zip(residual).zip(weight) {
            *o = gain * r / (m + floor);
        }
    }

    /// Row `y` of the output: the correction enlarged (rows `2k − 1`, `2k` from correction
    /// rows `k − 1` and `k`, ¼ and ¾; then across the same way), added; at a sample, the
    /// sample blended in instead.
    #[inline(always)]
    fn write_row(&mut self, depth: &mut [f32], w: usize, bh: usize, y: usize, gain: f32) {
        let bw = w.div_ceil(2);
        let (near, far) = (y / 2, neighbour(y, bh));
        let row_of = |k: usize| self.correction.get((k % 2) * bw..(k % 2) * bw + bw).unwrap_or(&[]);
        let (near, far) = (row_of(near), row_of(far));
        let blend = self.blend.get_mut(1..bw + 1).unwrap_or(&mut []);
        for ((b, &n), &f) in blend.iter_mut().zip(near).zip(far) {
            *b = 0.75 * n + 0.25 * f;
        }
        let change = self.change.get_mut(..w).unwrap_or(&mut []);
        enlarge_across(&mut self.blend, bw, change);
        let slot = (y % SAMPLE_RING) * w;
        let samples = self.samples.get(slot..slot + w).unwrap_or(&[]);
        let row = depth.get_mut(y * w..(y + 1) * w).unwrap_or(&mut []);
        for ((d, &c), &s) in row.iter_mut().zip(change.iter()).zip(samples) {
            *d = if s > 0.0 { *d + gain * (s - *d) } else { *d + c };
        }
    }
}

/// The block beside pixel `p`'s (of `n` blocks) on its side: `p / 2 − 1` for an even `p`,
/// `p / 2 + 1` for an odd one; its own block where that is outside.
#[inline(always)]
fn neighbour(p: usize, n: usize) -> usize {
    let own = p / 2;
    if p.is_multiple_of(2) {
        own.saturating_sub(1)
    } else if own + 1 < n {
        own + 1
    } else {
        own
    }
}

impl Default for SamplePassThrough {
    fn default() -> Self {
        Self::new()
    }
}

/// Whether the AVX2 build of the filtering can run here.
fn avx2_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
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
    // bytes that are 0 or 1, times this, gather their low bits into the top byte
    const GATHER: u64 = 0x0102_0408_1020_4080;
    for (c, chunk) in row.chunks(64).enumerate() {
        let mut flags = [0u8; 64];
        if let Ok(whole) = <&[T; 64]>::try_from(chunk) {
            // a fixed length, so that the compiler vectorises it
            for (flag, v) in flags.iter_mut().zip(whole) {
                *flag = u8::from(valid(v));
            }
        } else {
            for (flag, v) in flags.iter_mut().zip(chunk) {
                *flag = u8::from(valid(v));
            }
        }
        let mut mask = 0u64;
        for (j, bytes) in flags.chunks_exact(8).enumerate() {
            let mut word = [0u8; 8];
            word.copy_from_slice(bytes);
            mask |= (u64::from_le_bytes(word).wrapping_mul(GATHER) >> 56) << (8 * j);
        }
        while mask != 0 {
            let k = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            if let Some(v) = chunk.get(k) {
                f(c * 64 + k, v);
            }
        }
    }
}

/// Row `y` of the sparse input in metres, 0 where there is no valid sample.
#[inline(always)]
fn sample_row(sparse: &SparseDepth<'_>, y: usize, out: &mut [f32]) {
    let start = y * sparse.stride_px;
    let end = start + out.len();
    match sparse.pixels {
        DepthPixels::U16 { data, scale } => {
            let per_raw = 1.0 / scale;
            for (o, &raw) in out.iter_mut().zip(data.get(start..end).unwrap_or(&[])) {
                *o = f32::from(raw) * per_raw;
            }
        }
        DepthPixels::F32Metres { data } => {
            for (o, &d) in out.iter_mut().zip(data.get(start..end).unwrap_or(&[])) {
                *o = if is_valid_metres(d) { d } else { 0.0 };
            }
        }
    }
}

/// `residual = sample − depth` and `weight = 1` at a sample, 0 elsewhere: indexed over one
/// length, which the compiler vectorises (written as a zip of the four slices, it compiled a
/// branch per pixel, a coin toss on sparse input).
#[allow(clippy::indexing_slicing)] // every slice is cut to `n`, the shortest length, first
#[inline(always)]
fn residuals_and_weights(samples: &[f32], depth: &[f32], residual: &mut [f32], weight: &mut [f32]) {
    let n = samples.len().min(depth.len()).min(residual.len()).min(weight.len());
    let (samples, depth, residual, weight) = (&samples[..n], &depth[..n], &mut residual[..n], &mut weight[..n]);
    for i in 0..n {
        let s = samples[i];
        let valid = s > 0.0;
        residual[i] = if valid { s - depth[i] } else { 0.0 };
        weight[i] = f32::from(u8::from(valid));
    }
}

/// `out` (a row's blocks) from `padded`, the row's `w` pixels at `1..=w`: block `i` takes ¾ of
/// pixels `2i`, `2i + 1` and ¼ of pixels `2i − 1`, `2i + 2` (each pixel ¾ to its own block, ¼
/// to the one on its side). The ends are set here: a first or last pixel whose neighbouring
/// block would be outside gives it to its own (the padding replicates it), an odd row's last
/// block has no second pixel (the padding is zero).
#[allow(clippy::indexing_slicing)] // the views are cut to `n` pairs first
#[inline(always)]
fn splat_across(padded: &mut [f32], w: usize, out: &mut [f32]) {
    let n = w.div_ceil(2);
    if w == 0 || padded.len() < w + 3 || out.len() < n {
        return;
    }
    padded[0] = padded[1];
    if w.is_multiple_of(2) {
        padded[w + 1] = padded[w];
        padded[w + 2] = 0.0;
    } else {
        padded[w + 1] = 0.0;
        padded[w + 2] = 0.0;
    }
    let (padded, out) = (&padded[..2 * n + 2], &mut out[..n]);
    for i in 0..n {
        out[i] = 0.75 * (padded[2 * i + 1] + padded[2 * i + 2]) + 0.25 * (padded[2 * i] + padded[2 * i + 3]);
    }
}

/// `out[i] = (p[i] + CENTRE · p[i + 1] + p[i + 2])` over `padded`, whose blocks `1..=n` hold a row
/// and whose two ends are set here to replicate its first and last block.
#[allow(clippy::indexing_slicing)] // `out` and the three views are cut to one length first
#[inline(always)]
fn filter_across(padded: &mut [f32], n: usize, out: &mut [f32]) {
    if n == 0 || padded.len() < n + 2 {
        return;
    }
    padded[0] = padded[1];
    padded[n + 1] = padded[n];
    let n = n.min(out.len());
    let (a, b, c) = (&padded[..n], &padded[1..n + 1], &padded[2..n + 2]);
    let out = &mut out[..n];
    for i in 0..n {
        out[i] = a[i] + CENTRE * b[i] + c[i];
    }
}

/// `out` (the pixels of a row) from `padded`, the row's blocks `1..=n` with their first and
/// last replicated at its two ends: pixel `2i` is ¾ of block `i` and ¼ of block `i − 1`, pixel
/// `2i + 1` ¾ of block `i` and ¼ of block `i + 1` (a bilinear enlargement by 2, as the depth's).
#[allow(clippy::indexing_slicing)] // the views are cut to `n` blocks and `out` to `2n` first
#[inline(always)]
fn enlarge_across(padded: &mut [f32], n: usize, out: &mut [f32]) {
    if n == 0 || padded.len() < n + 2 || out.len() > 2 * n {
        return;
    }
    padded[0] = padded[1];
    padded[n + 1] = padded[n];
    let (left, mid, right) = (&padded[..n], &padded[1..n + 1], &padded[2..n + 2]);
    let whole = out.len() / 2;
    for (i, pair) in out.chunks_exact_mut(2).enumerate().take(whole) {
        pair[0] = 0.75 * mid[i] + 0.25 * left[i];
        pair[1] = 0.75 * mid[i] + 0.25 * right[i];
    }
    if out.len() % 2 == 1 {
        // an odd width: the last pixel alone in its block
        let last = out.len() - 1;
        out[last] = 0.75 * mid[whole] + 0.25 * left[whole];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(depth: &mut [f32], samples: &[f32], w: u32, h: u32) -> PassThroughStats {
        let mut pass = SamplePassThrough::with_max_width(64);
        pass.apply(depth, &SparseDepth::packed_f32(samples, w, h))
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
        assert_eq!(stats.gain, 0.0);
        assert!(depth.iter().all(|&d| d == 1.0));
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
    fn a_nan_depth_does_not_spread_beyond_its_neighbourhood() {
        let (w, h) = (30, 30);
        let (mut depth, samples) = accurate(w, h);
        depth[14 * w + 15] = f32::NAN; // a sample's pixel
        let stats = run(&mut depth, &samples, w as u32, h as u32);
        assert_eq!(stats.gain, 1.0);
        let nan: Vec<usize> = depth.iter().enumerate().filter(|(_, d)| d.is_nan()).map(|(i, _)| i).collect();
        assert!(nan.iter().all(|&i| (i / w).abs_diff(14) <= REACH && (i % w).abs_diff(15) <= REACH), "{nan:?}");
    }

    /// The cases `train/tests/test_pass_through.py` computes with training's copy of the rule
    /// (a sloped plane with a step, samples 2.71 % off on a lattice): both must give these
    /// numbers, at an even size and at an odd one (a last block of one row and one column).
    fn shared_case(w: usize, h: usize) -> (Vec<f32>, PassThroughStats) {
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
        (depth, stats)
    }

    fn assert_values(depth: &[f32], w: usize, sum: f64, values: [((usize, usize), f32); 4]) {
        let total: f64 = depth.iter().map(|&d| f64::from(d)).sum();
        assert!((total - sum).abs() < 1e-3, "{total}");
        for ((y, x), want) in values {
            assert!((depth[y * w + x] - want).abs() < 1e-5, "({y}, {x}): {}", depth[y * w + x]);
        }
    }

    #[test]
    fn the_shared_cases_give_trainings_numbers() {
        let (depth, stats) = shared_case(40, 30);
        assert!((stats.gain - 0.758_333_3).abs() < 1e-6, "{stats:?}");
        assert!((stats.median_residual - 0.027_25).abs() < 1e-7);
        assert_values(
            &depth,
            40,
            1948.0976,
            [((16, 3), 1.558_237), ((15, 20), 1.409_639), ((0, 0), 0.979_449_15), ((29, 39), 2.275_49)],
        );
        let (depth, stats) = shared_case(41, 31);
        assert_eq!(stats, PassThroughStats { samples: 115, ..stats });
        assert_values(
            &depth,
            41,
            2086.7020,
            [((16, 3), 1.558_237), ((15, 20), 1.409_639), ((0, 0), 0.979_449_15), ((30, 40), 2.267_299)],
        );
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
    fn planes_of_one_row_or_column_and_odd_sizes_pass_their_samples() {
        for (w, h) in [(1, 1), (1, 9), (9, 1), (2, 3), (3, 2), (5, 7), (12, 1)] {
            let depth: Vec<f32> = (0..w * h).map(|i| 1.0 + 0.01 * i as f32).collect();
            // one sample in five, 1 % off (one sample alone on a small plane is too dense)
            let samples: Vec<f32> =
                depth.iter().enumerate().map(|(i, &d)| if i % 5 == 2 { d * 1.01 } else { 0.0 }).collect();
            let mut out = depth.clone();
            let stats = run(&mut out, &samples, w as u32, h as u32);
            assert!(out.iter().all(|d| d.is_finite()), "{w}×{h}: {out:?}");
            for ((&o, &s), &d) in out.iter().zip(&samples).zip(&depth) {
                if s > 0.0 {
                    assert!((o - (d + stats.gain * (s - d))).abs() < 1e-6, "{w}×{h}: {o} for {s}");
                }
            }
        }
    }

    #[test]
    fn the_avx2_build_gives_the_same_values() {
        let (w, h) = (40, 30);
        let (depth, samples) = accurate(w, h);
        let depth: Vec<f32> = depth.iter().enumerate().map(|(i, &d)| d + (i % 13) as f32 * 0.003).collect();
        let sparse = SparseDepth::packed_f32(&samples, w as u32, h as u32);
        let mut portable = SamplePassThrough::with_max_width(64);
        portable.avx2 = false;
        let mut a = depth.clone();
        let stats_a = portable.apply(&mut a, &sparse);
        let mut native = SamplePassThrough::with_max_width(64);
        let mut b = depth.clone();
        let stats_b = native.apply(&mut b, &sparse);
        assert_eq!((stats_a, a), (stats_b, b), "avx2 here: {}", native.avx2);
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
        let mut a = depth.clone();
        pass.apply(&mut a, &SparseDepth::packed_u16(&raw, 5000.0, w as u32, h as u32));
        let mut b = depth.clone();
        pass.apply(&mut b, &SparseDepth::packed_f32(&metres, w as u32, h as u32));
        let mut c = depth.clone();
        let sparse = SparseDepth {
            pixels: DepthPixels::U16 { data: &strided, scale: 5000.0 },
            width: w as u32,
            height: h as u32,
            stride_px: w + 5,
        };
        pass.apply(&mut c, &sparse);
        for ((x, y), z) in a.iter().zip(&b).zip(&c) {
            assert!((x - y).abs() < 1e-6 && x == z);
        }
        assert_ne!(a, depth);
    }
}
