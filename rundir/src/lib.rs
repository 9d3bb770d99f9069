//! # rundir
//!
//! The project's file formats that outside programs read and write, each typed
//! both ways (`Serialize + Deserialize`) in this one crate: the scenario format
//! ([`scenario`]) and the run directory ([`files`] names and reads every file,
//! [`summary`] holds the types of `summary.json`, `events.jsonl`,
//! `attacks.jsonl` and `plan.json`; [`rates`] defines how a measured rate is
//! identified), and the hosts file ([`hosts`]: which agents run where when a
//! swarm spans several hosts), and what `coordinator detect` measures
//! ([`study`]). The runtime
//! writes with these types, the viewer and the scripts read with them: renaming
//! a field is a compile error on both sides, and a round-trip test holds them.
//!
//! **Invariant:** formats change by addition only; `summary.json` carries
//! [`summary::FORMAT_VERSION`], and a reader refuses a newer one by name.
//! No IPC, no plotting here: both the runtime and the viewer depend on it.

pub mod files;
pub mod hosts;
pub mod input;
mod num;
pub mod rates;
pub mod scenario;
pub mod study;
pub mod summary;
