//! Which processes of a domain are alive: a background thread reads iceoryx2's node list (a
//! SIGKILLed process's node shows as dead at once, from its released file lock) and removes what
//! dead nodes left, so that a restarted process finds a clean bus.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use crate::Domain;

/// Counters per watched node name, updated by the watcher thread.
#[derive(Debug, Default)]
struct Counts {
    alive: AtomicU32,
    /// Nodes of this name that died or left since the watcher started: seen dead (and cleaned
    /// up), or gone from the list between two scans. Several processes watch a domain, and
    /// whichever lists a dead node first removes it, so the others only see it vanish.
    departures: AtomicU64,
}

/// Watches the nodes named `names` on a domain until dropped.
pub struct Watcher {
    names: Vec<String>,
    counts: Arc<Vec<Counts>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Watcher {
    /// Starts a thread that lists the domain's nodes every `every`, counts the live ones of each
    /// name and removes the stale resources of dead ones. Listing costs about 0.4 ms, so this
    /// stays off the control loop's thread. Only this domain's nodes are listed, and so cleaned:
    /// iceoryx2 lists the node files that start with the configuration's prefix, and no other
    /// domain's start with this one's ([`crate::PREFIX_END`]).
    pub fn start(domain: &Domain, names: &[&str], every: Duration) -> Watcher {
        let names: Vec<String> = names.iter().map(|n| n.to_string()).collect();
        let counts: Arc<Vec<Counts>> = Arc::new(names.iter().map(|_| Counts::default()).collect());
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (domain, names, counts, stop) = (
                domain.clone(),
                names.clone(),
                Arc::clone(&counts),
                Arc::clone(&stop),
            );
            std::thread::Builder::new()
                .name("node-watcher".into())
                .spawn(move || {
                    rt::demote_current_thread();
                    while !stop.load(Ordering::Relaxed) {
                        scan(&domain, &names, &counts);
                        std::thread::park_timeout(every);
                    }
                })
                .expect("the watcher thread starts")
        };
        // One scan before returning, so the first reading is already real.
        scan(domain, &names, &counts);
        Watcher {
            names,
            counts,
            stop,
            thread: Some(thread),
        }
    }

    fn index(&self, name: &str) -> usize {
        self.names
            .iter()
            .position(|n| n == name)
            .expect("a watched name")
    }

    /// Live nodes named `name`.
    pub fn alive(&self, name: &str) -> u32 {
        self.counts[self.index(name)].alive.load(Ordering::Relaxed)
    }

    /// Nodes named `name` that died or left since the watcher started.
    pub fn departures(&self, name: &str) -> u64 {
        self.counts[self.index(name)]
            .departures
            .load(Ordering::Relaxed)
    }
}

fn scan(domain: &Domain, names: &[String], counts: &[Counts]) {
    let mut alive = vec![0u32; names.len()];
    let mut dead = vec![0u32; names.len()];
    let mut any_dead = false;
    let listed = Node::<ipc::Service>::list(&domain.config(), |state| {
        match state {
            NodeState::Alive(view) => {
                if let Some(i) = view
                    .details()
                    .as_ref()
                    .and_then(|d| names.iter().position(|n| n == d.name().as_str()))
                {
                    alive[i] += 1;
                }
            }
            NodeState::Dead(view) => {
                if let Some(i) = view
                    .details()
                    .as_ref()
                    .and_then(|d| names.iter().position(|n| n == d.name().as_str()))
                {
                    dead[i] += 1;
                }
                any_dead = true;
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    });
    if any_dead {
        // After the list, which it lists again, and with the services a dead node left half
        // made healed first, which its clean-up would wait on for ever. Cleaning up also sends
        // the dead publisher's notifier-dead event to its listeners.
        let _ = crate::cleanup::remove_dead_nodes(domain);
    }
    if listed.is_err() {
        // A list that failed part way is no news: counted, its missing nodes would be departures
        // (a plant would fly its failsafe for a live controller, a monitor end its watch).
        return;
    }
    for ((c, a), d) in counts.iter().zip(alive).zip(dead) {
        // Live before and not now: dead (listed dead here), or removed by another watcher.
        let before = c.alive.swap(a, Ordering::Relaxed);
        let vanished = before.saturating_sub(a).saturating_sub(d);
        c.departures
            .fetch_add(u64::from(d + vanished), Ordering::Relaxed);
    }
}

impl Drop for Watcher {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}
