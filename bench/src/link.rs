//! The transports under test, one end of each, and the few messages the two sides exchange
//! besides the measured ones. Every transport carries the bus's own samples: the initiator sends
//! a [`StateSample`], the echo answers with a [`CommandSample`] that echoes its `seq` and stamp,
//! as the controller answers the plant.

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{self, UnixDatagram};
use std::time::Duration;

use bus::payload::state_flags;
use bus::{Bus, CommandSample, Depth, Domain, Inbox, Outbox, Payload, StateSample};
use bus::{WaitStrategy, Waiter};

use crate::error::BenchError;
use crate::wire::{self, Plain};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Transport {
    /// iceoryx2 shared memory, the reader spinning on its subscriber.
    #[value(name = "iceoryx2-poll")]
    IceoryxPoll,
    /// iceoryx2 shared memory, the reader blocking on the topic's event.
    #[value(name = "iceoryx2-event")]
    IceoryxEvent,
    /// Unix domain datagram sockets, blocking receive.
    #[value(name = "unix-datagram")]
    UnixDatagram,
    /// UDP on loopback, blocking receive.
    #[value(name = "udp")]
    Udp,
}

impl Transport {
    pub const ALL: [Transport; 4] = [
        Transport::IceoryxPoll,
        Transport::IceoryxEvent,
        Transport::UnixDatagram,
        Transport::Udp,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Transport::IceoryxPoll => "iceoryx2-poll",
            Transport::IceoryxEvent => "iceoryx2-event",
            Transport::UnixDatagram => "unix-datagram",
            Transport::Udp => "udp",
        }
    }

    /// How an iceoryx2 reader waits: the pipeline's own `bus::Waiter`.
    pub fn strategy(self) -> Option<WaitStrategy> {
        match self {
            Transport::IceoryxPoll => Some(WaitStrategy::Spin),
            Transport::IceoryxEvent => Some(WaitStrategy::Event),
            Transport::UnixDatagram | Transport::Udp => None,
        }
    }
}

/// A side that hears nothing for this long takes its peer for gone.
pub const SILENCE_NS: u64 = 5_000_000_000;

/// `state_seq` of the echo's first command, which says it is ready to answer.
const READY_SEQ: u64 = u64::MAX;

/// The echo's announcement that its end is open.
pub fn ready() -> CommandSample {
    let mut c = CommandSample::default();
    c.header.state_seq = READY_SEQ;
    c
}

fn is_ready(c: &CommandSample) -> bool {
    c.header.state_seq == READY_SEQ
}

/// Ping `seq`, stamped `now_ns`.
pub fn ping(seq: u64, now_ns: u64) -> StateSample {
    let mut s = StateSample::default();
    s.header.seq = seq;
    s.header.tick = seq;
    s.header.publish_stamp_ns = now_ns;
    s.body.attitude = [1.0, 0.0, 0.0, 0.0];
    s
}

/// Tells the echo to finish.
pub fn farewell() -> StateSample {
    let mut s = StateSample::default();
    s.header.flags = state_flags::END_OF_RUN;
    s
}

/// One end of a transport: sends `O`, receives `I`.
pub trait Link<O, I> {
    fn send(&self, sample: &O) -> Result<(), BenchError>;
    /// The next sample, or `None` when `deadline_ns` passes first.
    fn recv(&self, deadline_ns: u64) -> Result<Option<I>, BenchError>;
    /// Housekeeping after an exchange, off the measured path.
    fn tidy(&self) -> Result<(), BenchError> {
        Ok(())
    }
}

/// An iceoryx2 end, opened with the pipeline's own `bus` code.
pub struct IceoryxLink<O: Payload, I: Payload> {
    outbox: Outbox<O>,
    inbox: Inbox<I>,
    waiter: std::cell::RefCell<Waiter>,
    _bus: Bus,
}

