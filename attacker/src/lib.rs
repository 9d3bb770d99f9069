//! # attacker
//!
//! Grounds agents of a running swarm. An attack is a [`law::Attack`] (from the
//! command line, [`cli`], or a scenario's `[[attack]]`), checked against the swarm's
//! plan ([`law::Attack::resolve`]: node ids, vector sizes, finiteness), and
//! published on the swarm's fault-injection port (`S/attack`) as one
//! [`agent::protocol::AttackOrder`]. The targeted agents apply it at the step it
//! names; the coordinator is not told.

pub mod cli;

use agent::protocol::{self, AgentPlan, AttackOrder, SwarmInfo, Tick};
use iceoryx2::prelude::*;
use law::{AgentSet, Attack, Resolved};
use std::time::{Duration, Instant};
use thiserror::Error;

use agent::protocol::Ipc;

/// Why an attack cannot be made.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum AttackError {
    /// Occurs when the swarm name is invalid.
    #[error(transparent)]
    Protocol(#[from] protocol::ProtocolError),
    /// Occurs when no swarm of that name is running.
    #[error("swarm {swarm:?} is not running (waited {waited:.1} s)")]
    NoSwarm {
        /// Swarm.
        swarm: String,
        /// Seconds waited.
        waited: f64,
    },
    /// Occurs when the attack does not fit the swarm (ids, sizes, NaN).
    #[error(transparent)]
    Invalid(#[from] law::AttackError),
    /// Occurs when an iceoryx2 operation fails.
    #[error("{what}: {detail}")]
    Ipc {
        /// What was attempted.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
}

impl AttackError {
    /// Whether the error is the user's input (exit 2) rather than a failure.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, AttackError::Ipc { .. })
    }
}

fn ipc<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> AttackError {
    let what = what.into();
    move |e| AttackError::Ipc {
        what,
        detail: format!("{e:?}"),
    }
}

/// What an injection did.
#[derive(Debug, Clone, PartialEq)]
pub struct Injection {
    /// The checked attack.
    pub resolved: Resolved,
    /// The last step the swarm had issued when the order went out (None: not started).
    pub swarm_step: Option<u64>,
    /// Whether the order named a step already passed (it applies from the next step).
    pub late: bool,
    /// The order's sequence number on the swarm's attack port.
    pub sequence: u64,
}

/// Slice of the wait for a swarm to appear.
const POLL: Duration = Duration::from_millis(20);
/// How long to wait for another attacker to release the attack port's writer.
const WRITER_PATIENCE: Duration = Duration::from_secs(5);

/// Joins swarm `swarm`, checks the attack against its plan, and publishes it.
pub fn inject(swarm: &str, raw: &Attack, join_timeout: Duration) -> Result<Injection, AttackError> {
    let cfg = protocol::swarm_config(swarm)?;
    let start = Instant::now();
    let no_swarm = |start: Instant| AttackError::NoSwarm {
        swarm: swarm.to_string(),
        waited: start.elapsed().as_secs_f64(),
    };
    while !std::path::Path::new(&protocol::swarm_root(swarm)).is_dir() {
        if start.elapsed() >= join_timeout {
            return Err(no_swarm(start));
        }
        std::thread::sleep(POLL);
    }
    let name =
        NodeName::new(&format!("attacker-{}", std::process::id())).map_err(ipc("node name"))?;
    let node = NodeBuilder::new()
        .name(&name)
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(ipc("creating the attacker's node"))?;
    let plan_svc = loop {
        match node
            .service_builder(&protocol::plan_service(swarm)?)
            .blackboard_opener::<u64>()
            .max_readers(1)
            .max_nodes(1)
            .open()
        {
            Ok(s) => break s,
            Err(_) if start.elapsed() < join_timeout => std::thread::sleep(POLL),
            Err(_) => return Err(no_swarm(start)),
        }
    };
    let reader = plan_svc
        .reader_builder()
        .create()
        .map_err(ipc("plan reader"))?;
    let info = reader
        .entry::<SwarmInfo>(&protocol::INFO_KEY)
        .map_err(ipc("plan info"))?;
    while info.get().ready == 0 {
        if start.elapsed() >= join_timeout {
            return Err(no_swarm(start));
        }
        std::thread::sleep(POLL);
    }
    let n = info.get().n_agents as usize;
    // Every agent shares the dynamics; the first target's plan gives them (an id
    // out of range is reported by `resolve` before it is looked up).
    let probe = raw.nodes.iter().copied().find(|&v| v < n).unwrap_or(0);
    let plan = *reader
        .entry::<AgentPlan>(&(probe as u64))
        .map_err(ipc("agent plan"))?
        .get();
    let resolved = raw.resolve(n, &plan.law())?;
    let tick = *node
        .service_builder(&protocol::control_service(swarm)?)
        .blackboard_opener::<u64>()
        .max_readers(1)
        .max_nodes(1)
        .open()
        .map_err(ipc("opening the control board"))?
        .reader_builder()
        .create()
        .map_err(ipc("control reader"))?
        .entry::<Tick>(&protocol::TICK_KEY)
        .map_err(ipc("tick entry"))?
        .get();
    let swarm_step = (tick.command == protocol::Command::RUN).then_some(tick.step);
    let board = node
        .service_builder(&protocol::attack_service(swarm)?)
        .blackboard_opener::<u64>()
        .max_readers(1)
        .max_nodes(1)
        .open()
        .map_err(ipc("opening the attack port"))?;
    let count_reader = board
        .reader_builder()
        .create()
        .map_err(ipc("attack count reader"))?
        .entry::<u64>(&protocol::ATTACK_COUNT_KEY)
        .map_err(ipc("attack count"))?;
    // One writer at a time: another attacker holding it makes us wait our turn.
    let writer = loop {
        match board.writer_builder().create() {
            Ok(w) => break w,
            Err(_) if start.elapsed() < join_timeout + WRITER_PATIENCE => std::thread::sleep(POLL),
            Err(e) => return Err(ipc("taking the attack port's writer")(e)),
        }
    };
    let count = *count_reader.get();
    let slot = count % protocol::ATTACK_SLOTS as u64;
    writer
        .entry::<AttackOrder>(&slot)
        .map_err(ipc("attack slot"))?
        .update_with_copy(AttackOrder::new(
            &AgentSet::from_ids(&resolved.nodes)
                .map_err(|e| law::AttackError::Nodes(e.to_string()))?,
            &resolved.order,
        ));
    // The count last: an agent that sees it finds the order already written.
    writer
        .entry::<u64>(&protocol::ATTACK_COUNT_KEY)
        .map_err(ipc("attack count writer"))?
        .update_with_copy(count + 1);
    drop(writer);
    Ok(Injection {
        late: swarm_step.is_some_and(|s| s >= resolved.order.at),
        swarm_step,
        sequence: count,
        resolved,
    })
}
