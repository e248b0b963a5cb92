//! What travels through shared memory: one frame sample and one result sample, each a
//! `#[repr(C)]` header (fixed layout, asserted here and with `_Static_assert` in
//! `tests/c/dfinenet_client.c`) followed by a slice payload (docs/design.md §3, "Over shared
//! memory").
//!
//! Frame sample: [`dfn_shm_frame_header`] + `[u8]` holding the RGB8 rows at
//! `rgb_offset_bytes` and the depth rows (u16 or f32) at `depth_offset_bytes`, both written in
//! place by the camera. Result sample: [`dfn_shm_result_header`] + `[f32]` depth in metres at
//! model resolution. dfinenet-transport sends these headers through iceoryx2.

use crate::defaults::{DFN_DEPTH_F32, DFN_DEPTH_U16, DFN_SHM_PROTOCOL_VERSION};
use crate::result::dfn_frame_result;

/// Alignment of a frame payload and of the depth plane inside it, bytes.
pub const DFN_SHM_PAYLOAD_ALIGNMENT: usize = 64;
/// Bytes of `dfn_shm_result_header.error` (NUL-terminated).
pub const DFN_SHM_ERROR_LEN: usize = 256;

/// Header of a frame sample, written by the client before it publishes.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct dfn_shm_frame_header {
    /// `DFN_SHM_PROTOCOL_VERSION`.
    pub protocol_version: u32,
    /// `DFN_RGB8`.
    pub rgb_format: u32,
    /// Identifies the publishing client; results carry it back.
    pub client_id: u64,
    /// The client's frame counter (1-based); results carry it back.
    pub seq: u64,
    /// Capture time, µs on the camera's monotonic clock; must increase per client.
    pub timestamp_us: u64,
    /// `CLOCK_MONOTONIC` at publish, µs (end-to-end latency is measured from here).
    pub published_us: u64,
    /// Image width, pixels (RGB and depth).
    pub width: u32,
    /// Image height, pixels (RGB and depth).
    pub height: u32,
    /// Where the RGB rows start in the payload, bytes.
    pub rgb_offset_bytes: u64,
    /// Distance between RGB row starts, bytes (≥ 3·width).
    pub rgb_stride_bytes: u64,
    /// Where the depth rows start in the payload, bytes (aligned to the sample type).
    pub depth_offset_bytes: u64,
    /// Distance between depth row starts, samples (≥ width).
    pub depth_stride_px: u64,
    /// `DFN_DEPTH_U16` or `DFN_DEPTH_F32`.
    pub depth_format: u32,
    /// u16 raw units per metre (`DFN_DEPTH_U16` only).
    pub depth_scale: f32,
    /// Focal length x, pixels of this image.
    pub fx_px: f64,
    /// Focal length y, pixels.
    pub fy_px: f64,
    /// Principal point x, pixels.
    pub cx_px: f64,
    /// Principal point y, pixels.
    pub cy_px: f64,
    /// Bytes of the payload the client claims to have written (≤ the sample's length).
    pub payload_len_bytes: u64,
}

/// Header of a result sample, written by the service; the payload holds
/// `depth_width·depth_height` floats of depth in metres (all zero when `status` ≠ 0).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct dfn_shm_result_header {
    /// `DFN_SHM_PROTOCOL_VERSION`.
    pub protocol_version: u32,
    /// `dfn_status` of this frame: 0 OK, < 0 the reason it was refused (see `error`).
    pub status: i32,
    /// Copied from the frame header.
    pub client_id: u64,
    /// Copied from the frame header (the client's counter).
    pub frame_seq: u64,
    /// The frame's capture time, µs (copied).
    pub timestamp_us: u64,
    /// `CLOCK_MONOTONIC` µs when the client published the frame (copied).
    pub frame_published_us: u64,
    /// `CLOCK_MONOTONIC` µs when the service took the frame.
    pub frame_received_us: u64,
    /// `CLOCK_MONOTONIC` µs just before the service published this result.
    pub result_published_us: u64,
    /// Depth width, pixels (model resolution).
    pub depth_width: u32,
    /// Depth height, pixels.
    pub depth_height: u32,
    /// The engine's result (poses, flags, stage timings); `dfn_frame_result::EMPTY`-like on error.
    pub result: dfn_frame_result,
    /// NUL-terminated reason when `status` ≠ 0, empty otherwise.
    pub error: [u8; DFN_SHM_ERROR_LEN],
}

impl Default for dfn_shm_result_header {
    fn default() -> Self {
        Self {
            protocol_version: DFN_SHM_PROTOCOL_VERSION,
            status: 0,
            client_id: 0,
            frame_seq: 0,
            timestamp_us: 0,
            frame_published_us: 0,
            frame_received_us: 0,
            result_published_us: 0,
            depth_width: 0,
            depth_height: 0,
            result: dfn_frame_result::EMPTY,
            error: [0; DFN_SHM_ERROR_LEN],
        }
    }
}

// The same numbers are asserted with _Static_assert in tests/c/dfinenet_client.c.
const _: () = {
    assert!(core::mem::size_of::<dfn_shm_frame_header>() == 128);
    assert!(core::mem::offset_of!(dfn_shm_frame_header, width) == 40);
    assert!(core::mem::offset_of!(dfn_shm_frame_header, depth_format) == 80);
    assert!(core::mem::offset_of!(dfn_shm_frame_header, fx_px) == 88);
    assert!(core::mem::size_of::<dfn_shm_result_header>() == 792);
    assert!(core::mem::offset_of!(dfn_shm_result_header, result) == 64);
    assert!(core::mem::offset_of!(dfn_shm_result_header, error) == 536);
};

