//! The recorder: the sink the runner pushes every step's states into. It
//! computes D(k), writes the run directory through [`rundir::files::RunWriter`]
//! (the file formats are that crate's), and hands each step to the defender.

use crate::defence::Defender;
use crate::plan::Plan;
use law::State;
use rundir::files::RunWriter;
use rundir::summary::Summary;
use std::path::Path;

/// Relative floor under which the disagreement counts as consensus reached.
pub const CONVERGED_REL: f64 = 1e-6;

/// Streams a run's states to its directory, and to the defender.
pub struct Recorder {
    files: RunWriter,
    dim: usize,
    offsets: Vec<State>,
    network: crate::plan::Network,
    /// The defender watching every recorded step.
    pub defender: Defender,
    prev: Option<Vec<State>>,
    /// Last step recorded.
    pub last_step: Option<u64>,
    /// D(k) of the last step recorded.
    pub last_disagreement: f64,
    /// ‖ē‖ of the last step recorded (for the relative convergence test).
    pub last_mean_norm: f64,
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
            network: plan.network.clone(),
            defender: Defender::for_plan(plan),
            prev: None,
            last_step: None,
            last_disagreement: f64::NAN,
            last_mean_norm: f64::NAN,
        })
    }

    /// The run directory.
    pub fn dir(&self) -> &Path {
        self.files.dir()
    }

    /// Records the states of step `k` and their disagreement, and lets the
    /// defender observe them.
    pub fn record(&mut self, k: u64, xs: &[State]) -> std::io::Result<()> {
        let (d, m) = disagreement(xs, &self.offsets, self.dim);
        self.files.step(k, xs, d)?;
        for e in self
            .defender
            .observe(&self.network, k, self.prev.as_deref(), xs)
        {
            tracing::info!(step = k, event = ?e, "defender");
            self.files.event(&e)?;
        }
        match &mut self.prev {
            Some(p) => p.copy_from_slice(xs),
            None => self.prev = Some(xs.to_vec()),
        }
        self.last_step = Some(k);
        self.last_disagreement = d;
        self.last_mean_norm = m;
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
