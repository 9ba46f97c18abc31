//! The Zenoh side: one peer session per bridge, talking only to the endpoints it is given.
//!
//! Multicast scouting is off in every configuration this builds: a bridge listens on and
//! connects to explicit endpoints only, so no packet leaves for an address nobody named. Keys:
//! `quadloop/<link>/<topic>/<schema type name>` for samples (a peer of another schema version
//! hears nothing rather than misreading bytes) and `quadloop/<link>/node/<name>` for the
//! liveliness tokens of announced processes.

use std::path::PathBuf;

use bus::Topic;
use zenoh::Wait;

use crate::BridgeError;
use crate::wire;

/// How a bridge reaches the other host.
#[derive(Debug, Clone)]
pub struct LinkConfig {
    /// The name both bridges share; the keys start with it. `[a-z0-9_-]`, like a domain: the two
    /// hosts' iceoryx2 domains may differ (two namespaces of one machine must use two).
    pub name: String,
    /// Endpoints this bridge accepts the other on, e.g. `tcp/10.0.0.1:7447`.
    pub listen: Vec<String>,
    /// Endpoints of the other bridge, tried again every `retry_ms` while unreachable.
    pub connect: Vec<String>,
    /// A peer silent this long is gone: its session closes, its tokens are withdrawn (its
    /// proxies leave) and reconnection starts.
    pub lease_ms: u64,
    /// Pause between connection attempts (initial and largest).
    pub retry_ms: u64,
    /// A Zenoh JSON5 configuration to start from (TLS certificates, access control,
    /// authentication); the settings above are applied over it, and scouting is turned off.
    pub zenoh_config: Option<PathBuf>,
}

/// The default lease: long against this VM's scheduling stalls (~100 ms), short enough that a
/// remote worker or controller lost with its link leaves within a second or two.
pub const DEFAULT_LEASE_MS: u64 = 1000;
pub const DEFAULT_RETRY_MS: u64 = 100;

impl LinkConfig {
    pub fn new(name: &str) -> LinkConfig {
        LinkConfig {
            name: name.to_string(),
            listen: Vec::new(),
            connect: Vec::new(),
            lease_ms: DEFAULT_LEASE_MS,
            retry_ms: DEFAULT_RETRY_MS,
            zenoh_config: None,
        }
    }

    /// Checks the fields, naming the one at fault.
    pub fn validate(&self) -> Result<(), BridgeError> {
        /// The Zenoh transports compiled in (the `tls` feature adds TLS).
        const BUILT_PROTOCOLS: &[&str] = if cfg!(feature = "tls") {
            &["tcp", "tls"]
        } else {
            &["tcp"]
        };
        bus::Domain::new(&self.name).map_err(|e| BridgeError::Config {
            field: "--link",
            reason: e.to_string(),
        })?;
        if self.listen.is_empty() && self.connect.is_empty() {
            return Err(BridgeError::Config {
                field: "--listen/--connect",
                reason: "give at least one endpoint (there is no discovery)".into(),
            });
        }
        for (field, endpoints) in [("--listen", &self.listen), ("--connect", &self.connect)] {
            for e in endpoints {
                let endpoint =
                    e.parse::<zenoh::config::EndPoint>()
                        .map_err(|err| BridgeError::Config {
                            field,
                            reason: format!("`{e}`: {err}"),
                        })?;
                // Zenoh takes any protocol and port text and fails only when it dials or binds.
                let protocol = endpoint.protocol();
                if !BUILT_PROTOCOLS.contains(&protocol.as_str()) {
                    return Err(BridgeError::Config {
                        field,
                        reason: format!(
                            "`{e}`: this bridge is built with {} only, not `{protocol}`",
                            BUILT_PROTOCOLS.join(" and ")
                        ),
                    });
                }
                let address = endpoint.address();
                let port = address.as_str().rsplit(':').next().unwrap_or_default();
                if port.parse::<u16>().is_err() {
                    return Err(BridgeError::Config {
                        field,
                        reason: format!("`{e}`: `{port}` is not a port (0..=65535)"),
                    });
                }
            }
        }
        // At most an hour: beyond that a dead peer is never noticed in practice.
        if !(100..=3_600_000).contains(&self.lease_ms) {
            return Err(BridgeError::Config {
                field: "--lease-ms",
                reason: format!("must be within 100..=3600000, got {}", self.lease_ms),
            });
        }
        if !(1..=3_600_000).contains(&self.retry_ms) {
            return Err(BridgeError::Config {
                field: "--retry-ms",
                reason: format!("must be within 1..=3600000, got {}", self.retry_ms),
            });
        }
        Ok(())
    }

