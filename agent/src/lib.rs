//! # agent
//!
//! One consensus agent of a swarm: the wire protocol every process shares
//! ([`protocol`]), the step law ([`dynamics`]), and the agent process loop
//! ([`process`]) that joins a swarm by id, receives its part of the plan, and steps
//! in lockstep with the coordinator's clock.

pub mod cli;
pub mod dynamics;
pub mod process;
pub mod protocol;
pub mod wake;
