//! Two hosts on one machine: two network namespaces joined by a veth pair that each test makes
//! and removes, the plant's (or the tuner's) processes in one, the controller's (or the workers')
//! in the other, a `quadloop-bridge` on each side, Zenoh on TCP over that veth pair only
//! (scouting off, explicit endpoints). The two sides use two iceoryx2 domains, so their shared
//! memory cannot meet: only the link joins them. Where namespaces cannot be made (not root), the
//! same flights run on two domains over loopback TCP, and the fault tests say they are skipped.
//!
//! Faults: the link cut (`ip link set down`) and restored, loss (nftables drops) and delay (a
//! TCP relay that holds the bytes, `quadloop-delay-proxy`: this kernel has no netem), a bridge
//! killed and restarted (by hand and by the launcher), a remote worker killed. Every wait is bounded; processes, namespaces
//! and shared-memory files are removed by guards even when an assertion fails.
//!
//! The long runs (`--ignored`) produce the figures of `docs/distributed.md`: a 60 s flight beside
//! a shared-memory loop, 20 link cuts, PSO 15 x 100 on remote workers.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use bus::payload::{loop_flags, mode, state_flags};
use bus::{Bus, Depth, Domain, Inbox, StateSample};
use quadloop_tests::{Processes, TestDomain, binary, pids_with, stderr, unique_domain};

const PERIOD_NS: u64 = 2_000_000;
/// The plant's default `--command-timeout-ms`.
const COMMAND_TIMEOUT_NS: u64 = 250_000_000;
const PORT: u16 = 7447;
/// How long anything may take to come up or wind down.
const BOUND: Duration = Duration::from_secs(30);

/// One test at a time in this binary (under `cargo test` too; nextest runs the crate's tests one
/// at a time already): each flies a real-time loop whose deadlines the others would disturb.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());
    SERIAL.lock().unwrap_or_else(|p| p.into_inner())
}

