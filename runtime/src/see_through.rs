//! Samples seen through foreground objects, and the morphological fill that answers them
//! (docs/design.md §4, "Samples seen through the foreground").
//!
//! A LiDAR mounted apart from the camera sees past the edges of near objects: projected into
//! the image, some of its far points land on the near object. A depth camera's own map, the
//! simulator's samples and the training data have none of these, so the net and the
//! pass-through's spread take such a point for the surface and carry it to its neighbours.
//! Such a point stands out as a sample much deeper than the others around it: real LiDAR
//! frames had 1.9–2.8 % of their samples deeper than [`SEE_THROUGH_RATIO`] × the median of
//! their 5×5 window plus [`SEE_THROUGH_MARGIN_M`], simulated LiDAR 0–0.16 %.
//!
//! Where a frame shows that many and its scene lies beyond the training range, the depth is
//! blended with a morphological fill of the samples (the steps of Ku et al. 2018, "In Defense
//! of Classical Image Processing", IP-Basic, less its median filter and its largest hole
//! fill): depth inverted against [`INVERT_M`] so that the nearest surface wins, dilated by a
//! 5×5 diamond, closed with a 5×5 square, holes filled from a 7×7 dilation, smoothed by a 5×5
//! binomial where filled. The fill works in strips of [`STRIP_ROWS`] rows with their
//! [`HALO_ROWS`] neighbours each side, so its three buffers are 86 rows of the widest sensor
//! it serves, [`MAX_WIDTH_PX`] (2 MiB), made once; a frame allocates nothing.

use crate::frame::SparseDepth;

/// A sample deeper than this times the median of its 5×5 window (plus the margin) is taken
/// as seen through the foreground.
pub const SEE_THROUGH_RATIO: f32 = 1.2;
/// Metres added to the ratio's bound, so that noise on near samples does not count.
pub const SEE_THROUGH_MARGIN_M: f32 = 0.5;
/// Share of see-through samples up to which the fill is not blended in.
pub const SEE_THROUGH_NONE: f32 = 0.005;
/// Share from which the fill is blended in fully (as far as the other gates allow).
pub const SEE_THROUGH_FULL: f32 = 0.015;
/// The fill's weight in the blend when every gate is open: on the two real validation
/// frames 0.4, 0.5 and 0.6 gave 2099 / 2134 / 2190 and 2364 / 2341 / 2337 mm (the first
/// frame prefers less, the second more); 0.5 is the middle.
pub const BLEND: f32 = 0.5;
/// Depth the samples are inverted against (IP-Basic's 100 m): beyond it a sample is ignored.
pub const INVERT_M: f32 = 100.0;
/// Widest sensor the fill serves; a wider frame keeps its depth as it is.
pub const MAX_WIDTH_PX: usize = 2048;
/// Output rows per strip.
pub const STRIP_ROWS: usize = 64;
/// Rows each side a strip reads: the diamond's 2, the closing's 2 + 2, the hole fill's 3 and
/// the smoothing's 2 (each step's output is exact that much farther inside the strip).
pub const HALO_ROWS: usize = 2 + 2 + 2 + 3 + 2;
/// A filled (inverted) value at or below this is a hole, as in IP-Basic.
const EMPTY: f32 = 0.1;
/// The window of the see-through check: 5×5.
const CHECK_RADIUS: usize = 2;

/// What the fill did to one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SeeThroughStats {
    /// Share of the frame's samples deeper than their window says (0 when not checked).
    pub share: f32,
    /// The fill's weight in this frame's depth (0: not blended).
    pub weight: f32,
}

impl SeeThroughStats {
    /// Not checked, nothing blended.
    pub const NONE: Self = Self { share: 0.0, weight: 0.0 };
}

/// The strip buffers (see the module's documentation).
pub struct MorphologicalFill {
    max_width: usize,
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
}

impl MorphologicalFill {
    /// Buffers for sensors up to [`MAX_WIDTH_PX`] wide.
    pub fn new() -> Self {
        Self::with_max_width(MAX_WIDTH_PX)
    }

