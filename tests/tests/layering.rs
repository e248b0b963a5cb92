//! The crate layering of docs/design.md §2, checked on the dependency graph cargo resolves:
//! the abi depends on nothing, the service does not link the C ABI (dev-dependencies
//! included), no engine (tract) reaches the transport, and the service's own code has no
//! iceoryx2 in it (that is `transport::ServicePorts`).

use std::collections::BTreeSet;
use std::process::Command;

use dfinenet_test_support::c_build::{run, workspace};

/// Every package in the dependency tree of `package` (normal, build and dev edges).
fn dependencies(package: &str) -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = run(Command::new(cargo).current_dir(workspace()).args([
        "tree",
        "--locked",
        "-p",
        package,
        "-e",
        "normal,build,dev",
        "--prefix",
        "none",
        "--format",
        "{p}",
    ]));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|name| *name != package)
        .map(str::to_owned)
        .collect()
}

#[test]
fn the_abi_depends_on_nothing() {
    assert_eq!(dependencies("dfinenet-abi"), BTreeSet::new());
}

#[test]
fn the_service_does_not_link_the_c_abi() {
    let deps = dependencies("dfinenet-service");
    assert!(!deps.contains("dfinenet-ffi"), "dfinenet-service depends on dfinenet-ffi: {deps:?}");
    assert!(deps.contains("dfinenet-abi") && deps.contains("dfinenet-transport"));
}

#[test]
fn the_transport_has_no_engine() {
    let deps = dependencies("dfinenet-transport");
    let engine: Vec<_> = deps.iter().filter(|d| d.starts_with("tract") || *d == "dfinenet-runtime").collect();
    assert!(engine.is_empty(), "dfinenet-transport pulls in {engine:?}");
}

#[test]
fn the_service_code_has_no_iceoryx2() {
    let dir = workspace().join("service/src");
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        for (n, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            assert!(!code.contains("iceoryx2::"), "{}:{}: {line}", path.display(), n + 1);
        }
    }
}
