//! The one process supervisor of quadloop: the launcher, the chaos runner, the bench, the tuner's
//! pipeline and the tests start, watch and stop processes through it.
//!
//! - [`Proc`]: a started process in its own process group, with a pidfd to wait on, reaped with
//!   its CPU time, and told by the kernel to stop should its parent die.
//! - [`wait_any`], [`terminate_all`]: one `ppoll` for "a child exited, a signal came, or the
//!   deadline passed"; SIGTERM, a grace period, then SIGKILL.
//! - [`Stop`]: SIGINT and SIGTERM as a flag and a descriptor; a second signal cannot cut a
//!   teardown short.
//! - [`await_nodes`]: readiness from iceoryx2's node list.
//! - [`DomainLock`]: one launch per domain, decided by the kernel (`flock`); [`take_exclusive`]
//!   for any other file or directory only one process may hold.

mod error;
mod lock;
mod process;
mod ready;
mod stop;

pub use error::SupervisorError;
pub use lock::{DomainLock, take_exclusive};
pub use process::{Exit, GRACE_NS, Proc, Waited, terminate_all, wait_any};
pub use ready::await_nodes;
pub use rustix::process::Signal;
pub use stop::Stop;
