//! # attacker
//!
//! Grounds agents of a running swarm. An attack is a [`law::Attack`] (from the
//! command line, [`cli`], or a scenario's `[[attack]]`), checked against the swarm's
//! plan ([`law::Attack::resolve`]: node ids, vector sizes, finiteness), and
//! published on the swarm's fault-injection port (`S/attack`) as one
//! [`agent::protocol::AttackOrder`]. The targeted agents apply it at the step it
//! names; the coordinator is not told.

pub mod cli;

use agent::protocol::{
    self, AgentPlan, AttackOrder, AttackSender, ClockReader, IpcError, PlanReader, Tick,
};
use law::{AgentSet, Attack, Resolved};
use std::time::{Duration, Instant};
use thiserror::Error;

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
    /// Occurs when an IPC operation fails.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

impl AttackError {
    /// Whether the error is the user's input (exit 2) rather than a failure.
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, AttackError::Ipc(_))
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
    // Look before creating a node, so a missing swarm leaves no files behind.
    while !std::path::Path::new(&protocol::swarm_root(swarm)).is_dir() {
        if start.elapsed() >= join_timeout {
            return Err(no_swarm(start));
        }
        std::thread::sleep(POLL);
    }
    let node = protocol::swarm_node(&cfg, &format!("attacker-{}", std::process::id()))?;
    let plans = loop {
        match PlanReader::open(&node, swarm) {
            Ok(p) => break p,
            Err(_) if start.elapsed() < join_timeout => std::thread::sleep(POLL),
            Err(_) => return Err(no_swarm(start)),
        }
    };
    while plans.info().ready == 0 {
        if start.elapsed() >= join_timeout {
            return Err(no_swarm(start));
        }
        std::thread::sleep(POLL);
    }
    let n = plans.info().n_agents as usize;
    // Every agent shares the dynamics; the first target's plan gives them (an id
    // out of range is reported by `resolve` before it is looked up).
    let probe = raw.nodes.iter().copied().find(|&v| v < n).unwrap_or(0);
    let plan: AgentPlan = plans.agent(probe)?;
    let resolved: Resolved = raw.resolve(n, &plan.law())?;
    let tick: Tick = ClockReader::open(&node, swarm)?.tick();
    let swarm_step = (tick.command == protocol::Command::RUN).then_some(tick.step);
    let targets =
        AgentSet::from_ids(&resolved.nodes).map_err(|e| law::AttackError::Nodes(e.to_string()))?;
    // One writer at a time: another attacker holding it makes us wait our turn.
    let sequence = AttackSender::open(&node, swarm)?.send(
        &AttackOrder::new(&targets, &resolved.order),
        start + join_timeout + WRITER_PATIENCE,
    )?;
    Ok(Injection {
        late: swarm_step.is_some_and(|s| s >= resolved.order.at),
        swarm_step,
        sequence,
        resolved,
    })
}
