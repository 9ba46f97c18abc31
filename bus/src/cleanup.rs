//! Leaving nothing behind: what the processes of a domain left in shared memory and in
//! iceoryx2's directory, found and removed once they are all gone.

use std::path::{Path, PathBuf};

use iceoryx2::prelude::*;

use crate::{BusError, Domain};

/// What [`remove_leftovers`] found.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Leftovers {
    /// Nodes of the domain still alive (nothing is removed while there are any).
    pub alive_nodes: usize,
    /// Files with the domain's prefix that remain afterwards.
    pub remaining_files: Vec<PathBuf>,
    /// Files iceoryx2's own clean-up of dead nodes missed, removed by hand (the global
    /// management segment, which iceoryx2 keeps on purpose, not counted).
    pub stale_removed: Vec<PathBuf>,
}

/// The domain's files: those whose name starts with its prefix ([`Domain::owns_file`]), in
/// `/dev/shm` and under iceoryx2's root (`/tmp/iceoryx2`), where every resource of the domain
/// lives. Exact: no other domain's file starts with this prefix (`ql_lab.` is not the start
/// of `ql_lab_2.`'s files).
pub fn domain_files(domain: &Domain) -> Vec<PathBuf> {
    let root = PathBuf::from(domain.config().global.root_path().to_string());
    let mut found = Vec::new();
    collect(Path::new("/dev/shm"), domain, false, &mut found);
    collect(&root, domain, true, &mut found);
    found.sort();
    found
}

fn collect(dir: &Path, domain: &Domain, recurse: bool, found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if recurse && path.is_dir() {
            collect(&path, domain, true, found);
        } else if domain.owns_file(&entry.file_name().to_string_lossy()) {
            found.push(path);
        }
    }
}

/// Names of the domain's live nodes (e.g. `worker-3`), to find processes already running.
pub fn alive_node_names(domain: &Domain) -> Result<Vec<String>, BusError> {
    Ok(AliveNodes::list(domain)?
        .0
        .into_iter()
        .map(|(_, name)| name)
        .collect())
}

/// The live nodes of a domain, listed once: their ids and names.
#[derive(Debug, Clone, Default)]
pub struct AliveNodes(Vec<(iceoryx2::identifiers::UniqueNodeId, String)>);

impl AliveNodes {
    pub fn list(domain: &Domain) -> Result<AliveNodes, BusError> {
        use iceoryx2::node::NodeView;
        let mut nodes = Vec::new();
        list_nodes(domain, |state| {
            if let NodeState::Alive(view) = state
                && let Some(details) = view.details()
            {
                nodes.push((*view.id(), details.name().as_str().to_string()));
            }
        })?;
        Ok(AliveNodes(nodes))
    }

    /// Those named `name`.
    pub fn named(&self, name: &str) -> NodesNamed {
        NodesNamed(
            self.0
                .iter()
                .filter(|(_, n)| n == name)
                .map(|(id, _)| *id)
                .collect(),
        )
    }
}

/// The live nodes of a domain that carry one name ([`AliveNodes::named`]): whose ports a topic
/// has, for a publisher that must know its peer subscribed and not just any reader
/// ([`crate::Outbox::subscribed_by`]).
#[derive(Debug, Clone, Default)]
pub struct NodesNamed(Vec<iceoryx2::identifiers::UniqueNodeId>);

impl NodesNamed {
    /// How many nodes there are.
    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// How many of these nodes own one of the ports `of`.
    pub(crate) fn among(&self, of: &[iceoryx2::identifiers::UniqueNodeId]) -> usize {
        self.0.iter().filter(|id| of.contains(id)).count()
    }
}

/// Removes what the domain's dead nodes left (their ports among it), so that a restarted process
/// can take a dead one's place on a topic that admits one publisher. Returns how many it removed.
/// The services a dead node left half made go first ([`crate::half_made`]): its clean-up would
/// wait on them for ever.
pub fn remove_dead_nodes(domain: &Domain) -> Result<usize, BusError> {
    crate::half_made::heal(domain);
    let mut removed = 0;
    list_nodes(domain, |state| {
        if let NodeState::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            removed += 1;
        }
    })?;
    Ok(removed)
}

