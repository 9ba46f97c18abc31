//! The "loaded" machine: a bounded CPU load from stress-ng beside what is measured.

use std::fs::File;
use std::path::Path;
use std::process::{Command, Stdio};

use crate::error::BenchError;
use supervisor::{Proc, Waited};

/// The load, as the reports describe it.
pub const DESCRIPTION: &str = "`stress-ng --cpu 2 --cpu-load 50 --timeout <S+5>s`: two CPU \
    workers (stress-ng's default mix of CPU methods), each busy 50 % of the time, not pinned: \
    about one of the two cores' worth of competing work";

/// A running load; [`Load::stop`] ends it (and so does stress-ng's own timeout, should the bench
/// die).
pub struct Load {
    proc: Proc,
}

impl Load {
    /// Starts the load for at most `seconds`; stress-ng's output goes to `log`.
    pub fn start(seconds: u64, log: &Path) -> Result<Load, BenchError> {
        let what = || format!("creating {}", log.display());
        let file = File::create(log).map_err(BenchError::io(what()))?;
        let err = file.try_clone().map_err(BenchError::io(what()))?;
        let proc = Proc::spawn(
            "stress-ng",
            Command::new("stress-ng")
                .args(["--cpu", "2", "--cpu-load", "50"])
                .arg("--timeout")
                .arg(format!("{seconds}s"))
                .stdin(Stdio::null())
                .stdout(file)
                .stderr(err),
        )?;
        Ok(Load { proc })
    }

    /// Stops the load and reaps it. An error when stress-ng had ended by itself: then the load
    /// was missing for part of what it should have loaded.
    pub fn stop(mut self, log: &Path) -> Result<(), BenchError> {
        let ended_early = self.proc.wait(0, None)? == Waited::Exited;
        supervisor::terminate_all(std::slice::from_mut(&mut self.proc))?;
        match self.proc.exit() {
            Some(exit) if ended_early => Err(BenchError::Failed {
                name: "stress-ng".into(),
                status: format!("{} before the measurement ended", exit.describe()),
                hint: Some(format!("see {}", log.display())),
            }),
            _ => Ok(()),
        }
    }
}
