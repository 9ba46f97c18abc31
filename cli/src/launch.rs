//! One flight: check the input, take the domain, start monitor and controller, wait until
//! iceoryx2 lists them, start the plant, supervise until the plant's END_OF_RUN has reached the
//! others, tear down, clean the domain, and say how it went.
//!
//! A flight over two hosts is two launches, one per host ([`Hosts`]): the plant's side (plant,
//! monitor and a `quadloop-bridge` standing in for the remote controller) and the controller's
//! side (controller and its bridge), each supervising its own processes (docs/distributed.md).

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use bus::Domain;
use monitor::verdict::Corruption;
use supervisor::{DomainLock, Proc, Stop, SupervisorError, Waited};

/// How long monitor and controller have to be on the bus.
const READY_TIMEOUT_NS: u64 = 10_000_000_000;
/// How long controller and monitor have to finish after the plant has exited.
const FINISH_TIMEOUT_NS: u64 = 10_000_000_000;
/// How much longer than its flight the plant may take before the launch gives up on it (a
/// frozen plant, a machine that starves it).
const PLANT_GRACE_S: f64 = 60.0;

/// How long the plant waits for its peers by default.
pub const READY_TIMEOUT_S: f64 = 10.0;
/// How long the plant waits for a controller on another host by default (the other side may be
/// started after this one).
pub const REMOTE_READY_TIMEOUT_S: f64 = 60.0;
/// How often a bridge that exits during a flight is started again before the launch gives up.
const MAX_BRIDGE_RESTARTS: u32 = 5;
/// How long the controller's side waits for the next state once the plant's side has flown:
/// longer than any outage the link recovers from (a cut, a restarted bridge).
const PLANT_SILENCE_NS: u64 = 30_000_000_000;
/// How often the controller's side looks for the plant's states.
const SILENCE_LOOK_NS: u64 = 100_000_000;

/// Which of a flight's processes run on this host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Hosts {
    /// Plant, controller and monitor here, on shared memory.
    One,
    /// Plant and monitor here; the controller on another host, reached through a
    /// `quadloop-bridge --side plant` started with these arguments.
    PlantSide { bridge_args: Vec<String> },
    /// The controller here, for a plant on another host, through a
    /// `quadloop-bridge --side controller` started with these arguments. The flight ends when the
    /// plant's END_OF_RUN has come over the link and the controller has finished.
    ControllerSide { bridge_args: Vec<String> },
}

/// A flight as the user asked for it; every process checks its own part.
#[derive(Debug, Clone)]
pub struct LaunchConfig {
    pub domain: Domain,
    pub hosts: Hosts,
    /// What flies, for the opening line (`astsmc on nominal, wait predictive`).
    pub description: String,
    /// Where `plant`, `controller`, `monitor` and `quadloop-bridge` are.
    pub bin_dir: PathBuf,
    /// The run's directory; created if missing, must be writable.
    pub out_dir: PathBuf,
    /// A `latest` link to `out_dir` to make in this directory, when the run directory is the
    /// default one.
    pub latest_link_in: Option<PathBuf>,
    /// The flight's length, when the launcher could read it: the plant must end within it, its
    /// wait for its peers (`ready_s`) and [`PLANT_GRACE_S`].
    pub flight_s: Option<f64>,
    /// How long the plant may wait for its peers before it flies, s.
    pub ready_s: f64,
    pub plant_args: Vec<String>,
    pub controller_args: Vec<String>,
    pub monitor_args: Vec<String>,
}

/// How a flight ended, as an exit code and a line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// Every process finished cleanly; the monitor judged the flight clean.
    Clean,
    /// A process failed or judged the flight corrupted: its exit code is the launch's.
    Failed { code: u8, reason: String },
    /// Stopped by SIGINT or SIGTERM before the end.
    Interrupted,
}

impl Verdict {
    pub fn exit_code(&self) -> u8 {
        match self {
            Verdict::Clean => 0,
            Verdict::Failed { code, .. } => *code,
            Verdict::Interrupted => 130,
        }
    }
}

