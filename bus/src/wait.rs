//! Waiting for the next sample: on the topic's event, spinning, or predicting its arrival.
//!
//! A kernel wake-up costs 20-35 µs at the median and about 100 µs at p99 on this kind of VM,
//! while a sample in shared memory is visible 0.1 µs after it is sent; spinning on it costs a
//! core. The loop is periodic, so the next sample's arrival is known: [`WaitStrategy::Predictive`]
//! sleeps on an absolute deadline until `lead` before the expected arrival, spins until `window`
//! after it, and falls back to the event wait when the window passes. The lead is learnt: the
//! 99.9th percentile of how late this process's own timed wake-ups have been, plus a margin. See
//! `docs/pipeline.md`.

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

/// Carries a wait strategy and, for the predictive one, the expected arrival of the next sample
/// and how late this process's own timed wake-ups have been.
#[derive(Debug, Clone)]
pub struct Waiter {
    strategy: WaitStrategy,
    /// The most the predictive wait wakes before the expected arrival.
    max_lead_ns: u64,
    window_ns: u64,
    expected_ns: Option<u64>,
    /// How late the predictive wait's sleeps end: the lead covers its high quantile, so that
    /// the spin has begun when the sample lands unless this wake-up is later than nearly all
    /// before it. A fixed lead either wastes CPU on a quiet machine or comes too late on a
    /// busy one (a timed wake-up on this VM is late by 26 µs at p50 and 400 µs at p99 under
    /// SCHED_OTHER and load, by a few µs under SCHED_FIFO).
    wake_lateness: rt::LatenessQuantile,
}

/// Added to the quantile of the wake-up lateness: the expected arrival's own error (the
/// publisher's lateness varies by a few µs around its median) and the first `take` after the
/// wake-up.
const LEAD_MARGIN_NS: u64 = 10_000;

impl Waiter {
    /// `max_lead_ns` and `window_ns` shape the predictive spin: from at most `max_lead_ns`
    /// before the expected arrival (the 99.9th percentile of this process's wake-up lateness
    /// plus a margin, learnt as it runs) to `window_ns` after it.
    pub fn new(strategy: WaitStrategy, max_lead_ns: u64, window_ns: u64) -> Waiter {
        Waiter {
            strategy,
            max_lead_ns,
            window_ns,
            expected_ns: None,
            wake_lateness: rt::LatenessQuantile::new(rt::PreciseSleeper::QUANTILE, max_lead_ns),
        }
    }

    pub fn strategy(&self) -> WaitStrategy {
        self.strategy
    }

