//! Frame → model input tensors, and model depth → sensor resolution. Allocation-free:
//! every function writes into a buffer its caller made at init.
//!
//! Resampling is separable in its weights but evaluated per output pixel, so no
//! intermediate buffer (whose size would depend on the sensor resolution) is needed.
//! - shrinking (the usual case, 640×480 → 320×240): exact area averaging; each output
//!   pixel is the coverage-weighted mean of the source pixels under it;
//! - enlarging: bilinear with pixel centres at `i + 0.5`.

use crate::frame::{is_valid_metres, DepthPixels, RgbImage, SparseDepth};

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

/// Output columns handled per block by the integer-ratio paths: their accumulators live on
/// the stack (no buffer whose size depends on the sensor), and a block's source bytes stay
/// in L1 while its `k` rows are summed.
const BLOCK: usize = 128;

/// The k×k box average with integer sums: the same values as the general area path (up to
/// f32 rounding), and a tight loop the compiler vectorises (a const `K` for the usual 2 and 4).
fn rgb_box_to_normalised_chw(src: &RgbImage<'_>, k: usize, dst_w: usize, dst_h: usize, out: &mut [f32]) {
    match k {
        2 => rgb_box2(src, dst_w, dst_h, out),
        4 => rgb_box::<4>(src, dst_w, dst_h, &BOX4_NORMALISED, out),
        _ => rgb_box_any(src, k, dst_w, dst_h, out),
    }
}

/// `normalise(s / area)` for every sum `s` of a box of `area` bytes, in the order of
/// operations the general path uses, so a table entry is that value bit for bit.
#[allow(clippy::indexing_slicing)] // s < N, checked at compile time anyway
const fn box_normalised<const N: usize>(area: f32) -> [f32; N] {
    let mut table = [0.0f32; N];
    let mut s = 0;
    while s < N {
        table[s] = ((s as f32 / area) / 255.0 - 0.5) / 0.5;
        s += 1;
    }
    table
}

/// [`box_normalised`] for 2×2 and 4×4 boxes (sums up to 4·255 and 16·255): built at compile
/// time, so a frame's normalisation is a table look-up instead of two divisions per value.
static BOX2_NORMALISED: [f32; 4 * 255 + 1] = box_normalised(4.0);
static BOX4_NORMALISED: [f32; 16 * 255 + 1] = box_normalised(16.0);

/// [`rgb_box`] for K = 2 (640×480 → 320×240, the usual depth input): a pixel's two source
/// rows as 6-byte pairs, one pass per output row, so the sums vectorise.
fn rgb_box2(src: &RgbImage<'_>, dst_w: usize, dst_h: usize, out: &mut [f32]) {
    let plane = dst_w * dst_h;
    let (r_plane, rest) = out.split_at_mut(plane.min(out.len()));
    let (g_plane, b_plane) = rest.split_at_mut(plane.min(rest.len()));
    let look_up = |sum: u16| BOX2_NORMALISED.get(usize::from(sum)).copied().unwrap_or(0.0);
    let rows =
        r_plane.chunks_exact_mut(dst_w).zip(g_plane.chunks_exact_mut(dst_w)).zip(b_plane.chunks_exact_mut(dst_w));
    for (y, ((r, g), b)) in rows.take(dst_h).enumerate() {
        let row0 = src.row(2 * y).get(..6 * dst_w).unwrap_or(&[]);
        let row1 = src.row(2 * y + 1).get(..6 * dst_w).unwrap_or(&[]);
        let pixels =
            r.iter_mut().zip(g.iter_mut()).zip(b.iter_mut()).zip(row0.chunks_exact(6)).zip(row1.chunks_exact(6));
        for ((((dr, dg), db), p), q) in pixels {
            if let ([r0, g0, b0, r1, g1, b1], [r2, g2, b2, r3, g3, b3]) = (p, q) {
                let sum =
                    |a: &u8, b: &u8, c: &u8, d: &u8| u16::from(*a) + u16::from(*b) + u16::from(*c) + u16::from(*d);
                *dr = look_up(sum(r0, r1, r2, r3));
                *dg = look_up(sum(g0, g1, g2, g3));
                *db = look_up(sum(b0, b1, b2, b3));
            }
        }
    }
}

