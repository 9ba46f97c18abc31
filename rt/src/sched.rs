//! Scheduling settings of a loop process: CPU pinning, SCHED_FIFO, timer slack, memory locking,
//! and the command-line options they come from.

use std::io;
use std::num::NonZeroU64;

/// SCHED_FIFO priority plant and controller take by default where the system permits it. Both
/// take the same: two equal-priority FIFO processes that find themselves on one CPU hand it to
/// each other whenever one spins (see [`spin_pause`](crate::spin_pause)), where a higher one
/// would hold it for its whole spin. 80 is cyclictest's customary measuring priority: above the
/// kernel's threaded interrupts (50) and below its own watchdogs (99).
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

/// Set once SCHED_FIFO is granted, for [`crate::realtime`]: spins yield under it.
pub(crate) static REALTIME: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

/// Current timer slack of this thread, ns (`u64::MAX` should the kernel refuse to tell).
pub fn timer_slack_ns() -> u64 {
    rustix::thread::current_timer_slack().unwrap_or(u64::MAX)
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

#[cfg(test)]
mod tests {
    use super::*;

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
