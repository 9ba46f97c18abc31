/// The iceoryx2 error behind a [`BusError`], kept whole so that callers can walk the chain.
pub type Source = Box<dyn std::error::Error + Send + Sync + 'static>;

/// What went wrong on the bus, always with the topic or domain it concerns.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("invalid domain `{name}`: {reason}")]
    InvalidDomain { name: String, reason: &'static str },
    #[error(
        "topic `{service}`: the running processes use another payload layout than this binary's \
         `{ours}`; are binaries of two quadloop versions on one domain?"
    )]
    IncompatibleSchema { service: String, ours: &'static str },
    #[error("topic `{service}`: {action} failed (after {attempts} attempts): {source}")]
    Service {
        service: String,
        action: &'static str,
        attempts: u32,
        #[source]
        source: Source,
    },
    #[error(
        "topic `{service}` admits one publisher and has {publishers}: is another process (a second \
         plant or controller) publishing on this domain?"
    )]
    TopicTaken {
        service: String,
        publishers: usize,
        #[source]
        source: Source,
    },
    #[error(
        "topic `{service}` was created by another process for {admits} publishers, where quadloop \
         creates it for {ours}: is a foreign process on this domain?"
    )]
    TopicWidened {
        service: String,
        admits: usize,
        ours: usize,
    },
    #[error("iceoryx2 node `{node}` on domain `{domain}`: {action} failed: {source}")]
    Node {
        node: String,
        domain: String,
        action: &'static str,
        #[source]
        source: Source,
    },
}
