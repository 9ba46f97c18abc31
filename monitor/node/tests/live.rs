//! A flight fed to the monitor over the bus (the test is the plant and the controller): the
//! live view serves `/state` to a WebSocket viewer while it flies, and `flight.mcap` and
//! `samples.csv` hold every paired period.

use std::net::TcpListener;
use std::sync::atomic::AtomicBool;

use bus::payload::state_flags;
use bus::{Bus, CommandSample, Domain, StateSample};
use flightlog::Record;
use monitor_node::MonitorConfig;
use tungstenite::Message;
use tungstenite::client::IntoClientRequest;

const PERIODS: u64 = 1500;
const DT_S: f64 = 0.002;

/// The `(field, raw value)` of a protobuf message: varints as they are, fixed32/fixed64 as bits.
fn fields(b: &[u8]) -> Vec<(u64, u64)> {
    let varint = |i: &mut usize| {
        let (mut v, mut shift) = (0u64, 0);
        loop {
            let byte = b[*i];
            *i += 1;
            v |= u64::from(byte & 0x7f) << shift;
            if byte & 0x80 == 0 {
                return v;
            }
            shift += 7;
        }
    };
    let (mut out, mut i) = (Vec::new(), 0);
    while i < b.len() {
        let key = varint(&mut i);
        let value = match key & 7 {
            0 => varint(&mut i),
            1 => {
                i += 8;
                u64::from_le_bytes(b[i - 8..i].try_into().unwrap())
            }
            5 => {
                i += 4;
                u64::from(u32::from_le_bytes(b[i - 4..i].try_into().unwrap()))
            }
            2 => {
                let n = varint(&mut i) as usize;
                i += n;
                n as u64
            }
            t => panic!("wire type {t}"),
        };
        out.push((key >> 3, value));
    }
    out
}

fn field(b: &[u8], n: u64) -> Option<u64> {
    fields(b).into_iter().find(|f| f.0 == n).map(|f| f.1)
}

fn position(tick: u64) -> [f64; 3] {
    let t = tick as f64 * DT_S;
    [1.0 - t.cos(), t.sin(), t]
}

