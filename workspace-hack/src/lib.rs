//! No code: this package exists for its Cargo.toml, which `cargo hakari` generates so that
//! every workspace member sees the same dependency features — `cargo build -p <member>` then
//! reuses what `cargo build --workspace` built, tract included (docs/dependencies.md).
