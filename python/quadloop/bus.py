"""Opening quadloop's bus from Python: the same domain prefix, service names, settings and node
names as `bus/src/domain.rs` and `bus/src/open.rs`, on iceoryx2's Python bindings (PyPI
`iceoryx2` 0.10).

A process opens one `Bus` (its iceoryx2 node) and from it an `Outbox` per topic it publishes and
an `Inbox` per topic it reads. Each topic is a publish-subscribe service with an event service of
the same name beside it: a publisher notifies event id 1 after every sample, and the loop's
processes sleep on that event.
"""

import os
import re
import time

import iceoryx2 as iox2

from .payload import TOPICS

# iceoryx2's global prefix is `ql_<domain>.`; domain names cannot hold the dot, so no domain's
# files start with another's prefix.
PREFIX_START = "ql_"
PREFIX_END = "."
DEFAULT_DOMAIN = "quadloop"

# The node names the processes' watchers look for in iceoryx2's node list. The plant notices a
# dead node named `controller` within ~30 ms and flies its failsafe at once; a controller under
# another name is noticed only when its commands stop for the command timeout (250 ms). The
# monitor watches `plant` and `controller`; the launcher waits for `monitor` and `controller`
# before it starts the plant.
PLANT = "plant"
CONTROLLER = "controller"
MONITOR = "monitor"

# Publish-subscribe settings. Whoever opens a topic first creates it with its settings, so a
# client that may come first must ask for exactly these; an opener may ask for less (iceoryx2
# checks `requested <= existing`), except safe overflow, which must match.
MAX_SUBSCRIBERS = 8
MAX_NODES = 16
HISTORY_SIZE = 1
DEEP_BUFFER = 2048
SAFE_OVERFLOW = True
# Event settings: notifiers are the topic-independent `2 + 2`.
MAX_NOTIFIERS = 4
MAX_LISTENERS = 8


class event_id:
    """Event ids on a topic's event service."""

    SAMPLE = 1
    NOTIFIER_CREATED = 2
    NOTIFIER_DROPPED = 3
    # The publisher's process died (sent by iceoryx2's dead-node cleanup).
    NOTIFIER_DEAD = 4
    MAX = 7


def max_publishers(topic):
    """The loop's topics admit only their one sender; the others admit a replacement beside a
    dead sender that awaits cleanup."""
    return 1 if topic in ("state", "command") else 2


# Errors that go away by themselves (another process cleaning up a dead node's service, or
# creating it at the same moment): an open is retried on them.
_TRANSIENT = (
    "SystemInFlux",
    "ServiceInCorruptedState",
    "IsMarkedForDestruction",
    "HangsInCreation",
    "Interrupt",
    "IsBeingCreatedByAnotherInstance",
)
_OPEN_ATTEMPTS = 50
_OPEN_RETRY_PAUSE_S = 0.02


class BusError(Exception):
    """An open or a port operation failed; says which service and what was being done, with
    iceoryx2's error (whose text is the bare variant name, e.g.
    `PublishSubscribeOpenError(IncompatibleTypes)`) as the cause."""


class Domain:
    """A launch's name: `[a-z0-9_-]`, 1 to 32 characters."""

    _VALID = re.compile(r"^[a-z0-9_-]{1,32}$")

    def __init__(self, name=DEFAULT_DOMAIN):
        if not self._VALID.match(name):
            raise ValueError(
                f"domain `{name}`: must be 1 to 32 characters of a-z, 0-9, '_' and '-'"
            )
        self.name = name

    def prefix(self):
        return f"{PREFIX_START}{self.name}{PREFIX_END}"

    def service_name(self, topic):
        return f"{self.name}/{topic}"

    def owns_file(self, file_name):
        return file_name.startswith(self.prefix())

    def config(self):
        """iceoryx2's default configuration with the domain's global prefix; no configuration
        file is read (the Rust processes read none either)."""
        config = iox2.config.default()
        config.global_cfg.prefix = iox2.FileName.new(self.prefix())
        return config

    def __str__(self):
        return self.name


def _retry_transient(open_):
    for attempt in range(1, _OPEN_ATTEMPTS + 1):
        try:
            return open_()
        except Exception as e:
            if attempt == _OPEN_ATTEMPTS or not any(t in str(e) for t in _TRANSIENT):
                raise
            time.sleep(_OPEN_RETRY_PAUSE_S)


def _restrict_global_segment(domain):
    """iceoryx2 creates the domain's global management segment 0666; the Rust processes make it
    owner-only, and so does this (another user's segment stays as it is)."""
    try:
        names = os.listdir("/dev/shm")
    except OSError:
        return
    for name in names:
        if domain.owns_file(name) and name.endswith(".global_mgmt"):
            try:
                os.chmod(os.path.join("/dev/shm", name), 0o600)
            except OSError:
                pass


