//! Gives `libdfinenet.so` a versioned soname, so that programs linked against it record
//! `libdfinenet.so.<major>.<minor>` (0.x: a minor release may break the ABI, as cargo-c
//! names it too) and a later incompatible library can be installed beside it.
//! `scripts/install-c.sh` installs the file under that name with the usual symlinks.

fn main() {
    let major = std::env::var("CARGO_PKG_VERSION_MAJOR").unwrap_or_default();
    let minor = std::env::var("CARGO_PKG_VERSION_MINOR").unwrap_or_default();
    let soname = if major == "0" { format!("libdfinenet.so.0.{minor}") } else { format!("libdfinenet.so.{major}") };
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,{soname}");
    }
    println!("cargo:rerun-if-changed=build.rs");
}
