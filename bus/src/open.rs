//! Opening the bus: one node per process, one set of service settings for every topic.

use std::fmt::Debug;
use std::marker::PhantomData;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::{EventCreateError, EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::cleanup::NodesNamed;
use crate::half_made::heal;
use crate::payload::{CandidateSample, EpisodeSample, FitnessSample, GainsSample, JobSample};
use crate::{BusError, CommandSample, Domain, StateSample, Topic};

/// Publishers of the topics many may send on (gains, episode, job, candidates, fitness): one,
/// plus room for a replacement while a dead one awaits cleanup.
const MAX_PUBLISHERS: usize = 2;
const MAX_SUBSCRIBERS: usize = 8;
const MAX_NODES: usize = 16;
/// Deepest subscriber queue a topic allows: 4 s of a 2 ms loop, so an off-path reader such as the
/// monitor can be stalled that long without losing a sample.
pub const DEEP_BUFFER: usize = 2048;

/// How long [`Bus::linger_while`] waits for a reader to leave: long beside a reader's pause on
/// this machine (~100 ms), short beside the end of a flight.
pub const LINGER_NS: u64 = 2_000_000_000;

/// How often [`Bus::linger_while`] lists the domain's nodes (a listing costs ~0.4 ms).
const LINGER_LOOK_NS: u64 = 5_000_000;
/// How often an open that fails transiently (see `Transient`) is retried before it is reported.
const OPEN_ATTEMPTS: u32 = 50;
const OPEN_RETRY_PAUSE: Duration = Duration::from_millis(20);

/// Event ids on a topic's event service.
pub mod event_id {
    /// A new sample was published.
    pub const SAMPLE: usize = 1;
    pub const NOTIFIER_CREATED: usize = 2;
    pub const NOTIFIER_DROPPED: usize = 3;
    /// The publishing process died (sent during iceoryx2's dead-node cleanup).
    pub const NOTIFIER_DEAD: usize = 4;
    pub const MAX: usize = 7;
}

/// A sample type and the topic it travels on.
pub trait Payload: ZeroCopySend + Copy + Debug + 'static {
    const TOPIC: Topic;
    /// The iceoryx2 type name (with the schema version).
    const TYPE_NAME: &'static str;
}

/// Each payload's topic and iceoryx2 type name; the name carries the schema version, so that
/// binaries of two versions refuse each other's topics.
macro_rules! payloads {
    ($($sample:ty => $topic:ident, $type_name:literal;)*) => {
        $(impl Payload for $sample {
            const TOPIC: Topic = Topic::$topic;
            const TYPE_NAME: &'static str = $type_name;
        })*
    };
}

payloads! {
    StateSample => State, "quadloop.StateSample.v3";
    CommandSample => Command, "quadloop.CommandSample.v3";
    GainsSample => Gains, "quadloop.GainsSample.v3";
    EpisodeSample => Episode, "quadloop.EpisodeSample.v3";
    JobSample => Job, "quadloop.JobSample.v3";
    CandidateSample => Candidates, "quadloop.CandidateSample.v3";
    FitnessSample => Fitness, "quadloop.FitnessSample.v3";
}

/// How many samples a subscriber keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Depth {
    /// Only the newest (a control loop: latest-value semantics).
    Latest,
    /// Up to [`DEEP_BUFFER`], oldest dropped first (a recorder that must see every sample).
    Every,
}

/// A process's presence on a domain.
pub struct Bus {
    domain: Domain,
    node: Node<ipc::Service>,
}

/// Publishes one topic and wakes its listeners.
pub struct Outbox<T: Payload> {
    service: publish_subscribe::PortFactory<ipc::Service, T, ()>,
    publisher: Publisher<ipc::Service, T, ()>,
    /// `None` on a warm-up lane, whose readers poll.
    notifier: Option<Notifier<ipc::Service>>,
}

/// Receives one topic; [`Inbox::wait_readable`] sleeps until its event fires.
pub struct Inbox<T: Payload> {
    service: publish_subscribe::PortFactory<ipc::Service, T, ()>,
    subscriber: Subscriber<ipc::Service, T, ()>,
    /// The listener and its descriptor; `None` for a polled inbox, which nobody notifies.
    listener: Option<(Listener<ipc::Service>, i32)>,
    _payload: PhantomData<T>,
}

