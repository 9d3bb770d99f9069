//! # coordinator
//!
//! The defender's side of a swarm run: scenario files ([`scenario`]) become a plan
//! ([`plan`]); the plan runs either as real processes over iceoryx2 ([`swarm`]) or
//! in-process ([`reference`]), and either way leaves a run directory ([`record`]),
//! which [`rundata`] reads back for the figures ([`plot`]) and the report ([`report`]).

pub mod commands;
pub mod defence;
pub mod plan;
pub mod plot;
pub mod record;
pub mod reference;
pub mod report;
pub mod rundata;
pub mod scenario;
pub mod swarm;
