//! The shared-memory frame header as the service reads it: `frame_view::frame_in` on a
//! `dfn_shm_frame_header` and an 8-byte-aligned payload (as iceoryx2's are) from the fuzz
//! input; a frame it returns goes through the fixture engine. A panic, a refusal without a
//! negative status and reason, or any finding of the engine checks is a finding.
//!
//! Format: u8 mode (bit 0: start from a well-formed header for a u8 width, u8 height and
//! depth format chosen by bit 1, then bits 2..7 replace the offsets, strides, payload length,
//! size, version and formats with raw values; without bit 0 every field is raw), the header
//! fields in declaration order, u16 ×2 limits (bit 0 unset), u16 payload length (raw mode),
//! then the payload bytes (cycled to the length).
#![no_main]

use std::cell::RefCell;

use dfinenet_fuzz::{fixture_engine, process_checked, Input};
use dfinenet_runtime::Engine;
use dfinenet_service::frame_view::{frame_in, Limits};
use dfinenet_transport::protocol::{
    dfn_shm_frame_header, FrameLayout, DFN_DEPTH_F32, DFN_DEPTH_U16, DFN_RGB8, DFN_SHM_PROTOCOL_VERSION,
};
use libfuzzer_sys::fuzz_target;

thread_local! {
    static ENGINE: RefCell<Engine> = RefCell::new(fixture_engine());
}

fn raw_header(r: &mut Input<'_>) -> dfn_shm_frame_header {
    dfn_shm_frame_header {
        protocol_version: r.u32(),
        rgb_format: r.u32(),
        client_id: r.u64(),
        seq: r.u64(),
        timestamp_us: r.u64(),
        published_us: r.u64(),
        width: r.u32(),
        height: r.u32(),
        rgb_offset_bytes: r.u64(),
        rgb_stride_bytes: r.u64(),
        depth_offset_bytes: r.u64(),
        depth_stride_px: r.u64(),
        depth_format: r.u32(),
        depth_scale: r.f32(),
        fx_px: r.f64(),
        fy_px: r.f64(),
        cx_px: r.f64(),
        cy_px: r.f64(),
        payload_len_bytes: r.u64(),
    }
}

fuzz_target!(|data: &[u8]| {
    let mut r = Input::new(data);
    let mode = r.u8();
    let bit = |n: u8| mode & (1 << n) != 0;
    let (header, limits, payload_len) = if bit(0) {
        let (w, h) = (1 + u32::from(r.u8() % 64), 1 + u32::from(r.u8() % 64));
        let format = if bit(1) { DFN_DEPTH_F32 } else { DFN_DEPTH_U16 };
        let Some(l) = FrameLayout::packed(w, h, format) else { return };
        let raw = raw_header(&mut r);
        let mut hd = dfn_shm_frame_header {
            protocol_version: DFN_SHM_PROTOCOL_VERSION,
            rgb_format: DFN_RGB8,
            width: w,
            height: h,
            rgb_offset_bytes: l.rgb_offset_bytes as u64,
            rgb_stride_bytes: l.rgb_stride_bytes as u64,
            depth_offset_bytes: l.depth_offset_bytes as u64,
            depth_stride_px: l.depth_stride_px as u64,
            depth_format: format,
            depth_scale: 5000.0,
            fx_px: f64::from(w),
            fy_px: f64::from(w),
            cx_px: f64::from(w) / 2.0,
            cy_px: f64::from(h) / 2.0,
            payload_len_bytes: l.payload_bytes as u64,
            ..raw
        };
        if bit(2) {
            (hd.rgb_offset_bytes, hd.depth_offset_bytes) = (raw.rgb_offset_bytes, raw.depth_offset_bytes);
        }
        if bit(3) {
            (hd.rgb_stride_bytes, hd.depth_stride_px) = (raw.rgb_stride_bytes, raw.depth_stride_px);
        }
        if bit(4) {
            hd.payload_len_bytes = raw.payload_len_bytes;
        }
        if bit(5) {
            (hd.width, hd.height) = (raw.width, raw.height);
        }
        if bit(6) {
            (hd.protocol_version, hd.rgb_format, hd.depth_format) =
                (raw.protocol_version, raw.rgb_format, raw.depth_format);
        }
        if bit(7) {
            (hd.depth_scale, hd.fx_px, hd.fy_px, hd.cx_px, hd.cy_px) =
                (raw.depth_scale, raw.fx_px, raw.fy_px, raw.cx_px, raw.cy_px);
        }
        (hd, Limits { max_width: 64, max_height: 64 }, l.payload_bytes)
    } else {
        let hd = raw_header(&mut r);
        let limits = Limits { max_width: u32::from(r.u16()), max_height: u32::from(r.u16()) };
        (hd, limits, usize::from(r.u16()))
    };
    let pool = r.rest();
    // 8-byte aligned, as iceoryx2's payloads are.
    let mut words = vec![0u64; payload_len.div_ceil(8)];
    // SAFETY: the u64 buffer holds at least payload_len bytes; any byte pattern is a valid u64.
    let payload = unsafe { std::slice::from_raw_parts_mut(words.as_mut_ptr().cast::<u8>(), payload_len) };
    if !pool.is_empty() {
        for (i, b) in payload.iter_mut().enumerate() {
            *b = pool[i % pool.len()];
        }
    }
    match frame_in(&header, payload, limits) {
        Ok(frame) => ENGINE.with(|e| {
            let mut engine = e.borrow_mut();
            engine.reset();
            let (dw, dh) = engine.depth_size();
            let mut out = vec![0.0f32; (dw * dh) as usize];
            process_checked(&mut engine, &frame, &mut out, None);
        }),
        Err((status, reason)) => assert!(status < 0 && !reason.is_empty(), "refusal {status} '{reason}'"),
    }
});
