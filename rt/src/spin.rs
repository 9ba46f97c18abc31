//! Spinning under SCHED_FIFO without starving a CPU, and precise sleeps.
//!
//! A SCHED_FIFO thread that spins keeps its CPU from every SCHED_OTHER thread and from FIFO
//! threads of its own priority (the kernel's real-time throttling leaves others 5 %). Two rules
//! keep the loop's spins harmless: a spinner under FIFO yields at every turn ([`spin_pause`]),
//! which hands the CPU to an equal-priority thread that is runnable there (the other loop
//! process, when both share a CPU) and costs one system call when none is; and no wait spins
//! more than [`SPIN_CAP_NS`] before it blocks.

use std::sync::atomic::Ordering;

use crate::sched::REALTIME;
use crate::{now_ns, sleep_until_ns};

/// The most a loop process spins per wait under SCHED_FIFO before it blocks: a tenth of the
/// 2 ms period, so that even a process spinning in every period leaves its CPU free 90 % of
/// the time.
pub const SPIN_CAP_NS: u64 = 200_000;

/// Whether this process runs under SCHED_FIFO (set by [`crate::RtOptions::apply`]).
#[inline]
pub fn realtime() -> bool {
    REALTIME.load(Ordering::Relaxed)
}

/// One turn of a spin loop: a CPU hint under SCHED_OTHER (the scheduler preempts the spinner
/// anyway), `sched_yield` under SCHED_FIFO, so that an equal-priority thread waiting for this
/// CPU (the peer the spinner waits for, on a one-CPU machine) runs at once.
#[inline]
pub fn spin_pause() {
    if realtime() {
        rustix::thread::sched_yield();
    } else {
        std::hint::spin_loop();
    }
}

/// Spins until `CLOCK_MONOTONIC` reaches `deadline_ns`; returns the time then.
#[inline]
pub fn spin_until_ns(deadline_ns: u64) -> u64 {
    loop {
        let now = now_ns();
        if now >= deadline_ns {
            return now;
        }
        spin_pause();
    }
}

/// A running high quantile of how late something is (a timed wake-up, a publisher), ns: a
/// histogram of 1 µs buckets up to 1 ms whose counts halve every [`Self::HALF_LIFE`]
/// observations, so that it follows the machine as its load changes. Recording is a few
/// instructions; the quantile is recomputed every [`Self::REFRESH`] observations.
#[derive(Debug, Clone)]
pub struct LatenessQuantile {
    buckets: [u32; Self::BUCKETS],
    /// Observations beyond the last bucket.
    beyond: u32,
    total: u32,
    since_refresh: u32,
    quantile: f64,
    value_ns: u64,
}

impl LatenessQuantile {
    const BUCKET_NS: u64 = 1_000;
    const BUCKETS: usize = 1_000;
    /// About 2 s of a 2 ms loop.
    const HALF_LIFE: u32 = 1_024;
    const REFRESH: u32 = 32;

    /// Tracks the `quantile` (e.g. 0.99) of what is recorded; `initial_ns` until the first
    /// refresh.
    pub fn new(quantile: f64, initial_ns: u64) -> LatenessQuantile {
        LatenessQuantile {
            buckets: [0; Self::BUCKETS],
            beyond: 0,
            total: 0,
            since_refresh: 0,
            quantile: quantile.clamp(0.0, 1.0),
            value_ns: initial_ns,
        }
    }

    #[inline]
    pub fn record(&mut self, late_ns: u64) {
        let i = (late_ns / Self::BUCKET_NS) as usize;
        match self.buckets.get_mut(i) {
            Some(b) => *b += 1,
            None => self.beyond += 1,
        }
        self.total += 1;
        if self.total >= Self::HALF_LIFE {
            self.total = 0;
            for b in &mut self.buckets {
                *b /= 2;
                self.total += *b;
            }
            self.beyond /= 2;
            self.total += self.beyond;
        }
        self.since_refresh += 1;
        if self.since_refresh >= Self::REFRESH {
            self.since_refresh = 0;
            self.refresh();
        }
    }

    /// The quantile as of the last refresh, ns (the upper edge of its bucket; beyond the last
    /// bucket, the histogram's end).
    #[inline]
    pub fn value_ns(&self) -> u64 {
        self.value_ns
    }

