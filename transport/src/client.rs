//! The client side of `dfinenet-service`: what a camera driver or flight stack links.
//!
//! ```text
//! let mut client = Client::connect(&ClientConfig::new("dfinenet/default", 640, 480, DFN_DEPTH_U16))?;
//! let mut slot = client.loan()?;            // a frame slot in shared memory
//! slot.write_rgb(&rgb); slot.write_depth_u16(&depth);   // or write in place via rgb_ptr()
//! let seq = client.publish(slot, &info)?;   // no copy: the service reads this memory
//! let result = client.wait_result(seq, Duration::from_millis(200))?;
//! result.header().status; result.depth();   // read in place; dropping it releases the sample
//! ```
//!
//! Real-time: `connect` allocates (ports, shared memory); `loan`, `publish`, `wait_result`
//! make no heap allocation of their own (iceoryx2's loan makes one small one, design §8) and
//! never block longer than the timeout given.

use std::mem::MaybeUninit;
use std::time::Duration;

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use iceoryx2::sample_mut_uninit::SampleMutUninit;

use crate::clock::monotonic_us;
use crate::prefault::map_in_own_pool;
use dfinenet_abi::{
    dfn_shm_frame_header, dfn_status, FrameLayout, DFN_DEPTH_F32, DFN_DEPTH_U16, DFN_RGB8, DFN_SHM_PROTOCOL_VERSION,
    DFN_STATUS_FRAME_BUFFER, DFN_STATUS_INTERRUPTED, DFN_STATUS_INVALID_ARGUMENT, DFN_STATUS_SERVICE_GONE,
    DFN_STATUS_SERVICE_UNAVAILABLE, DFN_STATUS_TIMEOUT, DFN_STATUS_TRANSPORT,
};

use crate::protocol::{frame_blocks, FrameBlock, FrameHeader};
use crate::results::{ResultSample, ResultsPort};
use crate::services::{node, port_error, Ipc, ServiceError, Services, EVENT_FRAME_PUBLISHED};

/// What a client publishes and where.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientConfig {
    /// The service name `dfinenet-service` was started with.
    pub service_name: String,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// `DFN_DEPTH_U16` or `DFN_DEPTH_F32`.
    pub depth_format: u32,
}

impl ClientConfig {
    /// A client for `width`×`height` frames with depth in `depth_format`.
    pub fn new(service_name: &str, width: u32, height: u32, depth_format: u32) -> Self {
        Self { service_name: service_name.to_string(), width, height, depth_format }
    }
}

/// Per-frame facts that are not pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameInfo {
    /// Capture time, µs on the camera's monotonic clock; must increase.
    pub timestamp_us: u64,
    /// Intrinsics of this image, pixels: fx, fy, cx, cy.
    pub fx_px: f64,
    /// Focal length y.
    pub fy_px: f64,
    /// Principal point x.
    pub cx_px: f64,
    /// Principal point y.
    pub cy_px: f64,
    /// u16 raw units per metre (`DFN_DEPTH_U16`; ignored for f32 depth).
    pub depth_scale: f32,
}

