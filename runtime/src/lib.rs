//! # runtime
//!
//! The coordinator's runtime: a scenario ([`rundir::scenario`]) becomes a plan
//! ([`plan`]); the plan runs either as real processes over iceoryx2 ([`swarm`]) or
//! in-process ([`reference`]); either way each step's states are pushed through
//! one observer seam ([`observe`], driven by [`observers`]) to the recorder ([`record`], which writes the
//! run directory through [`rundir::files::RunWriter`]), to the defender
//! ([`defence`]), which answers with the control of the next step, and to any
//! observer a caller adds. Attack orders reach the swarm's agents
//! through the coordinator's [`relay`], which the defender never sees.
//! [`commands`] are the `run`, `simulate` and
//! `bench` commands as functions; [`study`] is `detect`, the noisy detector
//! measured on its own over many noise seeds.
//!
//! **Invariant:** no plotting here; the viewer crate reads what this writes.

pub mod campaign;
pub mod children;
pub mod commands;
pub mod defence;
pub mod error;
pub mod host;
pub mod observe;
pub mod observers;
pub mod pace;
pub mod plan;
pub mod record;
pub mod reference;
pub mod relay;
pub mod study;
pub mod swarm;
