//! A received frame sample read in place as an engine [`Frame`]: the header is checked
//! against the sample it came with, then the planes are borrowed from shared memory (no copy).
//! The engine checks the rest (strides, buffer lengths, intrinsics, depth values).

use dfinenet_abi::{
    dfn_shm_frame_header, dfn_status, DFN_RGB8, DFN_SHM_PROTOCOL_VERSION, DFN_STATUS_FRAME_BUFFER,
    DFN_STATUS_FRAME_SIZE, DFN_STATUS_PROTOCOL,
};
use dfinenet_runtime::{DepthPixels, DepthPlaneError, Frame, FrameGeometry, Intrinsics};

/// Why a frame sample cannot be read: its status and a static reason.
pub type Refusal = (dfn_status, &'static str);

/// The largest frame the service accepts.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Pixels.
    pub max_width: u32,
    /// Pixels.
    pub max_height: u32,
}

/// `payload[from..to]`, or a buffer refusal.
fn region<'a>(payload: &'a [u8], from: u64, to: usize, what: &'static str) -> Result<&'a [u8], Refusal> {
    usize::try_from(from).ok().and_then(|from| payload.get(from..to)).ok_or((DFN_STATUS_FRAME_BUFFER, what))
}

/// Borrows the frame in `payload` as the header describes it.
///
/// # Errors
/// `DFN_STATUS_PROTOCOL` (version, pixel or depth format, a misaligned depth plane),
/// `DFN_STATUS_FRAME_SIZE` (over the limits), `DFN_STATUS_FRAME_BUFFER` (the header claims
/// more payload than the sample has, or a plane starts outside it).
pub fn frame_in<'a>(h: &dfn_shm_frame_header, payload: &'a [u8], limits: Limits) -> Result<Frame<'a>, Refusal> {
    if h.protocol_version != DFN_SHM_PROTOCOL_VERSION {
        return Err((DFN_STATUS_PROTOCOL, "frame header protocol_version is not this service's"));
    }
    if h.rgb_format != DFN_RGB8 {
        return Err((DFN_STATUS_PROTOCOL, "rgb_format is not DFN_RGB8"));
    }
    if h.width > limits.max_width || h.height > limits.max_height {
        return Err((DFN_STATUS_FRAME_SIZE, "frame is larger than the service's max_width × max_height"));
    }
    let end = usize::try_from(h.payload_len_bytes)
        .ok()
        .filter(|&n| n <= payload.len())
        .ok_or((DFN_STATUS_FRAME_BUFFER, "payload_len_bytes is larger than the sample"))?;
    let rgb = region(payload, h.rgb_offset_bytes, end, "rgb_offset_bytes lies outside the payload")?;
    let depth = region(payload, h.depth_offset_bytes, end, "depth_offset_bytes lies outside the payload")?;
    let pixels = DepthPixels::from_bytes(h.depth_format, depth, h.depth_scale).map_err(|e| match e {
        DepthPlaneError::UnknownFormat(_) => {
            (DFN_STATUS_PROTOCOL, "depth_format is neither DFN_DEPTH_U16 nor DFN_DEPTH_F32")
        }
        DepthPlaneError::Misaligned => (DFN_STATUS_PROTOCOL, "depth_offset_bytes is not aligned to its sample type"),
    })?;
    let stride = |v: u64, what| usize::try_from(v).map_err(|_| (DFN_STATUS_FRAME_BUFFER, what));
    let geometry = FrameGeometry {
        timestamp_us: h.timestamp_us,
        width: h.width,
        height: h.height,
        rgb_stride_bytes: stride(h.rgb_stride_bytes, "rgb_stride_bytes")?,
        depth_stride_px: stride(h.depth_stride_px, "depth_stride_px")?,
        intrinsics: Intrinsics { fx_px: h.fx_px, fy_px: h.fy_px, cx_px: h.cx_px, cy_px: h.cy_px },
    };
    Ok(Frame::from_planes(&geometry, rgb, pixels))
}

#[cfg(test)]
mod tests {
    use super::*;
    use dfinenet_abi::{FrameLayout, DFN_DEPTH_F32, DFN_DEPTH_U16};
    use dfinenet_runtime::DepthPixels;

    fn header(l: &FrameLayout) -> dfn_shm_frame_header {
        dfn_shm_frame_header {
            protocol_version: DFN_SHM_PROTOCOL_VERSION,
            rgb_format: DFN_RGB8,
            width: l.width,
            height: l.height,
            rgb_stride_bytes: l.rgb_stride_bytes as u64,
            depth_offset_bytes: l.depth_offset_bytes as u64,
            depth_stride_px: l.depth_stride_px as u64,
            depth_format: l.depth_format,
            depth_scale: 1000.0,
            payload_len_bytes: l.payload_bytes as u64,
            ..Default::default()
        }
    }

    #[test]
    fn a_well_formed_header_borrows_both_planes() {
        let l = FrameLayout::packed(8, 4, DFN_DEPTH_U16).unwrap();
        let payload = vec![0u64; l.payload_bytes.div_ceil(8)]; // 8-byte aligned, as iceoryx2's
        let bytes = unsafe { std::slice::from_raw_parts(payload.as_ptr().cast::<u8>(), l.payload_bytes) };
        let f = frame_in(&header(&l), bytes, Limits { max_width: 8, max_height: 4 }).unwrap();
        assert_eq!(f.size(), (8, 4));
        assert!(matches!(f.depth.pixels, DepthPixels::U16 { data, .. } if data.len() == 32));
    }

    #[test]
    fn malformed_headers_get_their_own_status() {
        let l = FrameLayout::packed(8, 4, DFN_DEPTH_F32).unwrap();
        let payload = vec![0u64; l.payload_bytes.div_ceil(8)];
        let bytes = unsafe { std::slice::from_raw_parts(payload.as_ptr().cast::<u8>(), l.payload_bytes) };
        let limits = Limits { max_width: 8, max_height: 4 };
        let refuse = |edit: &dyn Fn(&mut dfn_shm_frame_header)| {
            let mut h = header(&l);
            edit(&mut h);
            frame_in(&h, bytes, limits).unwrap_err().0
        };
        assert_eq!(refuse(&|h| h.protocol_version = 99), DFN_STATUS_PROTOCOL);
        assert_eq!(refuse(&|h| h.rgb_format = 3), DFN_STATUS_PROTOCOL);
        assert_eq!(refuse(&|h| h.depth_format = 9), DFN_STATUS_PROTOCOL);
        assert_eq!(refuse(&|h| h.depth_offset_bytes += 1), DFN_STATUS_PROTOCOL);
        assert_eq!(refuse(&|h| h.width = 9), DFN_STATUS_FRAME_SIZE);
        assert_eq!(refuse(&|h| h.payload_len_bytes = u64::MAX), DFN_STATUS_FRAME_BUFFER);
        assert_eq!(refuse(&|h| h.depth_offset_bytes = 1 << 40), DFN_STATUS_FRAME_BUFFER);
    }
}
