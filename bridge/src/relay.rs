//! The threads that move samples.
//!
//! iceoryx2's ports stay on the thread that made them, so each outgoing topic has a thread of its
//! own (its node, its subscriber, its Zenoh publisher): it sleeps on the topic's event and sends
//! what arrived. Everything coming in lands in one bounded channel, drained by the thread that
//! holds every publishing port: the bridge's own node and the proxy nodes standing in for the
//! other host's processes ([`crate::side`]). That thread also opens and closes the proxies as
//! the other host's processes come and go, and starts and stops their outgoing threads.

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use bus::payload::{CandidateSample, EpisodeSample, FitnessSample, GainsSample, JobSample};
use bus::{Bus, BusError, CommandSample, Depth, Domain, Outbox, StateSample, Topic};
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};

use crate::side::{Host, MAIN_NODE, Names, Spec, worker_id};
use crate::wire::{self, MAX_BYTES, TOPICS, Wire, topic_index};
use crate::{BridgeConfig, BridgeError, LinkConfig};

/// How often an idle thread looks at its stop flag.
const POLL: Duration = Duration::from_millis(20);
/// Samples in flight from Zenoh to the publishing thread: 2 s of a 2 ms loop's commands.
const CHANNEL_DEPTH: usize = 1024;

/// What a bridge relayed, per topic ([`wire::TOPICS`] order).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BridgeReport {
    /// Read from this host's bus and sent over the link.
    pub sent: [u64; 7],
    /// Received over the link and published on this host's bus.
    pub published: [u64; 7],
    /// Received but not published: no proxy to publish it (its process had left), a repeated
    /// latest value, a malformed sample, or the channel full.
    pub dropped: [u64; 7],
    /// Proxies opened over the run.
    pub proxies: u64,
}

impl std::fmt::Display for BridgeReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut first = true;
        for (i, t) in TOPICS.iter().enumerate() {
            let (s, p, d) = (self.sent[i], self.published[i], self.dropped[i]);
            if s + p + d == 0 {
                continue;
            }
            if !first {
                f.write_str(", ")?;
            }
            first = false;
            write!(f, "{}: {s} sent, {p} published", t.name())?;
            if d > 0 {
                write!(f, ", {d} dropped")?;
            }
        }
        if first {
            f.write_str("nothing relayed")?;
        }
        write!(f, "; {} proxies opened", self.proxies)
    }
}

#[derive(Default)]
struct Counters([AtomicU64; 7]);

impl Counters {
    fn add(&self, topic: Topic) {
        self.0[topic_index(topic)].fetch_add(1, Ordering::Relaxed);
    }

    fn read(&self) -> [u64; 7] {
        std::array::from_fn(|i| self.0[i].load(Ordering::Relaxed))
    }
}

/// What the threads share.
pub(crate) struct Shared {
    sent: Counters,
    published: Counters,
    dropped: Counters,
    /// Per topic, the local peers of the bridge's own port: subscribers of what it publishes,
    /// publishers of what it sends out. The far side announces processes once these are up.
    pub(crate) peers: [AtomicUsize; 7],
    /// Set by a signal, or by a thread that failed.
    pub(crate) stop: Arc<AtomicBool>,
    error: Mutex<Option<BridgeError>>,
}

impl Shared {
    pub(crate) fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    fn fail(&self, e: BridgeError) {
        let mut slot = self.error.lock().unwrap_or_else(|p| p.into_inner());
        slot.get_or_insert(e);
        self.stop.store(true, Ordering::Relaxed);
    }

    pub(crate) fn peers(&self, topic: Topic) -> usize {
        self.peers[topic_index(topic)].load(Ordering::Relaxed)
    }
}

/// Runs `f` on a thread named `name`; its error stops the bridge.
pub(crate) fn spawn(
    name: String,
    shared: &Arc<Shared>,
    f: impl FnOnce() -> Result<(), BridgeError> + Send + 'static,
) -> JoinHandle<()> {
    let shared = Arc::clone(shared);
    std::thread::Builder::new()
        .name(name)
        .spawn(move || {
            if let Err(e) = f() {
                shared.fail(e);
            }
        })
        .expect("a relay thread starts")
}

