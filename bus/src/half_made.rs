//! Services a killed process left half made, found and removed so that they hold nobody up.
//!
//! iceoryx2 0.10 makes a service in three steps: the creator's service tag
//! (`nodes/<node id>/<prefix><hash>.service_tag`), the static configuration
//! (`services/<prefix><hash>.service`, read-write 0600 and empty until written, then read-only
//! 0400), and the dynamic segment (`/dev/shm/<prefix><hash2>_<unique service id>.dynamic`,
//! write-only 0200 until initialised, then 0600). Once its creator is dead the service is never
//! finished (iceoryx2 #1584): an open waits on an unwritten configuration, or on a written one
//! without its segment, for its creation timeout and fails `HangsInCreation`, every time; as
//! root it waits on an empty segment for ever, as does iceoryx2's clean-up of dead nodes (inside
//! every node creation on the domain).
//!
//! Whether the creator is dead is told from what each half names, and from the domain's nodes
//! (iceoryx2 tells a dead node by its monitor's file lock, across pid namespaces too):
//! - an unwritten configuration names nobody, but its creator made its tag first, and an opener
//!   makes its tag only once the configuration is readable: it is abandoned when no node that is
//!   not dead has its tag;
//! - a written configuration names its creator's process in its unique service id (a
//!   `UniqueSystemId`, which carries the host pid, as node ids do): when its segment is missing
//!   or uninitialised, it is abandoned when no node of the domain that is not dead carries that
//!   pid. Tags cannot tell here: every opener waiting on the segment holds one.
//!
//! An abandoned service's files go, and so do the dead nodes' tags of it (iceoryx2's clean-up of
//! a dead node would otherwise remove, by its name, the service made anew in its place); the next
//! open makes it anew, and an opener waiting on the removed segment is let go. Healers take
//! turns per service, each looking at the files again under its turn.

use std::path::{Path, PathBuf};

use iceoryx2::prelude::*;
use iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;

use crate::{BusError, Domain};

/// Removes the domain's services that a dead process left half made, and returns how many.
/// Nothing is removed when the state of the domain's nodes cannot be read: removing then could
/// take a live creator's service. Cheap when there is nothing half made: two directory listings
/// and the reading of the domain's written configurations.
pub fn remove_abandoned(domain: &Domain) -> Result<usize, BusError> {
    // Found before the nodes are listed: a creator makes its node and its tag before its
    // configuration, so the creator of one found here is listed below if it lives.
    let half_made = HalfMade::find(domain);
    if half_made.is_empty() {
        return Ok(0);
    }
    let nodes = DomainNodes::list(domain)?;
    let mut healed = Vec::new();
    for config in half_made.unwritten {
        if nodes.tags.contains(&tag_name(&config.path)) {
            continue;
        }
        let Some(_turn) = HealingTurn::take(&config) else {
            continue;
        };
        if config.remove_if_unchanged() {
            healed.push(config.path);
        }
    }
    for service in half_made.unfinished {
        if nodes.pids.contains(&service.creator_pid) {
            continue;
        }
        let Some(_turn) = HealingTurn::take(&service.config) else {
            continue;
        };
        // The segment first: an opener waiting on it opens it by name each time round, so it
        // is let go at once, and retries until the configuration is gone too.
        if service
            .segment
            .as_ref()
            .is_none_or(SeenFile::remove_if_unchanged)
            && service.config.remove_if_unchanged()
        {
            healed.push(service.config.path);
        }
    }
    for config in &healed {
        nodes.remove_dead_nodes_tags(&tag_name(config));
    }
    Ok(healed.len())
}

/// [`remove_abandoned`] where nothing can be done about a failure: the open that follows fails
/// or waits as it would have, and reports that.
pub(crate) fn heal(domain: &Domain) {
    let _ = remove_abandoned(domain);
}

/// The domain's half-made services.
#[derive(Debug, Default)]
struct HalfMade {
    /// Static configurations not written yet (0600).
    unwritten: Vec<SeenFile>,
    /// Written configurations whose dynamic segment is missing or not initialised.
    unfinished: Vec<Unfinished>,
}

/// A written configuration without a finished segment.
#[derive(Debug)]
struct Unfinished {
    config: SeenFile,
    /// Its segment, when there is one (write-only, 0200).
    segment: Option<SeenFile>,
    creator_pid: u32,
}

