//! The wire protocol: every message type, every service name and every limit of a
//! swarm, in one place. Nothing else in the project names an iceoryx2 service.
//!
//! Services of swarm `S` (all created by the coordinator, sized from N and d; agents
//! and attackers only open them):
//!
//! | service | pattern | writer → readers | value |
//! |---|---|---|---|
//! | `S/plan` | blackboard, keys 0..N and [`INFO_KEY`] | coordinator → agents | [`AgentPlan`] per id, [`SwarmInfo`] |
//! | `S/agent/<i>/state` | blackboard, keys 0, 1 (step parity), [`ARMED_KEY`] | agent i (or a bridge) → neighbours, coordinator, its group's leader | [`StateSample`]; the step it blocks for |
//! | `S/control` | blackboard, key 0 | coordinator → agents | [`Tick`] |
//! | `S/attack` | blackboard, keys 0..[`ATTACK_SLOTS`] and [`ATTACK_COUNT_KEY`] | attackers (one at a time) → the coordinator's relay | [`AttackOrder`] ring, order count |
//! | `S/orders` | blackboard, keys 0..[`ATTACK_SLOTS`] and [`TAKEN_KEY`]; [`RECEIPT_BASE`].. and [`RECEIPTS_KEY`] | the coordinator's relay (or a host's bridge) → agents, attackers | [`Delivered`] ring (each order with the step it applies at), orders delivered; [`OrderReceipt`] ring (keyed by the port's own sequence), receipts written |
//!
//! Attack orders travel attacker → coordinator → agents: the coordinator's clock
//! stamps each with the one step at which all its targets apply it (its own step,
//! or the next step not yet issued if that has passed), delivers it before that
//! step's tick (whose [`Tick::orders`] counts the orders delivered), and records
//! it in the run directory. Only the clock and the recorder see orders; the
//! defender is never told. An attacker appends only while the ring has room (the
//! coordinator takes at most [`ATTACK_SLOTS`] ahead of what every agent has read),
//! so no accepted order is overwritten.
//!
//! Deliveries and receipts are two rings because a swarm across several hosts
//! numbers them apart: a host's deliveries follow the coordinator's sequence,
//! which counts every host's orders, while its attackers' receipts follow its
//! own port's. On one host the two sequences are one, and the relay writes both.
//!
//! Besides the services, each agent waits for a new tick on its own wake socket,
//! `<root>/wake/<i>` ([`wake_socket`], the mechanics in [`crate::wake`]). The
//! wake-up is a two-level tree ([`wake_groups`]): one notification costs the
//! sender a `send` per listener, and waking a blocked process is the expensive
//! part, so the coordinator wakes √N leaders and each leader wakes its √N members,
//! spreading the wake-ups over both cores instead of serialising N on one.
//!
//! There is no "done" event: the coordinator watches the state entries themselves
//! (see the coordinator's `swarm` module for how it waits without spinning).
//!
//! Each swarm has its own iceoryx2 root directory and file prefix ([`swarm_config`]),
//! so two swarms never meet and a swarm's files can be removed without touching
//! anybody else's.

mod boards;
pub mod wire;

pub use boards::{
    AttackBoard, AttackSender, ClockBoard, ClockReader, OrderBoard, OrderInbox, PlanBoard,
    PlanReader, Receipt, SendError, StateBoard, StateOpenError, StateReader, StateWriter,
    is_missing,
};

use iceoryx2::config::Config;
use iceoryx2::prelude::*;
use law::{AgentSet, Control, Law, Order};
use thiserror::Error;

/// The iceoryx2 service type of every swarm service: every process of a swarm
/// must use the same one to see the others' services. (No event service is used:
/// the wake-up is [`crate::wake`]'s, one system call where iceoryx2's socket event
/// makes seven.)
pub type Ipc = ipc::Service;

pub use law::{MAX_AGENTS, MAX_DIM};
/// Largest node degree d.
pub const MAX_DEGREE: usize = 32;
/// Key of the [`SwarmInfo`] entry in the plan blackboard.
pub const INFO_KEY: u64 = u64::MAX;
/// Key of the [`Tick`] entry in the control blackboard.
pub const TICK_KEY: u64 = 0;
/// `StateSample::step` of a slot nobody has written yet.
pub const NO_STEP: u64 = u64::MAX;
/// Directory of the wake sockets inside a swarm root.
pub const WAKE_DIR: &str = "wake";
/// Readers of one agent's state beyond its neighbours: the coordinator, its wake
/// group's leader (for [`ARMED_KEY`]) and one observer (an attacker or a recorder).
pub const EXTRA_STATE_READERS: usize = 3;
/// Key of the "armed" entry (a `u64`) of an agent's state board: the step whose
/// tick the agent is about to block for ([`NO_STEP`]: none yet). Whoever wakes the
/// agent sends it a datagram only when it is armed for the tick just written
/// (see [`crate::wake`]).
pub const ARMED_KEY: u64 = 2;
/// Where swarm roots live: tmpfs, so that node files cost no disk syncs.
pub const SHM_BASE: &str = "/dev/shm";
/// Directory under [`SHM_BASE`] that holds a user's swarm roots: one per user,
/// `grounding-swarm-<uid>`, mode 0700 ([`user_root`]).
pub const ROOT_DIR: &str = "grounding-swarm";
/// File in a swarm root naming the run: the random part of its shared-memory
/// prefix ([`swarm_config`]), so that no other user can predict (and
/// pre-create) the names of its files in `/dev/shm`.
pub const RUN_ID_FILE: &str = "run-id";
/// Environment variable that overrides [`SHM_BASE`] (tests, unusual hosts).
pub const SHM_BASE_ENV: &str = "GROUNDING_SWARM_SHM";
/// Longest swarm name.
pub const MAX_NAME_LEN: usize = 40;