    /// Buffers for sensors up to `max_width` pixels wide.
    pub fn with_max_width(max_width: usize) -> Self {
        let len = max_width * (STRIP_ROWS + 2 * HALO_ROWS);
        Self { max_width, a: vec![0.0; len], b: vec![0.0; len], c: vec![0.0; len] }
    }

    /// Checks the frame's samples and, as far as `weight` (0 … 1: how far the other gates
    /// open — the pass-through's gain times how far the scene is beyond the training range)
    /// and the share of see-through samples allow, blends the fill into `depth` (the
    /// sensor-resolution depth, the samples' width × height, row-major).
    pub fn apply(&mut self, depth: &mut [f32], sparse: &SparseDepth<'_>, weight: f32) -> SeeThroughStats {
        let (w, h) = (sparse.width as usize, sparse.height as usize);
        // a NaN weight closes the gate too
        if weight.is_nan() || weight <= 0.0 || w == 0 || h == 0 || w > self.max_width || depth.len() != w * h {
            return SeeThroughStats::NONE;
        }
        let share = self.see_through_share(sparse, w, h);
        let ramp = ((share - SEE_THROUGH_NONE) / (SEE_THROUGH_FULL - SEE_THROUGH_NONE)).clamp(0.0, 1.0);
        let weight = BLEND * weight.min(1.0) * ramp;
        if weight > 0.0 {
            self.blend(depth, sparse, w, h, weight);
        }
        SeeThroughStats { share, weight }
    }

    /// Share of the valid samples deeper than [`SEE_THROUGH_RATIO`] × their 5×5 window's
    /// median + [`SEE_THROUGH_MARGIN_M`] (the window counts the sample itself).
    pub fn see_through_share(&mut self, sparse: &SparseDepth<'_>, w: usize, h: usize) -> f32 {
        let (mut samples, mut deep) = (0u32, 0u32);
        for y0 in (0..h).step_by(STRIP_ROWS) {
            let (r0, rows, core) = self.load_strip(sparse, w, h, y0, CHECK_RADIUS);
            for y in core {
                let (s, d) = count_deep(&self.a, w, rows, y - r0);
                samples += s;
                deep += d;
            }
        }
        if samples == 0 {
            0.0
        } else {
            deep as f32 / samples as f32
        }
    }

    /// `depth` ← (1 − `weight`)·`depth` + `weight`·fill, where the fill has a value.
    fn blend(&mut self, depth: &mut [f32], sparse: &SparseDepth<'_>, w: usize, h: usize, weight: f32) {
        for y0 in (0..h).step_by(STRIP_ROWS) {
            let (r0, rows, core) = self.load_strip(sparse, w, h, y0, HALO_ROWS);
            let n = rows * w;
            let (Some(a), Some(b), Some(c)) = (self.a.get_mut(..n), self.b.get_mut(..n), self.c.get_mut(..n)) else {
                return;
            };
            for v in a.iter_mut() {
                *v = if *v > EMPTY { (INVERT_M - *v).max(0.0) } else { 0.0 };
            }
            fill_strip(a, b, c, w);
            let out = depth.get_mut(core.start * w..core.end * w).unwrap_or(&mut []);
            let filled = b.get((core.start - r0) * w..(core.end - r0) * w).unwrap_or(&[]);
            for (d, &f) in out.iter_mut().zip(filled) {
                if f > EMPTY {
                    *d += weight * ((INVERT_M - f) - *d);
                }
            }
        }
    }

    /// Reads the samples (metres, 0 = none) of the strip starting at output row `y0` into
    /// `a`, with `halo` rows each side as far as the image has them. Returns the first row
    /// read, the rows read and the strip's own rows.
    fn load_strip(
        &mut self,
        sparse: &SparseDepth<'_>,
        w: usize,
        h: usize,
        y0: usize,
        halo: usize,
    ) -> (usize, usize, std::ops::Range<usize>) {
        let core = y0..(y0 + STRIP_ROWS).min(h);
        let (r0, r1) = (y0.saturating_sub(halo), (core.end + halo).min(h));
        for (row, y) in self.a.chunks_exact_mut(w).zip(r0..r1) {
            crate::sample_pass_through::sample_row(sparse, y, row);
        }
        (r0, r1 - r0, core)
    }
}