impl HalfMade {
    fn find(domain: &Domain) -> HalfMade {
        let config = domain.config();
        let service_dir = PathBuf::from(config.global.service_dir().to_string());
        let segments: Vec<SeenFile> = domain_files_in(Path::new("/dev/shm"), domain)
            .filter(|path| path.extension().is_some_and(|e| e == "dynamic"))
            .filter_map(SeenFile::now)
            .collect();
        let mut half_made = HalfMade::default();
        let configs = domain_files_in(&service_dir, domain)
            .filter(|path| path.extension().is_some_and(|e| e == "service"))
            .filter_map(SeenFile::now);
        for config in configs {
            if config.mode == 0o600 {
                half_made.unwritten.push(config);
                continue;
            }
            let Some(id) = unique_service_id(&config.path) else {
                continue;
            };
            let own = format!("_{id}.dynamic");
            let segment = segments.iter().find(|s| file_name(&s.path).ends_with(&own));
            if segment.is_none_or(|s| s.mode & 0o400 == 0) {
                half_made.unfinished.push(Unfinished {
                    segment: segment.cloned(),
                    creator_pid: pid_of(id),
                    config,
                });
            }
        }
        half_made
    }

    fn is_empty(&self) -> bool {
        self.unwritten.is_empty() && self.unfinished.is_empty()
    }
}

/// The part of iceoryx2's static configuration read here.
#[derive(Debug, serde::Deserialize)]
struct StaticConfigToml {
    unique_service_id: UniqueServiceIdToml,
}

/// iceoryx2's `UniqueId`, as a static configuration writes it.
#[derive(Debug, serde::Deserialize)]
struct UniqueServiceIdToml {
    payload_value: u64,
    unique_value: u64,
}

/// The unique service id a written static configuration holds: the value that ends its dynamic
/// segment's name.
fn unique_service_id(config: &Path) -> Option<u128> {
    let text = std::fs::read_to_string(config).ok()?;
    let id = toml::from_str::<StaticConfigToml>(&text)
        .ok()?
        .unique_service_id;
    Some((u128::from(id.unique_value) << 64) | u128::from(id.payload_value))
}

/// The host pid of the process that made a unique id (a service's or a node's).
fn pid_of(id: u128) -> u32 {
    UniqueSystemId::from(id).pid().value() as u32
}

/// The domain's nodes as listed once: those that are not dead (alive, or whose state cannot be
/// told), and the dead ones.
struct DomainNodes {
    node_dir: PathBuf,
    /// The processes of the nodes that are not dead.
    pids: Vec<u32>,
    /// The service tags the nodes that are not dead hold (`<prefix><hash>.service_tag`).
    tags: Vec<String>,
    dead_ids: Vec<u128>,
}

impl DomainNodes {
    /// A node iceoryx2 does not list (no monitor left, or not yet) counts as neither. A node
    /// directory that cannot be read is an error: its tags cannot be told.
    fn list(domain: &Domain) -> Result<DomainNodes, BusError> {
        use iceoryx2::node::NodeView;
        let (mut not_dead, mut dead_ids) = (Vec::new(), Vec::new());
        Node::<ipc::Service>::list(&domain.config(), |state| {
            match state {
                NodeState::Alive(view) => not_dead.push(view.id().value()),
                NodeState::Inaccessible(id) | NodeState::Undefined(id) => not_dead.push(id.value()),
                NodeState::Dead(view) => dead_ids.push(view.id().value()),
            }
            CallbackProgression::Continue
        })
        .map_err(|e| BusError::Node {
            node: "(all)".into(),
            domain: domain.name().into(),
            action: "listing",
            source: Box::new(e),
        })?;
        let node_dir = node_dir(domain);
        let mut tags = Vec::new();
        for id in &not_dead {
            match std::fs::read_dir(node_dir.join(id.to_string())) {
                Ok(entries) => tags.extend(
                    entries
                        .flatten()
                        .map(|e| e.file_name().to_string_lossy().into_owned())
                        .filter(|name| domain.owns_file(name) && name.ends_with(".service_tag")),
                ),
                // Gone since it was listed: it holds no tag now.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => {
                    return Err(BusError::Node {
                        node: id.to_string(),
                        domain: domain.name().into(),
                        action: "reading the service tags",
                        source: Box::new(e),
                    });
                }
            }
        }
        Ok(DomainNodes {
            node_dir,
            pids: not_dead.iter().map(|&id| pid_of(id)).collect(),
            tags,
            dead_ids,
        })
    }

    /// Removes the tag `tag` of the nodes listed dead: a node made since the list holds its tags
    /// by right.
    fn remove_dead_nodes_tags(&self, tag: &str) {
        for id in &self.dead_ids {
            let _ = std::fs::remove_file(self.node_dir.join(id.to_string()).join(tag));
        }
    }
}