impl<O: Payload, I: Payload> IceoryxLink<O, I> {
    pub fn open(
        domain: &Domain,
        node: &str,
        strategy: WaitStrategy,
    ) -> Result<IceoryxLink<O, I>, BenchError> {
        let bus = Bus::open(domain, node)?;
        Ok(IceoryxLink {
            outbox: bus.outbox()?,
            inbox: bus.inbox(Depth::Latest)?,
            waiter: std::cell::RefCell::new(Waiter::new(strategy, 0, 0)),
            _bus: bus,
        })
    }
}

impl<O: Payload, I: Payload> Link<O, I> for IceoryxLink<O, I> {
    #[inline]
    fn send(&self, sample: &O) -> Result<(), BenchError> {
        self.outbox.send(sample)?;
        Ok(())
    }

    #[inline]
    fn recv(&self, deadline_ns: u64) -> Result<Option<I>, BenchError> {
        Ok(self
            .waiter
            .borrow_mut()
            .wait(&self.inbox, deadline_ns, |_| true)?)
    }

    /// A spinning reader leaves the publisher's notifications unread; empty the event socket as
    /// the pipeline does, so it never fills.
    fn tidy(&self) -> Result<(), BenchError> {
        Ok(self.waiter.borrow().tidy(&self.inbox)?)
    }
}

/// The two socket types, behind one face.
pub trait Datagram {
    fn send(&self, bytes: &[u8]) -> io::Result<usize>;
    fn recv(&self, buf: &mut [u8]) -> io::Result<usize>;
}

impl Datagram for UnixDatagram {
    fn send(&self, bytes: &[u8]) -> io::Result<usize> {
        UnixDatagram::send(self, bytes)
    }
    fn recv(&self, buf: &mut [u8]) -> io::Result<usize> {
        UnixDatagram::recv(self, buf)
    }
}

impl Datagram for UdpSocket {
    fn send(&self, bytes: &[u8]) -> io::Result<usize> {
        UdpSocket::send(self, bytes)
    }
    fn recv(&self, buf: &mut [u8]) -> io::Result<usize> {
        UdpSocket::recv(self, buf)
    }
}

/// A connected socket end with a receive timeout of [`SILENCE_NS`]. The timeout is set once:
/// setting it per receive would put a system call on the measured path, so `recv` ignores its
/// deadline.
pub struct SocketLink<S> {
    socket: S,
    transport: Transport,
}

impl<S: Datagram> SocketLink<S> {
    pub fn new(socket: S, transport: Transport) -> SocketLink<S> {
        SocketLink { socket, transport }
    }
}

impl<S: Datagram, O: Plain, I: Plain> Link<O, I> for SocketLink<S> {
    #[inline]
    fn send(&self, sample: &O) -> Result<(), BenchError> {
        self.socket
            .send(wire::bytes(sample))
            .map_err(BenchError::io(format!(
                "{}: sending",
                self.transport.name()
            )))?;
        Ok(())
    }

    #[inline]
    fn recv(&self, _deadline_ns: u64) -> Result<Option<I>, BenchError> {
        let mut buf = [0u8; 512];
        match self.socket.recv(&mut buf) {
            Ok(n) => decode(self.transport, &buf[..n]).map(Some),
            Err(e) if timed_out(&e) => Ok(None),
            Err(e) => Err(BenchError::io(format!(
                "{}: receiving",
                self.transport.name()
            ))(e)),
        }
    }
}

/// A blocking receive that ran into the socket's timeout.
fn timed_out(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
    )
}

fn decode<T: Plain>(transport: Transport, datagram: &[u8]) -> Result<T, BenchError> {
    wire::decode(datagram).ok_or_else(|| BenchError::Protocol {
        transport: transport.name(),
        detail: format!(
            "a datagram of {} bytes, expected {}",
            datagram.len(),
            size_of::<T>()
        ),
    })
}

fn silence() -> Option<Duration> {
    Some(Duration::from_nanos(SILENCE_NS))
}

