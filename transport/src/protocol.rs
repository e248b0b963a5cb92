//! The two sample headers as iceoryx2 sends them. Their layout and meaning are defined once in
//! `dfinenet_abi::shm` (and in include/dfinenet.h), re-exported here; here they are wrapped so
//! that iceoryx2 can carry them, under type names that tie both ends to the same layout version.

use core::ops::{Deref, DerefMut};

use iceoryx2::prelude::ZeroCopySend;

// The shared-memory vocabulary, so that a Rust client needs this crate only.
pub use dfinenet_abi::shm::*;
pub use dfinenet_abi::{dfn_frame_result, DFN_DEPTH_F32, DFN_DEPTH_U16, DFN_RGB8, DFN_SHM_PROTOCOL_VERSION};

/// One 64-byte unit of a frame payload. The payload is a slice of these rather than of bytes
/// so that it is aligned to `DFN_SHM_PAYLOAD_ALIGNMENT` without padding: iceoryx2 pads every
/// slice element to the payload's alignment, so a `[u8]` payload aligned to 64 would take 64
/// bytes of shared memory per byte of frame.
#[repr(C, align(64))]
#[derive(Debug, Clone, Copy)]
pub struct FrameBlock(pub [u8; DFN_SHM_PAYLOAD_ALIGNMENT]);

const _: () = assert!(core::mem::size_of::<FrameBlock>() == DFN_SHM_PAYLOAD_ALIGNMENT);
const _: () = assert!(core::mem::align_of::<FrameBlock>() == DFN_SHM_PAYLOAD_ALIGNMENT);

/// iceoryx2 type name of a frame payload's element.
pub const FRAME_BLOCK_TYPE_NAME: &str = "dfinenet::shm::FrameBlock64";

// SAFETY: plain bytes, `#[repr(C)]`, no pointers or handles.
unsafe impl ZeroCopySend for FrameBlock {
    unsafe fn type_name() -> &'static str {
        FRAME_BLOCK_TYPE_NAME
    }
}

/// Blocks that hold `bytes` bytes of payload.
pub fn frame_blocks(bytes: usize) -> usize {
    bytes.div_ceil(DFN_SHM_PAYLOAD_ALIGNMENT)
}

/// A frame sample's header on the wire: [`dfn_shm_frame_header`] with its iceoryx2 type name.
#[repr(transparent)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameHeader(pub dfn_shm_frame_header);

/// A result sample's header on the wire: [`dfn_shm_result_header`] with its iceoryx2 type name.
#[repr(transparent)]
#[derive(Debug, Clone, Copy, Default)]
pub struct ResultHeader(pub dfn_shm_result_header);

/// iceoryx2 type name of the frame header: a service refuses clients whose layout version
/// differs (bumped with the layout, like `DFN_SHM_PROTOCOL_VERSION`).
pub const FRAME_HEADER_TYPE_NAME: &str = "dfinenet::shm::FrameHeader.v1";
/// iceoryx2 type name of the result header.
pub const RESULT_HEADER_TYPE_NAME: &str = "dfinenet::shm::ResultHeader.v2";

// SAFETY: `#[repr(transparent)]` over a `#[repr(C)]` struct of integers, floats and arrays of
// them: no pointers, references or handles, the same layout in every process and language
// (asserted in dfinenet-abi and in the C tests).
unsafe impl ZeroCopySend for FrameHeader {
    unsafe fn type_name() -> &'static str {
        FRAME_HEADER_TYPE_NAME
    }
}

// SAFETY: as for `FrameHeader`.
unsafe impl ZeroCopySend for ResultHeader {
    unsafe fn type_name() -> &'static str {
        RESULT_HEADER_TYPE_NAME
    }
}

impl Deref for FrameHeader {
    type Target = dfn_shm_frame_header;
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl DerefMut for FrameHeader {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.0
    }
}

impl Deref for ResultHeader {
    type Target = dfn_shm_result_header;
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl DerefMut for ResultHeader {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.0
    }
}
