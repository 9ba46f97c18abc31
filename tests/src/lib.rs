//! A harness for tests that start quadloop's processes: a unique iceoryx2 domain per test, the
//! workspace's release binaries and scripts, and process groups that are always reaped.

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

/// The workspace root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ sits in the workspace")
        .to_path_buf()
}

/// A binary of the workspace built in the same profile as the running one: next to it (a
/// binary in `target/<profile>/`) or one directory up (a test in `target/<profile>/deps/`).
/// Cargo builds only a test's own package's binaries, hence `cargo build --workspace` first.
pub fn binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the running executable");
    let here = exe.parent().expect("a directory");
    let dir = if here.ends_with("deps") {
        here.parent().expect("target/<profile>")
    } else {
        here
    };
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is missing: run `cargo build --release --workspace` first",
        path.display()
    );
    path
}

/// A domain no other test or launch uses (test name, process id and a counter). When dropped,
/// after the test's processes (declare it first), it removes whatever they left in shared memory,
/// so that a failing test leaves nothing behind either.
pub struct TestDomain(String);

pub fn unique_domain(test: &str) -> TestDomain {
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let short: String = test
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .take(12)
        .collect::<String>()
        .to_lowercase();
    TestDomain(format!("t{short}{}x{n}", std::process::id()))
}

impl std::ops::Deref for TestDomain {
    type Target = str;
    fn deref(&self) -> &str {
        &self.0
    }
}

impl TestDomain {
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl AsRef<Path> for TestDomain {
    fn as_ref(&self) -> &Path {
        Path::new(&self.0)
    }
}

impl std::fmt::Display for TestDomain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl Drop for TestDomain {
    fn drop(&mut self) {
        if let Ok(domain) = bus::Domain::new(&self.0) {
            let _ = bus::cleanup::remove_leftovers(&domain);
        }
    }
}

/// Processes started by a test, through the supervisor: each in its own process group, and told
/// by the kernel to stop should the test process die. Dropping the group (at the end of the test
/// or while a failed assertion unwinds) stops and reaps whatever is still running: SIGTERM to
/// each group (a launch then tears its flight down and cleans up), SIGKILL after a grace period.
#[derive(Default)]
pub struct Processes {
    children: Vec<supervisor::Proc>,
}

impl Processes {
    /// Starts `command` as `name`; returns its pid.
    pub fn spawn(&mut self, name: &str, command: &mut Command) -> u32 {
        let child = supervisor::Proc::spawn(name, command)
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        let pid = child.pid();
        self.children.push(child);
        pid
    }

    fn get(&mut self, name: &str) -> &mut supervisor::Proc {
        self.children
            .iter_mut()
            .find(|p| p.name() == name)
            .unwrap_or_else(|| panic!("no process {name}"))
    }

    /// The piped stdin of `name`, to write to while it runs.
    pub fn stdin(&mut self, name: &str) -> std::process::ChildStdin {
        self.get(name).take_stdin().expect("stdin was piped")
    }

    /// The piped stdout of `name`, to read while it runs.
    pub fn stdout(&mut self, name: &str) -> std::process::ChildStdout {
        self.get(name).take_stdout().expect("stdout was piped")
    }

    /// The piped stderr of `name`, to read while it runs.
    pub fn stderr(&mut self, name: &str) -> std::process::ChildStderr {
        self.get(name).take_stderr().expect("stderr was piped")
    }

    /// Removes `name` from the group, to be waited for by the caller.
    fn take(&mut self, name: &str) -> supervisor::Proc {
        let i = self
            .children
            .iter()
            .position(|p| p.name() == name)
            .unwrap_or_else(|| panic!("no process {name}"));
        self.children.remove(i)
    }

    /// Waits for `name` to exit, killing it if it takes longer than `timeout`.
    pub fn wait(&mut self, name: &str, timeout: Duration) -> ExitStatus {
        let mut child = self.take(name);
        let deadline = rt::now_ns() + timeout.as_nanos() as u64;
        match child.wait(deadline, None).expect("waiting") {
            supervisor::Waited::Exited => child.exit().expect("reaped").status(),
            _ => panic!("{name} did not exit within {timeout:?}"),
        }
    }

