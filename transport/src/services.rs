//! The four iceoryx2 services behind one DFineNet service name, and the QoS they are opened
//! with. `dfinenet-service` creates them (open-or-create, so a restarted service rejoins
//! clients that still hold them); clients only open them and so inherit the service's QoS.
//!
//! - `<name>/frames` publish-subscribe, `[FrameBlock]` (64-byte units) + `dfn_shm_frame_header`: safe overflow and a
//!   subscriber buffer of 1 — the latest frame wins and a camera never blocks on a slow engine.
//! - `<name>/results` publish-subscribe, `[f32]` + `dfn_shm_result_header`: safe overflow,
//!   history 1 for late joiners, fan-out to several subscribers (client, planner, recorder).
//! - An event service of the same name beside each, so both ends block on a listener with a
//!   timeout instead of spinning (a listener wait makes no heap allocation; a WaitSet would).

use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe;
use iceoryx2::service::port_factory::{event, publish_subscribe as publish_subscribe_factory};

use crate::protocol::{FrameBlock, FrameHeader, ResultHeader};

/// iceoryx2's IPC service flavour (ports are not `Send`: each stays on the thread that made it).
pub type Ipc = ipc::Service;
/// The frames publish-subscribe service.
pub type FramesService = publish_subscribe_factory::PortFactory<Ipc, [FrameBlock], FrameHeader>;
/// The results publish-subscribe service.
pub type ResultsService = publish_subscribe_factory::PortFactory<Ipc, [f32], ResultHeader>;
/// An event service (frame published, result published).
pub type EventService = event::PortFactory<Ipc>;

/// Default service name of `dfinenet-service` and its clients.
pub const DEFAULT_SERVICE_NAME: &str = "dfinenet/default";

/// Capacity the service creates its services with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Capacity {
    /// Clients that may publish frames at once.
    pub max_clients: usize,
    /// Subscribers of the results (clients plus observers).
    pub max_result_subscribers: usize,
}

impl Default for Capacity {
    fn default() -> Self {
        Self { max_clients: 4, max_result_subscribers: 8 }
    }
}

/// Event on `<name>/frames`: a client published a frame (the notifiers' default id).
pub const EVENT_FRAME_PUBLISHED: EventId = EventId::new(0);
/// Event on `<name>/frames`: a results subscriber joined and waits for the history, which the
/// service then hands over and announces at once (iceoryx2 delivers history only when the
/// publisher updates its connections).
pub const EVENT_SUBSCRIBER_JOINED: EventId = EventId::new(1);

/// Frames the service may hold at once (one per client, answered in turn — the client
/// answered longest ago first — so that no client starves when the engine is the bottleneck).
pub const MAX_FRAMES_HELD: usize = 16;

/// Frames a subscriber may hold unread per publisher: 1, so the newest overwrites the rest.
pub const FRAME_BUFFER: usize = 1;
/// Results a subscriber may hold unread: a client reads its result right after it arrives;
/// 4 leaves room for other clients' results landing in between (oldest dropped beyond).
pub const RESULT_BUFFER: usize = 4;

/// Why a service could not be made or opened.
#[derive(Debug, thiserror::Error)]
#[error("{what} '{name}': {detail}")]
pub struct ServiceError {
    /// What failed ("open frames service", ...).
    pub what: &'static str,
    /// The iceoryx2 service name.
    pub name: String,
    /// iceoryx2's error.
    pub detail: String,
}

fn service_name(base: &str, suffix: &str, what: &'static str) -> Result<ServiceName, ServiceError> {
    let full = format!("{base}/{suffix}");
    ServiceName::new(&full).map_err(|e| ServiceError { what, name: full.clone(), detail: format!("{e:?}") })
}

fn fail<'a, E: core::fmt::Debug>(what: &'static str, name: &'a ServiceName) -> impl FnOnce(E) -> ServiceError + 'a {
    move |e| ServiceError { what, name: name.as_str().to_string(), detail: format!("{e:?}") }
}

/// Turns an iceoryx2 port-creation error into a [`ServiceError`] (connect time only: allocates).
pub fn port_error<'a, E: core::fmt::Debug>(
    what: &'static str,
    service: &'a str,
) -> impl FnOnce(E) -> ServiceError + 'a {
    move |e| ServiceError { what, name: service.to_string(), detail: format!("{e:?}") }
}

/// How long [`remove_dead_nodes`] waits while another thread or process cleans up. iceoryx2
/// lets one thread per process clean at a time (a process-wide flag, whichever node it is
/// cleaning), and its non-blocking removal gives up at once when that flag is taken: a client
/// then still counted the killed service's publisher and called a dead service a plain
/// timeout (seen in CI with parallel tests in one process).
const DEAD_NODE_CLEANUP_WAIT: core::time::Duration = core::time::Duration::from_millis(100);

