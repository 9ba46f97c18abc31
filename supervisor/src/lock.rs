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
    ///
    /// Fixed, not `TMPDIR`'s: iceoryx2's paths do not follow `TMPDIR` either, and two launches
    /// with different ones would each take a lock of their own on one domain.
    pub fn path(domain: &Domain) -> PathBuf {
        PathBuf::from(format!("/tmp/quadloop-{}.lock", domain.name()))
    }

    /// Takes the lock of `domain`, or fails at once naming the pid that holds it.
    pub fn acquire(domain: &Domain) -> Result<DomainLock, SupervisorError> {
        let path = Self::path(domain);
        let io = |what: &str| SupervisorError::io(format!("{what} {}", path.display()));
        // /tmp is everyone's: a link planted at the lock's name must not make the launch
        // truncate the file it points to, and a file planted there is not ours to trust. An
        // existing file is opened without O_CREAT: with `fs.protected_regular` (systemd's default)
        // O_CREAT on another user's file in sticky /tmp fails even for root, and the owner check
        // below would never be reached.
        let open = |create: bool| {
            OpenOptions::new()
                .read(true)
                .write(true)
                .create_new(create)
                .mode(0o600)
                .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
                .open(&path)
        };
        let mut file = match open(false) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => match open(true) {
                // Another launch created it in between.
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => open(false),
                created => created,
            },
            opened => opened,
        }
        .map_err(io("opening (not following a symbolic link)"))?;
        let stat = rustix::fs::fstat(&file).map_err(|e| io("reading")(e.into()))?;
        let uid = stat.st_uid;
        if uid != rustix::process::geteuid().as_raw() {
            return Err(SupervisorError::ForeignLock { path, uid });
        }
        // O_NOFOLLOW stops symbolic links only: a hard link planted at the name would have the
        // launch truncate the file it shares (and a FIFO or device is no lock file either).
        let regular = rustix::fs::FileType::from_raw_mode(stat.st_mode).is_file();
        if !regular || stat.st_nlink != 1 {
            return Err(SupervisorError::SuspectLock {
                path,
                reason: if regular {
                    "has other hard links"
                } else {
                    "is not a regular file"
                },
            });
        }
        if !take_exclusive(&file) {
            // The holder writes its pid; anything else (a file planted with text meant for the
            // terminal) is not repeated.
            let mut holder = String::new();
            let _ = (&file).take(16).read_to_string(&mut holder);
            let pid = holder.trim();
            // A holder that has just taken the lock may not have written its pid yet: the
            // kernel's list of locks names it all the same.
            let holder = if !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()) {
                pid.to_string()
            } else {
                flock_holder(&stat).map_or("unknown".to_string(), |pid| pid.to_string())
            };
            return Err(SupervisorError::DomainTaken {
                domain: domain.name().to_string(),
                holder,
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

/// The pid holding a `flock` on the file of `stat`, from `/proc/locks` (`FLOCK ADVISORY WRITE
/// <pid> <major>:<minor>:<inode> ...`, device numbers in hex).
fn flock_holder(stat: &rustix::fs::Stat) -> Option<u32> {
    let dev = stat.st_dev;
    let file = format!(
        "{:02x}:{:02x}:{}",
        rustix::fs::major(dev),
        rustix::fs::minor(dev),
        stat.st_ino
    );
    std::fs::read_to_string("/proc/locks")
        .ok()?
        .lines()
        .find_map(|line| {
            let f: Vec<&str> = line.split_whitespace().collect();
            (f.get(1) == Some(&"FLOCK") && f.get(5) == Some(&file.as_str()))
                .then(|| f.get(4)?.parse().ok())
                .flatten()
        })
}

/// Takes the kernel's exclusive `flock` on `file` without waiting: false when another open file
/// holds it. The lock lasts as long as `file` is open, and the kernel drops it when the holder
/// dies, SIGKILL included.
pub fn take_exclusive(file: &File) -> bool {
    rustix::fs::flock(file, FlockOperation::NonBlockingLockExclusive).is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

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

    #[test]
    fn a_lock_file_of_another_user_is_refused_naming_its_owner() {
        let domain = Domain::new(&format!("lockforeign{}", std::process::id())).unwrap();
        let path = DomainLock::path(&domain);
        std::fs::write(&path, "").unwrap();
        // Only root can give a file away; elsewhere there is no other user's file to plant.
        if let Err(e) = std::os::unix::fs::chown(&path, Some(65534), None) {
            let _ = std::fs::remove_file(&path);
            assert_eq!(e.kind(), std::io::ErrorKind::PermissionDenied, "{e}");
            rt::say!("not root: no file of another user can be made, nothing to check");
            return;
        }
        let refused = DomainLock::acquire(&domain);
        let _ = std::fs::remove_file(&path);
        match refused {
            Err(SupervisorError::ForeignLock { uid, path: named }) => {
                assert_eq!((uid, named), (65534, path))
            }
            other => panic!("expected a refusal, got {other:?}"),
        }
    }

    /// Plants `plant(victim, lock path)` at the lock's name of a fresh domain, tries to take
    /// the lock, cleans up; returns the attempt and the victim's contents afterwards. The
    /// victim lives beside the lock files (a hard link cannot cross file systems).
    fn acquire_over_planted(
        tag: &str,
        plant: fn(&Path, &Path) -> std::io::Result<()>,
    ) -> (Result<DomainLock, SupervisorError>, String) {
        let domain = Domain::new(&format!("{tag}{}", std::process::id())).unwrap();
        let dir = PathBuf::from(format!("/tmp/{tag}-victim-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let victim = dir.join("victim.txt");
        std::fs::write(&victim, "IMPORTANT\n").unwrap();
        let path = DomainLock::path(&domain);
        let _ = std::fs::remove_file(&path);
        plant(&victim, &path).unwrap();
        let refused = DomainLock::acquire(&domain);
        let target = std::fs::read_to_string(&victim).unwrap();
        let _ = std::fs::remove_file(&path);
        let _ = std::fs::remove_dir_all(&dir);
        (refused, target)
    }

    #[test]
    fn a_hard_link_planted_at_the_locks_name_is_refused_and_its_target_untouched() {
        let (refused, target) = acquire_over_planted("lockhard", |v, p| std::fs::hard_link(v, p));
        match refused {
            Err(SupervisorError::SuspectLock { reason, .. }) => {
                assert_eq!(reason, "has other hard links")
            }
            other => panic!("expected a refusal, got {other:?}"),
        }
        assert_eq!(target, "IMPORTANT\n");
    }

    #[test]
    fn a_link_planted_at_the_locks_name_is_refused_and_its_target_untouched() {
        let (refused, target) =
            acquire_over_planted("locklink", |v, p| std::os::unix::fs::symlink(v, p));
        let err = refused.expect_err("a planted link is not a lock");
        assert!(err.to_string().contains("symbolic link"), "{err}");
        assert_eq!(target, "IMPORTANT\n");
    }
}