class Bus:
    """This process's node `name` on `domain`. iceoryx2's signal handling is off, as in the Rust
    processes: Python handles SIGINT itself."""

    def __init__(self, domain, name):
        self.domain = domain if isinstance(domain, Domain) else Domain(domain)
        self.config = self.domain.config()
        try:
            self.node = (
                iox2.NodeBuilder.new()
                .name(iox2.NodeName.new(name))
                .config(self.config)
                .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
                .create(iox2.ServiceType.Ipc)
            )
        except Exception as e:
            raise BusError(f"node `{name}` on domain `{self.domain}`: {e!r}") from e
        _restrict_global_segment(self.domain)

    def _publish_subscribe(self, payload):
        topic = TOPICS[payload]
        name = self.domain.service_name(topic)

        def open_():
            return (
                self.node.service_builder(iox2.ServiceName.new(name))
                .publish_subscribe(payload)
                .max_publishers(max_publishers(topic))
                .max_subscribers(MAX_SUBSCRIBERS)
                .max_nodes(MAX_NODES)
                .history_size(HISTORY_SIZE)
                .subscriber_max_buffer_size(DEEP_BUFFER)
                .enable_safe_overflow(SAFE_OVERFLOW)
                .open_or_create()
            )

        try:
            return _retry_transient(open_)
        except Exception as e:
            hint = ""
            if "IncompatibleTypes" in str(e):
                hint = (
                    f" (the running processes use another payload layout than "
                    f"{payload.type_name()})"
                )
            raise BusError(f"topic `{name}`: opening the topic{hint}: {e!r}") from e

    def _event(self, topic):
        name = self.domain.service_name(topic)

        def open_():
            return (
                self.node.service_builder(iox2.ServiceName.new(name))
                .event()
                .max_notifiers(MAX_NOTIFIERS)
                .max_listeners(MAX_LISTENERS)
                .max_nodes(MAX_NODES)
                .event_id_max_value(event_id.MAX)
                .notifier_created_event(iox2.EventId.new(event_id.NOTIFIER_CREATED))
                .notifier_dropped_event(iox2.EventId.new(event_id.NOTIFIER_DROPPED))
                .notifier_dead_event(iox2.EventId.new(event_id.NOTIFIER_DEAD))
                .open_or_create()
            )

        try:
            return _retry_transient(open_)
        except Exception as e:
            raise BusError(f"topic `{name}`: opening the topic's event: {e!r}") from e

    def outbox(self, payload):
        """A publisher of `payload`'s topic with its notifier. On `state` and `command` a second
        live publisher is refused (`PublisherCreateError('ExceedsMaxSupportedPublishers')`)."""
        service = self._publish_subscribe(payload)
        name = self.domain.service_name(TOPICS[payload])
        try:
            publisher = service.publisher_builder().create()
        except Exception as e:
            raise BusError(f"topic `{name}`: creating the publisher: {e!r}") from e
        notifier = (
            self._event(TOPICS[payload])
            .notifier_builder()
            .default_event_id(iox2.EventId.new(event_id.SAMPLE))
            .create()
        )
        return Outbox(service, publisher, notifier)

    def inbox(self, payload, every=False, listen=True):
        """A subscriber of `payload`'s topic. `every=False` keeps only the newest sample (a control
        loop), `every=True` up to 2048 (a recorder). `listen=False` opens no listener: the
        publishers then spend no notification on this reader, which polls on its own schedule."""
        service = self._publish_subscribe(payload)
        name = self.domain.service_name(TOPICS[payload])
        try:
            subscriber = (
                service.subscriber_builder()
                .buffer_size(DEEP_BUFFER if every else 1)
                .create()
            )
        except Exception as e:
            raise BusError(f"topic `{name}`: creating the subscriber: {e!r}") from e
        listener = None
        if listen:
            listener = self._event(TOPICS[payload]).listener_builder().create()
        return Inbox(payload, service, subscriber, listener)

    def alive_nodes(self):
        """Names of the domain's live nodes, as iceoryx2 lists them."""
        names = []
        for state in iox2.Node.list(iox2.ServiceType.Ipc, self.config):
            if isinstance(state, iox2.NodeState.Alive):
                details = state[0].details
                if details is not None:
                    names.append(details.name.as_str())
        return names


class Outbox:
    def __init__(self, service, publisher, notifier):
        self._service = service
        self._publisher = publisher
        self._notifier = notifier

    def send(self, sample):
        """Copies `sample` into shared memory, publishes it and wakes the listeners: without the
        notification a reader sleeping on the event (the plant) sees the command only when its
        budget ends, as a deadline miss."""
        self._publisher.loan_uninit().write_payload(sample).send()
        self._notifier.notify()

    def subscriber_count(self):
        return self._service.dynamic_config.number_of_subscribers

    def close(self):
        self._notifier.delete()
        self._publisher.delete()


class Inbox:
    def __init__(self, payload, service, subscriber, listener):
        self._payload = payload
        self._service = service
        self._subscriber = subscriber
        self._listener = listener

    def take(self):
        """The oldest sample not yet taken, as a copy (the shared-memory sample is released at
        once), or None."""
        sample = self._subscriber.receive()
        if sample is None:
            return None
        value = self._payload.from_buffer_copy(sample.payload().contents)
        sample.delete()
        return value

    def take_latest(self):
        """The newest sample, discarding older ones not yet taken."""
        latest = None
        while (s := self.take()) is not None:
            latest = s
        return latest

    def wait(self, timeout_s):
        """Sleeps until a notification arrives or `timeout_s` passes, then consumes the pending
        ones. Returns (notified, publisher_dead)."""
        if self._listener is None:
            time.sleep(timeout_s)
            return False, False
        events = self._listener.timed_wait(iox2.Duration.from_secs_f64(max(timeout_s, 0.0)))
        dead = any(e.id.as_value == event_id.NOTIFIER_DEAD for e in events)
        return bool(events), dead

    def publisher_count(self):
        return self._service.dynamic_config.number_of_publishers

    def subscriber_count(self):
        return self._service.dynamic_config.number_of_subscribers

    def close(self):
        if self._listener is not None:
            self._listener.delete()
        self._subscriber.delete()