/// Why a flight could not start; all of these are bad input or a taken domain (exit code 2),
/// except I/O and supervision failures (1).
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    #[error("{name} refused its arguments (exit code {code})")]
    Rejected { name: &'static str, code: i32 },
    #[error("{name} was ended by signal {signal} while it checked its arguments")]
    CheckEnded { name: &'static str, signal: i32 },
    #[error("--out {}: {source}", path.display())]
    Unwritable {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "--out {}: holds an earlier flight ({file}); give a new directory or remove it",
        path.display()
    )]
    OutUsed { path: PathBuf, file: &'static str },
    #[error("--out {}: another launch is writing into it; give a new directory", path.display())]
    OutTaken { path: PathBuf },
    #[error(
        "--out {}: {} is a link (symbolic, or one of several hard links); the flight's files would \
         be written through it; give a new directory",
        path.display(),
        name.display()
    )]
    OutLinked {
        path: PathBuf,
        name: std::ffi::OsString,
    },
    #[error("domain `{domain}` has live iceoryx2 nodes ({nodes}); pick another with --domain")]
    DomainInUse { domain: String, nodes: String },
    #[error("{} is missing: build it with `cargo build --release --workspace`", path.display())]
    MissingBinary { path: PathBuf },
    #[error(transparent)]
    Supervisor(#[from] SupervisorError),
}

impl LaunchError {
    pub fn exit_code(&self) -> u8 {
        match self {
            LaunchError::Supervisor(
                SupervisorError::DomainTaken { .. }
                | SupervisorError::ForeignLock { .. }
                | SupervisorError::SuspectLock { .. },
            ) => 2,
            LaunchError::Supervisor(_) | LaunchError::CheckEnded { .. } => 1,
            _ => 2,
        }
    }
}

/// Flies `config`; `stop` is the launcher's SIGINT/SIGTERM (a second one does not cut the
/// teardown short). Returns the verdict once every process is reaped and the domain is clean.
pub fn launch(config: &LaunchConfig, stop: &Stop) -> Result<Verdict, LaunchError> {
    let bin = |name: &str| {
        let path = config.bin_dir.join(name);
        if path.exists() {
            Ok(path)
        } else {
            Err(LaunchError::MissingBinary { path })
        }
    };
    let roles = Roles::of(config, bin)?;
    // Bad input stops here, before anything flies: each process checks its own arguments.
    for role in roles.all() {
        let checked = check(&role.path, role.name, &role.args);
        // A Ctrl-C reaches the checking process too: it is an interruption, not bad input.
        if stop.is_set() {
            return Ok(Verdict::Interrupted);
        }
        checked?;
    }
    let _out = prepare_out_dir(&config.out_dir)?;
    let _lock = DomainLock::acquire(&config.domain)?;
    let alive = bus::cleanup::alive_node_names(&config.domain).map_err(SupervisorError::from)?;
    if !alive.is_empty() {
        return Err(LaunchError::DomainInUse {
            domain: config.domain.name().to_string(),
            nodes: alive.join(", "),
        });
    }
    let _ = bus::cleanup::remove_leftovers(&config.domain);
    if let Some(dir) = &config.latest_link_in {
        link_latest(dir, &config.out_dir);
    }
    rt::say!(
        "launch: {}, domain '{}'; output in {}",
        config.description,
        config.domain.name(),
        config.out_dir.display()
    );

    let out = &config.out_dir;
    let mut procs = Vec::with_capacity(3);
    let verdict = fly(config, stop, &mut procs, &roles);
    // Teardown: SIGTERM to what still runs, a grace period, SIGKILL; all reaped. The bridge goes
    // last, so that it relays what the others say as they stop (the plant's last END_OF_RUN).
    // The domain is cleaned even when the teardown failed; its error is reported after.
    if let Some(b) = roles.bridge.filter(|&b| b < procs.len()) {
        let last = procs.len() - 1;
        procs.swap(b, last);
    }
    let others = procs.len() - usize::from(roles.bridge.is_some_and(|b| b < procs.len()));
    let torn_down = supervisor::terminate_all(&mut procs[..others])
        .and_then(|()| supervisor::terminate_all(&mut procs));
    if let Ok(left) = bus::cleanup::remove_leftovers(&config.domain)
        && !left.remaining_files.is_empty()
    {
        rt::say!(
            "launch: warning: {} files of domain '{}' were left behind",
            left.remaining_files.len(),
            config.domain.name()
        );
    }
    torn_down?;
    let verdict = verdict?;
    if let Verdict::Failed { reason, .. } = &verdict {
        rt::say!("launch: {reason}");
        for log in [PLANT_LOG, CONTROLLER_LOG, BRIDGE_LOG] {
            tail(&out.join(log), 5);
        }
    }
    Ok(verdict)
}

