use bus::BusError;

/// What stops a bridge.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error("zenoh: {action} failed: {source}")]
    Zenoh {
        action: String,
        #[source]
        source: zenoh::Error,
    },
    #[error("{field}: {reason}")]
    Config { field: &'static str, reason: String },
}

impl BridgeError {
    pub(crate) fn zenoh(action: impl Into<String>) -> impl FnOnce(zenoh::Error) -> BridgeError {
        let action = action.into();
        move |source| BridgeError::Zenoh { action, source }
    }
}
