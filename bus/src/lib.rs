//! The bus: what quadloop's processes say to each other over iceoryx2, and how they connect.
//!
//! - [`payload`]: the `#[repr(C)]` samples ([`StateSample`], [`CommandSample`]), sent
//!   zero-copy. Their iceoryx2 type names carry a schema version, so binaries of different
//!   versions refuse to talk instead of misreading each other. `docs/bus.md` gives the layout.
//! - [`Domain`]: a launch's name. It is iceoryx2's global prefix (every file iceoryx2 creates
//!   carries it) and the root of every service name, so launches on different domains never
//!   see each other.
//! - [`Bus`]: a process's node on a domain; [`Bus::outbox`] and [`Bus::inbox`] open a topic with
//!   the one set of service settings every process uses, with an event service beside it for
//!   wake-ups.
//! - `From` conversions between the model's [`plant::State`] and its wire body, and
//!   [`mode_to_wire`] / [`mode_from_wire`] for the plant's modes.
//! - [`cleanup`]: what the domain's processes left behind, removed once they are all gone;
//!   [`half_made`]: the services a killed process left half made, removed whenever a process
//!   opens its node or a service.
//! - [`wait`]: how a process waits for the next sample: on the event, spinning, or predicting
//!   its arrival.

pub mod cleanup;
mod convert;
mod domain;
mod error;
pub mod half_made;
mod open;
pub mod payload;
pub mod wait;
pub mod watch;

pub use convert::{kind_from_wire, kind_to_wire, mode_from_wire, mode_to_wire};
pub use domain::{DEFAULT_DOMAIN, Domain, MAX_WORKERS, PREFIX_END, PREFIX_START, Topic};
pub use error::BusError;
pub use open::{Bus, Depth, Inbox, LINGER_NS, Outbox, Payload};
pub use payload::{CommandSample, StateSample};
pub use wait::{ArrivalPredictor, MAX_LEAD_US, WaitArgs, WaitStrategy, Waiter};
pub use watch::Watcher;
