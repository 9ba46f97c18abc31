//! Domains are exact: a domain whose name begins another's (`lab` and `lab_2`) never touches the
//! other's files or nodes, in clean-up, leftovers removal, node watching or opening.
//!
//! Every test uses its own pair of domains, `t<pid><letter>` and `t<pid><letter>_2`, so that
//! tests running at the same time (or another run's) never share a file. Dead nodes are real:
//! a child process (this test binary, running `child_node`) opens a node and is SIGKILLed.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use bus::cleanup::{alive_node_names, domain_files, node_counts, remove_leftovers};
use bus::{Bus, Depth, Domain, StateSample, Watcher};

const CHILD_DOMAIN: &str = "QL_TEST_CHILD_DOMAIN";
const CHILD_NODE: &str = "QL_TEST_CHILD_NODE";
const READY: &str = "QL_TEST_CHILD_READY";

/// What a domain's files look like: path to (inode, size, mode, modification time in ns).
type Snapshot = BTreeMap<PathBuf, (u64, u64, u32, i128)>;

fn snapshot(domain: &Domain) -> Snapshot {
    domain_files(domain)
        .into_iter()
        .filter_map(|p| {
            let m = std::fs::metadata(&p).ok()?;
            let mtime = i128::from(m.mtime()) * 1_000_000_000 + i128::from(m.mtime_nsec());
            Some((p, (m.ino(), m.size(), m.mode(), mtime)))
        })
        .collect()
}

/// Owns a test's two domains and child processes; on drop (a failed assertion included) kills
/// the children and removes every file either domain still has.
struct Domains {
    lab: Domain,
    lab_2: Domain,
    children: Vec<Child>,
}

impl Domains {
    fn new(letter: char) -> Domains {
        let name = format!("t{}{letter}", std::process::id());
        let domains = Domains {
            lab: Domain::new(&name).unwrap(),
            lab_2: Domain::new(&format!("{name}_2")).unwrap(),
            children: Vec::new(),
        };
        // A previous run with the same process id may have been killed before its guard ran.
        domains.remove_files();
        domains
    }

    /// Starts a child process with a node `name` on `domain` (and a topic's services), and
    /// returns once the node is up.
    fn spawn_node(&mut self, domain: &Domain, name: &str) {
        let mut child = Command::new(std::env::current_exe().unwrap())
            .args(["child_node", "--exact", "--ignored", "--nocapture"])
            .env(CHILD_DOMAIN, domain.name())
            .env(CHILD_NODE, name)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        self.children.push(child);
        let ready = BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
            .any(|l| l.contains(READY));
        assert!(ready, "the child node `{name}` on {domain} did not come up");
    }

