//! PSO evaluators as processes: `tuner worker` takes candidate gain vectors over the bus and
//! answers with their fitness.
//!
//! Protocol (`docs/tuning.md`): the tuner publishes a [`JobSample`] (latest value: what a
//! vector means and how it is scored), then, per iteration, one [`CandidateSample`] per particle
//! addressed to one worker; each worker answers with a [`FitnessSample`] carrying the job,
//! iteration and particle. Answers are matched by those ids, so a candidate can be sent again to
//! another worker when its worker dies or stays silent past a timeout: the first answer wins,
//! and every answer for a candidate is the same number because the fitness is deterministic.

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use bus::payload::{CandidateSample, FitnessSample, JobSample};
use bus::{Bus, Depth, Domain, Inbox, Outbox};
use controller::{ControllerKind, Gains};

use crate::TunerError;
use crate::evaluators::StopFlag;
use crate::fitness::{self, Objective, Problem, Target};
use crate::pso::BatchEvaluator;
use crate::scenarios::ScenarioSet;

/// How often an idle worker looks at its stop flag.
const IDLE_NS: u64 = 100_000_000;
/// The largest search vector a candidate carries.
const MAX_DIMS: usize = 16;

/// The job sample describing `problem`, whose scenarios are `scenario_spec` (a
/// [`ScenarioSet::spec`]: built-in names or paths every worker can read, or the seed and count of
/// Monte-Carlo draws, which each worker draws again).
pub fn job_sample(
    job_id: u64,
    problem: &Problem,
    scenario_spec: &str,
) -> Result<JobSample, TunerError> {
    let mut scenario = [0u8; 256];
    let bytes = scenario_spec.as_bytes();
    if bytes.len() > scenario.len() {
        return Err(TunerError::Process(format!(
            "scenario path too long for the bus: {scenario_spec}"
        )));
    }
    scenario[..bytes.len()].copy_from_slice(bytes);
    Ok(JobSample {
        job_id,
        target: problem.objective.target.to_u32(),
        scenario_len: bytes.len() as u32,
        effort_weight: problem.objective.effort_weight,
        base_gains: Gains::Astsmc(problem.base).to_values(),
        scenario,
    })
}

/// The problem a job sample describes.
pub fn problem_of(job: &JobSample) -> Result<Problem, String> {
    let spec = std::str::from_utf8(&job.scenario[..job.scenario_len as usize])
        .map_err(|e| e.to_string())?;
    let scenarios = ScenarioSet::parse(spec).map_err(|e| e.to_string())?;
    let base = Gains::from_values(ControllerKind::Astsmc, &job.base_gains);
    base.check("job").map_err(|e| e.to_string())?;
    let target =
        Target::from_u32(job.target).ok_or_else(|| format!("unknown target {}", job.target))?;
    Ok(Problem {
        scenarios,
        base: fitness::astsmc(&base).expect("ASTSMC gains"),
        objective: Objective {
            target,
            effort_weight: job.effort_weight,
        },
    })
}

/// `tuner worker`: evaluates the candidates addressed to `id` until `stop`.
pub fn worker(domain: &Domain, id: u32, stop: &AtomicBool) -> Result<u64, TunerError> {
    let bus = Bus::open(domain, &format!("worker-{id}"))?;
    let jobs = bus.inbox::<JobSample>(Depth::Latest)?;
    let candidates = bus.inbox::<CandidateSample>(Depth::Every)?;
    let answers = bus.outbox::<FitnessSample>()?;
    let mut job: Option<(u64, Problem)> = None;
    let mut evaluated = 0;
    while !stop.load(Ordering::Relaxed) {
        candidates.wait_readable(rt::now_ns() + IDLE_NS)?;
        while let Some(c) = candidates.take()? {
            if c.worker != id {
                continue;
            }
            if job.as_ref().is_none_or(|(job_id, _)| *job_id != c.job_id) {
                // The job is published before its candidates; take the newest.
                if let Some(sample) = jobs.take_latest()? {
                    job = match problem_of(&sample) {
                        Ok(p) => Some((sample.job_id, p)),
                        Err(e) => {
                            rt::say!("worker-{id}: cannot take job {}: {e}", sample.job_id);
                            None
                        }
                    };
                }
            }
            let Some((job_id, problem)) = job.as_ref().filter(|(j, _)| *j == c.job_id) else {
                continue;
            };
            let dims = (c.dims as usize).min(MAX_DIMS);
            answers.send(&FitnessSample {
                job_id: *job_id,
                batch: c.batch,
                index: c.index,
                worker: id,
                fitness: problem.fitness(&c.values[..dims]),
            })?;
            evaluated += 1;
        }
    }
    Ok(evaluated)
}