    /// How long before the expected arrival the predictive wait wakes now.
    pub fn lead_ns(&self) -> u64 {
        (self.wake_lateness.value_ns() + LEAD_MARGIN_NS).min(self.max_lead_ns)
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
    ///
    /// Under SCHED_FIFO every spin yields at each turn and lasts at most [`rt::SPIN_CAP_NS`]
    /// per call before the wait blocks on the event, `spin` included: a FIFO spinner must not
    /// starve its CPU (see `rt::spin_pause`).
    #[inline]
    pub fn wait<T: Payload>(
        &mut self,
        inbox: &Inbox<T>,
        deadline_ns: u64,
        accept: impl FnMut(&T) -> bool,
    ) -> Result<Option<T>, BusError> {
        self.wait_serving(inbox, deadline_ns, accept, || {})
    }

    /// [`Waiter::wait`] that also calls `serve` at every turn in which `inbox` held nothing
    /// accepted, before it spins, sleeps or blocks again: how a reader answers a second, polled
    /// inbox (the controller's warm-up pings) while it waits for the first. `serve` must be
    /// short: it runs inside the spin; what fails in it is its own to keep, since a failing
    /// second inbox is no reason to stop waiting for the first.
    #[inline]
    pub fn wait_serving<T: Payload>(
        &mut self,
        inbox: &Inbox<T>,
        deadline_ns: u64,
        mut accept: impl FnMut(&T) -> bool,
        mut serve: impl FnMut(),
    ) -> Result<Option<T>, BusError> {
        let anchor = self.expected_ns.unwrap_or_else(rt::now_ns);
        let (mut spin_from, mut spin_until) = (
            anchor.saturating_sub(self.lead_ns()),
            anchor + self.window_ns,
        );
        let cap = rt::realtime().then_some(rt::SPIN_CAP_NS);
        let mut spin_started: Option<u64> = None;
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
            serve();
            let now = rt::now_ns();
            if now >= deadline_ns {
                return Ok(None);
            }
            let spin_allowed = match (cap, spin_started) {
                (Some(cap), Some(t)) => now < t + cap,
                (_, None) => {
                    spin_started = Some(now);
                    true
                }
                (None, Some(_)) => true,
            };
            match self.strategy {
                WaitStrategy::Spin if spin_allowed => rt::spin_pause(),
                WaitStrategy::Event | WaitStrategy::Spin => {
                    inbox.wait_readable(deadline_ns)?;
                }
                WaitStrategy::Predictive if now < spin_from => {
                    let wake_at = spin_from.min(deadline_ns);
                    if rt::sleep_until_ns(wake_at) {
                        let woke = rt::now_ns();
                        self.wake_lateness.record(woke.saturating_sub(wake_at));
                    }
                    // The spin's budget starts when it does.
                    spin_started = None;
                    spin_from = 0;
                }
                WaitStrategy::Predictive if now < spin_until && spin_allowed => rt::spin_pause(),
                WaitStrategy::Predictive => {
                    spin_until = 0;
                    inbox.wait_readable(deadline_ns)?;
                }
            }
        }
    }
}

/// Predicts when a periodic publisher's next sample arrives: one period after the last
/// deadline, plus the publisher's usual lateness: the median of how late after its deadline it
/// has been publishing. A median, not a mean: one stall of a millisecond would move a mean by
/// tens of µs for dozens of periods, and every sample in them would land before the spin.
#[derive(Debug, Clone)]
pub struct ArrivalPredictor {
    lateness: rt::LatenessQuantile,
}

impl Default for ArrivalPredictor {
    fn default() -> Self {
        ArrivalPredictor {
            lateness: rt::LatenessQuantile::new(0.5, 0),
        }
    }
}

impl ArrivalPredictor {
    /// Learns from a sample due at `deadline_ns` and published at `publish_ns`, and returns the
    /// expected arrival of the next one, `period_ns` later.
    #[inline]
    pub fn next(&mut self, deadline_ns: u64, publish_ns: u64, period_ns: u64) -> u64 {
        self.lateness.record(publish_ns.saturating_sub(deadline_ns));
        // The quantile is a bucket's upper edge (1 µs buckets): take its lower one, so that
        // the prediction errs early, where the spin is.
        deadline_ns + period_ns + self.lateness.value_ns().saturating_sub(1_000)
    }
}

/// The longest any lead or spin window of a loop process may be, µs: the command budget at the
/// paper's 2 ms period. A fixed bound, not one derived from a scenario's period: a 10 ms
/// scenario does not spin longer either.
pub const MAX_LEAD_US: u64 = 1000;

/// The wait options every loop process takes on its command line (a `clap` flatten with the
/// `clap` feature).
#[derive(Debug, Clone)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct WaitArgs {
    /// How to wait for the next sample: event, spin or predictive.
    #[cfg_attr(feature = "clap", arg(long, default_value = "predictive"))]
    pub wait: WaitStrategy,
    /// Predictive wait: start spinning at most this long before the expected arrival, µs (the
    /// lead is learnt from how late this process's wake-ups are, up to this; at most 1000).
    #[cfg_attr(
        feature = "clap",
        arg(long, default_value_t = 150, value_parser = clap::value_parser!(u64).range(0..=MAX_LEAD_US))
    )]
    pub spin_lead_us: u64,
    /// Predictive wait: spin until this long after the expected arrival, then block, µs (at
    /// most 1000).
    #[cfg_attr(
        feature = "clap",
        arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(0..=MAX_LEAD_US))
    )]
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
