//! This process as the kernel sees it: the signal its parent's death sends, its parent, its peak
//! memory.

use std::io;

use rustix::process::Signal;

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

/// Peak resident memory of this process (`VmHWM`), bytes.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
