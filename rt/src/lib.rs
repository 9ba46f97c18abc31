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
//! - [`stop_on_signals`]: the flag a process's loop polls to end cleanly on SIGINT or SIGTERM.
//! - [`set_parent_death_signal`] and [`parent_pid`]: a child process that ends with its parent.
//! - [`IoError`]: an I/O error with what was being done, the `Io` case of the processes' errors.
//!
//! The system calls go through `rustix`, which checks their arguments in its types; the one
//! left on `libc` is `sched_setscheduler`, which `rustix` does not offer.
//!
//! With the `clap` feature, [`RtArgs`] derives `clap::Args`, so that a binary can flatten the
//! scheduling options into its command line.

use std::io;
use std::num::NonZeroU64;
use std::os::fd::{AsFd, BorrowedFd, RawFd};

use rustix::event::{PollFd, PollFlags};
use rustix::time::{ClockId, Timespec};

/// A signal number, as [`set_parent_death_signal`] takes it (`rt::Signal::TERM`, ...).
pub use rustix::process::Signal;

mod io_error;
mod spin;
pub use io_error::IoError;
pub use spin::{
    LatenessQuantile, PreciseSleeper, SPIN_CAP_NS, realtime, spin_pause, spin_until_ns,
};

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

/// SCHED_FIFO priority plant and controller take by default where the system permits it. Both
/// take the same: two equal-priority FIFO processes that find themselves on one CPU hand it to
/// each other whenever one spins (see [`spin_pause`]), where a higher one would hold it for its
/// whole spin. 80 is cyclictest's customary measuring priority: above the kernel's threaded
/// interrupts (50) and below its own watchdogs (99).
pub const LOOP_PRIORITY: u8 = 80;

/// Which scheduling policy a process asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Scheduling {
    /// SCHED_OTHER, and no memory lock unless asked for (`--rt-priority 0`).
    #[default]
    Other,
    /// SCHED_FIFO at [`LOOP_PRIORITY`] where permitted (root, CAP_SYS_NICE, or an RLIMIT_RTPRIO
    /// that allows it, then at the limit's priority if lower), SCHED_OTHER with one line saying
    /// so where not.
    Auto,
    /// SCHED_FIFO at this priority (1..=99), a warning if refused.
    Fifo(u8),
}

impl std::str::FromStr for Scheduling {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "auto" => Ok(Scheduling::Auto),
            _ => match s.parse::<u8>() {
                Ok(0) => Ok(Scheduling::Other),
                Ok(p @ 1..=99) => Ok(Scheduling::Fifo(p)),
                _ => Err(format!(
                    "`{s}` is not a priority: expected auto, 0 (SCHED_OTHER) or 1-99 (SCHED_FIFO)"
                )),
            },
        }
    }
}

impl std::fmt::Display for Scheduling {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Scheduling::Other => f.write_str("0"),
            Scheduling::Auto => f.write_str("auto"),
            Scheduling::Fifo(p) => write!(f, "{p}"),
        }
    }
}

impl Scheduling {
    /// The SCHED_FIFO priority this asks for on this system, `None` for SCHED_OTHER: what
    /// [`RtOptions::apply`] will get, barring a refusal that no permission check foresees (a
    /// cgroup without real-time runtime). Other programs (the bench's cyclictest) use it to run
    /// with the loop's settings.
    pub fn resolve(self) -> Option<u8> {
        match self {
            Scheduling::Other => None,
            Scheduling::Fifo(p) => Some(p),
            Scheduling::Auto => fifo_permitted(LOOP_PRIORITY),
        }
    }
}

/// The highest SCHED_FIFO priority up to `wanted` this process may take: `wanted` with
/// CAP_SYS_NICE (root has it), else what RLIMIT_RTPRIO allows (`None` when it allows nothing).
pub fn fifo_permitted(wanted: u8) -> Option<u8> {
    // Root has CAP_SYS_NICE unless a container dropped it; then root is refused like anyone.
    if has_cap_sys_nice() {
        return Some(wanted);
    }
    let limit = rustix::process::getrlimit(rustix::process::Resource::Rtprio).current?;
    let allowed = limit.min(u64::from(wanted)) as u8;
    (allowed >= 1).then_some(allowed)
}

/// CAP_SYS_NICE in this process's effective set (`CapEff` of `/proc/self/status`).
fn has_cap_sys_nice() -> bool {
    const CAP_SYS_NICE: u32 = 23;
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            let hex = s
                .lines()
                .find_map(|l| l.strip_prefix("CapEff:"))?
                .trim()
                .to_string();
            u64::from_str_radix(&hex, 16).ok()
        })
        .is_some_and(|caps| caps & (1 << CAP_SYS_NICE) != 0)
}

