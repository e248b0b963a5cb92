//! The results side, shared by the [`Client`](crate::Client) (waits for the result of its own
//! frame) and the [`Observer`] (a planner, a logger, a recorder: every result, no frames of its
//! own). A late joiner gets the last result at once (the results service keeps a history of 1).

use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;

use crate::client::{gone_or, transport, ClientError};
use crate::clock::monotonic_us;
use dfinenet_abi::dfn_shm_result_header;

use crate::protocol::ResultHeader;
use crate::services::{node, port_error, Ipc, Services, EVENT_SUBSCRIBER_JOINED, RESULT_BUFFER};

/// A results subscriber and the listener that wakes it.
#[derive(Debug)]
pub(crate) struct ResultsPort {
    subscriber: Subscriber<Ipc, [f32], ResultHeader>,
    listener: Listener<Ipc>,
}

impl ResultsPort {
    pub(crate) fn new(services: &Services, name: &str) -> Result<Self, ClientError> {
        let subscriber = services
            .results
            .subscriber_builder()
            .buffer_size(RESULT_BUFFER)
            .create()
            .map_err(port_error("create results subscriber", name))?;
        let listener =
            services.results_event.listener_builder().create().map_err(port_error("create results listener", name))?;
        Ok(Self { subscriber, listener })
    }

    /// The first result for which `wanted` holds, skipping the others, within `timeout`.
    /// `seq` names what is waited for in the errors. No allocation, no spinning.
    pub(crate) fn wait_for(
        &mut self,
        wanted: impl Fn(&dfn_shm_result_header) -> bool,
        timeout: Duration,
        seq: u64,
    ) -> Result<ResultSample, ClientError> {
        let deadline = monotonic_us().saturating_add(u64::try_from(timeout.as_micros()).unwrap_or(u64::MAX));
        loop {
            while let Some(sample) = self.subscriber.receive().map_err(transport("receive a result"))? {
                if wanted(sample.user_header()) {
                    return Ok(ResultSample { sample });
                }
            }
            let now = monotonic_us();
            if now >= deadline {
                return Err(ClientError::Timeout { seq, timeout });
            }
            match self.listener.timed_wait(|_| {}, Duration::from_micros(deadline - now)) {
                Ok(_) => {}
                Err(ListenerWaitError::InterruptSignal) => return Err(ClientError::Interrupted { seq }),
                Err(e) => return Err(transport("wait for a result")(e)),
            }
        }
    }
}

/// Every result of a `dfinenet-service`, for processes that consume depth and pose without
/// publishing frames. Not `Send` (iceoryx2 ports stay on their thread).
#[derive(Debug)]
pub struct Observer {
    // Field order = drop order: ports before the services and the node.
    results: ResultsPort,
    services: Services,
    _node: Node<Ipc>,
}

impl Observer {
    /// Opens the services of a running `dfinenet-service` and subscribes to its results.
    ///
    /// # Errors
    /// [`ClientError::Connect`] when no service of that name runs or it has no room for
    /// another subscriber.
    pub fn connect(service_name: &str) -> Result<Self, ClientError> {
        let node = node("dfinenet-observer")?;
        let services = Services::open(&node, service_name)?;
        let results = ResultsPort::new(&services, service_name)?;
        // Ask for the last result now rather than with the next frame.
        let notifier = services
            .frames_event
            .notifier_builder()
            .create()
            .map_err(port_error("create frames notifier", service_name))?;
        if let Err(e) = notifier.notify_with_custom_event_id(EVENT_SUBSCRIBER_JOINED) {
            log::warn!("dfinenet observer: could not announce itself ({e:?}); history comes with the next frame");
        }
        Ok(Self { results, services, _node: node })
    }

    /// The next result of any client (right after connecting: the last one published, if any),
    /// within `timeout`.
    ///
    /// # Errors
    /// [`ClientError::Timeout`] (`seq` 0 in it), [`ClientError::ServiceGone`] (no service
    /// runs), [`ClientError::Interrupted`], [`ClientError::Transport`].
    pub fn wait_next(&mut self, timeout: Duration) -> Result<ResultSample, ClientError> {
        let got = self.results.wait_for(|_| true, timeout, 0);
        got.map_err(|e| gone_or(e, &self.services))
    }
}

/// A result in shared memory, read in place; dropping it hands the sample back.
#[derive(Debug)]
pub struct ResultSample {
    sample: Sample<Ipc, [f32], ResultHeader>,
}

impl ResultSample {
    /// Status, poses, timings, clocks (see [`dfn_shm_result_header`]).
    pub fn header(&self) -> &dfn_shm_result_header {
        self.sample.user_header()
    }

    /// Depth in metres at model resolution, row-major (zeros when the status is an error).
    pub fn depth(&self) -> &[f32] {
        self.sample.payload()
    }

    /// The service's reason when the status is an error ("" otherwise).
    pub fn error(&self) -> &str {
        dfinenet_abi::error_text(&self.header().error)
    }

    /// µs from the frame's publish to now: the end-to-end latency as the client sees it.
    pub fn end_to_end_us(&self) -> u64 {
        monotonic_us().saturating_sub(self.header().frame_published_us)
    }
}
