//! `dfinenet-service` as a process, driven by the Rust client over iceoryx2 shared memory:
//! results equal the in-process engine's; malformed frames get error results while the next
//! good frame is served; two clients at once; kill -9 of a client and of the service;
//! SIGTERM exit time. Each test has its own service name, so they run in parallel.

mod common;

use std::time::{Duration, Instant};

use common::{assert_same_result, connect, in_process, info, publish, start_service, unique_name};
use dfinenet_abi::{
    DFN_STATUS_FRAME_BUFFER, DFN_STATUS_FRAME_SIZE, DFN_STATUS_NO_VALID_DEPTH, DFN_STATUS_PROTOCOL,
    DFN_STATUS_TIMESTAMP,
};
use dfinenet_test_support::Reference;
use dfinenet_transport::ClientError;

// The product's allocator: the in-process reference engine reserves fixed memory as the service does.
#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

const TIMEOUT: Duration = Duration::from_secs(5);

#[test]
fn results_over_shared_memory_equal_the_in_process_engine() {
    let name = unique_name("equal");
    let _service = start_service(&name);
    let r = Reference::load();
    let expected = in_process(&r, 6);
    let mut client = connect(&name);
    for (k, (depth, result)) in expected.iter().enumerate() {
        let seq = publish(&mut client, &r, k);
        let got = client.wait_result(seq, TIMEOUT).unwrap();
        let h = got.header();
        assert_eq!((h.status, h.frame_seq, h.client_id), (0, seq, client.id()), "{}", got.error());
        assert_eq!(got.depth(), &depth[..], "depth of frame {k}");
        assert_same_result(&h.result, result, k);
        assert!(h.frame_published_us <= h.frame_received_us && h.frame_received_us <= h.result_published_us);
        assert!(got.end_to_end_us() >= h.result_published_us - h.frame_published_us);
    }
}

#[test]
fn malformed_frames_get_error_results_and_the_next_good_frame_is_served() {
    let name = unique_name("malformed");
    let _service = start_service(&name);
    let r = Reference::load();
    let mut client = connect(&name);
    type Edit<'a> = &'a dyn Fn(&mut dfinenet_transport::protocol::dfn_shm_frame_header);
    // strides whose stride·(height − 1) + row wraps around 64 bits
    let wrap_rgb = |h: &mut dfinenet_transport::protocol::dfn_shm_frame_header| {
        h.rgb_stride_bytes = u64::MAX / u64::from(h.height - 1) + 1
    };
    let bad: [(&str, i32, Edit); 7] = [
        ("unknown depth format", DFN_STATUS_PROTOCOL, &|h| h.depth_format = 77),
        ("protocol version", DFN_STATUS_PROTOCOL, &|h| h.protocol_version = 99),
        ("larger than the service accepts", DFN_STATUS_FRAME_SIZE, &|h| h.width = 100_000),
        ("timestamp not after the previous", DFN_STATUS_TIMESTAMP, &|h| h.timestamp_us = 1),
        ("rgb stride of u64::MAX", DFN_STATUS_FRAME_BUFFER, &|h| h.rgb_stride_bytes = u64::MAX),
        ("rgb stride that wraps at the last row", DFN_STATUS_FRAME_BUFFER, &wrap_rgb),
        ("depth stride that wraps", DFN_STATUS_FRAME_BUFFER, &|h| h.depth_stride_px = u64::MAX / 2 + 1),
    ];
    let mut k = 0;
    for (what, status, edit) in bad {
        // a good frame first, so the timestamp case has a predecessor
        let seq = publish(&mut client, &r, k);
        assert_eq!(client.wait_result(seq, TIMEOUT).unwrap().header().status, 0, "good frame before {what}");
        k += 1;
        let mut slot = client.loan().unwrap();
        slot.write_rgb(&r.frames[0].rgb).unwrap();
        slot.write_depth_u16(&r.frames[0].depth).unwrap();
        let seq = client.publish_edited(slot, &info(&r, k), edit).unwrap();
        k += 1;
        let got = client.wait_result(seq, TIMEOUT).unwrap();
        assert_eq!(got.header().status, status, "{what}: {}", got.error());
        assert!(!got.error().is_empty(), "{what}: the result says why");
        assert!(got.depth().iter().all(|&d| d == 0.0), "{what}: no stale depth in an error result");
    }
    // NaN everywhere: no valid depth sample.
    let mut slot = client.loan().unwrap();
    slot.write_rgb(&r.frames[0].rgb).unwrap();
    slot.write_depth_u16(&vec![0; r.frames[0].depth.len()]).unwrap();
    let seq = client.publish(slot, &info(&r, k)).unwrap();
    k += 1;
    assert_eq!(client.wait_result(seq, TIMEOUT).unwrap().header().status, DFN_STATUS_NO_VALID_DEPTH);
    let seq = publish(&mut client, &r, k);
    let got = client.wait_result(seq, TIMEOUT).unwrap();
    assert_eq!(got.header().status, 0, "the next good frame is served: {}", got.error());
}

#[test]
fn two_clients_at_once_each_get_their_own_results() {
    let name = unique_name("two");
    let _service = start_service(&name);
    let r = Reference::load();
    let expected = in_process(&r, 2);
    // iceoryx2 ports are not Send: each client lives on its own thread.
    let run = |name: String| {
        let expected: Vec<Vec<f32>> = expected.iter().map(|(d, _)| d.clone()).collect();
        std::thread::spawn(move || {
            let r = Reference::load();
            let mut client = connect(&name);
            let mut answered = 0;
            for k in 0..20 {
                let seq = publish(&mut client, &r, k);
                let got = client.wait_result(seq, TIMEOUT).unwrap();
                assert_eq!((got.header().client_id, got.header().frame_seq), (client.id(), seq));
                // the engine alternates between the two streams, so each switch is a new stream:
                // depth does not depend on the previous frame, poses do
                if got.header().status == 0 {
                    assert_eq!(got.depth(), &expected[k % 2][..]);
                    answered += 1;
                }
            }
            answered
        })
    };
    let (a, b) = (run(name.clone()), run(name.clone()));
    let (a, b) = (a.join().unwrap(), b.join().unwrap());
    assert_eq!((a, b), (20, 20), "every frame of both clients answered with status OK");
}