/// What the coordinator tells every agent at a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("grounding_swarm::Command")]
pub struct Command(pub u32);

impl Command {
    /// Wait: the swarm is being set up (no step issued yet).
    pub const WAIT: Command = Command(0);
    /// Compute the next state from the states of `Tick::step`.
    pub const RUN: Command = Command(1);
    /// Exit now: the run is complete.
    pub const STOP: Command = Command(2);
    /// Exit now: the run ended without completing (it failed or was
    /// interrupted); an agent started by hand exits non-zero.
    pub const ABORT: Command = Command(3);

    /// Whether the command ends the agents (STOP or ABORT).
    pub fn ends(self) -> bool {
        self == Command::STOP || self == Command::ABORT
    }
}

/// The clock: written by the coordinator only.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("grounding_swarm::Tick")]
pub struct Tick {
    /// With `RUN`: every agent computes x(step + 1) from the states of `step`.
    pub step: u64,
    /// What to do.
    pub command: Command,
    /// Padding kept explicit for a stable layout.
    pub _pad: u32,
    /// Changes at least every [`HEARTBEAT_PERIOD_MS`] while the coordinator lives;
    /// agents exit when it stops changing for [`COORDINATOR_SILENCE_MS`].
    pub heartbeat: u64,
    /// Attack orders delivered on `S/orders` so far: an agent takes those it has
    /// not seen before it computes this step.
    pub orders: u64,
    /// 0: the plan's K. Each countermeasure that redesigns K increments it; every
    /// agent switches to `gain` at the step of the first tick that carries it.
    pub gain_epoch: u64,
    /// The gain in force from `gain_epoch` ≥ 1.
    pub gain: [f64; MAX_DIM],
    /// Agents the defender has grounded (bit i: agent i), countermeasure 2b: from
    /// this tick on they publish `relay` instead of following the law.
    pub grounded: [u64; TARGET_WORDS],
    /// The identified leader's state at step + 1 as the coordinator predicts it, so
    /// the defensively grounded agents and the leader act as one leader.
    pub relay: [f64; MAX_DIM],
}

impl Tick {
    /// The control this tick carries (decoded: the grounded set as a set).
    pub fn control(&self) -> Control {
        Control {
            gain_epoch: self.gain_epoch,
            gain: self.gain,
            grounded: AgentSet::from_words(self.grounded),
            relay: self.relay,
        }
    }

    /// This tick carrying `control`.
    pub fn with_control(self, control: &Control) -> Tick {
        Tick {
            gain_epoch: control.gain_epoch,
            gain: control.gain,
            grounded: control.grounded.words(),
            relay: control.relay,
            ..self
        }
    }
}

/// How often the coordinator refreshes the heartbeat while it waits.
pub const HEARTBEAT_PERIOD_MS: u64 = 100;
/// Silence after which an agent considers the coordinator dead.
pub const COORDINATOR_SILENCE_MS: u64 = 2_000;

impl Tick {
    /// The tick before any step.
    pub const INITIAL: Tick = Tick {
        step: 0,
        command: Command::WAIT,
        _pad: 0,
        heartbeat: 0,
        orders: 0,
        gain_epoch: 0,
        gain: [0.0; MAX_DIM],
        grounded: [0; TARGET_WORDS],
        relay: [0.0; MAX_DIM],
    };
}

/// One agent's state at one step. Two slots per agent, keyed by step parity: a fast
/// neighbour writing step k+1 never overwrites the step-k state a slow one still reads.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("grounding_swarm::StateSample")]
pub struct StateSample {
    /// The step this state belongs to ([`NO_STEP`] before the first write).
    pub step: u64,
    /// x_i(step); entries past the state dimension are zero.
    pub x: [f64; MAX_DIM],
}

impl StateSample {
    /// An unwritten slot.
    pub const EMPTY: StateSample = StateSample {
        step: NO_STEP,
        x: [0.0; MAX_DIM],
    };
}

/// The blackboard key of a step's slot.
pub fn slot(step: u64) -> u64 {
    step % 2
}

/// Facts about the whole swarm, for agents to check their id against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("grounding_swarm::SwarmInfo")]
pub struct SwarmInfo {
    /// Number of agents N.
    pub n_agents: u64,
    /// Whether the plan entries are written (0 until the coordinator is ready).
    pub ready: u64,
}

