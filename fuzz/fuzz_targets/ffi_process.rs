//! Frame validation through the C ABI: `dfn_engine_process` on an engine made once with
//! `dfn_config_init` + `dfn_engine_new` on the fixture graphs, the `dfn_frame` fields from the
//! fuzz input (the same description as `frame_engine`), every pointer valid for the length it
//! claims — or NULL, or a depth pointer off its alignment, when the input says so. A panic
//! (`DFN_STATUS_PANIC` or `DFN_STATUS_POISONED`), a status the library cannot name, `OK` for a
//! NULL argument, or an accepted frame with a non-finite pose or depth is a finding.
#![no_main]

use std::ffi::{CStr, CString};
use std::ptr;

use dfinenet_ffi::*;
use dfinenet_fuzz::{fixture_models, flags, FrameSpec};
use libfuzzer_sys::fuzz_target;

struct Handle(*mut dfn_engine);

thread_local! {
    // Made once and never freed: the process ends with the fuzz run.
    static ENGINE: Handle = Handle(new_engine());
}

fn new_engine() -> *mut dfn_engine {
    let dir = fixture_models();
    let depth = CString::new(dir.join("depth.onnx").display().to_string()).expect("path without NUL");
    let pose = CString::new(dir.join("pose.onnx").display().to_string()).expect("path without NUL");
    // SAFETY: dfn_config_init fills the struct it is given.
    let mut config: dfn_config = unsafe { std::mem::zeroed() };
    assert_eq!(unsafe { dfn_config_init(&mut config) }, DFN_STATUS_OK);
    config.depth_model_path = depth.as_ptr();
    config.pose_model_path = pose.as_ptr();
    config.memory_budget_bytes = 0; // a fuzz binary has no fixed-memory allocator
    config.pin_workers = 0;
    let mut engine = ptr::null_mut();
    let mut err = [0 as std::ffi::c_char; 512];
    // SAFETY: a config from dfn_config_init, live strings, a writable handle and buffer.
    let status = unsafe { dfn_engine_new(&config, &mut engine, err.as_mut_ptr(), err.len()) };
    // SAFETY: dfn_engine_new NUL-terminates the error text.
    let text = unsafe { CStr::from_ptr(err.as_ptr()) }.to_string_lossy();
    assert_eq!(status, DFN_STATUS_OK, "dfn_engine_new on the fixtures: {text}");
    engine
}

fn check_pose(p: &dfn_pose) {
    let all = p.matrix_row_major.iter().chain(&p.translation_m).chain(&p.quaternion_xyzw);
    assert!(all.into_iter().all(|v| v.is_finite()), "non-finite pose for an accepted frame: {p:?}");
}

fuzz_target!(|data: &[u8]| {
    let spec = FrameSpec::decode(data);
    ENGINE.with(|h| {
        let engine = h.0;
        // SAFETY: a live handle.
        assert_eq!(unsafe { dfn_engine_reset(engine) }, DFN_STATUS_OK);
        let (mut dw, mut dh) = (0u32, 0u32);
        // SAFETY: a live handle and writable outputs.
        assert_eq!(unsafe { dfn_engine_model_size(engine, &mut dw, &mut dh) }, DFN_STATUS_OK);
        let model_len = (dw * dh) as usize - usize::from(spec.has(flags::MODEL_OUT_WRONG));
        let mut model_res = vec![0.0f32; model_len];
        let mut sensor = spec.sensor_out_len().map(|n| vec![0.0f32; n]);
        // A depth buffer one byte past an aligned start: the bytes stay valid for the length.
        let f32_depth = spec.has(flags::F32_DEPTH);
        let (elem, count) = if f32_depth { (4, spec.depth_f32.len()) } else { (2, spec.depth_u16.len()) };
        let mut odd = vec![0u64; (elem * count + 1).div_ceil(8)];
        let depth_ptr: *const std::ffi::c_void = if spec.has(flags::NULL_DEPTH) {
            ptr::null()
        } else if spec.has(flags::ODD_DEPTH) {
            // SAFETY: `odd` has elem·count + 1 bytes; the copy stays inside it.
            unsafe {
                let dst = odd.as_mut_ptr().cast::<u8>().add(1);
                let src: *const u8 =
                    if f32_depth { spec.depth_f32.as_ptr().cast() } else { spec.depth_u16.as_ptr().cast() };
                ptr::copy_nonoverlapping(src, dst, elem * count);
                dst.cast_const().cast()
            }
        } else if f32_depth {
            spec.depth_f32.as_ptr().cast()
        } else {
            spec.depth_u16.as_ptr().cast()
        };
        let depth_format = if spec.has(flags::ODD_DEPTH) {
            spec.raw_depth_format
        } else if f32_depth {
            DFN_DEPTH_F32
        } else {
            DFN_DEPTH_U16
        };
        let out = dfn_depth_out {
            model_res: model_res.as_mut_ptr(),
            model_res_len: model_res.len(),
            sensor_res: sensor.as_mut().map_or(ptr::null_mut(), |s| s.as_mut_ptr()),
            sensor_res_len: sensor.as_ref().map_or(0, Vec::len),
        };
        for &t in &spec.timestamps_us {
            let frame = dfn_frame {
                timestamp_us: t,
                rgb: if spec.has(flags::NULL_RGB) { ptr::null() } else { spec.rgb.as_ptr() },
                rgb_len: spec.rgb.len(),
                rgb_stride_bytes: spec.rgb_stride,
                width: spec.width,
                height: spec.height,
                depth_format,
                depth_scale: spec.depth_scale,
                depth: depth_ptr,
                depth_len: count,
                depth_stride_px: spec.depth_stride,
                fx_px: spec.intrinsics.fx_px,
                fy_px: spec.intrinsics.fy_px,
                cx_px: spec.intrinsics.cx_px,
                cy_px: spec.intrinsics.cy_px,
            };
            // SAFETY: all-zero is a valid dfn_frame_result (plain numbers).
            let mut result: dfn_frame_result = unsafe { std::mem::zeroed() };
            let null = spec.has(flags::NULL_ARG).then_some(spec.null_arg);
            let (e, f, o, r) = (
                if null == Some(3) { ptr::null_mut() } else { engine },
                if null == Some(0) { ptr::null() } else { &frame as *const dfn_frame },
                if null == Some(1) { ptr::null() } else { &out as *const dfn_depth_out },
                if null == Some(2) { ptr::null_mut() } else { &mut result as *mut dfn_frame_result },
            );
            // SAFETY: every non-NULL pointer is valid for what it claims.
            let status = unsafe { dfn_engine_process(e, f, o, r) };
            assert!(status != DFN_STATUS_PANIC && status != DFN_STATUS_POISONED, "status {status}: a panic inside");
            // SAFETY: a static string for any code.
            let name = unsafe { CStr::from_ptr(dfn_status_str(status)) }.to_string_lossy();
            assert!(name != "unknown status", "dfn_engine_process returned unknown status {status}");
            if null.is_some() {
                assert_eq!(status, DFN_STATUS_NULL_ARGUMENT, "NULL argument {null:?}");
            } else if status == DFN_STATUS_OK {
                assert!(!spec.has(flags::NULL_RGB) && !spec.has(flags::NULL_DEPTH), "OK with a NULL plane");
                check_pose(&result.prev_from_current);
                check_pose(&result.world_from_current);
                assert!(model_res.iter().all(|d| d.is_finite()), "non-finite depth for an accepted frame");
            }
        }
    });
});
