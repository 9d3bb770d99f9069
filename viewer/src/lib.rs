//! # viewer
//!
//! Reads run directories back ([`rundata`], over the typed files of
//! [`rundir`]) and makes what people look at: the figures ([`plot`]: PNG and
//! SVG, text from the bundled font), `report.md` and `analysis.json`, and the flat
//! metrics the scripts check ([`report`]). [`commands`] are `coordinator plot`
//! and `coordinator metrics` as functions.
//!
//! **Invariant:** no IPC: this crate reads files only (its dependency tree has no
//! iceoryx2), so it runs wherever the files are.

mod axis;
pub mod commands;
pub mod error;
pub mod plot;
pub mod report;
pub mod rundata;