fn rgb_box<const K: usize>(src: &RgbImage<'_>, dst_w: usize, dst_h: usize, normalised: &[f32], out: &mut [f32]) {
    let plane = dst_w * dst_h;
    let (r_plane, rest) = out.split_at_mut(plane.min(out.len()));
    let (g_plane, b_plane) = rest.split_at_mut(plane.min(rest.len()));
    let look_up = |sum: u16| normalised.get(usize::from(sum)).copied().unwrap_or(0.0);
    for y in 0..dst_h {
        for x0 in (0..dst_w).step_by(BLOCK) {
            let n = BLOCK.min(dst_w - x0);
            let mut acc = [[0u16; 3]; BLOCK];
            for sy in y * K..y * K + K {
                let row = src.row(sy).get(3 * K * x0..3 * K * (x0 + n)).unwrap_or(&[]);
                for (a, px) in acc.iter_mut().zip(row.chunks_exact(3 * K)) {
                    for p in px.chunks_exact(3) {
                        for (sum, &v) in a.iter_mut().zip(p) {
                            // K² · 255 ≤ 4080 fits u16
                            *sum += u16::from(v);
                        }
                    }
                }
            }
            let i = y * dst_w + x0;
            let r = r_plane.get_mut(i..i + n).unwrap_or(&mut []);
            let g = g_plane.get_mut(i..i + n).unwrap_or(&mut []);
            let b = b_plane.get_mut(i..i + n).unwrap_or(&mut []);
            for (((dr, dg), db), &[sr, sg, sb]) in r.iter_mut().zip(g.iter_mut()).zip(b.iter_mut()).zip(&acc) {
                *dr = look_up(sr);
                *dg = look_up(sg);
                *db = look_up(sb);
            }
        }
    }
}

fn rgb_box_any(src: &RgbImage<'_>, k: usize, dst_w: usize, dst_h: usize, out: &mut [f32]) {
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
                    *dst = normalise(sum as f32 / area);
                }
            }
        }
    }
}

/// The 2×2 mean of each of `channels` planes of `src` (`src_w`×`src_h`, CHW) into `dst`
/// (`src_w/2`×`src_h/2`). On the engine's normalised depth-resolution RGB this is the pose
/// input without a second pass over the sensor image: the mean of four normalised k×k box
/// means is the normalised 2k×2k box mean (normalisation is affine), up to f32 rounding.
pub fn halve_chw(src: &[f32], src_w: usize, src_h: usize, channels: usize, dst: &mut [f32]) {
    let (dst_w, dst_h) = (src_w / 2, src_h / 2);
    if dst_w == 0 || dst_h == 0 {
        return;
    }
    let src_planes = src.chunks_exact(src_w * src_h).take(channels);
    for (plane, out) in src_planes.zip(dst.chunks_exact_mut(dst_w * dst_h)) {
        shrink_plane_box(plane, src_w, 2, out, dst_w, dst_h);
    }
}

/// Whether the pose input (`pose_w`×`pose_h`) can be taken from the depth input
/// (`depth_w`×`depth_h`) by [`halve_chw`] instead of from the sensor image: the depth input is
/// exactly twice the pose input and an exact box reduction of the sensor image.
pub fn pose_input_from_depth_input(
    src_w: usize,
    src_h: usize,
    depth_w: usize,
    depth_h: usize,
    pose_w: usize,
    pose_h: usize,
) -> bool {
    depth_w == 2 * pose_w && depth_h == 2 * pose_h && integer_ratio(src_w, src_h, depth_w, depth_h).is_some()
}

/// Downsamples sparse depth to `dst_w`×`dst_h`: each output pixel takes the mean of the
/// valid samples under it (contract version 2, `dfinenet.sparse_reduction = block-mean`,
/// docs/design.md §4), or 0 when none is valid. Writes `depth_m × input_scale`.
///
/// The mean, not the nearest surface: the minimum of several noisy samples is biased low and
/// taught the version-1 net to distrust accurate ones. A missing sample is never blended in
/// (it is not a zero depth). Training reduces with the same rule (`dfinenet_train.data.
/// resize_depth`); the shipped reference fixture holds both sides of it. Returns the number
/// of valid output pixels.
pub fn sparse_depth_to_input(
    src: &SparseDepth<'_>,
    dst_w: usize,
    dst_h: usize,
    input_scale: f32,
    out: &mut [f32],
) -> u32 {
    let (src_w, src_h) = (src.width as usize, src.height as usize);
    match integer_ratio(src_w, src_h, dst_w, dst_h) {
        Some(2) => sparse_box_mean::<2>(src, dst_w, dst_h, input_scale, out),
        Some(4) => sparse_box_mean::<4>(src, dst_w, dst_h, input_scale, out),
        _ => sparse_footprint_mean(src, dst_w, dst_h, input_scale, out),
    }
}

/// A block's mean of raw u16 values from their exact integer sum and count, both paths' one
/// formula; `factor` is the input scale over the units per metre. Branch-free: with sparse
/// input, whether a block holds a sample is a coin toss (a missing block has sum 0, so 0).
#[inline]
fn raw_block_mean(sum: u64, count: u32, factor: f64) -> f32 {
    (sum as f64 * factor / f64::from(count.max(1))) as f32
}

