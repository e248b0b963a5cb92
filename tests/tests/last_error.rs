//! Every failing call on a handle leaves its own last-error text: each failure path of every
//! exported function on an engine, a client and an observer is called after a different
//! failure, and the text must be the new one (a stale message sends an integrator after the
//! wrong bug).
//!
//! The service the client and observer talk to is this test program itself in a child
//! process (the ignored test `service_child`), running `dfinenet_service::Server`: a real
//! service that the test can kill with SIGKILL, with no binary of another package to find.

use std::ffi::{c_char, CStr, CString};
use std::ptr::{null, null_mut};

use dfinenet_ffi::*;
use dfinenet_test_support::model;
use dfinenet_test_support::service_process::{start_self_as_service, unique_name};

dfinenet_test_support::service_child_test!();

#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

type LastError<H> = unsafe extern "C" fn(*const H, *mut c_char, usize, *mut usize) -> dfn_status;

fn last_error<H>(read: LastError<H>, handle: *const H) -> String {
    let mut buf = [0 as c_char; DFN_ERROR_MAX_LEN];
    let mut len = 0usize;
    // SAFETY: a live handle and valid buffers.
    let status = unsafe { read(handle, buf.as_mut_ptr(), buf.len(), &mut len) };
    assert_eq!(status, DFN_STATUS_OK);
    // SAFETY: NUL-terminated by the call.
    unsafe { CStr::from_ptr(buf.as_ptr()) }.to_string_lossy().into_owned()
}

/// Runs `fail` after a failure whose text is `previous`, and checks that it fails with
/// `status` and a text that is not `previous` and contains `mentions`.
fn fresh<H>(
    read: LastError<H>,
    handle: *const H,
    what: &str,
    status: dfn_status,
    mentions: &str,
    fail: impl FnOnce() -> dfn_status,
) -> String {
    let previous = last_error(read, handle);
    assert_eq!(fail(), status, "{what}");
    let now = last_error(read, handle);
    assert_ne!(now, previous, "{what}: last error is the previous call's: {now:?}");
    assert!(now.contains(mentions), "{what}: {now:?} does not mention {mentions:?}");
    now
}

#[test]
fn engine_failures_set_their_own_text() {
    let (d, p) = (
        CString::new(model("depth.onnx").to_str().unwrap()).unwrap(),
        CString::new(model("pose.onnx").to_str().unwrap()).unwrap(),
    );
    let mut config = std::mem::MaybeUninit::<dfn_config>::uninit();
    let mut engine = null_mut();
    let mut err = [0 as c_char; DFN_ERROR_MAX_LEN];
    // SAFETY: valid pointers to local storage; strings alive.
    unsafe {
        assert_eq!(dfn_config_init(config.as_mut_ptr()), DFN_STATUS_OK);
        let mut config = config.assume_init();
        config.depth_model_path = d.as_ptr();
        config.pose_model_path = p.as_ptr();
        assert_eq!(dfn_engine_new(&config, &mut engine, err.as_mut_ptr(), err.len()), DFN_STATUS_OK);
    }
    let e = engine;
    let read: LastError<dfn_engine> = dfn_engine_last_error;
    let (mut w, mut h) = (0u32, 0u32);
    let out = dfn_depth_out { model_res: null_mut(), model_res_len: 0, sensor_res: null_mut(), sensor_res_len: 0 };
    let mut result = std::mem::MaybeUninit::<dfn_frame_result>::uninit();
    // SAFETY (every call): a live handle; the NULLs are the failures under test.
    unsafe {
        fresh(read, e, "process(frame NULL)", DFN_STATUS_NULL_ARGUMENT, "frame", || {
            dfn_engine_process(e, null(), &out, result.as_mut_ptr())
        });
        fresh(read, e, "model_size(width NULL)", DFN_STATUS_NULL_ARGUMENT, "width", || {
            dfn_engine_model_size(e, null_mut(), &mut h)
        });
        fresh(read, e, "process(depth_out NULL)", DFN_STATUS_NULL_ARGUMENT, "depth_out", || {
            dfn_engine_process(e, &std::mem::zeroed(), null(), result.as_mut_ptr())
        });
        fresh(read, e, "model_size(height NULL)", DFN_STATUS_NULL_ARGUMENT, "height", || {
            dfn_engine_model_size(e, &mut w, null_mut())
        });
        fresh(read, e, "process(result NULL)", DFN_STATUS_NULL_ARGUMENT, "result", || {
            dfn_engine_process(e, &std::mem::zeroed(), &out, null_mut())
        });
        fresh(read, e, "process(model_res NULL)", DFN_STATUS_NULL_ARGUMENT, "model_res", || {
            dfn_engine_process(e, &std::mem::zeroed(), &out, result.as_mut_ptr())
        });
        dfn_engine_free(e);
    }
}

