//! SIGINT, SIGTERM and SIGHUP (the terminal closed) end a supervised run early, but only through its own teardown: every process
//! it started is stopped and reaped and its iceoryx2 domain cleaned before it exits. A second
//! signal does not cut the teardown short: the flag is only ever set.

use std::io;
use std::os::fd::{AsFd, BorrowedFd};
use std::os::unix::net::UnixStream;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Set once SIGINT, SIGTERM or SIGHUP arrived.
pub struct Stop {
    flag: Arc<AtomicBool>,
    /// Readable once a signal arrived, so that a blocking wait on processes wakes for it too
    /// (a flag alone can be set just before the wait starts and be missed until its deadline).
    wake: UnixStream,
}

impl Stop {
    pub fn install() -> io::Result<Stop> {
        let flag = Arc::new(AtomicBool::new(false));
        let (wake, notify) = UnixStream::pair()?;
        use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
        // SIGHUP too: a launch whose terminal closed would otherwise die by the signal and leave
        // its domain's files to the next launch.
        for signal in [SIGINT, SIGTERM, SIGHUP] {
            signal_hook::flag::register(signal, Arc::clone(&flag))?;
            signal_hook::low_level::pipe::register(signal, notify.try_clone()?)?;
        }
        Ok(Stop { flag, wake })
    }

    #[inline]
    pub fn is_set(&self) -> bool {
        self.flag.load(Ordering::Relaxed)
    }

    /// The descriptor that becomes readable when a signal arrives.
    pub fn fd(&self) -> BorrowedFd<'_> {
        self.wake.as_fd()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hangup_stops_the_run_and_wakes_its_waits() {
        let stop = Stop::install().unwrap();
        assert!(!stop.is_set());
        rustix::process::kill_process(rustix::process::getpid(), rustix::process::Signal::HUP)
            .unwrap();
        // Another thread of the test may take the signal, after kill returns: wait for the
        // wake-up descriptor (bounded), whose handler runs after the flag's.
        let fd = stop.fd();
        let mut fds = [rustix::event::PollFd::new(
            &fd,
            rustix::event::PollFlags::IN,
        )];
        let timeout = rustix::time::Timespec {
            tv_sec: 10,
            tv_nsec: 0,
        };
        assert_eq!(rustix::event::poll(&mut fds, Some(&timeout)).unwrap(), 1);
        assert!(stop.is_set());
    }
}
