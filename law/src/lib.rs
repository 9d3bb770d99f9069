//! # law
//!
//! What one agent computes, and nothing else: the consensus law (eqs. 1, 2 with
//! formation offsets, [`step`]), the grounding modes an attacker can impose
//! ([`attack`]: how a user writes one, how it is checked, how it takes effect),
//! the set of agent ids ([`AgentSet`]), and [`AgentStepper`], the one piece of
//! code that turns an agent's schedule and the control of a tick into its next
//! state; and what a network's states say about consensus ([`measure`]). The agent process, the coordinator's reference simulator and the
//! defender's identification all call the stepper, so their arithmetic is the
//! same by construction, not by copies kept in step.
//!
//! **Invariant:** no IPC, no processes, no logging, no clock: every function here
//! is deterministic in its arguments. A transport, a recorder or a log sits
//! around this crate, never inside it.

pub mod attack;
pub mod measure;
pub mod noise;
mod set;
pub mod step;
mod stepper;

pub use attack::Mode;
pub use attack::{Attack, AttackError, AttackMode, Effect, Grounding, Order, Resolved, Schedule};
pub use measure::disagreement;
pub use noise::Noise;
pub use set::{AgentSet, AgentSetError};
pub use step::Law;
pub use stepper::{AgentStepper, Control, Neighbor, StepperError};

/// Largest state dimension n (messages are fixed-size).
pub const MAX_DIM: usize = 6;
/// Largest swarm: the capacity of an [`AgentSet`].
pub const MAX_AGENTS: usize = 1024;

/// A state vector of the fixed message size; entries past the dimension are zero.
pub type State = [f64; MAX_DIM];
/// A row-major MAX_DIM×MAX_DIM block; entries past the dimension are zero.
pub type Block = [f64; MAX_DIM * MAX_DIM];