/// `input_scale / c` for every count `c` of a block up to 4×4 (0 for none): an f32 block's
/// mean is its sum times this, the same number the footprint path computes for its count.
#[inline]
fn metres_mean_factor(input_scale: f32, count: u32) -> f32 {
    if count == 0 {
        0.0
    } else {
        input_scale / count as f32
    }
}

/// A valid sample as itself, a missing one as +0.0 (which leaves a sum as it was), and
/// whether it was valid: a select, not a branch, so the loops over it vectorise.
#[inline]
fn masked_metres(d: f32) -> (f32, u32) {
    let valid = is_valid_metres(d);
    (if valid { d } else { 0.0 }, u32::from(valid))
}

/// [`sparse_depth_to_input`] for any ratio: the mean over each output pixel's footprint,
/// summed in source row-major order as the block paths sum.
fn sparse_footprint_mean(src: &SparseDepth<'_>, dst_w: usize, dst_h: usize, input_scale: f32, out: &mut [f32]) -> u32 {
    let (src_w, src_h) = (src.width as usize, src.height as usize);
    let mut valid = 0;
    let mut cells = out.iter_mut();
    for y in 0..dst_h {
        let (y0, y1) = footprint(y, src_h, dst_h);
        for x in 0..dst_w {
            let (x0, x1) = footprint(x, src_w, dst_w);
            let rows = (y0..y1).map(|sy| sy * src.stride_px + x0..sy * src.stride_px + x1);
            let (mean, count) = match src.pixels {
                DepthPixels::U16 { data, scale } => {
                    let (mut sum, mut count) = (0u64, 0u32);
                    for raw in rows.flat_map(|r| data.get(r).unwrap_or(&[])) {
                        sum += u64::from(*raw);
                        count += u32::from(*raw > 0);
                    }
                    (raw_block_mean(sum, count, f64::from(input_scale) / f64::from(scale)), count)
                }
                DepthPixels::F32Metres { data } => {
                    let (mut sum, mut count) = (0.0f32, 0u32);
                    for d in rows.flat_map(|r| data.get(r).unwrap_or(&[])) {
                        let (m, v) = masked_metres(*d);
                        sum += m;
                        count += v;
                    }
                    (sum * metres_mean_factor(input_scale, count), count)
                }
            };
            valid += u32::from(count > 0);
            if let Some(cell) = cells.next() {
                *cell = mean;
            }
        }
    }
    valid
}

/// [`sparse_depth_to_input`] for an exact `K`× reduction: the same block mean on K×K blocks,
/// accumulated over whole source rows, `BLOCK` output columns at a time, with no branch on
/// the samples (so the compiler vectorises the sums).
fn sparse_box_mean<const K: usize>(
    src: &SparseDepth<'_>,
    dst_w: usize,
    dst_h: usize,
    input_scale: f32,
    out: &mut [f32],
) -> u32 {
    let mut valid = 0u32;
    // the mean factor of every count a K×K block can have (K ≤ 4)
    let mut metres_factor = [0.0f32; 4 * 4 + 1];
    for (c, f) in (0u32..).zip(metres_factor.iter_mut()) {
        *f = metres_mean_factor(input_scale, c);
    }
    for y in 0..dst_h {
        for x0 in (0..dst_w).step_by(BLOCK) {
            let n = BLOCK.min(dst_w - x0);
            let cells = out.get_mut(y * dst_w + x0..y * dst_w + x0 + n).unwrap_or(&mut []);
            let rows = (y * K..y * K + K).map(|sy| sy * src.stride_px + K * x0..sy * src.stride_px + K * (x0 + n));
            let mut count = [0u32; BLOCK];
            match src.pixels {
                DepthPixels::U16 { data, scale } => {
                    // integer sums (K² · 65535 fits u32): exact, as the footprint path's are
                    let mut sums = [0u32; BLOCK];
                    for row in rows.map(|r| data.get(r).unwrap_or(&[])) {
                        for ((t, c), block) in sums.iter_mut().zip(count.iter_mut()).zip(row.chunks_exact(K)) {
                            for &raw in block {
                                *t += u32::from(raw); // a missing sample adds 0
                                *c += u32::from(raw > 0);
                            }
                        }
                    }
                    let factor = f64::from(input_scale) / f64::from(scale);
                    for ((cell, &t), &c) in cells.iter_mut().zip(&sums).zip(&count) {
                        *cell = raw_block_mean(u64::from(t), c, factor);
                    }
                }
                DepthPixels::F32Metres { data } => {
                    // f32 sums (four lanes where f64 gets two): within an ulp of training's
                    // f64 sums (`resize_depth`), and the footprint path's value exactly
                    let mut sums = [0.0f32; BLOCK];
                    for row in rows.map(|r| data.get(r).unwrap_or(&[])) {
                        for ((t, c), block) in sums.iter_mut().zip(count.iter_mut()).zip(row.chunks_exact(K)) {
                            for &d in block {
                                let (m, v) = masked_metres(d);
                                *t += m;
                                *c += v;
                            }
                        }
                    }
                    for ((cell, &t), &c) in cells.iter_mut().zip(&sums).zip(&count) {
                        *cell = t * metres_factor.get(c as usize).copied().unwrap_or(0.0);
                    }
                }
            }
            valid += count.iter().take(n).map(|&c| u32::from(c > 0)).sum::<u32>();
        }
    }
    valid
}

