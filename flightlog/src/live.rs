//! The live view: the log's channels over Foxglove's WebSocket protocol
//! (`foxglove.websocket.v1`: `serverInfo`, `advertise`, `subscribe`/`unsubscribe`, binary
//! `messageData`), the subset a viewer needs to plot and show a live flight.
//!
//! The writer thread [`publish`](LiveServer::publish)es without waiting: each viewer has its own
//! queue and thread, and a viewer that reads slower than the flight loses the messages its full
//! queue cannot take, counted in [`LiveStats::dropped`].

use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use tungstenite::handshake::server::{Request, Response};
use tungstenite::{Message, WebSocket};

use crate::FlightLogError;
use crate::Frame;
use crate::mcap_log::LogClock;
use crate::schema::{Channel, Encoder};

/// The protocol a viewer must ask for.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Messages a viewer may be behind (about a second of a 2 ms loop's five channels).
const CLIENT_QUEUE: usize = 4096;
/// How long a viewer's thread waits for its viewer's requests before it sends what is queued.
const READ_WAIT: Duration = Duration::from_millis(10);
/// How often the acceptor looks for a stop.
const ACCEPT_POLL: Duration = Duration::from_millis(50);

/// What the live view served.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LiveStats {
    /// Viewers that connected.
    pub viewers: u64,
    /// Messages queued for viewers.
    pub sent: u64,
    /// Messages a viewer's full queue could not take.
    pub dropped: u64,
}

struct Viewer {
    queue: SyncSender<Vec<u8>>,
    /// The viewer's subscription id for each channel, if it subscribed.
    subscriptions: Arc<Mutex<[Option<u32>; Channel::ALL.len()]>>,
    thread: JoinHandle<()>,
}

#[derive(Default)]
struct Shared {
    stop: AtomicBool,
    viewers: Mutex<Vec<Viewer>>,
    connected: AtomicU64,
}

/// A listening live view.
pub struct LiveServer {
    shared: Arc<Shared>,
    acceptor: Option<JoinHandle<()>>,
    addr: SocketAddr,
    encoder: Encoder,
    buf: Vec<u8>,
    clock: LogClock,
    sent: u64,
    dropped: u64,
}

impl LiveServer {
    /// Listens on `addr` (`host:port`; port 0 picks one) and accepts viewers from its own thread.
    pub fn start(addr: &str) -> Result<LiveServer, FlightLogError> {
        let listen_err = |source| FlightLogError::Listen {
            addr: addr.to_string(),
            source,
        };
        let listener = TcpListener::bind(addr).map_err(listen_err)?;
        listener.set_nonblocking(true).map_err(listen_err)?;
        let local = listener.local_addr().map_err(listen_err)?;
        let shared = Arc::new(Shared::default());
        let acceptor = {
            let shared = shared.clone();
            std::thread::Builder::new()
                .name("foxglove-accept".into())
                .spawn(move || accept(listener, &shared))
                .map_err(listen_err)?
        };
        Ok(LiveServer {
            shared,
            acceptor: Some(acceptor),
            addr: local,
            encoder: Encoder::default(),
            buf: Vec::with_capacity(512),
            clock: LogClock::default(),
            sent: 0,
            dropped: 0,
        })
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Queues the messages of `frame` for every viewer subscribed to their channels, at
    /// `log_time_ns` (the MCAP file's, or the server's own from the simulated time).
    pub fn publish(&mut self, frame: &Frame, log_time_ns: Option<u64>) {
        let log_time = log_time_ns.unwrap_or_else(|| self.clock.at(frame.sim_time_s));
        let viewers = self
            .shared
            .viewers
            .lock()
            .expect("no viewer thread holds it");
        if viewers.is_empty() {
            return;
        }
        let (sent, dropped) = (&mut self.sent, &mut self.dropped);
        self.encoder
            .encode(frame, log_time, &mut self.buf, |channel, bytes| {
                for v in viewers.iter() {
                    let Some(id) = v.subscriptions.lock().expect("short hold")[channel as usize]
                    else {
                        continue;
                    };
                    let mut m = Vec::with_capacity(13 + bytes.len());
                    m.push(1); // messageData
                    m.extend_from_slice(&id.to_le_bytes());
                    m.extend_from_slice(&log_time.to_le_bytes());
                    m.extend_from_slice(bytes);
                    match v.queue.try_send(m) {
                        Ok(()) => *sent += 1,
                        Err(TrySendError::Full(_)) => *dropped += 1,
                        Err(TrySendError::Disconnected(_)) => {}
                    }
                }
            });
    }

    /// Closes every viewer and the listener; returns what was served.
    pub fn stop(mut self) -> LiveStats {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(a) = self.acceptor.take() {
            let _ = a.join();
        }
        let viewers = std::mem::take(&mut *self.shared.viewers.lock().expect("not poisoned"));
        for v in viewers {
            drop(v.queue);
            let _ = v.thread.join();
        }
        LiveStats {
            viewers: self.shared.connected.load(Ordering::Relaxed),
            sent: self.sent,
            dropped: self.dropped,
        }
    }
}

fn accept(listener: TcpListener, shared: &Arc<Shared>) {
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let (queue, rx) = sync_channel(CLIENT_QUEUE);
                let subscriptions = Arc::new(Mutex::new([None; Channel::ALL.len()]));
                let thread = {
                    let (shared, subscriptions) = (shared.clone(), subscriptions.clone());
                    std::thread::Builder::new()
                        .name("foxglove-viewer".into())
                        .spawn(move || serve(stream, &shared, &subscriptions, &rx))
                };
                if let Ok(thread) = thread {
                    shared.connected.fetch_add(1, Ordering::Relaxed);
                    shared.viewers.lock().expect("not poisoned").push(Viewer {
                        queue,
                        subscriptions,
                        thread,
                    });
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => std::thread::sleep(ACCEPT_POLL),
            Err(_) => std::thread::sleep(ACCEPT_POLL),
        }
    }
}

