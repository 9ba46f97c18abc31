//! The flight's logs (`flight.mcap`, `samples.csv`) and its live view, written by their own
//! thread so that the receive loop never waits on the disk or a viewer.

use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use bus::payload::command_flags;

use flightlog::{Frame, LiveServer, LiveStats, LoopFrame, McapLog, McapStats, Telemetry};

use crate::events::Event;
use crate::{MonitorError, Pair, io_error};

/// Rows the receive loop may be ahead of the disk (8 s of a 2 ms loop).
const QUEUE: usize = 4096;
/// The file is flushed at least this often, so a killed monitor leaves all but the last moments.
pub const FLUSH_EVERY: Duration = Duration::from_millis(100);

/// One line of `samples.csv`: a state, its command and the error between them.
pub type Row = Pair;

/// What the receive loop hands the writer thread. A row goes by value: the bounded channel's
/// slots are allocated once, so a row costs the receive loop a copy and no allocation.
#[derive(Debug, Clone)]
#[expect(
    clippy::large_enum_variant,
    reason = "a boxed row is an allocation a period in the receive loop"
)]
enum Entry {
    Row(Row),
    Event(Event),
}

/// Which files the writer thread keeps, and the live view it feeds.
#[derive(Default)]
pub struct RecordTo {
    pub csv: Option<PathBuf>,
    pub mcap: Option<PathBuf>,
    /// `(key, value)` of the MCAP file's `quadloop` metadata record.
    pub metadata: Vec<(String, String)>,
    pub live: Option<LiveServer>,
}

/// What the writer thread wrote.
#[derive(Debug, Clone, Default)]
pub struct Recorded {
    pub rows: u64,
    pub mcap: Option<McapStats>,
    pub live: Option<LiveStats>,
    /// The time plots' columns (`report::PLOT_COLUMNS`), every row.
    pub plot_columns: Vec<Vec<f64>>,
}

/// Sends rows and events to the writer thread; never blocks.
pub struct Recorder {
    sender: Option<SyncSender<Entry>>,
    writer: Option<JoinHandle<Result<Recorded, MonitorError>>>,
    /// Rows and events the writer did not take: the disk fell more than [`QUEUE`] rows behind,
    /// or the writer stopped on an error (which [`finish`](Recorder::finish) returns).
    pub dropped: u64,
}

impl Recorder {
    /// Creates `path` (`samples.csv`) and starts its writer thread.
    pub fn create(path: &Path) -> Result<Recorder, MonitorError> {
        Recorder::start(RecordTo {
            csv: Some(path.to_path_buf()),
            ..RecordTo::default()
        })
    }

    /// Creates the files of `to` and starts the writer thread.
    pub fn start(to: RecordTo) -> Result<Recorder, MonitorError> {
        let csv = match &to.csv {
            Some(path) => {
                let file = File::create(path).map_err(io_error(path))?;
                let mut file = csv::WriterBuilder::new()
                    .has_headers(false)
                    .from_writer(file);
                // The header line goes out at once, so that even a file of no rows names its
                // columns.
                file.write_record(&crate::samples::header())
                    .and_then(|()| Ok(file.flush()?))
                    .map_err(|e| io_error(path)(e.into()))?;
                Some((file, path.clone()))
            }
            None => None,
        };
        let mcap = match &to.mcap {
            Some(path) => {
                let metadata: Vec<(&str, &str)> = to
                    .metadata
                    .iter()
                    .map(|(k, v)| (k.as_str(), v.as_str()))
                    .collect();
                Some(McapLog::create(path, true, &metadata)?)
            }
            None => None,
        };
        let (sender, receiver) = sync_channel(QUEUE);
        let live = to.live;
        let writer = std::thread::Builder::new()
            .name("flight-log".into())
            .spawn(move || write_entries(csv, mcap, live, receiver))
            .map_err(io_error(Path::new("flight-log thread")))?;
        Ok(Recorder {
            sender: Some(sender),
            writer: Some(writer),
            dropped: 0,
        })
    }

    /// Queues a row; counts it in [`dropped`](Recorder::dropped) when the queue is full, or when
    /// the writer has stopped on an error (which [`finish`](Recorder::finish) returns).
    #[inline]
    pub fn push(&mut self, row: Row) {
        self.send(Entry::Row(row));
    }

    /// Records an event on the logs' `/events` channel.
    pub fn event(&mut self, event: &Event) {
        self.send(Entry::Event(event.clone()));
    }

    fn send(&mut self, entry: Entry) {
        if let Some(sender) = &self.sender
            && sender.try_send(entry).is_err()
        {
            self.dropped += 1;
        }
    }

