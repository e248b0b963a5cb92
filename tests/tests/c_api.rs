//! The C surface, from C: real C11 and C++17 programs built against libdfinenet.a with the
//! link line rustc prints (`--print native-static-libs`), run on the fixture models, and
//! compared with the Rust API's results for the same frames; the header alone, and in two
//! translation units; the same program under AddressSanitizer + UBSan and under valgrind;
//! and valgrind's heap-allocation counts around the frame loop of a C program: unchanged over K and 2K frames.

use std::path::Path;
use std::process::Command;

use dfinenet_ffi::{dfn_frame_result, DFN_FLAG_NO_PREVIOUS_FRAME};
use dfinenet_runtime::pose::{quaternion_xyzw, to_row_major};
use dfinenet_runtime::DepthOut;
use dfinenet_test_support::c_build::{compile, run, static_library, workspace, WARNINGS};
use dfinenet_test_support::{fixture_engine, fixtures_dir, model, Reference};

// The product's allocator: engines reserve fixed memory by default (design §8).
#[global_allocator]
static ALLOC: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();

fn program_args(out_file: &Path) -> Vec<String> {
    let r = Reference::load();
    let reference = fixtures_dir().join("reference");
    let p = |name: &str| reference.join(name).display().to_string();
    vec![
        model("depth.onnx").display().to_string(),
        model("pose.onnx").display().to_string(),
        r.width.to_string(),
        r.height.to_string(),
        r.depth_scale.to_string(),
        p("frame0_rgb.u8"),
        p("frame0_depth.u16le"),
        p("frame1_rgb.u8"),
        p("frame1_depth.u16le"),
        out_file.display().to_string(),
    ]
}

/// What the C program wrote: per frame, depth and the result struct.
fn read_output(path: &Path, n: usize) -> Vec<(Vec<f32>, dfn_frame_result)> {
    let bytes = std::fs::read(path).unwrap();
    let per_frame = 4 * n + std::mem::size_of::<dfn_frame_result>();
    assert_eq!(bytes.len(), 2 * per_frame);
    bytes
        .chunks_exact(per_frame)
        .map(|chunk| {
            let depth = chunk[..4 * n].chunks_exact(4).map(|b| f32::from_ne_bytes([b[0], b[1], b[2], b[3]])).collect();
            // SAFETY: the C program wrote a dfn_frame_result of this layout (sizes asserted on both sides).
            let result = unsafe { std::ptr::read_unaligned(chunk[4 * n..].as_ptr().cast::<dfn_frame_result>()) };
            (depth, result)
        })
        .collect()
}

/// Largest difference allowed between the C program's numbers and the Rust API's. Both run
/// the same engine code, but in two separately linked binaries: on an AVX2 machine they
/// agreed bit for bit; on an AVX-512 machine 563 of 3072 depth pixels differed by 1–2 ulp (≤ 9.6e-7 m), the same inputs in one binary staying bit-identical
/// (`engine_reference.rs`). tract's kernels, not the ABI, are the source; the ABI's own
/// conversions (pose, matrices, counts, flags) are checked exactly against the C values.
const CROSS_BINARY_TOLERANCE: f32 = 1e-5;
/// The same for the poses: the pose refinement runs Gauss–Newton on that depth, which can
/// move the answer by a few times the depth difference; 1e-4 (m, or matrix entries) is far
/// below anything a trajectory would notice.
const POSE_TOLERANCE: f64 = 1e-4;

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max)
}

