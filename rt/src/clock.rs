//! The monotonic clock, absolute-deadline sleeps and fd waits with nanosecond deadlines.

use std::io;
use std::os::fd::{AsFd, BorrowedFd, RawFd};

use rustix::event::{PollFd, PollFlags};
use rustix::time::{ClockId, Timespec};

/// `CLOCK_MONOTONIC` in nanoseconds: comparable between processes on one machine.
#[inline]
pub fn now_ns() -> u64 {
    clock_ns(ClockId::Monotonic)
}

/// CPU time this process has used, in nanoseconds.
pub fn cpu_time_ns() -> u64 {
    clock_ns(ClockId::ProcessCPUTime)
}

#[inline]
fn clock_ns(clock: ClockId) -> u64 {
    // Both clocks exist on every Linux, so `clock_gettime` cannot fail here.
    let ts = rustix::time::clock_gettime(clock);
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[inline]
fn timespec(ns: u64) -> Timespec {
    Timespec {
        // u64::MAX / 1e9 fits an i64.
        tv_sec: (ns / 1_000_000_000) as i64,
        tv_nsec: (ns % 1_000_000_000) as i64,
    }
}

/// Sleeps until `CLOCK_MONOTONIC` reaches `deadline_ns`. Returns early (`false`) when a signal
/// interrupts the sleep, so that loops can look at their stop flag.
#[inline]
pub fn sleep_until_ns(deadline_ns: u64) -> bool {
    rustix::thread::clock_nanosleep_absolute(ClockId::Monotonic, &timespec(deadline_ns)).is_ok()
}

/// Waits until `fd` is readable or `CLOCK_MONOTONIC` passes `deadline_ns`; `Ok(true)` when
/// readable. A signal ends the wait early with `Ok(false)`.
///
/// `fd` must stay open during the call; a negative `fd` is ignored, as `poll(2)` does, so that
/// the call only waits for the deadline. [`wait_fd_readable`] takes a borrowed descriptor.
#[inline]
pub fn wait_readable(fd: RawFd, deadline_ns: u64) -> io::Result<bool> {
    if fd < 0 {
        return poll_until(&mut [], deadline_ns);
    }
    // SAFETY: `fd` is not negative (so not -1), the caller keeps it open for the call (see
    // above), and the borrow ends with this call. It is only handed to `ppoll`, which neither
    // reads, writes nor closes it; were it closed after all, the kernel would answer POLLNVAL
    // (not readable), as it did for the raw `libc::ppoll` this replaces.
    let fd = unsafe { BorrowedFd::borrow_raw(fd) };
    wait_fd_readable(fd, deadline_ns)
}

/// [`wait_readable`] for a descriptor whose ownership the type system knows.
#[inline]
pub fn wait_fd_readable(fd: impl AsFd, deadline_ns: u64) -> io::Result<bool> {
    poll_until(
        &mut [PollFd::from_borrowed_fd(fd.as_fd(), PollFlags::IN)],
        deadline_ns,
    )
}

/// `ppoll` until `deadline_ns`: whether the first descriptor became readable.
#[inline]
fn poll_until(fds: &mut [PollFd<'_>], deadline_ns: u64) -> io::Result<bool> {
    let remaining = timespec(deadline_ns.saturating_sub(now_ns()));
    match rustix::event::poll(fds, Some(&remaining)) {
        Ok(0) => Ok(false),
        Ok(_) => Ok(fds[0].revents().contains(PollFlags::IN)),
        Err(rustix::io::Errno::INTR) => Ok(false),
        Err(e) => Err(e.into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absolute_sleep_wakes_after_its_deadline() {
        let deadline = now_ns() + 2_000_000;
        assert!(sleep_until_ns(deadline));
        assert!(now_ns() >= deadline);
    }

    #[test]
    fn absolute_sleeps_never_wake_before_their_deadlines() {
        // Offsets from 0 to ~250 µs, and some deadlines already past (which return at once).
        for i in 0..400u64 {
            let deadline = if i % 10 == 9 {
                now_ns().saturating_sub(i * 1_000)
            } else {
                now_ns() + (i * 7_919) % 250_000
            };
            assert!(sleep_until_ns(deadline), "interrupted at {i}");
            let woke = now_ns();
            assert!(woke >= deadline, "woke {} ns early at {i}", deadline - woke);
        }
    }

    #[test]
    fn wait_readable_times_out_on_a_silent_pipe_and_sees_data() {
        use std::io::Write;
        use std::os::fd::AsRawFd;
        let (reader, mut writer) = std::io::pipe().unwrap();
        let start = now_ns();
        assert!(!wait_readable(reader.as_raw_fd(), start + 1_000_000).unwrap());
        let waited = now_ns() - start;
        assert!(waited >= 1_000_000, "returned after {waited} ns");
        writer.write_all(b"x").unwrap();
        assert!(wait_readable(reader.as_raw_fd(), now_ns() + 1_000_000_000).unwrap());
        assert!(wait_fd_readable(&reader, now_ns() + 1_000_000_000).unwrap());
    }

    #[test]
    fn wait_fd_readable_times_out_and_a_closed_writer_is_not_data() {
        let (reader, writer) = std::io::pipe().unwrap();
        let start = now_ns();
        assert!(!wait_fd_readable(&reader, start + 2_000_000).unwrap());
        assert!(now_ns() - start >= 2_000_000);
        // A hang-up alone (POLLHUP) does not count as readable, as before.
        drop(writer);
        let start = now_ns();
        assert!(!wait_fd_readable(&reader, start + 1_000_000_000).unwrap());
        assert!(
            now_ns() - start < 1_000_000_000,
            "the hang-up did not end the wait"
        );
    }

    #[test]
    fn a_negative_fd_only_waits_for_the_deadline() {
        let start = now_ns();
        assert!(!wait_readable(-1, start + 1_000_000).unwrap());
        assert!(now_ns() - start >= 1_000_000);
    }

    #[test]
    fn a_signal_cuts_sleeps_and_waits_short() {
        use std::os::unix::thread::JoinHandleExt;
        use std::sync::{Arc, atomic::AtomicBool, atomic::Ordering};
        // A handler, so that SIGUSR2 interrupts instead of killing the test process.
        let seen = Arc::new(AtomicBool::new(false));
        signal_hook::flag::register(signal_hook::consts::SIGUSR2, Arc::clone(&seen)).unwrap();
        let done = Arc::new(AtomicBool::new(false));
        let sleeper = {
            let done = Arc::clone(&done);
            std::thread::spawn(move || {
                let (reader, _writer) = std::io::pipe().unwrap();
                // Without the early return these take 60 s each, and the test fails below.
                let slept = sleep_until_ns(now_ns() + 60_000_000_000);
                let waited = wait_fd_readable(&reader, now_ns() + 60_000_000_000).unwrap();
                done.store(true, Ordering::SeqCst);
                (slept, waited)
            })
        };
        let thread = sleeper.as_pthread_t();
        let give_up = now_ns() + 30_000_000_000;
        while !done.load(Ordering::SeqCst) {
            assert!(
                now_ns() < give_up,
                "a signal did not end the sleep or the wait"
            );
            // SAFETY: the thread is joined only below, so `thread` is a valid pthread_t (its
            // thread may have just ended: the result is not looked at); SIGUSR2 has a handler.
            let _ = unsafe { libc::pthread_kill(thread, libc::SIGUSR2) };
            // A repeat, not a synchronisation: the signal may land before a call blocks.
            sleep_until_ns(now_ns() + 1_000_000);
        }
        assert_eq!(sleeper.join().unwrap(), (false, false));
        assert!(seen.load(Ordering::SeqCst));
    }
}
