use std::path::PathBuf;

/// Everything that stops a benchmark, reported once by `main`.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Io(#[from] rt::IoError),
    #[error(transparent)]
    Bus(#[from] bus::BusError),
    #[error(transparent)]
    Plot(#[from] plots::PlotError),
    #[error(transparent)]
    Supervisor(#[from] supervisor::SupervisorError),
    #[error("{} not found next to the bench; build it with `cargo build --release -p plant -p controller -p monitor`", path.display())]
    MissingBinary { path: PathBuf },
    #[error("{name} {status}{}", hint.as_deref().map(|h| format!(" ({h})")).unwrap_or_default())]
    Failed {
        name: String,
        status: String,
        hint: Option<String>,
    },
    #[error("{name} did not finish within {seconds} s")]
    Timeout { name: String, seconds: u64 },
    #[error("{transport}: {detail}")]
    Protocol {
        transport: &'static str,
        detail: String,
    },
    #[error("iceoryx2 domain `{domain}` left files behind: {}", files.join(", "))]
    Leftovers { domain: String, files: Vec<String> },
    #[error("cannot read {}: {detail}", path.display())]
    Parse { path: PathBuf, detail: String },
    #[error("{failed} of {total} pipeline cases failed; see {}", report.display())]
    CasesFailed {
        failed: usize,
        total: usize,
        report: PathBuf,
    },
    #[error("interrupted")]
    Interrupted,
    #[error("--out {}: cannot write there: {source}", path.display())]
    OutUnwritable {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl BenchError {
    /// The process's exit code: 2 for what the user's arguments got wrong, else 1.
    pub fn exit_code(&self) -> u8 {
        match self {
            BenchError::OutUnwritable { .. } => 2,
            _ => 1,
        }
    }

    /// Wraps an I/O error with what was being done.
    pub fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> BenchError {
        let io = rt::IoError::doing(what);
        move |source| io(source).into()
    }
}
