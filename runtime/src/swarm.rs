//! The multi-process runtime: create the swarm's services, start (or wait for) the
//! agents, drive the lockstep clock, supervise, and leave nothing behind.
//!
//! **Lockstep.** At step k the coordinator holds all N states of step k. It writes
//! `Tick { step: k, RUN }` and wakes the sleeping group leaders, who wake their
//! sleeping followers (`agent::wake`); each agent reads its neighbours' step-k
//! states (slot k mod 2, step number checked) and writes x(k+1) into slot
//! (k+1) mod 2; the coordinator issues k+1 only once every state entry holds
//! step k+1. The barrier counts *states*, not processes: whoever writes agent i's
//! entry (the agent, or later a bridge for a remote host) satisfies it.
//!
//! **Waiting.** The coordinator yields for at most `spin_us` (the states of a
//! running swarm usually arrive within that), then sleeps in naps of 1/8 of the time
//! already waited (20 µs to 5 ms), so a step's end is seen at most ~12 % late, a
//! step costs O(log) wake-ups and no per-agent notification, and a stalled swarm
//! costs next to nothing. With `spin_us = 0` nothing spins. A paced swarm's first
//! nap is 7/8 of the shortest of the last steps ([`StepClock`]), so a step costs
//! the coordinator about two wake-ups instead of one per nap from 20 µs up; not
//! a free-running one, whose throughput that first, long nap cost (docs/speed.md). Every 100 ms of waiting refreshes the heartbeat and checks
//! the agents' health.
//!
//! **Cleanup.** Stop the agents (STOP tick), reap the children (kill after a grace
//! period), remove dead nodes' resources, drop every service, then remove the
//! swarm's root directory and its prefixed shared-memory files.

use crate::children::{
    ATTACKER_DEADLINE, STOP_GRACE, cpu_seconds, kill_group, reap_by, spawn_agent,
};
use crate::error::{RunError, abbreviate};
use crate::host::{Host, agent_plan};
use crate::observers::{Next, Observers};
use crate::pace::{StepClock, default_spin_us, next_nap, placement};
use crate::plan::Plan;
use crate::relay::Relay;
use agent::protocol::{self, Command, Tick};
use law::State;
use rundir::summary::AppliedAttack;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// How a run is driven.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Wait for agents started by someone else instead of spawning them.
    pub join: bool,
    /// Pace the clock to this many steps per second.
    pub rate_hz: Option<f64>,
    /// Spin budget of every wait, µs (0: purely blocking; None: [`default_spin_us`]
    /// for the swarm's size, and whether it spans hosts).
    pub spin_us: Option<u64>,
    /// Agents pin themselves to CPUs ([`placement`]); false: the scheduler places
    /// them.
    pub pin: bool,
    /// The agent binary (spawn mode).
    pub agent_bin: PathBuf,
    /// The attacker binary (scenarios with attacks).
    pub attacker_bin: PathBuf,
    /// How long to wait for all agents to join.
    pub join_timeout: Duration,
    /// How long a step may take before the silent agents are named.
    pub step_timeout: Duration,
    /// Pause between "all joined" and step 0.
    pub hold: Duration,
    /// Keep per-step latencies (benchmarks).
    pub keep_latencies: bool,
    /// The swarm spans several hosts: this host runs its share of the agents
    /// and a bridge to the others.
    pub hosts: Option<Hosts>,
}

/// A swarm across several hosts, as the coordinator's host runs it.
#[derive(Debug, Clone)]
pub struct Hosts {
    /// The hosts file's layout.
    pub layout: rundir::hosts::Layout,
    /// The hosts file (the bridge reads it too).
    pub file: PathBuf,
    /// The scenario file (its text is in the layout hash).
    pub scenario: PathBuf,
    /// The bridge binary.
    pub bridge_bin: PathBuf,
    /// Where the bridge writes what it did (`bridge --stats`), if anywhere.
    pub stats: Option<PathBuf>,
}

impl Hosts {
    /// Whether agent `i` runs on the coordinator's host.
    pub fn is_local(&self, i: usize) -> bool {
        self.layout.host_of(i) == Some(self.layout.coordinator)
    }