impl Bus {
    /// Creates this process's node `name` on `domain`. iceoryx2's own signal handlers are left
    /// out: processes handle SIGINT and SIGTERM themselves. Creating a node also removes what
    /// dead nodes of the domain left behind.
    pub fn open(domain: &Domain, name: &str) -> Result<Bus, BusError> {
        let node_error = |action: &'static str| {
            move |e: Box<dyn std::error::Error + Send + Sync>| BusError::Node {
                node: name.to_string(),
                domain: domain.name().to_string(),
                action,
                source: e,
            }
        };
        let node_name = NodeName::new(name).map_err(|e| node_error("naming")(e.into()))?;
        // Creating a node cleans up after the domain's dead nodes, which waits for ever on a
        // service one of them left half made.
        heal(domain);
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&domain.config())
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| node_error("creation")(e.into()))?;
        restrict_global_segment(domain);
        Ok(Bus {
            domain: domain.clone(),
            node,
        })
    }

    /// Keeps this process's samples on the bus while a node named `reader` is alive on the
    /// domain, until `stop` is set or `longest_ns` ([`LINGER_NS`] at the end of a run) has
    /// passed; returns whether the reader left.
    /// iceoryx2 hands a subscriber a publisher's samples only while that publisher exists (the
    /// subscriber connects to it when it next receives): a monitor that had not looked yet when
    /// the flight ended, descheduled through a lockstep flight of a few milliseconds, say, would
    /// find nothing. Only `reader` is waited for: a bridge or an observer that stays subscribed
    /// does not hold the process, and a dead node is not alive.
    pub fn linger_while(
        &self,
        reader: &str,
        longest_ns: u64,
        stop: &AtomicBool,
    ) -> Result<bool, BusError> {
        let until = rt::now_ns() + longest_ns;
        loop {
            if !crate::cleanup::alive_node_names(&self.domain)?
                .iter()
                .any(|n| n == reader)
            {
                return Ok(true);
            }
            if rt::now_ns() >= until || stop.load(Ordering::Relaxed) {
                return Ok(false);
            }
            // Node lists have no event of their own; look again shortly.
            rt::sleep_until_ns(rt::now_ns() + LINGER_LOOK_NS);
        }
    }

    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// A publisher of `T`'s topic with its notifier.
    pub fn outbox<T: Payload>(&self) -> Result<Outbox<T>, BusError> {
        let name = self.domain.service_name(T::TOPIC);
        let service = self.publish_subscribe::<T>(&name)?;
        // The notifier first: readers see the publisher, and the plant flies once it sees the
        // controller's, so it must be whole when it appears (opening the event may wait 20 ms
        // for a service another process is creating).
        let notifier = self
            .event(T::TOPIC)?
            .notifier_builder()
            .default_event_id(EventId::new(event_id::SAMPLE))
            .create()
            .map_err(|e| port_error(&name, "creating the notifier", e))?;
        let publisher = self.publisher(&service, &name)?;
        Ok(Outbox {
            service,
            publisher,
            notifier: Some(notifier),
        })
    }

    /// A publisher on the warm-up lane of `T`'s topic ([`Domain::warm_up_service_name`]): the
    /// same payload through the same code as the topic, on a service of its own that nobody
    /// else reads, and without a notifier (its reader polls). See `docs/pipeline.md`, "Warm-up
    /// ping".
    pub fn warm_up_outbox<T: Payload>(&self) -> Result<Outbox<T>, BusError> {
        let name = self.domain.warm_up_service_name(T::TOPIC);
        let service = self.publish_subscribe::<T>(&name)?;
        let publisher = self.publisher(&service, &name)?;
        Ok(Outbox {
            service,
            publisher,
            notifier: None,
        })
    }

    /// A polled reader of the warm-up lane of `T`'s topic, newest sample only, without history
    /// (a ping of an earlier period is worth nothing).
    pub fn warm_up_inbox<T: Payload>(&self) -> Result<Inbox<T>, BusError> {
        let name = self.domain.warm_up_service_name(T::TOPIC);
        self.open_inbox(&name, Depth::Latest, false, false)
    }

    /// The topic's publisher. On a topic that admits one, a restarted process may find its dead
    /// predecessor's port still registered: it removes the domain's dead nodes and tries again,
    /// for as long as an open may take. A live publisher is never displaced: a second process
    /// (a forger, a second plant) is refused.
    fn publisher<T: Payload>(
        &self,
        service: &publish_subscribe::PortFactory<ipc::Service, T, ()>,
        name: &str,
    ) -> Result<Publisher<ipc::Service, T, ()>, BusError> {
        use iceoryx2::port::publisher::PublisherCreateError;
        let mut attempt = 1;
        loop {
            match service.publisher_builder().create() {
                Ok(p) => return Ok(p),
                Err(PublisherCreateError::ExceedsMaxSupportedPublishers)
                    if attempt < OPEN_ATTEMPTS =>
                {
                    attempt += 1;
                    crate::cleanup::remove_dead_nodes(&self.domain)?;
                    std::thread::sleep(OPEN_RETRY_PAUSE);
                }
                Err(e @ PublisherCreateError::ExceedsMaxSupportedPublishers) => {
                    return Err(BusError::TopicTaken {
                        service: name.to_string(),
                        publishers: service.dynamic_config().number_of_publishers(),
                        source: Box::new(e),
                    });
                }
                Err(e) => return Err(port_error(name, "creating the publisher", e)),
            }
        }
    }

    /// A subscriber of `T`'s topic with its listener.
    pub fn inbox<T: Payload>(&self, depth: Depth) -> Result<Inbox<T>, BusError> {
        self.open_inbox(&self.domain.service_name(T::TOPIC), depth, true, true)
    }

    /// [`Bus::inbox`] without the topic's history: only what is published from now on. For a
    /// relay, to which the sample published before it subscribed is one it (or the relay it
    /// replaces) has passed on already.
    pub fn live_inbox<T: Payload>(&self, depth: Depth) -> Result<Inbox<T>, BusError> {
        self.open_inbox(&self.domain.service_name(T::TOPIC), depth, true, false)
    }

    /// A subscriber of `T`'s topic without a listener, for a reader that drains on its own
    /// schedule: publishers do not spend a notification on it (a system call per listener on
    /// the loop's path). Its [`Inbox::wait_readable`] sleeps until the deadline.
    pub fn polled_inbox<T: Payload>(&self, depth: Depth) -> Result<Inbox<T>, BusError> {
        self.open_inbox(&self.domain.service_name(T::TOPIC), depth, false, true)
    }

    /// A subscriber of the service `name`, which carries `T`: its topic or its warm-up lane.
    fn open_inbox<T: Payload>(
        &self,
        name: &str,
        depth: Depth,
        listen: bool,
        history: bool,
    ) -> Result<Inbox<T>, BusError> {
        let service = self.publish_subscribe::<T>(name)?;
        // The listener first, as the outbox's notifier: a subscriber is whole when it is seen.
        let listener = if listen {
            let listener = self
                .event(T::TOPIC)?
                .listener_builder()
                .create()
                .map_err(|e| port_error(name, "creating the listener", e))?;
            // SAFETY: the descriptor belongs to the listener, which lives as long as the inbox.
            let fd = unsafe { listener.file_descriptor().native_handle() };
            Some((listener, fd))
        } else {
            None
        };
        let buffer = match depth {
            Depth::Latest => 1,
            Depth::Every => DEEP_BUFFER,
        };
        let mut builder = service.subscriber_builder().buffer_size(buffer);
        if !history {
            builder = builder.history_request(0);
        }
        let subscriber = builder
            .create()
            .map_err(|e| port_error(name, "creating the subscriber", e))?;
        Ok(Inbox {
            service,
            subscriber,
            listener,
            _payload: PhantomData,
        })
    }

    /// The one place a data service (`name`: `T`'s topic or its warm-up lane) is opened: every
    /// process asks for exactly these settings, so whichever creates the service, the others
    /// can open it.
    fn publish_subscribe<T: Payload>(
        &self,
        name: &str,
    ) -> Result<publish_subscribe::PortFactory<ipc::Service, T, ()>, BusError> {
        let service_name =
            ServiceName::new(name).map_err(|e| port_error(name, "naming the service", e))?;
        retry_transient(|| {
            heal(&self.domain);
            self.node
                .service_builder(&service_name)
                .publish_subscribe::<T>()
                .max_publishers(T::TOPIC.max_publishers())
                .max_subscribers(MAX_SUBSCRIBERS)
                .max_nodes(MAX_NODES)
                .history_size(1)
                .subscriber_max_buffer_size(DEEP_BUFFER)
                .enable_safe_overflow(true)
                .open_or_create()
        })
        .map_err(|e| match e {
            OpenFailure::Final(PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                PublishSubscribeOpenError::IncompatibleTypes,
            )) => BusError::IncompatibleSchema {
                service: name.to_string(),
                ours: T::TYPE_NAME,
            },
            other => other.into_bus_error(name, "opening the topic"),
        })
        .and_then(|service| {
            // iceoryx2 opens a service that admits at least what is asked: one created by
            // another process for more publishers would let a second plant or a forger in.
            let admits = service.static_config().max_publishers();
            if admits == T::TOPIC.max_publishers() {
                Ok(service)
            } else {
                Err(BusError::TopicWidened {
                    service: name.to_string(),
                    admits,
                    ours: T::TOPIC.max_publishers(),
                })
            }
        })
    }

    /// The event service beside a topic, for wake-ups and dead-publisher notices.
    fn event(&self, topic: Topic) -> Result<event::PortFactory<ipc::Service>, BusError> {
        let name = self.domain.service_name(topic);
        let service_name =
            ServiceName::new(&name).map_err(|e| port_error(&name, "naming the service", e))?;
        retry_transient(|| {
            heal(&self.domain);
            self.node
                .service_builder(&service_name)
                .event()
                .max_notifiers(topic.max_publishers().max(MAX_PUBLISHERS) + 2)
                .max_listeners(MAX_SUBSCRIBERS)
                .max_nodes(MAX_NODES)
                .event_id_max_value(event_id::MAX)
                .notifier_created_event(EventId::new(event_id::NOTIFIER_CREATED))
                .notifier_dropped_event(EventId::new(event_id::NOTIFIER_DROPPED))
                .notifier_dead_event(EventId::new(event_id::NOTIFIER_DEAD))
                .open_or_create()
        })
        .map_err(|e| e.into_bus_error(&name, "opening the topic's event"))
    }
}