/// Everything agent `id` needs to run: its neighbours, the dynamics, its x0.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("grounding_swarm::AgentPlan")]
pub struct AgentPlan {
    /// This agent's id.
    pub id: u64,
    /// State dimension n.
    pub dim: u64,
    /// Number of neighbours.
    pub degree: u64,
    /// Spin budget before blocking, in µs (0: purely blocking waits).
    pub spin_us: u64,
    /// The wake group this agent belongs to.
    pub group: u64,
    /// Whether this agent leads its group (the coordinator wakes it, it wakes the
    /// group's other members).
    pub leader: u64,
    /// Where the agent runs: [`PIN_NONE`], [`PIN_BY_GROUP`] or [`PIN_PACKED`]
    /// (see [`pin_cpu`]).
    pub pin: u64,
    /// A, row-major n×n in the top-left of a MAX_DIM×MAX_DIM block.
    pub a: [f64; MAX_DIM * MAX_DIM],
    /// B (n×1).
    pub b: [f64; MAX_DIM],
    /// K (1×n).
    pub k: [f64; MAX_DIM],
    /// x_i(0).
    pub x0: [f64; MAX_DIM],
    /// Formation offset h_i: consensus is on x_i − h_i.
    pub h: [f64; MAX_DIM],
    /// Neighbour ids, ascending (the order the consensus law sums them in).
    pub neighbors: [u64; MAX_DEGREE],
    /// Neighbour j's offset at `neighbor_h[j*MAX_DIM..]`.
    pub neighbor_h: [f64; MAX_DEGREE * MAX_DIM],
    /// Which noises the agent draws: [`NOISE_PROCESS`] | [`NOISE_MEASUREMENT`]
    /// (0: the noise-free law).
    pub noise: u64,
    /// The seed of the noise draws.
    pub noise_seed: u64,
    /// F_w (Σ_w = F_w F_wᵀ), row-major MAX_DIM×MAX_DIM.
    pub noise_process: [f64; MAX_DIM * MAX_DIM],
    /// F_v (Σ_v = F_v F_vᵀ).
    pub noise_measurement: [f64; MAX_DIM * MAX_DIM],
}

/// [`AgentPlan::noise`]: the agent adds process noise w to its steps.
pub const NOISE_PROCESS: u64 = 1;
/// [`AgentPlan::noise`]: the agent publishes its state with measurement noise v.
pub const NOISE_MEASUREMENT: u64 = 2;

impl AgentPlan {
    /// The law this plan lays out: its dimension, A, B and K.
    pub fn law(&self) -> Law {
        Law {
            dim: (self.dim as usize).min(MAX_DIM),
            a: self.a,
            b: self.b,
            k: self.k,
        }
    }

    /// The noise this plan draws (none: the noise-free law).
    pub fn noise(&self) -> Option<law::Noise> {
        let on = |flag: u64, f: &[f64; MAX_DIM * MAX_DIM]| (self.noise & flag != 0).then_some(*f);
        (self.noise & (NOISE_PROCESS | NOISE_MEASUREMENT) != 0).then(|| law::Noise {
            seed: self.noise_seed,
            dim: (self.dim as usize).min(MAX_DIM),
            process: on(NOISE_PROCESS, &self.noise_process),
            measurement: on(NOISE_MEASUREMENT, &self.noise_measurement),
        })
    }

    /// Sets the noise this plan draws.
    pub fn set_noise(&mut self, noise: Option<&law::Noise>) {
        let Some(n) = noise else {
            self.noise = 0;
            return;
        };
        self.noise = 0;
        self.noise_seed = n.seed;
        if let Some(f) = n.process {
            self.noise |= NOISE_PROCESS;
            self.noise_process = f;
        }
        if let Some(f) = n.measurement {
            self.noise |= NOISE_MEASUREMENT;
            self.noise_measurement = f;
        }
    }

    /// An empty plan (dimension 0).
    pub const EMPTY: AgentPlan = AgentPlan {
        id: 0,
        dim: 0,
        degree: 0,
        spin_us: 0,
        group: 0,
        leader: 0,
        pin: 0,
        a: [0.0; MAX_DIM * MAX_DIM],
        b: [0.0; MAX_DIM],
        k: [0.0; MAX_DIM],
        x0: [0.0; MAX_DIM],
        h: [0.0; MAX_DIM],
        neighbors: [0; MAX_DEGREE],
        neighbor_h: [0.0; MAX_DEGREE * MAX_DIM],
        noise: 0,
        noise_seed: 0,
        noise_process: [0.0; MAX_DIM * MAX_DIM],
        noise_measurement: [0.0; MAX_DIM * MAX_DIM],
    };
}

/// A failed operation on the swarm's IPC (iceoryx2, a wake socket): what was
/// attempted, and the error underneath, kept as the source.
#[derive(Debug, Error)]
#[error("{what}: {source}")]
pub struct IpcError {
    what: String,
    #[source]
    source: Box<dyn std::error::Error + Send + Sync + 'static>,
}