/// The initiator's Unix socket, bound to an abstract name (nothing to clean up on disk); the
/// name is what the echo is told.
pub fn unix_initiator() -> Result<(UnixDatagram, String), BenchError> {
    let name = format!("quadloop-bench-{}", std::process::id());
    let socket = net::SocketAddr::from_abstract_name(&name)
        .and_then(|addr| UnixDatagram::bind_addr(&addr))
        .and_then(|s| s.set_read_timeout(silence()).map(|()| s))
        .map_err(BenchError::io(
            "unix-datagram: binding the initiator's socket",
        ))?;
    Ok((socket, name))
}

/// The echo's Unix socket, connected to the initiator's `name`.
pub fn unix_echo(name: &str) -> Result<UnixDatagram, BenchError> {
    let own = net::SocketAddr::from_abstract_name(format!("{name}-echo"));
    let peer = net::SocketAddr::from_abstract_name(name);
    own.and_then(|own| UnixDatagram::bind_addr(&own))
        .and_then(|s| peer.and_then(|peer| s.connect_addr(&peer)).map(|()| s))
        .and_then(|s| s.set_read_timeout(silence()).map(|()| s))
        .map_err(BenchError::io("unix-datagram: opening the echo's socket"))
}

/// Waits for the echo's ready message on the initiator's Unix socket and connects to its sender.
pub fn unix_accept(socket: &UnixDatagram) -> Result<(), BenchError> {
    let mut buf = [0u8; 512];
    let received = socket.recv_from(&mut buf);
    let peer = ready_sender(Transport::UnixDatagram, received, &buf)?;
    socket
        .connect_addr(&peer)
        .map_err(BenchError::io("unix-datagram: connecting to the echo"))
}

/// The initiator's UDP socket on loopback and its address, which is what the echo is told.
pub fn udp_initiator() -> Result<(UdpSocket, SocketAddr), BenchError> {
    let socket = UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.set_read_timeout(silence()).map(|()| s))
        .map_err(BenchError::io("udp: binding the initiator's socket"))?;
    let addr = socket
        .local_addr()
        .map_err(BenchError::io("udp: reading the initiator's address"))?;
    Ok((socket, addr))
}

pub fn udp_echo(peer: &str) -> Result<UdpSocket, BenchError> {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.connect(peer).map(|()| s))
        .and_then(|s| s.set_read_timeout(silence()).map(|()| s))
        .map_err(BenchError::io(format!(
            "udp: opening the echo's socket to {peer}"
        )))
}

/// Waits for the echo's ready message on the initiator's UDP socket and connects to its sender.
pub fn udp_accept(socket: &UdpSocket) -> Result<(), BenchError> {
    let mut buf = [0u8; 512];
    let received = socket.recv_from(&mut buf);
    let peer = ready_sender(Transport::Udp, received, &buf)?;
    socket
        .connect(peer)
        .map_err(BenchError::io("udp: connecting to the echo"))
}

/// The sender of the echo's ready message, which `recv_from` put in `buf`.
fn ready_sender<A>(
    transport: Transport,
    received: io::Result<(usize, A)>,
    buf: &[u8],
) -> Result<A, BenchError> {
    match received {
        Ok((n, peer)) => {
            expect_ready(transport, Some(decode(transport, &buf[..n])?))?;
            Ok(peer)
        }
        Err(e) if timed_out(&e) => Err(not_ready(transport)),
        Err(e) => Err(BenchError::io(format!(
            "{}: waiting for the echo",
            transport.name()
        ))(e)),
    }
}

/// Checks that what the echo sent first says it is ready.
pub fn expect_ready(transport: Transport, first: Option<CommandSample>) -> Result<(), BenchError> {
    match first {
        Some(c) if is_ready(&c) => Ok(()),
        Some(c) => Err(BenchError::Protocol {
            transport: transport.name(),
            detail: format!(
                "expected the echo's ready message, got an answer to {}",
                c.header.state_seq
            ),
        }),
        None => Err(not_ready(transport)),
    }
}

fn not_ready(transport: Transport) -> BenchError {
    BenchError::Protocol {
        transport: transport.name(),
        detail: format!(
            "the echo did not report ready within {} s",
            SILENCE_NS / 1_000_000_000
        ),
    }
}
