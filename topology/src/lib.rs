//! # topology
//!
//! The analysis half of grounding-swarm: graphs, Laplacian and grounded-Laplacian
//! spectra, eigenratios, the consensusability bound, controller synthesis by the
//! modified algebraic Riccati inequality, and the choice of nodes to ground, after
//! Yan, Stüdli, Seron and Middleton, *Analysis of Attack via Grounding and
//! Countermeasures in Discrete-Time Consensus Networks*.
//!
//! The crate is pure: no I/O beyond (de)serialising, no processes, deterministic for
//! a given seed.
//!
//! ```
//! use topology::{generate, spectrum, Graph, GroundSet, Method};
//! let g = generate::petersen();
//! let s = spectrum::laplacian_spectrum(&g, Method::Dense, false).unwrap();
//! assert!((s.lo - 2.0).abs() < 1e-12 && (s.hi - 5.0).abs() < 1e-12);
//! let grounded = spectrum::grounded_spectrum(&g, &GroundSet::new(10, &[0]).unwrap(), Method::Dense, false).unwrap();
//! assert!((grounded.lo - (2.0 - 3f64.sqrt())).abs() < 1e-12);
//! ```

pub mod analysis;
pub mod answer;
pub mod cheeger;
pub mod choice;
pub mod consensus;
pub mod countermeasure;
pub mod error;
pub mod generate;
pub mod graph;
pub mod lanczos;
pub mod linalg;
pub mod rng;
pub mod select;
pub mod selection;
pub mod spectrum;
pub mod sweep;
pub mod synthesis;

pub use consensus::Dynamics;
pub use error::{Error, Result};
pub use graph::{Graph, GroundSet};
pub use spectrum::Method;
