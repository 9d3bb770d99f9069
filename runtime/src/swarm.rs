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
//! a free-running one, whose throughput that first, long nap cost (the README's
//! Speed section). Every 100 ms of waiting refreshes the heartbeat and checks
//! the agents' health.
//!
//! **Cleanup.** Stop the agents (STOP tick), reap the children (kill after a grace
//! period), remove dead nodes' resources, drop every service, then remove the
//! swarm's root directory and its prefixed shared-memory files.

use crate::defence::Defender;
use crate::host::Host;
use crate::plan::Plan;
use crate::record::{Recorder, observe_step};
use crate::relay::Relay;
use agent::protocol::{self, Command, IpcError, Tick};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use law::State;
use rundir::summary::{AppliedAttack, Event};
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};
use thiserror::Error;

use agent::protocol::Ipc;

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

/// What one agent-step of a paced swarm costs at most, all processes counted, for
/// [`placement`]'s purposes: a margin over what `scripts/bench-idle.sh` measured
/// at `--rate 50` on a 2-core virtual machine (nearly all of it waking a process
/// that slept).
pub const PACKED_AGENT_STEP: Duration = Duration::from_micros(50);

/// Where the agents of a swarm of `n` run ([`protocol::pin_cpu`]): unpinned when
/// `pin` is off; all on one CPU with the coordinator when the clock is paced and
/// the steps, at [`PACKED_AGENT_STEP`] per agent, fill at most half the period
/// (the swarm then idles in bursts, and a burst is cheapest on one warm CPU); by
/// wake group otherwise.
pub fn placement(pin: bool, rate_hz: Option<f64>, n: usize) -> u64 {
    let packed = rate_hz.is_some_and(|r| PACKED_AGENT_STEP.as_secs_f64() * n as f64 <= 0.5 / r);
    match (pin, packed) {
        (false, _) => protocol::PIN_NONE,
        (true, true) => protocol::PIN_PACKED,
        (true, false) => protocol::PIN_BY_GROUP,
    }
}

/// Spin budget per agent (µs) of the default: about one running step's CPU per
/// agent, so a wait of one step's length catches the next state without the
/// wake-up a block costs (chosen with `coordinator bench` against fixed
/// budgets; the README's Speed section).
pub const SPIN_US_PER_AGENT: u64 = 5;
/// Bounds of the default spin budget (µs).
pub const SPIN_US_RANGE: (u64, u64) = (200, 1_000);
/// What a step across hosts adds to every wait (µs): a network round trip and
/// the far host's turn (`scripts/bench-hosts.sh` measures the hub waiting
/// 300–400 µs for host b at N = 20 to 100, against a 30–180 µs step on one host).
pub const SPIN_US_ACROSS_HOSTS: u64 = 400;

/// The default spin budget of a swarm of `n` agents (µs): about one step's time,
/// within [`SPIN_US_RANGE`]; across hosts (`across`) the step is longer by
/// [`SPIN_US_ACROSS_HOSTS`], and a budget of one host's step would block, and
/// pay a wake-up, at nearly every step. Spinning yields the core at every turn,
/// and a swarm that waits longer blocks.
pub fn default_spin_us(n: usize, across: bool) -> u64 {
    let hosts = if across { SPIN_US_ACROSS_HOSTS } else { 0 };
    (SPIN_US_PER_AGENT * n as u64 + hosts).clamp(SPIN_US_RANGE.0, SPIN_US_RANGE.1)
}
/// Grace period for agents to exit after STOP before they are killed.
pub const STOP_GRACE: Duration = Duration::from_secs(3);
const MIN_NAP: Duration = Duration::from_micros(20);
const MAX_NAP: Duration = Duration::from_millis(5);
const NAP_DIVISOR: u32 = 8;
/// Steps the [`StepClock`] remembers.
const STEP_WINDOW: usize = 8;

/// The durations of the last [`STEP_WINDOW`] steps (tick to the last state), from
/// which a paced swarm's wait takes its first nap (the coordinator's for states,
/// a bridge's for the next tick).
#[derive(Debug, Default)]
pub struct StepClock {
    recent: [Duration; STEP_WINDOW],
    next: usize,
    filled: usize,
}

impl StepClock {
    /// One more wait, of `d`.
    pub fn push(&mut self, d: Duration) {
        self.recent[self.next] = d;
        self.next = (self.next + 1) % STEP_WINDOW;
        self.filled = (self.filled + 1).min(STEP_WINDOW);
    }