impl IpcError {
    /// An error of `what` caused by `source`.
    pub fn new(
        what: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> IpcError {
        IpcError {
            what: what.into(),
            source: Box::new(source),
        }
    }

    /// What was attempted.
    pub fn what(&self) -> &str {
        &self.what
    }

    /// Whether the error underneath is `e`.
    pub fn source_is<E: std::error::Error + PartialEq + 'static>(&self, e: &E) -> bool {
        self.source.downcast_ref::<E>() == Some(e)
    }
}

impl From<ProtocolError> for IpcError {
    fn from(e: ProtocolError) -> IpcError {
        IpcError::new("deriving a name", e)
    }
}

/// `map_err(ipc("what"))`: an [`IpcError`] of `what`. `what` becomes a `String`
/// only on failure: this runs on the step's hot path.
pub fn ipc<W: Into<String>, E: std::error::Error + Send + Sync + 'static>(
    what: W,
) -> impl FnOnce(E) -> IpcError {
    move |e| IpcError::new(what, e)
}

/// A process's node in a swarm, as the boards are opened through it.
pub type SwarmNode = Node<Ipc>;

/// The iceoryx2 node `name` of a swarm, with iceoryx2's own signal handling off
/// (each binary handles its signals).
pub fn swarm_node(cfg: &Config, name: &str) -> Result<SwarmNode, IpcError> {
    let node_name = NodeName::new(name).map_err(ipc(format!("node name {name:?}")))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(ipc(format!("creating the node {name:?}")))
}

/// Protocol-level errors: names and configuration.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum ProtocolError {
    /// Occurs when a swarm name is empty, too long or has characters outside
    /// `[A-Za-z0-9_-]` (it becomes part of file names).
    #[error("invalid swarm name {0:?}: use 1 to 40 characters from A-Z a-z 0-9 _ -")]
    InvalidSwarmName(String),
    /// Occurs when iceoryx2 rejects a derived name (should not happen for valid swarm names).
    #[error("iceoryx2 rejected the name {0:?}")]
    InvalidIceoryxName(String),
    /// Occurs when nothing of the swarm exists, or its root is still being made.
    #[error("swarm {0:?} is not set up (no {RUN_ID_FILE} in its root)")]
    NotSetUp(String),
    /// Occurs when a directory that would hold swarms is not safe to use: owned
    /// by another user, or open to others.
    #[error("refusing {path}: {why}")]
    UnsafeRoot {
        /// The directory.
        path: String,
        /// What is wrong with it.
        why: String,
    },
    /// Occurs when a swarm root or its run id cannot be made or read.
    #[error("{what}: {detail}")]
    Io {
        /// What was attempted.
        what: String,
        /// The OS error.
        detail: String,
    },
}

/// Checks a swarm name.
pub fn check_swarm_name(name: &str) -> Result<(), ProtocolError> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME_LEN
        && name
            .bytes()
            .all(|c| c.is_ascii_alphanumeric() || c == b'_' || c == b'-');
    if ok {
        Ok(())
    } else {
        Err(ProtocolError::InvalidSwarmName(name.to_string()))
    }
}

/// The base directory for swarm roots ([`SHM_BASE`] unless overridden).
pub fn shm_base() -> String {
    std::env::var(SHM_BASE_ENV).unwrap_or_else(|_| SHM_BASE.to_string())
}

/// The user this process runs as (the owner of `/proc/self`: its effective uid).
pub fn current_uid() -> u32 {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata("/proc/self")
        .map(|m| m.uid())
        .unwrap_or(u32::MAX)
}

/// This user's directory of swarm roots: `<base>/grounding-swarm-<uid>`. Each
/// user has their own, so no user can create, rename or block another's swarms.
pub fn user_root() -> String {
    format!("{}/{ROOT_DIR}-{}", shm_base(), current_uid())
}

/// The swarm's private iceoryx2 root directory.
pub fn swarm_root(swarm: &str) -> String {
    format!("{}/{swarm}", user_root())
}

/// The prefix shared by the shared-memory files of every run of the swarm by
/// this user (they live directly in /dev/shm); a run's own adds its run id.
pub fn swarm_prefix(swarm: &str) -> String {
    // `.` cannot occur in a swarm name, so no prefix is a prefix of another swarm's.
    format!("gs.{}.{swarm}.", current_uid())
}

/// Checks that `path`, a directory that holds swarms, is this user's alone, as
/// ssh checks a key file: a directory (not a link), owned by the user, with no
/// access for group or others.
fn check_private(path: &str) -> Result<(), ProtocolError> {
    use std::os::unix::fs::MetadataExt;
    let unsafe_root = |why: String| ProtocolError::UnsafeRoot {
        path: path.to_string(),
        why,
    };
    let m = std::fs::symlink_metadata(path).map_err(|e| ProtocolError::Io {
        what: format!("reading {path}"),
        detail: e.to_string(),
    })?;
    if !m.file_type().is_dir() {
        return Err(unsafe_root("it is not a directory".into()));
    }
    let me = current_uid();
    if m.uid() != me {
        return Err(unsafe_root(format!(
            "it is owned by uid {}, not by this user (uid {me}); remove it",
            m.uid()
        )));
    }
    if m.mode() & 0o077 != 0 {
        return Err(unsafe_root(format!(
            "its mode is {:04o}: group and others may use it; it must be 0700",
            m.mode() & 0o7777
        )));
    }
    Ok(())
}

