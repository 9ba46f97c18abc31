//! Waiting for the next sample: on the topic's event, spinning, or predicting its arrival.
//!
//! A kernel wake-up costs 20-35 µs at the median and about 100 µs at p99 on this kind of VM,
//! while a sample in shared memory is visible 0.1 µs after it is sent; spinning on it costs a
//! core. The loop is periodic, so the next sample's arrival is known: [`WaitStrategy::Predictive`]
//! sleeps on an absolute deadline until `lead` before the expected arrival, spins until `window`
//! after it, and falls back to the event wait when the window passes. See `docs/pipeline.md`.

use std::str::FromStr;

use crate::{BusError, Inbox, Payload};

/// How a process waits for a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitStrategy {
    /// Block on the topic's event (a Unix datagram socket): cheap, one kernel wake-up late.
    Event,
    /// Poll shared memory until the sample is there: fastest, burns a core while waiting.
    Spin,
    /// Sleep until just before the expected arrival, spin for a window, then block on the event.
    Predictive,
}

impl WaitStrategy {
    pub fn name(self) -> &'static str {
        match self {
            WaitStrategy::Event => "event",
            WaitStrategy::Spin => "spin",
            WaitStrategy::Predictive => "predictive",
        }
    }
}

impl FromStr for WaitStrategy {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "event" => Ok(WaitStrategy::Event),
            "spin" => Ok(WaitStrategy::Spin),
            "predictive" => Ok(WaitStrategy::Predictive),
            _ => Err(format!(
                "unknown wait strategy `{s}`; expected event, spin or predictive"
            )),
        }
    }
}

/// Carries a wait strategy and, for the predictive one, the expected arrival of the next sample.
#[derive(Debug, Clone, Copy)]
pub struct Waiter {
    strategy: WaitStrategy,
    lead_ns: u64,
    window_ns: u64,
    expected_ns: Option<u64>,
}

impl Waiter {
    /// `lead_ns` and `window_ns` shape the predictive spin: from `lead_ns` before the expected
    /// arrival to `window_ns` after it.
    pub fn new(strategy: WaitStrategy, lead_ns: u64, window_ns: u64) -> Waiter {
        Waiter {
            strategy,
            lead_ns,
            window_ns,
            expected_ns: None,
        }
    }

    pub fn strategy(&self) -> WaitStrategy {
        self.strategy
    }

    /// Where the next sample is expected (`CLOCK_MONOTONIC` ns); `None` when unknown, which makes
    /// the predictive wait spin for its window at once and then block.
    pub fn expect(&mut self, arrival_ns: Option<u64>) {
        self.expected_ns = arrival_ns;
    }

    /// Spinning and predictive readers mostly find their sample before blocking on the event
    /// socket, so its notifications pile up; call this after the period's work, off the latency
    /// path, to consume them.
    #[inline]
    pub fn tidy<T: Payload>(&self, inbox: &Inbox<T>) -> Result<(), BusError> {
        if self.strategy != WaitStrategy::Event {
            inbox.drain_events()?;
        }
        Ok(())
    }

    /// Waits until `inbox` holds a sample that `accept` takes, and returns the newest such one;
    /// `None` once `deadline_ns` passes. Samples that `accept` refuses are dropped.
    #[inline]
    pub fn wait<T: Payload>(
        &self,
        inbox: &Inbox<T>,
        deadline_ns: u64,
        mut accept: impl FnMut(&T) -> bool,
    ) -> Result<Option<T>, BusError> {
        let anchor = self.expected_ns.unwrap_or_else(rt::now_ns);
        let (spin_from, spin_until) =
            (anchor.saturating_sub(self.lead_ns), anchor + self.window_ns);
        loop {
            let mut found = None;
            while let Some(sample) = inbox.take()? {
                if accept(&sample) {
                    found = Some(sample);
                }
            }
            if found.is_some() {
                return Ok(found);
            }
            let now = rt::now_ns();
            if now >= deadline_ns {
                return Ok(None);
            }
            match self.strategy {
                WaitStrategy::Spin => std::hint::spin_loop(),
                WaitStrategy::Event => {
                    inbox.wait_readable(deadline_ns)?;
                }
                WaitStrategy::Predictive if now < spin_from => {
                    rt::sleep_until_ns(spin_from.min(deadline_ns));
                }
                WaitStrategy::Predictive if now < spin_until => std::hint::spin_loop(),
                WaitStrategy::Predictive => {
                    inbox.wait_readable(deadline_ns)?;
                }
            }
        }
    }
}

/// Predicts when a periodic publisher's next sample arrives: one period after the last
/// deadline, plus the publisher's usual lateness (an exponential average of how late after its
/// deadline it has been publishing, which on this VM is tens of µs).
#[derive(Debug, Clone, Copy, Default)]
pub struct ArrivalPredictor {
    lateness_ns: Option<f64>,
}

impl ArrivalPredictor {
    /// Weight of the newest observation in the average.
    const GAIN: f64 = 1.0 / 16.0;

    /// Learns from a sample due at `deadline_ns` and published at `publish_ns`, and returns the
    /// expected arrival of the next one, `period_ns` later.
    #[inline]
    pub fn next(&mut self, deadline_ns: u64, publish_ns: u64, period_ns: u64) -> u64 {
        // A lateness beyond half a period is a stall, not the publisher's habit.
        let late = (publish_ns.saturating_sub(deadline_ns) as f64).min(0.5 * period_ns as f64);
        let average = match self.lateness_ns {
            Some(avg) => avg + Self::GAIN * (late - avg),
            None => late,
        };
        self.lateness_ns = Some(average);
        deadline_ns + period_ns + average as u64
    }
}

/// The wait options every loop process takes on its command line (a `clap` flatten with the
/// `clap` feature).
#[derive(Debug, Clone)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct WaitArgs {
    /// How to wait for the next sample: event, spin or predictive.
    #[cfg_attr(feature = "clap", arg(long, default_value = "predictive"))]
    pub wait: WaitStrategy,
    /// Predictive wait: start spinning this long before the expected arrival, µs.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 100))]
    pub spin_lead_us: u64,
    /// Predictive wait: spin until this long after the expected arrival, then block, µs.
    #[cfg_attr(feature = "clap", arg(long, default_value_t = 100))]
    pub spin_window_us: u64,
}

impl WaitArgs {
    pub fn waiter(&self) -> Waiter {
        Waiter::new(
            self.wait,
            self.spin_lead_us * 1000,
            self.spin_window_us * 1000,
        )
    }
}