/// One process of the flight: its name (the name of its iceoryx2 node), binary, arguments and
/// the file its output goes to.
struct Role {
    name: &'static str,
    path: PathBuf,
    args: Vec<String>,
    log: &'static str,
}

/// The processes of this host's part of a flight.
struct Roles {
    /// Started first; each must be on the bus before the plant starts.
    first: Vec<Role>,
    /// Started once `first` are up (none on the controller's side).
    plant: Option<Role>,
    /// Where in `first` the bridge is, on a side of a flight over two hosts.
    bridge: Option<usize>,
}

impl Roles {
    fn of(
        config: &LaunchConfig,
        bin: impl Fn(&str) -> Result<PathBuf, LaunchError>,
    ) -> Result<Roles, LaunchError> {
        let role = |name, binary, args: &[String], log| -> Result<Role, LaunchError> {
            Ok(Role {
                name,
                path: bin(binary)?,
                args: args.to_vec(),
                log,
            })
        };
        let monitor = || role("monitor", "monitor", &config.monitor_args, MONITOR_OUT);
        let controller = || {
            role(
                "controller",
                "controller",
                &config.controller_args,
                CONTROLLER_LOG,
            )
        };
        let plant = || role("plant", "plant", &config.plant_args, PLANT_LOG);
        let bridge = |args: &[String]| role("bridge", "quadloop-bridge", args, BRIDGE_LOG);
        Ok(match &config.hosts {
            Hosts::One => Roles {
                first: vec![monitor()?, controller()?],
                plant: Some(plant()?),
                bridge: None,
            },
            Hosts::PlantSide { bridge_args } => Roles {
                first: vec![monitor()?, bridge(bridge_args)?],
                plant: Some(plant()?),
                bridge: Some(1),
            },
            Hosts::ControllerSide { bridge_args } => Roles {
                first: vec![bridge(bridge_args)?, controller()?],
                plant: None,
                bridge: Some(0),
            },
        })
    }

    fn all(&self) -> impl Iterator<Item = &Role> {
        self.first.iter().chain(&self.plant)
    }
}

/// The controller's side's view of the plant on the other host: the states its bridge
/// publishes here, looked at every [`SILENCE_LOOK_NS`] (a polled reader; nothing waits on it).
struct PlantFarAway {
    states: bus::Inbox<bus::StateSample>,
    /// When the last new state was seen; `None` before the first.
    last_ns: Option<u64>,
    last_seq: Option<(u64, u64)>,
    /// If the newest state seen is the run's END_OF_RUN: whether it says the plant was stopped
    /// before the end of its scenario.
    end_of_run: Option<bool>,
    _bus: bus::Bus,
}

impl PlantFarAway {
    fn open(domain: &Domain) -> Result<PlantFarAway, bus::BusError> {
        let bus = bus::Bus::open(domain, "launch")?;
        Ok(PlantFarAway {
            states: bus.polled_inbox(bus::Depth::Latest)?,
            last_ns: None,
            last_seq: None,
            end_of_run: None,
            _bus: bus,
        })
    }