fn ip(args: &[&str]) -> bool {
    Command::new("ip")
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Two network namespaces and the veth pair between them (10.77.0.1/30 and 10.77.0.2/30, on
/// that pair only), deleted on drop. Names are unique per test process and test.
struct Namespaces {
    a: String,
    b: String,
    veth_a: String,
    veth_b: String,
}

const ADDR_A: &str = "10.77.0.1";
const ADDR_B: &str = "10.77.0.2";

impl Namespaces {
    /// `None` where namespaces cannot be made (not root, no `ip`).
    fn create() -> Option<Namespaces> {
        static N: AtomicU32 = AtomicU32::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let tag = format!("{}{n}", std::process::id());
        let ns = Namespaces {
            a: format!("ql{tag}a"),
            b: format!("ql{tag}b"),
            veth_a: format!("qv{tag}a"),
            veth_b: format!("qv{tag}b"),
        };
        if !ip(&["netns", "add", &ns.a]) {
            return None;
        }
        // From here the guard exists: a failed step panics and the drop removes what was made.
        let veth_b = ns.veth_b.clone();
        let (addr_a, addr_b) = (format!("{ADDR_A}/30"), format!("{ADDR_B}/30"));
        for step in [
            vec!["netns", "add", &ns.b],
            vec![
                "link", "add", &ns.veth_a, "netns", &ns.a, "type", "veth", "peer", "name", &veth_b,
                "netns", &ns.b,
            ],
            vec!["-n", &ns.a, "addr", "add", &addr_a, "dev", &ns.veth_a],
            vec!["-n", &ns.b, "addr", "add", &addr_b, "dev", &veth_b],
            vec!["-n", &ns.a, "link", "set", "lo", "up"],
            vec!["-n", &ns.b, "link", "set", "lo", "up"],
            vec!["-n", &ns.a, "link", "set", &ns.veth_a, "up"],
            vec!["-n", &ns.b, "link", "set", &veth_b, "up"],
        ] {
            assert!(ip(&step), "ip {}", step.join(" "));
        }
        Some(ns)
    }
}

impl Drop for Namespaces {
    fn drop(&mut self) {
        // Deleting a namespace deletes the veth end inside it, and so the pair.
        ip(&["netns", "del", &self.a]);
        ip(&["netns", "del", &self.b]);
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Host {
    /// The plant's or the tuner's host: its bridge connects.
    A,
    /// The controller's or the workers' host: its bridge listens.
    B,
}

/// Two hosts: namespaces where they can be made, else loopback; one domain each, one link name.
struct TwoHosts {
    port: u16,
    a: TestDomain,
    b: TestDomain,
    link: String,
    /// Where A's bridge connects instead of B's endpoint (a delay proxy on A).
    a_connects_to: Option<String>,
    // Fields drop in order: the namespaces go after the domains' files.
    net: Option<Namespaces>,
}

impl TwoHosts {
    fn new(test: &str) -> TwoHosts {
        let net = Namespaces::create();
        let port = if net.is_some() {
            PORT
        } else {
            eprintln!("{test}: no network namespaces here; two domains over loopback TCP");
            // A free port now; nothing else of this test binds it meanwhile.
            let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
            l.local_addr().unwrap().port()
        };
        let a = unique_domain(&format!("{test}a"));
        let b = unique_domain(&format!("{test}b"));
        let link = format!("l{}", &a.as_str()[1..a.len().min(30)]);
        TwoHosts {
            net,
            port,
            a,
            b,
            link,
            a_connects_to: None,
        }
    }

    fn domain(&self, host: Host) -> &str {
        match host {
            Host::A => &self.a,
            Host::B => &self.b,
        }
    }

    /// `program` run on `host`, stdin closed, stderr piped.
    fn on(&self, host: Host, program: &Path) -> Command {
        let mut c = match &self.net {
            Some(ns) => {
                let mut c = Command::new("ip");
                let name = if host == Host::A { &ns.a } else { &ns.b };
                c.args(["netns", "exec", name]).arg(program);
                c
            }
            None => Command::new(program),
        };
        c.stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        c
    }

    /// Where B's bridge listens, and A's connects.
    fn endpoint(&self) -> String {
        let addr = if self.net.is_some() {
            ADDR_B
        } else {
            "127.0.0.1"
        };
        format!("tcp/{addr}:{}", self.port)
    }

    /// A bridge for `side` on `host`.
    fn bridge(&self, host: Host, side: &str) -> Command {
        let mut c = self.on(host, &binary("quadloop-bridge"));
        c.args([
            "--side",
            side,
            "--domain",
            self.domain(host),
            "--link",
            &self.link,
        ]);
        let endpoint = self.endpoint();
        match host {
            Host::A => c.args([
                "--connect",
                self.a_connects_to.as_ref().unwrap_or(&endpoint),
            ]),
            Host::B => c.args(["--listen", &endpoint]),
        };
        c
    }

    /// `ip` commands inside A's namespace, taken from a pipe so each runs within microseconds
    /// of being asked (no process start in the measured interval).
    fn cutter(&self) -> Option<Cutter> {
        let ns = self.net.as_ref()?;
        let mut child = Command::new("ip")
            .args(["-n", &ns.a, "-batch", "-"])
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("ip -batch starts");
        let stdin = child.stdin.take().expect("piped");
        Some(Cutter {
            child,
            stdin: Some(stdin),
            veth: ns.veth_a.clone(),
        })
    }
}

/// Random loss of `percent` % of the packets leaving each end of the link (both directions),
/// with nftables (`numgen random`, a counted `drop`): this kernel has no netem, but loss needs
/// none. Removed on drop, also when a test fails.
struct Loss<'a> {
    ns: &'a Namespaces,
}

/// The table the loss rules live in, in each namespace.
const LOSS_TABLE: &str = "quadloop_loss";

impl<'a> Loss<'a> {
    /// `None` without namespaces or without `nft`.
    fn start(hosts: &'a TwoHosts, percent: u32) -> Option<Loss<'a>> {
        let ns = hosts.net.as_ref()?;
        let loss = Loss { ns };
        for (name, dev) in loss.ends() {
            let rules = format!(
                "add table inet {LOSS_TABLE}\n\
                 add chain inet {LOSS_TABLE} out {{ type filter hook output priority 0 ; }}\n\
                 add rule inet {LOSS_TABLE} out oifname {dev} numgen random mod 100 < {percent} \
                 counter drop\n"
            );
            let mut nft = Command::new("ip");
            nft.args(["netns", "exec", name, "nft", "-f", "-"])
                .stdin(Stdio::piped())
                .stderr(Stdio::piped());
            let Ok(mut child) = nft.spawn() else {
                return None;
            };
            child
                .stdin
                .take()
                .unwrap()
                .write_all(rules.as_bytes())
                .unwrap();
            let o = child.wait_with_output().unwrap();
            if !o.status.success() {
                eprintln!("nft: {}", stderr(&o));
                return None;
            }
        }
        Some(loss)
    }

    fn ends(&self) -> [(&str, &str); 2] {
        [(&self.ns.a, &self.ns.veth_a), (&self.ns.b, &self.ns.veth_b)]
    }

    /// Packets dropped so far at each end, from the rules' counters.
    fn dropped(&self) -> [u64; 2] {
        self.ends().map(|(name, _)| {
            let o = Command::new("ip")
                .args([
                    "netns", "exec", name, "nft", "list", "table", "inet", LOSS_TABLE,
                ])
                .output()
                .unwrap();
            let listing = String::from_utf8_lossy(&o.stdout).into_owned();
            let after = listing
                .split("counter packets ")
                .nth(1)
                .unwrap_or_else(|| panic!("no counter: {listing}"));
            after.split(' ').next().unwrap().parse().unwrap()
        })
    }
}

impl Drop for Loss<'_> {
    fn drop(&mut self) {
        for (name, _) in self.ends() {
            Command::new("ip")
                .args([
                    "netns", "exec", name, "nft", "delete", "table", "inet", LOSS_TABLE,
                ])
                .status()
                .ok();
        }
    }
}

/// The link's switch (A's end of the veth pair).
struct Cutter {
    child: Child,
    stdin: Option<ChildStdin>,
    veth: String,
}

impl Cutter {
    /// Brings the link down (`up == false`) or up; returns the time just before asking.
    fn set(&mut self, up: bool) -> u64 {
        let t = rt::now_ns();
        let state = if up { "up" } else { "down" };
        let stdin = self.stdin.as_mut().expect("open");
        writeln!(stdin, "link set dev {} {state}", self.veth).unwrap();
        stdin.flush().unwrap();
        t
    }
}

impl Drop for Cutter {
    fn drop(&mut self) {
        drop(self.stdin.take());
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: signalling a process this test started.
    unsafe { libc::kill(pid as i32, sig) };
}

/// Stops `name` (SIGTERM) and returns its output.
fn stop(p: &mut Processes, pid: u32, name: &str) -> Output {
    signal(pid, libc::SIGTERM);
    p.output(name, BOUND)
}

/// Nothing of `domain` is left but iceoryx2's global management segment (kept on purpose):
/// every process left the bus cleanly or its remains were cleaned.
fn assert_clean(domain: &str) {
    let left = bus::cleanup::remove_leftovers(&Domain::new(domain).unwrap()).unwrap();
    assert_eq!(left.alive_nodes, 0, "{domain}: {left:?}");
    assert_eq!(
        left.stale_removed,
        Vec::<PathBuf>::new(),
        "{domain}: stale files"
    );
    assert_eq!(left.remaining_files, Vec::<PathBuf>::new(), "{domain}");
}

/// Polls iceoryx2's node list (a state without an event) until `ready` holds.
fn await_nodes(domain: &str, what: &str, ready: impl Fn(&[String]) -> bool) {
    let d = Domain::new(domain).unwrap();
    let deadline = Instant::now() + BOUND;
    loop {
        let names = bus::cleanup::alive_node_names(&d).unwrap_or_default();
        if ready(&names) {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "{what} after {BOUND:?}: {names:?}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn count(names: &[String], name: &str) -> usize {
    names.iter().filter(|n| *n == name).count()
}

/// "plant: 2500 ticks, 2501 states published, …" → 2501.
fn plant_published(log: &str) -> u64 {
    let line = log
        .lines()
        .find(|l| l.contains("states published"))
        .unwrap_or_else(|| panic!("no closing line in the plant's log:\n{log}"));
    let before = &line[..line.find(" states published").unwrap()];
    before.rsplit(' ').next().unwrap().parse().unwrap()
}

/// "controller: 1876 commands over 1 run(s)" → 1876.
fn controller_commands(log: &str) -> u64 {
    let line = log
        .lines()
        .find(|l| l.contains(" commands over "))
        .unwrap_or_else(|| panic!("no closing line in the controller's log:\n{log}"));
    let rest = line.trim_start_matches("controller: ");
    rest.split(' ').next().unwrap().parse().unwrap()
}

fn summary(dir: &Path) -> serde_json::Value {
    quadloop_tests::summary(dir)
}

/// What one flight measured.
#[derive(Debug)]
struct FlightFigures {
    plant_published: u64,
    controller_commands: u64,
    state: [u64; 3],
    command: [u64; 3],
    rtt_p50_us: f64,
    rtt_p99_us: f64,
    rtt_max_us: f64,
    deadline_misses: u64,
    miss_rate: f64,
    missed_ticks: u64,
}

impl FlightFigures {
    fn read(monitor_dir: &Path, plant_log: &str, controller_log: &str) -> FlightFigures {
        let s = summary(monitor_dir);
        let counts = |t: &str| {
            [
                s[t]["published"].as_u64().unwrap(),
                s[t]["received"].as_u64().unwrap(),
                s[t]["lost"].as_u64().unwrap(),
            ]
        };
        let us = |k: &str| s["latency_ns"][k].as_f64().unwrap() / 1e3;
        FlightFigures {
            plant_published: plant_published(plant_log),
            controller_commands: controller_commands(controller_log),
            state: counts("state"),
            command: counts("command"),
            rtt_p50_us: us("p50"),
            rtt_p99_us: us("p99"),
            rtt_max_us: us("max"),
            deadline_misses: s["deadline_misses"].as_u64().unwrap(),
            miss_rate: s["deadline_miss_rate"].as_f64().unwrap(),
            missed_ticks: s["missed_ticks"].as_u64().unwrap(),
        }
    }

    /// Waits for the plant (up to `run_bound`), the monitor and the controller of a flight, named
    /// `{prefix}plant` and so on, each of which must succeed; what they measured.
    fn finished(
        p: &mut Processes,
        prefix: &str,
        monitor_dir: &Path,
        run_bound: Duration,
    ) -> FlightFigures {
        let mut finished = |name: &str, bound: Duration| {
            let name = format!("{prefix}{name}");
            let o = p.output(&name, bound);
            assert!(o.status.success(), "{name}: {}", stderr(&o));
            stderr(&o)
        };
        let plant_log = finished("plant", run_bound);
        finished("monitor", BOUND);
        let controller_log = finished("controller", BOUND);
        FlightFigures::read(monitor_dir, &plant_log, &controller_log)
    }

    /// Independent counts against the monitor's: the plant's own count of what it published,
    /// the controller's of what it sent; each received or counted lost by sequence gap.
    fn assert_accounted(&self, what: &str) {
        let [sp, sr, sl] = self.state;
        let [cp, cr, cl] = self.command;
        assert_eq!(sp, self.plant_published, "{what}: states {self:?}");
        assert_eq!(sr + sl, sp, "{what}: states {self:?}");
        assert_eq!(cp, self.controller_commands, "{what}: commands {self:?}");
        assert_eq!(cr + cl, cp, "{what}: commands {self:?}");
    }

    fn line(&self, what: &str) -> String {
        format!(
            "| {what} | {} | {} / {} / {} | {} / {} / {} | {:.0} | {:.0} | {:.0} | {} ({:.3} %) | {} |",
            self.plant_published,
            self.state[0],
            self.state[1],
            self.state[2],
            self.command[0],
            self.command[1],
            self.command[2],
            self.rtt_p50_us,
            self.rtt_p99_us,
            self.rtt_max_us,
            self.deadline_misses,
            self.miss_rate * 100.0,
            self.missed_ticks
        )
    }
}

const TABLE_HEAD: &str = "| loop | plant published | states pub / recv / lost | commands pub / recv / lost | rtt p50 µs | rtt p99 µs | rtt max µs | deadline misses | missed ticks |\n|---|---|---|---|---|---|---|---|---|";

/// A flight's controller side and its link: bridge B, the controller on B (its stderr to
/// `controller_stderr`) and bridge A, in that order; the pids of bridges A and B.
fn start_link(p: &mut Processes, hosts: &TwoHosts, controller_stderr: Stdio) -> (u32, u32) {
    let bridge_b = p.spawn("bridge-b", &mut hosts.bridge(Host::B, "controller"));
    p.spawn(
        "controller",
        hosts
            .on(Host::B, &binary("controller"))
            .args(["--domain", hosts.domain(Host::B)])
            .stderr(controller_stderr),
    );
    let bridge_a = p.spawn("bridge-a", &mut hosts.bridge(Host::A, "plant"));
    (bridge_a, bridge_b)
}

/// A real-time flight of `duration_s` across the link, and (if `beside`) the same flight on
/// one host's shared memory at the same time, for comparison under the same load.
fn fly_across(test: &str, duration_s: f64, beside: bool) -> (FlightFigures, Option<FlightFigures>) {
    let hosts = TwoHosts::new(test);
    let local = beside.then(|| unique_domain(&format!("{test}l")));
    let dir = tempfile::tempdir().unwrap();
    let duration = format!("{duration_s}");
    let mut p = Processes::default();
    // The monitor and the plant of a flight on `domain`, both on A.
    let monitor_on = |domain: &str, out: &Path| {
        let mut c = hosts.on(Host::A, &binary("monitor"));
        c.args(["--domain", domain, "--out", out.to_str().unwrap()]);
        c
    };
    let plant_on = |domain: &str| {
        let mut c = hosts.on(Host::A, &binary("plant"));
        c.args([
            "--domain",
            domain,
            "--duration",
            &duration,
            "--await-monitor",
        ]);
        c
    };
    let (bridge_a, bridge_b) = start_link(&mut p, &hosts, Stdio::piped());
    let remote_out = dir.path().join("remote");
    p.spawn(
        "monitor",
        &mut monitor_on(hosts.domain(Host::A), &remote_out),
    );
    let local_out = dir.path().join("local");
    if let Some(d) = &local {
        p.spawn(
            "local-controller",
            hosts
                .on(Host::A, &binary("controller"))
                .args(["--domain", d]),
        );
        p.spawn("local-monitor", &mut monitor_on(d, &local_out));
        p.spawn("local-plant", &mut plant_on(d));
    }
    p.spawn("plant", &mut plant_on(hosts.domain(Host::A)));
    let run_bound = BOUND + Duration::from_secs_f64(duration_s);
    let remote = FlightFigures::finished(&mut p, "", &remote_out, run_bound);
    let a = stop(&mut p, bridge_a, "bridge-a");
    let b = stop(&mut p, bridge_b, "bridge-b");
    assert!(a.status.success(), "bridge-a: {}", stderr(&a));
    assert!(b.status.success(), "bridge-b: {}", stderr(&b));
    eprintln!("bridge-a: {}bridge-b: {}", stderr(&a), stderr(&b));
    let local_figures = local
        .as_ref()
        .map(|_| FlightFigures::finished(&mut p, "local-", &local_out, run_bound));
    drop(p);
    for d in [hosts.domain(Host::A), hosts.domain(Host::B)]
        .into_iter()
        .chain(local.as_deref())
    {
        assert_clean(d);
    }
    (remote, local_figures)
}

#[test]
fn a_flight_across_the_link_accounts_for_every_sample() {
    let _serial = serial();
    let (remote, _) = fly_across("flight", 8.0, false);
    eprintln!("{TABLE_HEAD}\n{}", remote.line("across the link"));
    remote.assert_accounted("across the link");
    // TCP under Zenoh loses nothing on a healthy link.
    assert_eq!(remote.state[2] + remote.command[2], 0, "{remote:?}");
    // The loop was closed across the link: the controller answered nearly every state. How many
    // answers came back in time depends on the machine; that figure is the 60 s run's below and
    // docs/distributed.md's (a loaded 2-vCPU guest missed 6.7 % of the periods in this 8 s run).
    assert!(
        remote.controller_commands as f64 >= 0.95 * remote.plant_published as f64,
        "{remote:?}"
    );
}

/// The figures of docs/distributed.md: 60 s across the veth link beside the shared-memory loop.
#[test]
#[ignore = "60 s real-time flight for the measured figures (docs/distributed.md)"]
fn sixty_seconds_across_the_link_beside_shared_memory() {
    let _serial = serial();
    let (remote, local) = fly_across("sixty", 60.0, true);
    let local = local.unwrap();
    eprintln!(
        "{TABLE_HEAD}\n{}\n{}",
        remote.line("across the link (veth, Zenoh TCP)"),
        local.line("shared memory (same run)")
    );
    remote.assert_accounted("across the link");
    local.assert_accounted("shared memory");
    assert_eq!(remote.state[2] + remote.command[2], 0, "{remote:?}");
}

/// Reads the plant's states on A's domain (iceoryx2's files are visible from every namespace of
/// one machine; the processes of the two sides keep to their own domains).
struct Observer {
    states: Inbox<StateSample>,
    last: Option<StateSample>,
    ended: bool,
    /// The period deadline of the last FAILSAFE state read.
    last_failsafe_ns: Option<u64>,
    /// The deadline of the last period whose command came in time, as the next state says.
    last_fresh_ns: Option<u64>,
    /// States of a run missing between two read (the last command in time is then unknown).
    states_missed: u64,
    _bus: Bus,
}

impl Observer {
    fn open(domain: &str) -> Observer {
        let bus = Bus::open(&Domain::new(domain).unwrap(), "observer").unwrap();
        Observer {
            states: bus.inbox::<StateSample>(Depth::Every).unwrap(),
            last: None,
            ended: false,
            last_failsafe_ns: None,
            last_fresh_ns: None,
            states_missed: 0,
            _bus: bus,
        }
    }

    /// Reads states until one of a period after `since_ns` is in `mode` and has been since
    /// `held_ns` before it, or `deadline_ns` passes; returns that state's period deadline.
    ///
    /// The period's deadline, not the publish stamp: the watchdog judges on the deadlines'
    /// clock, and a plant descheduled on a loaded machine flies the late period in that mode all
    /// the same (its lateness is the wake latency, the benchmark's figure). A stamp of 255.8 ms
    /// after a cut was once seen under stress-ng for a FAILSAFE decided within the bound.
    fn until_mode(
        &mut self,
        mode: u32,
        since_ns: u64,
        held_ns: u64,
        deadline_ns: u64,
    ) -> Option<u64> {
        let mut entered: Option<u64> = None;
        loop {
            while let Some(s) = self.states.take().unwrap() {
                self.ended |= s.is_end_of_run() && s.header.flags & state_flags::STOPPED == 0;
                let period_ns = self.read(s);
                let h = &s.header;
                if period_ns <= since_ns || h.mode != mode {
                    entered = None;
                    continue;
                }
                let at = *entered.get_or_insert(period_ns);
                if period_ns - at >= held_ns {
                    return Some(at);
                }
            }
            if rt::now_ns() > deadline_ns || self.ended {
                return None;
            }
            self.states.wait_readable(deadline_ns).unwrap();
        }
    }

    /// The deadline of the first FAILSAFE period after `since_ns`, within 5 s;
    /// else the test fails, saying `what` and the last state.
    fn failsafe_after(&mut self, since_ns: u64, what: &str) -> u64 {
        self.entered(mode::FAILSAFE, since_ns, 5_000_000_000, what)
    }

    /// The deadline of the first NORMAL period after `since_ns`, within 10 s;
    /// else the test fails, saying `what` and the last state.
    fn normal_after(&mut self, since_ns: u64, what: &str) -> u64 {
        self.entered(mode::NORMAL, since_ns, 10_000_000_000, what)
    }

    fn entered(&mut self, mode: u32, since_ns: u64, within_ns: u64, what: &str) -> u64 {
        self.until_mode(mode, since_ns, 0, since_ns + within_ns)
            .unwrap_or_else(|| panic!("{what}: {:?}", self.last))
    }

    /// Keeps reading (the queue holds 4 s) until `until_ns`.
    fn pump(&mut self, until_ns: u64) {
        while rt::now_ns() < until_ns {
            self.states.wait_readable(until_ns).unwrap();
            while let Some(s) = self.states.take().unwrap() {
                self.ended |= s.is_end_of_run();
                self.read(s);
            }
        }
    }

    /// Keeps `s` as the last state read; its period's deadline (its publish stamp in lockstep).
    fn read(&mut self, s: StateSample) -> u64 {
        let h = &s.header;
        let period_ns = if h.deadline_ns == 0 {
            h.publish_stamp_ns
        } else {
            h.deadline_ns
        };
        if h.mode == mode::FAILSAFE {
            self.last_failsafe_ns = Some(period_ns);
        }
        // The flag is about the period of the state before, the plant's previous one.
        if let Some(prev) = self.last.filter(|p| p.header.run_id == h.run_id) {
            if h.seq != prev.header.seq + 1 {
                self.states_missed += h.seq.saturating_sub(prev.header.seq + 1);
            } else if h.loop_figures.flags & loop_flags::COMMAND_IN_TIME != 0 {
                self.last_fresh_ns = Some(prev.header.deadline_ns);
            }
        }
        self.last = Some(s);
        period_ns
    }
}

/// A flight across the link, its processes and an observer of the plant's states.
struct LinkedFlight {
    // Fields drop in order, also when a test fails: the processes first, then the observer's
    // node, then the domains' files and the namespaces.
    p: Processes,
    observer: Observer,
    hosts: TwoHosts,
    bridge_a: u32,
    bridge_b: u32,
}

impl LinkedFlight {
    fn start(test: &str, duration_s: f64) -> LinkedFlight {
        LinkedFlight::start_on(TwoHosts::new(test), Processes::default(), duration_s)
    }

    /// A flight between `hosts`, beside the processes `p` has started already.
    fn start_on(hosts: TwoHosts, mut p: Processes, duration_s: f64) -> LinkedFlight {
        let (bridge_a, bridge_b) = start_link(&mut p, &hosts, Stdio::null());
        p.spawn(
            "plant",
            hosts
                .on(Host::A, &binary("plant"))
                .args([
                    "--domain",
                    hosts.domain(Host::A),
                    "--duration",
                    &format!("{duration_s}"),
                ])
                .stderr(Stdio::null()),
        );
        // Opened once the proxy controller is up, so that the plant waited for the link's
        // subscriber and not the observer's.
        await_nodes(hosts.domain(Host::A), "the controller's proxy", |n| {
            count(n, "controller") >= 2
        });
        let observer = Observer::open(hosts.domain(Host::A));
        LinkedFlight {
            hosts,
            p,
            observer,
            bridge_a,
            bridge_b,
        }
    }

    /// Waits for 0.5 s of NORMAL flight.
    fn settle(&mut self) {
        let deadline = rt::now_ns() + BOUND.as_nanos() as u64;
        let at = self
            .observer
            .until_mode(mode::NORMAL, 0, 500_000_000, deadline);
        assert!(at.is_some(), "never NORMAL: {:?}", self.observer.last);
    }

    /// Restarts a killed bridge.
    fn restart_bridge(&mut self, host: Host) {
        let (name, side) = match host {
            Host::A => ("bridge-a", "plant"),
            Host::B => ("bridge-b", "controller"),
        };
        let status = self.p.wait(name, BOUND);
        assert!(!status.success(), "{name} was killed");
        let pid = self.p.spawn(name, &mut self.hosts.bridge(host, side));
        match host {
            Host::A => self.bridge_a = pid,
            Host::B => self.bridge_b = pid,
        }
    }

    fn finish(mut self) {
        let domains = [
            self.hosts.domain(Host::A).to_string(),
            self.hosts.domain(Host::B).to_string(),
        ];
        drop(self.observer);
        signal(self.bridge_a, libc::SIGTERM);
        signal(self.bridge_b, libc::SIGTERM);
        drop(std::mem::take(&mut self.p));
        for d in &domains {
            let d = Domain::new(d).unwrap();
            bus::cleanup::remove_leftovers(&d).ok();
        }
    }
}

/// One cut: the period that entered FAILSAFE (the first FAILSAFE state's `mode_since_tick`,
/// served or skipped by a stalled plant) after the plant's last command in time, ns; that
/// command after the cut was asked for (commands on their way still arrive), ns; states the
/// observer missed; NORMAL after the restore, ns.
#[derive(Debug, Clone, Copy)]
struct Cut {
    entered_after_fresh_ns: i64,
    last_fresh_after_cut_ns: i64,
    states_missed: u64,
    normal_after_ns: u64,
}

/// Cuts the link `cuts.len()` times for the given durations during one flight.
fn cut_link(test: &str, cuts_s: &[f64]) -> Vec<Cut> {
    let flight_s = 3.0 + cuts_s.iter().map(|c| c + 4.0).sum::<f64>();
    let mut f = LinkedFlight::start(test, flight_s);
    let Some(mut cutter) = f.hosts.cutter() else {
        eprintln!("{test}: skipped, no network namespaces to cut a link between");
        f.finish();
        return Vec::new();
    };
    f.settle();
    let mut results = Vec::new();
    for &cut_s in cuts_s {
        let down = cutter.set(false);
        f.observer
            .failsafe_after(down, "no FAILSAFE within 5 s of the cut");
        let fresh = f.observer.last_fresh_ns.expect("commands before the cut");
        let h = f.observer.last.expect("the FAILSAFE state").header;
        let entered = h.deadline_ns - (h.tick - h.mode_since_tick) * PERIOD_NS;
        f.observer.pump(down + (cut_s * 1e9) as u64);
        let up = cutter.set(true);
        let normal = f
            .observer
            .normal_after(up, "not NORMAL within 10 s of the restore");
        let cut = Cut {
            entered_after_fresh_ns: entered as i64 - fresh as i64,
            last_fresh_after_cut_ns: fresh as i64 - down as i64,
            states_missed: f.observer.states_missed,
            normal_after_ns: normal - up,
        };
        eprintln!(
            "{test}: cut {cut_s} s: last command {:.1} ms after the cut, FAILSAFE entered {:.1} ms after it, NORMAL {:.0} ms after the restore",
            cut.last_fresh_after_cut_ns as f64 / 1e6,
            cut.entered_after_fresh_ns as f64 / 1e6,
            cut.normal_after_ns as f64 / 1e6
        );
        results.push(cut);
        f.observer.pump(rt::now_ns() + 1_000_000_000);
    }
    drop(cutter);
    f.finish();
    results
}

/// The watchdog's law, on the periods' deadlines (its clock): FAILSAFE is entered in the first
/// period, served or skipped, more than the timeout after the last command in time. The cut
/// took within 20 ms of being asked for (measured: the last command 0.2-0.5 ms before the
/// request; the margin is for `ip` and the bridges scheduled late on a loaded machine); NORMAL
/// within 2 s of the restore.
fn assert_cuts(cuts: &[Cut]) {
    let timeout = COMMAND_TIMEOUT_NS as i64;
    for c in cuts {
        assert_eq!(c.states_missed, 0, "{cuts:?}");
        assert!(c.entered_after_fresh_ns > timeout, "{cuts:?}");
        assert!(
            c.entered_after_fresh_ns - PERIOD_NS as i64 <= timeout,
            "{cuts:?}"
        );
        assert!(c.last_fresh_after_cut_ns <= 20_000_000, "{cuts:?}");
        assert!(c.normal_after_ns <= 2_000_000_000, "{cuts:?}");
    }
}

#[test]
fn a_cut_link_is_a_lost_controller_and_its_return_recovers() {
    let _serial = serial();
    // Longer than the lease: the session closes, the proxy leaves, Zenoh reconnects.
    let cuts = cut_link("cut", &[2.0]);
    assert_cuts(&cuts);
}

#[test]
#[ignore = "20 link cuts in one flight, for docs/distributed.md"]
fn twenty_link_cuts_in_a_row() {
    let _serial = serial();
    // Shorter and longer than the lease (1 s): TCP retransmits, or the session is made again.
    let cuts_s: Vec<f64> = (0..20).map(|i| [0.5, 2.0, 1.2, 3.0][i % 4]).collect();
    let cuts = cut_link("cut20", &cuts_s);
    if cuts.is_empty() {
        return;
    }
    assert_eq!(cuts.len(), 20);
    let ms = |ns: Vec<i64>| -> Vec<f64> { ns.into_iter().map(|n| n as f64 / 1e6).collect() };
    let mut f = ms(cuts.iter().map(|c| c.entered_after_fresh_ns).collect());
    let mut n = ms(cuts.iter().map(|c| c.normal_after_ns as i64).collect());
    f.sort_by(f64::total_cmp);
    n.sort_by(f64::total_cmp);
    eprintln!(
        "20 cuts: FAILSAFE entered after the last command median {:.1} max {:.1} ms; NORMAL after the restore median {:.0} max {:.0} ms",
        f[10], f[19], n[10], n[19]
    );
    assert_cuts(&cuts);
}

#[test]
fn a_killed_bridge_is_a_dead_controller_and_its_restart_recovers() {
    let _serial = serial();
    let mut f = LinkedFlight::start("killbridge", 14.0);
    f.settle();
    for host in [Host::A, Host::B] {
        let pid = if host == Host::A {
            f.bridge_a
        } else {
            f.bridge_b
        };
        let killed = rt::now_ns();
        signal(pid, libc::SIGKILL);
        // Either way the plant loses its controller: its proxy's nodes die with bridge A, or
        // the session to bridge B closes and the proxy leaves. No need to wait for the timeout.
        let failsafe = f
            .observer
            .failsafe_after(killed, &format!("{host:?}: no FAILSAFE"));
        assert!(
            failsafe - killed <= COMMAND_TIMEOUT_NS + 2 * PERIOD_NS,
            "{host:?}: FAILSAFE {} ms after the kill",
            (failsafe - killed) / 1_000_000
        );
        f.restart_bridge(host);
        let restarted = rt::now_ns();
        let normal = f
            .observer
            .normal_after(restarted, &format!("{host:?}: not NORMAL again"));
        eprintln!(
            "bridge {host:?} killed: FAILSAFE after {:.0} ms; restarted, NORMAL after {:.0} ms",
            (failsafe - killed) as f64 / 1e6,
            (normal - restarted) as f64 / 1e6
        );
        // A new bridge process: Zenoh session, iceoryx2 nodes and the proxy made again.
        assert!(normal - restarted <= 3_000_000_000);
        f.observer.pump(rt::now_ns() + 500_000_000);
    }
    f.finish();
}

/// `quadloop-delay-proxy` on A between A's bridge and B's, its delay set through its stdin; it
/// ends when its stdin closes (this guard dropped, or the test process gone), and is reaped with
/// the test's other processes.
struct DelayProxy {
    stdin: ChildStdin,
    /// Where A's bridge connects.
    endpoint: String,
}

impl DelayProxy {
    fn start(hosts: &TwoHosts, p: &mut Processes) -> DelayProxy {
        let (listen, to) = match &hosts.net {
            Some(_) => (
                format!("127.0.0.1:{}", PORT + 1),
                format!("{ADDR_B}:{PORT}"),
            ),
            None => {
                let free = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
                let listen = free.local_addr().unwrap().to_string();
                (listen, format!("127.0.0.1:{}", hosts.port))
            }
        };
        let mut c = hosts.on(Host::A, &binary("quadloop-delay-proxy"));
        c.args(["--listen", &listen, "--to", &to])
            .stdin(Stdio::piped())
            .stderr(Stdio::inherit());
        p.spawn("delay-proxy", &mut c);
        let stdin = p.stdin("delay-proxy");
        let mut said = String::new();
        BufReader::new(p.stdout("delay-proxy"))
            .read_line(&mut said)
            .unwrap();
        assert_eq!(said.trim(), "listening", "the delay proxy");
        DelayProxy {
            stdin,
            endpoint: format!("tcp/{listen}"),
        }
    }

    fn set(&mut self, delay_ms: u64) {
        writeln!(self.stdin, "delay {delay_ms}").unwrap();
        self.stdin.flush().unwrap();
    }
}

/// 5 ms each way (a 10 ms round trip): no command can meet the 1 ms budget, so the plant flies
/// its failsafe, above the ground; with the delay gone it is NORMAL again. The delay is a TCP
/// relay on A (`quadloop-delay-proxy`), since this machine's kernel has no netem.
#[test]
fn delay_flies_the_failsafe_and_clearing_it_recovers() {
    let _serial = serial();
    let mut hosts = TwoHosts::new("delay");
    let mut p = Processes::default();
    let mut proxy = DelayProxy::start(&hosts, &mut p);
    hosts.a_connects_to = Some(proxy.endpoint.clone());
    let mut f = LinkedFlight::start_on(hosts, p, 12.0);
    f.settle();
    let added = rt::now_ns();
    proxy.set(5);
    let failsafe = f
        .observer
        .failsafe_after(added, "no FAILSAFE under a 10 ms round trip");
    assert!(failsafe - added <= COMMAND_TIMEOUT_NS + 2 * PERIOD_NS + 50_000_000);
    f.observer.pump(rt::now_ns() + 2_000_000_000);
    let low = f.observer.last.unwrap();
    assert!(low.body.position_m[2] > 0.0, "above the ground: {low:?}");
    assert_eq!(
        low.header.mode,
        mode::FAILSAFE,
        "still FAILSAFE under the delay"
    );
    let cleared = rt::now_ns();
    proxy.set(0);
    let normal = f
        .observer
        .normal_after(cleared, "not NORMAL once the delay is gone");
    // Recovered (within the observer's 10 s). How soon is machine timing: 70-150 ms in 7 of 8
    // runs here, 3.2 s once (docs/distributed.md); the 2 s bound of a restored link is the cut
    // tests'.
    eprintln!(
        "delay 5 ms each way: FAILSAFE after {:.0} ms; cleared, NORMAL after {:.0} ms",
        (failsafe - added) as f64 / 1e6,
        (normal - cleared) as f64 / 1e6
    );
    drop(proxy);
    f.finish();
}

// ---- The launcher's two sides ----

/// `quadloop launch --side <side>` on `host`, its bridge listening (B) or connecting (A), its
/// run directory `out`.
fn launch_side(hosts: &TwoHosts, host: Host, out: &Path, extra: &[&str]) -> Command {
    let mut c = hosts.on(host, &binary("quadloop"));
    let (side, endpoint_flag) = match host {
        Host::A => ("plant", "--connect"),
        Host::B => ("controller", "--listen"),
    };
    c.args(["launch", "--side", side, endpoint_flag, &hosts.endpoint()])
        .args(["--domain", hosts.domain(host), "--link", &hosts.link])
        .args(["--out", out.to_str().unwrap()])
        .args(extra);
    c
}

/// A process's log in a launch's run directory.
fn log_of(out: &Path, name: &str) -> String {
    std::fs::read_to_string(out.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Each side launched on its own host, as a user would on two machines: the controller's side
/// first, then the plant's. Every sample is accounted for from the processes' own counts, and
/// both launches exit 0 with nothing left behind.
#[test]
fn the_launcher_flies_each_side_on_its_host() {
    let _serial = serial();
    let hosts = TwoHosts::new("launchsides");
    let dir = tempfile::tempdir().unwrap();
    let (out_a, out_b) = (
        dir.path().join("plant-side"),
        dir.path().join("controller-side"),
    );
    let mut p = Processes::default();
    p.spawn("side-b", &mut launch_side(&hosts, Host::B, &out_b, &[]));
    p.spawn(
        "side-a",
        &mut launch_side(&hosts, Host::A, &out_a, &["--duration", "3"]),
    );
    let a = p.output("side-a", BOUND + BOUND);
    let b = p.output("side-b", BOUND);
    assert!(a.status.success(), "plant's side: {}", stderr(&a));
    assert!(b.status.success(), "controller's side: {}", stderr(&b));
    let figures = FlightFigures::read(
        &out_a,
        &log_of(&out_a, "plant.log"),
        &log_of(&out_b, "controller.log"),
    );
    figures.assert_accounted("launched sides");
    assert_eq!(figures.state[2] + figures.command[2], 0, "{figures:?}");
    assert_eq!(summary(&out_a)["verdict"], "clean");
    // The controller's side reports the controller's closing line.
    let said = String::from_utf8_lossy(&b.stdout).into_owned();
    assert!(
        said.contains(&format!("{} commands over", figures.controller_commands)),
        "{said}"
    );
    for out in [&out_a, &out_b] {
        assert!(log_of(out, "bridge.log").contains("published"), "{out:?}");
    }
    drop(p);
    assert_clean(hosts.domain(Host::A));
    assert_clean(hosts.domain(Host::B));
}

/// Waits until the monitor of a launch whose stderr goes to `said` has said its first second of
/// flight: the plant flies, so that an observer opened now reads a flight under way.
fn await_flying(said: &Path) {
    let deadline = Instant::now() + BOUND;
    let said = || std::fs::read_to_string(said).unwrap_or_default();
    while !said().contains("monitor: t ") {
        assert!(
            Instant::now() < deadline,
            "not flying after {BOUND:?}: {}",
            said()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Both sides launched (the controller's first), each one's stderr in a file. Fields drop in
/// order: the launches (stopped and reaped), then their files.
struct LaunchedSides {
    p: Processes,
    out_a: PathBuf,
    out_b: PathBuf,
    said_a: PathBuf,
    said_b: PathBuf,
    _dir: tempfile::TempDir,
}

impl LaunchedSides {
    /// The sides flying: the plant's side has said its first second, and the returned observer
    /// of its states has seen 0.5 s of NORMAL flight.
    fn fly(hosts: &TwoHosts, duration_s: f64) -> (LaunchedSides, Observer) {
        let dir = tempfile::tempdir().unwrap();
        let at = |name: &str| dir.path().join(name);
        let (out_a, out_b) = (at("plant-side"), at("controller-side"));
        let (said_a, said_b) = (at("side-a.err"), at("side-b.err"));
        let mut p = Processes::default();
        let duration = format!("{duration_s}");
        for (name, host, out, said, extra) in [
            ("side-b", Host::B, &out_b, &said_b, &[][..]),
            (
                "side-a",
                Host::A,
                &out_a,
                &said_a,
                &["--duration", &duration][..],
            ),
        ] {
            p.spawn(
                name,
                launch_side(hosts, host, out, extra).stderr(std::fs::File::create(said).unwrap()),
            );
        }
        await_flying(&said_a);
        let mut observer = Observer::open(hosts.domain(Host::A));
        let settled =
            observer.until_mode(mode::NORMAL, 0, 500_000_000, rt::now_ns() + 10_000_000_000);
        assert!(settled.is_some(), "never NORMAL: {:?}", observer.last);
        let sides = LaunchedSides {
            p,
            out_a,
            out_b,
            said_a,
            said_b,
            _dir: dir,
        };
        (sides, observer)
    }

    /// Both launches gone (their processes reaped): both domains hold nothing.
    fn leave_clean(self, hosts: &TwoHosts) {
        drop(self);
        assert_clean(hosts.domain(Host::A));
        assert_clean(hosts.domain(Host::B));
    }

    /// What the plant's side's launch said on stderr so far.
    fn said_a(&self) -> String {
        std::fs::read_to_string(&self.said_a).unwrap()
    }

    /// Waits for both launches (drop the observer first: the launches clean a domain only once
    /// no node is left on it); their exit statuses, and what the monitor and the processes' own
    /// closing lines counted.
    fn finish(&mut self) -> (ExitStatus, ExitStatus, FlightFigures) {
        let a = self.p.wait("side-a", BOUND + BOUND);
        let b = self.p.wait("side-b", BOUND);
        let figures = FlightFigures::read(
            &self.out_a,
            &log_of(&self.out_a, "plant.log"),
            &log_of(&self.out_b, "controller.log"),
        );
        (a, b, figures)
    }
}

/// Each side's launch starts its bridge again when it is killed mid-flight (the plant's, then
/// the controller's): the plant flies on through the new bridge (NORMAL for 1 s after it is
/// back; its failsafe meanwhile if the outage outlasted the watchdog), every sample is accounted
/// for, none is relayed twice (a restarted bridge does not pass on its predecessor's last state
/// or command: the monitor would judge a second publisher), and the launch exits with the
/// verdict the monitor wrote (a seen FAILSAFE among its reasons), not as a failed launch.
#[test]
fn each_sides_launcher_restarts_its_killed_bridge() {
    let _serial = serial();
    let hosts = TwoHosts::new("launchkill");
    let (mut f, mut observer) = LaunchedSides::fly(&hosts, 12.0);
    let mut flown = false;
    for (host, side, said) in [
        (Host::A, "--side=plant", f.said_a.clone()),
        (Host::B, "--side=controller", f.said_b.clone()),
    ] {
        let bridge = |old: Option<u32>| {
            let pids = pids_with(&[hosts.domain(host), side]);
            assert!(pids.len() <= 1, "one bridge on {host:?}: {pids:?}");
            pids.first().copied().filter(|&pid| Some(pid) != old)
        };
        let old = bridge(None).expect("the side's bridge");
        let killed = rt::now_ns();
        signal(old, libc::SIGKILL);
        let give_up = Instant::now() + BOUND;
        while bridge(Some(old)).is_none() {
            assert!(
                Instant::now() < give_up,
                "no new bridge on {host:?}: {}",
                std::fs::read_to_string(&said).unwrap()
            );
            observer.pump(rt::now_ns() + 5_000_000);
        }
        let restarted = rt::now_ns();
        let normal = observer
            .until_mode(
                mode::NORMAL,
                restarted,
                1_000_000_000,
                restarted + 10_000_000_000,
            )
            .unwrap_or_else(|| {
                panic!(
                    "{host:?}: not NORMAL for 1 s after the restart: {:?}",
                    observer.last
                )
            });
        let failsafe = observer.last_failsafe_ns.filter(|&t| t > killed);
        flown |= failsafe.is_some();
        eprintln!(
            "{host:?}'s bridge killed: a new one {:.0} ms later, FAILSAFE {}, NORMAL {:.0} ms after the restart",
            (restarted - killed) as f64 / 1e6,
            failsafe.map_or("not flown".into(), |t| format!(
                "{:.0} ms after the kill",
                (t - killed) as f64 / 1e6
            )),
            normal.saturating_sub(restarted) as f64 / 1e6
        );
    }
    drop(observer);
    let (a, b, figures) = f.finish();
    for said in [&f.said_a, &f.said_b] {
        let said = std::fs::read_to_string(said).unwrap();
        assert!(
            said.contains("starting it again (1 of at most 5)"),
            "{said}"
        );
    }
    assert!(
        b.success(),
        "controller's side: {}",
        std::fs::read_to_string(&f.said_b).unwrap()
    );
    figures.assert_accounted("bridges restarted");
    // The launch's code is the first of the monitor's reasons (0 for none), which name the
    // failsafe when one was flown, and no second publisher.
    use monitor::verdict::Corruption;
    let reasons: Vec<Corruption> = summary(&f.out_a)["reasons"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| serde_json::from_value(r["kind"].clone()).unwrap())
        .collect();
    assert!(
        !reasons.contains(&Corruption::ForeignSamples),
        "{reasons:?}"
    );
    let expected = reasons.iter().min().map_or(0, |k| k.exit_code());
    assert_eq!(
        a.code(),
        Some(expected.into()),
        "{reasons:?}\n{}",
        f.said_a()
    );
    assert_eq!(
        flown,
        reasons.contains(&Corruption::UnexpectedFailsafe),
        "{reasons:?}"
    );
    f.leave_clean(&hosts);
}

/// Both sides flying for `duration_s`, then SIGTERM to the one process whose command line has
/// `words`: the two launches' exit statuses and what the controller's side said.
fn sigterm_mid_flight(
    hosts: &TwoHosts,
    duration_s: f64,
    words: &[&str],
) -> (LaunchedSides, ExitStatus, ExitStatus, String) {
    let (mut f, observer) = LaunchedSides::fly(hosts, duration_s);
    let pids = pids_with(words);
    assert_eq!(pids.len(), 1, "one process with {words:?}: {pids:?}");
    signal(pids[0], libc::SIGTERM);
    drop(observer);
    let (a, b, _) = f.finish();
    let said_b = std::fs::read_to_string(&f.said_b).unwrap();
    (f, a, b, said_b)
}

/// A controller stopped from outside mid-flight says so (its closing line, its exit code 3),
/// whenever in the flight the signal comes: the controller's side exits 1 and says why, and the
/// plant's side flies its failsafe to the end and exits with the monitor's verdict, not 0.
#[test]
fn the_controllers_side_fails_when_its_controller_is_stopped_mid_flight() {
    let _serial = serial();
    let hosts = TwoHosts::new("launchctlterm");
    let controller = binary("controller");
    let (f, a, b, said_b) = sigterm_mid_flight(
        &hosts,
        4.0,
        &[controller.to_str().unwrap(), hosts.domain(Host::B)],
    );
    let log = log_of(&f.out_b, "controller.log");
    assert!(
        log.contains("stopped by signal in the middle of a run"),
        "ended cleanly: {log}"
    );
    assert_eq!(b.code(), Some(1), "controller's side: {said_b}");
    assert!(
        said_b.contains("the controller was stopped by a signal in the middle of the run"),
        "{said_b}"
    );
    assert!(!a.success(), "plant's side: {}", f.said_a());
    f.leave_clean(&hosts);
}

/// The plant's side stopped mid-flight (SIGTERM to its launch) ends its plant with an END_OF_RUN
/// flagged STOPPED, which the controller ends on as on any: the controller's side must not call
/// that flight clean. It exits 1 saying why; the plant's side says it was interrupted (130).
#[test]
fn the_controllers_side_fails_when_the_plants_side_is_stopped_mid_flight() {
    let _serial = serial();
    let hosts = TwoHosts::new("launchplantterm");
    let (f, a, b, said_b) = sigterm_mid_flight(
        &hosts,
        6.0,
        &["launch", "--side", "plant", hosts.domain(Host::A)],
    );
    assert_eq!(a.code(), Some(130), "plant's side: {}", f.said_a());
    assert_eq!(b.code(), Some(1), "controller's side: {said_b}");
    assert!(
        said_b.contains("the plant's side stopped its plant before the end of its flight"),
        "{said_b}"
    );
    f.leave_clean(&hosts);
}

/// 5 % of the packets lost each way for 3 s, launched sides: TCP retransmits under Zenoh, so
/// samples come late, or are dropped by the bridge's queue and counted lost; either way the
/// monitor's counts add up to the processes' own, no process fails, and the plant is NORMAL
/// (held 0.5 s) within 2 s of clearing it. At 5 % TCP hides the loss from the loop on this
/// machine (docs/distributed.md), so this checks the accounting under loss, not a failsafe.
#[test]
fn loss_on_the_link_is_accounted_for_and_the_loop_flies_on() {
    let _serial = serial();
    let hosts = TwoHosts::new("loss");
    if hosts.net.is_none() {
        eprintln!("loss: skipped, no network namespaces");
        return;
    }
    if !Command::new("nft")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
    {
        eprintln!("loss: skipped, no nft here (apt-get install nftables)");
        return;
    }
    let (mut f, mut observer) = LaunchedSides::fly(&hosts, 9.0);
    let loss = Loss::start(&hosts, 5).expect("nft rules in both namespaces");
    observer.pump(rt::now_ns() + 3_000_000_000);
    let dropped = loss.dropped();
    let cleared = rt::now_ns();
    drop(loss);
    // The fault was real: packets were dropped both ways.
    assert!(dropped.iter().all(|&d| d > 0), "dropped {dropped:?}");
    let normal = observer.until_mode(mode::NORMAL, cleared, 500_000_000, cleared + 2_500_000_000);
    let normal = normal.unwrap_or_else(|| panic!("not NORMAL after clearing: {:?}", observer.last));
    assert!(
        normal - cleared <= 2_000_000_000,
        "NORMAL {} ms after clearing",
        (normal - cleared) / 1_000_000
    );
    drop(observer);
    let (a, b, figures) = f.finish();
    assert!(
        b.success(),
        "controller's side: {}",
        std::fs::read_to_string(&f.said_b).unwrap()
    );
    let verdict = summary(&f.out_a)["verdict"].as_str().unwrap().to_string();
    eprintln!(
        "loss 5 % for 3 s: dropped {dropped:?} packets; {}; NORMAL {:.0} ms after clearing; launch: {verdict}",
        figures.line("lossy link"),
        (normal - cleared) as f64 / 1e6,
    );
    figures.assert_accounted("lossy link");
    // The launch says what the monitor judged (a failsafe, lost samples, or clean), never that a
    // process failed.
    let code = a.code().expect("exited");
    assert_ne!(code, 1, "a process failed: {}", f.said_a());
    assert_eq!(
        code == 0,
        verdict == "clean",
        "exit {code}, verdict {verdict}"
    );
    f.leave_clean(&hosts);
}

// ---- PSO workers on the other host ----

fn pso_args<'a>(particles: &'a str, iterations: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "pso",
        "--particles",
        particles,
        "--iterations",
        iterations,
        "--seed",
        "11",
        "--out",
        out,
    ]
}

/// `pso.json`'s result and the convergence file.
fn pso_result(dir: &Path) -> (serde_json::Value, String) {
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("pso.json")).unwrap()).unwrap();
    (
        json["result"].clone(),
        std::fs::read_to_string(dir.join("convergence.csv")).unwrap(),
    )
}

/// `pso_args` on the workers already on `domain` (`--attach`).
fn attached_pso_args<'a>(
    particles: &'a str,
    iterations: &'a str,
    out: &'a str,
    domain: &'a str,
) -> Vec<&'a str> {
    let mut args = pso_args(particles, iterations, out);
    args.extend(["--attach", "--domain", domain]);
    args
}

/// A test's PSO runs: their output directories, in one temporary directory, and the processes
/// started on this host (not in a namespace).
struct PsoRuns {
    dir: tempfile::TempDir,
    here: Processes,
}

impl PsoRuns {
    fn new() -> PsoRuns {
        PsoRuns {
            dir: tempfile::tempdir().unwrap(),
            here: Processes::default(),
        }
    }

    /// The output directory of run `name`.
    fn out(&self, name: &str) -> String {
        self.dir.path().join(name).to_str().unwrap().to_string()
    }

    /// The reference: `pso_args` on this process's threads, here, into `out(name)`; its result.
    fn on_threads(
        &mut self,
        name: &str,
        particles: &str,
        iterations: &str,
        timeout: Duration,
    ) -> (serde_json::Value, String) {
        let out = self.out(name);
        let args = pso_args(particles, iterations, &out);
        let (o, _) = run_tuner(&mut self.here, None, name, &args, timeout);
        assert!(o.status.success(), "{}", stderr(&o));
        pso_result(Path::new(&out))
    }
}

/// Runs `tuner` with `args` on `host` (or here), returns its output and wall time.
fn run_tuner(
    p: &mut Processes,
    hosts: Option<&TwoHosts>,
    name: &str,
    args: &[&str],
    timeout: Duration,
) -> (Output, Duration) {
    let mut c = match hosts {
        Some(h) => h.on(Host::A, &binary("tuner")),
        None => {
            let mut c = Command::new(binary("tuner"));
            c.stdin(Stdio::null())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped());
            c
        }
    };
    c.args(args);
    let start = Instant::now();
    p.spawn(name, &mut c);
    let o = p.output(name, timeout);
    (o, start.elapsed())
}

/// Tuning hosts: bridge A (tuner side), bridge B (workers side), `remote` workers on B (ids
/// 0..) and `local` ones on A (ids 10..), with the remote ones' proxies up on A.
fn tuning_hosts(test: &str, remote: u32, local: u32) -> (TwoHosts, Processes) {
    let hosts = TwoHosts::new(test);
    let mut p = Processes::default();
    let spawn_workers = |p: &mut Processes, host: Host, ids: std::ops::Range<u32>| {
        for id in ids {
            p.spawn(
                &format!("worker-{id}"),
                hosts.on(host, &binary("tuner")).args([
                    "worker",
                    "--domain",
                    hosts.domain(host),
                    "--id",
                    &id.to_string(),
                ]),
            );
        }
    };
    p.spawn("bridge-b", &mut hosts.bridge(Host::B, "workers"));
    spawn_workers(&mut p, Host::B, 0..remote);
    p.spawn("bridge-a", &mut hosts.bridge(Host::A, "tuner"));
    spawn_workers(&mut p, Host::A, 10..10 + local);
    await_nodes(
        hosts.domain(Host::A),
        "the workers (proxies and local)",
        |n| {
            (0..remote).all(|id| count(n, &format!("worker-{id}")) >= 1)
                && (10..10 + local).all(|id| count(n, &format!("worker-{id}")) >= 1)
        },
    );
    (hosts, p)
}

#[test]
fn remote_and_mixed_workers_give_the_in_process_result_bit_for_bit() {
    let _serial = serial();
    let mut runs = PsoRuns::new();
    let reference = runs.on_threads("threads", "8", "6", BOUND * 4);
    for (test, remote, local) in [("psoremote", 2, 0), ("psomixed", 1, 1)] {
        let (hosts, mut p) = tuning_hosts(test, remote, local);
        let dest = runs.out(test);
        let args = attached_pso_args("8", "6", &dest, hosts.domain(Host::A));
        let (o, _) = run_tuner(&mut p, Some(&hosts), "tuner", &args, BOUND * 4);
        assert!(o.status.success(), "{test}: {}", stderr(&o));
        assert_eq!(pso_result(Path::new(&dest)), reference, "{test}");
        drop(p);
        for d in [hosts.domain(Host::A), hosts.domain(Host::B)] {
            assert_clean(d);
        }
    }
}

#[test]
fn a_killed_remote_worker_and_a_cut_link_cost_only_time() {
    let _serial = serial();
    let mut runs = PsoRuns::new();
    let reference = runs.on_threads("reference", "8", "12", BOUND * 4);
    // Two remote workers, none local: one is killed, then the link cut leaves the tuner with no
    // worker at all until it is restored.
    let (hosts, mut p) = tuning_hosts("psofault", 2, 0);
    let mut cutter = hosts.cutter();
    let dest = runs.out("disturbed");
    let mut args = attached_pso_args("8", "12", &dest, hosts.domain(Host::A));
    args.extend(["--worker-timeout", "2"]);
    let mut c = hosts.on(Host::A, &binary("tuner"));
    c.args(&args);
    p.spawn("tuner", &mut c);
    let log = BufReader::new(p.stderr("tuner"));
    let mut lines = Vec::new();
    let mut killed = false;
    let mut cut: Option<std::thread::JoinHandle<()>> = None;
    for line in log.lines() {
        let line = line.unwrap();
        if !killed && line.contains("iteration 3/") {
            let pid = quadloop_tests::pids_with(&["worker", hosts.domain(Host::B), "0"]);
            assert_eq!(pid.len(), 1, "remote worker 0");
            signal(pid[0], libc::SIGKILL);
            killed = true;
        }
        if line.contains("iteration 6/")
            && let Some(mut c) = cutter.take()
        {
            // The fault lasts 2 s, longer than the lease: the remote workers leave, and
            // come back after the restore.
            cut = Some(std::thread::spawn(move || {
                c.set(false);
                std::thread::sleep(Duration::from_secs(2));
                c.set(true);
            }));
        }
        lines.push(line);
    }
    if let Some(t) = cut {
        t.join().unwrap();
    }
    let status = p.wait("tuner", BOUND * 4);
    assert!(status.success(), "{}", lines.join("\n"));
    assert!(killed, "a remote worker was killed");
    assert_eq!(
        pso_result(Path::new(&dest)),
        reference,
        "{}",
        lines.join("\n")
    );
}

/// PSO 15 x 100 (the paper's swarm) on two remote workers against two local workers and
/// threads: same gains, overhead per episode.
#[test]
#[ignore = "PSO 15 x 100 for docs/distributed.md (minutes)"]
fn pso_15x100_on_remote_workers() {
    let _serial = serial();
    let long = BOUND * 40;
    let mut runs = PsoRuns::new();
    let reference = runs.on_threads("threads", "15", "100", long);
    // Local workers already running too, attached like the remote ones: the same start-up.
    let local_domain = unique_domain("pso15local");
    for id in 0..2 {
        runs.here.spawn(
            &format!("local-worker-{id}"),
            Command::new(binary("tuner"))
                .args(["worker", "--domain", &local_domain, "--id", &id.to_string()])
                .stdin(Stdio::null()),
        );
    }
    await_nodes(&local_domain, "the local workers", |n| {
        count(n, "worker-0") == 1 && count(n, "worker-1") == 1
    });
    let (hosts, mut p) = tuning_hosts("pso15", 2, 0);
    // Local and remote in turn, three times: the machine's noise lands on both alike.
    let (mut local_s, mut remote_s, mut bridges_s) = (Vec::new(), Vec::new(), Vec::new());
    for round in 1..=3 {
        let local = runs.out(&format!("local-{round}"));
        let args = attached_pso_args("15", "100", &local, &local_domain);
        let (o, t) = run_tuner(&mut runs.here, None, "local", &args, long);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(pso_result(Path::new(&local)), reference);
        local_s.push(t.as_secs_f64());
        let remote = runs.out(&format!("remote-{round}"));
        let args = attached_pso_args("15", "100", &remote, hosts.domain(Host::A));
        let bridges_before = cpu_s(&[&hosts.link]);
        let (o, t) = run_tuner(&mut p, Some(&hosts), "tuner", &args, long);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(pso_result(Path::new(&remote)), reference);
        remote_s.push(t.as_secs_f64());
        bridges_s.push(cpu_s(&[&hosts.link]) - bridges_before);
    }
    drop(p);
    drop(runs);
    assert_clean(&local_domain);
    // `--iterations` counts the initial swarm's evaluation: 15 x 100 episodes.
    let per_ms = |s: f64| s * 1e3 / (15.0 * 100.0);
    let ratios: Vec<f64> = remote_s.iter().zip(&local_s).map(|(r, l)| r / l).collect();
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    eprintln!(
        "PSO 15 x 100, two workers, 3 rounds: local {local_s:.2?} s, remote {remote_s:.2?} s; \
         median {:.3} vs {:.3} ms/episode; remote/local per round {ratios:.3?}, median overhead \
         {:+.1} %; the two bridges' CPU per remote run {bridges_s:.2?} s (on this machine they \
         share the workers' two CPUs)",
        per_ms(median(&local_s)),
        per_ms(median(&remote_s)),
        (median(&ratios) - 1.0) * 100.0
    );
}

/// CPU time (user + system, s) of the processes whose command line holds all of `words`, from
/// `/proc/<pid>/stat` (in clock ticks of 10 ms).
fn cpu_s(words: &[&str]) -> f64 {
    pids_with(words)
        .into_iter()
        .filter_map(|pid| std::fs::read_to_string(format!("/proc/{pid}/stat")).ok())
        .map(|stat| {
            // Fields after the command name, which is in parentheses and may hold spaces.
            let after = &stat[stat.rfind(')').map_or(0, |i| i + 2)..];
            let f: Vec<&str> = after.split(' ').collect();
            // utime and stime are fields 14 and 15 of stat, 12 and 13 after the name.
            let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
            (ticks(11) + ticks(12)) as f64 / 100.0
        })
        .sum()
}