/// An outgoing topic on one node.
struct Out {
    domain: Domain,
    node: String,
    key: String,
    session: zenoh::Session,
    /// The proxy's own stop flag (the bridge's for the bridge's node).
    stop: Arc<AtomicBool>,
    shared: Arc<Shared>,
    /// Whether the port's publishers are what the far side waits for.
    count_peers: bool,
}

/// State and command must be fresh or not at all: a full queue drops rather than stalls the
/// loop's relay. The tuning topics carry work that must not be lost while the link is slow.
fn qos(topic: Topic) -> (CongestionControl, Priority) {
    match topic {
        Topic::State | Topic::Command => (CongestionControl::Drop, Priority::RealTime),
        _ => (CongestionControl::Block, Priority::Data),
    }
}

/// Reads `T`'s topic on this host and sends every sample over the link until stopped.
fn relay_out<T: Wire>(out: Out) -> Result<(), BridgeError> {
    let bus = Bus::open(&out.domain, &out.node)?;
    let depth = if T::LATEST_VALUE {
        Depth::Latest
    } else {
        Depth::Every
    };
    // The loop's samples are relayed once: a restarted bridge must not pass on again the last
    // state or command that its predecessor sent (the far side would see a second publisher).
    // The other topics keep their history: a new far side needs the current gains and job.
    let inbox = match T::TOPIC {
        Topic::State | Topic::Command => bus.live_inbox::<T>(depth)?,
        _ => bus.inbox::<T>(depth)?,
    };
    let (congestion, priority) = qos(T::TOPIC);
    let publisher = out
        .session
        .declare_publisher(out.key.clone())
        .congestion_control(congestion)
        .priority(priority)
        // No batching: each sample leaves at once.
        .express(true)
        .wait()
        .map_err(BridgeError::zenoh(format!("declaring {}", out.key)))?;
    let worker = worker_id(&out.node);
    let index = topic_index(T::TOPIC);
    while !out.stop.load(Ordering::Relaxed) && !out.shared.stopping() {
        inbox.wait_readable(rt::now_ns() + POLL.as_nanos() as u64)?;
        while let Some(sample) = inbox.take()? {
            if !sample.for_worker(worker) {
                continue;
            }
            // A put fails only when the session is closing; the sample is then lost with it.
            if publisher.put(wire::bytes(&sample)).wait().is_ok() {
                out.shared.sent.add(T::TOPIC);
            }
        }
        if out.count_peers {
            out.shared.peers[index].store(inbox.publisher_count(), Ordering::Relaxed);
        }
    }
    Ok(())
}

fn spawn_out(topic: Topic, out: Out) -> JoinHandle<()> {
    let name = format!("out-{}", topic.name());
    let shared = Arc::clone(&out.shared);
    match topic {
        Topic::State => spawn(name, &shared, move || relay_out::<StateSample>(out)),
        Topic::Command => spawn(name, &shared, move || relay_out::<CommandSample>(out)),
        Topic::Gains => spawn(name, &shared, move || relay_out::<GainsSample>(out)),
        Topic::Episode => spawn(name, &shared, move || relay_out::<EpisodeSample>(out)),
        Topic::Job => spawn(name, &shared, move || relay_out::<JobSample>(out)),
        Topic::Candidates => spawn(name, &shared, move || relay_out::<CandidateSample>(out)),
        Topic::Fitness => spawn(name, &shared, move || relay_out::<FitnessSample>(out)),
    }
}

/// What arrives from the link, for the publishing thread.
// A sample travels inline: boxing it would allocate once per sample, and the channel's slots are
// allocated once.
#[allow(clippy::large_enum_variant)]
pub(crate) enum Inbound {
    Sample(Frame),
    /// A process of the other host was announced (near side).
    Appeared(String),
    Gone(String),
}