/// When to lock the process's memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MemoryLock {
    #[default]
    Never,
    /// When SCHED_FIFO was granted: a real-time loop must not wait for the kernel to page.
    WithFifo,
    Always,
}

/// Scheduling settings of a loop process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RtOptions {
    /// Pin the process to this CPU.
    pub cpu: Option<usize>,
    pub scheduling: Scheduling,
    /// Lower the timer slack to this many ns (the default slack of SCHED_OTHER is 50 µs).
    pub timer_slack_ns: Option<u64>,
    /// `mlockall`: what exists is faulted in and locked now, later mappings (iceoryx2's
    /// segments, thread stacks) as their pages are first touched (`MCL_ONFAULT`, so that an
    /// 8 MB thread stack does not become 8 MB resident).
    pub lock_memory: MemoryLock,
    /// Hold `/dev/cpu_dma_latency` at 0 µs while the process runs, as cyclictest does: the
    /// CPUs then poll instead of entering idle states (system-wide, needs root).
    pub no_idle_states: bool,
}

/// Settings that last as long as this value (the `/dev/cpu_dma_latency` request).
#[derive(Debug, Default)]
pub struct RtGuard {
    _cpu_dma_latency: Option<std::fs::File>,
    fifo_priority: Option<u8>,
    memory_locked: bool,
}

impl RtGuard {
    /// The SCHED_FIFO priority the process runs at, `None` under SCHED_OTHER.
    pub fn fifo_priority(&self) -> Option<u8> {
        self.fifo_priority
    }

    pub fn memory_locked(&self) -> bool {
        self.memory_locked
    }
}

/// A setting the system refused; the process carries on without it.
#[derive(Debug, thiserror::Error)]
pub enum RtWarning {
    #[error("cannot pin to CPU {cpu} (available: {available}); running unpinned")]
    Pin { cpu: usize, available: usize },
    #[error("SCHED_FIFO priority {priority} refused ({source}); running under SCHED_OTHER")]
    Fifo { priority: u8, source: io::Error },
    #[error(
        "SCHED_FIFO not permitted (needs root, CAP_SYS_NICE or RLIMIT_RTPRIO >= 1); running under SCHED_OTHER (--rt-priority 0 to say so, or grant one of those)"
    )]
    FifoNotPermitted,
    #[error("cannot set the timer slack to {ns} ns ({source})")]
    TimerSlack { ns: u64, source: io::Error },
    #[error("mlockall refused ({source}); pages may fault in the loop")]
    LockMemory { source: io::Error },
    #[error("cannot hold /dev/cpu_dma_latency at 0 ({source}); CPUs may enter idle states")]
    CpuDmaLatency { source: io::Error },
}

impl RtOptions {
    /// Applies each setting; what the system refused comes back as warnings. Keep the guard
    /// alive for as long as the settings should hold.
    pub fn apply(&self) -> (RtGuard, Vec<RtWarning>) {
        let mut warnings = Vec::new();
        let mut guard = RtGuard::default();
        if self.no_idle_states {
            use std::io::Write;
            match std::fs::OpenOptions::new()
                .write(true)
                .open("/dev/cpu_dma_latency")
            {
                Ok(mut f) => match f.write_all(&0i32.to_ne_bytes()) {
                    Ok(()) => guard._cpu_dma_latency = Some(f),
                    Err(source) => warnings.push(RtWarning::CpuDmaLatency { source }),
                },
                Err(source) => warnings.push(RtWarning::CpuDmaLatency { source }),
            }
        }
        if let Some(ns) = self.timer_slack_ns {
            // 0 would restore the default slack, hence at least 1 ns.
            let slack = NonZeroU64::new(ns.max(1));
            if let Err(e) = rustix::thread::set_current_timer_slack(slack) {
                warnings.push(RtWarning::TimerSlack {
                    ns,
                    source: e.into(),
                });
            }
        }
        if let Some(cpu) = self.cpu {
            let ids = core_affinity::get_core_ids().unwrap_or_default();
            let pinned = ids
                .iter()
                .find(|c| c.id == cpu)
                .is_some_and(|c| core_affinity::set_for_current(*c));
            if !pinned {
                warnings.push(RtWarning::Pin {
                    cpu,
                    available: ids.len(),
                });
            }
        }
        let fifo = match self.scheduling {
            Scheduling::Other => None,
            Scheduling::Fifo(p) => Some(p),
            Scheduling::Auto => {
                let p = fifo_permitted(LOOP_PRIORITY);
                if p.is_none() {
                    warnings.push(RtWarning::FifoNotPermitted);
                }
                p
            }
        };
        if let Some(priority) = fifo {
            let param = libc::sched_param {
                sched_priority: i32::from(priority.clamp(1, 99)),
            };
            // SAFETY: `rustix` has no `sched_setscheduler`. The call only reads `param`, a valid
            // `sched_param` that lives across the call; pid 0 is the calling thread; a policy or
            // priority the kernel refuses comes back as -1 with errno, read right below.
            if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
                guard.fifo_priority = Some(priority);
                REALTIME.store(true, std::sync::atomic::Ordering::Relaxed);
            } else {
                warnings.push(RtWarning::Fifo {
                    priority,
                    source: io::Error::last_os_error(),
                });
            }
        }
        let lock = match self.lock_memory {
            MemoryLock::Never => false,
            MemoryLock::WithFifo => guard.fifo_priority.is_some(),
            MemoryLock::Always => true,
        };
        if lock {
            use rustix::mm::{MlockAllFlags as F, mlockall};
            match mlockall(F::CURRENT).and_then(|()| mlockall(F::CURRENT | F::FUTURE | F::ONFAULT))
            {
                Ok(()) => guard.memory_locked = true,
                Err(e) => warnings.push(RtWarning::LockMemory { source: e.into() }),
            }
        }
        (guard, warnings)
    }
}