struct Worker {
    id: u32,
    child: Option<supervisor::Proc>,
    alive: bool,
    /// A candidate sent to it went unanswered past the timeout, and nothing has come from it
    /// since: a frozen worker (SIGSTOP, a stalled host) whose node is still alive. It gets no
    /// candidates while another worker answers, or each swarm would wait out the timeout again.
    silent: bool,
}

/// A swarm's evaluations spread over worker processes.
pub struct Workers {
    _bus: Bus,
    jobs: Outbox<JobSample>,
    candidates: Outbox<CandidateSample>,
    answers: Inbox<FitnessSample>,
    job: JobSample,
    batch: u64,
    workers: Vec<Worker>,
    timeout_ns: u64,
    /// Workers found on the bus rather than started: their deaths and restarts are read from
    /// iceoryx2's node list.
    attached: Option<Domain>,
    last_scan_ns: u64,
    /// Subscribers of the job when it was last published.
    job_subscribers: usize,
    /// When a worker last joined or came back (attached workers).
    joined_at_ns: u64,
    /// Candidates sent again because their worker died or timed out.
    pub redispatched: u64,
    /// Looked at in every wait.
    stop: StopFlag,
}

/// How often attached workers are looked up on the bus during an iteration.
const SCAN_EVERY_NS: u64 = 100_000_000;
/// How long after a worker joins the job is published again on every scan.
const REJOIN_NS: u64 = 2_000_000_000;
/// How long attached workers that have all left are waited for: workers on another host
/// (`quadloop-bridge`) leave together when the link is cut, and come back with it.
const ALL_GONE_WAIT_NS: u64 = 60_000_000_000;

/// Ids of the `tuner worker` nodes alive on `domain`.
fn worker_ids(domain: &Domain) -> Result<Vec<u32>, TunerError> {
    let mut ids: Vec<u32> = bus::cleanup::alive_node_names(domain)?
        .iter()
        .filter_map(|n| n.strip_prefix("worker-")?.parse().ok())
        .collect();
    ids.sort_unstable();
    ids.dedup();
    Ok(ids)
}

impl Workers {
    /// Starts `count` `tuner worker` processes (`exe` is the tuner binary) on `domain`; every
    /// wait of theirs ends with [`TunerError::Interrupted`] once `stop` is set.
    pub fn spawn(
        exe: &Path,
        domain: &Domain,
        count: usize,
        problem: &Problem,
        scenario_spec: &str,
        timeout: Duration,
        stop: StopFlag,
    ) -> Result<Workers, TunerError> {
        let mut workers = Vec::new();
        for id in 0..count as u32 {
            let mut command = Command::new(exe);
            command
                .args(["worker", "--domain", domain.name(), "--id", &id.to_string()])
                .stdin(Stdio::null());
            let child = supervisor::Proc::spawn(&format!("worker {id}"), &mut command)
                .map_err(|e| TunerError::Process(e.to_string()))?;
            workers.push(Worker {
                id,
                child: Some(child),
                alive: true,
                silent: false,
            });
        }
        Workers::connect(domain, workers, problem, scenario_spec, timeout, stop)
    }

    /// Uses the `tuner worker` processes already running on `domain`.
    pub fn attach(
        domain: &Domain,
        problem: &Problem,
        scenario_spec: &str,
        timeout: Duration,
        stop: StopFlag,
    ) -> Result<Workers, TunerError> {
        let ids = worker_ids(domain)?;
        if ids.is_empty() {
            return Err(TunerError::Process(format!(
                "no `tuner worker` is running on domain `{domain}`"
            )));
        }
        let workers = ids
            .into_iter()
            .map(|id| Worker {
                id,
                child: None,
                alive: true,
                silent: false,
            })
            .collect();
        let mut w = Workers::connect(domain, workers, problem, scenario_spec, timeout, stop)?;
        w.attached = Some(domain.clone());
        Ok(w)
    }