#[test]
fn client_and_observer_failures_set_their_own_text() {
    let name = unique_name("last-error");
    let mut service = start_self_as_service(&name, None);
    let service_name = CString::new(name.as_str()).unwrap();
    let mut err = [0 as c_char; DFN_ERROR_MAX_LEN];
    let mut client = null_mut();
    let mut observer = null_mut();
    // SAFETY (every call): valid pointers to local storage or live handles; the NULLs and the
    // calls out of order are the failures under test.
    unsafe {
        let mut config = std::mem::MaybeUninit::<dfn_client_config>::uninit();
        assert_eq!(dfn_client_config_init(config.as_mut_ptr()), DFN_STATUS_OK);
        let mut config = config.assume_init();
        config.service_name = service_name.as_ptr();
        let s = dfn_client_new(&config, &mut client, err.as_mut_ptr(), err.len());
        assert_eq!(s, DFN_STATUS_OK, "{}", CStr::from_ptr(err.as_ptr()).to_string_lossy());
        assert_eq!(dfn_observer_new(service_name.as_ptr(), &mut observer, err.as_mut_ptr(), err.len()), DFN_STATUS_OK);

        let c = client;
        let read: LastError<dfn_client> = dfn_client_last_error;
        let read_client = read;
        let info = dfn_client_frame_info {
            timestamp_us: 1,
            fx_px: 500.0,
            fy_px: 500.0,
            cx_px: 320.0,
            cy_px: 240.0,
            depth_scale: 5000.0,
            reserved: 0,
        };
        let mut seq = 0u64;
        let mut slot = std::mem::MaybeUninit::<dfn_frame_slot>::uninit();
        fresh(read, c, "release_result without a result", DFN_STATUS_CALL_ORDER, "no result", || {
            dfn_client_release_result(c)
        });
        fresh(read, c, "loan_frame(NULL)", DFN_STATUS_NULL_ARGUMENT, "out_slot", || {
            dfn_client_loan_frame(c, null_mut())
        });
        fresh(read, c, "publish without a slot", DFN_STATUS_CALL_ORDER, "no frame slot", || {
            dfn_client_publish(c, &info, &mut seq)
        });
        fresh(read, c, "publish(info NULL)", DFN_STATUS_NULL_ARGUMENT, "info", || {
            dfn_client_publish(c, null(), &mut seq)
        });
        fresh(read, c, "wait_result(NULL)", DFN_STATUS_NULL_ARGUMENT, "out_result", || {
            dfn_client_wait_result(c, 1, 1000, null_mut())
        });
        assert_eq!(dfn_client_loan_frame(c, slot.as_mut_ptr()), DFN_STATUS_OK);
        fresh(read, c, "loan_frame twice", DFN_STATUS_CALL_ORDER, "already loaned", || {
            dfn_client_loan_frame(c, slot.as_mut_ptr())
        });
        fresh(read, c, "publish(out_seq NULL)", DFN_STATUS_NULL_ARGUMENT, "out_seq", || {
            dfn_client_publish(c, &info, null_mut())
        });

        let o = observer;
        let read: LastError<dfn_observer> = dfn_observer_last_error;
        fresh(read, o, "observer release_result without a result", DFN_STATUS_CALL_ORDER, "no result", || {
            dfn_observer_release_result(o)
        });
        fresh(read, o, "observer wait_next(NULL)", DFN_STATUS_NULL_ARGUMENT, "out_result", || {
            dfn_observer_wait_next(o, 1000, null_mut())
        });

        // The service dies: waits say so (not a timeout), with their own text.
        service.kill_9();
        let mut result = std::mem::MaybeUninit::<dfn_client_result>::uninit();
        fresh(read_client, c, "wait_result, service killed", DFN_STATUS_SERVICE_GONE, "stopped or died", || {
            dfn_client_wait_result(c, 1, 50_000, result.as_mut_ptr())
        });
        fresh(read, o, "observer wait_next, service killed", DFN_STATUS_SERVICE_GONE, "stopped or died", || {
            dfn_observer_wait_next(o, 50_000, result.as_mut_ptr())
        });
        dfn_observer_free(observer);
        dfn_client_free(client);
    }
}
