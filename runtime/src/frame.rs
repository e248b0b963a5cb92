//! What a camera frame looks like to the engine, and the checks it must pass.
//!
//! Every field carries its unit. A frame borrows the caller's memory (a camera DMA
//! buffer, an iceoryx2 sample); nothing is copied before preprocessing.

use dfinenet_abi::{DFN_DEPTH_F32, DFN_DEPTH_U16};

use crate::error::FrameError;

/// Pinhole intrinsics in pixels of the image they belong to (design §5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx_px: f64,
    /// Focal length along y, pixels.
    pub fy_px: f64,
    /// Principal point x, pixels.
    pub cx_px: f64,
    /// Principal point y, pixels.
    pub cy_px: f64,
}

impl Intrinsics {
    /// TUM RGB-D freiburg1 (640×480).
    pub const TUM_FR1: Self = Self { fx_px: 517.3, fy_px: 516.5, cx_px: 318.6, cy_px: 255.3 };
    /// TUM RGB-D freiburg2 (640×480).
    pub const TUM_FR2: Self = Self { fx_px: 520.9, fy_px: 521.0, cx_px: 325.1, cy_px: 249.7 };
    /// TUM RGB-D freiburg3 (640×480).
    pub const TUM_FR3: Self = Self { fx_px: 535.4, fy_px: 539.2, cx_px: 320.1, cy_px: 247.6 };

    /// The same camera seen at another resolution (pixel-centre convention: a pixel's
    /// centre sits at `i + 0.5`).
    pub fn scaled(&self, from: (u32, u32), to: (u32, u32)) -> Self {
        let sx = f64::from(to.0) / f64::from(from.0);
        let sy = f64::from(to.1) / f64::from(from.1);
        Self {
            fx_px: self.fx_px * sx,
            fy_px: self.fy_px * sy,
            cx_px: (self.cx_px + 0.5) * sx - 0.5,
            cy_px: (self.cy_px + 0.5) * sy - 0.5,
        }
    }

    /// Checks that the intrinsics describe an image of `width`×`height`: finite positive
    /// focal lengths and a principal point inside the image.
    pub fn check_fits(&self, width: u32, height: u32) -> Result<(), FrameError> {
        let bad =
            |reason: &'static str| Err(FrameError::IntrinsicsDoNotFit { reason, intrinsics: *self, width, height });
        let all_finite = [self.fx_px, self.fy_px, self.cx_px, self.cy_px].iter().all(|v| v.is_finite());
        if !all_finite {
            return bad("a value is NaN or infinite");
        }
        if self.fx_px <= 0.0 || self.fy_px <= 0.0 {
            return bad("focal length must be > 0");
        }
        if !(0.0..=f64::from(width)).contains(&self.cx_px) || !(0.0..=f64::from(height)).contains(&self.cy_px) {
            return bad("principal point lies outside the image");
        }
        Ok(())
    }
}

/// Interleaved RGB, 8 bits per channel, rows `stride_bytes` apart.
#[derive(Debug, Clone, Copy)]
pub struct RgbImage<'a> {
    /// Pixel bytes, `R G B R G B …`, at least `stride_bytes·(height−1) + 3·width` long.
    pub data: &'a [u8],
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Distance between row starts, bytes (≥ 3·width).
    pub stride_bytes: usize,
}

impl<'a> RgbImage<'a> {
    /// A tightly packed image (`stride = 3·width`).
    pub fn packed(data: &'a [u8], width: u32, height: u32) -> Self {
        Self { data, width, height, stride_bytes: 3 * width as usize }
    }

    pub(crate) fn check(&self) -> Result<(), FrameError> {
        check_plane("rgb", self.width, self.height, self.stride_bytes, 3 * self.width as usize, self.data.len())
    }

    /// The bytes of row `y` (3·width long).
    pub(crate) fn row(&self, y: usize) -> &'a [u8] {
        let start = y * self.stride_bytes;
        self.data.get(start..start + 3 * self.width as usize).unwrap_or(&[])
    }
}