/// Checks the base: a directory others may write to must be sticky (as
/// /dev/shm is), or they could rename the users' directories in it.
fn check_base(base: &str) -> Result<(), ProtocolError> {
    use std::os::unix::fs::MetadataExt;
    let m = std::fs::metadata(base).map_err(|e| ProtocolError::Io {
        what: format!("reading the shm base {base}"),
        detail: e.to_string(),
    })?;
    if m.mode() & 0o022 != 0 && m.mode() & 0o1000 == 0 {
        return Err(ProtocolError::UnsafeRoot {
            path: base.to_string(),
            why: format!(
                "its mode is {:04o}: others may write to it and it is not sticky, so they could rename the swarms in it (set {SHM_BASE_ENV} to another directory)",
                m.mode() & 0o7777
            ),
        });
    }
    Ok(())
}

fn config_with_prefix(swarm: &str, run_id: &str) -> Result<Config, ProtocolError> {
    let mut cfg = Config::default();
    let prefix = format!("{}{run_id}.", swarm_prefix(swarm));
    cfg.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|_| ProtocolError::InvalidIceoryxName(prefix.clone()))?;
    let root = format!("{}/", swarm_root(swarm));
    let path =
        Path::new(root.as_bytes()).map_err(|_| ProtocolError::InvalidIceoryxName(root.clone()))?;
    cfg.global.set_root_path(&path);
    cfg.global.node.cleanup_dead_nodes_on_creation = false;
    cfg.global.node.cleanup_dead_nodes_on_destruction = false;
    cfg.global.service.cleanup_dead_nodes_on_open = false;
    Ok(cfg)
}

/// The iceoryx2 configuration of a running swarm: its own root and prefix (with
/// the run id its coordinator wrote), and the per-open dead-node scans switched
/// off (they made bring-up O(N²); the coordinator cleans dead nodes explicitly
/// at start and after a crash). [`ProtocolError::NotSetUp`] while nothing of
/// the swarm exists; refused when the user's root is not theirs alone.
pub fn swarm_config(swarm: &str) -> Result<Config, ProtocolError> {
    check_swarm_name(swarm)?;
    let user = user_root();
    if !std::path::Path::new(&user).exists() {
        return Err(ProtocolError::NotSetUp(swarm.to_string()));
    }
    check_private(&user)?;
    let id_path = format!("{}/{RUN_ID_FILE}", swarm_root(swarm));
    let run_id = match std::fs::read_to_string(&id_path) {
        Ok(s) => s.trim().to_string(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(ProtocolError::NotSetUp(swarm.to_string()));
        }
        Err(e) => {
            return Err(ProtocolError::Io {
                what: format!("reading {id_path}"),
                detail: e.to_string(),
            });
        }
    };
    if run_id.is_empty() || !run_id.bytes().all(|c| c.is_ascii_hexdigit()) {
        return Err(ProtocolError::NotSetUp(swarm.to_string()));
    }
    config_with_prefix(swarm, &run_id)
}

/// Makes a new swarm's root — the user's root (0700, checked) and the swarm's
/// (0700), with a fresh random run id in it (0600) — and returns its
/// configuration. The coordinator's, after it removed any stale root of the
/// same swarm.
pub fn create_swarm_config(swarm: &str) -> Result<Config, ProtocolError> {
    use std::io::{Read, Write};
    use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt};
    check_swarm_name(swarm)?;
    let io = |what: String| {
        move |e: std::io::Error| ProtocolError::Io {
            what,
            detail: e.to_string(),
        }
    };
    let base = shm_base();
    check_base(&base)?;
    let user = user_root();
    match std::fs::DirBuilder::new().mode(0o700).create(&user) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(io(format!("creating {user}"))(e)),
    }
    check_private(&user)?;
    let root = swarm_root(swarm);
    std::fs::DirBuilder::new()
        .mode(0o700)
        .create(&root)
        .map_err(io(format!("creating {root}")))?;
    let mut bytes = [0u8; 8];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .map_err(io("reading /dev/urandom".into()))?;
    let run_id: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    let id_path = format!("{root}/{RUN_ID_FILE}");
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(&id_path)
        .and_then(|mut f| f.write_all(run_id.as_bytes()))
        .map_err(io(format!("writing {id_path}")))?;
    config_with_prefix(swarm, &run_id)
}

fn service(swarm: &str, rest: &str) -> Result<ServiceName, ProtocolError> {
    let s = format!("{swarm}/{rest}");
    ServiceName::new(&s).map_err(|_| ProtocolError::InvalidIceoryxName(s))
}

/// `S/plan`.
pub fn plan_service(swarm: &str) -> Result<ServiceName, ProtocolError> {
    service(swarm, "plan")
}

/// `S/agent/<i>/state`.
pub fn state_service(swarm: &str, id: usize) -> Result<ServiceName, ProtocolError> {
    service(swarm, &format!("agent/{id}/state"))
}

