//! Started processes. Each runs in its own process group, so a terminal's Ctrl-C reaches only the
//! supervisor, which then stops them itself; each gets SIGTERM from the kernel should the
//! supervisor die without reaping it (`PR_SET_PDEATHSIG`, SIGKILL of the supervisor included);
//! each is watched through a pidfd, so that waiting for "any of these to exit, a signal, or a
//! deadline" is one `ppoll`; each is reaped with `wait4`, which reports the CPU time it used.

use std::io;
use std::os::fd::{AsFd, OwnedFd};
use std::os::unix::process::CommandExt;
use std::process::{ChildStderr, ChildStdin, ChildStdout, Command};

use rustix::event::{PollFd, PollFlags};
use rustix::process::{Pid, PidfdFlags, Signal};

use crate::{Stop, SupervisorError};

/// How long a process has to finish after SIGTERM before it is killed.
pub const GRACE_NS: u64 = 2_000_000_000;

/// A started process; dropping it stops it as [`terminate_all`] does if it is still running
/// (SIGKILL alone would leave behind what it cleans up on SIGTERM, such as its shared memory).
pub struct Proc {
    name: String,
    pid: Pid,
    pidfd: OwnedFd,
    stdin: Option<ChildStdin>,
    stdout: Option<ChildStdout>,
    stderr: Option<ChildStderr>,
    started_ns: u64,
    exit: Option<Exit>,
}

/// How a process ended and what it cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exit {
    /// The raw `wait4` status.
    status: i32,
    /// User plus system CPU time.
    pub cpu_ns: u64,
    /// From its start to its exit.
    pub wall_ns: u64,
}

impl Exit {
    pub fn success(&self) -> bool {
        self.code() == Some(0)
    }

    /// The same as std's exit status.
    pub fn status(&self) -> std::process::ExitStatus {
        std::os::unix::process::ExitStatusExt::from_raw(self.status)
    }

    /// The exit code, if the process exited rather than being killed by a signal.
    pub fn code(&self) -> Option<i32> {
        libc::WIFEXITED(self.status).then(|| libc::WEXITSTATUS(self.status))
    }

    /// The signal that killed the process, if one did.
    pub fn signal(&self) -> Option<i32> {
        libc::WIFSIGNALED(self.status).then(|| libc::WTERMSIG(self.status))
    }

    pub fn describe(&self) -> String {
        match (self.code(), self.signal()) {
            (Some(code), _) => format!("exited with code {code}"),
            (_, Some(signal)) => format!("was killed by signal {signal}"),
            _ => format!("ended with wait status {:#x}", self.status),
        }
    }

    /// CPU time over wall time: 1.0 is one core busy for the whole lifetime.
    pub fn cpu_share(&self) -> f64 {
        self.cpu_ns as f64 / self.wall_ns.max(1) as f64
    }
}

/// Why a wait returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Waited {
    /// At least one of the processes exited (and was reaped), or none was left running.
    Exited,
    Deadline,
    Stopped,
}

