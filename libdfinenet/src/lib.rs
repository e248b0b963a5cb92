//! # libdfinenet — the C library of DFineNet-RT
//!
//! `libdfinenet.a` and `libdfinenet.so` for C and C++ programs (`include/dfinenet.h`): the
//! `dfn_*` functions of `dfinenet-ffi`, plus the fixed-memory global allocator, so that after
//! `dfn_engine_new` the frame path makes no call into the system allocator (design §8).
//! Allocations by the C program itself are untouched: only this library's Rust code uses it.
#![deny(missing_docs)]

pub use dfinenet_ffi::*;

#[global_allocator]
static FIXED_MEMORY: dfinenet_runtime::memory::FixedMemory = dfinenet_runtime::memory::FixedMemory::system();
