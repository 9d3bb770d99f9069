//! # attacker
//!
//! Grounds agents of a running swarm. An attack is a [`law::Attack`] (from the
//! command line, [`cli`], or a scenario's `[[attack]]`), checked against the swarm's
//! plan ([`law::Attack::resolve`]: node ids, vector sizes, finiteness), and
//! published on the swarm's fault-injection port (`S/attack`) as one
//! [`agent::protocol::AttackOrder`]. The coordinator's relay stamps it with the
//! step at which every target applies it (the one named, or the next step not
//! yet issued if that has passed) and delivers it; the attacker reads that step
//! back as its receipt. The defender is not told.

pub mod cli;

use agent::protocol::{
    self, AgentPlan, AttackOrder, AttackSender, ClockReader, IpcError, PlanReader, Receipt,
    SendError, Tick,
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
    /// Occurs when no swarm of that name exists (or none became ready in time).
    #[error("swarm {swarm:?} is not running ({why})")]
    NoSwarm {
        /// Swarm.
        swarm: String,
        /// What was seen, and how long was waited.
        why: String,
    },
    /// Occurs when the attack does not fit the swarm (ids, sizes, NaN, magnitude).
    #[error(transparent)]
    Invalid(#[from] law::AttackError),
    /// Occurs when the attack port did not take the order (full until the deadline).
    #[error(transparent)]
    Port(#[from] SendError),
    /// Occurs when the order was appended but never applied.
    #[error("order #{sequence} was not applied: {why}")]
    NotApplied {
        /// The order's sequence number.
        sequence: u64,
        /// Why.
        why: String,
    },
    /// Occurs when an IPC operation fails.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

impl AttackError {
    /// Whether the error is the user's input (exit 2) rather than a failure.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            AttackError::Protocol(_) | AttackError::NoSwarm { .. } | AttackError::Invalid(_)
        )
    }
}

/// What an injection did.
#[derive(Debug, Clone, PartialEq)]
pub struct Injection {
    /// The checked attack.
    pub resolved: Resolved,
    /// The order's sequence number on the swarm's attack port.
    pub sequence: u64,
    /// The step from which every target applies it (the one asked for, or the
    /// first step not yet issued when the order arrived after it); None when
    /// the coordinator had not taken it yet when the attacker stopped waiting
    /// (it stays on the port, which never overwrites an order not taken).
    pub applied: Option<u64>,
    /// The step the swarm was at when the receipt came (None: not started).
    pub swarm_step: Option<u64>,
}

/// How long an attacker waits.
#[derive(Debug, Clone, Copy)]
pub struct Patience {
    /// For a swarm to appear (nothing of it exists yet).
    pub appear: Duration,
    /// For a swarm being set up to be ready, and for the coordinator to take the order.
    pub join: Duration,
}

/// Slice of every wait.
const POLL: Duration = Duration::from_millis(5);

/// Joins swarm `swarm`, checks the attack against its plan, appends it to the
/// attack port, and waits for the coordinator's receipt: the step it applies at.
pub fn inject(swarm: &str, raw: &Attack, wait: Patience) -> Result<Injection, AttackError> {
    protocol::check_swarm_name(swarm)?;
    let start = Instant::now();
    let no_swarm = |why: String| AttackError::NoSwarm {
        swarm: swarm.to_string(),
        why,
    };
    // Look before creating a node, so a missing swarm leaves no files behind.
    let root = protocol::swarm_root(swarm);
    while !std::path::Path::new(&root).is_dir() {
        if start.elapsed() >= wait.appear {
            return Err(no_swarm(if wait.appear.is_zero() {
                "nothing of it exists; --wait-for-swarm waits for one being started".into()
            } else {
                format!(
                    "nothing of it appeared within {:.1} s",
                    wait.appear.as_secs_f64()
                )
            }));
        }
        std::thread::sleep(POLL);
    }
    let joined = Instant::now();
    let not_ready = |joined: Instant| {
        no_swarm(format!(
            "it was not ready within {:.1} s",
            joined.elapsed().as_secs_f64()
        ))
    };
    let cfg = loop {
        match protocol::swarm_config(swarm) {
            Ok(cfg) => break cfg,
            Err(protocol::ProtocolError::NotSetUp(_)) if joined.elapsed() < wait.join => {
                std::thread::sleep(POLL)
            }
            Err(protocol::ProtocolError::NotSetUp(_)) => return Err(not_ready(joined)),
            Err(e) => return Err(e.into()),
        }
    };
    let node = protocol::swarm_node(&cfg, &protocol::attacker_node_name(std::process::id()))?;
    let plans = loop {
        match PlanReader::open(&node, swarm) {
            Ok(p) => break p,
            Err(_) if joined.elapsed() < wait.join => std::thread::sleep(POLL),
            Err(_) => return Err(not_ready(joined)),
        }
    };
    while plans.info().ready == 0 {
        if joined.elapsed() >= wait.join {
            return Err(not_ready(joined));
        }
        std::thread::sleep(POLL);
    }
    let n = plans.info().n_agents as usize;
    let agents: Vec<AgentPlan> = (0..n).map(|i| plans.agent(i)).collect::<Result<_, _>>()?;
    // Every agent shares the dynamics; the largest degree bounds how often a
    // frozen value reaches one neighbour.
    let max_degree = agents.iter().map(|p| p.degree as usize).max().unwrap_or(0);
    let law = agents
        .first()
        .map(AgentPlan::law)
        .ok_or_else(|| not_ready(joined))?;
    let resolved: Resolved = raw.resolve(n, max_degree, &law)?;
    let clock = ClockReader::open(&node, swarm)?;
    let targets =
        AgentSet::from_ids(&resolved.nodes).map_err(|e| law::AttackError::Nodes(e.to_string()))?;
    // One writer at a time: another attacker holding it makes us wait our turn.
    let deadline = Instant::now() + wait.join;
    let sender = AttackSender::open(&node, swarm)?;
    let sequence = sender.send(
        &node,
        &AttackOrder::new(&targets, &resolved.order),
        deadline,
    )?;
    let not_applied = |why: String| AttackError::NotApplied { sequence, why };
    loop {
        match sender.receipt(sequence) {
            Receipt::Applies(applied) => {
                let tick = clock.tick();
                return Ok(Injection {
                    swarm_step: (tick.command == protocol::Command::RUN).then_some(tick.step),
                    resolved,
                    sequence,
                    applied: Some(applied),
                });
            }
            Receipt::Refused => {
                return Err(not_applied(
                    "the coordinator refused it (see its run.log)".into(),
                ));
            }
            Receipt::Unknown => {
                return Err(not_applied(
                    "its receipt was overwritten by later orders before it was read".into(),
                ));
            }
            Receipt::Waiting => {}
        }
        let tick: Tick = clock.tick();
        if tick.command.ends() {
            return Err(not_applied(format!(
                "the swarm ended at step {} before taking it",
                tick.step
            )));
        }
        if Instant::now() >= deadline {
            // Accepted and safe on the port: the coordinator takes it later.
            return Ok(Injection {
                swarm_step: (tick.command == protocol::Command::RUN).then_some(tick.step),
                resolved,
                sequence,
                applied: None,
            });
        }
        std::thread::sleep(POLL);
    }
}
