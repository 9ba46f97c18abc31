//! The `monitor` process: drains both topics off the loop's path, and reports. The figures, the
//! files and the plots are the `monitor` crate's; this crate is the process shell around them.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use bus::payload::state_flags;
use bus::{Bus, CommandSample, Depth, Domain, StateSample, Watcher};

use flightlog::{LiveServer, Record};
use monitor::verdict::Judge;
use monitor::{MonitorError, RecordTo, Recorder, Summary, io_error, report};

mod watch;

// The receive loop's test counts its allocations, per thread (the writer thread's are its own).
#[cfg(test)]
#[global_allocator]
static COUNTED: rt::CountingAllocator = rt::CountingAllocator;

use watch::{WATCHED, Watch};

/// The monitor drains both topics on its own schedule instead of waking with every sample (its
/// inboxes have no listeners, so publishers spend no notification on it): every 10 ms in real
/// time, so that it does not compete for a CPU with the plant and controller when they need one,
/// and every millisecond in lockstep (or before the first state), where samples come every few
/// tens of µs. Its queues hold 2048 samples.
const POLL_NS: u64 = 10_000_000;
const LOCKSTEP_POLL_NS: u64 = 1_000_000;

#[derive(Debug, Clone)]
pub struct MonitorConfig {
    pub domain: Domain,
    pub out_dir: PathBuf,
    /// Print a one-line status this often (None: never).
    pub status_every: Option<Duration>,
    /// Faults are injected (the chaos runner): failsafes and restarts do not corrupt the flight.
    pub expect_faults: bool,
    /// A share of late periods (deadline misses and missed ticks) above this corrupts the flight.
    pub max_miss_rate: Option<f64>,
    /// `flight.mcap`, `samples.csv`, or both.
    pub record: Record,
    /// Serve the live view (Foxglove's WebSocket protocol) on this `host:port`.
    pub foxglove: Option<String>,
}

/// How often the monitor reads which processes are alive.
const WATCH_EVERY: Duration = Duration::from_millis(50);
/// How long the plant must stay off the bus (five looks of the watcher) before a watch without
/// faults injected ends as `plant_left`.
const PLANT_GONE_NS: u64 = 250_000_000;

/// A finished watch: its figures and where its files are.
pub struct Finished {
    pub summary: Summary,
    pub dir: PathBuf,
}

/// The directory a monitor writes to: `out`, or, when a monitor before it (killed and restarted)
/// left files there, a new `out/attach-<n>/`, so that no file set is overwritten.
fn file_set(out: &Path) -> PathBuf {
    if !monitor::FLIGHT_RECORD
        .iter()
        .any(|f| out.join(f).symlink_metadata().is_ok())
    {
        return out.to_path_buf();
    }
    (2..)
        .map(|n| out.join(format!("attach-{n}")))
        .find(|d| !d.exists())
        .expect("a free name")
}

/// Watches `config.domain` until the plant's END_OF_RUN, the plant leaving without one (unless
/// faults are injected), or `stop`, then writes `summary.json`,
/// `summary.txt`, `latency.hgrm` (and the other `.hgrm` files), `flight.mcap` and/or
/// `samples.csv` (`config.record`) and the plots into `config.out_dir` (or a new file set under
/// it, see [`file_set`]); with `config.foxglove`, serves the flight live meanwhile.
pub fn run(config: &MonitorConfig, stop: &AtomicBool) -> Result<Finished, MonitorError> {
    let dir = file_set(&config.out_dir);
    std::fs::create_dir_all(&dir).map_err(io_error(&dir))?;
    let bus = Bus::open(&config.domain, "monitor")?;
    let watcher = Watcher::start(&config.domain, &WATCHED, WATCH_EVERY);
    // A plant waiting for the monitor waits for both subscriptions of this node (it is named
    // `monitor`), so it flies only once the monitor will see its first state.
    // Polled: the monitor drains on its own schedule, so publishers need not wake it.
    let states = bus.polled_inbox::<StateSample>(Depth::Every)?;
    let commands = bus.polled_inbox::<CommandSample>(Depth::Every)?;
    let csv = dir.join("samples.csv");
    let live = match &config.foxglove {
        Some(addr) => {
            let server = LiveServer::start(addr)?;
            rt::say!("monitor: live view on ws://{}", server.addr());
            Some(server)
        }
        None => None,
    };
    let mut recorder = Recorder::start(RecordTo {
        csv: config.record.csv().then(|| csv.clone()),
        mcap: config.record.mcap().then(|| dir.join("flight.mcap")),
        metadata: vec![
            ("source".into(), "monitor".into()),
            ("domain".into(), config.domain.name().into()),
        ],
        live,
    })?;
    let mut events_recorded = 0;
    let mut watch = Watch::new(
        Judge::new(config.expect_faults, config.max_miss_rate),
        rt::now_ns(),
    );
    watch.look_at(&watcher);
    // A command taken before its state arrived waits here.
    let mut held_command: Option<CommandSample> = None;
    let mut plant_gone_since: Option<u64> = None;
    let mut next_status = config
        .status_every
        .map(|d| rt::now_ns() + d.as_nanos() as u64);

    let ended_by = loop {
        if stop.load(Ordering::Relaxed) {
            break "signal";
        }
        // Lockstep samples come every few tens of µs: drain often. In real time every 10 ms.
        let every = if watch.lockstep || watch.last_state.is_none() {
            LOCKSTEP_POLL_NS
        } else {
            POLL_NS
        };
        rt::sleep_until_ns(rt::now_ns() + every);
        // Interleave by tick: each state, then the commands that answer it or earlier ones, so
        // that a state waits for its command only briefly even when thousands are queued.
        loop {
            while let Some(c) = held_command
                .take()
                .map_or_else(|| commands.take(), |c| Ok(Some(c)))?
            {
                if watch.answers_known_state(&c) {
                    watch.on_command(&c, &mut recorder);
                } else {
                    held_command = Some(c);
                    break;
                }
            }
            match states.take()? {
                Some(s) => watch.on_state(&s),
                None => break,
            }
        }
        watch.look_at(&watcher);
        for e in &watch.events[events_recorded..] {
            recorder.event(e);
        }
        events_recorded = watch.events.len();
        if watch.ended {
            let stopped = watch
                .last_state
                .is_some_and(|s| s.header.flags & state_flags::STOPPED != 0);
            break if stopped {
                "plant_stopped"
            } else {
                "end_of_run"
            };
        }
        // Gone at every look for PLANT_GONE_NS, drained meanwhile: what it published is read,
        // and a plant restarted at once (by hand) is watched rather than left to fly unseen.
        let now = rt::now_ns();
        if !watch.plant_left() {
            plant_gone_since = None;
        } else if now - *plant_gone_since.get_or_insert(now) >= PLANT_GONE_NS {
            break "plant_left";
        }
        if let (Some(due), Some(every)) = (next_status, config.status_every)
            && rt::now_ns() >= due
        {
            watch.print_status();
            next_status = Some(due + every.as_nanos() as u64);
        }
    };

    // Leaving the topics lets the plant, which keeps its states on the bus for its readers, end.
    drop((states, commands, watcher, bus));
    for e in &watch.events[events_recorded..] {
        recorder.event(e);
    }
    let dropped = recorder.dropped;
    let recorded = recorder.finish()?;
    let csv_rows = if config.record.csv() {
        recorded.rows
    } else {
        0
    };
    let summary = watch.summary(&config.domain, ended_by, &recorded, csv_rows, dropped);
    report::write_all_with(&dir, &summary, &watch.histograms, &recorded.plot_columns)?;
    Ok(Finished { summary, dir })
}
