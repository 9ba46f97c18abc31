/// Why supervising failed.
#[derive(Debug, thiserror::Error)]
pub enum SupervisorError {
    #[error("cannot start {name}: {source}")]
    Spawn {
        name: String,
        source: std::io::Error,
    },
    #[error(transparent)]
    Io(#[from] rt::IoError),
    #[error(transparent)]
    Bus(#[from] bus::BusError),
    #[error("{name} {how} before it was on the bus")]
    DiedEarly { name: String, how: String },
    #[error("{name} was not on the bus of domain `{domain}` after {waited_ms} ms")]
    NotReady {
        name: String,
        domain: String,
        waited_ms: u64,
    },
    #[error("stopped by a signal")]
    Stopped,
    #[error(
        "domain `{domain}` is taken by a running launch (pid {holder}); pick another with --domain"
    )]
    DomainTaken { domain: String, holder: String },
    #[error("{} is owned by uid {uid}, not by this user: not a lock to trust", path.display())]
    ForeignLock { path: std::path::PathBuf, uid: u32 },
    #[error("{} {reason}: not a lock to trust", path.display())]
    SuspectLock {
        path: std::path::PathBuf,
        reason: &'static str,
    },
}

impl SupervisorError {
    pub fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> SupervisorError {
        let io = rt::IoError::doing(what);
        move |source| io(source).into()
    }
}
