//! SIGINT and SIGTERM end a supervised run early, but only through its own teardown: every process
//! it started is stopped and reaped and its iceoryx2 domain cleaned before it exits. A second
//! signal does not cut the teardown short: the flag is only ever set.

use std::io;
use std::os::fd::{AsFd, BorrowedFd};
use std::os::unix::net::UnixStream;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Set once SIGINT or SIGTERM arrived.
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
        for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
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
