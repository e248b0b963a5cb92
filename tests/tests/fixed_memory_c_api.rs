//! Fixed memory, proven through the C ABI (design §8): `dfn_engine_new` with the default
//! config reserves the arena and warms up; then 10 000 `dfn_engine_process` calls make no call
//! into the system allocator, and `dfn_memory_stats_get` reports the same high-water mark
//! after 1 000 and 10 000 frames. (The C library installs the same `FixedMemory` over the
//! system allocator; here a counting allocator sits under it. The real C program is checked
//! under valgrind in `c_api.rs`.)

use std::ffi::{c_char, CString};
use std::mem::MaybeUninit;

use dfinenet_ffi::*;
use dfinenet_runtime::memory::{CountingAllocator, FixedMemory};
use dfinenet_test_support::{model, Reference};

#[global_allocator]
static ALLOC: FixedMemory<CountingAllocator> = FixedMemory::new(CountingAllocator::system());

const FRAMES: u64 = 10_000;

fn memory_stats() -> dfn_memory_stats {
    let mut m = dfn_memory_stats::default();
    // SAFETY: a valid out-pointer.
    assert_eq!(unsafe { dfn_memory_stats_get(&mut m) }, DFN_STATUS_OK);
    m
}

fn main() {
    let reference = Reference::load();
    let (w, h) = (reference.width, reference.height);
    let (depth_path, pose_path) = (
        CString::new(model("depth.onnx").to_str().unwrap()).unwrap(),
        CString::new(model("pose.onnx").to_str().unwrap()).unwrap(),
    );
    let mut engine = std::ptr::null_mut();
    let mut err = [0 as c_char; DFN_ERROR_MAX_LEN];
    // SAFETY: valid pointers to live locals; strings NUL-terminated.
    let status = unsafe {
        let mut config = MaybeUninit::<dfn_config>::uninit();
        assert_eq!(dfn_config_init(config.as_mut_ptr()), DFN_STATUS_OK);
        let mut config = config.assume_init();
        assert_eq!(config.memory_budget_bytes, DFN_DEFAULT_MEMORY_BUDGET);
        config.depth_model_path = depth_path.as_ptr();
        config.pose_model_path = pose_path.as_ptr();
        config.pin_workers = 0;
        dfn_engine_new(&config, &mut engine, err.as_mut_ptr(), err.len())
    };
    assert_eq!(status, DFN_STATUS_OK, "{:?}", unsafe { std::ffi::CStr::from_ptr(err.as_ptr()) });
    let after_init = memory_stats();
    assert_eq!(after_init.reserved_bytes, DFN_DEFAULT_MEMORY_BUDGET);

    let mut depth = vec![0.0f32; (w * h) as usize];
    let mut result = MaybeUninit::<dfn_frame_result>::uninit();
    let mut at_1000 = None;
    CountingAllocator::arm();
    for k in 0..FRAMES {
        let f = &reference.frames[(k % 2) as usize];
        let frame = dfn_frame {
            timestamp_us: 1_000_000 + 33_333 * k,
            rgb: f.rgb.as_ptr(),
            rgb_len: f.rgb.len(),
            rgb_stride_bytes: 3 * w as usize,
            width: w,
            height: h,
            depth_format: DFN_DEPTH_U16,
            depth_scale: reference.depth_scale,
            depth: f.depth.as_ptr().cast(),
            depth_len: f.depth.len(),
            depth_stride_px: w as usize,
            fx_px: 50.0,
            fy_px: 50.0,
            cx_px: 31.5,
            cy_px: 23.5,
        };
        let out = dfn_depth_out {
            model_res: depth.as_mut_ptr(),
            model_res_len: depth.len(),
            sensor_res: std::ptr::null_mut(),
            sensor_res_len: 0,
        };
        // SAFETY: a live handle; every pointer valid for the call.
        let status = unsafe { dfn_engine_process(engine, &frame, &out, result.as_mut_ptr()) };
        assert_eq!(status, DFN_STATUS_OK, "frame {k}");
        if k + 1 == 1_000 {
            at_1000 = Some(memory_stats());
        }
    }
    let counts = CountingAllocator::disarm();
    let at_end = memory_stats();
    let at_1000 = at_1000.unwrap();
    println!("system allocator calls over {FRAMES} C API frames after warm-up: {counts:?}");
    println!("after init:        {after_init:?}");
    println!("after 1000 frames: {at_1000:?}");
    println!("after {FRAMES} frames: {at_end:?}");
    assert_eq!(counts.allocs, 0, "dfn_engine_process called the system allocator");
    assert_eq!(counts.frees, 0, "dfn_engine_process freed into the system allocator");
    assert_eq!(at_end.overflow_allocations, 0);
    assert_eq!(at_1000.high_water_bytes, at_end.high_water_bytes, "the pool kept growing after 1000 frames");

    // SAFETY: the last call succeeded and wrote the result.
    let result = unsafe { result.assume_init() };
    assert_eq!(result.seq, FRAMES);
    let diff = depth.iter().zip(&reference.frames[1].expected_depth_m).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
    assert!(diff < reference.tolerance, "depth after {FRAMES} frames differs from onnxruntime by {diff}");
    // SAFETY: a live handle, not used afterwards.
    unsafe { dfn_engine_free(engine) };
    println!("fixed_memory_c_api: ok");
}