/// What went wrong on the client side.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The config cannot describe a frame (zero or absurd size, unknown depth format).
    #[error("invalid client config: {0}")]
    InvalidConfig(&'static str),
    /// No `dfinenet-service` of that name is running (or it runs another protocol version),
    /// or it has no room for another client.
    #[error("cannot connect to dfinenet-service: {0}")]
    Connect(#[from] ServiceError),
    /// iceoryx2 refused a loan, a send or a receive.
    #[error("transport: {what}: {detail}")]
    Transport {
        /// The operation.
        what: &'static str,
        /// iceoryx2's error (static text: no allocation on the frame path).
        detail: &'static str,
    },
    /// A buffer handed to a `write_*` call has the wrong length.
    #[error("{plane} has {got} elements, the frame slot holds {want}")]
    WrongLength {
        /// "rgb" or "depth".
        plane: &'static str,
        /// Elements given.
        got: usize,
        /// Elements expected.
        want: usize,
    },
    /// The depth format of a `write_depth_*` call is not the configured one.
    #[error("depth written as {written}, but the client was configured for format {configured}")]
    WrongDepthFormat {
        /// What was written.
        written: &'static str,
        /// `DFN_DEPTH_*` configured.
        configured: u32,
    },
    /// A signal (SIGINT, SIGTERM) interrupted the wait; the result may still come.
    #[error("waiting for the result of frame {seq} was interrupted by a signal")]
    Interrupted {
        /// The frame waited for.
        seq: u64,
    },
    /// No result for the frame arrived within the timeout, and a service still publishes
    /// results: the frame was most likely replaced by a newer one (the latest frame wins), or
    /// the engine is slower than the timeout.
    #[error("no result for frame {seq} within {timeout:?}")]
    Timeout {
        /// The frame waited for.
        seq: u64,
        /// The timeout.
        timeout: Duration,
    },
    /// No result within the timeout, and no service publishes results any more: it stopped or
    /// died. Frames published now go nowhere; the client stays usable and is served again as
    /// soon as a service of the same name runs.
    #[error("no result for frame {seq}: the service stopped or died (no results publisher); it serves this client again once restarted")]
    ServiceGone {
        /// The frame waited for.
        seq: u64,
    },
}

impl ClientError {
    /// The `dfn_status` the C ABI returns for this error.
    pub fn status(&self) -> dfn_status {
        match self {
            Self::InvalidConfig(_) | Self::WrongDepthFormat { .. } => DFN_STATUS_INVALID_ARGUMENT,
            Self::Connect(_) => DFN_STATUS_SERVICE_UNAVAILABLE,
            Self::Transport { .. } => DFN_STATUS_TRANSPORT,
            Self::WrongLength { .. } => DFN_STATUS_FRAME_BUFFER,
            Self::Timeout { .. } => DFN_STATUS_TIMEOUT,
            Self::ServiceGone { .. } => DFN_STATUS_SERVICE_GONE,
            Self::Interrupted { .. } => DFN_STATUS_INTERRUPTED,
        }
    }
}

/// A timeout becomes [`ClientError::ServiceGone`] when no service publishes results any more.
pub(crate) fn gone_or(e: ClientError, services: &Services) -> ClientError {
    match e {
        ClientError::Timeout { seq, .. } if !services.results_publisher_alive() => ClientError::ServiceGone { seq },
        e => e,
    }
}

pub(crate) fn transport<E: core::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> ClientError {
    move |e| {
        log::warn!("dfinenet client: {what} failed: {e:?}");
        ClientError::Transport { what, detail: "iceoryx2 refused it (its message is in the log)" }
    }
}

/// Unique enough across the processes of one machine: process id and a per-process counter.
fn new_client_id() -> u64 {
    use std::sync::atomic::{AtomicU32, Ordering};
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    (u64::from(std::process::id()) << 32) | u64::from(n ^ (monotonic_us() as u32 & 0xffff_0000))
}

/// A connection to `dfinenet-service`. Not `Send` (iceoryx2 ports stay on their thread).
#[derive(Debug)]
pub struct Client {
    config: ClientConfig,
    layout: FrameLayout,
    client_id: u64,
    next_seq: u64,
    // Field order = drop order: ports before the services and the node.
    frames: Publisher<Ipc, [FrameBlock], FrameHeader>,
    frames_notifier: Notifier<Ipc>,
    results: ResultsPort,
    services: Services,
    _node: Node<Ipc>,
}

/// A frame slot loaned from shared memory: write RGB and depth into it, then
/// [`Client::publish`] it. Dropping it unpublished returns it to the pool.
pub struct FrameSlot {
    sample: SampleMutUninit<Ipc, [MaybeUninit<FrameBlock>], FrameHeader>,
    layout: FrameLayout,
}

impl core::fmt::Debug for FrameSlot {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FrameSlot").field("layout", &self.layout).finish_non_exhaustive()
    }
}

impl FrameSlot {
    /// Where the frame's planes sit in the slot.
    pub fn layout(&self) -> FrameLayout {
        self.layout
    }

    /// The whole payload as raw memory: RGB rows at `layout().rgb_offset_bytes`, depth rows at
    /// `layout().depth_offset_bytes` — for a camera or DMA engine that writes in place.
    pub fn payload_mut(&mut self) -> &mut [MaybeUninit<u8>] {
        let blocks = self.sample.payload_mut();
        // SAFETY: FrameBlock is 64 plain bytes without padding (asserted in protocol.rs), so
        // the blocks are exactly `64·len` bytes of memory loaned to this slot alone.
        unsafe {
            core::slice::from_raw_parts_mut(
                blocks.as_mut_ptr().cast::<MaybeUninit<u8>>(),
                core::mem::size_of_val(blocks),
            )
        }
    }

