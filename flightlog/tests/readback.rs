//! An offline episode's `.mcap`, read back with the `mcap` crate's reader and a protobuf wire
//! decoder written here from the spec (not the encoder's code): every period is there once per
//! channel, with the trace's values.

use std::collections::BTreeMap;

use controller::{ControllerKind, Gains};
use flightlog::McapLog;
use flightlog::schema::{BODY_FRAME, WORLD_FRAME};
use runner::trace::Trace;

/// Field number -> the field's raw values (varint as u64, fixed32/fixed64 as bits, bytes).
#[derive(Debug, Default)]
struct Fields(BTreeMap<u32, Vec<Wire>>);

#[derive(Debug, Clone)]
enum Wire {
    Varint(u64),
    Fixed64(u64),
    Bytes(Vec<u8>),
    Fixed32(u32),
}

fn varint(b: &[u8], i: &mut usize) -> u64 {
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
}

fn decode(b: &[u8]) -> Fields {
    let mut fields = Fields::default();
    let mut i = 0;
    while i < b.len() {
        let key = varint(b, &mut i);
        let value = match key & 7 {
            0 => Wire::Varint(varint(b, &mut i)),
            1 => {
                i += 8;
                Wire::Fixed64(u64::from_le_bytes(b[i - 8..i].try_into().unwrap()))
            }
            2 => {
                let n = varint(b, &mut i) as usize;
                i += n;
                Wire::Bytes(b[i - n..i].to_vec())
            }
            5 => {
                i += 4;
                Wire::Fixed32(u32::from_le_bytes(b[i - 4..i].try_into().unwrap()))
            }
            t => panic!("wire type {t}"),
        };
        fields.0.entry((key >> 3) as u32).or_default().push(value);
    }
    fields
}

impl Fields {
    /// A `float` field (proto3 leaves zeros out).
    fn f32(&self, n: u32) -> f32 {
        match self.0.get(&n).map(|v| &v[0]) {
            Some(Wire::Fixed32(bits)) => f32::from_bits(*bits),
            None => 0.0,
            other => panic!("field {n}: {other:?}"),
        }
    }
    fn f64(&self, n: u32) -> f64 {
        match self.0.get(&n).map(|v| &v[0]) {
            Some(Wire::Fixed64(bits)) => f64::from_bits(*bits),
            None => 0.0,
            other => panic!("field {n}: {other:?}"),
        }
    }
    fn u64(&self, n: u32) -> u64 {
        match self.0.get(&n).map(|v| &v[0]) {
            Some(Wire::Varint(v)) => *v,
            None => 0,
            other => panic!("field {n}: {other:?}"),
        }
    }
    fn bytes(&self, n: u32) -> Vec<u8> {
        match self.0.get(&n).map(|v| &v[0]) {
            Some(Wire::Bytes(v)) => v.clone(),
            None => Vec::new(),
            other => panic!("field {n}: {other:?}"),
        }
    }
    /// A `repeated float`, packed or not (a reader must take both).
    fn packed_f32(&self, n: u32) -> Vec<f32> {
        let mut out = Vec::new();
        for w in self.0.get(&n).into_iter().flatten() {
            match w {
                Wire::Fixed32(bits) => out.push(f32::from_bits(*bits)),
                Wire::Bytes(b) => out.extend(
                    b.chunks(4)
                        .map(|c| f32::from_le_bytes(c.try_into().unwrap())),
                ),
                other => panic!("field {n}: {other:?}"),
            }
        }
        out
    }
}

fn close_f32(got: f32, want: f64) -> bool {
    got == want as f32
}