/// How depth samples are encoded. Missing samples are 0; for f32, NaN, ±inf and values
/// ≤ 0 are treated as missing as well (and counted in [`crate::FrameResult::rejected_depth_px`]).
#[derive(Debug, Clone, Copy)]
pub enum DepthPixels<'a> {
    /// Integer depth, `depth_m = raw / scale` (TUM: 5000, KITTI: 256); 0 = missing.
    U16 {
        /// Samples, row-major, rows `stride_px` apart.
        data: &'a [u16],
        /// Raw units per metre.
        scale: f32,
    },
    /// Depth in metres.
    F32Metres {
        /// Samples, row-major, rows `stride_px` apart.
        data: &'a [f32],
    },
}

/// Sparse depth registered to the RGB image (same width and height).
#[derive(Debug, Clone, Copy)]
pub struct SparseDepth<'a> {
    /// Samples and their encoding.
    pub pixels: DepthPixels<'a>,
    /// Width, pixels (must equal the RGB width).
    pub width: u32,
    /// Height, pixels (must equal the RGB height).
    pub height: u32,
    /// Distance between row starts, in samples (≥ width).
    pub stride_px: usize,
}

impl<'a> SparseDepth<'a> {
    /// Tightly packed u16 depth with `scale` raw units per metre.
    pub fn packed_u16(data: &'a [u16], scale: f32, width: u32, height: u32) -> Self {
        Self { pixels: DepthPixels::U16 { data, scale }, width, height, stride_px: width as usize }
    }

    /// Tightly packed f32 depth in metres.
    pub fn packed_f32(data: &'a [f32], width: u32, height: u32) -> Self {
        Self { pixels: DepthPixels::F32Metres { data }, width, height, stride_px: width as usize }
    }

    pub(crate) fn check(&self) -> Result<(), FrameError> {
        let len = match self.pixels {
            DepthPixels::U16 { data, scale } => {
                if !(scale.is_finite() && scale > 0.0) {
                    return Err(FrameError::BadDepthScale { scale });
                }
                data.len()
            }
            DepthPixels::F32Metres { data } => data.len(),
        };
        check_plane("depth", self.width, self.height, self.stride_px, self.width as usize, len)
    }

    /// Counts (valid, rejected) samples: rejected are NaN, ±inf and negative values.
    pub(crate) fn census(&self) -> (u32, u32) {
        let (mut valid, mut rejected) = (0u32, 0u32);
        for y in 0..self.height as usize {
            let start = y * self.stride_px;
            let range = start..start + self.width as usize;
            match self.pixels {
                DepthPixels::U16 { data, .. } => {
                    valid += data.get(range).unwrap_or(&[]).iter().filter(|&&d| d > 0).count() as u32;
                }
                DepthPixels::F32Metres { data } => {
                    // counted without branches: with sparse input each would be a coin toss
                    for &d in data.get(range).unwrap_or(&[]) {
                        let ok = is_valid_metres(d);
                        valid += u32::from(ok);
                        rejected += u32::from(!ok & (d != 0.0)); // NaN, ±inf, negative
                    }
                }
            }
        }
        (valid, rejected)
    }
}

/// Whether an f32 sample in metres is valid (NaN, ±inf, 0 and negative are missing): the one
/// rule of the census and of the sparse reduction.
#[inline]
pub(crate) fn is_valid_metres(d: f32) -> bool {
    d > 0.0 && d < f32::INFINITY
}

/// Why the bytes of a depth plane cannot be read as samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DepthPlaneError {
    /// The format is neither `DFN_DEPTH_U16` nor `DFN_DEPTH_F32`.
    UnknownFormat(u32),
    /// The plane does not start on a sample boundary (2 bytes for u16, 4 for f32).
    Misaligned,
}

