//! The run directory: what every run leaves behind.
//!
//! | file | content |
//! |---|---|
//! | `scenario.toml` | the scenario as run (the file's text) |
//! | `plan.json` | K as used, its source, N, n |
//! | `graph.json` | the plan's graph, topology JSON format |
//! | `trajectories.csv` | `step,agent,x1,…,xn`, long format, shortest round-trip decimals (so equal files ⇔ equal bits) |
//! | `disagreement.csv` | `step,disagreement`: D(k) = ‖e(k) − 1⊗ē(k)‖, e_i = x_i − h_i |
//! | `events.jsonl` | what the defender noticed, one JSON object a line, with its step |
//! | `summary.json` | N, steps, final disagreement, converged, wall time, steps/s, how it ended |
//! | `run.log` | the coordinator's log |

use crate::defence::Defender;
use crate::plan::{Network, Plan};
use law::State;
use serde::Serialize;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Relative floor under which the disagreement counts as consensus reached.
pub const CONVERGED_REL: f64 = 1e-6;

/// Streams a run's states to its directory.
pub struct Recorder {
    dir: PathBuf,
    dim: usize,
    offsets: Vec<State>,
    network: Network,
    /// The defender watching every recorded step.
    pub defender: Defender,
    prev: Option<Vec<State>>,
    events: BufWriter<File>,
    traj: BufWriter<File>,
    dis: BufWriter<File>,
    /// Last step recorded.
    pub last_step: Option<u64>,
    /// D(k) of the last step recorded.
    pub last_disagreement: f64,
    /// ‖ē‖ of the last step recorded (for the relative convergence test).
    pub last_mean_norm: f64,
    line: String,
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
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("scenario.toml"), scenario_text)?;
        std::fs::write(dir.join("graph.json"), plan.graph.to_json())?;
        std::fs::write(
            dir.join("plan.json"),
            serde_json::to_string_pretty(&plan.facts())? + "\n",
        )?;
        let mut traj =
            BufWriter::with_capacity(1 << 20, File::create(dir.join("trajectories.csv"))?);
        let header: Vec<String> = (1..=plan.dim()).map(|c| format!("x{c}")).collect();
        writeln!(traj, "step,agent,{}", header.join(","))?;
        let mut dis = BufWriter::new(File::create(dir.join("disagreement.csv"))?);
        writeln!(dis, "step,disagreement")?;
        Ok(Recorder {
            dir: dir.to_path_buf(),
            dim: plan.dim(),
            offsets: plan.offsets.clone(),
            network: plan.network.clone(),
            defender: Defender::for_plan(plan),
            prev: None,
            events: BufWriter::new(File::create(dir.join("events.jsonl"))?),
            traj,
            dis,
            last_step: None,
            last_disagreement: f64::NAN,
            last_mean_norm: f64::NAN,
            line: String::with_capacity(256),
        })
    }

    /// The run directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Records the states of step `k` and their disagreement.
    pub fn record(&mut self, k: u64, xs: &[State]) -> std::io::Result<()> {
        use std::fmt::Write as _;
        for (i, x) in xs.iter().enumerate() {
            self.line.clear();
            let _ = write!(self.line, "{k},{i}");
            for v in &x[..self.dim] {
                // `{}` is the shortest decimal that parses back to the same bits.
                let _ = write!(self.line, ",{v}");
            }
            self.line.push('\n');
            self.traj.write_all(self.line.as_bytes())?;
        }
        let (d, m) = disagreement(xs, &self.offsets, self.dim);
        writeln!(self.dis, "{k},{d}")?;
        for e in self
            .defender
            .observe(&self.network, k, self.prev.as_deref(), xs)
        {
            tracing::info!(step = k, event = ?e, "defender");
            writeln!(self.events, "{}", serde_json::to_string(&e)?)?;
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
        self.traj.flush()?;
        self.events.flush()?;
        self.dis.flush()
    }

    /// Writes `summary.json`.
    pub fn write_summary<T: Serialize>(&mut self, summary: &T) -> std::io::Result<()> {
        self.flush()?;
        std::fs::write(
            self.dir.join("summary.json"),
            serde_json::to_string_pretty(summary)? + "\n",
        )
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