    fn refresh(&mut self) {
        let rank = (self.quantile * f64::from(self.total)).ceil() as u32;
        let mut seen = 0;
        for (i, &c) in self.buckets.iter().enumerate() {
            seen += c;
            if seen >= rank.max(1) {
                self.value_ns = (i as u64 + 1) * Self::BUCKET_NS;
                return;
            }
        }
        self.value_ns = Self::BUCKETS as u64 * Self::BUCKET_NS;
    }
}

/// Sleeps to absolute deadlines precisely: it wakes early by the 99.9th percentile of how late its
/// own timed wake-ups have been (plus a margin) and spins out the rest, so that it is on time
/// unless a wake-up is later than nearly all before it. The lead is capped, so that the spin
/// costs at most `max_lead_ns` per deadline; a lead of 0 is a plain absolute sleep.
#[derive(Debug, Clone)]
pub struct PreciseSleeper {
    lateness: LatenessQuantile,
    margin_ns: u64,
    max_lead_ns: u64,
}

impl PreciseSleeper {
    /// The quantile of its wake-up lateness the lead covers.
    pub const QUANTILE: f64 = 0.999;

    pub fn new(margin_ns: u64, max_lead_ns: u64) -> PreciseSleeper {
        PreciseSleeper {
            lateness: LatenessQuantile::new(Self::QUANTILE, max_lead_ns),
            margin_ns,
            max_lead_ns,
        }
    }

    /// How long before a deadline the next sleep ends.
    #[inline]
    pub fn lead_ns(&self) -> u64 {
        (self.lateness.value_ns() + self.margin_ns).min(self.max_lead_ns)
    }

    /// Sleeps until `deadline_ns - lead`, learns how late that wake-up was, and spins to
    /// `deadline_ns`. Returns the time it woke (not before `deadline_ns` unless a signal cut
    /// the sleep short, which returns at once), to measure its own lateness by.
    #[inline]
    pub fn sleep_until_ns(&mut self, deadline_ns: u64) -> u64 {
        match self.wake_before_ns(deadline_ns) {
            Some(woke) if woke < deadline_ns => spin_until_ns(deadline_ns),
            Some(woke) => woke,
            None => now_ns(),
        }
    }

    /// The sleep of [`PreciseSleeper::sleep_until_ns`] without its spin: sleeps until
    /// `deadline_ns - lead`, learns how late that wake-up was, and returns the time it woke,
    /// usually before `deadline_ns`, so that the caller can use the lead (the plant's warm-up
    /// ping) before it spins to the deadline with [`spin_until_ns`]. `None` when a signal cut
    /// the sleep short.
    #[inline]
    pub fn wake_before_ns(&mut self, deadline_ns: u64) -> Option<u64> {
        let lead = self.lead_ns();
        if lead == 0 {
            return sleep_until_ns(deadline_ns).then(now_ns);
        }
        let early = deadline_ns.saturating_sub(lead);
        if !sleep_until_ns(early) {
            return None;
        }
        let woke = now_ns();
        self.lateness.record(woke.saturating_sub(early));
        Some(woke)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quantile_follows_what_is_recorded() {
        let mut q = LatenessQuantile::new(0.99, 123_000);
        assert_eq!(q.value_ns(), 123_000);
        // 1000 observations: 980 at 10 µs, 20 at 300 µs; p99 lies among the latter.
        for i in 0..1000 {
            q.record(if i % 50 == 0 || i % 50 == 1 {
                300_400
            } else {
                10_200
            });
        }
        assert_eq!(q.value_ns(), 301_000);
        // After the slow ones stop, halving forgets them and the quantile comes down.
        for _ in 0..8 * 1024 {
            q.record(10_200);
        }
        assert_eq!(q.value_ns(), 11_000);
        // Beyond the last bucket: the histogram's end.
        for _ in 0..2048 {
            q.record(5_000_000);
        }
        assert_eq!(q.value_ns(), 1_000_000);
    }

    #[test]
    fn a_precise_sleep_never_wakes_before_its_deadline_and_caps_its_lead() {
        let mut s = PreciseSleeper::new(5_000, 50_000);
        assert_eq!(s.lead_ns(), 50_000);
        for i in 0..200u64 {
            let deadline = now_ns() + 300_000 + (i * 7_919) % 200_000;
            let woke = s.sleep_until_ns(deadline);
            assert!(woke >= deadline, "woke {} ns early at {i}", deadline - woke);
            assert!(s.lead_ns() <= 50_000);
        }
    }
}