    /// `ids` (ascending) as an error names them, each group with its host.
    pub fn name(&self, ids: &[usize]) -> String {
        let mut parts = Vec::new();
        for (h, host) in self.layout.hosts.iter().enumerate() {
            let on: Vec<usize> = ids
                .iter()
                .copied()
                .filter(|&i| self.layout.host_of(i) == Some(h))
                .collect();
            if !on.is_empty() {
                parts.push(format!("{} (host {:?})", abbreviate(&on), host.name));
            }
        }
        parts.join(", ")
    }
}

/// The bridge process the coordinator runs on its host, and what it said last.
struct BridgeChild {
    child: Child,
    said: std::sync::Arc<std::sync::Mutex<String>>,
}

const HEALTH_PERIOD: Duration = Duration::from_millis(protocol::HEARTBEAT_PERIOD_MS);
/// How often the agents' liveness is checked (a `waitpid` per spawned agent, or a
/// listing of the swarm's nodes in join mode): often enough to name a dead agent
/// well within the 5 s a user waits, rarely enough that a paced swarm's
/// coordinator does not pay N system calls at every step.
pub const SCAN_PERIOD: Duration = Duration::from_millis(500);

/// Measurements of a run.
#[derive(Debug, Clone, Default)]
pub struct RunStats {
    /// From the first agent start (or service creation, in join mode) to all joined.
    pub join_time: Duration,
    /// Steps completed.
    pub steps: u64,
    /// Wall time of the stepping loop.
    pub loop_time: Duration,
    /// Per-step latency, tick to last state (with `keep_latencies`).
    pub latencies_ns: Vec<u64>,
    /// CPU seconds of the coordinator during the loop.
    pub coordinator_cpu: f64,
    /// CPU seconds of all spawned agents during the loop (spawn mode only).
    pub agents_cpu: Option<f64>,
}

/// One running swarm, owned by the coordinator.
pub struct Swarm<'a> {
    plan: &'a Plan,
    opts: RunOptions,
    /// The boards on this host.
    host: Host,
    /// The bridge to the other hosts, when the swarm spans several.
    bridge: Option<BridgeChild>,
    children: Vec<Option<Child>>,
    signal: &'a AtomicUsize,
    heartbeat: u64,
    /// When the tick (and so the heartbeat) was last written.
    last_beat: Instant,
    /// Seconds this process itself did not run (past the agents' patience),
    /// noticed when it next wrote the tick.
    stalled: Option<f64>,
    current: Tick,
    last_scan: Instant,
    xs: Vec<State>,
    steps: StepClock,
    relay: Relay,
    /// Orders delivered and not yet handed to the recorder.
    received: Vec<AppliedAttack>,
}

