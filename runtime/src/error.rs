//! Why a run did not complete ([`RunError`], the runtime's one error; an
//! observer's [`ObserveError`] becomes one), and how an error names many
//! agents ([`abbreviate`]).

use agent::protocol::{self, IpcError};
use thiserror::Error;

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

/// Why pushing a step ended the run.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ObserveError {
    /// Occurs when a state left f64 (∞ or NaN): the run ends at that step.
    #[error("overflow at step {step}: the states of agents {agents} are no longer finite")]
    Overflow {
        /// The step whose states overflowed.
        step: u64,
        /// The agents, abbreviated.
        agents: String,
    },
    /// Occurs when an observer cannot write what it was handed.
    #[error("recording: {0}")]
    Io(#[from] std::io::Error),
}

impl From<ObserveError> for RunError {
    fn from(e: ObserveError) -> RunError {
        match e {
            ObserveError::Overflow { step, agents } => RunError::Overflow { step, agents },
            ObserveError::Io(e) => RunError::Io(e),
        }
    }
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