/// The depth graph's input (metres × input scale) a far scene's samples are brought to, as
/// their 90th percentile ([`RANGE_PERCENTILE`]): 8 m at the indoor scale 1/15, about the largest
/// 90th percentile of the reduced samples the shipped model met in training (its 12 simulated
/// rooms and corridors, 10 frames of each, every training sensor: 7.3 m at the 95th percentile
/// of those frames, 8.4 at the 99th, 9.8 the largest).
pub const RANGE_LIMIT: f32 = 8.0 / 15.0;
/// The percentile, × [`RANGE_LIMIT`], up to which a scene is left as it is (12 m): a corridor
/// somewhat deeper than training's (simulated, validation seeds, 32-beam LiDAR, 90th
/// percentile 9.5 m) came out worse brought to the limit (RMSE 459 → 670 mm), while streets
/// (30 m and more) came out far better.
pub const RANGE_ONSET: f32 = 1.5;
/// Share of a frame's reduced samples the percentile leaves above it.
pub const RANGE_PERCENTILE: f32 = 0.9;
/// Bins of the histogram the percentile is read from, between the onset and 16 × it (the last
/// bin counts the rest): a sixteenth of the onset wide.
const RANGE_BINS: usize = 240;

/// The factor (≤ 1) by which a frame's scene is brought towards the depth range the net was
/// trained on (docs/design.md §4, "Scenes beyond the training range"), from the
/// [`RANGE_PERCENTILE`] percentile p of the reduced samples in `sparse` (model input units, 0 =
/// none) and `limit` (the same units; [`RANGE_LIMIT`]): 1 up to the onset o = [`RANGE_ONSET`] ×
/// limit; from 2·o on, limit / p (the scaled percentile at the limit); between the two the
/// scaled percentile falls linearly from o to the limit, so the factor changes continuously
/// with the scene. The percentile is read off a histogram's bin edges, erring towards 1. No
/// sample, or a limit that is not a positive number: 1.
pub fn range_factor(sparse: &[f32], limit: f32) -> f32 {
    if !(limit > 0.0 && limit < f32::INFINITY) {
        return 1.0;
    }
    let onset = RANGE_ONSET * limit;
    let mut beyond = [0u32; RANGE_BINS + 1];
    let bin_width = 15.0 * onset / RANGE_BINS as f32;
    let mut valid = 0u32;
    for &v in sparse {
        if v > 0.0 {
            valid += 1;
            if v > onset {
                let bin = (((v - onset) / bin_width) as usize).min(RANGE_BINS);
                if let Some(count) = beyond.get_mut(bin) {
                    *count += 1;
                }
            }
        }
    }
    let allowed = (valid as f32 * (1.0 - RANGE_PERCENTILE)) as u32;
    let total_beyond: u32 = beyond.iter().sum();
    if valid == 0 || total_beyond <= allowed {
        return 1.0;
    }
    // walk down from the farthest bin until more than the allowed share lies above
    let mut above = 0u32;
    let mut percentile = onset;
    for (bin, &count) in beyond.iter().enumerate().rev() {
        above += count;
        if above > allowed {
            percentile = onset + bin as f32 * bin_width;
            break;
        }
    }
    let scaled = if percentile >= 2.0 * onset { limit } else { onset - (onset - limit) * (percentile - onset) / onset };
    (scaled / percentile).min(1.0)
}

/// How far (0 … 1) a scene that [`range_factor`] scaled by `factor` lies beyond the training
/// range: 0 up to the onset (factor 1), 1 from twice the onset on, where the factor is
/// `1 / (2·RANGE_ONSET)` or less.
pub fn beyond_range(factor: f32) -> f32 {
    let full = 2.0 * RANGE_ONSET;
    ((1.0 - factor) * (full / (full - 1.0))).clamp(0.0, 1.0)
}