impl<'a> Swarm<'a> {
    /// Cleans stale resources of the same swarm, creates every service (sized from N
    /// and d) and publishes the plan. Nothing is spawned yet.
    pub fn create(
        plan: &'a Plan,
        opts: RunOptions,
        signal: &'a AtomicUsize,
    ) -> Result<Swarm<'a>, RunError> {
        let mut opts = opts;
        // Spinning pays only when the next event follows within the budget; a paced
        // clock's period is far longer, so a paced swarm never spins.
        if opts.rate_hz.is_some() {
            opts.spin_us = Some(0);
        }
        let spin_us = *opts
            .spin_us
            .get_or_insert_with(|| default_spin_us(plan.n(), opts.hosts.is_some()));
        let pin = placement(opts.pin, opts.rate_hz, plan.n());
        if pin == protocol::PIN_PACKED {
            // The coordinator wakes the leaders: on their CPU, locally.
            if let Some(cpu) = agent::process::pin_self(pin, 0) {
                tracing::debug!(cpu, "paced swarm packed onto one CPU");
            }
        }
        let plans: Vec<protocol::AgentPlan> = (0..plan.n())
            .map(|i| agent_plan(plan, i, spin_us, pin))
            .collect();
        let local: Vec<bool> = (0..plan.n())
            .map(|i| opts.hosts.as_ref().is_none_or(|h| h.is_local(i)))
            .collect();
        let host = Host::create(&plan.name, &plans, &local, protocol::COORDINATOR_NODE)?;
        let mut relay = Relay::default();
        if let Some(h) = &opts.hosts {
            relay.across(h.layout.clone());
        }
        Ok(Swarm {
            plan,
            opts,
            host,
            bridge: None,
            children: (0..plan.n()).map(|_| None).collect(),
            signal,
            heartbeat: 0,
            last_beat: Instant::now(),
            stalled: None,
            current: Tick::INITIAL,
            last_scan: Instant::now(),
            steps: StepClock::default(),
            xs: vec![[0.0; protocol::MAX_DIM]; plan.n()],
            relay,
            received: Vec::new(),
        })
    }

    fn publish_tick(&mut self, tick: Tick) {
        // Whatever path writes the tick after a stall (a paced step due at once,
        // the next RUN), the stall is kept for `health` to report: the fresh
        // heartbeat must not hide it.
        let silent = self.last_beat.elapsed();
        if silent >= Duration::from_millis(protocol::COORDINATOR_SILENCE_MS) {
            self.stalled.get_or_insert(silent.as_secs_f64());
        }
        self.heartbeat += 1;
        self.last_beat = Instant::now();
        self.current = Tick {
            heartbeat: self.heartbeat,
            orders: self.relay.delivered(),
            gain_epoch: self.current.gain_epoch,
            gain: self.current.gain,
            grounded: self.current.grounded,
            relay: self.current.relay,
            ..tick
        };
        self.host.publish(self.current);
    }

    /// Takes the orders attackers appended, as many as the agents have room for,
    /// and delivers each stamped with the step its targets apply it at (`next`:
    /// the first step not yet issued). The next tick written counts them.
    fn relay_orders(&mut self, next: u64) {
        if !self.host.is_open() {
            return;
        }
        let waiting = self
            .host
            .attack()
            .count()
            .saturating_sub(self.relay.delivered());
        for _ in 0..waiting.min(self.relay.room()) {
            // This host's port is the relay's one source: its sequence and the
            // delivery sequence are one.
            let port = self.relay.delivered();
            let wire = self.host.attack().order(port);
            let (delivered, record) = self.relay.admit(&wire, next, self.plan);
            self.host.deliver(delivered);
            self.host
                .receipt(protocol::OrderReceipt::of(port, &delivered));
            match &record.refused {
                Some(why) => {
                    tracing::warn!(sequence = record.sequence, why, "attack order refused")
                }
                None => tracing::info!(
                    sequence = record.sequence,
                    nodes = ?record.attack.nodes,
                    at = record.attack.at,
                    applied = record.applied,
                    "attack order relayed"
                ),
            }
            self.received.push(record);
        }
    }

    /// Hands the relayed orders to the recorder.
    fn record_orders(&mut self, obs: &mut Observers<'_>) -> std::io::Result<()> {
        for a in self.received.drain(..) {
            obs.attack(a)?;
        }
        Ok(())
    }

    /// Wakes the group leaders that sleep for the tick just written (all of them
    /// for STOP); they wake their followers.
    fn fire_go(&mut self) {
        self.host.wake(self.current);
    }

    /// Spawns the N agent processes (spawn mode).
    pub fn spawn_agents(&mut self) -> Result<(), RunError> {
        let join_timeout = self.opts.join_timeout;
        let mut beat = Instant::now();
        for id in 0..self.plan.n() {
            if self.opts.hosts.as_ref().is_some_and(|h| !h.is_local(id)) {
                continue;
            }
            // Spawning N processes takes seconds at large N: the first agents
            // must keep hearing the coordinator meanwhile.
            if beat.elapsed() >= HEALTH_PERIOD {
                beat = Instant::now();
                let t = self.current;
                self.publish_tick(t);
            }
            let child = spawn_agent(&self.opts.agent_bin, &self.plan.name, id, join_timeout)
                .map_err(|err| RunError::Spawn {
                    id,
                    bin: self.opts.agent_bin.display().to_string(),
                    err,
                })?;
            self.children[id] = Some(child);
        }
        Ok(())
    }

    /// Starts the bridge to the other hosts (a swarm across several): it
    /// answers their hellos with the plan on this host's board, and fills
    /// the state entries of the agents that run there.
    fn spawn_bridge(&mut self) -> Result<(), RunError> {
        let Some(h) = &self.opts.hosts else {
            return Ok(());
        };
        let me = &h.layout.hosts[h.layout.coordinator].name;
        let mut child = std::process::Command::new(&h.bridge_bin)
            .arg(&h.scenario)
            .arg("--hosts")
            .arg(&h.file)
            .args(["--host", me, "--swarm", &self.plan.name])
            .args(
                h.stats
                    .iter()
                    .flat_map(|f| [std::ffi::OsStr::new("--stats"), f.as_os_str()]),
            )
            // Paced, the hub sleeps through most of each period.
            .args(self.opts.rate_hz.map(|_| "--paced"))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .process_group(0)
            .spawn()
            .map_err(|err| RunError::Setup {
                what: format!("starting the bridge {}", h.bridge_bin.display()),
                detail: err.to_string(),
            })?;
        // Its stderr goes on to ours; its last line names what went wrong.
        let said = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
        if let Some(err) = child.stderr.take() {
            let said = std::sync::Arc::clone(&said);
            std::thread::spawn(move || {
                use std::io::BufRead;
                for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                    eprintln!("{line}");
                    if let Ok(mut s) = said.lock() {
                        *s = line;
                    }
                }
            });
        }
        self.bridge = Some(BridgeChild { child, said });
        Ok(())
    }

    /// Whether the bridge exited: the run cannot go on without the other hosts.
    fn check_bridge(&mut self, step: u64) -> Result<(), RunError> {
        let Some(b) = &mut self.bridge else {
            return Ok(());
        };
        let Ok(Some(status)) = b.child.try_wait() else {
            return Ok(());
        };
        // Its stderr may hold its last line a moment longer than it lives.
        std::thread::sleep(Duration::from_millis(20));
        let said = b.said.lock().map(|s| s.clone()).unwrap_or_default();
        self.bridge = None;
        Err(RunError::Bridge {
            step,
            status: status.to_string(),
            said,
        })
    }

    fn check_signal(&self, step: u64) -> Result<(), RunError> {
        match self.signal.load(Ordering::Relaxed) {
            0 => Ok(()),
            s => Err(RunError::Interrupted {
                signal: s as i32,
                step,
            }),
        }
    }

    /// Heartbeat, signals, and (every [`SCAN_PERIOD`]) whether any agent died.
    fn health(&mut self, step: u64) -> Result<(), RunError> {
        // Nothing here goes a heartbeat period without publishing the tick; a
        // gap past the agents' patience means this process itself did not run
        // (stopped, or starved): its agents gave up on it, through no fault of
        // theirs.
        let silent = self.last_beat.elapsed();
        if let Some(seconds) = self.stalled.or_else(|| {
            (silent >= Duration::from_millis(protocol::COORDINATOR_SILENCE_MS))
                .then_some(silent.as_secs_f64())
        }) {
            return Err(RunError::CoordinatorStalled { step, seconds });
        }
        if self.current.command == Command::WAIT {
            // Before step 0 no agent is computing: orders go out as they come.
            self.relay_orders(0);
        }
        let t = self.current;
        self.publish_tick(t);
        self.check_signal(step)?;
        self.check_bridge(step)?;
        if self.last_scan.elapsed() < SCAN_PERIOD {
            return Ok(());
        }
        self.last_scan = Instant::now();
        for (id, c) in self.children.iter_mut().enumerate() {
            if let Some(child) = c
                && let Ok(Some(status)) = child.try_wait()
            {
                *c = None;
                return Err(RunError::AgentDied {
                    id,
                    step,
                    status: status.to_string(),
                });
            }
        }
        if self.opts.join
            && let Some(id) = self.host.dead_agent()
        {
            return Err(RunError::AgentDied {
                id,
                step,
                status: "its node is dead".into(),
            });
        }
        Ok(())
    }

    /// Waits until every state entry holds step `target`; fills `self.xs`.
    fn collect(&mut self, target: u64, timeout: Duration, joining: bool) -> Result<(), RunError> {
        let spin = Duration::from_micros(self.opts.spin_us.unwrap_or(0));
        let first_nap = if self.opts.rate_hz.is_some() && !joining {
            self.steps.first_nap()
        } else {
            Duration::ZERO
        };
        // A stack of ids still due, checked from the top until the first one that
        // is not ready: each wake-up costs O(1) reads plus one per newly arrived
        // state, instead of a rescan of every pending entry.
        let mut pending: Vec<usize> = (0..self.plan.n()).rev().collect();
        let t0 = Instant::now();
        let mut last_health = t0;
        loop {
            while let Some(&i) = pending.last() {
                let sample = self.host.sample(i, target);
                if sample.step != target {
                    break;
                }
                self.xs[i] = sample.x;
                pending.pop();
            }
            if pending.is_empty() {
                if !joining {
                    self.steps.push(t0.elapsed());
                }
                return Ok(());
            }
            let waited = t0.elapsed();
            if waited < spin {
                // Yield, not a bare spin: N processes share 2 cores, and the one
                // a spinner waits for must get to run.
                std::thread::yield_now();
                continue;
            }
            // Back off in naps proportional to the time already waited: the step's
            // end is seen at most ~1/8 of its duration late, a step takes O(log)
            // wake-ups, and a stalled swarm costs almost nothing while it is named.
            std::thread::sleep(next_nap(waited, first_nap));
            self.check_signal(target.saturating_sub(1))?;
            if last_health.elapsed() >= HEALTH_PERIOD {
                last_health = Instant::now();
                self.health(target.saturating_sub(1))?;
            }
            if t0.elapsed() >= timeout {
                let waited = t0.elapsed().as_secs_f64();
                // Exactly the entries that lack the step (the stack stops at the
                // first one that does; those above it may have delivered).
                let lacking: Vec<usize> = (0..self.plan.n())
                    .filter(|&i| self.host.sample(i, target).step != target)
                    .collect();
                let named = match &self.opts.hosts {
                    Some(h) => h.name(&lacking),
                    None => abbreviate(&lacking),
                };
                return Err(if joining {
                    RunError::JoinTimeout {
                        missing: named,
                        waited,
                    }
                } else {
                    RunError::StepTimeout {
                        ids: named,
                        step: target,
                        waited,
                    }
                });
            }
        }
    }

    /// Hands each scenario attack to an attacker process, in order, before step 0:
    /// the orders travel through the fault-injection port like any attacker's, and
    /// are relayed before step 0 with the steps they name, so the run stays
    /// reproducible. Each attacker has [`ATTACKER_DEADLINE`]; its stderr is read
    /// on another thread, so a descendant that keeps the pipe open cannot hold
    /// the coordinator, and its process group is killed once it is over time or
    /// has left such a descendant.
    fn launch_attacks(&mut self) -> Result<(), RunError> {
        for (index, raw) in self.plan.attacks.iter().enumerate() {
            let mut child = std::process::Command::new(&self.opts.attacker_bin)
                .args(["--swarm", &self.plan.name])
                .args(raw.cli_args())
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .process_group(0)
                .spawn()
                .map_err(|err| RunError::Attacker {
                    index,
                    status: "not started".into(),
                    stderr: format!("{}: {err}", self.opts.attacker_bin.display()),
                })?;
            let pid = child.id();
            self.relay.scenario_attacker(pid, index);
            let stderr = child.stderr.take().map(|mut e| {
                std::thread::spawn(move || {
                    use std::io::Read;
                    let mut text = String::new();
                    let _ = e.read_to_string(&mut text);
                    text
                })
            });
            let deadline = Instant::now() + ATTACKER_DEADLINE;
            let status = loop {
                if let Some(st) = child.try_wait()? {
                    break Some(st);
                }
                if Instant::now() >= deadline {
                    kill_group(pid);
                    let _ = child.kill();
                    let _ = child.wait();
                    break None;
                }
                // Keep the heartbeat going (and relay its order) while it works.
                self.health(0)?;
                std::thread::sleep(Duration::from_millis(5));
            };
            // What it said, if its pipe closes soon: a descendant may hold it.
            let said = stderr.and_then(|reader| {
                let until = Instant::now() + Duration::from_millis(500);
                while !reader.is_finished() && Instant::now() < until {
                    std::thread::sleep(Duration::from_millis(5));
                }
                if reader.is_finished() {
                    reader.join().ok()
                } else {
                    kill_group(pid);
                    None
                }
            });
            let said = said.unwrap_or_default().trim().to_string();
            match status {
                Some(st) if st.success() => {
                    // Exit 0 means its receipt came: the relay has the order.
                    self.relay_orders(0);
                    let arrived = self
                        .received
                        .iter()
                        .any(|a| a.source == rundir::summary::OrderSource::Scenario { index });
                    if !arrived {
                        return Err(RunError::Attacker {
                            index,
                            status: st.to_string(),
                            stderr: format!(
                                "it exited successfully, but its order did not arrive on the attack port{}",
                                if said.is_empty() {
                                    String::new()
                                } else {
                                    format!(": {said}")
                                }
                            ),
                        });
                    }
                }
                Some(st) => {
                    return Err(RunError::Attacker {
                        index,
                        status: st.to_string(),
                        stderr: said,
                    });
                }
                None => {
                    return Err(RunError::Attacker {
                        index,
                        status: format!("killed after {} s", ATTACKER_DEADLINE.as_secs_f64()),
                        stderr: said,
                    });
                }
            }
            tracing::info!(index, nodes = ?raw.nodes, at = raw.at, "scenario attack injected");
        }
        Ok(())
    }

    /// Pushes the states of step `k` to the observers, and takes the
    /// defender's control into the next tick. The defender's analysis
    /// (spectra, a countermeasure: possibly seconds at large N) runs on another
    /// thread while this one keeps the heartbeat and supervision going, so the
    /// agents, which give up on a coordinator silent for
    /// [`protocol::COORDINATOR_SILENCE_MS`], wait for it; the clock does not move
    /// meanwhile, so the decision applies at the same step as in the reference.
    fn observe(&mut self, obs: &mut Observers<'_>, k: u64) -> Result<(), RunError> {
        self.record_orders(obs)?;
        let xs = std::mem::take(&mut self.xs);
        let next = obs.step(k, &xs);
        self.xs = xs;
        if next? == Next::Analyse {
            let t = Instant::now();
            let failure = self.analyse_alive(obs, k)?;
            tracing::info!(
                step = k,
                ms = t.elapsed().as_millis() as u64,
                "defender's analysis"
            );
            // A failure seen while the analysis ran is reported after its
            // events are recorded: the decision it made is in the summary too.
            if let Some(e) = failure {
                return Err(e);
            }
        }
        self.current = self.current.with_control(&obs.control());
        Ok(())
    }

    /// Runs the defender's analysis on another thread until it is done, keeping
    /// the heartbeat and supervision going on this one. Returns the first
    /// failure supervision saw meanwhile (a signal, a dead agent): the analysis
    /// cannot be cut short, and the heartbeat goes on after such a failure too,
    /// so that the agents are stopped in order, not by silence.
    fn analyse_alive(
        &mut self,
        obs: &mut Observers<'_>,
        step: u64,
    ) -> Result<Option<RunError>, RunError> {
        std::thread::scope(|s| {
            let worker = s.spawn(|| obs.analyse());
            let mut nap = Duration::from_micros(20);
            let mut failure = None;
            while !worker.is_finished() {
                std::thread::sleep(nap);
                nap = (nap * 2).min(HEALTH_PERIOD / 2);
                if failure.is_none() {
                    failure = self.health(step).err();
                } else {
                    let t = self.current;
                    self.publish_tick(t);
                }
            }
            worker.join().map_err(|_| RunError::Analysis { step })??;
            Ok(failure)
        })
    }

    /// Sleeps until `until`, keeping the heartbeat and supervision going.
    fn idle_until(&mut self, until: Instant, step: u64) -> Result<(), RunError> {
        loop {
            let now = Instant::now();
            if now >= until {
                return Ok(());
            }
            std::thread::sleep((until - now).min(HEALTH_PERIOD));
            self.health(step)?;
        }
    }

    /// Joins, runs every step, records. Returns the run's measurements; on error the
    /// recording so far is flushed by the caller.
    pub fn run(&mut self, obs: &mut Observers<'_>) -> Result<RunStats, RunError> {
        obs.begin()?;
        let r = self.run_steps(obs);
        // Whatever ended the run, every order the agents received is recorded.
        let recorded = self.record_orders(obs);
        let stats = r?;
        recorded?;
        Ok(stats)
    }

    fn run_steps(&mut self, obs: &mut Observers<'_>) -> Result<RunStats, RunError> {
        let mut stats = RunStats::default();
        let t_join = Instant::now();
        if !self.opts.join {
            self.spawn_agents()?;
        }
        self.spawn_bridge()?;
        self.publish_tick(Tick::INITIAL);
        self.collect(0, self.opts.join_timeout, true)?;
        stats.join_time = t_join.elapsed();
        tracing::info!(
            agents = self.plan.n(),
            join_ms = stats.join_time.as_millis() as u64,
            "all agents joined"
        );
        self.observe(obs, 0)?;
        if !self.opts.hold.is_zero() {
            self.idle_until(Instant::now() + self.opts.hold, 0)?;
        }
        self.launch_attacks()?;

        let agent_pids: Vec<u32> = self.children.iter().flatten().map(Child::id).collect();
        let cpu0_self = cpu_seconds(std::process::id());
        let cpu0_agents: Option<f64> = (!self.opts.join)
            .then(|| {
                agent_pids
                    .iter()
                    .map(|&p| cpu_seconds(p))
                    .sum::<Option<f64>>()
            })
            .flatten();
        let period = self.opts.rate_hz.map(|r| Duration::from_secs_f64(1.0 / r));
        let t_loop = Instant::now();
        for k in 0..self.plan.steps {
            self.check_signal(k)?;
            if let Some(p) = period {
                self.idle_until(t_loop + p.mul_f64(k as f64), k)?;
            }
            let t_step = Instant::now();
            self.relay_orders(k);
            self.publish_tick(Tick {
                step: k,
                command: Command::RUN,
                ..Tick::INITIAL
            });
            self.fire_go();
            self.collect(k + 1, self.opts.step_timeout, false)?;
            // Every agent computed step k: each read the orders its tick counted.
            self.relay.read_up_to(self.current.orders);
            if self.opts.keep_latencies {
                stats.latencies_ns.push(t_step.elapsed().as_nanos() as u64);
            }
            // A countermeasure decided on the states of k + 1 goes out with the
            // next tick: every agent applies it when computing x(k + 2).
            self.observe(obs, k + 1)?;
            stats.steps = k + 1;
        }
        stats.loop_time = t_loop.elapsed();
        tracing::info!(
            steps = stats.steps,
            seconds = stats.loop_time.as_secs_f64(),
            "all steps done"
        );
        if let (Some(a), Some(b)) = (cpu0_self, cpu_seconds(std::process::id())) {
            stats.coordinator_cpu = b - a;
        }
        if let Some(a0) = cpu0_agents {
            stats.agents_cpu = agent_pids
                .iter()
                .map(|&p| cpu_seconds(p))
                .sum::<Option<f64>>()
                .map(|a1| a1 - a0);
        }
        Ok(stats)
    }

    /// Stops the agents, reaps and cleans up. Always called, also after errors.
    /// `completed`: whether every step was run (STOP), or not (ABORT: agents
    /// started by hand then exit non-zero).
    pub fn shutdown(mut self, completed: bool) {
        if self.host.is_open() {
            self.publish_tick(Tick {
                step: self.current.step,
                command: if completed {
                    Command::STOP
                } else {
                    Command::ABORT
                },
                ..Tick::INITIAL
            });
            self.fire_go();
        }
        let deadline = Instant::now() + STOP_GRACE;
        if let Some(mut b) = self.bridge.take() {
            // It forwards the last tick to the other hosts, then exits.
            reap_by(&mut b.child, deadline);
        }
        for c in self.children.iter_mut() {
            if let Some(child) = c {
                reap_by(child, deadline);
            }
            *c = None;
        }
        // External agents exit on STOP, attached attackers when they see it:
        // give their nodes the same grace period.
        while Instant::now() < deadline && self.host.alive_nodes() != (0, 0) {
            std::thread::sleep(Duration::from_millis(20));
        }
        self.host.release();
        let (agents, others) = self.host.alive_nodes();
        if agents > 0 {
            tracing::warn!(
                agents,
                "agents still attached after the grace period: the swarm's files stay \
                 for them (the next run of this swarm removes them)"
            );
        } else {
            if others > 0 {
                // An attacker still attached holds its mappings; the files go.
                tracing::warn!(
                    processes = others,
                    "processes other than agents were still attached (attackers?); removing the swarm anyway"
                );
            }
            self.host.remove_files();
        }
    }
}