impl<T: Payload> Outbox<T> {
    /// Publishes `sample` (copied once into shared memory) and wakes the listeners. Returns how
    /// many subscribers it reached.
    #[inline]
    pub fn send(&self, sample: &T) -> Result<usize, BusError> {
        let reached = self
            .publisher
            .loan_uninit()
            .map_err(|e| self.error("loaning a sample", e))?
            .write_payload(*sample)
            .send()
            .map_err(|e| self.error("sending", e))?;
        if let Some(notifier) = &self.notifier {
            notifier.notify().map_err(|e| self.error("notifying", e))?;
        }
        Ok(reached)
    }

    /// Brings the publisher's connections up to date without sending: a publisher updates them
    /// only when it sends, so on a lane that sends rarely the connection to a reader that died
    /// (a shared-memory file) would outlive the reader until the next send.
    pub fn update_connections(&self) -> Result<(), BusError> {
        self.publisher
            .update_connections()
            .map_err(|e| self.error("updating its connections", e))
    }

    pub fn subscriber_count(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// How many of `nodes` subscribe to the topic.
    pub fn subscribed_by(&self, nodes: &NodesNamed) -> usize {
        owned_by(&self.service, nodes, Port::Subscriber)
    }

    pub fn publisher_count(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    fn error<E>(&self, action: &'static str, e: E) -> BusError
    where
        E: std::error::Error + Send + Sync + 'static,
    {
        service_error(&self.service, action, e)
    }
}

/// A port's failure, named by its service (off the hot path: the name is formatted only then).
fn service_error<T: Payload, E>(
    service: &publish_subscribe::PortFactory<ipc::Service, T, ()>,
    action: &'static str,
    e: E,
) -> BusError
where
    E: std::error::Error + Send + Sync + 'static,
{
    port_error(&format!("{}", service.name()), action, e)
}

impl<T: Payload> Inbox<T> {
    fn error<E>(&self, action: &'static str, e: E) -> BusError
    where
        E: std::error::Error + Send + Sync + 'static,
    {
        service_error(&self.service, action, e)
    }

    /// The oldest sample not yet taken.
    #[inline]
    pub fn take(&self) -> Result<Option<T>, BusError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample)),
            Ok(None) => Ok(None),
            Err(e) => Err(self.error("receiving", e)),
        }
    }