#[test]
fn sigterm_stops_the_service_within_a_second() {
    let name = unique_name("sigterm");
    let mut service = start_service(&name);
    let r = Reference::load();
    let mut client = connect(&name);
    let seq = publish(&mut client, &r, 0);
    client.wait_result(seq, TIMEOUT).unwrap();
    let sent = Instant::now();
    // SAFETY: plain kill(2) on our child's pid.
    assert_eq!(unsafe { libc::kill(service.child.id() as i32, libc::SIGTERM) }, 0);
    let status = loop {
        if let Some(status) = service.child.try_wait().unwrap() {
            break status;
        }
        assert!(sent.elapsed() < Duration::from_secs(5), "still running 5 s after SIGTERM");
        std::thread::sleep(Duration::from_millis(5));
    };
    let took = sent.elapsed();
    eprintln!("SIGTERM → exit: {:.0} ms", took.as_secs_f64() * 1e3);
    assert!(status.success(), "exit status {status}");
    assert!(took < Duration::from_secs(1), "SIGTERM → exit took {took:?}");
}

#[test]
fn kill_9_of_the_service_then_a_restart_the_client_carries_on() {
    let name = unique_name("restart");
    let mut service = start_service(&name);
    let r = Reference::load();
    let mut client = connect(&name);
    for k in 0..3 {
        let seq = publish(&mut client, &r, k);
        assert_eq!(client.wait_result(seq, TIMEOUT).unwrap().header().status, 0);
    }
    // While the service runs, a result that never comes (no such frame) is a plain timeout.
    match client.wait_result(1_000_000, Duration::from_millis(20)) {
        Err(ClientError::Timeout { .. }) => {}
        other => panic!("service alive: {other:?}, expected Timeout"),
    }
    service.kill_9();
    // The camera keeps publishing into the void: never blocks, never fails; its waits say the
    // service is gone, not merely that the frame timed out.
    for k in 3..6 {
        let seq = publish(&mut client, &r, k);
        match client.wait_result(seq, Duration::from_millis(50)) {
            Err(ClientError::ServiceGone { seq: s }) => assert_eq!(s, seq),
            other => panic!("after kill -9 of the service: {other:?}, expected ServiceGone"),
        }
    }
    // A new service on the same name: starts cleanly (dead resources are cleaned up) ...
    let _service = start_service(&name);
    // ... and the same client, same ports, is served again.
    let started = Instant::now();
    let mut k = 6;
    let served = loop {
        let seq = publish(&mut client, &r, k);
        k += 1;
        if let Ok(got) = client.wait_result(seq, Duration::from_millis(200)) {
            break got.header().status;
        }
        assert!(started.elapsed() < Duration::from_secs(10), "not served 10 s after the restart");
    };
    eprintln!("served again {:.0} ms after the restart, {} frames lost", started.elapsed().as_secs_f64() * 1e3, k - 7);
    assert_eq!(served, 0);
}

#[test]
fn a_camera_faster_than_the_engine_never_blocks_and_the_latest_frame_is_served() {
    let name = unique_name("latest");
    let _service = start_service(&name);
    let r = Reference::load();
    let mut client = connect(&name);
    // Ten frames back to back, no waiting: the subscriber buffer holds one, the newest
    // replaces an unread older one (safe overflow), so publish never blocks or fails.
    let started = Instant::now();
    let seqs: Vec<u64> = (0..10).map(|k| publish(&mut client, &r, k)).collect();
    assert!(started.elapsed() < Duration::from_secs(1), "publishing blocked");
    let last = client.wait_result(seqs[9], TIMEOUT).unwrap();
    assert_eq!(last.header().status, 0, "the latest frame is always served: {}", last.error());
}

#[test]
fn observers_get_every_result_and_a_late_joiner_gets_the_last_one_at_once() {
    let name = unique_name("observers");
    let _service = start_service(&name);
    let r = Reference::load();
    let mut client = connect(&name);
    let first = publish(&mut client, &r, 0);
    assert_eq!(client.wait_result(first, TIMEOUT).unwrap().header().status, 0);
    // Joining after that result was published: history 1 hands it over.
    let mut planner = dfinenet_transport::Observer::connect(&name).unwrap();
    let mut recorder = dfinenet_transport::Observer::connect(&name).unwrap();
    for observer in [&mut planner, &mut recorder] {
        let asked = Instant::now();
        let got = observer.wait_next(TIMEOUT).unwrap();
        // announced to the service, not picked up with the next frame or a timeout
        assert!(asked.elapsed() < Duration::from_secs(1), "history took {:?}", asked.elapsed());
        assert_eq!(
            (got.header().client_id, got.header().frame_seq),
            (client.id(), first),
            "late joiner: the last result"
        );
    }
    // Then every new result reaches every subscriber (fan-out), the client included.
    for k in 1..4 {
        let seq = publish(&mut client, &r, k);
        let mine = client.wait_result(seq, TIMEOUT).unwrap();
        for observer in [&mut planner, &mut recorder] {
            let got = observer.wait_next(TIMEOUT).unwrap();
            assert_eq!(got.header().frame_seq, seq);
            assert_eq!(got.depth(), mine.depth());
        }
    }
}