    /// The session's configuration: peer mode, these endpoints only, no multicast scouting.
    pub fn zenoh(&self) -> Result<zenoh::Config, BridgeError> {
        let field_error = |field: &'static str| {
            move |e: zenoh::Error| BridgeError::Config {
                field,
                reason: e.to_string(),
            }
        };
        let mut config = match &self.zenoh_config {
            // Read as the scenarios are: a regular file of bounded size (a FIFO or /dev/zero
            // would hang or fill the memory), then parsed by Zenoh.
            Some(path) => {
                let text = scenario::read_config_file(path).map_err(|e| BridgeError::Config {
                    field: "--zenoh-config",
                    reason: e.to_string(),
                })?;
                zenoh::Config::from_json5(&text).map_err(field_error("--zenoh-config"))?
            }
            None => zenoh::Config::default(),
        };
        let json = |v: &[String]| {
            let quoted: Vec<String> = v.iter().map(|e| format!("\"{e}\"")).collect();
            format!("[{}]", quoted.join(","))
        };
        let keep_alive = 4;
        for (key, value) in [
            ("mode", "\"peer\"".to_string()),
            ("scouting/multicast/enabled", "false".into()),
            // Peers learn of each other only from the sessions they open themselves.
            ("scouting/gossip/enabled", "false".into()),
            ("listen/endpoints", json(&self.listen)),
            ("connect/endpoints", json(&self.connect)),
            (
                "connect/retry",
                format!(
                    "{{ period_init_ms: {0}, period_max_ms: {0}, period_increase_factor: 1 }}",
                    self.retry_ms
                ),
            ),
            ("transport/link/tx/lease", self.lease_ms.to_string()),
            ("transport/link/tx/keep_alive", keep_alive.to_string()),
            // Each express sample takes a batch of its own in the queue, and Zenoh's default
            // holds 2 per priority: a tx thread starved for two periods would drop samples.
            ("transport/link/tx/queue/size/real_time", "16".into()),
            ("transport/link/tx/queue/size/data", "16".into()),
            // Nothing of ours is big enough for Zenoh's shared memory, and it stays local.
            ("transport/shared_memory/enabled", "false".into()),
        ] {
            config
                .insert_json5(key, &value)
                .map_err(|e| BridgeError::Config {
                    field: "zenoh configuration",
                    reason: format!("{key}: {e}"),
                })?;
        }
        Ok(config)
    }

    pub fn data_key(&self, topic: Topic) -> String {
        format!(
            "quadloop/{}/{}/{}",
            self.name,
            topic.name(),
            wire::type_name(topic)
        )
    }

    pub fn node_key(&self, node: &str) -> String {
        format!("quadloop/{}/node/{node}", self.name)
    }

    /// Every announced node's key.
    pub fn nodes_key(&self) -> String {
        format!("quadloop/{}/node/*", self.name)
    }

    /// The node name in an announced node's key.
    pub fn node_of_key<'k>(&self, key: &'k str) -> Option<&'k str> {
        key.strip_prefix("quadloop/")?
            .strip_prefix(self.name.as_str())?
            .strip_prefix("/node/")
    }
}

/// Opens the session (it retries the connect endpoints in the background until they answer).
pub fn open(link: &LinkConfig) -> Result<zenoh::Session, BridgeError> {
    zenoh::open(link.zenoh()?)
        .wait()
        .map_err(BridgeError::zenoh("opening the session"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn link() -> LinkConfig {
        let mut l = LinkConfig::new("lab");
        l.connect = vec!["tcp/10.0.0.1:7447".into()];
        l
    }

    #[test]
    fn scouting_is_off_and_endpoints_are_ours() {
        let c = link().zenoh().unwrap();
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(c.get_json("scouting/gossip/enabled").unwrap(), "false");
        assert_eq!(c.get_json("mode").unwrap(), "\"peer\"");
        let connect = c.get_json("connect/endpoints").unwrap();
        assert!(connect.contains("tcp/10.0.0.1:7447"), "{connect}");
        // No listener unless asked: the peer default would listen on every interface.
        assert_eq!(c.get_json("listen/endpoints").unwrap(), "[]");
        assert_eq!(c.get_json("transport/link/tx/lease").unwrap(), "1000");
    }

    #[test]
    fn a_configuration_file_cannot_turn_scouting_back_on() {
        let dir = std::env::temp_dir().join(format!("qlbridge{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("zenoh.json5");
        std::fs::write(&path, "{ scouting: { multicast: { enabled: true } } }").unwrap();
        let mut l = link();
        l.zenoh_config = Some(path);
        let c = l.zenoh();
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(
            c.unwrap().get_json("scouting/multicast/enabled").unwrap(),
            "false"
        );
    }

    #[test]
    fn bad_fields_are_named() {
        let mut l = link();
        l.connect = vec!["nonsense".into()];
        assert!(matches!(
            l.validate(),
            Err(BridgeError::Config {
                field: "--connect",
                ..
            })
        ));
        let mut l = link();
        l.name = "Bad Name".into();
        assert!(matches!(
            l.validate(),
            Err(BridgeError::Config {
                field: "--link",
                ..
            })
        ));
        let mut l = link();
        l.connect.clear();
        assert!(l.validate().is_err());
        assert!(link().validate().is_ok());
        // Caught here, not when Zenoh dials: a port out of range, a lease or retry of a year.
        for (field, bad) in [
            ("--connect", {
                let mut l = link();
                l.connect = vec!["tcp/127.0.0.1:99999".into()];
                l
            }),
            ("--listen", {
                let mut l = link();
                l.listen = vec!["tcp/127.0.0.1:port".into()];
                l
            }),
            ("--listen", {
                let mut l = link();
                l.listen = vec!["udp/127.0.0.1:7447".into()];
                l
            }),
            (
                "--lease-ms",
                LinkConfig {
                    lease_ms: u64::MAX,
                    ..link()
                },
            ),
            (
                "--retry-ms",
                LinkConfig {
                    retry_ms: 3_600_001,
                    ..link()
                },
            ),
        ] {
            match bad.validate() {
                Err(BridgeError::Config { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }

    #[test]
    fn keys() {
        let l = link();
        assert_eq!(
            l.data_key(Topic::State),
            format!(
                "quadloop/lab/state/{}",
                <bus::StateSample as bus::Payload>::TYPE_NAME
            )
        );
        assert!(l.data_key(Topic::State).ends_with(".v3"), "schema v3");
        assert_eq!(l.node_key("worker-2"), "quadloop/lab/node/worker-2");
        assert_eq!(
            l.node_of_key("quadloop/lab/node/worker-2"),
            Some("worker-2")
        );
        assert_eq!(l.node_of_key("quadloop/lab2/node/worker-2"), None);
    }
}