impl<'a> DepthPixels<'a> {
    /// The whole samples in `bytes`, read in place as `format` (`DFN_DEPTH_U16`, with `scale`
    /// raw units per metre, or `DFN_DEPTH_F32`) — how the C ABI and the service read a depth
    /// plane they were handed as memory.
    ///
    /// # Errors
    /// [`DepthPlaneError`]: an unknown format, or a plane that is not aligned to its sample type.
    pub fn from_bytes(format: u32, bytes: &'a [u8], scale: f32) -> Result<Self, DepthPlaneError> {
        match format {
            DFN_DEPTH_U16 => {
                // SAFETY: any two bytes are a valid u16; align_to splits off a misaligned prefix.
                let (head, data, _) = unsafe { bytes.align_to::<u16>() };
                if head.is_empty() {
                    Ok(Self::U16 { data, scale })
                } else {
                    Err(DepthPlaneError::Misaligned)
                }
            }
            DFN_DEPTH_F32 => {
                // SAFETY: any four bytes are a valid f32 (NaN included: the engine rejects those).
                let (head, data, _) = unsafe { bytes.align_to::<f32>() };
                if head.is_empty() {
                    Ok(Self::F32Metres { data })
                } else {
                    Err(DepthPlaneError::Misaligned)
                }
            }
            other => Err(DepthPlaneError::UnknownFormat(other)),
        }
    }

    /// Bytes per sample of `format`, or `None` for an unknown one.
    pub fn sample_bytes(format: u32) -> Option<usize> {
        match format {
            DFN_DEPTH_U16 => Some(2),
            DFN_DEPTH_F32 => Some(4),
            _ => None,
        }
    }
}

/// What a C caller's `dfn_frame` or a shared-memory frame header says about a frame besides
/// its two planes: geometry, capture time and intrinsics. The engine checks all of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameGeometry {
    /// Capture time, µs on a monotonic clock.
    pub timestamp_us: u64,
    /// Image width, pixels (RGB and depth).
    pub width: u32,
    /// Image height, pixels (RGB and depth).
    pub height: u32,
    /// Distance between RGB row starts, bytes.
    pub rgb_stride_bytes: usize,
    /// Distance between depth row starts, samples.
    pub depth_stride_px: usize,
    /// Intrinsics of the image, pixels.
    pub intrinsics: Intrinsics,
}

/// One camera frame: image, registered sparse depth, capture time and intrinsics.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// Capture time, microseconds on a monotonic clock; must increase frame to frame.
    pub timestamp_us: u64,
    /// The colour image.
    pub rgb: RgbImage<'a>,
    /// Sparse (or dense, noisy) depth registered to `rgb`.
    pub depth: SparseDepth<'a>,
    /// Intrinsics of `rgb`, pixels.
    pub intrinsics: Intrinsics,
}

impl<'a> Frame<'a> {
    /// The frame made of `rgb` and `depth` as `geometry` describes them: the one builder
    /// of the C ABI and the service, so both hand the engine the same thing for the same input.
    pub fn from_planes(geometry: &FrameGeometry, rgb: &'a [u8], depth: DepthPixels<'a>) -> Self {
        let g = geometry;
        Frame {
            timestamp_us: g.timestamp_us,
            rgb: RgbImage { data: rgb, width: g.width, height: g.height, stride_bytes: g.rgb_stride_bytes },
            depth: SparseDepth { pixels: depth, width: g.width, height: g.height, stride_px: g.depth_stride_px },
            intrinsics: g.intrinsics,
        }
    }
}

impl Frame<'_> {
    /// Sensor resolution (width, height).
    pub fn size(&self) -> (u32, u32) {
        (self.rgb.width, self.rgb.height)
    }

    /// Every check that does not depend on engine state.
    pub(crate) fn check(&self) -> Result<(), FrameError> {
        self.rgb.check()?;
        self.depth.check()?;
        if (self.depth.width, self.depth.height) != (self.rgb.width, self.rgb.height) {
            return Err(FrameError::DepthSizeMismatch {
                rgb: (self.rgb.width, self.rgb.height),
                depth: (self.depth.width, self.depth.height),
            });
        }
        self.intrinsics.check_fits(self.rgb.width, self.rgb.height)
    }
}

/// Largest sensor side accepted; keeps every index computation far from overflow.
pub const MAX_SENSOR_SIDE_PX: u32 = 16_384;