/// Removes the stale resources (ports, monitor files) of every node whose process died,
/// waiting up to 0.1 s where another thread or process is cleaning one;
/// failures are logged, not returned.
pub fn remove_dead_nodes() {
    let listed = Node::<Ipc>::list(&Config::default(), |state| {
        if let NodeState::Dead(view) = state {
            if let Err(e) = view.blocking_remove_stale_resources(DEAD_NODE_CLEANUP_WAIT) {
                log::info!("dfinenet transport: stale resources of a dead node not removed ({e:?})");
            }
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        log::warn!("dfinenet transport: could not list the nodes to find dead ones ({e:?})");
    }
}

/// The four services, as one end holds them.
#[derive(Debug)]
pub struct Services {
    /// Frames in.
    pub frames: FramesService,
    /// "A frame was published."
    pub frames_event: EventService,
    /// Results out.
    pub results: ResultsService,
    /// "A result was published."
    pub results_event: EventService,
}

impl Services {
    /// Whether a service publishes results on these services now. A service killed with
    /// SIGKILL leaves its publisher registered until some process removes the stale resources
    /// of dead nodes, which this does first (iceoryx2 tells a dead node by its released
    /// monitor lock). Walks the node list and allocates: for the path after a timeout, never
    /// for the frame path.
    pub fn results_publisher_alive(&self) -> bool {
        remove_dead_nodes();
        self.results.dynamic_config().number_of_publishers() > 0
    }

    /// Creates the services, or opens them when they exist (a client or a dead service's
    /// peers still hold them) — what `dfinenet-service` does at start-up.
    ///
    /// # Errors
    /// A bad name, or an existing service with an incompatible type or too little capacity.
    pub fn open_or_create(node: &Node<Ipc>, base: &str, capacity: Capacity) -> Result<Self, ServiceError> {
        let frames_name = service_name(base, "frames", "frames service name")?;
        let results_name = service_name(base, "results", "results service name")?;
        let frames = frames_type(node, &frames_name)
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(FRAME_BUFFER)
            .subscriber_max_borrowed_samples(capacity.max_clients.clamp(1, MAX_FRAMES_HELD))
            .history_size(0)
            .max_publishers(capacity.max_clients)
            // The service, plus room for a restarted service while the dead one is cleaned up.
            .max_subscribers(2)
            .open_or_create()
            .map_err(fail("open or create frames service", &frames_name))?;
        let results = results_type(node, &results_name)
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(RESULT_BUFFER)
            .subscriber_max_borrowed_samples(1)
            .history_size(1)
            .max_publishers(2)
            .max_subscribers(capacity.max_result_subscribers)
            .open_or_create()
            .map_err(fail("open or create results service", &results_name))?;
        let frames_event = node
            .service_builder(&frames_name)
            .event()
            .max_notifiers(capacity.max_clients)
            .max_listeners(2)
            .open_or_create()
            .map_err(fail("open or create frames event service", &frames_name))?;
        let results_event = node
            .service_builder(&results_name)
            .event()
            .max_notifiers(2)
            .max_listeners(capacity.max_result_subscribers)
            .open_or_create()
            .map_err(fail("open or create results event service", &results_name))?;
        Ok(Self { frames, frames_event, results, results_event })
    }

    /// Opens the services a running `dfinenet-service` made — what a client does.
    ///
    /// # Errors
    /// No service of that name (not started yet), or one of another type/protocol version.
    pub fn open(node: &Node<Ipc>, base: &str) -> Result<Self, ServiceError> {
        let frames_name = service_name(base, "frames", "frames service name")?;
        let results_name = service_name(base, "results", "results service name")?;
        let frames = frames_type(node, &frames_name).open().map_err(fail("open frames service", &frames_name))?;
        let results = results_type(node, &results_name).open().map_err(fail("open results service", &results_name))?;
        let frames_event = node
            .service_builder(&frames_name)
            .event()
            .open()
            .map_err(fail("open frames event service", &frames_name))?;
        let results_event = node
            .service_builder(&results_name)
            .event()
            .open()
            .map_err(fail("open results event service", &results_name))?;
        Ok(Self { frames, frames_event, results, results_event })
    }
}

/// The frames stream's type, the part both ends must declare alike: a payload of 64-byte
/// [`FrameBlock`]s (so aligned to `DFN_SHM_PAYLOAD_ALIGNMENT`) behind a `dfn_shm_frame_header`.
fn frames_type(node: &Node<Ipc>, name: &ServiceName) -> publish_subscribe::Builder<[FrameBlock], FrameHeader, Ipc> {
    node.service_builder(name).publish_subscribe::<[FrameBlock]>().user_header::<FrameHeader>()
}

/// The results stream's type: `[f32]` depth behind a `dfn_shm_result_header`.
fn results_type(node: &Node<Ipc>, name: &ServiceName) -> publish_subscribe::Builder<[f32], ResultHeader, Ipc> {
    node.service_builder(name).publish_subscribe::<[f32]>().user_header::<ResultHeader>()
}

/// A node (one per process side) whose name shows up in `iox2 node list`.
///
/// # Errors
/// iceoryx2 could not create the node (no /dev/shm, no permission).
pub fn node(name: &str) -> Result<Node<Ipc>, ServiceError> {
    let node_name = NodeName::new(name).map_err(|e| ServiceError {
        what: "node name",
        name: name.to_string(),
        detail: format!("{e:?}"),
    })?;
    // iceoryx2's built-in defaults, explicitly: otherwise it looks for a config file and warns
    // on every start that there is none. (/dev/shm and /tmp/iceoryx2, no daemon.)
    NodeBuilder::new().name(&node_name).config(&Config::default()).create::<Ipc>().map_err(|e| ServiceError {
        what: "create node",
        name: name.to_string(),
        detail: format!("{e:?}"),
    })
}