    fn connect(
        domain: &Domain,
        workers: Vec<Worker>,
        problem: &Problem,
        scenario_spec: &str,
        timeout: Duration,
        stop: StopFlag,
    ) -> Result<Workers, TunerError> {
        let bus = Bus::open(domain, "tuner")?;
        let mut w = Workers {
            jobs: bus.outbox::<JobSample>()?,
            candidates: bus.outbox::<CandidateSample>()?,
            answers: bus.inbox::<FitnessSample>(Depth::Every)?,
            _bus: bus,
            job: job_sample(rt::now_ns(), problem, scenario_spec)?,
            batch: 0,
            workers,
            timeout_ns: timeout.as_nanos() as u64,
            attached: None,
            last_scan_ns: 0,
            job_subscribers: 0,
            joined_at_ns: 0,
            redispatched: 0,
            stop,
        };
        w.await_workers()?;
        w.job_subscribers = w.jobs.subscriber_count();
        w.jobs.send(&w.job)?;
        Ok(w)
    }

    /// Waits until every worker subscribes to the candidates (iceoryx2 reports it).
    fn await_workers(&mut self) -> Result<(), TunerError> {
        let deadline = rt::now_ns() + 20_000_000_000;
        loop {
            self.reap();
            let live = self.workers.iter().filter(|w| w.alive).count();
            if live == 0 {
                return Err(TunerError::Process(
                    "every worker exited before the tuning started".into(),
                ));
            }
            if self.candidates.subscriber_count() >= live && self.jobs.subscriber_count() >= live {
                return Ok(());
            }
            self.stop.check()?;
            if rt::now_ns() > deadline {
                return Err(TunerError::Process(format!(
                    "workers not on the bus after 20 s ({live} expected)"
                )));
            }
            // The counts have no event of their own; look again shortly.
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Notices workers that exited (children), or that died and came back (attached ones).
    fn reap(&mut self) {
        for w in &mut self.workers {
            if let Some(child) = &mut w.child
                && !matches!(child.wait(0, None), Ok(supervisor::Waited::Deadline))
            {
                w.alive = false;
            }
        }
        let now = rt::now_ns();
        if let Some(domain) = &self.attached
            && now > self.last_scan_ns + SCAN_EVERY_NS
        {
            self.last_scan_ns = now;
            if let Ok(ids) = worker_ids(domain) {
                for w in &mut self.workers {
                    let alive = ids.contains(&w.id);
                    if alive && !w.alive {
                        self.joined_at_ns = now;
                        // Back under its id: a new process, silent or not as it will answer.
                        w.silent = false;
                    }
                    w.alive = alive;
                }
                for id in ids {
                    if !self.workers.iter().any(|w| w.id == id) {
                        self.workers.push(Worker {
                            id,
                            child: None,
                            alive: true,
                            silent: false,
                        });
                        self.joined_at_ns = now;
                    }
                }
            }
            // A late subscriber (a worker that joined or came back) only gets the job when it
            // is published again. Its node shows up before its subscription, and the count
            // need not rise (its dead predecessor's subscription may go at the same moment),
            // so the job goes out again on every scan for a while after a join.
            let subscribers = self.jobs.subscriber_count();
            if subscribers > self.job_subscribers || now < self.joined_at_ns + REJOIN_NS {
                let _ = self.jobs.send(&self.job);
            }
            self.job_subscribers = subscribers;
        }
    }

    pub fn live(&self) -> usize {
        self.workers.iter().filter(|w| w.alive).count()
    }

    /// Returns once a worker is live. Workers started here do not come back; attached ones may
    /// (a link to their host restored), so they are waited for, up to [`ALL_GONE_WAIT_NS`].
    fn await_live_worker(&mut self) -> Result<(), TunerError> {
        let deadline = rt::now_ns() + ALL_GONE_WAIT_NS;
        while self.live() == 0 {
            self.stop.check()?;
            if self.attached.is_none() {
                return Err(TunerError::Process("every worker died".into()));
            }
            if rt::now_ns() > deadline {
                return Err(TunerError::Process(format!(
                    "every worker left and none came back within {} s",
                    ALL_GONE_WAIT_NS / 1_000_000_000
                )));
            }
            std::thread::sleep(Duration::from_millis(20));
            self.reap();
        }
        Ok(())
    }

    fn send(&self, worker: u32, index: usize, x: &[f64]) -> Result<(), TunerError> {
        let mut values = [0.0; MAX_DIMS];
        values[..x.len()].copy_from_slice(x);
        self.candidates.send(&CandidateSample {
            job_id: self.job.job_id,
            batch: self.batch,
            index: index as u32,
            worker,
            dims: x.len() as u32,
            reserved: 0,
            values,
        })?;
        Ok(())
    }
}

impl BatchEvaluator for Workers {
    type Error = TunerError;

    fn evaluate(&mut self, positions: &[Vec<f64>]) -> Result<Vec<f64>, TunerError> {
        if positions.iter().any(|p| p.len() > MAX_DIMS) {
            return Err(TunerError::Process(format!(
                "at most {MAX_DIMS} dimensions go over the bus"
            )));
        }
        self.batch += 1;
        let mut results: Vec<Option<f64>> = vec![None; positions.len()];
        // (worker slot, sent at) per particle.
        let mut sent: Vec<(usize, u64)> = Vec::with_capacity(positions.len());
        let mut next = 0;
        // The next live worker in turn, one that answers if any does.
        let mut pick = |workers: &[Worker]| -> Option<usize> {
            let turn = |usable: &dyn Fn(&Worker) -> bool| {
                (0..workers.len())
                    .map(|k| (next + k) % workers.len())
                    .find(|&s| usable(&workers[s]))
            };
            turn(&|w| w.alive && !w.silent)
                .or_else(|| turn(&|w| w.alive))
                .inspect(|&s| next = s + 1)
        };
        for (i, x) in positions.iter().enumerate() {
            self.await_live_worker()?;
            let slot =
                pick(&self.workers).ok_or_else(|| TunerError::Process("no live worker".into()))?;
            self.send(self.workers[slot].id, i, x)?;
            sent.push((slot, rt::now_ns()));
        }
        while results.iter().any(Option::is_none) {
            while let Some(a) = self.answers.take()? {
                if let Some(w) = self.workers.iter_mut().find(|w| w.id == a.worker) {
                    w.silent = false;
                }
                if a.job_id == self.job.job_id
                    && a.batch == self.batch
                    && (a.index as usize) < results.len()
                {
                    results[a.index as usize].get_or_insert(a.fitness);
                }
            }
            self.reap();
            let mut now = rt::now_ns();
            for (i, x) in positions.iter().enumerate() {
                let (slot, at) = sent[i];
                if results[i].is_none() && (!self.workers[slot].alive || now > at + self.timeout_ns)
                {
                    self.workers[slot].silent |= self.workers[slot].alive;
                    if self.live() == 0 {
                        self.await_live_worker()?;
                        now = rt::now_ns();
                    }
                    let Some(to) = pick(&self.workers) else {
                        return Err(TunerError::Process("every worker died".into()));
                    };
                    self.send(self.workers[to].id, i, x)?;
                    sent[i] = (to, now);
                    self.redispatched += 1;
                }
            }
            if results.iter().any(Option::is_none) {
                self.stop.check()?;
                let earliest = sent
                    .iter()
                    .map(|(_, at)| at + self.timeout_ns)
                    .min()
                    .unwrap_or(now);
                self.answers.wait_readable(earliest.min(now + 20_000_000))?;
            }
        }
        Ok(results
            .into_iter()
            .map(|r| r.expect("all answered"))
            .collect())
    }
}

impl Drop for Workers {
    fn drop(&mut self) {
        // SIGTERM lets each worker leave the bus cleanly; it exits within its idle check.
        let mut children: Vec<supervisor::Proc> = self
            .workers
            .iter_mut()
            .filter_map(|w| w.child.take())
            .collect();
        let _ = supervisor::terminate_all(&mut children);
    }
}