    /// Takes the states that came: when the newest is, and whether it is an END_OF_RUN.
    fn take_new(&mut self) -> Result<(), SupervisorError> {
        let now = rt::now_ns();
        while let Some(s) = self.states.take().map_err(SupervisorError::from)? {
            let id = (s.header.run_id, s.header.seq);
            if self.last_seq != Some(id) {
                self.last_seq = Some(id);
                self.last_ns = Some(now);
            }
            self.end_of_run = s
                .is_end_of_run()
                .then_some(s.header.flags & bus::payload::state_flags::STOPPED != 0);
        }
        Ok(())
    }

    /// Why the flight is over, if the plant's side has been silent for [`PLANT_SILENCE_NS`]
    /// since its last state (before the first, this side waits for it: the other side may be
    /// started at any time).
    fn silent(&mut self) -> Result<Option<String>, SupervisorError> {
        self.take_new()?;
        let now = rt::now_ns();
        Ok(self
            .last_ns
            .filter(|&t| now - t > PLANT_SILENCE_NS)
            .map(|_| {
                format!(
                    "no state from the plant's side for {} s (its launch ended without an \
                     END_OF_RUN reaching this side, or the link is down)",
                    PLANT_SILENCE_NS / 1_000_000_000
                )
            }))
    }
}

/// Starts `role` on the flight's domain, its output appended to its log in the run directory.
fn start(config: &LaunchConfig, role: &Role) -> Result<Proc, LaunchError> {
    let path = config.out_dir.join(role.log);
    let log = File::options()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(|source| LaunchError::Unwritable { path, source })?;
    let mut c = Command::new(&role.path);
    c.args(["--domain", config.domain.name()])
        .args(&role.args)
        .stdin(Stdio::null());
    if role.name == "monitor" {
        let mut out_arg = std::ffi::OsString::from("--out=");
        out_arg.push(&config.out_dir);
        c.arg(out_arg).stdout(log);
    } else {
        c.stderr(log);
    }
    Ok(Proc::spawn(role.name, &mut c)?)
}