#[test]
fn an_episode_reads_back_channel_by_channel() {
    let scenario = scenario::Scenario::builtin("nominal")
        .unwrap()
        .with_duration(4.0)
        .unwrap();
    let mut trace = Trace::with_capacity(scenario.steps());
    runner::fly(
        &scenario,
        &Gains::load(ControllerKind::Astsmc, None).unwrap(),
        &mut trace,
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("episode.mcap");
    let stats = McapLog::write_trace(&path, &trace, scenario.dt_s, &[("source", "test")]).unwrap();
    let rows = trace.rows.len() as u64;
    let counts: BTreeMap<_, _> = stats.messages.iter().copied().collect();
    assert_eq!(counts["/state"], rows);
    assert_eq!(counts["/command"], rows);
    assert_eq!(counts["/reference"], rows);
    assert_eq!(counts["/attitude_setpoint"], rows);
    assert_eq!(
        counts["/tf"],
        rows.div_ceil(flightlog::schema::POSE_EVERY_TICKS)
    );
    assert!(
        !counts.contains_key("/loop"),
        "an offline episode has no loop"
    );

    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let stats_record = summary.stats.expect("statistics");
    assert_eq!(
        stats_record.message_count,
        stats.messages.iter().map(|m| m.1).sum::<u64>()
    );
    assert!(
        summary
            .chunk_indexes
            .iter()
            .all(|c| c.compression == "zstd"),
        "every chunk is zstd"
    );

    let mut seen: BTreeMap<String, u64> = BTreeMap::new();
    let mut last_log_time = 0;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let m = message.unwrap();
        let topic = m.channel.topic.clone();
        let i = *seen.get(&topic).unwrap_or(&0) as usize;
        *seen.entry(topic.clone()).or_default() += 1;
        assert_eq!(m.channel.message_encoding, "protobuf");
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "protobuf");
        let f = decode(&m.data);
        match topic.as_str() {
            "/state" => {
                assert!(m.log_time >= last_log_time, "log times increase");
                last_log_time = m.log_time;
                let r = &trace.rows[i];
                assert_eq!(f.f64(1), r.t_s);
                assert_eq!(m.log_time, (r.t_s * 1e9).round() as u64);
                assert_eq!(f.u64(2), i as u64, "tick");
                assert!(close_f32(f.f32(6), r.state.position_m.x));
                assert!(close_f32(f.f32(7), r.state.position_m.y));
                assert!(close_f32(f.f32(8), r.state.position_m.z));
                assert!(close_f32(f.f32(12), r.state.attitude.w));
                assert!(close_f32(f.f32(22), r.state.rotor_speed_rad_s.w));
            }
            "/command" => {
                let r = &trace.rows[i];
                for k in 0..4 {
                    assert!(close_f32(f.f32(3 + k as u32), r.command[k]));
                }
                let t = r.telemetry.expect("the ASTSMC has telemetry");
                let sigma = f.packed_f32(7);
                assert_eq!(sigma.len(), 6);
                assert!(sigma.iter().zip(&t.sigma).all(|(g, w)| close_f32(*g, *w)));
                assert_eq!(f.packed_f32(9).len(), 6, "beta");
            }
            "/reference" => {
                let r = &trace.rows[i];
                assert!(close_f32(f.f32(1), r.reference_m.x));
                assert!(close_f32(f.f32(3), r.reference_m.z));
                assert!(close_f32(f.f32(5), r.error.position_m.norm()));
            }
            "/attitude_setpoint" => {
                let r = &trace.rows[i];
                assert!(close_f32(f.f32(1), r.setpoint.w));
                assert!(close_f32(f.f32(4), r.setpoint.k));
            }
            "/tf" => {
                assert_eq!(schema.name, "foxglove.FrameTransform");
                let r = &trace.rows[i * flightlog::schema::POSE_EVERY_TICKS as usize];
                assert_eq!(f.bytes(2), WORLD_FRAME.as_bytes());
                assert_eq!(f.bytes(3), BODY_FRAME.as_bytes());
                let translation = decode(&f.bytes(4));
                assert_eq!(translation.f64(1), r.state.position_m.x);
                assert_eq!(translation.f64(3), r.state.position_m.z);
                let rotation = decode(&f.bytes(5));
                assert_eq!(rotation.f64(4), r.state.attitude.w);
            }
            "/pose" => assert_eq!(schema.name, "foxglove.PoseInFrame"),
            other => panic!("unexpected channel {other}"),
        }
    }
    assert_eq!(seen.into_iter().collect::<Vec<_>>().len(), 6);
    if let Some(out) = std::env::var_os("FLIGHTLOG_KEEP") {
        std::fs::copy(&path, out).unwrap();
    }
    let csv = dir.path().join("episode.csv");
    trace.write_csv(&csv).unwrap();
    let csv_bytes = std::fs::metadata(&csv).unwrap().len();
    let per_hour = |b: u64| b as f64 / scenario.duration_s * 3600.0 / 1e6;
    eprintln!(
        "offline {} s: mcap {} B ({:.1} MB/h), csv {} B ({:.1} MB/h)",
        scenario.duration_s,
        stats.bytes,
        per_hour(stats.bytes),
        csv_bytes,
        per_hour(csv_bytes)
    );
    assert!(
        stats.bytes * 4 < csv_bytes,
        "the MCAP is far smaller than the CSV"
    );
}
