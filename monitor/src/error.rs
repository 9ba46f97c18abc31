use std::path::{Path, PathBuf};

use bus::BusError;

#[derive(Debug, thiserror::Error)]
pub enum MonitorError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error("cannot write {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Plot(#[from] plots::PlotError),
    #[error(transparent)]
    FlightLog(#[from] flightlog::FlightLogError),
}

/// Maps an I/O error on `path` to a [`MonitorError`].
pub fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> MonitorError + '_ {
    move |source| MonitorError::Io {
        path: path.to_path_buf(),
        source,
    }
}