    /// Stops the writer after the queued rows; returns what it wrote.
    pub fn finish(mut self) -> Result<Recorded, MonitorError> {
        self.sender.take();
        match self.writer.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(io_error(Path::new("flight-log thread"))(io::Error::other(
                "the flight-log writer panicked",
            ))),
            None => Ok(Recorded::default()),
        }
    }
}

/// The flight log's frame of a row (`period_ns` from the previous state).
pub fn frame(row: &Row, period_ns: u64) -> Frame {
    let (s, c, e) = (&row.state, &row.command, &row.error);
    let (h, b) = (&s.header, &s.body);
    let f = &h.loop_figures;
    let telemetry = (c.header.flags & command_flags::HAS_TELEMETRY != 0).then_some(Telemetry {
        sigma: c.body.sigma,
        alpha: c.body.alpha,
        beta: c.body.beta,
    });
    Frame {
        sim_time_s: h.sim_time_s,
        tick: h.tick,
        seq: h.seq,
        run_id: h.run_id,
        mode: h.mode,
        position_m: b.position_m,
        velocity_m_s: b.velocity_m_s,
        attitude: b.attitude,
        body_rate_rad_s: b.body_rate_rad_s,
        rotor_speed_rad_s: b.rotor_speed_rad_s,
        command_seq: c.header.seq,
        u: c.body.u,
        reference_position_m: c.body.reference_position_m,
        reference_yaw_rad: c.body.reference_yaw_rad,
        attitude_setpoint: c.body.attitude_setpoint,
        error_position_m: e.position_m.into(),
        error_attitude: e.attitude.into(),
        error_yaw_rad: e.yaw_rad,
        telemetry,
        loop_figures: Some(LoopFrame {
            period_ns,
            wake_latency_ns: crate::wake_latency_ns(h),
            round_trip_prev_ns: f.round_trip_ns,
            controller_response_ns: c.header.publish_stamp_ns.saturating_sub(h.publish_stamp_ns),
            compute_ns: c.header.compute_ns,
            deadline_misses: f.deadline_misses,
            missed_ticks: f.missed_ticks,
        }),
    }
}

fn write_entries(
    mut csv: Option<(csv::Writer<File>, PathBuf)>,
    mut mcap: Option<McapLog>,
    mut live: Option<LiveServer>,
    entries: Receiver<Entry>,
) -> Result<Recorded, MonitorError> {
    let mut recorded = Recorded {
        plot_columns: vec![Vec::new(); crate::report::PLOT_COLUMNS.len()],
        ..Recorded::default()
    };
    let mut last_flush = Instant::now();
    let mut previous: Option<(u64, u64)> = None;
    let mut last_sim_time_s = 0.0;
    loop {
        match entries.recv_timeout(FLUSH_EVERY) {
            Ok(Entry::Row(row)) => {
                let h = &row.state.header;
                let period = match previous {
                    Some((run, stamp)) if run == h.run_id => {
                        h.publish_stamp_ns.saturating_sub(stamp)
                    }
                    _ => 0,
                };
                previous = Some((h.run_id, h.publish_stamp_ns));
                last_sim_time_s = h.sim_time_s;
                if let Some((file, path)) = &mut csv {
                    file.serialize(crate::sample_record(&row, period))
                        .map_err(|e| io_error(path)(e.into()))?;
                }
                let frame = frame(&row, period);
                let log_time = match &mut mcap {
                    Some(log) => Some(log.write(&frame)?),
                    None => None,
                };
                if let Some(live) = &mut live {
                    live.publish(&frame, log_time);
                }
                let c = &mut recorded.plot_columns;
                let (p, r) = (&frame.position_m, &frame.reference_position_m);
                let l = frame.loop_figures.unwrap_or_default();
                for (column, v) in c.iter_mut().zip([
                    frame.sim_time_s,
                    period as f64,
                    l.wake_latency_ns as f64,
                    p[0],
                    p[1],
                    p[2],
                    r[0],
                    r[1],
                    r[2],
                ]) {
                    column.push(v);
                }
                recorded.rows += 1;
            }
            Ok(Entry::Event(event)) => {
                let sim_time_s = event.sim_time_s.max(last_sim_time_s);
                if let Some(log) = &mut mcap {
                    let json = serde_json::to_string(&event).expect("an event serialises");
                    log.event(event.kind.name(), json, sim_time_s)?;
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if last_flush.elapsed() >= FLUSH_EVERY {
            if let Some((file, path)) = &mut csv {
                file.flush().map_err(io_error(path))?;
            }
            last_flush = Instant::now();
        }
    }
    if let Some((file, path)) = &mut csv {
        file.flush().map_err(io_error(path))?;
    }
    recorded.mcap = mcap.map(McapLog::finish).transpose()?;
    recorded.live = live.map(LiveServer::stop);
    Ok(recorded)
}