/// Starts this host's processes and supervises them until the flight is over.
fn fly(
    config: &LaunchConfig,
    stop: &Stop,
    procs: &mut Vec<Proc>,
    roles: &Roles,
) -> Result<Verdict, LaunchError> {
    for role in &roles.first {
        procs.push(start(config, role)?);
    }
    match supervisor::await_nodes(&config.domain, procs, READY_TIMEOUT_NS, Some(stop)) {
        Ok(()) => {}
        Err(SupervisorError::Stopped) => return Ok(Verdict::Interrupted),
        Err(e @ SupervisorError::DiedEarly { .. }) | Err(e @ SupervisorError::NotReady { .. }) => {
            return Ok(Verdict::Failed {
                code: 1,
                reason: e.to_string(),
            });
        }
        Err(e) => return Err(e.into()),
    }
    // The flight lasts as long as the plant, or on the controller's side as long as the
    // controller (it ends on the END_OF_RUN that comes over the link).
    let (ender, ender_by) = match &roles.plant {
        Some(plant) => {
            procs.push(start(config, plant)?);
            let by = config.flight_s.map_or(u64::MAX, |s| {
                rt::now_ns().saturating_add(((s + config.ready_s + PLANT_GRACE_S) * 1e9) as u64)
            });
            (procs.len() - 1, by)
        }
        None => (
            roles
                .first
                .iter()
                .position(|r| r.name == "controller")
                .expect("a controller"),
            u64::MAX,
        ),
    };
    // On the controller's side, the plant's states as they come over the link: a plant's side
    // that falls silent (its launch killed, the link down for good) ends this side's flight.
    let plant_far = match &roles.plant {
        Some(_) => None,
        None => Some(PlantFarAway::open(&config.domain).map_err(SupervisorError::from)?),
    };
    let mut plant_far = plant_far;
    let mut restarts = 0;
    while procs[ender].exit().is_none() {
        let wake_by = match &plant_far {
            Some(_) => ender_by.min(rt::now_ns() + SILENCE_LOOK_NS),
            None => ender_by,
        };
        match supervisor::wait_any(procs, wake_by, Some(stop))? {
            Waited::Stopped => return Ok(Verdict::Interrupted),
            Waited::Deadline if rt::now_ns() < ender_by => {
                if let Some(far) = &mut plant_far
                    && let Some(reason) = far.silent()?
                {
                    return Ok(Verdict::Failed { code: 1, reason });
                }
            }
            Waited::Deadline => {
                return Ok(Verdict::Failed {
                    code: 1,
                    reason: format!(
                        "the plant did not end its {:.1} s flight within {:.0} s more \
                         (frozen, or starved of the CPU?)",
                        config.flight_s.unwrap_or_default(),
                        config.ready_s + PLANT_GRACE_S
                    ),
                });
            }
            Waited::Exited => {
                // A bridge that exits after the flight's end is the teardown's business.
                let flying = procs[ender].exit().is_none();
                if let Some(failed) = first_failure(procs, roles.bridge) {
                    return Ok(failed);
                }
                let Some(b) = roles
                    .bridge
                    .filter(|&b| flying && procs[b].exit().is_some())
                else {
                    continue;
                };
                let how = procs[b].exit().map(|e| e.describe()).unwrap_or_default();
                if restarts == MAX_BRIDGE_RESTARTS {
                    return Ok(Verdict::Failed {
                        code: 1,
                        reason: format!(
                            "the bridge {how}, started {} times: giving up",
                            MAX_BRIDGE_RESTARTS + 1
                        ),
                    });
                }
                // Started again: meanwhile the plant has no controller, and flies its failsafe
                // if the outage outlasts its command timeout; the monitor's verdict says so.
                restarts += 1;
                rt::say!(
                    "launch: the bridge {how}; starting it again ({restarts} of at most \
                     {MAX_BRIDGE_RESTARTS})"
                );
                procs[b] = start(config, &roles.first[b])?;
            }
        }
    }
    // The controller ends by itself on the END_OF_RUN it is relayed. One that ended before this
    // side saw it was stopped from outside (a signal); an END_OF_RUN flagged STOPPED ends a
    // plant stopped before the end of its scenario. Either way the flight this side served was
    // cut short, however cleanly the controller exited.
    if let Some(far) = &mut plant_far {
        far.take_new()?;
        let cut_short = match far.end_of_run {
            None => Some(format!(
                "the controller {} before the plant's END_OF_RUN reached this side",
                procs[ender]
                    .exit()
                    .map(|e| e.describe())
                    .unwrap_or_default()
            )),
            Some(true) => Some(
                "the plant's side stopped its plant before the end of its flight (its \
                 END_OF_RUN says so)"
                    .to_string(),
            ),
            Some(false) => None,
        };
        if let Some(reason) = cut_short {
            return Ok(Verdict::Failed { code: 1, reason });
        }
    }
    // Controller and monitor end on the plant's END_OF_RUN; a bridge relays until it is stopped.
    let finishing: Vec<usize> = (0..procs.len())
        .filter(|&i| Some(i) != roles.bridge)
        .collect();
    let finish_by = rt::now_ns() + FINISH_TIMEOUT_NS;
    while finishing.iter().any(|&i| procs[i].exit().is_none()) {
        match supervisor::wait_any(procs, finish_by, Some(stop))? {
            Waited::Stopped => return Ok(Verdict::Interrupted),
            Waited::Deadline => {
                let late: Vec<&str> = finishing
                    .iter()
                    .filter(|&&i| procs[i].exit().is_none())
                    .map(|&i| procs[i].name())
                    .collect();
                return Ok(Verdict::Failed {
                    code: 1,
                    reason: format!(
                        "{} did not finish within {} s of the {}'s exit",
                        late.join(" and "),
                        FINISH_TIMEOUT_NS / 1_000_000_000,
                        procs[ender].name()
                    ),
                });
            }
            Waited::Exited => {
                if let Some(failed) = first_failure(procs, roles.bridge) {
                    return Ok(failed);
                }
            }
        }
    }
    Ok(Verdict::Clean)
}