    /// 7/8 of the shortest recent step (zero before the first): a step as fast as
    /// the fastest of late is seen one nap after it ends, and a faster one, late by
    /// at most that nap.
    pub fn first_nap(&self) -> Duration {
        self.recent[..self.filled]
            .iter()
            .min()
            .map_or(Duration::ZERO, |d| (*d * 7 / 8).min(MAX_NAP))
    }
}

/// How long a wait that has lasted `waited` sleeps next: up to `first`, then 1/8
/// of the time waited, within [`MIN_NAP`]..[`MAX_NAP`].
pub fn next_nap(waited: Duration, first: Duration) -> Duration {
    if waited < first {
        first - waited
    } else {
        (waited / NAP_DIVISOR).clamp(MIN_NAP, MAX_NAP)
    }
}
const HEALTH_PERIOD: Duration = Duration::from_millis(protocol::HEARTBEAT_PERIOD_MS);
/// How often the agents' liveness is checked (a `waitpid` per spawned agent, or a
/// listing of the swarm's nodes in join mode): often enough to name a dead agent
/// well within the 5 s a user waits, rarely enough that a paced swarm's
/// coordinator does not pay N system calls at every step.
pub const SCAN_PERIOD: Duration = Duration::from_millis(500);

/// Why a run did not complete.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum RunError {
    /// Occurs when an IPC operation fails.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// Occurs when the swarm's name is invalid or its root cannot be used
    /// (another user's, open to others).
    #[error(transparent)]
    Protocol(#[from] protocol::ProtocolError),
    /// Occurs when the swarm's name or root cannot be used.
    #[error("{what}: {detail}")]
    Setup {
        /// What was attempted.
        what: String,
        /// Why it cannot be done.
        detail: String,
    },
    /// Occurs when a coordinator of the same swarm is alive.
    #[error("swarm {swarm:?} is already running on this host ({owner} pid {pid})")]
    AlreadyRunning {
        /// Swarm.
        swarm: String,
        /// What owns its boards here: its coordinator, or a bridge.
        owner: &'static str,
        /// Its pid.
        pid: u32,
    },
    /// Occurs when an agent process cannot be started.
    #[error("cannot start agent {id} ({bin}): {err}")]
    Spawn {
        /// Agent id.
        id: usize,
        /// Binary.
        bin: String,
        /// The OS error.
        err: std::io::Error,
    },
    /// Occurs when not every agent joined in time.
    #[error("agents {missing} did not join within {waited:.1} s")]
    JoinTimeout {
        /// The missing ids, abbreviated.
        missing: String,
        /// Seconds waited.
        waited: f64,
    },
    /// Occurs when an agent process exits or dies during the run.
    #[error("agent {id} died at step {step} ({status})")]
    AgentDied {
        /// Agent id.
        id: usize,
        /// The step being computed.
        step: u64,
        /// Exit status or "node dead".
        status: String,
    },
    /// Occurs when agents are alive but did not deliver a step in time.
    #[error("agents {ids} did not deliver step {step} within {waited:.1} s")]
    StepTimeout {
        /// The silent ids, abbreviated.
        ids: String,
        /// The step due.
        step: u64,
        /// Seconds waited.
        waited: f64,
    },
    /// Occurs when the coordinator itself did not run for longer than the agents
    /// wait for it (stopped with SIGSTOP, or starved of CPU).
    #[error(
        "the coordinator itself was stalled for {seconds:.1} s at step {step} \
         (agents give up after {} s of silence)",
        protocol::COORDINATOR_SILENCE_MS as f64 / 1000.0
    )]
    CoordinatorStalled {
        /// The step being run.
        step: u64,
        /// How long it did not run.
        seconds: f64,
    },
    /// Occurs when a state carries the wrong step number (a protocol violation).
    #[error("agent {id} delivered step {found} where step {expected} was due")]
    WrongStep {
        /// Agent id.
        id: usize,
        /// Found.
        found: u64,
        /// Expected.
        expected: u64,
    },
    /// Occurs when an attacker process for a scenario attack did not succeed.
    #[error("attack {index} of the scenario: the attacker process failed ({status}): {stderr}")]
    Attacker {
        /// Index in the scenario's `[[attack]]` list.
        index: usize,
        /// Its exit status.
        status: String,
        /// What it said.
        stderr: String,
    },
    /// Occurs when SIGINT or SIGTERM stopped the run.
    #[error("interrupted by signal {signal} at step {step}")]
    Interrupted {
        /// The signal.
        signal: i32,
        /// Last step recorded.
        step: u64,
    },
    /// Occurs when a state left f64 (∞ or NaN): the run ends at that step.
    #[error("overflow at step {step}: the states of agents {agents} are no longer finite")]
    Overflow {
        /// The step whose states overflowed.
        step: u64,
        /// The agents, abbreviated.
        agents: String,
    },
    /// Occurs when the bridge to the other hosts exits during the run.
    #[error("the bridge to the other hosts exited at step {step} ({status}): {said}")]
    Bridge {
        /// The step being computed.
        step: u64,
        /// How it ended.
        status: String,
        /// Its last words (the host and what went wrong).
        said: String,
    },
    /// Occurs when the defender's analysis failed (a bug: it panicked).
    #[error("the defender's analysis of step {step} failed")]
    Analysis {
        /// The step observed.
        step: u64,
    },
    /// Occurs when the recording cannot be written.
    #[error("recording: {0}")]
    Io(#[from] std::io::Error),
}