    /// Copies packed RGB8 rows (`3·width·height` bytes) into the slot.
    ///
    /// # Errors
    /// [`ClientError::WrongLength`].
    pub fn write_rgb(&mut self, rgb: &[u8]) -> Result<(), ClientError> {
        let l = self.layout;
        self.copy_plane("rgb", l.rgb_offset_bytes, l.rgb_stride_bytes * l.height as usize, rgb, 1)
    }

    /// Copies packed u16 depth (`width·height` samples) into the slot.
    ///
    /// # Errors
    /// [`ClientError::WrongLength`], [`ClientError::WrongDepthFormat`].
    pub fn write_depth_u16(&mut self, depth: &[u16]) -> Result<(), ClientError> {
        self.check_depth_format(DFN_DEPTH_U16, "u16")?;
        // SAFETY: a u16 slice viewed as its bytes (u8 has no alignment or validity demands).
        let bytes = unsafe { core::slice::from_raw_parts(depth.as_ptr().cast::<u8>(), 2 * depth.len()) };
        self.copy_depth(bytes)
    }

    /// Copies packed f32 depth in metres (`width·height` samples) into the slot.
    ///
    /// # Errors
    /// [`ClientError::WrongLength`], [`ClientError::WrongDepthFormat`].
    pub fn write_depth_f32(&mut self, depth: &[f32]) -> Result<(), ClientError> {
        self.check_depth_format(DFN_DEPTH_F32, "f32")?;
        // SAFETY: an f32 slice viewed as its bytes.
        let bytes = unsafe { core::slice::from_raw_parts(depth.as_ptr().cast::<u8>(), 4 * depth.len()) };
        self.copy_depth(bytes)
    }

    fn check_depth_format(&self, format: u32, written: &'static str) -> Result<(), ClientError> {
        if self.layout.depth_format == format {
            Ok(())
        } else {
            Err(ClientError::WrongDepthFormat { written, configured: self.layout.depth_format })
        }
    }

    fn copy_depth(&mut self, bytes: &[u8]) -> Result<(), ClientError> {
        let l = self.layout;
        let want = l.depth_sample_bytes * l.depth_stride_px * l.height as usize;
        self.copy_plane("depth", l.depth_offset_bytes, want, bytes, l.depth_sample_bytes)
    }

    fn copy_plane(
        &mut self,
        plane: &'static str,
        offset: usize,
        want_bytes: usize,
        src: &[u8],
        sample_bytes: usize,
    ) -> Result<(), ClientError> {
        let wrong = ClientError::WrongLength { plane, got: src.len() / sample_bytes, want: want_bytes / sample_bytes };
        if src.len() != want_bytes {
            return Err(wrong);
        }
        let dst = self.payload_mut().get_mut(offset..offset + want_bytes).ok_or(wrong)?;
        // SAFETY: `dst` and `src` have the same length (checked) and cannot overlap (`dst`
        // is shared memory loaned to us alone); MaybeUninit<u8> has u8's layout.
        unsafe { core::ptr::copy_nonoverlapping(src.as_ptr(), dst.as_mut_ptr().cast::<u8>(), want_bytes) };
        Ok(())
    }
}

impl Client {
    /// Opens the services of a running `dfinenet-service` and creates this client's ports:
    /// a frames publisher whose pool holds frames of exactly this config's size, and a
    /// results subscriber.
    ///
    /// # Errors
    /// [`ClientError::InvalidConfig`]; [`ClientError::Connect`] when no service of that name
    /// runs, or it has no room for another client. Retrying later is safe.
    pub fn connect(config: &ClientConfig) -> Result<Self, ClientError> {
        let layout =
            FrameLayout::packed(config.width, config.height, config.depth_format).ok_or(ClientError::InvalidConfig(
                "width and height must be 1..=16384, depth_format DFN_DEPTH_U16 or DFN_DEPTH_F32",
            ))?;
        let name = config.service_name.as_str();
        let node = node("dfinenet-client")?;
        let services = Services::open(&node, name)?;
        let frames = services
            .frames
            .publisher_builder()
            .initial_max_slice_len(frame_blocks(layout.payload_bytes))
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(1)
            .create()
            .map_err(port_error("create frames publisher", name))?;
        let frames_notifier =
            services.frames_event.notifier_builder().create().map_err(port_error("create frames notifier", name))?;
        let results = ResultsPort::new(&services, name)?;
        // Map the whole frame pool in now, so that the camera's first frames do not fault.
        match frames.loan_slice_uninit(frame_blocks(layout.payload_bytes)) {
            Ok(mut slot) => map_in_own_pool("frame pool", slot.payload_mut().as_ptr().cast::<u8>()),
            Err(e) => log::warn!("frame pool not pre-faulted (loan failed: {e:?})"),
        }
        Ok(Self {
            config: config.clone(),
            layout,
            client_id: new_client_id(),
            next_seq: 1,
            frames,
            frames_notifier,
            results,
            services,
            _node: node,
        })
    }