impl Proc {
    /// Starts `command` as `name`. The kernel sends the child SIGTERM should the thread that
    /// spawns it die, so spawn from a thread that outlives the child (the main thread).
    pub fn spawn(name: &str, command: &mut Command) -> Result<Proc, SupervisorError> {
        let parent = std::process::id();
        command.process_group(0);
        // SAFETY: the closure runs between fork and exec; prctl and getppid are
        // async-signal-safe system calls and the closure allocates nothing.
        unsafe {
            command.pre_exec(move || {
                rt::set_parent_death_signal(Some(Signal::TERM))?;
                // The parent may have died before the signal was armed: then it never comes.
                if rt::parent_pid() != Some(parent) {
                    return Err(io::Error::from_raw_os_error(libc::ESRCH));
                }
                Ok(())
            });
        }
        let spawn_error = |source| SupervisorError::Spawn {
            name: name.to_string(),
            source,
        };
        let started_ns = rt::now_ns();
        let mut child = command.spawn().map_err(spawn_error)?;
        let pid = Pid::from_raw(child.id() as i32).expect("a child's pid is positive");
        let (stdin, stdout, stderr) =
            (child.stdin.take(), child.stdout.take(), child.stderr.take());
        // The pid is our unreaped child, so it cannot have been reused.
        let pidfd = match rustix::process::pidfd_open(pid, PidfdFlags::empty()) {
            Ok(fd) => fd,
            Err(e) => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(spawn_error(e.into()));
            }
        };
        // `child` is dropped without waiting (std's Child neither kills nor reaps on drop); from
        // here on `Proc` reaps the process.
        Ok(Proc {
            name: name.to_string(),
            pid,
            pidfd,
            stdin,
            stdout,
            stderr,
            started_ns,
            exit: None,
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    pub fn pid(&self) -> u32 {
        self.pid.as_raw_nonzero().get() as u32
    }

    pub fn exit(&self) -> Option<Exit> {
        self.exit
    }

    /// The child's stdin, when it was piped.
    pub fn take_stdin(&mut self) -> Option<ChildStdin> {
        self.stdin.take()
    }

    /// The child's stdout, when it was piped.
    pub fn take_stdout(&mut self) -> Option<ChildStdout> {
        self.stdout.take()
    }

    /// The child's stderr, when it was piped.
    pub fn take_stderr(&mut self) -> Option<ChildStderr> {
        self.stderr.take()
    }

    /// Waits for this process to exit, a signal (when `stop` is given), or `deadline_ns`.
    pub fn wait(
        &mut self,
        deadline_ns: u64,
        stop: Option<&Stop>,
    ) -> Result<Waited, SupervisorError> {
        wait_any(std::slice::from_mut(self), deadline_ns, stop)
    }

    /// Sends `signal` to the process alone (not its group); nothing once it is reaped.
    pub fn signal(&self, signal: Signal) {
        if self.exit.is_none() {
            // The pid is our unreaped child's; an error means it exited already.
            let _ = rustix::process::kill_process(self.pid, signal);
        }
    }

    /// Sends `signal` to the process's group: the process and whatever it started.
    pub fn signal_group(&self, signal: Signal) {
        if self.exit.is_none() {
            // The group leader is not reaped yet, so the group id cannot have been reused.
            let _ = rustix::process::kill_process_group(self.pid, signal);
        }
    }

    /// Reaps the process; kills its group first if it is still running.
    pub fn reap(&mut self) -> Result<Exit, SupervisorError> {
        if let Some(exit) = self.exit {
            return Ok(exit);
        }
        // Members a group leader leaves behind (stress-ng's workers) go with it.
        self.signal_group(Signal::KILL);
        let pid = self.pid.as_raw_nonzero().get();
        let mut status = 0;
        // SAFETY: rusage is plain data, filled in by wait4.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        loop {
            // SAFETY: valid pointers to a status and a rusage; rustix's wait has no rusage.
            let rc = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
            if rc == pid {
                break;
            }
            let e = io::Error::last_os_error();
            if e.kind() != io::ErrorKind::Interrupted {
                return Err(SupervisorError::io(format!("reaping {}", self.name))(e));
            }
        }
        let tv = |t: libc::timeval| t.tv_sec as u64 * 1_000_000_000 + t.tv_usec as u64 * 1000;
        let exit = Exit {
            status,
            cpu_ns: tv(usage.ru_utime) + tv(usage.ru_stime),
            wall_ns: rt::now_ns() - self.started_ns,
        };
        self.exit = Some(exit);
        Ok(exit)
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = terminate_all(std::slice::from_mut(self));
    }
}

/// Waits until one of `procs` exits (reaping every one that has), a signal arrives (when `stop`
/// is given), or `deadline_ns` passes.
pub fn wait_any(
    procs: &mut [Proc],
    deadline_ns: u64,
    stop: Option<&Stop>,
) -> Result<Waited, SupervisorError> {
    loop {
        if stop.is_some_and(Stop::is_set) {
            return Ok(Waited::Stopped);
        }
        let running: Vec<usize> = (0..procs.len())
            .filter(|&i| procs[i].exit.is_none())
            .collect();
        if running.is_empty() {
            return Ok(Waited::Exited);
        }
        let ready: Vec<usize> = {
            let mut fds: Vec<PollFd> = running
                .iter()
                .map(|&i| PollFd::new(&procs[i].pidfd, PollFlags::IN))
                .chain(stop.map(|s| PollFd::from_borrowed_fd(s.fd(), PollFlags::IN)))
                .collect();
            // A deadline already past still looks once, so that it serves as a check.
            let left = deadline_ns.saturating_sub(rt::now_ns());
            let timeout = rustix::time::Timespec {
                tv_sec: (left / 1_000_000_000) as i64,
                tv_nsec: (left % 1_000_000_000) as i64,
            };
            match rustix::event::poll(&mut fds, Some(&timeout)) {
                Ok(0) => return Ok(Waited::Deadline),
                Ok(_) => {}
                Err(rustix::io::Errno::INTR) => continue,
                Err(e) => return Err(SupervisorError::io("waiting for processes")(e.into())),
            }
            running
                .iter()
                .zip(&fds)
                .filter(|(_, fd)| !fd.revents().is_empty())
                .map(|(&i, _)| i)
                .collect()
        };
        for &i in &ready {
            procs[i].reap()?;
        }
        if !ready.is_empty() {
            return Ok(Waited::Exited);
        }
    }
}

/// Stops every process still running: SIGTERM to each group at once, up to [`GRACE_NS`] for them
/// to finish (the monitor writes its files then), SIGKILL for the rest; all reaped.
pub fn terminate_all(procs: &mut [Proc]) -> Result<(), SupervisorError> {
    for p in procs.iter() {
        p.signal_group(Signal::TERM);
    }
    let deadline = rt::now_ns() + GRACE_NS;
    while procs.iter().any(|p| p.exit.is_none()) {
        if wait_any(procs, deadline, None)? == Waited::Deadline {
            break;
        }
    }
    for p in procs.iter_mut() {
        p.reap()?;
    }
    Ok(())
}

impl AsFd for Proc {
    /// The pidfd: readable once the process has exited.
    fn as_fd(&self) -> std::os::fd::BorrowedFd<'_> {
        self.pidfd.as_fd()
    }
}