static REALTIME: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Current timer slack of this thread, ns (`u64::MAX` should the kernel refuse to tell).
pub fn timer_slack_ns() -> u64 {
    rustix::thread::current_timer_slack().unwrap_or(u64::MAX)
}

/// Asks the kernel to send `signal` to this process when its parent dies (`None` clears the
/// request): `prctl(PR_SET_PDEATHSIG)`. Call it in the child, typically in a
/// `std::os::unix::process::CommandExt::pre_exec` hook (it is one system call, async-signal
/// safe); the request survives `execve` (but for set-user-ID programs) and is not inherited
/// by `fork`.
///
/// Two caveats of the kernel's: "parent" is the *thread* that forked this process, so spawn
/// long-lived children from a thread that outlives them (the main thread); and a parent that
/// died before the call sends nothing, so compare [`parent_pid`] with the expected parent
/// right after it.
pub fn set_parent_death_signal(signal: Option<Signal>) -> io::Result<()> {
    Ok(rustix::process::set_parent_process_death_signal(signal)?)
}

/// The signal [`set_parent_death_signal`] asked for, if any: `prctl(PR_GET_PDEATHSIG)`.
pub fn parent_death_signal() -> io::Result<Option<Signal>> {
    Ok(rustix::process::parent_process_death_signal()?)
}

