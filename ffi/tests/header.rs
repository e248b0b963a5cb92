//! include/dfinenet.h is what cbindgen makes of ffi/src today: regenerate and compare.
//! `DFN_BLESS=1 cargo test --workspace --locked --test header` rewrites it.

use std::path::Path;

#[test]
fn header_is_up_to_date() {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let header = crate_dir.join("../include/dfinenet.h");
    let config = cbindgen::Config::from_file(crate_dir.join("cbindgen.toml")).unwrap();
    let mut generated = Vec::new();
    cbindgen::Builder::new().with_crate(crate_dir).with_config(config).generate().unwrap().write(&mut generated);
    if std::env::var_os("DFN_BLESS").is_some() {
        std::fs::write(&header, &generated).unwrap();
    }
    let committed = std::fs::read(&header).unwrap_or_default();
    assert!(
        committed == generated,
        "include/dfinenet.h is stale: regenerate with DFN_BLESS=1 cargo test --workspace --locked --test header"
    );
}