    /// [`Outbox::update_connections`] for the reading end, which updates them only when it
    /// takes: for an inbox that is read rarely, whose connection to a publisher that died would
    /// otherwise outlive it.
    pub fn update_connections(&self) -> Result<(), BusError> {
        self.subscriber
            .update_connections()
            .map_err(|e| self.error("updating its connections", e))
    }

    /// The newest sample, discarding older ones not yet taken.
    #[inline]
    pub fn take_latest(&self) -> Result<Option<T>, BusError> {
        let mut latest = None;
        while let Some(sample) = self.take()? {
            latest = Some(sample);
        }
        Ok(latest)
    }

    /// Sleeps until a notification arrives or `CLOCK_MONOTONIC` passes `deadline_ns`; then
    /// consumes the pending notifications. `true` when one arrived.
    #[inline]
    pub fn wait_readable(&self, deadline_ns: u64) -> Result<bool, BusError> {
        let Some((_, fd)) = &self.listener else {
            rt::sleep_until_ns(deadline_ns);
            return Ok(false);
        };
        let ready = rt::wait_readable(*fd, deadline_ns)
            .map_err(|e| self.error("waiting for the event", e))?;
        if ready {
            self.drain_events()?;
        }
        Ok(ready)
    }

    /// Consumes pending notifications without waiting; returns whether the publisher's process
    /// was reported dead among them.
    #[inline]
    pub fn drain_events(&self) -> Result<bool, BusError> {
        let Some((listener, _)) = &self.listener else {
            return Ok(false);
        };
        let mut dead = false;
        listener
            .try_wait(|e| dead |= e.id.as_value() == event_id::NOTIFIER_DEAD)
            .map_err(|e| self.error("draining events", e))?;
        Ok(dead)
    }