impl Default for MorphologicalFill {
    fn default() -> Self {
        Self::new()
    }
}

/// Samples of row `y` of `plane` (`rows` rows of `w`) and how many of them are deeper than
/// their window's median says.
#[allow(clippy::indexing_slicing)] // y < rows and every index is clamped into the plane
fn count_deep(plane: &[f32], w: usize, rows: usize, y: usize) -> (u32, u32) {
    let (mut samples, mut deep) = (0u32, 0u32);
    let (ya, yb) = (y.saturating_sub(CHECK_RADIUS), (y + CHECK_RADIUS + 1).min(rows));
    let mut window = [0.0f32; (2 * CHECK_RADIUS + 1) * (2 * CHECK_RADIUS + 1)];
    for x in 0..w {
        let s = plane[y * w + x];
        if s <= 0.0 {
            continue;
        }
        samples += 1;
        let (xa, xb) = (x.saturating_sub(CHECK_RADIUS), (x + CHECK_RADIUS + 1).min(w));
        let mut n = 0;
        for yy in ya..yb {
            for &v in &plane[yy * w + xa..yy * w + xb] {
                if v > 0.0 {
                    window[n] = v;
                    n += 1;
                }
            }
        }
        let values = &mut window[..n];
        values.sort_unstable_by(f32::total_cmp);
        let median = if n % 2 == 1 { values[n / 2] } else { 0.5 * (values[n / 2 - 1] + values[n / 2]) };
        if s > SEE_THROUGH_RATIO * median + SEE_THROUGH_MARGIN_M {
            deep += 1;
        }
    }
    (samples, deep)
}

/// The fill's steps on one strip of inverted depth `a` (rows of `w`; 0 = no sample, and 0
/// beyond the strip); the result in `b`, `a` and `c` used as scratch.
fn fill_strip(a: &mut [f32], b: &mut [f32], c: &mut [f32], w: usize) {
    // 5×5 diamond: the row's 5 pixels, the 3 of the rows next to it, the 1 of the rows two away
    horizontal(a, b, w, 2, Extreme::Max);
    horizontal(a, c, w, 1, Extreme::Max);
    let rows = a.len() / w;
    for y in 0..rows {
        let out = row_mut(b, w, y);
        for (dy, plane) in [(-1, &*c), (1, &*c), (-2, &*a), (2, &*a)] {
            if let Some(other) = y.checked_add_signed(dy).filter(|&r| r < rows) {
                max_into(out, row(plane, w, other));
            }
        }
    }
    // closing: 5×5 dilation, then 5×5 erosion (0 beyond the strip)
    horizontal(b, c, w, 2, Extreme::Max);
    vertical(c, a, w, 2, Extreme::Max);
    horizontal(a, c, w, 2, Extreme::Min);
    vertical(c, b, w, 2, Extreme::Min);
    // holes from a 7×7 dilation
    horizontal(b, c, w, 3, Extreme::Max);
    vertical(c, a, w, 3, Extreme::Max);
    for (v, &d) in b.iter_mut().zip(a.iter()) {
        if *v <= EMPTY {
            *v = d;
        }
    }
    // 5×5 binomial where filled
    binomial_horizontal(b, c, w);
    binomial_vertical(c, a, w);
    for (v, &s) in b.iter_mut().zip(a.iter()) {
        if *v > EMPTY {
            *v = s;
        }
    }
}

#[derive(Clone, Copy)]
enum Extreme {
    Max,
    Min,
}

fn row(plane: &[f32], w: usize, y: usize) -> &[f32] {
    plane.get(y * w..(y + 1) * w).unwrap_or(&[])
}

fn row_mut(plane: &mut [f32], w: usize, y: usize) -> &mut [f32] {
    plane.get_mut(y * w..(y + 1) * w).unwrap_or(&mut [])
}

fn max_into(acc: &mut [f32], other: &[f32]) {
    for (a, &o) in acc.iter_mut().zip(other) {
        *a = a.max(o);
    }
}

