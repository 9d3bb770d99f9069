//! # bridge
//!
//! One swarm across several hosts (work in progress): iceoryx2 inside each
//! host, one bridge process per host between them. This crate owns what the
//! hosts must agree on, independent of the network engine:
//!
//! - [`hosts`]: the hosts file — which agents run where, how hosts reach each
//!   other, which host holds the coordinator — checked as a whole, and the
//!   layout hash every frame carries;
//! - [`frame`]: the bytes one host sends another at a step (states up; the
//!   tick and the boundary states down), versioned and self-checking, so that
//!   a frame of another swarm, step or layout is an error, never a number used.
//!
//! The zenoh transport and the `bridge` binary build on these.

pub mod frame;
pub mod hosts;
