//! Empty: cargo considers the build dependencies of workspace-hack/Cargo.toml only when the
//! package has a build script.
fn main() {}