fn min_into(acc: &mut [f32], other: &[f32]) {
    for (a, &o) in acc.iter_mut().zip(other) {
        *a = a.min(o);
    }
}

/// Each row's maximum (or minimum) over `2r + 1` pixels; beyond the row's ends the values
/// are 0 (for a maximum of values ≥ 0 that is the window cut at the ends). One pass per tap
/// over the row, so that each vectorises.
fn horizontal(src: &[f32], dst: &mut [f32], w: usize, r: usize, extreme: Extreme) {
    for (s, d) in src.chunks_exact(w).zip(dst.chunks_exact_mut(w)) {
        d.copy_from_slice(s);
        for offset in 1..=r.min(w) {
            // pixel x against x + offset, then against x − offset
            let (ahead, behind) = (s.get(offset..).unwrap_or(&[]), s.get(..w - offset).unwrap_or(&[]));
            let into = match extreme {
                Extreme::Max => max_into,
                Extreme::Min => min_into,
            };
            into(d.get_mut(..w - offset).unwrap_or(&mut []), ahead);
            into(d.get_mut(offset..).unwrap_or(&mut []), behind);
        }
        if matches!(extreme, Extreme::Min) {
            // a window that reaches past either end meets a 0
            let edge = r.min(w);
            d.get_mut(..edge).unwrap_or(&mut []).fill(0.0);
            d.get_mut(w - edge..).unwrap_or(&mut []).fill(0.0);
        }
    }
}

/// Each pixel's maximum (or minimum) over `2r + 1` rows of `src`; rows beyond the plane are 0.
fn vertical(src: &[f32], dst: &mut [f32], w: usize, r: usize, extreme: Extreme) {
    let rows = src.len() / w;
    for y in 0..rows {
        let out = row_mut(dst, w, y);
        let (ya, yb) = (y.saturating_sub(r), (y + r + 1).min(rows));
        if matches!(extreme, Extreme::Min) && yb - ya < 2 * r + 1 {
            out.fill(0.0);
            continue;
        }
        out.copy_from_slice(row(src, w, ya));
        for other in ya + 1..yb {
            let other = row(src, w, other);
            match extreme {
                Extreme::Max => max_into(out, other),
                Extreme::Min => min_into(out, other),
            }
        }
    }
}

const BINOMIAL: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];

/// The 5-tap binomial along each row, 0 beyond its ends: one pass per tap, in tap order.
fn binomial_horizontal(src: &[f32], dst: &mut [f32], w: usize) {
    for (s, d) in src.chunks_exact(w).zip(dst.chunks_exact_mut(w)) {
        d.fill(0.0);
        for (k, &tap) in BINOMIAL.iter().enumerate() {
            // output x reads input x + k − 2
            let (out, input) = if k >= 2 {
                (d.get_mut(..w.saturating_sub(k - 2)).unwrap_or(&mut []), s.get(k - 2..).unwrap_or(&[]))
            } else {
                (d.get_mut((2 - k).min(w)..).unwrap_or(&mut []), s)
            };
            for (o, &v) in out.iter_mut().zip(input) {
                *o += tap * v;
            }
        }
    }
}

