//! The recorder: a sink the runner pushes every step's states and the defender's
//! events into. It computes D(k) and writes the run directory through
//! [`rundir::files::RunWriter`] (the file formats are that crate's). It does not
//! know the defender: the runner hands each step to both ([`observe_step`]).

use crate::defence::Defender;
use crate::plan::{Network, Plan};
use crate::swarm::RunError;
use law::{Control, State};
use rundir::files::RunWriter;
use rundir::summary::{AppliedAttack, Event, Summary};
use std::path::Path;

/// Relative floor under which the disagreement counts as consensus reached.
pub const CONVERGED_REL: f64 = 1e-6;

/// Streams a run's states to its directory, and to the defender.
pub struct Recorder {
    files: RunWriter,
    dim: usize,
    offsets: Vec<State>,
    /// Last step recorded.
    pub last_step: Option<u64>,
    /// D(k) of the last step recorded.
    pub last_disagreement: f64,
    /// ‖ē‖ of the last step recorded (for the relative convergence test).
    pub last_mean_norm: f64,
    /// The attack orders the agents received, as recorded.
    pub applied_attacks: Vec<AppliedAttack>,
}

/// D = ‖e − 1⊗ē‖ and ‖ē‖ with e_i = x_i − h_i.
pub fn disagreement(xs: &[State], offsets: &[State], dim: usize) -> (f64, f64) {
    let n = xs.len() as f64;
    let mut mean = [0.0f64; law::MAX_DIM];
    for (x, h) in xs.iter().zip(offsets) {
        for c in 0..dim {
            mean[c] += x[c] - h[c];
        }
    }
    for m in mean.iter_mut().take(dim) {
        *m /= n;
    }
    let mut d2 = 0.0;
    for (x, h) in xs.iter().zip(offsets) {
        for c in 0..dim {
            let e = x[c] - h[c] - mean[c];
            d2 += e * e;
        }
    }
    let m2: f64 = mean[..dim].iter().map(|v| v * v).sum();
    (d2.sqrt(), m2.sqrt())
}

impl Recorder {
    /// Creates the directory (and parents) and writes the static files.
    pub fn create(dir: &Path, plan: &Plan, scenario_text: &str) -> std::io::Result<Recorder> {
        let files = RunWriter::create(dir, scenario_text, &plan.graph.to_json(), &plan.facts())?;
        Ok(Recorder {
            files,
            dim: plan.dim(),
            offsets: plan.offsets.clone(),
            last_step: None,
            last_disagreement: f64::NAN,
            last_mean_norm: f64::NAN,
            applied_attacks: Vec::new(),
        })
    }

    /// The run directory.
    pub fn dir(&self) -> &Path {
        self.files.dir()
    }

    /// Records the states of step `k` and their disagreement.
    pub fn record(&mut self, k: u64, xs: &[State]) -> std::io::Result<()> {
        let (d, m) = disagreement(xs, &self.offsets, self.dim);
        self.files.step(k, xs, d)?;
        self.last_step = Some(k);
        self.last_disagreement = d;
        self.last_mean_norm = m;
        Ok(())
    }

    /// Records what the defender noticed (into `events.jsonl` and the log).
    pub fn events(&mut self, events: &[Event]) -> std::io::Result<()> {
        for e in events {
            tracing::info!(step = e.step(), event = ?e, "defender");
            self.files.event(e)?;
        }
        Ok(())
    }

    /// Records an attack order the agents received (into `attacks.jsonl`): the
    /// ground truth, which the defender is not handed.
    pub fn attack(&mut self, a: AppliedAttack) -> std::io::Result<()> {
        self.files.attack(&a)?;
        self.applied_attacks.push(a);
        Ok(())
    }

    /// Whether the last recorded disagreement is below the relative floor.
    pub fn converged(&self) -> bool {
        self.last_disagreement <= CONVERGED_REL * self.last_mean_norm.max(1.0)
    }

    /// Flushes the streams (the recording so far is then valid).
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.files.flush()
    }

    /// Writes `summary.json`.
    pub fn write_summary(&mut self, summary: &Summary) -> std::io::Result<()> {
        self.files.summary(summary)
    }
}

/// One step pushed to both observers: the recorder records the states, the
/// defender observes them and, when it asks, analyses — through `analyse`, which
/// runs [`Defender::analyse`] however the runner must (the swarm keeps its
/// heartbeat going meanwhile) — and the recorder records what it noticed.
/// Returns the control the next step is computed under.
///
/// A state that left f64 (∞ or NaN: an unstable network run long enough, or an
/// attack of huge values) ends the run there, recorded, with the agents named:
/// past it nothing the defender could conclude would mean anything.
pub fn observe_step(
    rec: &mut Recorder,
    defender: &mut Defender,
    net: &Network,
    k: u64,
    xs: &[State],
    analyse: impl FnOnce(&mut Defender) -> Result<Vec<Event>, RunError>,
) -> Result<Control, RunError> {
    rec.record(k, xs)?;
    // D(k) and ‖ē‖ sum every state: a state that left f64 makes one of them
    // non-finite, so the states are scanned only then, to name the agents.
    let overflowed: Vec<usize> =
        if rec.last_disagreement.is_finite() && rec.last_mean_norm.is_finite() {
            Vec::new()
        } else {
            let dim = net.dim();
            (0..xs.len())
                .filter(|&i| xs[i][..dim].iter().any(|v| !v.is_finite()))
                .collect()
        };
    if !overflowed.is_empty() {
        return Err(RunError::Overflow {
            step: k,
            agents: crate::swarm::abbreviate(&overflowed),
        });
    }
    let events = defender.observe(net, k, xs);
    rec.events(&events)?;
    if defender.needs_analysis() {
        let events = analyse(defender)?;
        rec.events(&events)?;
    }
    Ok(defender.control())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disagreement_of_a_formation() {
        let mut a = [0.0; law::MAX_DIM];
        let mut b = a;
        a[0] = 1.0;
        b[0] = 3.0;
        let (d, m) = disagreement(&[a, b], &[[0.0; 6], [0.0; 6]], 1);
        assert!((d - 2f64.sqrt()).abs() < 1e-15);
        assert_eq!(m, 2.0);
        let mut h = [0.0; 6];
        h[0] = 2.0;
        let (d, _) = disagreement(&[a, b], &[[0.0; 6], h], 1);
        assert_eq!(d, 0.0);
    }
}
