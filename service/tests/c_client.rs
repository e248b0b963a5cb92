//! The C client: tests/c/dfinenet_client.c, built against libdfinenet.a as C11, as C++17 and
//! under ASan + UBSan, and run under valgrind, publishes the reference frames through
//! `dfn_client_*` to a running `dfinenet-service`; every result must equal the in-process
//! engine's for the same frames. And kill -9 of such a client mid-stream: the service serves
//! the next client.

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::{assert_same_result, connect, in_process, publish, start_service, unique_name};
use dfinenet_test_support::c_build::{compile, run, static_library};
use dfinenet_test_support::{fixtures_dir, Reference};
use dfinenet_transport::protocol::dfn_shm_result_header;

#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

fn c_client_program(dir: &Path) -> PathBuf {
    let exe = dir.join("dfinenet_client");
    compile("gcc", "c11", &["dfinenet_client.c"], &[], &exe, &static_library());
    exe
}

fn client_args(service: &str, n: usize, out: &str) -> Vec<String> {
    let r = Reference::load();
    let f = r.frame(0);
    let p = |name: &str| fixtures_dir().join("reference").join(name).display().to_string();
    vec![
        service.to_string(),
        r.width.to_string(),
        r.height.to_string(),
        r.depth_scale.to_string(),
        f.intrinsics.fx_px.to_string(),
        f.intrinsics.fy_px.to_string(),
        f.intrinsics.cx_px.to_string(),
        f.intrinsics.cy_px.to_string(),
        p("frame0_rgb.u8"),
        p("frame0_depth.u16le"),
        p("frame1_rgb.u8"),
        p("frame1_depth.u16le"),
        n.to_string(),
        out.to_string(),
    ]
}

/// Checks what one run of the C program wrote against the in-process engine, frame by frame.
fn check_against_engine(out: &Path, frames: usize) {
    let expected = in_process(&Reference::load(), frames);
    let n = expected[0].0.len();
    let bytes = std::fs::read(out).unwrap();
    let per_frame = 4 * n + std::mem::size_of::<dfn_shm_result_header>();
    assert_eq!(bytes.len(), frames * per_frame, "one depth map and header per frame");
    for (k, (chunk, (expected_depth, expected_result))) in bytes.chunks_exact(per_frame).zip(&expected).enumerate() {
        let depth: Vec<f32> =
            chunk[..4 * n].chunks_exact(4).map(|b| f32::from_ne_bytes([b[0], b[1], b[2], b[3]])).collect();
        // SAFETY: the C program wrote a dfn_shm_result_header (layout asserted on both sides).
        let header = unsafe { std::ptr::read_unaligned(chunk[4 * n..].as_ptr().cast::<dfn_shm_result_header>()) };
        assert_eq!(header.status, 0);
        assert_eq!(&depth, expected_depth, "depth of frame {k}");
        assert_same_result(&header.result, expected_result, k);
    }
}

#[test]
fn a_c_client_gets_what_the_in_process_engine_computes() {
    let dir = tempfile::tempdir().unwrap();
    let lib = static_library();
    // (compiler, standard, extra flags): C11, the same source as C++17, C11 under ASan + UBSan
    let variants: [(&str, &str, &[&str]); 3] = [
        ("gcc", "c11", &[]),
        ("g++", "c++17", &[]),
        ("gcc", "c11", &["-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-fno-sanitize-recover=all", "-g"]),
    ];
    const N: usize = 8;
    // A service per run: a second client would continue the first one's trajectory and seq.
    for (i, (compiler, std, extra)) in variants.iter().enumerate() {
        let name = unique_name(&format!("c-client-{i}"));
        let _service = start_service(&name);
        let exe = dir.path().join(format!("client_{i}"));
        compile(compiler, std, &["dfinenet_client.c"], extra, &exe, &lib);
        let out = dir.path().join(format!("results_{i}.bin"));
        run(Command::new(&exe)
            .args(client_args(&name, N, out.to_str().unwrap()))
            .env("ASAN_OPTIONS", "detect_leaks=1:abort_on_error=0"));
        check_against_engine(&out, N);
    }
    // valgrind: any memory error or definite/indirect leak fails the run
    let name = unique_name("c-client-valgrind");
    let _service = start_service(&name);
    let out = dir.path().join("results_valgrind.bin");
    run(Command::new("valgrind")
        .args(["--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect", "--quiet"])
        .arg(dir.path().join("client_0"))
        .args(client_args(&name, 3, out.to_str().unwrap())));
    check_against_engine(&out, 3);
}

#[test]
fn kill_9_of_a_client_mid_stream_and_the_service_serves_the_next_one() {
    let name = unique_name("c-client-kill");
    let service = start_service(&name);
    let dir = tempfile::tempdir().unwrap();
    let exe = c_client_program(dir.path());
    let mut victim =
        Command::new(&exe).args(client_args(&name, 1_000_000, "-")).stdout(Stdio::piped()).spawn().unwrap();
    let mut lines = BufReader::new(victim.stdout.take().unwrap()).lines();
    for _ in 0..5 {
        let line = lines.next().expect("the client prints a line per frame").unwrap();
        assert!(line.contains("status 0"), "{line}");
    }
    // Mid-stream: it may hold a loaned slot, a published frame and a borrowed result.
    victim.kill().unwrap();
    victim.wait().unwrap();

    let r = Reference::load();
    let mut client = connect(&name);
    for k in 0..5 {
        let seq = publish(&mut client, &r, 100 + k);
        let got = client.wait_result(seq, Duration::from_secs(5)).unwrap();
        assert_eq!(got.header().status, 0, "{}", got.error());
    }
    // And a new C client process is served end to end.
    run(Command::new(&exe).args(client_args(&name, 3, "-")));
    drop(service);
}