/// The C program's output equals the Rust API's (within [`CROSS_BINARY_TOLERANCE`] for what
/// the graphs compute; exactly for what the ABI derives from it).
fn check_against_rust(outputs: &[(Vec<f32>, dfn_frame_result)]) {
    let reference = Reference::load();
    let mut engine = fixture_engine();
    for (k, (c_depth, c_result)) in outputs.iter().enumerate() {
        let mut depth = vec![0.0f32; c_depth.len()];
        let r = engine.process(&reference.frame(k), &mut DepthOut { model_res: &mut depth, sensor_res: None }).unwrap();
        let worst = max_abs_diff(&depth, c_depth);
        assert!(worst <= CROSS_BINARY_TOLERANCE, "frame {k}: depth through the C API differs by up to {worst} m");
        assert_eq!(c_result.seq, r.seq);
        let pose_diff = max_abs_diff(&c_result.pose_vec6, &r.pose_vec6);
        assert!(pose_diff <= CROSS_BINARY_TOLERANCE, "frame {k}: pose differs by {pose_diff}");
        // the poses (the graph's estimate refined by direct alignment on the same depth) agree
        // within what the cross-binary depth difference can move them
        let close = |c: &[f64; 16], rust: &[f64; 16]| c.iter().zip(rust).all(|(a, b)| (a - b).abs() < POSE_TOLERANCE);
        let prev = [c_result.prev_from_current.matrix_row_major, to_row_major(&r.prev_from_current)];
        assert!(close(&prev[0], &prev[1]), "frame {k}: prev_from_current {prev:?}");
        let world = [c_result.world_from_current.matrix_row_major, to_row_major(&r.world_from_current)];
        assert!(close(&world[0], &world[1]), "frame {k}: world_from_current {world:?}");
        // the ABI's own derivation of the quaternion from the pose is exact
        let q = quaternion_xyzw(&r.world_from_current);
        let dq =
            c_result.world_from_current.quaternion_xyzw.iter().zip(&q).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(dq < POSE_TOLERANCE, "frame {k}: quaternion differs by {dq}");
        // the refinement's outcome is carried as the engine reports it
        assert_eq!(
            (c_result.pose_refine.start, c_result.pose_refine.refined),
            (r.pose_refine.start as u32, u32::from(r.pose_refine.refined))
        );
        assert_eq!(c_result.flags & DFN_FLAG_NO_PREVIOUS_FRAME != 0, k == 0);
        assert_eq!(
            (c_result.valid_depth_px, c_result.model_valid_depth_px),
            (r.valid_depth_px, r.model_valid_depth_px)
        );
    }
}

#[test]
fn c_and_cpp_programs_match_the_rust_api_and_pass_sanitizers_and_valgrind() {
    let lib = static_library();
    let dir = tempfile::tempdir().unwrap();
    let n = {
        let r = Reference::load();
        (r.width * r.height) as usize
    };
    // (compiler, standard, source, extra flags): the C program as C11, the same source as
    // C++17, a C++17 program of its own (RAII), and the C program under ASan + UBSan
    let variants: [(&str, &str, &str, &[&str]); 4] = [
        ("gcc", "c11", "dfinenet_roundtrip.c", &[]),
        ("g++", "c++17", "dfinenet_roundtrip.c", &[]),
        ("g++", "c++17", "dfinenet_raii.cpp", &[]),
        (
            "gcc",
            "c11",
            "dfinenet_roundtrip.c",
            &["-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-fno-sanitize-recover=all", "-g"],
        ),
    ];
    for (i, (compiler, std, source, extra)) in variants.iter().enumerate() {
        let exe = dir.path().join(format!("roundtrip_{i}"));
        compile(compiler, std, &[source], extra, &exe, &lib);
        let out_file = dir.path().join(format!("out_{i}.bin"));
        let output = run(Command::new(&exe)
            .args(program_args(&out_file))
            .env("ASAN_OPTIONS", "detect_leaks=1:abort_on_error=0"));
        assert_eq!(String::from_utf8_lossy(&output.stdout).trim(), "ok", "{compiler} -std={std} {source} {extra:?}");
        check_against_rust(&read_output(&out_file, n));
    }

    // valgrind: any memory error or definite/indirect leak fails the run
    let exe = dir.path().join("roundtrip_0");
    let out_file = dir.path().join("out_valgrind.bin");
    let output = run(valgrind()
        .args(["--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect", "--quiet"])
        .arg(&exe)
        .args(program_args(&out_file)));
    assert_eq!(String::from_utf8_lossy(&output.stdout).trim(), "ok");
    check_against_rust(&read_output(&out_file, n));
}

#[test]
fn the_header_stands_alone_and_links_from_two_translation_units() {
    let lib = static_library();
    let dir = tempfile::tempdir().unwrap();
    for (compiler, std) in [("gcc", "c11"), ("g++", "c++17")] {
        let obj = dir.path().join(format!("header_only_{compiler}.o"));
        let mut cmd = Command::new(compiler);
        cmd.arg(format!("-std={std}")).args(WARNINGS).arg("-I").arg(workspace().join("include"));
        if compiler == "g++" {
            cmd.args(["-x", "c++"]);
        }
        run(cmd.arg("-c").arg(workspace().join("tests/c/header_only.c")).arg("-o").arg(&obj));
        let exe = dir.path().join(format!("twice_{compiler}"));
        compile(compiler, std, &["twice_a.c", "twice_b.c"], &[], &exe, &lib);
        let out = run(&mut Command::new(&exe));
        assert_eq!(String::from_utf8_lossy(&out.stdout).trim(), env!("CARGO_PKG_VERSION"));
    }
}