/// Answers the handshake with the subprotocol when the viewer asks for it.
#[allow(clippy::result_large_err)] // tungstenite's callback signature
fn agree(
    request: &Request,
    mut response: Response,
) -> Result<Response, tungstenite::handshake::server::ErrorResponse> {
    let asks = request
        .headers()
        .get_all("Sec-WebSocket-Protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .any(|v| v.split(',').any(|p| p.trim() == SUBPROTOCOL));
    if asks {
        response.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            SUBPROTOCOL.parse().expect("a valid header value"),
        );
    }
    Ok(response)
}

fn serve(
    stream: TcpStream,
    shared: &Shared,
    subscriptions: &Mutex<[Option<u32>; Channel::ALL.len()]>,
    queue: &Receiver<Vec<u8>>,
) {
    if stream.set_nonblocking(false).is_err()
        || stream
            .set_read_timeout(Some(Duration::from_secs(2)))
            .is_err()
    {
        return;
    }
    let Ok(mut ws) = tungstenite::accept_hdr(stream, agree) else {
        return;
    };
    if ws.get_ref().set_read_timeout(Some(READ_WAIT)).is_err() || hello(&mut ws).is_err() {
        return;
    }
    while !shared.stop.load(Ordering::Relaxed) {
        match ws.read() {
            Ok(Message::Text(text)) => request(text.as_str(), subscriptions),
            Ok(Message::Close(_)) => break,
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => break,
        }
        loop {
            match queue.try_recv() {
                Ok(m) => {
                    if ws.write(Message::Binary(m.into())).is_err() {
                        return;
                    }
                }
                Err(std::sync::mpsc::TryRecvError::Empty) => break,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => {
                    let _ = ws.close(None);
                    let _ = ws.flush();
                    return;
                }
            }
        }
        if ws.flush().is_err() {
            break;
        }
    }
    let _ = ws.close(None);
    let _ = ws.flush();
}

/// `serverInfo` and the `advertise` of every channel.
fn hello(ws: &mut WebSocket<TcpStream>) -> tungstenite::Result<()> {
    let info = serde_json::json!({
        "op": "serverInfo",
        "name": "quadloop monitor",
        "capabilities": [],
        "supportedEncodings": [],
        "metadata": {},
        "sessionId": format!("{}", std::process::id()),
    });
    ws.send(Message::Text(info.to_string().into()))?;
    let channels: Vec<_> = Channel::ALL
        .iter()
        .map(|c| {
            let schema = c.schema();
            serde_json::json!({
                "id": *c as u32,
                "topic": c.topic(),
                "encoding": "protobuf",
                "schemaName": schema.name,
                "schema": base64(&schema.data),
                "schemaEncoding": "protobuf",
            })
        })
        .collect();
    let advertise = serde_json::json!({"op": "advertise", "channels": channels});
    ws.send(Message::Text(advertise.to_string().into()))
}

/// Applies a viewer's `subscribe` or `unsubscribe`; ignores what it does not understand.
fn request(text: &str, subscriptions: &Mutex<[Option<u32>; Channel::ALL.len()]>) {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(text) else {
        return;
    };
    let mut subs = subscriptions.lock().expect("short hold");
    match v["op"].as_str() {
        Some("subscribe") => {
            for s in v["subscriptions"].as_array().into_iter().flatten() {
                if let (Some(id), Some(channel)) = (s["id"].as_u64(), s["channelId"].as_u64())
                    && let Some(slot) = subs.get_mut(channel as usize)
                {
                    *slot = Some(id as u32);
                }
            }
        }
        Some("unsubscribe") => {
            for id in v["subscriptionIds"].as_array().into_iter().flatten() {
                for slot in subs.iter_mut() {
                    if id.as_u64().is_some_and(|id| *slot == Some(id as u32)) {
                        *slot = None;
                    }
                }
            }
        }
        _ => {}
    }
}

/// Standard base64 with padding (the protocol sends binary schemas so).
fn base64(data: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    for chunk in data.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = u32::from(b[0]) << 16 | u32::from(b[1]) << 8 | u32::from(b[2]);
        for i in 0..4 {
            if i <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * i) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn base64_matches_the_rfc_examples() {
        for (plain, coded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(super::base64(plain.as_bytes()), coded);
        }
    }
}
