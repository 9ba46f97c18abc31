use iceoryx2::config::Config;
use iceoryx2::prelude::*;

use crate::BusError;

/// The domain used when none is given.
pub const DEFAULT_DOMAIN: &str = "quadloop";

/// The start of every domain's iceoryx2 prefix.
pub const PREFIX_START: &str = "ql_";

/// The last character of every domain's iceoryx2 prefix, `ql_<domain>.`. Domain names cannot
/// contain it, so no domain's prefix is the start of another's: `ql_lab.` does not begin
/// `ql_lab_2.`, and a file whose name starts with a domain's prefix is that domain's alone.
/// iceoryx2 0.10 accepts it in a file name on every platform (`FileName` refuses only NUL,
/// control characters, `/ \ < > " | ? *`, and `:` on Windows), and it is safe in a shell and
/// in a TOML string, for clients in other languages.
pub const PREFIX_END: char = '.';

/// The topics of the bus (`docs/bus.md`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// Plant to controller and monitor: [`crate::StateSample`].
    State,
    /// Controller to plant and monitor: [`crate::CommandSample`].
    Command,
    /// To a controller: [`crate::payload::GainsSample`].
    Gains,
    /// To a serving plant: [`crate::payload::EpisodeSample`].
    Episode,
    /// Tuner to workers: [`crate::payload::JobSample`].
    Job,
    /// Tuner to workers: [`crate::payload::CandidateSample`].
    Candidates,
    /// Workers to tuner: [`crate::payload::FitnessSample`].
    Fitness,
}

/// The most worker processes one tuner run can have: each publishes on `fitness` and reads `job`
/// and `candidates`, whose services admit 8 readers. `tuner pso --workers` is bounded by it.
pub const MAX_WORKERS: usize = 6;

impl Topic {
    /// How many publishers the topic admits at once. The loop's topics have one sender each,
    /// and admit only it: a second process publishing states or commands is refused, not mixed
    /// into the flight. The others admit a replacement beside a dead sender awaiting cleanup.
    pub fn max_publishers(self) -> usize {
        match self {
            Topic::State | Topic::Command => 1,
            // Every worker answers on it.
            Topic::Fitness => MAX_WORKERS + 2,
            _ => 2,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Topic::State => "state",
            Topic::Command => "command",
            Topic::Gains => "gains",
            Topic::Episode => "episode",
            Topic::Job => "job",
            Topic::Candidates => "candidates",
            Topic::Fitness => "fitness",
        }
    }
}

/// A launch's name: `[a-z0-9_-]`, 1 to 32 characters (never [`PREFIX_END`]).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Domain(String);

impl Domain {
    pub fn new(name: &str) -> Result<Domain, BusError> {
        let invalid = |reason| BusError::InvalidDomain {
            name: name.to_string(),
            reason,
        };
        if name.is_empty() || name.len() > 32 {
            return Err(invalid("must be 1 to 32 characters long"));
        }
        if !name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-')
        {
            return Err(invalid("may only contain a-z, 0-9, '_' and '-'"));
        }
        // Every process takes the domain as the value of `--domain`: one that began with `-`
        // would be read as a flag.
        if name.starts_with('-') {
            return Err(invalid("must not start with '-'"));
        }
        Ok(Domain(name.to_string()))
    }

    pub fn name(&self) -> &str {
        &self.0
    }

    /// The prefix of every file iceoryx2 creates for this domain: `ql_<domain>.` (see
    /// [`PREFIX_END`]; no other domain's files start with it).
    pub fn prefix(&self) -> String {
        format!("{PREFIX_START}{}{PREFIX_END}", self.0)
    }

    /// Whether a file named `file_name` (no directory) belongs to this domain: the one test
    /// every file search of a domain uses, exact because of [`PREFIX_END`].
    pub fn owns_file(&self, file_name: &str) -> bool {
        file_name
            .strip_prefix(PREFIX_START)
            .and_then(|rest| rest.strip_prefix(self.0.as_str()))
            .is_some_and(|rest| rest.starts_with(PREFIX_END))
    }

    /// `<domain>/<topic>`.
    pub fn service_name(&self, topic: Topic) -> String {
        format!("{}/{}", self.0, topic.name())
    }

    /// `<domain>/warm_up/<topic>`: the topic's warm-up lane (`Bus::warm_up_outbox`), a service
    /// of its own, so that no reader of the topic ever sees a warm-up ping.
    pub fn warm_up_service_name(&self, topic: Topic) -> String {
        format!("{}/warm_up/{}", self.0, topic.name())
    }

    /// An iceoryx2 configuration whose global prefix is [`Domain::prefix`], so that resources of
    /// different domains never share a name, built in code (no configuration file is read).
    pub fn config(&self) -> Config {
        let mut config = Config::default();
        config.global.prefix = FileName::new(self.prefix().as_bytes())
            .expect("a validated domain is a valid file name");
        config
    }
}

impl std::fmt::Display for Domain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validates_names() {
        assert!(Domain::new("quadloop").is_ok());
        assert!(Domain::new("test_42-a").is_ok());
        assert!(Domain::new("").is_err());
        assert!(Domain::new("Has Space").is_err());
        assert!(Domain::new(&"x".repeat(33)).is_err());
        // It is passed as `--domain <name>`: a leading `-` would be read as a flag.
        assert!(Domain::new("-x").is_err());
        assert!(Domain::new("x-").is_ok());
    }

    #[test]
    fn prefix_and_service_names() {
        let d = Domain::new("lab1").unwrap();
        assert_eq!(d.prefix(), "ql_lab1.");
        assert_eq!(d.service_name(Topic::State), "lab1/state");
        assert_eq!(d.warm_up_service_name(Topic::State), "lab1/warm_up/state");
        assert_eq!(d.config().global.prefix.as_bytes(), b"ql_lab1.");
    }

    #[test]
    fn domain_names_cannot_hold_the_prefix_end() {
        assert!(Domain::new(&format!("lab{PREFIX_END}2")).is_err());
        assert!(Domain::new(&format!("lab{PREFIX_END}")).is_err());
    }

    #[test]
    fn no_domain_prefix_starts_another() {
        let names = [
            "lab", "lab_2", "lab-2", "lab2", "la", "l", "lab_", "lab__2", "quadloop", "quad",
        ];
        let domains: Vec<Domain> = names.iter().map(|n| Domain::new(n).unwrap()).collect();
        // The longest domain still makes a valid iceoryx2 prefix.
        let longest = Domain::new(&"z".repeat(32)).unwrap();
        assert_eq!(longest.config().global.prefix.as_bytes().len(), 36);
        for a in &domains {
            for b in &domains {
                let b_file = format!("{}12345.node_monitor", b.prefix());
                assert_eq!(b.prefix().starts_with(&a.prefix()), a == b, "{a} {b}");
                assert_eq!(a.owns_file(&b_file), a == b, "{a} owns {b_file}");
            }
        }
        let lab = Domain::new("lab").unwrap();
        assert!(lab.owns_file("ql_lab.node.0_10_0.global_mgmt"));
        assert!(!lab.owns_file("ql_lab_2.node.0_10_0.global_mgmt"));
        assert!(
            !lab.owns_file("ql_lab_0123.service"),
            "the old scheme's name"
        );
        assert!(!lab.owns_file("iox2_lab.service"));
    }
}