pub(crate) struct Frame {
    topic: Topic,
    len: usize,
    bytes: [u8; MAX_BYTES],
}

/// A publishing port of any topic, fed with bytes.
trait Sink {
    /// `false` if the bytes are not a sample of the topic.
    fn publish(&self, bytes: &[u8]) -> Result<bool, BusError>;
    fn subscribers(&self) -> usize;
}

impl<T: Wire> Sink for Outbox<T> {
    fn publish(&self, bytes: &[u8]) -> Result<bool, BusError> {
        match wire::from_bytes::<T>(bytes) {
            Some(sample) => self.send(&sample).map(|_| true),
            None => Ok(false),
        }
    }

    fn subscribers(&self) -> usize {
        self.subscriber_count()
    }
}

fn open_sink(bus: &Bus, topic: Topic) -> Result<Box<dyn Sink>, BusError> {
    Ok(match topic {
        Topic::State => Box::new(bus.outbox::<StateSample>()?),
        Topic::Command => Box::new(bus.outbox::<CommandSample>()?),
        Topic::Gains => Box::new(bus.outbox::<GainsSample>()?),
        Topic::Episode => Box::new(bus.outbox::<EpisodeSample>()?),
        Topic::Job => Box::new(bus.outbox::<JobSample>()?),
        Topic::Candidates => Box::new(bus.outbox::<CandidateSample>()?),
        Topic::Fitness => Box::new(bus.outbox::<FitnessSample>()?),
    })
}

type Sinks = [Option<Box<dyn Sink>>; 7];

/// A node standing in for a process of the other host.
struct Proxy {
    name: String,
    sinks: Sinks,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    // Dropped last: the node outlives its ports.
    _bus: Bus,
}

/// The publishing thread's state.
struct Inlet<'a> {
    config: &'a BridgeConfig,
    spec: Spec,
    session: &'a zenoh::Session,
    shared: &'a Arc<Shared>,
    main: Sinks,
    proxies: Vec<Proxy>,
    /// Threads of closed proxies, joined once they end.
    leaving: Vec<JoinHandle<()>>,
    /// The last latest-value sample published per topic, so a repeat is not published again.
    last: [Option<Vec<u8>>; 7],
    proxies_opened: u64,
    _main_bus: Bus,
}

