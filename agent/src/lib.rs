//! # agent
//!
//! One consensus agent of a swarm: the wire protocol every process shares
//! ([`protocol`]), the wake channel ([`wake`]), and the agent process loop
//! ([`process`]) that joins a swarm by id, receives its part of the plan, and steps
//! in lockstep with the coordinator's clock. What the agent computes is the `law`
//! crate's [`law::AgentStepper`]; this crate only carries states to and from it.

pub mod cli;
pub mod process;
pub mod protocol;
pub mod transport;
pub mod wake;
