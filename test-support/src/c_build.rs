//! Building and running real C programs against libdfinenet.a, shared by the C-surface
//! tests (tests/tests/c_api.rs) and the C client test of dfinenet-service.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// Runs `cmd`, panicking with its output when it fails.
pub fn run(cmd: &mut Command) -> std::process::Output {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}):\n{}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// libdfinenet.a and its link line, built once for all tests of this binary.
pub fn static_library() -> (PathBuf, Vec<String>) {
    static LIB: std::sync::OnceLock<(PathBuf, Vec<String>)> = std::sync::OnceLock::new();
    LIB.get_or_init(build_static_library).clone()
}

/// Builds libdfinenet.a (same profile as this test) and returns it with the native libraries
/// a static Rust library needs, as rustc reports them. Only `libdfinenet` is built; cargo
/// resolves its dependencies' features on their own, so where they differ from the
/// workspace's, its dependencies are compiled once more in a fresh target directory.
fn build_static_library() -> (PathBuf, Vec<String>) {
    let target = std::env::var_os("CARGO_TARGET_DIR").map(PathBuf::from).unwrap_or_else(|| workspace().join("target"));
    let release = !cfg!(debug_assertions);
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut build = Command::new(cargo);
    build
        .current_dir(workspace())
        .args(["build", "--locked", "-q", "-p", "libdfinenet", "--lib"])
        .env("CARGO_TARGET_DIR", &target);
    if release {
        build.arg("--release");
    }
    run(&mut build);
    let lib = target.join(if release { "release" } else { "debug" }).join("libdfinenet.a");
    assert!(lib.exists(), "{} not built", lib.display());
    // The native libraries of a Rust staticlib come from std and are the same for every
    // staticlib on a target; ask rustc for them on an empty one.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("empty.rs"), "").unwrap();
    let out = run(Command::new("rustc").current_dir(dir.path()).args([
        "--crate-type",
        "staticlib",
        "--print",
        "native-static-libs",
        "empty.rs",
    ]));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let line = stderr
        .lines()
        .find_map(|l| l.split("native-static-libs:").nth(1))
        .expect("rustc printed no native-static-libs");
    (lib, line.split_whitespace().map(str::to_owned).collect())
}

/// Warnings that fail a C build.
pub const WARNINGS: [&str; 4] = ["-Wall", "-Wextra", "-Wpedantic", "-Werror"];

/// Compiles `sources` (under tests/c/) with `compiler` (gcc or g++) at `std` with every warning
/// an error, linked against `lib` (from [`static_library`]), into `out`.
pub fn compile(compiler: &str, std: &str, sources: &[&str], extra: &[&str], out: &Path, lib: &(PathBuf, Vec<String>)) {
    let mut cmd = Command::new(compiler);
    cmd.arg(format!("-std={std}")).args(WARNINGS).arg("-I").arg(workspace().join("include"));
    if compiler == "g++" {
        cmd.args(["-x", "c++"]);
    }
    for s in sources {
        cmd.arg(workspace().join("tests/c").join(s));
    }
    if compiler == "g++" {
        cmd.args(["-x", "none"]);
    }
    cmd.args(extra).arg(&lib.0).args(&lib.1).arg("-o").arg(out);
    run(&mut cmd);
    assert_stack_not_executable(out);
}

/// Fails unless `program`'s `GNU_STACK` program header is read-write without execute: a
/// static library with an object lacking `.note.GNU-stack` silently makes the whole
/// program's stack executable (the workspace's `.cargo/config.toml` has the assembler mark
/// tract's assembly objects).
pub fn assert_stack_not_executable(program: &Path) {
    let out = run(Command::new("readelf").args(["--program-headers", "--wide"]).arg(program));
    let headers = String::from_utf8_lossy(&out.stdout);
    let stack = headers
        .lines()
        .find(|l| l.trim_start().starts_with("GNU_STACK"))
        .unwrap_or_else(|| panic!("{}: no GNU_STACK header (executable stack by default)", program.display()));
    // the flags column: "RW " or "RWE", just before the alignment
    let flags: Vec<&str> = stack.split_whitespace().collect();
    let flag_field = flags.get(flags.len().saturating_sub(2)).copied().unwrap_or("");
    assert!(!flag_field.contains('E'), "{}: executable stack: {stack}", program.display());
}
