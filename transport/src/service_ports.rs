//! The service's end of the transport: the frames subscriber and its listener, the results
//! publisher and its notifier, made with the QoS of [`services`](crate::services), and the
//! bookkeeping that keeps the frame path free of page faults (the result pool mapped in at
//! start-up, each new client's frame pool on its first frame). `dfinenet-service` keeps the
//! loop and the engine; everything iceoryx2 is here (docs/design.md §3, "Over shared memory").
//!
//! Real time: after [`ServicePorts::create`] and [`ServicePorts::warm_up`], waiting, receiving,
//! loaning and publishing make no system allocation of their own beyond what iceoryx2 does per
//! loan (the service runs them inside its fixed-memory scope).

use std::mem::MaybeUninit;
use std::time::Duration;

use dfinenet_abi::{dfn_shm_frame_header, dfn_shm_result_header};
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut_uninit::SampleMutUninit;

use crate::prefault::{map_in_own_pool, populate_mapping_of};
use crate::protocol::{FrameBlock, FrameHeader, ResultHeader};
use crate::services::{node, port_error, Capacity, Ipc, ServiceError, Services, EVENT_SUBSCRIBER_JOINED, FRAME_BUFFER};

/// iceoryx2 refused a wait, receive, loan or send; its own message went to the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("transport: {what} failed (iceoryx2's message is in the log)")]
pub struct PortFailure {
    /// The operation ("receive a frame", ...).
    pub what: &'static str,
}

fn failure<E: core::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> PortFailure {
    move |e| {
        log::error!("{what}: {e:?}");
        PortFailure { what }
    }
}

/// What woke [`ServicePorts::wait_for_frames`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Wake {
    /// A results subscriber announced itself: hand it the history
    /// ([`ServicePorts::welcome_new_subscribers`]) after answering the frames.
    pub subscriber_joined: bool,
    /// SIGINT/SIGTERM interrupted the wait (not a failure: the loop checks for termination).
    pub interrupted: bool,
}

/// A received frame sample, read in place; dropping it hands the sample back.
#[derive(Debug)]
pub struct FrameSample {
    sample: Sample<Ipc, [FrameBlock], FrameHeader>,
}

impl FrameSample {
    /// The header the client wrote (checked by whoever reads the planes).
    pub fn header(&self) -> &dfn_shm_frame_header {
        self.sample.user_header()
    }

    /// The whole payload (RGB and depth planes where the header says).
    pub fn payload(&self) -> &[u8] {
        let blocks = self.sample.payload();
        // SAFETY: FrameBlock is 64 plain bytes without padding (asserted in protocol.rs), so
        // the blocks are exactly `64·len` readable bytes.
        unsafe { core::slice::from_raw_parts(blocks.as_ptr().cast::<u8>(), core::mem::size_of_val(blocks)) }
    }
}

/// A loaned result sample: write the depth, then [`ServicePorts::publish`] it.
pub struct ResultLoan {
    sample: SampleMutUninit<Ipc, [MaybeUninit<f32>], ResultHeader>,
}

impl core::fmt::Debug for ResultLoan {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ResultLoan").finish_non_exhaustive()
    }
}

impl ResultLoan {
    /// The depth payload (model resolution). Every element holds an f32 already: see
    /// [`ServicePorts::publish`] for why no element is ever uninitialised.
    pub fn depth_mut(&mut self) -> &mut [f32] {
        let payload: &mut [MaybeUninit<f32>] = self.sample.payload_mut();
        // SAFETY: the result pool is a new POSIX shared-memory object, which the kernel
        // zero-fills, and this publisher only ever writes whole f32 values into it (this is
        // the only view of it handed out); MaybeUninit<f32> has f32's layout.
        unsafe { &mut *(payload as *mut [MaybeUninit<f32>] as *mut [f32]) }
    }
}

/// The service's ports on the four services of one name. Not `Send` (iceoryx2 ports).
#[derive(Debug)]
pub struct ServicePorts {
    depth_len: usize,
    /// Clients whose frame pools are mapped in (the oldest forgotten beyond 16).
    mapped_clients: heapless::Vec<u64, 16>,
    // Ports before services before node: the drop order iceoryx2 expects.
    frames: Subscriber<Ipc, [FrameBlock], FrameHeader>,
    frames_listener: Listener<Ipc>,
    results: Publisher<Ipc, [f32], ResultHeader>,
    results_notifier: Notifier<Ipc>,
    _services: Services,
    node: Node<Ipc>,
}

impl ServicePorts {
    /// Creates (or, after a crash, reopens) the services of `name` with `capacity`, and this
    /// side's ports; results carry `depth_len` floats. Allocates: start-up only.
    ///
    /// # Errors
    /// [`ServiceError`]: a bad name, no shared memory, or an existing service of another
    /// layout version or too little capacity.
    pub fn create(name: &str, capacity: Capacity, depth_len: usize) -> Result<Self, ServiceError> {
        let node = node("dfinenet-service")?;
        let services = Services::open_or_create(&node, name, capacity)?;
        let frames = services
            .frames
            .subscriber_builder()
            .buffer_size(FRAME_BUFFER)
            .create()
            .map_err(port_error("create frames subscriber", name))?;
        let frames_listener =
            services.frames_event.listener_builder().create().map_err(port_error("create frames listener", name))?;
        let results = services
            .results
            .publisher_builder()
            .initial_max_slice_len(depth_len)
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(1)
            .create()
            .map_err(port_error("create results publisher", name))?;
        let results_notifier =
            services.results_event.notifier_builder().create().map_err(port_error("create results notifier", name))?;
        Ok(Self {
            depth_len,
            mapped_clients: heapless::Vec::new(),
            frames,
            frames_listener,
            results,
            results_notifier,
            _services: services,
            node,
        })
    }

