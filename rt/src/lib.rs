//! Real-time plumbing shared by the loop processes (Linux only).
//!
//! - [`now_ns`] and [`sleep_until_ns`]: `CLOCK_MONOTONIC` and `clock_nanosleep(TIMER_ABSTIME)`,
//!   the clock every stamp on the bus is taken from and the way periodic loops keep their period
//!   without drift.
//! - [`wait_readable`]: `ppoll` on a file descriptor until an absolute deadline, with nanosecond
//!   timeouts (socket receive timeouts round up to the kernel tick, 4 ms here).
//! - [`RtOptions`]: CPU pinning, SCHED_FIFO, timer slack and memory locking, each best effort
//!   with a warning when the system refuses.
//! - [`Scheduling`] and [`LOOP_PRIORITY`]: SCHED_FIFO by default where permitted, decided here
//!   for every process ([`RtArgs`]'s `--rt-priority auto`).
//! - [`spin_pause`], [`SPIN_CAP_NS`], [`LatenessQuantile`], [`PreciseSleeper`]: spinning that
//!   cannot starve a CPU under SCHED_FIFO, and sleeps that wake early by what this machine's
//!   wake-ups have been late and spin out the rest.
//! - [`cpu_time_ns`]: this process's CPU time, to report CPU use.
//! - [`stop_on_signals`]: the flag a process's loop polls to end cleanly on SIGINT or SIGTERM
//!   ([`stop_on_signals_or_die_on_the_second`]: and the second signal ends it at once).
//! - [`set_parent_death_signal`] and [`parent_pid`]: a child process that ends with its parent.
//! - [`IoError`]: an I/O error with what was being done, the `Io` case of the processes' errors.
//!
//! The system calls go through `rustix`, which checks their arguments in its types; the one
//! left on `libc` is `sched_setscheduler`, which `rustix` does not offer.
//!
//! With the `clap` feature, [`RtArgs`] derives `clap::Args`, so that a binary can flatten the
//! scheduling options into its command line.

/// A signal number, as [`set_parent_death_signal`] takes it (`rt::Signal::TERM`, ...).
pub use rustix::process::Signal;

mod clock;
mod counting_alloc;
mod io_error;
mod loop_process;
mod process;
mod sched;
mod spin;

pub use clock::{cpu_time_ns, now_ns, sleep_until_ns, wait_fd_readable, wait_readable};
pub use counting_alloc::{CountingAllocator, allocations};
pub use io_error::IoError;
pub use loop_process::{
    Closing, EXIT_STOPPED_MID_RUN, enter_loop, loop_process_main, stop_on_signals,
    stop_on_signals_or_die_on_the_second,
};
pub use process::{parent_death_signal, parent_pid, peak_rss_bytes, set_parent_death_signal};
pub use sched::{
    LOOP_PRIORITY, MemoryLock, RtArgs, RtGuard, RtOptions, RtWarning, Scheduling,
    demote_current_thread, fifo_permitted, timer_slack_ns,
};
pub use spin::{
    LatenessQuantile, PreciseSleeper, SPIN_CAP_NS, realtime, spin_pause, spin_until_ns,
};

/// `eprintln!` that never panics: a process whose stderr was closed (a pipe into `head`, a full
/// disk) keeps flying and still exits with its verdict; the line is lost, not the flight.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::write_line(std::io::stderr(), format_args!($($arg)*))
    };
}

/// `print!` that never panics, for the same reason as [`say!`].
#[macro_export]
macro_rules! show {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($arg)*);
    }};
}

/// Writes `args` and a newline to `out` in one `write` when the line fits in 1 KiB, without
/// allocating: the processes of a launch share one stderr, and a line written in pieces
/// interleaves with another process's. Errors are dropped (see [`say!`]).
pub fn write_line(mut out: impl std::io::Write, args: std::fmt::Arguments<'_>) {
    use std::io::Write as _;
    let mut buf = [0u8; 1024];
    let mut line = std::io::Cursor::new(&mut buf[..]);
    if line
        .write_fmt(args)
        .and_then(|()| line.write_all(b"\n"))
        .is_ok()
    {
        let n = line.position() as usize;
        let _ = out.write_all(&buf[..n]);
    } else {
        let _ = writeln!(out, "{args}");
    }
}

#[cfg(test)]
mod tests {
    /// Counts the `write` calls it gets.
    struct Writes(Vec<Vec<u8>>);

    impl std::io::Write for Writes {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.push(buf.to_vec());
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_line_is_one_write_and_a_long_one_is_still_whole() {
        let mut w = Writes(Vec::new());
        super::write_line(
            &mut w,
            format_args!("worker-{}: {} candidates evaluated", 3, 44),
        );
        assert_eq!(w.0, [b"worker-3: 44 candidates evaluated\n".to_vec()]);
        let long = "x".repeat(3000);
        let mut w = Writes(Vec::new());
        super::write_line(&mut w, format_args!("{long}"));
        assert_eq!(w.0.concat(), format!("{long}\n").into_bytes());
    }
}
