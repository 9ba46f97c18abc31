//! The `quadloop` command: [`launch`] flies a scenario through the plant, controller and monitor
//! processes of one domain under the [`supervisor`], with the teardown, the domain's lock and the
//! verdict in one place. `scripts/launch.sh` is a thin wrapper that builds and calls it.

pub mod launch;

pub use launch::{
    Hosts, LaunchConfig, LaunchError, READY_TIMEOUT_S, REMOTE_READY_TIMEOUT_S, Verdict,
    fresh_run_dir, launch, opt,
};