    /// Waits for `name` and returns its captured output (stdout and stderr piped).
    pub fn output(&mut self, name: &str, timeout: Duration) -> Output {
        let mut child = self.take(name);
        let read = |pipe: Option<Box<dyn std::io::Read + Send>>| {
            std::thread::spawn(move || {
                let mut bytes = Vec::new();
                if let Some(mut pipe) = pipe {
                    let _ = pipe.read_to_end(&mut bytes);
                }
                bytes
            })
        };
        let stdout = read(child.take_stdout().map(|p| Box::new(p) as _));
        let stderr = read(child.take_stderr().map(|p| Box::new(p) as _));
        let deadline = rt::now_ns() + timeout.as_nanos() as u64;
        let waited = child.wait(deadline, None).expect("waiting");
        if waited != supervisor::Waited::Exited {
            // Dropping stops it; the readers end with its pipes.
            drop(child);
            panic!("{name} did not exit within {timeout:?}");
        }
        Output {
            status: child.exit().expect("reaped").status(),
            stdout: stdout.join().expect("stdout reader"),
            stderr: stderr.join().expect("stderr reader"),
        }
    }
}

/// `scripts/launch.sh` with `args`, output captured, using this test's binaries. The flight is
/// recorded both ways (`--record both`): the tests read `samples.csv`.
pub fn launch(args: &[&str]) -> Command {
    let mut c = Command::new(workspace().join("scripts/launch.sh"));
    let bin_dir = binary("plant").parent().expect("a directory").to_path_buf();
    c.args(["--record", "both"])
        .args(args)
        .env("QUADLOOP_BIN_DIR", bin_dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

/// The controller alone on `domain`, its stdin closed and its stderr dropped (a test that reads
/// it sets its own): the test plays the plant.
pub fn controller_on(domain: &str) -> Command {
    let mut c = Command::new(binary("controller"));
    c.args(["--domain", domain])
        .stdin(Stdio::null())
        .stderr(Stdio::null());
    c
}

/// How long a test's flight may take, build of nothing included.
pub const LAUNCH_TIMEOUT: Duration = Duration::from_secs(120);

/// Flies `scripts/launch.sh` on `domain` with `args` into `out`, through `p`; its output once it
/// ended.
pub fn launch_flight(p: &mut Processes, domain: &str, out: &Path, args: &[&str]) -> Output {
    let mut all = vec![
        "--domain",
        domain,
        "--out",
        out.to_str().expect("a UTF-8 path"),
    ];
    all.extend_from_slice(args);
    p.spawn("launch", &mut launch(&all));
    p.output("launch", LAUNCH_TIMEOUT)
}

/// Files iceoryx2 left for `domain` in `/dev/shm` and `/tmp/iceoryx2`.
pub fn leftovers(domain: &str) -> Vec<PathBuf> {
    bus::cleanup::domain_files(&bus::Domain::new(domain).expect("valid domain"))
}

/// Every process's pid and command line, from `/proc`.
fn command_lines() -> Vec<(u32, Vec<String>)> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|entry| {
            let pid = entry.file_name().to_string_lossy().parse::<u32>().ok()?;
            let cmdline = std::fs::read(entry.path().join("cmdline")).ok()?;
            let args = cmdline
                .split(|b| *b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            Some((pid, args))
        })
        .collect()
}

/// Processes whose command line mentions `domain` (a leaked plant, controller or monitor).
pub fn processes_on(domain: &str) -> Vec<String> {
    command_lines()
        .into_iter()
        .filter(|(_, args)| {
            args.iter().any(|a| a == domain)
                && !args
                    .iter()
                    .any(|a| a.ends_with("launch.sh") || a.ends_with("quadloop"))
        })
        .map(|(_, args)| args.join(" "))
        .collect()
}

/// `summary.json` of a run directory.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json exists");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `tuner` with `args`, output captured.
pub fn tuner(args: &[&str]) -> Command {
    let mut c = Command::new(binary("tuner"));
    c.args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

/// Pids of the processes whose command line holds all of `words`.
pub fn pids_with(words: &[&str]) -> Vec<u32> {
    command_lines()
        .into_iter()
        .filter(|(_, args)| words.iter().all(|w| args.iter().any(|a| a == w)))
        .map(|(pid, _)| pid)
        .collect()
}

pub mod chaos;