/// Resamples a single-channel plane (`src_w`×`src_h`, row-major) to `dst_w`×`dst_h`
/// (area when shrinking, bilinear when enlarging). Used for depth at sensor resolution.
pub fn resample_plane(src: &[f32], src_w: usize, src_h: usize, dst: &mut [f32], dst_w: usize, dst_h: usize) {
    if (dst_w, dst_h) == (src_w, src_h) {
        // what every path computes for equal sizes (one tap of weight 1), as a copy
        for (d, s) in dst.iter_mut().zip(src).take(dst_w * dst_h) {
            *d = *s;
        }
    } else if (dst_w, dst_h) == (2 * src_w, 2 * src_h) {
        enlarge_plane_2x(src, src_w, src_h, dst)
    } else if dst_w >= src_w && dst_h >= src_h {
        enlarge_plane(src, src_w, src_h, dst, dst_w, dst_h)
    } else if let Some(k) = integer_ratio(src_w, src_h, dst_w, dst_h) {
        shrink_plane_box(src, src_w, k, dst, dst_w, dst_h)
    } else {
        resample_per_pixel(src, src_w, src_h, dst, dst_w, dst_h)
    }
}

/// [`resample_plane`] for an exact `k`× reduction (model depth → the pose pyramid): the k×k
/// box mean, whole source rows at a time. The general path's value up to f32 rounding (it
/// weights each tap by 1/k² instead of dividing the sum).
fn shrink_plane_box(src: &[f32], src_w: usize, k: usize, dst: &mut [f32], dst_w: usize, dst_h: usize) {
    if k == 2 {
        return halve_plane(src, src_w, dst, dst_w, dst_h);
    }
    let area = (k * k) as f32;
    for (y, cells) in dst.chunks_exact_mut(dst_w).take(dst_h).enumerate() {
        for x0 in (0..dst_w).step_by(BLOCK) {
            let n = BLOCK.min(dst_w - x0);
            let mut acc = [0.0f32; BLOCK];
            for sy in y * k..y * k + k {
                let row = src.get(sy * src_w + k * x0..sy * src_w + k * (x0 + n)).unwrap_or(&[]);
                for (a, block) in acc.iter_mut().zip(row.chunks_exact(k)) {
                    *a += block.iter().sum::<f32>();
                }
            }
            for (cell, a) in cells.iter_mut().skip(x0).zip(&acc).take(n) {
                *cell = a / area;
            }
        }
    }
}

/// [`shrink_plane_box`] for k = 2 (the pose input from the depth input, the aligner's
/// pyramid): each output the mean of its 2×2 block, a loop over source column pairs that the
/// compiler vectorises.
fn halve_plane(src: &[f32], src_w: usize, dst: &mut [f32], dst_w: usize, dst_h: usize) {
    for (y, cells) in dst.chunks_exact_mut(dst_w).take(dst_h).enumerate() {
        let row0 = src.get(2 * y * src_w..(2 * y + 1) * src_w).unwrap_or(&[]);
        let row1 = src.get((2 * y + 1) * src_w..(2 * y + 2) * src_w).unwrap_or(&[]);
        for ((cell, a), b) in cells.iter_mut().zip(row0.chunks_exact(2)).zip(row1.chunks_exact(2)) {
            if let ([a0, a1], [b0, b1]) = (a, b) {
                *cell = ((a0 + a1) + (b0 + b1)) / 4.0;
            }
        }
    }
}