/// Where the planes of a `width`×`height` frame sit in its payload (packed rows).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameLayout {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// `DFN_DEPTH_U16` or `DFN_DEPTH_F32`.
    pub depth_format: u32,
    /// Always 0: RGB comes first.
    pub rgb_offset_bytes: usize,
    /// `3·width`.
    pub rgb_stride_bytes: usize,
    /// RGB bytes rounded up to `DFN_SHM_PAYLOAD_ALIGNMENT`.
    pub depth_offset_bytes: usize,
    /// `width`.
    pub depth_stride_px: usize,
    /// Bytes per depth sample (2 or 4).
    pub depth_sample_bytes: usize,
    /// Payload bytes of the whole frame.
    pub payload_bytes: usize,
}

impl FrameLayout {
    /// The packed layout, or `None` for a zero or absurd size or an unknown depth format.
    pub fn packed(width: u32, height: u32, depth_format: u32) -> Option<Self> {
        let depth_sample_bytes = match depth_format {
            DFN_DEPTH_U16 => 2,
            DFN_DEPTH_F32 => 4,
            _ => return None,
        };
        if width == 0 || height == 0 || width > 16_384 || height > 16_384 {
            return None;
        }
        let (w, h) = (width as usize, height as usize);
        let rgb_bytes = 3 * w * h;
        let depth_offset_bytes = rgb_bytes.div_ceil(DFN_SHM_PAYLOAD_ALIGNMENT) * DFN_SHM_PAYLOAD_ALIGNMENT;
        Some(Self {
            width,
            height,
            depth_format,
            rgb_offset_bytes: 0,
            rgb_stride_bytes: 3 * w,
            depth_offset_bytes,
            depth_stride_px: w,
            depth_sample_bytes,
            payload_bytes: depth_offset_bytes + depth_sample_bytes * w * h,
        })
    }
}

/// Formats `args` into a result header's error field, cut at a character boundary and
/// NUL-terminated; no allocation (the service fills it on the frame path).
pub fn write_error(field: &mut [u8; DFN_SHM_ERROR_LEN], args: core::fmt::Arguments<'_>) {
    struct Cursor<'a> {
        field: &'a mut [u8; DFN_SHM_ERROR_LEN],
        len: usize,
    }
    impl core::fmt::Write for Cursor<'_> {
        fn write_str(&mut self, s: &str) -> core::fmt::Result {
            for c in s.chars() {
                let mut utf8 = [0u8; 4];
                let bytes = c.encode_utf8(&mut utf8).as_bytes();
                // Keep the last byte for the NUL.
                match self.field.get_mut(self.len..self.len + bytes.len()) {
                    Some(dst) if self.len + bytes.len() < DFN_SHM_ERROR_LEN => dst.copy_from_slice(bytes),
                    _ => return Err(core::fmt::Error),
                }
                self.len += bytes.len();
            }
            Ok(())
        }
    }
    let mut cursor = Cursor { field, len: 0 };
    let _ = core::fmt::write(&mut cursor, args);
    let len = cursor.len;
    if let Some(rest) = field.get_mut(len..) {
        rest.fill(0);
    }
}

/// The error field as text (up to its first NUL).
pub fn error_text(field: &[u8; DFN_SHM_ERROR_LEN]) -> &str {
    let end = field.iter().position(|&b| b == 0).unwrap_or(field.len());
    let text = field.get(..end).unwrap_or(&[]);
    match core::str::from_utf8(text) {
        Ok(s) => s,
        Err(e) => core::str::from_utf8(text.get(..e.valid_up_to()).unwrap_or(&[])).unwrap_or(""),
    }
}

#[cfg(test)]
mod tests {
    extern crate std;

    use super::*;

    #[test]
    fn layout_aligns_the_depth_plane_and_refuses_nonsense() {
        let l = FrameLayout::packed(5, 3, DFN_DEPTH_U16).unwrap();
        assert_eq!((l.rgb_stride_bytes, l.depth_offset_bytes, l.payload_bytes), (15, 64, 64 + 30));
        assert_eq!(FrameLayout::packed(640, 480, DFN_DEPTH_F32).unwrap().depth_offset_bytes, 921_600);
        assert!(FrameLayout::packed(0, 3, DFN_DEPTH_U16).is_none());
        assert!(FrameLayout::packed(4, 3, 7).is_none());
        assert!(FrameLayout::packed(100_000, 3, DFN_DEPTH_U16).is_none());
    }

    #[test]
    fn error_text_round_trips_and_truncates_at_a_char_boundary() {
        let mut field = [0xffu8; DFN_SHM_ERROR_LEN];
        write_error(&mut field, format_args!("bad frame {}", 7));
        assert_eq!(error_text(&field), "bad frame 7");
        let long = "é".repeat(200);
        write_error(&mut field, format_args!("{long}"));
        assert_eq!(error_text(&field).len(), 254);
        assert_eq!(field[DFN_SHM_ERROR_LEN - 1], 0);
    }
}