/// How long a scenario attack's attacker process may take.
pub const ATTACKER_DEADLINE: Duration = Duration::from_secs(10);

/// Kills process group `pgid` (an attacker process and whatever it started);
/// `kill(1)` does it, as this workspace has no unsafe code for `kill(2)`.
fn kill_group(pgid: u32) {
    let _ = std::process::Command::new("kill")
        .args(["-KILL", "--", &format!("-{pgid}")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
}

/// Ids as an error names them: the first eight, and how many in all.
pub fn abbreviate(ids: &[usize]) -> String {
    let shown: Vec<String> = ids.iter().take(8).map(usize::to_string).collect();
    if ids.len() > 8 {
        format!("{} … ({} in all)", shown.join(", "), ids.len())
    } else {
        shown.join(", ")
    }
}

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

/// Refuses when a coordinator of swarm `swarm` is alive, touching nothing: what
/// a run checks before it creates a single file, so that a second coordinator
/// of a running swarm cannot harm the live run's directory.
pub fn ensure_not_running(swarm: &str) -> Result<(), RunError> {
    let Some(cfg) = existing_config(swarm)? else {
        return Ok(());
    };
    let mut owner = None;
    let _ = Node::<Ipc>::list(&cfg, |state| {
        if let NodeState::Alive(view) = &state
            && let Some(what) = view
                .details()
                .as_ref()
                .and_then(|d| owner_of(d.name().as_str()))
        {
            owner = Some((
                what,
                view.id()
                    .pid::<Ipc>()
                    .map(|p| p.value() as u32)
                    .unwrap_or(0),
            ));
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    match owner {
        Some((owner, pid)) => Err(RunError::AlreadyRunning {
            swarm: swarm.to_string(),
            owner,
            pid,
        }),
        None => Ok(()),
    }
}

/// Whether a node of this name owns a host's boards (the coordinator, or the
/// bridge of a host without it), and what to call it.
fn owner_of(node: &str) -> Option<&'static str> {
    match node {
        protocol::COORDINATOR_NODE => Some("coordinator"),
        protocol::BRIDGE_NODE => Some("bridge"),
        _ => None,
    }
}

/// The configuration of the swarm's existing root, if there is one with a run
/// id (None: nothing of the swarm exists, or only a root half made); an error
/// when the user's root is not theirs alone.
fn existing_config(swarm: &str) -> Result<Option<iceoryx2::config::Config>, RunError> {
    match protocol::swarm_config(swarm) {
        Ok(cfg) => Ok(Some(cfg)),
        Err(protocol::ProtocolError::NotSetUp(_)) => Ok(None),
        Err(e) => Err(e.into()),
    }
}

/// Removes what a dead run of this swarm left behind. Refuses when a coordinator of
/// the swarm is alive; waits briefly for orphaned agents (they exit by themselves
/// once the heartbeat stops).
pub fn clean_stale(swarm: &str) -> Result<(), RunError> {
    let root = protocol::swarm_root(swarm);
    let Some(cfg) = existing_config(swarm)? else {
        // Nothing a live process could use: a root half made, or none.
        let _ = std::fs::remove_dir_all(&root);
        remove_prefixed_shm(swarm);
        return Ok(());
    };
    let deadline = Instant::now() + Duration::from_millis(protocol::COORDINATOR_SILENCE_MS + 1_500);
    loop {
        let mut alive_agents = 0usize;
        let mut coordinator: Option<(&'static str, u32)> = None;
        let mut dead = Vec::new();
        let listed = Node::<Ipc>::list(&cfg, |state| {
            match state {
                NodeState::Alive(view) => {
                    let name = view
                        .details()
                        .as_ref()
                        .map(|d| d.name().to_string())
                        .unwrap_or_default();
                    if let Some(owner) = owner_of(&name) {
                        coordinator = Some((
                            owner,
                            view.id()
                                .pid::<Ipc>()
                                .map(|p| p.value() as u32)
                                .unwrap_or(0),
                        ));
                    } else {
                        alive_agents += 1;
                    }
                }
                NodeState::Dead(view) => dead.push(view),
                _ => {}
            }
            CallbackProgression::Continue
        });
        if listed.is_err() {
            break;
        }
        for view in dead {
            let _ = view.try_remove_stale_resources();
        }
        if let Some((owner, pid)) = coordinator {
            return Err(RunError::AlreadyRunning {
                swarm: swarm.to_string(),
                owner,
                pid,
            });
        }
        if alive_agents == 0 || Instant::now() >= deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    // Nothing of this swarm is alive: whatever remains is stale.
    let _ = std::fs::remove_dir_all(&root);
    remove_prefixed_shm(swarm);
    Ok(())
}

/// Removes this user's files of every run of the swarm from the shm base and
/// from `/dev/shm` itself (iceoryx2 puts its shared memory there whatever the
/// root, so with `GROUNDING_SWARM_SHM` set both hold files of the swarm): those
/// whose names start with the swarm's prefix, and only if this user owns them.
pub(crate) fn remove_prefixed_shm(swarm: &str) {
    use std::os::unix::fs::MetadataExt;
    let prefix = protocol::swarm_prefix(swarm);
    let me = protocol::current_uid();
    let mut dirs = vec![protocol::shm_base()];
    if dirs[0] != protocol::SHM_BASE {
        dirs.push(protocol::SHM_BASE.to_string());
    }
    for dir in dirs {
        if let Ok(entries) = std::fs::read_dir(&dir) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&prefix)
                    && e.metadata().is_ok_and(|m| m.uid() == me)
                {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
}

/// Makes every file of this run in the shm base and in /dev/shm that this user
/// owns readable and writable by this user alone (0600).
pub(crate) fn restrict_shm(cfg: &iceoryx2::config::Config) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let prefix = String::from_utf8_lossy(cfg.global.prefix.as_bytes()).into_owned();
    let me = protocol::current_uid();
    let mut dirs = vec![protocol::shm_base()];
    if dirs[0] != protocol::SHM_BASE {
        dirs.push(protocol::SHM_BASE.to_string());
    }
    for dir in dirs {
        for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix)
                && let Ok(m) = e.metadata()
                && m.uid() == me
                && m.mode() & 0o077 != 0
            {
                let _ = std::fs::set_permissions(e.path(), std::fs::Permissions::from_mode(0o600));
            }
        }
    }
}

/// CPU seconds process `pid` took, every thread of it counted (a thread that
/// ended is no longer counted: for processes whose threads live as long as
/// they do, as a bridge's).
pub fn process_cpu_seconds(pid: u32) -> Option<f64> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).ok()?;
    let mut ns = 0.0;
    for t in tasks.flatten() {
        let text = std::fs::read_to_string(t.path().join("schedstat")).unwrap_or_default();
        ns += text
            .split_whitespace()
            .next()
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0);
    }
    Some(ns * 1e-9)
}

fn cpu_seconds(pid: u32) -> Option<f64> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/schedstat")).ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Waits until `deadline` for `child` (told to stop) to exit, kills it if it
/// has not, and reaps it.
fn reap_by(child: &mut Child, deadline: Instant) {
    loop {
        match child.try_wait() {
            Ok(Some(_)) | Err(_) => return,
            Ok(None) if Instant::now() >= deadline => {
                let _ = child.kill();
                let _ = child.wait();
                return;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

/// Waits up to [`STOP_GRACE`] for every child (told to stop) to exit, kills
/// those that have not, and reaps them all.
pub fn reap(children: &mut Vec<(usize, Child)>) {
    let deadline = Instant::now() + STOP_GRACE;
    for (_, child) in children.iter_mut() {
        reap_by(child, deadline);
    }
    children.clear();
}

/// Starts agent `id` of swarm `swarm` from `bin`, in its own process group (a
/// terminal's Ctrl-C reaches the owner of the host's boards, which stops the
/// agents in order), with stdout closed and stderr shared.
pub fn spawn_agent(
    bin: &std::path::Path,
    swarm: &str,
    id: usize,
    join_timeout: Duration,
) -> std::io::Result<Child> {
    std::process::Command::new(bin)
        .args([
            "--swarm",
            swarm,
            "--id",
            &id.to_string(),
            "--join-timeout",
            &join_timeout.as_secs_f64().to_string(),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .process_group(0)
        .spawn()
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
            .map(|i| plan.agent_plan(i, spin_us, pin))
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
    fn record_orders(&mut self, rec: &mut Recorder) -> std::io::Result<()> {
        for a in self.received.drain(..) {
            rec.attack(a)?;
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
        if self.opts.join {
            let mut dead = None;
            let _ = Node::<Ipc>::list(self.host.config(), |state| {
                if let NodeState::Dead(view) = &state
                    && let Some(id) = view
                        .details()
                        .as_ref()
                        .and_then(|d| protocol::agent_id_of_node(d.name().as_str()))
                {
                    dead = Some(id);
                    return CallbackProgression::Stop;
                }
                CallbackProgression::Continue
            });
            if let Some(id) = dead {
                return Err(RunError::AgentDied {
                    id,
                    step,
                    status: "its node is dead".into(),
                });
            }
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

    /// Pushes the states of step `k` to the recorder and the defender, and takes
    /// the defender's control into the next tick. The defender's analysis
    /// (spectra, a countermeasure: possibly seconds at large N) runs on another
    /// thread while this one keeps the heartbeat and supervision going, so the
    /// agents, which give up on a coordinator silent for
    /// [`protocol::COORDINATOR_SILENCE_MS`], wait for it; the clock does not move
    /// meanwhile, so the decision applies at the same step as in the reference.
    fn observe(&mut self, rec: &mut Recorder, def: &mut Defender, k: u64) -> Result<(), RunError> {
        self.record_orders(rec)?;
        let plan: &'a Plan = self.plan;
        let xs = std::mem::take(&mut self.xs);
        // A failure seen while the analysis ran is reported after its events
        // are recorded: the decision it made is in the summary too.
        let mut failure = None;
        let control = observe_step(rec, def, &plan.network, k, &xs, |def| {
            let t = Instant::now();
            let (events, seen) = self.analyse_alive(def, &plan.network, k)?;
            tracing::info!(
                step = k,
                ms = t.elapsed().as_millis() as u64,
                "defender's analysis"
            );
            failure = seen;
            Ok::<_, RunError>(events)
        });
        self.xs = xs;
        let control = control?;
        if let Some(e) = failure {
            return Err(e);
        }
        self.current = self.current.with_control(&control);
        Ok(())
    }

    /// Runs the defender's analysis on another thread until it is done, keeping
    /// the heartbeat and supervision going on this one. Returns its events, and
    /// the first failure supervision saw meanwhile (a signal, a dead agent): the
    /// analysis cannot be cut short, and the heartbeat goes on after such a
    /// failure too, so that the agents are stopped in order, not by silence.
    fn analyse_alive(
        &mut self,
        def: &mut Defender,
        net: &crate::plan::Network,
        step: u64,
    ) -> Result<(Vec<Event>, Option<RunError>), RunError> {
        std::thread::scope(|s| {
            let worker = s.spawn(|| def.analyse(net));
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
            let events = worker.join().map_err(|_| RunError::Analysis { step })?;
            Ok((events, failure))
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
    pub fn run(&mut self, rec: &mut Recorder, def: &mut Defender) -> Result<RunStats, RunError> {
        let r = self.run_steps(rec, def);
        // Whatever ended the run, every order the agents received is recorded.
        let recorded = self.record_orders(rec);
        let stats = r?;
        recorded?;
        Ok(stats)
    }

    fn run_steps(&mut self, rec: &mut Recorder, def: &mut Defender) -> Result<RunStats, RunError> {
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
        self.observe(rec, def, 0)?;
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
            self.observe(rec, def, k + 1)?;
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
        while Instant::now() < deadline && self.alive_nodes() != (0, 0) {
            std::thread::sleep(Duration::from_millis(20));
        }
        self.host.release();
        let (agents, others) = self.alive_nodes();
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

    /// Alive agent nodes, and the other processes attached besides the
    /// coordinator (attackers, observers).
    fn alive_nodes(&self) -> (usize, usize) {
        let (mut agents, mut others) = (0, 0);
        let _ = Node::<Ipc>::list(self.host.config(), |state| {
            if let NodeState::Alive(view) = &state
                && let Some(d) = view.details().as_ref()
            {
                let name = d.name().as_str();
                if protocol::agent_id_of_node(name).is_some() {
                    agents += 1;
                } else if name != protocol::COORDINATOR_NODE {
                    others += 1;
                }
            }
            CallbackProgression::Continue
        });
        (agents, others)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_paced_swarm_is_packed_onto_one_cpu_while_its_steps_fit() {
        use protocol::{PIN_BY_GROUP, PIN_NONE, PIN_PACKED};
        assert_eq!(placement(true, None, 20), PIN_BY_GROUP);
        assert_eq!(placement(true, Some(50.0), 20), PIN_PACKED);
        // 200 agents at 50 µs fill 10 ms, half of 50 Hz's period; 201 do not.
        assert_eq!(placement(true, Some(50.0), 200), PIN_PACKED);
        assert_eq!(placement(true, Some(50.0), 201), PIN_BY_GROUP);
        assert_eq!(placement(true, Some(1000.0), 20), PIN_BY_GROUP);
        assert_eq!(placement(false, Some(50.0), 20), PIN_NONE);
        assert_eq!(placement(false, None, 20), PIN_NONE);
    }

    #[test]
    fn a_wait_first_sleeps_most_of_the_fastest_recent_step_then_backs_off() {
        let mut clock = StepClock::default();
        assert_eq!(clock.first_nap(), Duration::ZERO, "nothing known yet");
        for us in [900, 800, 1000] {
            clock.push(Duration::from_micros(us));
        }
        assert_eq!(clock.first_nap(), Duration::from_micros(700));
        // The window forgets: eight slow steps later the fast one is gone.
        for _ in 0..STEP_WINDOW {
            clock.push(Duration::from_millis(2));
        }
        assert_eq!(clock.first_nap(), Duration::from_micros(1750));
        // A stalled swarm never makes the first nap longer than the longest nap.
        for _ in 0..STEP_WINDOW {
            clock.push(Duration::from_secs(1));
        }
        assert_eq!(clock.first_nap(), MAX_NAP);

        let first = Duration::from_micros(700);
        assert_eq!(next_nap(Duration::ZERO, first), first);
        assert_eq!(
            next_nap(Duration::from_micros(300), first),
            Duration::from_micros(400)
        );
        assert_eq!(
            next_nap(Duration::from_micros(800), first),
            Duration::from_micros(100)
        );
        assert_eq!(next_nap(Duration::from_micros(10), Duration::ZERO), MIN_NAP);
        assert_eq!(next_nap(Duration::from_secs(10), first), MAX_NAP);
    }

    #[test]
    fn the_default_spin_is_about_one_step_and_bounded() {
        assert_eq!(default_spin_us(2, false), SPIN_US_RANGE.0);
        assert_eq!(default_spin_us(100, false), 500);
        assert_eq!(default_spin_us(200, false), SPIN_US_RANGE.1);
        assert_eq!(
            default_spin_us(protocol::MAX_AGENTS, false),
            SPIN_US_RANGE.1
        );
        // Across hosts a step is longer by a round trip and the far host's turn.
        assert_eq!(default_spin_us(20, true), 500);
        assert_eq!(default_spin_us(100, true), 900);
        assert_eq!(default_spin_us(200, true), SPIN_US_RANGE.1);
        for across in [false, true] {
            assert!(
                (1..=protocol::MAX_AGENTS)
                    .all(|n| default_spin_us(n, across) <= default_spin_us(n + 1, across))
            );
        }
        assert!(
            (1..=protocol::MAX_AGENTS)
                .all(|n| default_spin_us(n, false) <= default_spin_us(n, true))
        );
    }
}
