//! `quadloop-bridge`: one host's half of a quadloop domain spread over two hosts. It relays the
//! domain's topics between iceoryx2 (zero-copy, inside the host) and Zenoh (TCP, between the
//! hosts), copying each sample's bytes once at the host boundary, so run ids and sequence numbers
//! arrive as they were sent.
//!
//! - [`side`]: what each kind of host sends and receives ([`Side`]), and which of its processes
//!   it announces to the other host or stands in for.
//! - [`wire`]: a payload's bytes, both ways.
//! - [`link`]: the Zenoh session: explicit endpoints, no scouting ([`LinkConfig`]), key names.
//! - `relay`: the threads that move samples, and the proxy nodes that stand in for the other
//!   host's processes (`docs/distributed.md`).
//! - `presence`: which local processes are announced to the other host, once their ports are up.

mod error;
pub mod link;
mod presence;
mod relay;
pub mod side;
pub mod wire;

pub use error::BridgeError;
pub use link::LinkConfig;
pub use relay::{BridgeReport, run};
pub use side::Side;

/// How one bridge runs.
#[derive(Debug, Clone)]
pub struct BridgeConfig {
    /// The iceoryx2 domain of this host's processes.
    pub domain: bus::Domain,
    pub side: Side,
    pub link: LinkConfig,
}
