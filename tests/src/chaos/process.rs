//! A process of a trial: started, signalled, reaped and restarted through the supervisor.

use super::*;

/// A process of the flight and the command line that started it (and restarts it), supervised.
pub(super) struct Proc {
    pub(super) name: &'static str,
    pub(super) args: Vec<String>,
    pub(super) child: Option<supervisor::Proc>,
}

impl Proc {
    pub(super) fn start(&mut self, dir: &Path) -> std::io::Result<()> {
        let log = File::options()
            .create(true)
            .append(true)
            .open(dir.join(format!("{}.log", self.name)))?;
        let bin = match self.name {
            "worker" | "tuner" => "tuner",
            n => n,
        };
        let mut command = Command::new(binary(bin));
        command
            .args(&self.args)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log);
        self.child =
            Some(supervisor::Proc::spawn(self.name, &mut command).map_err(std::io::Error::other)?);
        Ok(())
    }

    pub(super) fn signal(&self, signal: Signal) {
        if let Some(c) = &self.child {
            c.signal(signal);
        }
    }

    /// Reaps the process if it has exited; its exit status then.
    pub(super) fn exited(&mut self) -> Option<std::process::ExitStatus> {
        let child = self.child.as_mut()?;
        child.wait(0, None).ok()?;
        let status = child.exit()?.status();
        self.child = None;
        Some(status)
    }

    pub(super) fn running(&self) -> bool {
        self.child.is_some()
    }

    /// SIGCONT (it may be stopped), then the supervisor's SIGTERM, grace period, SIGKILL.
    pub(super) fn stop(&mut self) {
        if let Some(mut child) = self.child.take() {
            child.signal(Signal::CONT);
            let _ = supervisor::terminate_all(std::slice::from_mut(&mut child));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.stop();
    }
}