/// The parent's process id, `None` when the parent is outside this PID namespace (or this is
/// its init process). Once the parent died, this is the reaper that adopted the process.
pub fn parent_pid() -> Option<u32> {
    rustix::process::getppid().map(|pid| pid.as_raw_nonzero().get().unsigned_abs())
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

    #[test]
    fn the_parent_death_signal_round_trips() {
        assert_eq!(parent_death_signal().unwrap(), None);
        set_parent_death_signal(Some(Signal::USR1)).unwrap();
        assert_eq!(parent_death_signal().unwrap(), Some(Signal::USR1));
        set_parent_death_signal(None).unwrap();
        assert_eq!(parent_death_signal().unwrap(), None);
    }

    #[test]
    fn a_child_dies_with_the_thread_that_spawned_it() {
        use std::os::unix::process::{CommandExt, ExitStatusExt};
        use std::process::Command;
        let me = std::process::id();
        // The spawning thread is alive while `pre_exec` runs (spawn waits for the exec), so
        // the request cannot miss the parent; the thread's exit then sends SIGKILL.
        let mut child = std::thread::spawn(move || {
            let mut command = Command::new("sleep");
            command.arg("30");
            // SAFETY: the hook makes two system calls (prctl, getppid) and builds an
            // `io::Error` from a raw errno: no allocation, no lock, async-signal safe.
            unsafe {
                command.pre_exec(move || {
                    set_parent_death_signal(Some(Signal::KILL))?;
                    if parent_pid() == Some(me) {
                        Ok(())
                    } else {
                        Err(io::Error::from_raw_os_error(libc::ESRCH))
                    }
                });
            }
            command.spawn().unwrap()
        })
        .join()
        .unwrap();
        // Were the signal not sent, `sleep` would exit normally after 30 s.
        let status = child.wait().unwrap();
        assert_eq!(status.signal(), Some(libc::SIGKILL), "{status:?}");
    }

    #[test]
    fn parent_pid_agrees_with_proc() {
        let stat = std::fs::read_to_string("/proc/self/stat").unwrap();
        // pid (comm) state ppid ...: the name may hold spaces, so start after its ')'.
        let after_name = &stat[stat.rfind(')').unwrap() + 1..];
        let ppid: u32 = after_name
            .split_whitespace()
            .nth(1)
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(parent_pid(), Some(ppid).filter(|&p| p != 0));
    }

    #[test]
    fn timer_slack_can_be_lowered() {
        let (_guard, warnings) = RtOptions {
            timer_slack_ns: Some(1),
            ..RtOptions::default()
        }
        .apply();
        assert!(warnings.is_empty(), "{warnings:?}");
        assert_eq!(timer_slack_ns(), 1);
    }

    #[test]
    fn scheduling_parses_auto_zero_and_priorities() {
        assert_eq!("auto".parse(), Ok(Scheduling::Auto));
        assert_eq!("0".parse(), Ok(Scheduling::Other));
        assert_eq!("80".parse(), Ok(Scheduling::Fifo(80)));
        assert!("100".parse::<Scheduling>().is_err());
        assert!("fifo".parse::<Scheduling>().is_err());
        for s in [Scheduling::Auto, Scheduling::Other, Scheduling::Fifo(7)] {
            assert_eq!(s.to_string().parse(), Ok(s));
        }
    }

    /// The policy a thread runs under.
    fn policy_of_this_thread() -> i32 {
        // SAFETY: reads the calling thread's policy; no pointers.
        unsafe { libc::sched_getscheduler(0) }
    }

    #[test]
    fn auto_takes_fifo_exactly_where_permitted_and_zero_keeps_sched_other() {
        // Threads of their own: the policy is per thread and ends with it.
        std::thread::spawn(|| {
            let (guard, warnings) = RtOptions {
                scheduling: Scheduling::Other,
                ..RtOptions::default()
            }
            .apply();
            assert!(warnings.is_empty(), "{warnings:?}");
            assert_eq!(guard.fifo_priority(), None);
            assert_eq!(policy_of_this_thread(), libc::SCHED_OTHER);
        })
        .join()
        .unwrap();
        std::thread::spawn(|| {
            let permitted = fifo_permitted(LOOP_PRIORITY);
            assert_eq!(Scheduling::Auto.resolve(), permitted);
            let (guard, warnings) = RtOptions {
                scheduling: Scheduling::Auto,
                ..RtOptions::default()
            }
            .apply();
            assert_eq!(guard.fifo_priority(), permitted, "{warnings:?}");
            let expected = if permitted.is_some() {
                libc::SCHED_FIFO
            } else {
                libc::SCHED_OTHER
            };
            assert_eq!(policy_of_this_thread(), expected);
            // Not permitted: exactly one line saying so.
            assert_eq!(
                warnings.len(),
                usize::from(permitted.is_none()),
                "{warnings:?}"
            );
            assert!(!guard.memory_locked(), "MemoryLock::Never locks nothing");
        })
        .join()
        .unwrap();
    }

    #[test]
    fn an_impossible_cpu_is_a_warning_not_an_error() {
        let (_guard, warnings) = RtOptions {
            cpu: Some(10_000),
            ..RtOptions::default()
        }
        .apply();
        assert!(matches!(
            warnings.as_slice(),
            [RtWarning::Pin { cpu: 10_000, .. }]
        ));
    }
}

/// The scheduling options every loop process takes on its command line (a `clap::Args` with
/// the `clap` feature). Without options a process runs SCHED_FIFO at [`LOOP_PRIORITY`] with its
/// memory locked where the system permits it, SCHED_OTHER where not (`docs/pipeline.md`).
#[derive(Debug, Clone)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct RtArgs {
    /// Pin the process to this CPU.
    #[cfg_attr(feature = "clap", arg(long))]
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority: `auto` takes 80 where permitted (root, CAP_SYS_NICE, RLIMIT_RTPRIO),
    /// with memory locked, and SCHED_OTHER with one line saying so where not; 1-99 asks for
    /// that priority (a warning if refused); 0 keeps SCHED_OTHER.
    #[cfg_attr(feature = "clap", arg(long, default_value = "auto"))]
    pub rt_priority: Scheduling,
    /// Keep the default timer slack (50 µs for SCHED_OTHER) instead of lowering it to 1 ns.
    #[cfg_attr(feature = "clap", arg(long))]
    pub keep_timer_slack: bool,
    /// Lock all memory (mlockall) even under SCHED_OTHER (under SCHED_FIFO it always is).
    #[cfg_attr(feature = "clap", arg(long))]
    pub lock_memory: bool,
    /// Hold /dev/cpu_dma_latency at 0 while running (keeps CPUs out of idle states, as
    /// cyclictest does; system-wide, needs root).
    #[cfg_attr(feature = "clap", arg(long))]
    pub no_idle_states: bool,
}