/// Counts the domain's nodes by state: `(alive, dead)`.
pub fn node_counts(domain: &Domain) -> Result<(usize, usize), BusError> {
    let (mut alive, mut dead) = (0, 0);
    list_nodes(domain, |state| match state {
        NodeState::Alive(_) => alive += 1,
        NodeState::Dead(_) => dead += 1,
        NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
    })?;
    Ok((alive, dead))
}

/// Calls `each` for every node of the domain iceoryx2 lists.
fn list_nodes(
    domain: &Domain,
    mut each: impl FnMut(NodeState<ipc::Service>),
) -> Result<(), BusError> {
    Node::<ipc::Service>::list(&domain.config(), |state| {
        each(state);
        CallbackProgression::Continue
    })
    .map(|_| ())
    .map_err(|e| BusError::Node {
        node: "(all)".into(),
        domain: domain.name().into(),
        action: "listing",
        source: Box::new(e),
    })
}

/// Removes the dynamic segments of `domain` that a process was killed while creating, and
/// returns them. iceoryx2 creates a dynamic segment write-only (0200) and makes it 0600 once it
/// is initialised, and opening one waits for that: forever once its creator is dead. A
/// controller killed within milliseconds of its start left one so, and every later clean-up of
/// the domain (the launcher's at its end, the next launch's at its start) hung in the node
/// creation below. (Any process of the domain heals a half-made *service*, nodes alive or not:
/// [`crate::half_made`]; this takes any such segment, a port's too, once no node is alive.)
/// Called with no node alive; like the sweep after it, it would take a
/// segment from a process that starts a node on the domain at that very moment, which the
/// launcher's lock rules out for its own launches.
fn remove_unfinished(domain: &Domain) -> Vec<PathBuf> {
    use std::os::unix::fs::PermissionsExt;
    domain_files(domain)
        .into_iter()
        .filter(|path| {
            std::fs::metadata(path).is_ok_and(|m| m.permissions().mode() & 0o400 == 0)
                && std::fs::remove_file(path).is_ok()
                && !path.to_string_lossy().ends_with(".global_mgmt")
        })
        .collect()
}

/// Once no node of `domain` is alive: removes the segments a killed process left unfinished
/// (opening one would wait forever), lets iceoryx2 remove the resources of its dead nodes
/// (creating a node does that), then removes the domain's global management segment, which
/// iceoryx2 keeps on purpose, and whatever else still carries the prefix. The latter are the
/// remains of a node killed while it was being created: it has no details file yet, so iceoryx2
/// cleans it with its default configuration, whose prefix is not the domain's, and misses them.
/// With no node alive nothing of the domain is in use. Returns what is left.
pub fn remove_leftovers(domain: &Domain) -> Result<Leftovers, BusError> {
    let (alive, _) = node_counts(domain)?;
    if alive > 0 {
        return Ok(Leftovers {
            alive_nodes: alive,
            remaining_files: domain_files(domain),
            stale_removed: Vec::new(),
        });
    }
    let mut stale_removed = remove_unfinished(domain);
    drop(crate::Bus::open(domain, "cleanup")?);
    if node_counts(domain)?.0 == 0 {
        for path in domain_files(domain) {
            if std::fs::remove_file(&path).is_ok()
                && !path.to_string_lossy().ends_with(".global_mgmt")
            {
                stale_removed.push(path.clone());
            }
            // A dead node's directory (`nodes/<id>/`) goes with its last file.
            if let Some(dir) = path.parent()
                && dir.parent().is_some_and(|p| p.ends_with("nodes"))
            {
                let _ = std::fs::remove_dir(dir);
            }
        }
    }
    Ok(Leftovers {
        alive_nodes: 0,
        remaining_files: domain_files(domain),
        stale_removed,
    })
}