/// [`resample_plane`] for any ratio, taps computed per output pixel.
fn resample_per_pixel(src: &[f32], src_w: usize, src_h: usize, dst: &mut [f32], dst_w: usize, dst_h: usize) {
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

/// The (at most two) taps of an enlarging or equal axis as `(i0, i1, w0, w1)`; a missing
/// second tap has weight 0 on `i0`.
#[inline]
fn linear_taps(o: usize, src_len: usize, dst_len: usize) -> (usize, usize, f32, f32) {
    let mut taps = [(0usize, 0.0f32); 2];
    let mut n = 0;
    for_each_tap(o, src_len, dst_len, |i, w| {
        if let Some(t) = taps.get_mut(n) {
            *t = (i, w);
            n += 1;
        }
    });
    let [(i0, w0), (i1, w1)] = taps;
    (i0, if n > 1 { i1 } else { i0 }, w0, w1)
}

/// One bilinear value from two source rows and their weights, at column taps
/// `(c0, c1, wx0, wx1)` ([`linear_taps`]): the general path's four terms in its order.
#[inline]
fn bilinear((row0, row1, wy0, wy1): (&[f32], &[f32], f32, f32), (c0, c1, wx0, wx1): (usize, usize, f32, f32)) -> f32 {
    let at = |row: &[f32], i: usize| row.get(i).copied().unwrap_or(0.0);
    let mut acc = 0.0f32;
    acc += wy0 * wx0 * at(row0, c0);
    acc += wy0 * wx1 * at(row0, c1);
    acc += wy1 * wx0 * at(row1, c0);
    acc += wy1 * wx1 * at(row1, c1);
    acc
}

/// [`resample_plane`] for an exact 2× enlargement (model depth → a sensor twice its size, the
/// usual case): output columns 2j−1 and 2j both lie between source columns j−1 and j, with
/// weights (¾, ¼) and (¼, ¾), so a row is a sweep over source column pairs the compiler
/// vectorises. Each value is the general path's sum, term for term and in its order, so the
/// same bits; the first and last columns (one source column) take the general taps.
fn enlarge_plane_2x(src: &[f32], src_w: usize, src_h: usize, dst: &mut [f32]) {
    let dst_w = 2 * src_w;
    let (first, last) = (linear_taps(0, src_w, dst_w), linear_taps(dst_w - 1, src_w, dst_w));
    for (y, cells) in dst.chunks_exact_mut(dst_w).take(2 * src_h).enumerate() {
        let (r0, r1, wy0, wy1) = linear_taps(y, src_h, 2 * src_h);
        let row0 = src.get(r0 * src_w..(r0 + 1) * src_w).unwrap_or(&[]);
        let row1 = src.get(r1 * src_w..(r1 + 1) * src_w).unwrap_or(&[]);
        let (Some((head, rest)), true) = (cells.split_first_mut(), src_w > 0) else { continue };
        *head = bilinear((row0, row1, wy0, wy1), first);
        let Some((tail, middle)) = rest.split_last_mut() else { continue };
        *tail = bilinear((row0, row1, wy0, wy1), last);
        // the products the general path forms, (wy · wx) first
        let (near0, far0, near1, far1) = (wy0 * 0.75, wy0 * 0.25, wy1 * 0.75, wy1 * 0.25);
        let pairs = middle.chunks_exact_mut(2).zip(row0.windows(2)).zip(row1.windows(2));
        for ((out, a), b) in pairs {
            if let ([o0, o1], [a0, a1], [b0, b1]) = (out, a, b) {
                let mut acc = 0.0f32;
                acc += near0 * a0;
                acc += far0 * a1;
                acc += near1 * b0;
                acc += far1 * b1;
                *o0 = acc;
                let mut acc = 0.0f32;
                acc += far0 * a0;
                acc += near0 * a1;
                acc += far1 * b0;
                acc += near1 * b1;
                *o1 = acc;
            }
        }
    }
}

/// [`resample_plane`] when neither axis shrinks (model depth → sensor resolution): bilinear,
/// with each block's column taps computed once instead of once per pixel. The same sums in
/// the same order as the general path, so the same values.
fn enlarge_plane(src: &[f32], src_w: usize, src_h: usize, dst: &mut [f32], dst_w: usize, dst_h: usize) {
    for x0 in (0..dst_w).step_by(BLOCK) {
        let n = BLOCK.min(dst_w - x0);
        let mut columns = [(0usize, 0usize, 0.0f32, 0.0f32); BLOCK];
        for (j, c) in columns.iter_mut().enumerate().take(n) {
            *c = linear_taps(x0 + j, src_w, dst_w);
        }
        for y in 0..dst_h {
            let (r0, r1, wy0, wy1) = linear_taps(y, src_h, dst_h);
            let row0 = src.get(r0 * src_w..(r0 + 1) * src_w).unwrap_or(&[]);
            let row1 = src.get(r1 * src_w..(r1 + 1) * src_w).unwrap_or(&[]);
            let cells = dst.get_mut(y * dst_w + x0..y * dst_w + x0 + n).unwrap_or(&mut []);
            for (cell, &taps) in cells.iter_mut().zip(&columns) {
                *cell = bilinear((row0, row1, wy0, wy1), taps);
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

    /// A depth pattern with every kind of sample: valid, missing, NaN, ±inf, negative.
    fn awkward_depth(w: usize, h: usize) -> (Vec<f32>, Vec<u16>) {
        // a scrambled index, so that blocks of every size see every mix
        let r = |i: usize| ((i as u64).wrapping_mul(2_654_435_761) >> 8) % 23;
        let f: Vec<f32> = (0..w * h)
            .map(|i| match r(i) {
                0 => 0.3 + (i % 13) as f32 * 0.77,
                1 => f32::NAN,
                2 => f32::INFINITY,
                3 => -1.5,
                4 => f32::NEG_INFINITY,
                _ => 0.0,
            })
            .collect();
        let u: Vec<u16> = (0..w * h).map(|i| if r(i) < 2 { (i * 977 % 65536) as u16 } else { 0 }).collect();
        (f, u)
    }

    #[test]
    fn sparse_block_fast_paths_equal_the_footprint_path() {
        // widths above BLOCK·K exercise the column blocks; the stride adds row padding
        let (w, h, stride) = (2 * 4 * BLOCK + 8, 16usize, 2 * 4 * BLOCK + 11);
        let (f, u) = awkward_depth(stride, h);
        for k in [2usize, 4] {
            let (dw, dh) = (w / k, h / k);
            for depth in [
                SparseDepth {
                    pixels: DepthPixels::F32Metres { data: &f },
                    width: w as u32,
                    height: h as u32,
                    stride_px: stride,
                },
                SparseDepth {
                    pixels: DepthPixels::U16 { data: &u, scale: 5000.0 },
                    width: w as u32,
                    height: h as u32,
                    stride_px: stride,
                },
            ] {
                let (mut fast, mut general) = (vec![7.0f32; dw * dh], vec![7.0f32; dw * dh]);
                let n_fast = sparse_depth_to_input(&depth, dw, dh, 1.0 / 15.0, &mut fast);
                let n_general = sparse_footprint_mean(&depth, dw, dh, 1.0 / 15.0, &mut general);
                assert_eq!(n_fast, n_general, "k={k}");
                assert!(n_fast > 0 && (n_fast as usize) < dw * dh, "k={k}: pattern must mix valid and missing");
                assert_eq!(
                    fast.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    general.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    "k={k}"
                );
            }
        }
    }

    #[test]
    fn pose_input_from_the_depth_input_equals_the_direct_resampling() {
        let (w, h) = (640usize, 480usize);
        let bytes: Vec<u8> = (0..w * h * 3).map(|i| ((i * 2654435761) >> 7) as u8).collect();
        let img = RgbImage::packed(&bytes, w as u32, h as u32);
        assert!(pose_input_from_depth_input(w, h, 320, 240, 160, 120));
        assert!(!pose_input_from_depth_input(w, h, 320, 240, 150, 120), "not exactly half");
        assert!(!pose_input_from_depth_input(600, 450, 320, 240, 160, 120), "depth not a box reduction");
        let mut depth_rgb = vec![0.0f32; 3 * 320 * 240];
        rgb_to_normalised_chw(&img, 320, 240, &mut depth_rgb);
        let (mut halved, mut direct) = (vec![9.0f32; 3 * 160 * 120], vec![0.0f32; 3 * 160 * 120]);
        halve_chw(&depth_rgb, 320, 240, 3, &mut halved);
        rgb_to_normalised_chw(&img, 160, 120, &mut direct);
        let worst = halved.iter().zip(&direct).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(worst < 1e-6, "largest difference {worst}");
    }

    #[test]
    fn shrinking_box_path_equals_the_per_pixel_path() {
        for (sw, sh, k) in [(320, 240, 2), (320, 240, 4), (300, 130, 10), (6, 4, 2)] {
            let src: Vec<f32> = (0..sw * sh).map(|i| ((i * 7919) % 1000) as f32 * 0.01 + 0.05).collect();
            let (dw, dh) = (sw / k, sh / k);
            let mut fast = vec![0.0f32; dw * dh];
            let mut slow = vec![0.0f32; dw * dh];
            resample_plane(&src, sw, sh, &mut fast, dw, dh);
            resample_per_pixel(&src, sw, sh, &mut slow, dw, dh);
            for (a, b) in fast.iter().zip(&slow) {
                assert!((a - b).abs() <= 1e-5 * b.abs().max(1.0), "{sw}x{sh}/{k}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn enlarging_fast_path_equals_the_per_pixel_path() {
        for (sw, sh, dw, dh) in [
            (320usize, 240usize, 640usize, 480usize),
            (3, 2, 5, 4),
            (3, 2, 6, 4),
            (1, 1, 2, 2),
            (200, 10, 300, 10),
            (7, 7, 7, 7),
        ] {
            let src: Vec<f32> = (0..sw * sh).map(|i| 0.5 + ((i * 7919) % 1000) as f32 * 0.013).collect();
            let (mut fast, mut general) = (vec![0.0f32; dw * dh], vec![0.0f32; dw * dh]);
            resample_plane(&src, sw, sh, &mut fast, dw, dh);
            resample_per_pixel(&src, sw, sh, &mut general, dw, dh);
            assert_eq!(fast, general, "{sw}x{sh} -> {dw}x{dh}");
        }
    }

    #[test]
    fn rgb_box_paths_agree_for_every_k() {
        let (w, h) = (3 * 4 * BLOCK + 12, 12usize);
        let data: Vec<u8> = (0..w * h * 3).map(|i| ((i * 37) % 256) as u8).collect();
        let img = RgbImage::packed(&data, w as u32, h as u32);
        for k in [2usize, 3, 4] {
            let (dw, dh) = (w / k, h / k);
            let (mut fast, mut any) = (vec![0.0f32; 3 * dw * dh], vec![0.0f32; 3 * dw * dh]);
            rgb_box_to_normalised_chw(&img, k, dw, dh, &mut fast);
            rgb_box_any(&img, k, dw, dh, &mut any);
            assert_eq!(fast, any, "k={k}");
        }
    }

    #[test]
    fn normalisation_values() {
        assert_eq!(normalise(0.0), -1.0);
        assert_eq!(normalise(255.0), 1.0);
        assert!((normalise(127.5)).abs() < 1e-7);
        assert!((normalise(51.0) - (51.0 / 255.0 - 0.5) / 0.5).abs() < 1e-7);
    }

    /// 1000 samples evenly spread over `lo … hi` (× the limit) on every other pixel.
    fn spread_scene(lo: f32, hi: f32) -> Vec<f32> {
        (0..2000).map(|i| if i % 2 == 0 { RANGE_LIMIT * (lo + (hi - lo) * i as f32 / 2000.0) } else { 0.0 }).collect()
    }

    #[test]
    fn a_scene_up_to_the_onset_is_not_scaled_and_a_far_one_is_brought_to_the_limit() {
        let (limit, onset) = (RANGE_LIMIT, RANGE_ONSET * RANGE_LIMIT);
        // 90th percentile at 1.4 × the limit: below the onset
        assert_eq!(range_factor(&spread_scene(0.1, 1.5), limit), 1.0);
        // at 5.4 × the limit (beyond twice the onset): brought to the limit
        let percentile = limit * (0.5 + 5.5 * 0.9);
        let factor = range_factor(&spread_scene(0.5, 6.0), limit);
        let bin = 15.0 * onset / 240.0;
        assert!(factor >= limit / percentile && factor <= limit / (percentile - bin), "{factor}");
        // up to a tenth of the samples far away: not scaled
        let mut few = spread_scene(0.1, 1.0);
        for v in few.iter_mut().step_by(2).take(100) {
            *v = 20.0 * limit;
        }
        assert_eq!(range_factor(&few, limit), 1.0);
        // far beyond every bin: a factor that brings the last bin to the limit, never 0
        let f = range_factor(&[1e6f32; 10], limit);
        assert!(f > 0.0 && f <= 1.0 / 15.0, "{f}");
    }

    #[test]
    fn between_the_onset_and_twice_it_the_factor_changes_continuously() {
        let limit = RANGE_LIMIT;
        // scenes of one depth each, from below the onset to beyond twice it, in small steps
        let mut previous_scaled = f32::NAN;
        for step in 0..=60 {
            let depth = limit * (1.2 + 0.04 * step as f32);
            let factor = range_factor(&[depth; 100], limit);
            let scaled = depth * factor;
            // within a bin (a sixteenth of the onset) of the exact percentile's answer
            let top = RANGE_ONSET * limit * (1.0 + 1.0 / 16.0);
            assert!(factor <= 1.0 && scaled <= top && scaled >= limit * 0.9999, "{depth}: {factor}");
            // the scaled depth moves by little more than a bin's share per step: no jump
            if previous_scaled.is_finite() {
                assert!((scaled - previous_scaled).abs() < 0.1 * limit, "{depth}: {previous_scaled} → {scaled}");
            }
            previous_scaled = scaled;
        }
    }

    #[test]
    fn how_far_beyond_the_range_follows_the_factor() {
        assert_eq!(beyond_range(1.0), 0.0);
        assert!((beyond_range(1.0 / (2.0 * RANGE_ONSET)) - 1.0).abs() < 1e-6); // 1/3 in f32 is a little above
        assert_eq!(beyond_range(0.01), 1.0);
        assert!((beyond_range(0.5 + 0.5 / (2.0 * RANGE_ONSET)) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn no_samples_and_a_bad_limit_give_no_scaling() {
        assert_eq!(range_factor(&[0.0; 100], RANGE_LIMIT), 1.0);
        assert_eq!(range_factor(&[], RANGE_LIMIT), 1.0);
        let deep = [100.0f32; 10];
        for limit in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            assert_eq!(range_factor(&deep, limit), 1.0, "limit {limit}");
        }
    }
}
