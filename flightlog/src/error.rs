use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum FlightLogError {
    #[error("--record must be mcap, csv or both, got `{0}`")]
    Record(String),
    #[error("cannot write {}: {source}", path.display())]
    Mcap {
        path: PathBuf,
        source: mcap::McapError,
    },
    #[error("cannot create {}: {source}", path.display())]
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("the live view cannot listen on {addr}: {source}")]
    Listen {
        addr: String,
        source: std::io::Error,
    },
}
