//! One launch per domain. The decision is the kernel's: an exclusive `flock` on a per-domain
//! file, which it releases when the holder dies, SIGKILL included, so a crashed launch never
//! leaves a stale lock. The file holds the holder's pid, for the refusal message.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::PathBuf;

use bus::Domain;
use rustix::fs::FlockOperation;

use crate::SupervisorError;

/// Held for as long as a launch runs on its domain.
#[derive(Debug)]
pub struct DomainLock {
    _file: File,
    path: PathBuf,
}

impl DomainLock {
    /// Where the lock of `domain` lives: beside iceoryx2's own files, one name per domain (no
    /// domain's lock file name is a prefix of another's: the name ends in `.lock`).
    pub fn path(domain: &Domain) -> PathBuf {
        std::env::temp_dir().join(format!("quadloop-{}.lock", domain.name()))
    }

    /// Takes the lock of `domain`, or fails at once naming the pid that holds it.
    pub fn acquire(domain: &Domain) -> Result<DomainLock, SupervisorError> {
        let path = Self::path(domain);
        let io = |what: &str| SupervisorError::io(format!("{what} {}", path.display()));
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .open(&path)
            .map_err(io("opening"))?;
        if rustix::fs::flock(&file, FlockOperation::NonBlockingLockExclusive).is_err() {
            let mut holder = String::new();
            let _ = file.read_to_string(&mut holder);
            return Err(SupervisorError::DomainTaken {
                domain: domain.name().to_string(),
                holder: match holder.trim() {
                    "" => "unknown".to_string(),
                    pid => pid.to_string(),
                },
            });
        }
        file.set_len(0).map_err(io("truncating"))?;
        file.rewind().map_err(io("rewinding"))?;
        write!(file, "{}", std::process::id()).map_err(io("writing"))?;
        Ok(DomainLock { _file: file, path })
    }

    pub fn file(&self) -> &std::path::Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_on_the_same_domain_is_refused_with_the_holders_pid() {
        let domain = Domain::new(&format!("lock{}", std::process::id())).unwrap();
        let first = DomainLock::acquire(&domain).unwrap();
        match DomainLock::acquire(&domain) {
            Err(SupervisorError::DomainTaken { holder, .. }) => {
                assert_eq!(holder, std::process::id().to_string())
            }
            other => panic!("expected a refusal, got {other:?}"),
        }
        // A neighbour whose name starts with this one's is another lock.
        let neighbour = Domain::new(&format!("lock{}_2", std::process::id())).unwrap();
        let second = DomainLock::acquire(&neighbour).unwrap();
        drop(first);
        let again = DomainLock::acquire(&domain).unwrap();
        let paths = [again.file().to_path_buf(), second.file().to_path_buf()];
        drop((again, second));
        for p in paths {
            let _ = std::fs::remove_file(p);
        }
    }
}