    /// The config this client was connected with.
    pub fn config(&self) -> &ClientConfig {
        &self.config
    }

    /// Where the planes of this client's frames sit in a slot.
    pub fn layout(&self) -> FrameLayout {
        self.layout
    }

    /// This client's id, carried by its frames and their results.
    pub fn id(&self) -> u64 {
        self.client_id
    }

    /// Loans a frame slot from this client's shared-memory pool (one at a time).
    ///
    /// # Errors
    /// [`ClientError::Transport`] when a slot is already loaned or the pool is exhausted.
    pub fn loan(&mut self) -> Result<FrameSlot, ClientError> {
        let sample = self
            .frames
            .loan_slice_uninit(frame_blocks(self.layout.payload_bytes))
            .map_err(transport("loan a frame slot"))?;
        Ok(FrameSlot { sample, layout: self.layout })
    }

    /// Publishes a slot and wakes the service; returns the frame's sequence number, which its
    /// result carries back.
    ///
    /// # Errors
    /// [`ClientError::Transport`] when iceoryx2 cannot deliver it.
    pub fn publish(&mut self, slot: FrameSlot, info: &FrameInfo) -> Result<u64, ClientError> {
        self.publish_edited(slot, info, |_| {})
    }

    /// [`Client::publish`] with a last look at the header before it goes out — for producers
    /// with their own layout inside the slot, and for tests that send malformed frames.
    ///
    /// # Errors
    /// As [`Client::publish`].
    pub fn publish_edited(
        &mut self,
        slot: FrameSlot,
        info: &FrameInfo,
        edit: impl FnOnce(&mut dfn_shm_frame_header),
    ) -> Result<u64, ClientError> {
        let FrameSlot { mut sample, layout: l } = slot;
        let seq = self.next_seq;
        self.next_seq += 1;
        let header: &mut dfn_shm_frame_header = sample.user_header_mut();
        *header = dfn_shm_frame_header {
            protocol_version: DFN_SHM_PROTOCOL_VERSION,
            rgb_format: DFN_RGB8,
            client_id: self.client_id,
            seq,
            timestamp_us: info.timestamp_us,
            published_us: 0,
            width: l.width,
            height: l.height,
            rgb_offset_bytes: l.rgb_offset_bytes as u64,
            rgb_stride_bytes: l.rgb_stride_bytes as u64,
            depth_offset_bytes: l.depth_offset_bytes as u64,
            depth_stride_px: l.depth_stride_px as u64,
            depth_format: l.depth_format,
            depth_scale: info.depth_scale,
            fx_px: info.fx_px,
            fy_px: info.fy_px,
            cx_px: info.cx_px,
            cy_px: info.cy_px,
            payload_len_bytes: l.payload_bytes as u64,
        };
        edit(header);
        header.published_us = monotonic_us();
        // SAFETY: the frame pool is a new POSIX shared-memory object, which the kernel
        // zero-fills, so each byte of a slot holds zero or an earlier frame's data —
        // initialised memory; planes the caller did not write are sent as they were.
        let sample = unsafe { sample.assume_init() };
        sample.send().map_err(transport("send a frame"))?;
        self.frames_notifier
            .notify_with_custom_event_id(EVENT_FRAME_PUBLISHED)
            .map_err(transport("notify the service"))?;
        Ok(seq)
    }

    /// Waits up to `timeout` for the result of frame `seq`; results of other frames and other
    /// clients are skipped. The result stays in shared memory until the [`ResultSample`] drops.
    ///
    /// # Errors
    /// [`ClientError::Timeout`] (the frame was superseded by a newer one);
    /// [`ClientError::ServiceGone`] (no service runs: it stopped or died; telling the two apart
    /// after a timeout cleans up dead nodes first, which can add up to 0.1 s where another
    /// process is cleaning one too);
    /// [`ClientError::Interrupted`]; [`ClientError::Transport`].
    pub fn wait_result(&mut self, seq: u64, timeout: Duration) -> Result<ResultSample, ClientError> {
        let me = self.client_id;
        let got = self.results.wait_for(|h| h.client_id == me && h.frame_seq == seq, timeout, seq);
        got.map_err(|e| gone_or(e, &self.services))
    }
}
