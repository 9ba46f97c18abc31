//! Which topics a host sends and receives, and whose presence crosses the link.
//!
//! A domain spread over two hosts has a *near* side, whose processes wait for peers on the bus
//! (the plant waits for a controller, the tuner for workers), and a *far* side that serves it.
//! The far side's bridge announces its live processes to the near side; the near side's bridge
//! stands in for each of them with a *proxy* node of the same name on its own bus, holding the
//! ports the remote process would hold there. So the plant sees a `controller` node exactly while
//! the remote controller is alive and reachable, and the tuner sees `worker-<id>` nodes for the
//! remote workers: their readiness checks and watchdogs work unchanged across the link, and the
//! bridge process going away is the remote processes going away.

use bus::Topic;

/// The kind of host a bridge serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The plant's host (near): states and gains out, commands and episodes in.
    Plant,
    /// The controller's host (far): commands and episodes out, states and gains in.
    Controller,
    /// The PSO tuner's host (near): jobs and candidates out, fitness in.
    Tuner,
    /// A host of `tuner worker` processes (far): fitness out, jobs and candidates in.
    Workers,
}

/// Where a topic's port lives on this host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Host {
    /// The bridge's own node (`bridge`).
    Main,
    /// Each proxy node (near side only).
    Proxy,
}

/// A topic relayed in one direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Route {
    pub topic: Topic,
    pub host: Host,
    /// Far side: a remote process is announced only once this topic's local port has a peer
    /// for each announced process (a subscriber of what the bridge publishes, a publisher of
    /// what it relays out).
    pub required: bool,
}

/// Node names a side announces or stands in for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Names {
    Exact(&'static str),
    /// `worker-<id>`: any name with this prefix.
    Prefix(&'static str),
}

impl Names {
    pub fn matches(self, name: &str) -> bool {
        match self {
            Names::Exact(n) => name == n,
            Names::Prefix(p) => name.strip_prefix(p).is_some_and(|rest| !rest.is_empty()),
        }
    }
}

/// What a side does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Spec {
    /// Read from this host's bus, sent over the link.
    pub out: &'static [Route],
    /// Received over the link, published on this host's bus.
    pub into: &'static [Route],
    /// Far side: the local processes announced to the near side.
    pub announce: Option<Names>,
    /// Near side: the remote processes this bridge stands in for.
    pub mirror: Option<Names>,
}

const fn route(topic: Topic, host: Host, required: bool) -> Route {
    Route {
        topic,
        host,
        required,
    }
}

/// The name of the bridge's own nodes; nothing watches it.
pub const MAIN_NODE: &str = "bridge";

use Host::{Main, Proxy};
use Topic::{Candidates, Command, Episode, Fitness, Gains, Job, State};

// The controller's proxy subscribes to states and gains and publishes commands, as a local
// controller would; episodes come from a tuner on the controller's host.
const PLANT: Spec = Spec {
    out: &[route(State, Proxy, false), route(Gains, Proxy, false)],
    into: &[route(Command, Proxy, false), route(Episode, Main, false)],
    announce: None,
    mirror: Some(Names::Exact("controller")),
};
const CONTROLLER: Spec = Spec {
    out: &[route(Command, Main, true), route(Episode, Main, false)],
    into: &[route(State, Main, true), route(Gains, Main, false)],
    announce: Some(Names::Exact("controller")),
    mirror: None,
};
// Each worker's proxy subscribes to the job and to the candidates addressed to its worker; the
// fitness of all of them comes in through the bridge's node.
const TUNER: Spec = Spec {
    out: &[route(Job, Proxy, false), route(Candidates, Proxy, false)],
    into: &[route(Fitness, Main, false)],
    announce: None,
    mirror: Some(Names::Prefix("worker-")),
};
const WORKERS: Spec = Spec {
    out: &[route(Fitness, Main, true)],
    into: &[route(Job, Main, true), route(Candidates, Main, true)],
    announce: Some(Names::Prefix("worker-")),
    mirror: None,
};

impl Side {
    pub fn spec(self) -> Spec {
        match self {
            Side::Plant => PLANT,
            Side::Controller => CONTROLLER,
            Side::Tuner => TUNER,
            Side::Workers => WORKERS,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Side::Plant => "plant",
            Side::Controller => "controller",
            Side::Tuner => "tuner",
            Side::Workers => "workers",
        }
    }

    pub fn parse(name: &str) -> Option<Side> {
        [Side::Plant, Side::Controller, Side::Tuner, Side::Workers]
            .into_iter()
            .find(|s| s.name() == name)
    }

    /// The side at the other end of the link.
    pub fn peer(self) -> Side {
        match self {
            Side::Plant => Side::Controller,
            Side::Controller => Side::Plant,
            Side::Tuner => Side::Workers,
            Side::Workers => Side::Tuner,
        }
    }
}

/// The worker id a proxy named `worker-<id>` stands in for.
pub fn worker_id(proxy: &str) -> Option<u32> {
    proxy.strip_prefix("worker-")?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    const SIDES: [Side; 4] = [Side::Plant, Side::Controller, Side::Tuner, Side::Workers];

    #[test]
    fn each_topic_flows_one_way_between_peers() {
        for side in SIDES {
            let (a, b) = (side.spec(), side.peer().spec());
            let topics = |routes: &[Route]| routes.iter().map(|r| r.topic).collect::<Vec<_>>();
            assert_eq!(topics(a.out), topics(b.into), "{side:?} out");
            assert_eq!(topics(a.into), topics(b.out), "{side:?} in");
            // Never both ways, or the two bridges would echo a topic back and forth.
            assert!(topics(a.out).iter().all(|t| !topics(a.into).contains(t)));
            assert_eq!(side.peer().peer(), side);
            assert_eq!(Side::parse(side.name()), Some(side));
        }
    }

    #[test]
    fn near_sides_mirror_what_far_sides_announce() {
        for side in SIDES {
            let (a, b) = (side.spec(), side.peer().spec());
            assert_eq!(a.mirror.is_some(), a.announce.is_none());
            if a.mirror.is_some() {
                assert_eq!(a.mirror, b.announce);
                // Proxy ports only on the near side; a prefix mirror has many proxies, and an
                // incoming sample must have one port to go to.
                let prefix = matches!(a.mirror, Some(Names::Prefix(_)));
                assert!(!prefix || a.into.iter().all(|r| r.host == Host::Main));
            } else {
                assert!(a.out.iter().chain(a.into).all(|r| r.host == Host::Main));
            }
        }
    }

    #[test]
    fn names_match_exactly_or_by_prefix() {
        assert!(Names::Exact("controller").matches("controller"));
        assert!(!Names::Exact("controller").matches("controller2"));
        assert!(Names::Prefix("worker-").matches("worker-3"));
        assert!(!Names::Prefix("worker-").matches("worker-"));
        assert!(!Names::Prefix("worker-").matches(MAIN_NODE));
        assert_eq!(worker_id("worker-12"), Some(12));
        assert_eq!(worker_id("controller"), None);
    }
}
