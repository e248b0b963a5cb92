//! The installed C library as a C/C++ build system consumes it: `scripts/install-c.sh` into a
//! temporary prefix (the profile of this test, so nothing is rebuilt), then
//! `examples/c-consumer` built from that prefix with CMake (shared, and static) and with
//! pkg-config (`--static`), each run on the fixture models; the shared library carries its
//! versioned soname, and no linked program has an executable stack.

use std::path::Path;
use std::process::Command;

use dfinenet_test_support::c_build::{assert_stack_not_executable, run, workspace};
use dfinenet_test_support::model;

fn install(prefix: &Path) {
    let profile = if cfg!(debug_assertions) { "dev" } else { "release" };
    run(Command::new("bash")
        .arg(workspace().join("scripts/install-c.sh"))
        .args(["--profile", profile, "--prefix"])
        .arg(prefix));
}

/// Runs the consumer on the fixture graphs; it prints one line per frame.
fn run_consumer(exe: &Path, library_path: Option<&Path>) -> String {
    let mut cmd = Command::new(exe);
    cmd.arg(model("depth.onnx")).arg(model("pose.onnx"));
    if let Some(dir) = library_path {
        cmd.env("LD_LIBRARY_PATH", dir);
    }
    let out = String::from_utf8(run(&mut cmd).stdout).unwrap();
    assert!(out.contains("frame 0: depth") && out.contains("frame 1: depth"), "{out}");
    assert_stack_not_executable(exe);
    out
}

#[test]
fn installed_library_builds_with_cmake_and_pkg_config() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = dir.path().join("prefix");
    install(&prefix);
    for file in [
        "include/dfinenet.h",
        "lib/libdfinenet.a",
        "lib/libdfinenet.so",
        "lib/libdfinenet.so.0.1",
        "lib/libdfinenet.so.0.1.0",
        "lib/pkgconfig/dfinenet.pc",
        "lib/cmake/dfinenet/dfinenetConfig.cmake",
        "lib/cmake/dfinenet/dfinenetConfigVersion.cmake",
    ] {
        assert!(prefix.join(file).exists(), "{file} not installed");
    }
    let dynamic = run(Command::new("readelf").arg("-d").arg(prefix.join("lib/libdfinenet.so.0.1.0")));
    let dynamic = String::from_utf8_lossy(&dynamic.stdout);
    assert!(dynamic.contains("Library soname: [libdfinenet.so.0.1]"), "{dynamic}");

    let source = workspace().join("examples/c-consumer");
    for (build, static_link) in [("cmake-shared", false), ("cmake-static", true)] {
        let build_dir = dir.path().join(build);
        run(Command::new("cmake")
            .arg("-S")
            .arg(&source)
            .arg("-B")
            .arg(&build_dir)
            .arg(format!("-DCMAKE_PREFIX_PATH={}", prefix.display()))
            .arg(format!("-DDFINENET_STATIC={}", if static_link { "ON" } else { "OFF" })));
        run(Command::new("cmake").arg("--build").arg(&build_dir));
        // CMake records the library's directory as the program's run path: no LD_LIBRARY_PATH.
        let out = run_consumer(&build_dir.join("dfinenet_consumer"), None);
        eprintln!("{build}:\n{out}");
    }

    let pkg_config = |args: &[&str]| {
        let out = run(Command::new("pkg-config").args(args).env("PKG_CONFIG_PATH", prefix.join("lib/pkgconfig")));
        String::from_utf8(out.stdout).unwrap().split_whitespace().map(str::to_owned).collect::<Vec<_>>()
    };
    // The archive, not the shared library beside it: `-Bstatic` around pkg-config's -ldfinenet.
    let static_libs: Vec<String> = pkg_config(&["--static", "--libs", "dfinenet"])
        .into_iter()
        .flat_map(|a| {
            if a == "-ldfinenet" {
                vec!["-Wl,-Bstatic".to_owned(), a, "-Wl,-Bdynamic".to_owned()]
            } else {
                vec![a]
            }
        })
        .collect();
    let pkg_config_build = |name: &str, libs: &[String]| {
        let exe = dir.path().join(name);
        run(Command::new("cc")
            .args(["-std=c11", "-Wall", "-Wextra", "-Wpedantic", "-Werror"])
            .args(pkg_config(&["--cflags", "dfinenet"]))
            .arg(source.join("consumer.c"))
            .arg("-o")
            .arg(&exe)
            .args(libs)
            .arg("-lm"));
        exe
    };
    let out = run_consumer(&pkg_config_build("pkg-config-static", &static_libs), None);
    eprintln!("pkg-config --static:\n{out}");
    let shared = pkg_config_build("pkg-config-shared", &pkg_config(&["--libs", "dfinenet"]));
    let out = run_consumer(&shared, Some(&prefix.join("lib")));
    eprintln!("pkg-config (shared):\n{out}");
}