fn node_dir(domain: &Domain) -> PathBuf {
    PathBuf::from(domain.config().global.node_dir().to_string())
}

/// The name of a service's tags: its configuration's file name with `_tag` appended.
fn tag_name(config: &Path) -> String {
    format!("{}_tag", file_name(config))
}

/// A file as it was when looked at.
#[derive(Debug, Clone, PartialEq, Eq)]
struct SeenFile {
    path: PathBuf,
    mode: u32,
    inode: u64,
    changed_ns: i128,
}

impl SeenFile {
    fn now(path: PathBuf) -> Option<SeenFile> {
        use std::os::unix::fs::MetadataExt;
        let m = std::fs::metadata(&path).ok()?;
        Some(SeenFile {
            mode: m.mode() & 0o777,
            inode: m.ino(),
            changed_ns: i128::from(m.ctime()) * 1_000_000_000 + i128::from(m.ctime_nsec()),
            path,
        })
    }

    /// Removes the file if the one at its path is still this one, unchanged: not finished by
    /// a creator that was only slow, nor made anew. Returns whether it removed it.
    fn remove_if_unchanged(&self) -> bool {
        SeenFile::now(self.path.clone()).as_ref() == Some(self)
            && std::fs::remove_file(&self.path).is_ok()
    }
}

/// An exclusive `flock` on a service's static configuration, held while it lives: one healer
/// at a time per service. iceoryx2 does not lock these files; healers do, so that one that found
/// a service abandoned and lost the CPU does not remove it after another healer removed it and a
/// creator made it anew. A lock on the file leaves nothing behind, and one healer frozen while it
/// holds it holds up no other service.
struct HealingTurn {
    _locked: std::fs::File,
}

impl HealingTurn {
    /// The turn on `config` as it was seen, or `None`: another healer has it (and heals it), or
    /// the file at its path is no longer the one seen.
    fn take(config: &SeenFile) -> Option<HealingTurn> {
        use rustix::fs::{FlockOperation, flock};
        use std::os::unix::fs::MetadataExt;
        let locked = std::fs::File::open(&config.path).ok()?;
        flock(&locked, FlockOperation::NonBlockingLockExclusive).ok()?;
        let still_this_one = locked.metadata().is_ok_and(|m| m.ino() == config.inode)
            && SeenFile::now(config.path.clone()).as_ref() == Some(config);
        still_this_one.then_some(HealingTurn { _locked: locked })
    }
}

/// The files of `dir` that are the domain's.
fn domain_files_in<'a>(dir: &Path, domain: &'a Domain) -> impl Iterator<Item = PathBuf> + 'a {
    std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| domain.owns_file(&e.file_name().to_string_lossy()))
        .map(|e| e.path())
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .unwrap_or_default()
        .to_string_lossy()
        .into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The layout read here is iceoryx2's: a service this process made names this process as
    /// its creator, and its dynamic segment by its id; this process's node carries the same pid.
    #[test]
    fn a_written_configuration_names_its_creator_and_its_segment() {
        let domain = Domain::new(&format!("halfmadeunit{}", std::process::id())).unwrap();
        let bus = crate::Bus::open(&domain, "unit").unwrap();
        let outbox = bus.outbox::<crate::StateSample>().unwrap();
        let service_dir = PathBuf::from(domain.config().global.service_dir().to_string());
        let ids: Vec<u128> = domain_files_in(&service_dir, &domain)
            .filter_map(|config| unique_service_id(&config))
            .collect();
        let segments: Vec<String> = domain_files_in(Path::new("/dev/shm"), &domain)
            .map(|path| file_name(&path))
            .filter(|name| name.ends_with(".dynamic"))
            .collect();
        let nodes = DomainNodes::list(&domain).unwrap();
        let half_made = HalfMade::find(&domain);
        drop((outbox, bus));
        crate::cleanup::remove_leftovers(&domain).unwrap();
        assert!(ids.len() >= 2, "the topic and its event: {ids:?}");
        for id in &ids {
            assert_eq!(pid_of(*id), std::process::id());
            assert_eq!(
                segments
                    .iter()
                    .filter(|s| s.ends_with(&format!("_{id}.dynamic")))
                    .count(),
                1,
                "{id} among {segments:?}"
            );
        }
        assert_eq!(nodes.pids, [std::process::id()]);
        assert!(half_made.is_empty(), "{half_made:?}");
    }
}