#[test]
fn a_viewer_sees_the_flight_live_and_the_mcap_holds_every_period() {
    let domain = Domain::new(&format!("tlive{}", std::process::id())).unwrap();
    let out = tempfile::tempdir().unwrap();
    // A free loopback port for the live view.
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let config = MonitorConfig {
        domain: domain.clone(),
        out_dir: out.path().to_path_buf(),
        status_every: None,
        record: Record::Both,
        foxglove: Some(format!("127.0.0.1:{port}")),
        expect_faults: false,
        max_miss_rate: None,
    };
    let monitor = std::thread::spawn(move || {
        let stop = AtomicBool::new(false);
        monitor_node::run(&config, &stop)
    });

    let plant = Bus::open(&domain, "plant").unwrap();
    let controller = Bus::open(&domain, "controller").unwrap();
    let states = plant.outbox::<StateSample>().unwrap();
    let commands = controller.outbox::<CommandSample>().unwrap();
    let deadline = rt::now_ns() + 10_000_000_000;
    while states.subscriber_count() == 0 || commands.subscriber_count() == 0 {
        assert!(rt::now_ns() < deadline, "the monitor never subscribed");
        std::thread::yield_now();
    }

    // The viewer: asks for the protocol, subscribes to /state, counts what it receives.
    let mut request = format!("ws://127.0.0.1:{port}")
        .into_client_request()
        .unwrap();
    request.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        flightlog::live::SUBPROTOCOL.parse().unwrap(),
    );
    let (mut ws, response) = loop {
        match tungstenite::connect(request.clone()) {
            Ok(c) => break c,
            Err(_) if rt::now_ns() < deadline => std::thread::yield_now(),
            Err(e) => panic!("the live view never listened: {e}"),
        }
    };
    assert_eq!(
        response.headers()["Sec-WebSocket-Protocol"],
        flightlog::live::SUBPROTOCOL
    );
    let text = |m: Message| m.into_text().unwrap().to_string();
    let info: serde_json::Value = serde_json::from_str(&text(ws.read().unwrap())).unwrap();
    assert_eq!(info["op"], "serverInfo");
    let advertise: serde_json::Value = serde_json::from_str(&text(ws.read().unwrap())).unwrap();
    assert_eq!(advertise["op"], "advertise");
    let state_channel = advertise["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/state")
        .expect("/state is advertised");
    assert_eq!(state_channel["schemaEncoding"], "protobuf");
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [{"id": 7, "channelId": state_channel["id"]}],
    });
    ws.send(Message::Text(subscribe.to_string().into()))
        .unwrap();
    let viewer = std::thread::spawn(move || {
        let mut ticks = Vec::new();
        while let Ok(m) = ws.read() {
            if let Message::Binary(b) = m {
                assert_eq!(b[0], 1, "messageData");
                assert_eq!(u32::from_le_bytes(b[1..5].try_into().unwrap()), 7);
                // QuadState's field 2 is the tick (0, the default, is left out).
                ticks.push(field(&b[13..], 2).unwrap_or(0));
            }
        }
        ticks
    });

    let run_id = 42;
    let start = rt::now_ns();
    for tick in 0..=PERIODS {
        rt::sleep_until_ns(start + tick * 2_000_000);
        let mut s = StateSample::default();
        s.header.seq = tick;
        s.header.run_id = run_id;
        s.header.tick = tick;
        s.header.sim_time_s = tick as f64 * DT_S;
        s.header.dt_s = DT_S;
        s.header.publish_stamp_ns = rt::now_ns();
        s.body.position_m = position(tick);
        s.body.attitude = [1.0, 0.0, 0.0, 0.0];
        if tick == PERIODS {
            s.header.flags = state_flags::END_OF_RUN;
        }
        states.send(&s).unwrap();
        if tick == PERIODS {
            break;
        }
        let mut c = CommandSample::default();
        c.header.seq = tick;
        c.header.state_seq = tick;
        c.header.state_tick = tick;
        c.header.state_stamp_ns = s.header.publish_stamp_ns;
        c.header.run_id = run_id;
        c.header.publish_stamp_ns = rt::now_ns();
        c.body.u = [9.81, 0.0, 0.0, 0.0];
        c.body.reference_position_m = position(tick);
        c.body.attitude_setpoint = [1.0, 0.0, 0.0, 0.0];
        commands.send(&c).unwrap();
    }
    let finished = monitor.join().unwrap().expect("the monitor's run");
    let live_ticks = viewer.join().unwrap();
    drop((states, commands, plant, controller));
    let left = bus::cleanup::remove_leftovers(&domain).unwrap();

    let s = &finished.summary;
    assert_eq!(s.csv_rows, PERIODS, "every period paired and written");
    assert_eq!(s.csv_rows_dropped, 0);
    for topic in [
        "/state",
        "/command",
        "/reference",
        "/attitude_setpoint",
        "/loop",
    ] {
        assert_eq!(s.mcap_messages[topic], PERIODS, "{topic}");
    }
    assert_eq!(s.live.viewers, 1);
    assert!(
        live_ticks.len() >= 100,
        "the viewer received {} states during the flight",
        live_ticks.len()
    );
    assert_eq!(
        s.live.sent,
        live_ticks.len() as u64,
        "what was queued was delivered"
    );
    assert!(
        live_ticks.windows(2).all(|w| w[0] < w[1]),
        "the viewer's states come in order"
    );

    // The file, read back with the mcap crate's reader.
    let bytes = std::fs::read(finished.dir.join("flight.mcap")).unwrap();
    let mut state_x = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/state" {
            // Field 6 is x_m, a float.
            state_x.push(f32::from_bits(field(&m.data, 6).unwrap_or(0) as u32));
        }
    }
    assert_eq!(state_x.len() as u64, PERIODS);
    for (tick, x) in state_x.iter().enumerate().skip(1) {
        assert_eq!(*x, position(tick as u64)[0] as f32, "x at tick {tick}");
    }
    assert_eq!(left.alive_nodes, 0);
    assert!(
        left.remaining_files.is_empty(),
        "{:?}",
        left.remaining_files
    );
}
