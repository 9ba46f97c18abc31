//! Far side: which local processes the near side may stand in for.
//!
//! A thread reads the domain's node list (as the plant's watchdog does) and holds a Zenoh
//! liveliness token for each live process of the announced names. A token is declared only once
//! the bridge's ports on the required topics have a local peer for each such process (the
//! controller subscribed to the states the bridge publishes, and publishes the commands the
//! bridge reads), so the near side starts its loop only when samples can flow. A process that
//! dies loses its token at the next look; the near side's proxy leaves with it. A lost link
//! withdraws every token after the lease; Zenoh declares them again when the link is back.

use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use bus::Topic;
use zenoh::Wait;
use zenoh::liveliness::LivelinessToken;

use crate::relay::{Shared, spawn};
use crate::side::{Names, Spec};
use crate::{BridgeConfig, BridgeError};

/// How often the node list is read (about 0.4 ms each time).
const LOOK_EVERY: Duration = Duration::from_millis(20);

pub(crate) fn spawn_announcer(
    config: &BridgeConfig,
    names: Names,
    spec: &Spec,
    session: &zenoh::Session,
    shared: &Arc<Shared>,
) -> JoinHandle<()> {
    let required: Vec<Topic> = spec
        .out
        .iter()
        .chain(spec.into)
        .filter(|r| r.required)
        .map(|r| r.topic)
        .collect();
    let (config, session, shared2) = (config.clone(), session.clone(), Arc::clone(shared));
    spawn("announcer".into(), shared, move || {
        rt::demote_current_thread();
        announce(&config, names, &required, &session, &shared2)
    })
}

fn announce(
    config: &BridgeConfig,
    names: Names,
    required: &[Topic],
    session: &zenoh::Session,
    shared: &Shared,
) -> Result<(), BridgeError> {
    let mut tokens: Vec<(String, LivelinessToken)> = Vec::new();
    while !shared.stopping() {
        let mut alive: Vec<String> = bus::cleanup::alive_node_names(&config.domain)?
            .into_iter()
            .filter(|n| names.matches(n))
            .collect();
        alive.sort_unstable();
        alive.dedup();
        tokens.retain(|(name, _)| {
            let keep = alive.contains(name);
            if !keep {
                rt::say!("quadloop-bridge: {name} left this host; withdrawn");
            }
            keep
        });
        let ready = required.iter().all(|t| shared.peers(*t) >= alive.len());
        if ready {
            for name in alive {
                if tokens.iter().any(|(n, _)| *n == name) {
                    continue;
                }
                let token = session
                    .liveliness()
                    .declare_token(config.link.node_key(&name))
                    .wait()
                    .map_err(BridgeError::zenoh(format!("announcing {name}")))?;
                rt::say!("quadloop-bridge: {name} is up on this host; announced");
                tokens.push((name, token));
            }
        }
        std::thread::sleep(LOOK_EVERY);
    }
    Ok(())
}