/// The verdict of the first process (but `ignored`) that exited unsuccessfully: the monitor's
/// exit code is its judgement of the flight and becomes the launch's; any other failure is 1.
/// A plant stopped by a signal before the end of its scenario (its exit code 3) published an
/// END_OF_RUN that says so: the monitor beside it judges that flight incomplete, and its verdict
/// is the launch's.
///
/// Another process's failure comes before the monitor's verdict: a plant that crashed is the
/// cause, the monitor's `incomplete` beside it (it ends once the plant has left) the effect.
fn first_failure(procs: &[Proc], ignored: Option<usize>) -> Option<Verdict> {
    let others = procs
        .iter()
        .enumerate()
        .filter(|(_, p)| p.name() != "monitor");
    let monitor = procs
        .iter()
        .enumerate()
        .filter(|(_, p)| p.name() == "monitor");
    others.chain(monitor).find_map(|(i, p)| {
        if Some(i) == ignored {
            return None;
        }
        let exit = p.exit()?;
        let stopped_mid_run = exit.code() == Some(i32::from(rt::EXIT_STOPPED_MID_RUN));
        if exit.success() || (p.name() == "plant" && stopped_mid_run) {
            return None;
        }
        let code = match (p.name(), exit.code()) {
            // Its verdict codes are the flight's; anything else (a panic's 101) is a failure
            // like any process's.
            ("monitor", Some(c)) => Corruption::from_exit_code(c).map_or(1, Corruption::exit_code),
            _ => 1,
        };
        Some(Verdict::Failed {
            code,
            reason: if p.name() == "controller" && stopped_mid_run {
                "the controller was stopped by a signal in the middle of the run it was flying \
                 (its exit code 3)"
                    .to_string()
            } else {
                format!("{} {}", p.name(), exit.describe())
            },
        })
    })
}

/// Runs `path --check` with `args`: the process validates its own arguments and exits.
fn check(path: &Path, name: &'static str, args: &[String]) -> Result<(), LaunchError> {
    let status = Command::new(path)
        .args(args)
        .arg("--check")
        .stdin(Stdio::null())
        .status()
        .map_err(|e| SupervisorError::Spawn {
            name: name.to_string(),
            source: e,
        })?;
    judge_check(name, status)
}

/// A check that a signal ended (a kill from outside, a crash) judged nothing: it is not bad
/// input.
fn judge_check(name: &'static str, status: std::process::ExitStatus) -> Result<(), LaunchError> {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(0), _) => Ok(()),
        (Some(code), _) => Err(LaunchError::Rejected { name, code }),
        (None, signal) => Err(LaunchError::CheckEnded {
            name,
            signal: signal.unwrap_or(0),
        }),
    }
}

