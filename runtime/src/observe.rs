//! The observer seam: what a run looks like to whatever watches it. A run is
//! *begun* with its [`Network`], then each step's states come as a [`Step`]
//! (D(k) and ‖ē‖ computed once, in [`Step::new`]), each event the defender or
//! an observer noticed is handed on, and the run *ends* with its [`Summary`].
//!
//! Two kinds of observer, by type: a [`StepObserver`] sees what the defender
//! sees — the attack-free network, the states, the events — and a [`Witness`]
//! also the ground truth, each attack order the agents received (the recorder
//! writes them to `attacks.jsonl`; a live view would draw them). The defender
//! is a `StepObserver` only: it is never handed an order.
//!
//! The runners push through [`crate::observers::Observers`], the one place a
//! step, an event, an order and the end are handed out. Adding an observer is
//! one type implementing one of these traits and one line where a runner lists
//! its observers.

use crate::plan::Network;
use law::State;
use rundir::summary::{AppliedAttack, Event, Summary};

/// One step of a run, as every observer sees it.
#[derive(Debug, Clone, Copy)]
pub struct Step<'a> {
    /// The network the run follows (no attacks).
    pub network: &'a Network,
    /// The step k.
    pub k: u64,
    /// x_i(k), one per agent.
    pub states: &'a [State],
    /// D(k) = ‖e − 1⊗ē‖, e_i = x_i − h_i.
    pub disagreement: f64,
    /// ‖ē‖.
    pub mean_norm: f64,
}

impl<'a> Step<'a> {
    /// Step `k` of `network` with states `states`: D(k) and ‖ē‖ computed here.
    pub fn new(network: &'a Network, k: u64, states: &'a [State]) -> Step<'a> {
        let (disagreement, mean_norm) = law::disagreement(states, &network.offsets, network.dim());
        Step {
            network,
            k,
            states,
            disagreement,
            mean_norm,
        }
    }

    /// The agents whose state left f64 (∞ or NaN); empty while D and ‖ē‖ are
    /// finite (they sum every state, so only then are the states scanned).
    pub fn overflowed(&self) -> Vec<usize> {
        if self.disagreement.is_finite() && self.mean_norm.is_finite() {
            return Vec::new();
        }
        let dim = self.network.dim();
        (0..self.states.len())
            .filter(|&i| self.states[i][..dim].iter().any(|v| !v.is_finite()))
            .collect()
    }
}

/// What watches a run step by step and may be told what the defender sees: the
/// network, the states, the events — never an attack order.
pub trait StepObserver: Send {
    /// The run begins (before step 0).
    fn begin(&mut self, _network: &Network) -> std::io::Result<()> {
        Ok(())
    }
    /// The states of one step, in order from step 0. What the observer notices
    /// goes into `noticed`: every observer is then handed it as an event.
    fn step(&mut self, step: &Step<'_>, noticed: &mut Vec<Event>) -> std::io::Result<()>;
    /// An event the defender or an observer noticed.
    fn event(&mut self, _event: &Event) -> std::io::Result<()> {
        Ok(())
    }
    /// The run ended; `summary` says how.
    fn end(&mut self, _summary: &Summary) -> std::io::Result<()> {
        Ok(())
    }
}

/// An observer told the ground truth too: each attack order the agents
/// received (after the steps before it applies were pushed).
pub trait Witness: StepObserver {
    /// An order the relay delivered (or refused), as `attacks.jsonl` records it.
    fn attack(&mut self, order: &AppliedAttack) -> std::io::Result<()>;
}
