use std::io;
use std::path::Path;

/// An I/O error and what was being done when it came ("creating out/", "cannot write
/// runs/pso.json"), said as `{what}: {source}`: the `Io` case of every process crate's error,
/// written once so that they all say it alike.
#[derive(Debug, thiserror::Error)]
#[error("{what}: {source}")]
pub struct IoError {
    pub what: String,
    pub source: io::Error,
}

impl IoError {
    /// For `map_err`: the error of doing `what`.
    pub fn doing(what: impl Into<String>) -> impl FnOnce(io::Error) -> IoError {
        let what = what.into();
        move |source| IoError { what, source }
    }

    /// For `map_err`: the error of writing `path` (`cannot write {path}`). The message is made
    /// only when there is an error, so that a call on every write costs nothing.
    pub fn cannot_write(path: &Path) -> impl FnOnce(io::Error) -> IoError + '_ {
        move |source| IoError {
            what: format!("cannot write {}", path.display()),
            source,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn says_what_was_being_done_and_keeps_the_cause_as_its_source() {
        let e = IoError::cannot_write(Path::new("out/run.json"))(io::Error::other("disk full"));
        assert_eq!(e.to_string(), "cannot write out/run.json: disk full");
        let source = std::error::Error::source(&e).expect("the I/O error");
        assert_eq!(source.to_string(), "disk full");
        let e = IoError::doing("creating out")(io::Error::other("read-only"));
        assert_eq!(e.to_string(), "creating out: read-only");
    }
}