/// `S/control`.
pub fn control_service(swarm: &str) -> Result<ServiceName, ProtocolError> {
    service(swarm, "control")
}

/// The directory of the swarm's wake sockets (created by the coordinator, inside
/// the swarm root so that it goes with it).
pub fn wake_dir(swarm: &str) -> String {
    format!("{}/{WAKE_DIR}", swarm_root(swarm))
}

/// `<root>/wake/<i>`: the socket agent i waits on for a new tick (see [`crate::wake`]).
pub fn wake_socket(swarm: &str, id: usize) -> std::path::PathBuf {
    std::path::PathBuf::from(format!("{}/{id}", wake_dir(swarm)))
}

/// The agents the coordinator wakes: every wake group's leader.
pub fn group_leaders(n: usize) -> Vec<usize> {
    wake_groups(n).into_iter().map(|g| g.start).collect()
}

/// The agents the leader of wake group `group` of N agents wakes: the group's
/// other members.
pub fn group_followers(n: usize, group: usize) -> Vec<usize> {
    wake_groups(n)
        .get(group)
        .map(|g| g.clone().skip(1).collect())
        .unwrap_or_default()
}

/// [`AgentPlan::pin`]: the scheduler places the agent.
pub const PIN_NONE: u64 = 0;
/// [`AgentPlan::pin`]: the agent runs on its wake group's CPU; groups round-robin
/// over the CPUs, so a leader and the members it wakes share one, and a wake-up is
/// a local one instead of an inter-processor interrupt, which is dear on a
/// virtual machine (docs/speed.md: pinned against `--no-pin`).
pub const PIN_BY_GROUP: u64 = 1;
/// [`AgentPlan::pin`]: every agent, and the coordinator, runs on the first CPU —
/// for a paced swarm whose steps fill a small part of the period: the whole
/// step's cascade of wake-ups stays on one warm CPU and the other one sleeps
/// (measured with `scripts/bench-idle.sh`; figures in docs/speed.md).
pub const PIN_PACKED: u64 = 2;

/// The CPU (an index into the CPUs a process may run on, `cpus` of them) that an
/// agent of wake group `group` placed by `pin` runs on; `None`: wherever the
/// scheduler puts it.
pub fn pin_cpu(pin: u64, group: u64, cpus: usize) -> Option<usize> {
    match pin {
        PIN_BY_GROUP => Some((group % cpus.max(1) as u64) as usize),
        PIN_PACKED => Some(0),
        _ => None,
    }
}

/// The wake groups of N agents: contiguous id ranges of ⌈√N⌉; the first id of each
/// is its leader.
pub fn wake_groups(n: usize) -> Vec<std::ops::Range<usize>> {
    let size = (n as f64).sqrt().ceil().max(1.0) as usize;
    (0..n).step_by(size).map(|s| s..(s + size).min(n)).collect()
}

/// `S/attack`: the fault-injection port (a compromised node's channel). The
/// coordinator creates it and its relay reads it; the defender is not told.
///
/// A blackboard, not publish-subscribe: an attacker exits right after injecting,
/// and a publisher's samples vanish with it. Orders live in a ring of
/// [`ATTACK_SLOTS`] entries owned by the service, with a count; a blackboard has
/// one writer at a time, which serialises concurrent attackers (each takes the
/// writer, appends, and lets go; a writer left by a killed attacker is reclaimed).
pub fn attack_service(swarm: &str) -> Result<ServiceName, ProtocolError> {
    service(swarm, "attack")
}

/// `S/orders`: the attack orders as the coordinator delivers them to the agents,
/// each stamped with the step it applies at; attackers read their receipt here.
pub fn orders_service(swarm: &str) -> Result<ServiceName, ProtocolError> {
    service(swarm, "orders")
}

/// Orders either ring holds: at most this many orders are in flight (appended and
/// not yet read by every agent), and at most this many take effect at one step.
pub const ATTACK_SLOTS: usize = 64;
/// Key of the order count (a `u64`) in the attack board.
pub const ATTACK_COUNT_KEY: u64 = u64::MAX;
/// Key of the count of orders delivered (a `u64`) in the orders board.
pub const TAKEN_KEY: u64 = u64::MAX;
/// Key of the count of receipts written (a `u64`: orders taken off this host's
/// port) in the orders board.
pub const RECEIPTS_KEY: u64 = u64::MAX - 1;
/// Key of the first of [`ATTACK_SLOTS`] receipt slots in the orders board
/// (receipt `s` at `RECEIPT_BASE + s % ATTACK_SLOTS`).
pub const RECEIPT_BASE: u64 = 1 << 32;
/// Readers of the attack and orders boards beyond the agents and the
/// coordinator: attackers (and, on the coordinator's host of a swarm across
/// several, the bridge that appends the other hosts' orders).
pub const ATTACK_EXTRA_READERS: usize = 8;
/// How long the attack port's one writer may be held before whoever waits
/// for it presumes its holder dead and reclaims the dead nodes' resources (a
/// no-op while the holder lives).
pub const ATTACK_WRITER_RECLAIM: std::time::Duration = std::time::Duration::from_millis(200);
/// Orders a scenario may list (they are injected before step 0).
pub const ATTACK_BUFFER: usize = ATTACK_SLOTS / 2;
/// Words of a bit set of agents on the wire ([`AgentSet::words`]).
pub const TARGET_WORDS: usize = AgentSet::WORDS;

