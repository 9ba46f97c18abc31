//! Readiness is what iceoryx2 reports: a process is up once its node is in the domain's node
//! list, not after a guessed start-up time.

use bus::Domain;

use crate::{Proc, Stop, SupervisorError};

/// How often the node list is read while waiting; iceoryx2 has no event for a node's arrival.
const LOOK_EVERY_NS: u64 = 2_000_000;

/// Waits until every process of `procs` has a live node named as the process is, on `domain`.
/// Fails as soon as one of them exits, a signal arrives, or `timeout_ns` passes.
pub fn await_nodes(
    domain: &Domain,
    procs: &mut [Proc],
    timeout_ns: u64,
    stop: Option<&Stop>,
) -> Result<(), SupervisorError> {
    let start = rt::now_ns();
    loop {
        let alive = bus::cleanup::alive_node_names(domain)?;
        let missing = procs
            .iter()
            .find(|p| !alive.iter().any(|n| n == p.name()))
            .map(|p| p.name().to_string());
        let Some(name) = missing else {
            return Ok(());
        };
        let now = rt::now_ns();
        if now - start > timeout_ns {
            return Err(SupervisorError::NotReady {
                name,
                domain: domain.name().to_string(),
                waited_ms: (now - start) / 1_000_000,
            });
        }
        match crate::wait_any(procs, now + LOOK_EVERY_NS, stop)? {
            crate::Waited::Deadline => {}
            crate::Waited::Stopped => return Err(SupervisorError::Stopped),
            crate::Waited::Exited => {
                if let Some(p) = procs.iter().find(|p| p.exit().is_some()) {
                    return Err(SupervisorError::DiedEarly {
                        name: p.name().to_string(),
                        how: p.exit().map(|e| e.describe()).unwrap_or_default(),
                    });
                }
            }
        }
    }
}