/// Elements a plane of `height` rows `stride` apart, the last `row_len` long, spans:
/// `stride·(height − 1) + row_len`, or `None` when that overflows `usize`. The C ABI and the
/// service hand their callers' strides to the engine, so this one check covers all three.
fn plane_len(stride: usize, height: u32, row_len: usize) -> Option<usize> {
    let rows_before_last = (height as usize).checked_sub(1)?;
    stride.checked_mul(rows_before_last)?.checked_add(row_len)
}

fn check_plane(
    plane: &'static str,
    width: u32,
    height: u32,
    stride: usize,
    row_len: usize,
    len: usize,
) -> Result<(), FrameError> {
    if width == 0 || height == 0 {
        return Err(FrameError::ZeroDimension { plane, width, height });
    }
    if width > MAX_SENSOR_SIDE_PX || height > MAX_SENSOR_SIDE_PX {
        return Err(FrameError::TooLarge { plane, width, height, max: MAX_SENSOR_SIDE_PX });
    }
    if stride < row_len {
        return Err(FrameError::StrideTooSmall { plane, stride, row_len });
    }
    // A stride from a C caller or from shared memory can be anything: a product that
    // overflows needs more memory than can exist, so it is a buffer that is too small.
    let needed = plane_len(stride, height, row_len).unwrap_or(usize::MAX);
    if len < needed {
        return Err(FrameError::BufferTooSmall { plane, len, needed });
    }
    Ok(())
}

#[cfg(test)]
mod properties {
    use proptest::prelude::*;

    use super::*;

    /// Strides as callers get them wrong: small, exact, padded, and near the type's limits.
    fn stride(row: usize) -> impl Strategy<Value = usize> {
        prop_oneof![
            0..row.saturating_mul(3).max(1),
            Just(row),
            row..row + 64,
            (usize::MAX / 4)..=usize::MAX,
            any::<usize>(),
        ]
    }

    proptest! {
        /// A plane passes the check exactly when its buffer holds every row at its stride
        /// (computed without overflow), and then every row reads in full.
        #[test]
        fn a_checked_rgb_plane_reads_every_row_in_full(
            (width, height, stride_bytes) in (1u32..48, 1u32..48).prop_flat_map(|(w, h)| (Just(w), Just(h), stride(3 * w as usize))),
            slack in 0usize..8,
            short in any::<bool>(),
        ) {
            let row = 3 * width as usize;
            let exact = u128::from(height - 1) * stride_bytes as u128 + row as u128;
            // a buffer of the exact size (or a little more), or one byte short, when that fits in memory
            let len = if exact > 1 << 20 { 1 << 12 } else if short { exact as usize - 1 } else { exact as usize + slack };
            let data = vec![0u8; len];
            let image = RgbImage { data: &data, width, height, stride_bytes };
            let fits = stride_bytes >= row && exact <= len as u128;
            prop_assert_eq!(image.check().is_ok(), fits, "stride {} len {} exact {}", stride_bytes, len, exact);
            if fits {
                for y in 0..height as usize {
                    prop_assert_eq!(image.row(y).len(), row);
                }
            }
        }

        /// The same rule for depth, whatever the caller's stride and length claim, and never a panic.
        #[test]
        fn depth_geometry_is_refused_unless_it_fits(
            width in 0u32..=MAX_SENSOR_SIDE_PX + 1,
            height in 0u32..=MAX_SENSOR_SIDE_PX + 1,
            stride_px in any::<usize>(),
            len in any::<usize>(),
        ) {
            let ok = check_plane("depth", width, height, stride_px, width as usize, len).is_ok();
            let dims = width > 0 && height > 0 && width <= MAX_SENSOR_SIDE_PX && height <= MAX_SENSOR_SIDE_PX;
            let exact = u128::from(height.saturating_sub(1)) * stride_px as u128 + u128::from(width);
            prop_assert_eq!(ok, dims && stride_px >= width as usize && exact <= len as u128);
        }
    }
}