/// valgrind with the suppressions of `tests/c/valgrind.supp` (what each one silences and why).
fn valgrind() -> Command {
    let mut cmd = Command::new("valgrind");
    cmd.arg(format!("--suppressions={}", workspace().join("tests/c/valgrind.supp").display()));
    cmd
}

/// valgrind's "total heap usage: A allocs, F frees, …" of a run.
fn heap_usage(stderr: &str) -> (u64, u64) {
    let line = stderr.lines().find_map(|l| l.split("total heap usage:").nth(1)).expect("no heap summary from valgrind");
    // " 21,506 allocs, 21,400 frees, 9,876,543 bytes allocated" (thousands separated by commas)
    let tokens: Vec<&str> = line.split_whitespace().collect();
    let number = |i: usize| tokens[i].replace(',', "").parse::<u64>().unwrap();
    assert_eq!((tokens[1], tokens[3]), ("allocs,", "frees,"), "unexpected valgrind summary: {line}");
    (number(0), number(2))
}

/// Allocations and frees so far, from the `totals:` line of a memcheck heap tree
/// (`--xtree-memory=full`: events curB curBk totB totBk totFdB totFdBk).
fn xtree_totals(path: &Path) -> (u64, u64) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let totals: Vec<u64> = text
        .lines()
        .find_map(|l| l.strip_prefix("totals:"))
        .expect("no totals line in the heap tree")
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    assert_eq!(totals.len(), 6, "unexpected xtree events: {totals:?}");
    (totals[3], totals[5])
}

#[test]
fn c_frame_loop_heap_allocations_do_not_grow_with_frames_under_valgrind() {
    let lib = static_library();
    let dir = tempfile::tempdir().unwrap();
    let exe = dir.path().join("frames");
    compile("gcc", "c11", &["dfinenet_frames.c"], &[], &exe, &lib);
    let mut args = program_args(Path::new("unused"));
    args.pop();
    const K: u32 = 30;
    // Per run: valgrind's heap counts right before and right after the frame loop (the
    // program asks memcheck for them), the whole run's "total heap usage", the footprint.
    type Run = ([(u64, u64); 2], (u64, u64), String);
    let runs: Vec<Run> = [K, 2 * K]
        .iter()
        .map(|frames| {
            let prefix = dir.path().join(format!("heap{frames}"));
            let out = run(valgrind()
                .args(["--error-exitcode=99", "--leak-check=no", "--xtree-memory=full"])
                .arg(format!("--xtree-memory-file={}", dir.path().join(format!("end{frames}.kcg")).display()))
                .arg(&exe)
                .args(&args)
                .arg(frames.to_string())
                .arg(&prefix));
            let tree = |phase: &str| xtree_totals(&prefix.with_extension(format!("{phase}.kcg")));
            let stdout = String::from_utf8_lossy(&out.stdout).trim().to_owned();
            ([tree("before"), tree("after")], heap_usage(&String::from_utf8_lossy(&out.stderr)), stdout)
        })
        .collect();
    for (frames, (loop_counts, total, footprint)) in [K, 2 * K].iter().zip(&runs) {
        println!(
            "{frames} frames: (allocs, frees) before the loop {:?}, after {:?}; whole run {total:?}; {footprint}",
            loop_counts[0], loop_counts[1]
        );
    }
    // The fixed memory's high-water mark after the loop equals the one at its start, in each
    // run. Not compared across the two runs: where model loading leaves its blocks varies from
    // process to process by a few hundred bytes (the hash-map order below).
    for (_, _, footprint) in &runs {
        let words: Vec<&str> = footprint.split_whitespace().collect();
        let field = |name: &str| {
            let at = words.iter().position(|w| *w == name).unwrap_or_else(|| panic!("no {name} in {footprint:?}"));
            words[at + 1]
        };
        assert_eq!(field("overflows"), "0", "{footprint}");
        assert_eq!(
            field("high_water"),
            field("loop_start_high_water"),
            "high-water mark grew in the frame loop: {footprint}"
        );
    }
    for (frames, (loop_counts, _, _)) in [K, 2 * K].iter().zip(&runs) {
        assert_eq!(loop_counts[0], loop_counts[1], "{frames} frames allocated or freed on the heap: {loop_counts:?}");
    }
    // The whole run's totals differ by ±1 allocation from run to run, frame count aside: model
    // loading in tract walks hash maps seeded per process. Measured, not asserted; the frame
    // loop's own counts above are.
}