    /// SIGKILLs every child and reaps it: their nodes are dead, their files left behind.
    fn kill_children(&mut self) {
        for mut child in self.children.drain(..) {
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    fn remove_files(&self) {
        for domain in [&self.lab, &self.lab_2] {
            for path in domain_files(domain) {
                let _ = std::fs::remove_file(&path);
                if let Some(dir) = path.parent()
                    && dir.parent().is_some_and(|p| p.ends_with("nodes"))
                {
                    let _ = std::fs::remove_dir(dir);
                }
            }
        }
    }
}

impl Drop for Domains {
    fn drop(&mut self) {
        self.kill_children();
        self.remove_files();
    }
}

/// Run by the tests as a child process: opens node `$QL_TEST_CHILD_NODE` on
/// `$QL_TEST_CHILD_DOMAIN` with the gains topic (the state topic admits one publisher, which a
/// test's own flight may hold), says so, and keeps it until stdin closes (the
/// parent is gone) or it is killed.
#[test]
#[ignore = "a child process of the other tests"]
fn child_node() {
    let (Ok(domain), Ok(name)) = (std::env::var(CHILD_DOMAIN), std::env::var(CHILD_NODE)) else {
        return;
    };
    let bus = Bus::open(&Domain::new(&domain).unwrap(), &name).unwrap();
    let _outbox = bus.outbox::<bus::payload::GainsSample>().unwrap();
    println!("\n{READY}");
    let _ = std::io::stdin().lines().count();
}

/// No node was alive and nothing of the domain remains.
fn assert_all_removed(left: &bus::cleanup::Leftovers) {
    assert_eq!(left.alive_nodes, 0);
    assert!(
        left.remaining_files.is_empty(),
        "{:?}",
        left.remaining_files
    );
}

fn global_segment(domain: &Domain) -> PathBuf {
    domain_files(domain)
        .into_iter()
        .find(|p| p.starts_with("/dev/shm") && p.to_string_lossy().ends_with(".global_mgmt"))
        .unwrap_or_else(|| panic!("{domain} has a global management segment"))
}

fn mode(path: &Path) -> u32 {
    std::fs::metadata(path).unwrap().permissions().mode() & 0o777
}

#[test]
fn removing_leftovers_spares_a_domain_whose_name_it_begins() {
    let mut d = Domains::new('a');
    // lab_2 is flying: a live node with its topic, and a dead one awaiting its own clean-up.
    let flight = Bus::open(&d.lab_2, "flight").unwrap();
    let _state = flight.outbox::<StateSample>().unwrap();
    let lab_2 = d.lab_2.clone();
    d.spawn_node(&lab_2, "crashed");
    // lab's last launch crashed: a dead node with its topic, and a file iceoryx2 would miss.
    let lab = d.lab.clone();
    d.spawn_node(&lab, "plant");
    d.kill_children();
    let stray = PathBuf::from(format!("/dev/shm/{}stray_test", d.lab.prefix()));
    std::fs::write(&stray, b"").unwrap();
    assert!(domain_files(&d.lab).len() > 1, "{:?}", domain_files(&d.lab));
    assert_eq!(node_counts(&d.lab).unwrap(), (0, 1));
    assert_eq!(node_counts(&d.lab_2).unwrap(), (1, 1));

    let before = snapshot(&d.lab_2);
    assert!(before.len() > 5, "{before:?}");
    let left = remove_leftovers(&d.lab).unwrap();

    assert_all_removed(&left);
    assert!(
        domain_files(&d.lab).is_empty(),
        "{:?}",
        domain_files(&d.lab)
    );
    assert!(
        left.stale_removed.contains(&stray),
        "{:?}",
        left.stale_removed
    );
    assert_eq!(node_counts(&d.lab).unwrap(), (0, 0));
    // Not one of lab_2's files was removed, replaced, resized, re-moded or written.
    assert_eq!(snapshot(&d.lab_2), before);
    assert_eq!(node_counts(&d.lab_2).unwrap(), (1, 1));
    assert_eq!(alive_node_names(&d.lab_2).unwrap(), ["flight"]);
}

#[test]
fn watching_a_domain_spares_a_domain_whose_name_it_begins() {
    let mut d = Domains::new('b');
    // lab_2: a live controller, and a dead one (killed after the live one opened, whose node
    // creation would have cleaned it up).
    let other = Bus::open(&d.lab_2, "controller").unwrap();
    let _other_inbox = other.inbox::<StateSample>(Depth::Latest).unwrap();
    let lab_2 = d.lab_2.clone();
    d.spawn_node(&lab_2, "controller");
    d.kill_children();
    let own = Bus::open(&d.lab, "controller").unwrap();
    let _own_inbox = own.inbox::<StateSample>(Depth::Latest).unwrap();
    let before = snapshot(&d.lab_2);

    // `start` returns after its first scan of the node list, so that scan has happened.
    let watcher = Watcher::start(&d.lab, &["controller"], Duration::from_secs(3600));
    assert_eq!(watcher.alive("controller"), 1, "lab's own controller only");
    assert_eq!(
        watcher.departures("controller"),
        0,
        "lab_2's dead one is not lab's"
    );
    drop(watcher);

    assert_eq!(alive_node_names(&d.lab).unwrap(), ["controller"]);
    // lab_2's dead node was neither counted nor cleaned by lab's watcher.
    assert_eq!(node_counts(&d.lab_2).unwrap(), (1, 1));
    assert_eq!(snapshot(&d.lab_2), before);
}

#[test]
fn opening_a_domain_spares_a_domain_whose_name_it_begins() {
    let d = Domains::new('c');
    let other = Bus::open(&d.lab_2, "plant").unwrap();
    let _other_outbox = other.outbox::<StateSample>().unwrap();
    // A mode `Bus::open` never sets: opening lab would make lab_2's segment 0600 if it took
    // lab_2's files for its own.
    let segment = global_segment(&d.lab_2);
    std::fs::set_permissions(&segment, std::fs::Permissions::from_mode(0o640)).unwrap();
    let before = snapshot(&d.lab_2);

    let own = Bus::open(&d.lab, "plant").unwrap();
    let _own_outbox = own.outbox::<StateSample>().unwrap();

    assert_eq!(mode(&global_segment(&d.lab)), 0o600);
    assert_eq!(mode(&segment), 0o640);
    assert_eq!(snapshot(&d.lab_2), before);
    assert!(
        domain_files(&d.lab)
            .iter()
            .all(|p| !domain_files(&d.lab_2).contains(p)),
        "the two domains share no file"
    );
    assert_eq!(alive_node_names(&d.lab).unwrap(), ["plant"]);
    assert_eq!(alive_node_names(&d.lab_2).unwrap(), ["plant"]);
}

/// A process killed while iceoryx2 created one of its segments leaves it write-only and empty
/// (as found after a controller was killed milliseconds after its start); opening it waits for
/// its creator forever, and every clean-up of the domain, the launcher's included, hung on it.
#[test]
fn removing_leftovers_is_not_held_by_a_segment_its_dead_creator_never_finished() {
    let mut d = Domains::new('u');
    let lab = d.lab.clone();
    d.spawn_node(&lab, "controller");
    d.kill_children();
    let unfinished = domain_files(&d.lab)
        .into_iter()
        .find(|p| p.starts_with("/dev/shm") && p.to_string_lossy().ends_with(".dynamic"))
        .expect("the dead node's topic has a dynamic segment");
    std::fs::write(&unfinished, b"").unwrap();
    std::fs::set_permissions(&unfinished, std::fs::Permissions::from_mode(0o200)).unwrap();

    let (done, finished) = std::sync::mpsc::channel();
    std::thread::spawn(move || done.send(remove_leftovers(&lab).unwrap()));
    let left = finished
        .recv_timeout(Duration::from_secs(20))
        .expect("removing the leftovers still waits after 20 s");
    assert_all_removed(&left);
    assert!(
        left.stale_removed.contains(&unfinished),
        "{:?}",
        left.stale_removed
    );
}
