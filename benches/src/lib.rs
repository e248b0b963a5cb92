//! Measurement helpers shared by the bench binaries. (The allocation counter lives in
//! `dfinenet_runtime::memory`, shared with the fixed-memory proofs.)

pub mod machine;
pub mod recorded;