impl<'a> Inlet<'a> {
    fn open(
        config: &'a BridgeConfig,
        session: &'a zenoh::Session,
        shared: &'a Arc<Shared>,
    ) -> Result<Inlet<'a>, BridgeError> {
        let spec = config.side.spec();
        let bus = Bus::open(&config.domain, MAIN_NODE)?;
        let mut main: Sinks = Default::default();
        for r in spec.into.iter().filter(|r| r.host == Host::Main) {
            main[topic_index(r.topic)] = Some(open_sink(&bus, r.topic)?);
        }
        Ok(Inlet {
            config,
            spec,
            session,
            shared,
            main,
            proxies: Vec::new(),
            leaving: Vec::new(),
            last: Default::default(),
            proxies_opened: 0,
            _main_bus: bus,
        })
    }

    fn run(&mut self, inbound: &Receiver<Inbound>) -> Result<(), BridgeError> {
        while !self.shared.stopping() {
            match inbound.recv_timeout(POLL) {
                Ok(Inbound::Sample(frame)) => self.deliver(&frame)?,
                Ok(Inbound::Appeared(name)) => self.open_proxy(name)?,
                Ok(Inbound::Gone(name)) => self.close_proxy(&name),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            for r in self.spec.into.iter().filter(|r| r.required) {
                let i = topic_index(r.topic);
                if let Some(sink) = &self.main[i] {
                    self.shared.peers[i].store(sink.subscribers(), Ordering::Relaxed);
                }
            }
            self.leaving.retain(|t| !t.is_finished());
        }
        Ok(())
    }

    fn deliver(&mut self, frame: &Frame) -> Result<(), BridgeError> {
        let i = topic_index(frame.topic);
        let bytes = &frame.bytes[..frame.len];
        if wire::is_latest_value(frame.topic) {
            if self.last[i].as_deref() == Some(bytes) {
                self.shared.dropped.add(frame.topic);
                return Ok(());
            }
            self.last[i] = Some(bytes.to_vec());
        }
        let mut published = false;
        let mut malformed = false;
        let sinks = self
            .main
            .get(i)
            .into_iter()
            .chain(self.proxies.iter().map(|p| &p.sinks[i]));
        for sink in sinks.flatten() {
            if sink.publish(bytes)? {
                published = true;
            } else {
                malformed = true;
            }
        }
        if published && !malformed {
            self.shared.published.add(frame.topic);
        } else {
            self.shared.dropped.add(frame.topic);
        }
        Ok(())
    }

    fn open_proxy(&mut self, name: String) -> Result<(), BridgeError> {
        if self.proxies.iter().any(|p| p.name == name) {
            return Ok(());
        }
        let bus = Bus::open(&self.config.domain, &name)?;
        let mut sinks: Sinks = Default::default();
        for r in self.spec.into.iter().filter(|r| r.host == Host::Proxy) {
            sinks[topic_index(r.topic)] = Some(open_sink(&bus, r.topic)?);
        }
        let stop = Arc::new(AtomicBool::new(false));
        let threads = self
            .spec
            .out
            .iter()
            .filter(|r| r.host == Host::Proxy)
            .map(|r| spawn_out(r.topic, self.out(r.topic, &name, Arc::clone(&stop), false)))
            .collect();
        rt::say!("quadloop-bridge: {name} is on the other host; standing in for it");
        self.proxies.push(Proxy {
            name,
            sinks,
            stop,
            threads,
            _bus: bus,
        });
        self.proxies_opened += 1;
        Ok(())
    }

    fn close_proxy(&mut self, name: &str) {
        let Some(i) = self.proxies.iter().position(|p| p.name == name) else {
            return;
        };
        let mut proxy = self.proxies.remove(i);
        proxy.stop.store(true, Ordering::Relaxed);
        self.leaving.append(&mut proxy.threads);
        rt::say!("quadloop-bridge: {name} left the other host (or the link); its proxy leaves");
    }

    fn out(&self, topic: Topic, node: &str, stop: Arc<AtomicBool>, count_peers: bool) -> Out {
        Out {
            domain: self.config.domain.clone(),
            node: node.to_string(),
            key: self.config.link.data_key(topic),
            session: self.session.clone(),
            stop,
            shared: Arc::clone(self.shared),
            count_peers,
        }
    }

    fn close(mut self) {
        for p in &mut self.proxies {
            p.stop.store(true, Ordering::Relaxed);
            self.leaving.append(&mut p.threads);
        }
        for t in self.leaving.drain(..) {
            let _ = t.join();
        }
    }
}

/// Subscribes to each incoming topic on the link; samples go to the channel.
fn subscribe_samples(
    link: &LinkConfig,
    spec: &Spec,
    session: &zenoh::Session,
    inbound: &SyncSender<Inbound>,
    shared: &Arc<Shared>,
) -> Result<Vec<zenoh::pubsub::Subscriber<()>>, BridgeError> {
    let mut subscribers = Vec::new();
    for r in spec.into {
        let topic = r.topic;
        let (tx, shared) = (inbound.clone(), Arc::clone(shared));
        let key = link.data_key(topic);
        let size = wire::size_of_topic(topic);
        let subscriber = session
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                let payload = sample.payload().to_bytes();
                if payload.len() != size {
                    shared.dropped.add(topic);
                    return;
                }
                let mut frame = Frame {
                    topic,
                    len: size,
                    bytes: [0; MAX_BYTES],
                };
                frame.bytes[..size].copy_from_slice(&payload);
                if tx.try_send(Inbound::Sample(frame)).is_err() {
                    shared.dropped.add(topic);
                }
            })
            .wait()
            .map_err(BridgeError::zenoh(format!("subscribing to {key}")))?;
        subscribers.push(subscriber);
    }
    Ok(subscribers)
}