/// The 5-tap binomial down the columns, 0 beyond the plane.
fn binomial_vertical(src: &[f32], dst: &mut [f32], w: usize) {
    let rows = src.len() / w;
    for y in 0..rows {
        let out = row_mut(dst, w, y);
        out.fill(0.0);
        for (k, &tap) in BINOMIAL.iter().enumerate() {
            if let Some(other) = (y + k).checked_sub(2).filter(|&r| r < rows) {
                for (o, &v) in out.iter_mut().zip(row(src, w, other)) {
                    *o += tap * v;
                }
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::indexing_slicing)] // tests index planes they made
mod tests {
    use super::*;

    /// The fill computed on the whole plane at once, one pixel at a time, with 0 beyond the
    /// image: what the strips must give.
    fn reference_fill(samples: &[f32], w: usize, h: usize) -> Vec<f32> {
        let at = |p: &[f32], y: isize, x: isize| {
            if y < 0 || x < 0 || y >= h as isize || x >= w as isize {
                0.0
            } else {
                p[y as usize * w + x as usize]
            }
        };
        let inside =
            |y: isize, x: isize, r: isize| y - r >= 0 && x - r >= 0 && y + r < h as isize && x + r < w as isize;
        let each = |f: &dyn Fn(isize, isize) -> f32| -> Vec<f32> {
            (0..h * w).map(|i| f((i / w) as isize, (i % w) as isize)).collect()
        };
        let inv: Vec<f32> =
            samples.iter().map(|&s| if s.is_finite() && s > EMPTY { (INVERT_M - s).max(0.0) } else { 0.0 }).collect();
        let diamond = each(&|y, x| {
            let mut m = 0.0f32;
            for dy in -2..=2isize {
                for dx in -2..=2isize {
                    if dy.abs() + dx.abs() <= 2 {
                        m = m.max(at(&inv, y + dy, x + dx));
                    }
                }
            }
            m
        });
        let square = |p: &[f32], r: isize, max: bool| {
            each(&|y, x| {
                if !max && !inside(y, x, r) {
                    return 0.0;
                }
                let mut m = if max { 0.0f32 } else { f32::INFINITY };
                for dy in -r..=r {
                    for dx in -r..=r {
                        let v = at(p, y + dy, x + dx);
                        m = if max { m.max(v) } else { m.min(v) };
                    }
                }
                m
            })
        };
        let closed = square(&square(&diamond, 2, true), 2, false);
        let dilated = square(&closed, 3, true);
        let holes: Vec<f32> = closed.iter().zip(&dilated).map(|(&c, &d)| if c <= EMPTY { d } else { c }).collect();
        let across =
            each(&|y, x| (0..5).map(|k| BINOMIAL[k] * at(&holes, y, x + k as isize - 2)).fold(0.0, |s, v| s + v));
        let down =
            each(&|y, x| (0..5).map(|k| BINOMIAL[k] * at(&across, y + k as isize - 2, x)).fold(0.0, |s, v| s + v));
        holes.iter().zip(&down).map(|(&v, &b)| if v > EMPTY { INVERT_M - b } else { 0.0 }).collect()
    }

    fn random_samples(w: usize, h: usize, seed: u64) -> Vec<f32> {
        let mut state = seed;
        (0..w * h)
            .map(|_| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                match (state >> 33) % 100 {
                    0..=7 => 1.0 + ((state >> 45) % 9000) as f32 / 100.0,
                    8 => 150.0,    // beyond the inversion depth: ignored
                    9 => f32::NAN, // invalid: no sample
                    10 => -3.0,    // invalid: no sample
                    _ => 0.0,
                }
            })
            .collect()
    }

    #[test]
    fn the_strips_give_the_whole_plane_fill() {
        for (w, h, seed) in [(37, 150, 1), (53, 64, 2), (20, 3, 3), (64, 65, 4), (5, 200, 5)] {
            let samples = random_samples(w, h, seed);
            let sparse = SparseDepth::packed_f32(&samples, w as u32, h as u32);
            let mut depth = vec![0.0f32; w * h];
            MorphologicalFill::with_max_width(64).blend(&mut depth, &sparse, w, h, 1.0);
            let expected = reference_fill(&samples, w, h);
            for (i, (&got, &want)) in depth.iter().zip(&expected).enumerate() {
                assert!((got - want).abs() <= 1e-4, "{w}×{h} pixel ({}, {}): {got} against {want}", i % w, i / w);
            }
            // the closing's erosion empties every pixel within 2 of the border: an image of
            // fewer than 5 rows keeps no value at all, as the whole-plane fill
            assert!(h < 5 || expected.iter().any(|&v| v > 0.0), "{w}×{h}: the fill filled nothing");
        }
    }

    #[test]
    fn the_nearer_surface_wins_at_an_edge() {
        // a near column of samples beside far ones: between them the fill keeps the near depth
        let (w, h) = (9, 9);
        let mut samples = vec![0.0f32; w * h];
        for y in 0..h {
            samples[y * w + 3] = 2.0;
            samples[y * w + 6] = 30.0;
        }
        let sparse = SparseDepth::packed_f32(&samples, w as u32, h as u32);
        let mut depth = vec![0.0f32; w * h];
        MorphologicalFill::with_max_width(16).blend(&mut depth, &sparse, w, h, 1.0);
        assert!(depth[4 * w + 4] < 5.0, "next to the near column: {}", depth[4 * w + 4]);
    }

    /// Every other pixel a sample on a surface 10 m away, of which one in ten (hashed)
    /// 40 m away: seen through it.
    fn surface_with_see_through(w: usize, h: usize) -> Vec<f32> {
        (0..w * h)
            .map(|i| match i % 2 {
                0 if (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 60 < 2 => 40.0,
                0 => 10.0,
                _ => 0.0,
            })
            .collect()
    }

    #[test]
    fn see_through_samples_are_counted_and_a_depth_step_is_not() {
        let (w, h) = (121, 90);
        let through = surface_with_see_through(w, h);
        let deep =
            through.iter().filter(|&&s| s == 40.0).count() as f32 / through.iter().filter(|&&s| s > 0.0).count() as f32;
        let step: Vec<f32> = through
            .iter()
            .enumerate()
            .map(|(i, &s)| {
                if s == 0.0 {
                    0.0
                } else if i % w < w / 2 {
                    10.0
                } else {
                    40.0
                }
            })
            .collect();
        let mut fill = MorphologicalFill::with_max_width(w);
        let share = fill.see_through_share(&SparseDepth::packed_f32(&through, w as u32, h as u32), w, h);
        assert!(share > 0.9 * deep && share <= deep, "see-through share {share}, {deep} of the samples are deep");
        let share = fill.see_through_share(&SparseDepth::packed_f32(&step, w as u32, h as u32), w, h);
        assert!(share < 0.01, "a clean step counted as see-through: {share}");
    }

    #[test]
    fn the_blend_follows_the_gates_and_bad_sizes_change_nothing() {
        let (w, h) = (121, 90);
        let samples = surface_with_see_through(w, h);
        let sparse = SparseDepth::packed_f32(&samples, w as u32, h as u32);
        let mut fill = MorphologicalFill::with_max_width(w);
        let net = vec![20.0f32; w * h];

        let mut depth = net.clone();
        let stats = fill.apply(&mut depth, &sparse, 1.0);
        assert_eq!(stats.weight, BLEND, "{stats:?}");
        let centre = depth[45 * w + 60];
        assert!(centre < 20.0 && centre > 10.0, "half way towards the near surface: {centre}");

        for closed in [0.0, -1.0, f32::NAN] {
            let mut depth = net.clone();
            assert_eq!(fill.apply(&mut depth, &sparse, closed), SeeThroughStats::NONE);
            assert_eq!(depth, net, "a closed gate ({closed}) changed the depth");
        }

        let mut depth = net.clone();
        let half = fill.apply(&mut depth, &sparse, 0.5);
        assert_eq!(half.weight, 0.5 * BLEND);

        // no see-through samples: checked, not blended
        let clean: Vec<f32> = samples.iter().map(|&s| if s > 0.0 { 10.0 } else { 0.0 }).collect();
        let mut depth = net.clone();
        let stats = fill.apply(&mut depth, &SparseDepth::packed_f32(&clean, w as u32, h as u32), 1.0);
        assert_eq!((stats.share, stats.weight), (0.0, 0.0));
        assert_eq!(depth, net);

        // a depth plane of another size, or a frame wider than the buffers: nothing done
        let mut short = vec![20.0f32; w * h - 1];
        assert_eq!(fill.apply(&mut short, &sparse, 1.0), SeeThroughStats::NONE);
        let mut narrow = MorphologicalFill::with_max_width(w - 1);
        let mut depth = net.clone();
        assert_eq!(narrow.apply(&mut depth, &sparse, 1.0), SeeThroughStats::NONE);
        assert_eq!(depth, net);
    }
}
