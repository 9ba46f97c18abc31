use std::path::PathBuf;

use scenario::ConfigError;

/// Why a tuner command failed. Bad input is a [`TunerError::Config`] (exit code 2).
#[derive(Debug, thiserror::Error)]
pub enum TunerError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Io(#[from] rt::IoError),
    #[error(transparent)]
    Plot(#[from] plots::PlotError),
    #[error(transparent)]
    Bus(#[from] bus::BusError),
    /// A process the tuner relies on (worker, plant, controller) is missing or misbehaves.
    #[error("{0}")]
    Process(String),
    /// SIGINT or SIGTERM before the tuning's end (exit code 130).
    #[error("stopped by a signal before the tuning's end; the tuning in progress is not written")]
    Interrupted,
}

impl From<std::convert::Infallible> for TunerError {
    fn from(never: std::convert::Infallible) -> TunerError {
        match never {}
    }
}

impl TunerError {
    /// 2 for bad input (like a usage error), 130 when interrupted, 1 for everything else.
    pub fn exit_code(&self) -> i32 {
        match self {
            TunerError::Config(_) => 2,
            TunerError::Interrupted => 130,
            _ => 1,
        }
    }

    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> TunerError {
        let path = path.into();
        move |source| rt::IoError::cannot_write(&path)(source).into()
    }
}