    pub fn publisher_count(&self) -> usize {
        self.service.dynamic_config().number_of_publishers()
    }

    /// How many of `nodes` publish on the topic.
    pub fn published_by(&self, nodes: &NodesNamed) -> usize {
        owned_by(&self.service, nodes, Port::Publisher)
    }

    pub fn subscriber_count(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// How many of `nodes` subscribe to the topic.
    pub fn subscribed_by(&self, nodes: &NodesNamed) -> usize {
        owned_by(&self.service, nodes, Port::Subscriber)
    }
}

enum Port {
    Publisher,
    Subscriber,
}

/// How many of `nodes` own a `port` of `service`.
fn owned_by<T: Payload>(
    service: &publish_subscribe::PortFactory<ipc::Service, T, ()>,
    nodes: &NodesNamed,
    port: Port,
) -> usize {
    let mut owners = Vec::new();
    let config = service.dynamic_config();
    match port {
        Port::Publisher => config.list_publishers(|p| {
            owners.push(p.node_id);
            CallbackProgression::Continue
        }),
        Port::Subscriber => config.list_subscribers(|s| {
            owners.push(s.node_id);
            CallbackProgression::Continue
        }),
    }
    nodes.among(&owners)
}

fn port_error<E>(service: &str, action: &'static str, e: E) -> BusError
where
    E: std::error::Error + Send + Sync + 'static,
{
    BusError::Service {
        service: service.to_string(),
        action,
        attempts: 1,
        source: Box::new(e),
    }
}

/// An open that failed for good, or kept failing transiently.
enum OpenFailure<E> {
    Final(E),
    StillTransient(E),
}

impl<E: std::error::Error + Send + Sync + 'static> OpenFailure<E> {
    fn into_bus_error(self, service: &str, action: &'static str) -> BusError {
        match self {
            OpenFailure::Final(e) => port_error(service, action, e),
            OpenFailure::StillTransient(e) => BusError::Service {
                service: service.to_string(),
                action,
                attempts: OPEN_ATTEMPTS,
                source: Box::new(e),
            },
        }
    }
}

/// Errors that go away by themselves: another process is cleaning up a dead node's service or
/// creating the same service at the same moment, or this process was frozen or starved
/// (SIGSTOP, a stalled vCPU) across iceoryx2's open-or-create, which alternates open and create
/// until its creation timeout (wall time) passes and then, if it tried only once, returns its
/// first error, the open's `DoesNotExist`: never a sign that the service cannot be made.
trait Transient {
    fn is_transient(&self) -> bool;
}

impl Transient for PublishSubscribeOpenOrCreateError {
    fn is_transient(&self) -> bool {
        use PublishSubscribeCreateError as C;
        use PublishSubscribeOpenError as O;
        matches!(
            self,
            PublishSubscribeOpenOrCreateError::SystemInFlux
                | PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    O::DoesNotExist
                        | O::ServiceInCorruptedState
                        | O::IsMarkedForDestruction
                        | O::HangsInCreation
                        | O::Interrupt
                )
                | PublishSubscribeOpenOrCreateError::PublishSubscribeCreateError(
                    C::ServiceInCorruptedState
                        | C::IsBeingCreatedByAnotherInstance
                        | C::HangsInCreation
                        | C::Interrupt
                )
        )
    }
}