/// One attack order: which agents, from which step, doing what. One sample carries
/// every target of one attacker invocation.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("grounding_swarm::AttackOrder")]
pub struct AttackOrder {
    /// Bit i set: agent i obeys.
    pub targets: [u64; TARGET_WORDS],
    /// First step the order applies to (x(at + 1) is the first state it shapes).
    pub at: u64,
    /// Last disturbed step (`disturb`).
    pub until: u64,
    /// [`AttackOrder::FREEZE`] … [`AttackOrder::RELEASE`].
    pub kind: u32,
    /// Bit 0: `c` given; bit 1: `abar` given.
    pub flags: u32,
    /// The sending process's id (as it says: what the run directory records).
    pub source: u32,
    /// The host whose port the order came through, as the coordinator's
    /// host's bridge stamps it: 0, the coordinator's own; h + 1, host h of the
    /// hosts file.
    pub origin: u32,
    /// Freeze value.
    pub c: [f64; MAX_DIM],
    /// Ā, row-major MAX_DIM×MAX_DIM block.
    pub abar: [f64; MAX_DIM * MAX_DIM],
    /// K1 (hijack).
    pub k1: [f64; MAX_DIM],
    /// c1 (hijack).
    pub c1: f64,
    /// w (disturb).
    pub w: f64,
}

impl AttackOrder {
    /// Mode 1.
    pub const FREEZE: u32 = 1;
    /// Mode 2.
    pub const CUT_INPUT: u32 = 2;
    /// Mode 3.
    pub const HIJACK: u32 = 3;
    /// Additive input.
    pub const DISTURB: u32 = 4;
    /// Back to the law.
    pub const RELEASE: u32 = 5;

    /// An empty slot (no target, unknown kind).
    pub const NONE: AttackOrder = AttackOrder {
        targets: [0; TARGET_WORDS],
        at: 0,
        until: 0,
        kind: 0,
        flags: 0,
        source: 0,
        origin: 0,
        c: [0.0; MAX_DIM],
        abar: [0.0; MAX_DIM * MAX_DIM],
        k1: [0.0; MAX_DIM],
        c1: 0.0,
        w: 0.0,
    };

    /// Encodes an order for `targets`, sent by this process.
    pub fn new(targets: &AgentSet, order: &Order) -> AttackOrder {
        use law::Grounding as G;
        let mut o = AttackOrder {
            at: order.at,
            targets: targets.words(),
            source: std::process::id(),
            ..AttackOrder::NONE
        };
        match order.what {
            G::Freeze { c } => {
                o.kind = Self::FREEZE;
                if let Some(c) = c {
                    o.c = c;
                    o.flags |= 1;
                }
            }
            G::CutInput { abar } => {
                o.kind = Self::CUT_INPUT;
                if let Some(a) = abar {
                    o.abar = a;
                    o.flags |= 2;
                }
            }
            G::Hijack { k1, c1 } => {
                o.kind = Self::HIJACK;
                o.k1 = k1;
                o.c1 = c1;
            }
            G::Disturb { w, until } => {
                o.kind = Self::DISTURB;
                o.w = w;
                o.until = until;
            }
            G::Release => o.kind = Self::RELEASE,
        }
        o
    }

    /// Whether agent `id` is targeted.
    pub fn targets(&self, id: usize) -> bool {
        AgentSet::from_words(self.targets).contains(id)
    }

    /// Decodes the order (None for an unknown kind: ignored, never guessed).
    pub fn order(&self) -> Option<Order> {
        use law::Grounding as G;
        let what = match self.kind {
            Self::FREEZE => G::Freeze {
                c: (self.flags & 1 != 0).then_some(self.c),
            },
            Self::CUT_INPUT => G::CutInput {
                abar: (self.flags & 2 != 0).then_some(self.abar),
            },
            Self::HIJACK => G::Hijack {
                k1: self.k1,
                c1: self.c1,
            },
            Self::DISTURB => G::Disturb {
                w: self.w,
                until: self.until,
            },
            Self::RELEASE => G::Release,
            _ => return None,
        };
        Some(Order { at: self.at, what })
    }
}

/// An attack order as the relay delivered it: `order.at` is the step at which
/// every target applies it.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
#[type_name("grounding_swarm::Delivered")]
pub struct Delivered {
    /// The order's sequence number on `S/attack` ([`NO_STEP`]: an empty slot).
    pub sequence: u64,
    /// The order, `at` rewritten to the step it applies at; an order the relay
    /// refused (an unknown kind, a target beyond N) has `kind` 0 and is ignored.
    pub order: AttackOrder,
}

impl Delivered {
    /// An empty slot.
    pub const NONE: Delivered = Delivered {
        sequence: NO_STEP,
        order: AttackOrder::NONE,
    };
}