/// Near side: follows the other host's announced processes.
fn follow_remote_nodes(
    link: &LinkConfig,
    names: Names,
    session: &zenoh::Session,
    inbound: &SyncSender<Inbound>,
) -> Result<zenoh::pubsub::Subscriber<()>, BridgeError> {
    let (tx, link_name) = (inbound.clone(), link.clone());
    session
        .liveliness()
        .declare_subscriber(link.nodes_key())
        .history(true)
        .callback(move |sample| {
            let Some(name) = link_name.node_of_key(sample.key_expr().as_str()) else {
                return;
            };
            if !names.matches(name) {
                return;
            }
            let event = match sample.kind() {
                zenoh::sample::SampleKind::Put => Inbound::Appeared(name.to_string()),
                zenoh::sample::SampleKind::Delete => Inbound::Gone(name.to_string()),
            };
            // Presence must not be lost: wait for room (the channel drains continuously).
            let _ = tx.send(event);
        })
        .wait()
        .map_err(BridgeError::zenoh("following the other host's processes"))
}

/// Relays `config.domain`'s topics over the link until `stop` is set (SIGINT, SIGTERM) or a
/// thread fails.
pub fn run(config: &BridgeConfig, stop: &Arc<AtomicBool>) -> Result<BridgeReport, BridgeError> {
    config.link.validate()?;
    let spec = config.side.spec();
    let session = crate::link::open(&config.link)?;
    // Zenoh retries an endpoint that does not answer without a word: name what it tries, so
    // that a bridge that hears nothing says where it was looking.
    for endpoint in &config.link.listen {
        rt::say!("quadloop-bridge: listening on {endpoint}");
    }
    for endpoint in &config.link.connect {
        rt::say!(
            "quadloop-bridge: connecting to {endpoint} (tried again every {} ms until it answers)",
            config.link.retry_ms
        );
    }
    let shared = Arc::new(Shared {
        sent: Counters::default(),
        published: Counters::default(),
        dropped: Counters::default(),
        peers: Default::default(),
        stop: Arc::clone(stop),
        error: Mutex::new(None),
    });
    let (tx, rx) = sync_channel(CHANNEL_DEPTH);
    let result = (|| {
        let mut inlet = Inlet::open(config, &session, &shared)?;
        let subscribers = subscribe_samples(&config.link, &spec, &session, &tx, &shared)?;
        let follower = spec
            .mirror
            .map(|names| follow_remote_nodes(&config.link, names, &session, &tx))
            .transpose()?;
        let mut threads: Vec<JoinHandle<()>> = spec
            .out
            .iter()
            .filter(|r| r.host == Host::Main)
            .map(|r| {
                spawn_out(
                    r.topic,
                    inlet.out(r.topic, MAIN_NODE, Arc::clone(stop), r.required),
                )
            })
            .collect();
        if let Some(names) = spec.announce {
            threads.push(crate::presence::spawn_announcer(
                config, names, &spec, &session, &shared,
            ));
        }
        let ran = inlet.run(&rx);
        stop.store(true, Ordering::Relaxed);
        drop(follower);
        drop(subscribers);
        for t in threads {
            let _ = t.join();
        }
        let proxies = inlet.proxies_opened;
        inlet.close();
        ran.map(|()| proxies)
    })();
    stop.store(true, Ordering::Relaxed);
    let _ = session.close().wait();
    let proxies = result?;
    if let Some(e) = shared
        .error
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .take()
    {
        return Err(e);
    }
    Ok(BridgeReport {
        sent: shared.sent.read(),
        published: shared.published.read(),
        dropped: shared.dropped.read(),
        proxies,
    })
}