/// Creates `dir`, takes it for this launch and proves it writable before anything flies. A
/// directory holding an earlier flight is refused (its summary would be taken for this one's),
/// and so is one another launch is writing into (on another domain): the kernel's `flock` on the
/// directory, held until the returned handle drops, decides who has it. A file counts as there
/// even when it is a link to nothing: the monitor would write through it, outside `dir`.
fn prepare_out_dir(dir: &Path) -> Result<File, LaunchError> {
    let unwritable = |source| LaunchError::Unwritable {
        path: dir.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(unwritable)?;
    let taken = File::open(dir).map_err(unwritable)?;
    if !supervisor::take_exclusive(&taken) {
        return Err(LaunchError::OutTaken {
            path: dir.to_path_buf(),
        });
    }
    let flown = monitor::FLIGHT_RECORD.iter().chain(&PROCESS_LOGS);
    if let Some(&file) = flown
        .into_iter()
        .find(|f| dir.join(f).symlink_metadata().is_ok())
    {
        return Err(LaunchError::OutUsed {
            path: dir.to_path_buf(),
            file,
        });
    }
    // Every file the monitor writes (summary, plots, histograms as well as the record) is
    // opened by name: a link planted in the directory would carry them elsewhere.
    for entry in std::fs::read_dir(dir).map_err(unwritable)? {
        let entry = entry.map_err(unwritable)?;
        let meta = entry.path().symlink_metadata().map_err(unwritable)?;
        let hard_linked = meta.is_file() && std::os::unix::fs::MetadataExt::nlink(&meta) > 1;
        if meta.file_type().is_symlink() || hard_linked {
            return Err(LaunchError::OutLinked {
                path: dir.to_path_buf(),
                name: entry.file_name(),
            });
        }
    }
    let probe = dir.join(".write-test");
    File::create(&probe).map_err(unwritable)?;
    std::fs::remove_file(&probe).map_err(unwritable)?;
    Ok(taken)
}

/// `--name=value`: one argument, so that a value beginning with `-` (a negative duration, a file
/// or directory named `-x`) reaches the process as the flag's value and is judged there.
pub fn opt(name: &str, value: impl std::fmt::Display) -> String {
    format!("--{name}={value}")
}

/// The processes' own output, which the launch writes beside the monitor's record.
const MONITOR_OUT: &str = "monitor.out";
const CONTROLLER_LOG: &str = "controller.log";
const PLANT_LOG: &str = "plant.log";
const BRIDGE_LOG: &str = "bridge.log";
const PROCESS_LOGS: [&str; 4] = [MONITOR_OUT, CONTROLLER_LOG, PLANT_LOG, BRIDGE_LOG];

/// A new directory `runs/<stamp>` (or `<stamp>-2`, `-3`, ... when a launch in the same second
/// took it), created here so that two launches never share one.
pub fn fresh_run_dir(runs: &Path, stamp: &str) -> std::io::Result<PathBuf> {
    std::fs::create_dir_all(runs)?;
    for n in 1u32.. {
        let dir = match n {
            1 => runs.join(stamp),
            _ => runs.join(format!("{stamp}-{n}")),
        };
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
    unreachable!("a free name among 2^32")
}

fn link_latest(dir: &Path, target: &Path) {
    let link = dir.join("latest");
    let _ = std::fs::remove_file(&link);
    if let Some(name) = target.file_name() {
        let _ = std::os::unix::fs::symlink(name, &link);
    }
}

/// Prints the last `lines` lines of a process's log, to say why it failed.
fn tail(path: &Path, lines: usize) {
    if let Ok(text) = std::fs::read_to_string(path) {
        let all: Vec<&str> = text.lines().collect();
        for line in &all[all.len().saturating_sub(lines)..] {
            rt::say!(
                "  {}: {line}",
                path.file_stem().unwrap_or_default().display()
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::process::ExitStatusExt;

    /// A check killed from outside is not bad input (exit 2) but a failure (1), and says so.
    #[test]
    fn a_check_ended_by_a_signal_is_no_refusal() {
        let status = |raw| std::process::ExitStatus::from_raw(raw);
        assert!(judge_check("controller", status(0)).is_ok());
        let refused = judge_check("controller", status(2 << 8)).unwrap_err();
        assert!(matches!(refused, LaunchError::Rejected { code: 2, .. }));
        assert_eq!(refused.exit_code(), 2);
        let killed = judge_check("controller", status(9)).unwrap_err();
        assert!(matches!(killed, LaunchError::CheckEnded { signal: 9, .. }));
        assert_eq!(killed.exit_code(), 1);
        assert_eq!(
            killed.to_string(),
            "controller was ended by signal 9 while it checked its arguments"
        );
    }
}