impl Transient for EventOpenOrCreateError {
    fn is_transient(&self) -> bool {
        use EventCreateError as C;
        use EventOpenError as O;
        matches!(
            self,
            EventOpenOrCreateError::SystemInFlux
                | EventOpenOrCreateError::EventOpenError(
                    O::DoesNotExist
                        | O::ServiceInCorruptedState
                        | O::IsMarkedForDestruction
                        | O::HangsInCreation
                        | O::Interrupt
                )
                | EventOpenOrCreateError::EventCreateError(
                    C::ServiceInCorruptedState | C::IsBeingCreatedByAnotherInstance | C::Interrupt
                )
        )
    }
}

/// Runs `open` until it succeeds, fails for good, or has failed transiently `OPEN_ATTEMPTS`
/// times. The pause between attempts is a back-off while another process finishes its cleanup,
/// not a synchronisation: each attempt checks the service's real state.
fn retry_transient<T, E: Transient>(
    mut open: impl FnMut() -> Result<T, E>,
) -> Result<T, OpenFailure<E>> {
    let mut attempt = 1;
    loop {
        match open() {
            Ok(v) => return Ok(v),
            Err(e) if !e.is_transient() => return Err(OpenFailure::Final(e)),
            Err(e) if attempt >= OPEN_ATTEMPTS => return Err(OpenFailure::StillTransient(e)),
            Err(_) => {
                attempt += 1;
                std::thread::sleep(OPEN_RETRY_PAUSE);
            }
        }
    }
}