    /// A loan returned unsent: iceoryx2's per-port lazy state exists before the first frame,
    /// and through it the result pool's pages are mapped in now rather than on first use.
    /// Call it once, inside the same allocator scope as the frame path.
    ///
    /// # Errors
    /// [`PortFailure`] when iceoryx2 refuses the loan.
    pub fn warm_up(&self) -> Result<(), PortFailure> {
        let mut loan = self.results.loan_slice_uninit(self.depth_len).map_err(failure("warm-up loan"))?;
        map_in_own_pool("result pool", loan.payload_mut().as_ptr().cast::<u8>());
        Ok(())
    }

    /// Blocks up to `timeout` for a frame event (or a subscriber's announcement).
    ///
    /// # Errors
    /// [`PortFailure`] when the wait itself fails.
    pub fn wait_for_frames(&self, timeout: Duration) -> Result<Wake, PortFailure> {
        let mut wake = Wake::default();
        match self.frames_listener.timed_wait(|e| wake.subscriber_joined |= e.id == EVENT_SUBSCRIBER_JOINED, timeout) {
            Ok(_) => {}
            Err(ListenerWaitError::InterruptSignal) => wake.interrupted = true,
            Err(e) => return Err(failure("wait for a frame")(e)),
        }
        Ok(wake)
    }

    /// The next waiting frame (one per client at most: the latest wins), or `None`. A client
    /// seen for the first time has its frame pool mapped in here (one `/proc/self/maps` read
    /// and an madvise; its later frames find every page mapped).
    ///
    /// # Errors
    /// [`PortFailure`] when the receive fails.
    pub fn receive(&mut self) -> Result<Option<FrameSample>, PortFailure> {
        let Some(sample) = self.frames.receive().map_err(failure("receive a frame"))? else {
            return Ok(None);
        };
        let client_id = sample.user_header().client_id;
        if !self.mapped_clients.contains(&client_id) {
            if self.mapped_clients.is_full() {
                self.mapped_clients.remove(0);
            }
            let _ = self.mapped_clients.push(client_id);
            if let Err(e) = populate_mapping_of(sample.payload().as_ptr().cast::<u8>(), false) {
                log::debug!("frame pool of client {client_id:#x} not pre-faulted: {e}");
            }
        }
        Ok(Some(FrameSample { sample }))
    }

    /// Loans a result sample of `depth_len` floats.
    ///
    /// # Errors
    /// [`PortFailure`] when the pool has no free sample or iceoryx2 refuses.
    pub fn loan_result(&self) -> Result<ResultLoan, PortFailure> {
        let sample = self.results.loan_slice_uninit(self.depth_len).map_err(failure("loan a result"))?;
        Ok(ResultLoan { sample })
    }

    /// Publishes `loan` with `header` and wakes the result subscribers.
    ///
    /// # Errors
    /// [`PortFailure`] when the send or the notification fails.
    pub fn publish(&self, mut loan: ResultLoan, header: &dfn_shm_result_header) -> Result<(), PortFailure> {
        *loan.sample.user_header_mut() = ResultHeader(*header);
        // SAFETY: every element is an initialised f32 (see `ResultLoan::depth_mut`).
        let sample = unsafe { loan.sample.assume_init() };
        sample.send().map_err(failure("send a result"))?;
        self.results_notifier.notify().map_err(failure("notify result subscribers"))?;
        Ok(())
    }

    /// Hands the history (the last result) to subscribers that joined, and wakes them
    /// (iceoryx2 delivers history only when the publisher updates its connections).
    ///
    /// # Errors
    /// [`PortFailure`] when the update or the notification fails.
    pub fn welcome_new_subscribers(&self) -> Result<(), PortFailure> {
        self.results.update_connections().map_err(failure("update result connections"))?;
        self.results_notifier.notify().map_err(failure("notify result subscribers"))?;
        Ok(())
    }

    /// Updates the result connections without waking anyone: on an idle tick, so that
    /// subscribers that did not announce themselves get the history too.
    pub fn update_connections(&self) {
        if let Err(e) = self.results.update_connections() {
            log::debug!("results: update_connections: {e:?}");
        }
    }

    /// Whether SIGTERM or SIGINT arrived (iceoryx2's handler records them; checking is how a
    /// loop honours them — otherwise they are swallowed).
    pub fn termination_requested(&self) -> bool {
        self.node.wait(Duration::ZERO).is_err()
    }

    /// Removes what dead peers (a client killed with -9) left in shared memory. Allocates:
    /// not on the frame path (the service calls it at most once a second).
    pub fn clean_up_dead_peers(&self) {
        let _ = self.node.try_cleanup_dead_nodes();
    }
}
