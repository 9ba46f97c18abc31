use std::path::Path;

use bus::BusError;

#[derive(Debug, thiserror::Error)]
pub enum MonitorError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error(transparent)]
    Io(#[from] rt::IoError),
    #[error(transparent)]
    Plot(#[from] plots::PlotError),
    #[error(transparent)]
    FlightLog(#[from] flightlog::FlightLogError),
}

/// Maps an I/O error on `path` to a [`MonitorError`].
pub fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> MonitorError + '_ {
    move |source| rt::IoError::cannot_write(path)(source).into()
}
