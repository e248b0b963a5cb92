//! Frame validation through the Rust engine: `Engine::process` on the fixture graphs with a
//! frame whose geometry (size, strides, lengths, depth format and scale, intrinsics,
//! timestamps) and samples come from the fuzz input. Buffers are as long as their slices;
//! only the geometry lies. Any panic, an accepted frame with a non-finite pose or depth, or a
//! refused frame that changed the engine's state is a finding.
#![no_main]

use std::cell::RefCell;

use dfinenet_fuzz::{fixture_engine, run_frames, FrameSpec};
use dfinenet_runtime::Engine;
use libfuzzer_sys::fuzz_target;

thread_local! {
    // Made once: loading the graphs and starting the workers is not what is fuzzed here.
    static ENGINE: RefCell<Engine> = RefCell::new(fixture_engine());
}

fuzz_target!(|data: &[u8]| {
    let spec = FrameSpec::decode(data);
    ENGINE.with(|e| run_frames(&mut e.borrow_mut(), &spec));
});