/// iceoryx2 creates the domain's global management segment readable and writable by everyone
/// (0666), unlike the rest of the domain's files (0600 or 0400): another user could then
/// corrupt the domain's bookkeeping. The domain is one user's, so the segment is made
/// owner-only. A segment of another user's stays as it is (`chmod` is refused), and that user's
/// processes keep theirs.
fn restrict_global_segment(domain: &Domain) {
    use std::os::unix::fs::PermissionsExt;
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        // This domain's segment only, not that of a domain whose name this one begins.
        if domain.owns_file(&name) && name.ends_with(".global_mgmt") {
            let _ = std::fs::set_permissions(entry.path(), std::fs::Permissions::from_mode(0o600));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spin_until(what: &str, mut seen: impl FnMut() -> bool) {
        let deadline = rt::now_ns() + 20_000_000_000;
        while !seen() {
            assert!(rt::now_ns() < deadline, "{what} after 20 s");
            std::hint::spin_loop();
        }
    }

    /// Removes a test domain's files however the test ends.
    struct DomainFiles(Domain);

    impl Drop for DomainFiles {
        fn drop(&mut self) {
            for path in crate::cleanup::domain_files(&self.0) {
                let _ = std::fs::remove_file(path);
            }
        }
    }

    /// The plant flies as soon as it sees the controller's command publisher and state
    /// subscriber: a port visible before its event's (the notifier, the listener) let it fly
    /// while the controller still opened the event, which waits 20 ms for a service another
    /// process is creating (benchmark flights lost their first 10 periods so). The events exist
    /// here already, so the gap left in the old order is only the creation of the notifier or
    /// listener; watched by spinning, it was seen in 4 runs of 4.
    #[test]
    fn a_publisher_is_seen_only_with_its_notifier_and_a_subscriber_with_its_listener() {
        let domain = Domain::new(&format!("whole{}", std::process::id())).unwrap();
        let _files = DomainFiles(domain.clone());
        let observer = Bus::open(&domain, "observer").unwrap();
        // The observer's own ports: a reader of commands without a listener, a writer of
        // states (a notifier, no listener).
        let commands = observer
            .polled_inbox::<CommandSample>(Depth::Latest)
            .unwrap();
        let states = observer.outbox::<StateSample>().unwrap();
        let (state_event, command_event) = (
            observer.event(Topic::State).unwrap(),
            observer.event(Topic::Command).unwrap(),
        );
        let (done, wait) = std::sync::mpsc::channel::<()>();
        let controller = {
            let domain = domain.clone();
            std::thread::spawn(move || {
                let bus = Bus::open(&domain, "controller").unwrap();
                let inbox = bus.inbox::<StateSample>(Depth::Latest).unwrap();
                let outbox = bus.outbox::<CommandSample>().unwrap();
                // Held until the observer has looked.
                let _ = wait.recv();
                drop((outbox, inbox, bus));
            })
        };
        spin_until("no state subscriber", || states.subscriber_count() >= 1);
        let listeners = state_event.dynamic_config().number_of_listeners();
        spin_until("no command publisher", || commands.publisher_count() >= 1);
        let notifiers = command_event.dynamic_config().number_of_notifiers();
        done.send(()).unwrap();
        controller.join().unwrap();
        assert_eq!(
            (listeners, notifiers),
            (1, 1),
            "a port was seen before its event's (state listeners, command notifiers)"
        );
        drop((commands, states, state_event, command_event, observer));
        let left = crate::cleanup::remove_leftovers(&domain).unwrap();
        assert!(
            left.remaining_files.is_empty(),
            "{:?}",
            left.remaining_files
        );
    }

    fn type_name_of<T: Payload>() -> &'static str {
        // SAFETY: type_name only reads a constant.
        unsafe { <T as ZeroCopySend>::type_name() }
    }

    #[test]
    fn payload_type_names_match_the_derived_ones() {
        assert_eq!(type_name_of::<StateSample>(), StateSample::TYPE_NAME);
        assert_eq!(type_name_of::<CommandSample>(), CommandSample::TYPE_NAME);
        assert_eq!(type_name_of::<GainsSample>(), GainsSample::TYPE_NAME);
        assert_eq!(type_name_of::<EpisodeSample>(), EpisodeSample::TYPE_NAME);
        assert_eq!(type_name_of::<JobSample>(), JobSample::TYPE_NAME);
        assert_eq!(
            type_name_of::<CandidateSample>(),
            CandidateSample::TYPE_NAME
        );
        assert_eq!(type_name_of::<FitnessSample>(), FitnessSample::TYPE_NAME);
    }

    /// A process frozen across iceoryx2's open-or-create loop gets back the open's first
    /// `DoesNotExist` (a hostile tester's SIGSTOP of 1 s at a controller's start: 3 of 23
    /// launches failed so): opened again, not given up; what waiting cannot change still fails
    /// at once.
    #[test]
    fn an_open_that_timed_out_on_does_not_exist_is_tried_again() {
        /// How many calls `retry_transient` makes of an open that fails once with `error`.
        fn calls_after<E: Transient + Copy>(error: E) -> (usize, bool) {
            let mut calls = 0;
            let opened = retry_transient(|| {
                calls += 1;
                if calls == 1 { Err(error) } else { Ok(()) }
            });
            (calls, opened.is_ok())
        }
        assert_eq!(
            calls_after(
                PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::DoesNotExist
                )
            ),
            (2, true)
        );
        assert_eq!(
            calls_after(EventOpenOrCreateError::EventOpenError(
                EventOpenError::DoesNotExist
            )),
            (2, true)
        );
        assert_eq!(
            calls_after(EventOpenOrCreateError::EventOpenError(
                EventOpenError::IncompatibleMessagingPattern
            )),
            (1, false)
        );
    }
}