/// What became of order `sequence` of a host's attack port: the attacker's
/// receipt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("grounding_swarm::OrderReceipt")]
pub struct OrderReceipt {
    /// The order's sequence number on this host's `S/attack` ([`NO_STEP`]:
    /// an empty slot).
    pub sequence: u64,
    /// The step every target applies it at; [`NO_STEP`]: refused.
    pub applied: u64,
}

impl OrderReceipt {
    /// An empty slot.
    pub const NONE: OrderReceipt = OrderReceipt {
        sequence: NO_STEP,
        applied: NO_STEP,
    };

    /// The receipt of order `sequence` of the port, as `delivered`.
    pub fn of(sequence: u64, delivered: &Delivered) -> OrderReceipt {
        OrderReceipt {
            sequence,
            applied: match delivered.order.kind {
                0 => NO_STEP,
                _ => delivered.order.at,
            },
        }
    }
}

/// Node name of the coordinator.
pub const COORDINATOR_NODE: &str = "coordinator";
/// Node name of a bridge: on a host without the coordinator it owns that
/// host's boards as the coordinator owns its own.
pub const BRIDGE_NODE: &str = "bridge";

/// Node name of agent `id`.
pub fn agent_node_name(id: usize) -> String {
    format!("agent-{id}")
}

/// Node name of an attacker process.
pub fn attacker_node_name(pid: u32) -> String {
    format!("attacker-{pid}")
}

/// Parses an agent node name back into its id.
pub fn agent_id_of_node(name: &str) -> Option<usize> {
    name.strip_prefix("agent-")?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wake_groups_round_robin_over_the_cpus() {
        // Groups alternate over 2 CPUs; a single CPU takes every group.
        let groups = wake_groups(200).len() as u64;
        let on_first = (0..groups)
            .filter(|&g| pin_cpu(PIN_BY_GROUP, g, 2) == Some(0))
            .count() as u64;
        assert_eq!(on_first, groups.div_ceil(2));
        assert!((0..groups).all(|g| {
            pin_cpu(PIN_BY_GROUP, g, 1) == Some(0) && pin_cpu(PIN_BY_GROUP, g, 0) == Some(0)
        }));
        assert_eq!(pin_cpu(PIN_BY_GROUP, 5, 4), Some(1));
        // Packed: all on the first; unpinned: nowhere in particular.
        assert!((0..groups).all(|g| pin_cpu(PIN_PACKED, g, 2) == Some(0)));
        assert!((0..groups).all(|g| pin_cpu(PIN_NONE, g, 2).is_none()));
    }

    #[test]
    fn names() {
        assert!(check_swarm_name("demo-1_x").is_ok());
        assert!(check_swarm_name("").is_err());
        assert!(check_swarm_name("a/b").is_err());
        assert!(check_swarm_name("../x").is_err());
        assert!(check_swarm_name(&"x".repeat(41)).is_err());
        assert_eq!(agent_id_of_node(&agent_node_name(17)), Some(17));
        assert_eq!(agent_id_of_node("coordinator"), None);
        assert!(state_service("demo", 3).is_ok());
        assert_eq!(slot(7), 1);
        let g = wake_groups(20);
        assert_eq!(g.len(), 4);
        assert_eq!(g[3], 15..20);
        assert_eq!(g.iter().map(|r| r.len()).sum::<usize>(), 20);
        assert_eq!(wake_groups(2), vec![0..2]);
        assert_eq!(wake_groups(1), vec![0..1]);
        let order = Order {
            at: 50,
            what: law::Grounding::Hijack {
                k1: [0.5; MAX_DIM],
                c1: 1.0,
            },
        };
        let wire = AttackOrder::new(&AgentSet::from_ids(&[6, 10, 700]).unwrap(), &order);
        assert!(wire.targets(6) && wire.targets(10) && wire.targets(700) && !wire.targets(7));
        assert_eq!(wire.order(), Some(order));
    }

    #[test]
    fn config_is_private_to_the_swarm_and_the_user() {
        let uid = current_uid();
        let c = config_with_prefix("t1", "0123abcd").unwrap();
        assert_eq!(
            c.global.prefix.as_bytes(),
            format!("gs.{uid}.t1.0123abcd.").as_bytes()
        );
        assert!(swarm_root("t1").ends_with(&format!("/grounding-swarm-{uid}/t1")));
        assert!(!c.global.service.cleanup_dead_nodes_on_open);
    }

    #[test]
    fn a_root_open_to_others_or_not_a_directory_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("gs-private-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let d = dir.to_str().unwrap().to_string();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).unwrap();
        assert_eq!(check_private(&d), Ok(()));
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o750)).unwrap();
        let e = check_private(&d).unwrap_err().to_string();
        assert!(e.contains("mode is 0750") && e.contains("0700"), "{e}");
        let file = dir.join("f");
        std::fs::write(&file, "").unwrap();
        let e = check_private(file.to_str().unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a directory"), "{e}");
        // A world-writable base must be sticky.
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = check_base(&d).unwrap_err().to_string();
        assert!(e.contains("not sticky"), "{e}");
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o1777)).unwrap();
        assert_eq!(check_base(&d), Ok(()));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