impl RtArgs {
    pub fn options(&self) -> RtOptions {
        RtOptions {
            cpu: self.cpu,
            scheduling: self.rt_priority,
            timer_slack_ns: (!self.keep_timer_slack).then_some(1),
            lock_memory: if self.lock_memory {
                MemoryLock::Always
            } else {
                MemoryLock::WithFifo
            },
            no_idle_states: self.no_idle_states,
        }
    }
}

/// A global allocator that counts allocations per thread, so that a process can show that its
/// loop thread allocates nothing (helper threads, such as a node watcher, do not count). Install
/// it in a binary with `#[global_allocator] static A: rt::CountingAllocator =
/// rt::CountingAllocator;` and compare [`allocations`] before and after the loop.
pub struct CountingAllocator;

thread_local! {
    static ALLOCATIONS: std::cell::Cell<u64> = const { std::cell::Cell::new(0) };
}

fn count_allocation() {
    // `try_with`: the counter may already be gone while the thread shuts down.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: forwards every call to the system allocator unchanged.
unsafe impl std::alloc::GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        count_allocation();
        // SAFETY: same contract as the caller's.
        unsafe { std::alloc::System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        count_allocation();
        // SAFETY: same contract as the caller's.
        unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
    }
}

/// Heap allocations made so far by the calling thread of a process that installed
/// [`CountingAllocator`] (0 otherwise).
pub fn allocations() -> u64 {
    ALLOCATIONS.try_with(|c| c.get()).unwrap_or(0)
}

/// Peak resident memory of this process (`VmHWM`), bytes.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// What a loop process does before its loop, once its arguments are checked: take the stop
/// flag of SIGINT and SIGTERM, apply `options` and say on stderr (`name: warning: ...`) what
/// could not be applied. Keep the guard for as long as the loop runs.
pub fn enter_loop(
    name: &str,
    options: &RtOptions,
) -> (RtGuard, std::sync::Arc<std::sync::atomic::AtomicBool>) {
    let stop = stop_on_signals();
    let (guard, warnings) = options.apply();
    for warning in warnings {
        eprintln!("{name}: warning: {warning}");
    }
    (guard, stop)
}

/// The `main` of a loop process once its command line is parsed. `config` is what the
/// arguments' checks made of them: an error is a usage error (exit code 2). `check` (`--check`)
/// ends the process there, with success. Otherwise [`enter_loop`] with the options `options`
/// picks for the configuration, then `run` the loop: its summary line, or its error (exit code
/// 1), goes to stderr as `name: ...`, with the settings still held.
pub fn loop_process_main<C, E: std::fmt::Display>(
    name: &str,
    config: Result<C, impl std::fmt::Display>,
    check: bool,
    options: impl FnOnce(&C) -> RtOptions,
    run: impl FnOnce(&C, &std::sync::Arc<std::sync::atomic::AtomicBool>) -> Result<String, E>,
) -> std::process::ExitCode {
    use std::process::ExitCode;
    let config = match config {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{name}: {e}");
            return ExitCode::from(2);
        }
    };
    if check {
        return ExitCode::SUCCESS;
    }
    let (_guard, stop) = enter_loop(name, &options(&config));
    match run(&config, &stop) {
        Ok(summary) => {
            eprintln!("{name}: {summary}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{name}: {e}");
            ExitCode::FAILURE
        }
    }
}

/// A flag set by SIGINT or SIGTERM: a process's loops poll it and end through their own
/// teardown (leaving the bus, writing their files) instead of dying mid-period.
pub fn stop_on_signals() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    use std::sync::{Arc, atomic::AtomicBool};
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop)).expect("a signal handler");
    }
    stop
}

/// Puts the calling thread under SCHED_OTHER at a low priority (nice 10), for helper threads of a
/// real-time process (they inherit its policy otherwise).
pub fn demote_current_thread() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `rustix` has no `sched_setscheduler`. The call only reads `param`, a valid
    // `sched_param` that lives across the call; pid 0 is the calling thread. Best effort: a
    // refusal leaves the thread as it was.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
    // Linux applies PRIO_PROCESS with pid 0 ("None") to the calling thread. Best effort too.
    let _ = rustix::process::setpriority_process(None, 10);
}
