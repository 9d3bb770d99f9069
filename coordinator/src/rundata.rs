//! A run directory read back: the states, D(k), the graph, the attacked and
//! defensively grounded nodes and the steps worth marking — what the figures, the
//! report and the scripts' checks are made from. Written by [`crate::record`].

use crate::plot::PlotError;
use crate::scenario::{self, Scenario};
use agent::protocol::MAX_DIM;
use serde_json::Value;
use std::path::{Path, PathBuf};
use topology::Graph;

/// What a marked step is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkerKind {
    /// A grounding attack starts (freeze, cut-input, hijack).
    Attack,
    /// A disturbance starts.
    Disturbance,
    /// The defender's consensus-loss alarm.
    Alarm,
    /// A countermeasure is decided (agents apply it from the next step).
    Countermeasure,
}

/// A step to mark on a time axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// The step.
    pub step: u64,
    /// What it is.
    pub kind: MarkerKind,
    /// A short label ("freeze [0]", "alarm", "ground-more +[7]").
    pub label: String,
}

/// One run directory, loaded.
#[derive(Debug, Clone)]
pub struct RunData {
    /// The directory.
    pub dir: PathBuf,
    /// The scenario's name.
    pub name: String,
    /// N.
    pub n: usize,
    /// State dimension.
    pub dim: usize,
    /// x_i(k): `states[k][i][c]`.
    pub states: Vec<Vec<[f64; MAX_DIM]>>,
    /// Formation offsets h_i (zero without a formation).
    pub offsets: Vec<[f64; MAX_DIM]>,
    /// D(k).
    pub disagreement: Vec<f64>,
    /// The graph.
    pub graph: Graph,
    /// Targets of grounding attacks (freeze, cut-input, hijack), ascending.
    pub attacked: Vec<usize>,
    /// Targets of disturbances, ascending.
    pub disturbed: Vec<usize>,
    /// Nodes the defender grounded, in the order chosen.
    pub defended: Vec<usize>,
    /// Steps to mark, ascending.
    pub markers: Vec<Marker>,
    /// `summary.json`.
    pub summary: Value,
    /// `scenario.toml`, parsed.
    pub scenario: Scenario,
}

fn read(path: &Path) -> Result<String, PlotError> {
    std::fs::read_to_string(path).map_err(|e| PlotError::input(path, e.to_string()))
}

fn nodes_of(v: &Value) -> Vec<usize> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(Value::as_u64)
                .map(|x| x as usize)
                .collect()
        })
        .unwrap_or_default()
}

impl RunData {
    /// Loads `dir` (a directory written by `coordinator run` or `simulate`).
    pub fn load(dir: &Path) -> Result<RunData, PlotError> {
        if !dir.is_dir() {
            return Err(PlotError::input(dir, "not a run directory"));
        }
        let summary_path = dir.join("summary.json");
        let summary: Value = serde_json::from_str(&read(&summary_path)?)
            .map_err(|e| PlotError::input(&summary_path, e.to_string()))?;
        let graph_path = dir.join("graph.json");
        let graph = Graph::from_json(&read(&graph_path)?)
            .map_err(|e| PlotError::input(&graph_path, e.to_string()))?;
        let scenario_path = dir.join("scenario.toml");
        let scenario = scenario::parse(&scenario_path, read(&scenario_path)?)
            .map_err(|e| PlotError::input(&scenario_path, e.to_string()))?
            .scenario;
        let n = graph.n();
        let dim = summary["dim"]
            .as_u64()
            .map(|d| d as usize)
            .filter(|&d| (1..=MAX_DIM).contains(&d))
            .ok_or_else(|| PlotError::input(&summary_path, "no valid \"dim\""))?;
        let mut offsets = vec![[0.0; MAX_DIM]; n];
        if let Some(f) = &scenario.formation {
            for (o, h) in offsets.iter_mut().zip(&f.offsets) {
                for (c, v) in h.iter().take(dim).enumerate() {
                    o[c] = *v;
                }
            }
        }
        let states = read_trajectories(&dir.join("trajectories.csv"), n, dim)?;
        let dis_path = dir.join("disagreement.csv");
        let mut disagreement = Vec::new();
        for (l, line) in read(&dis_path)?.lines().enumerate().skip(1) {
            let v = line
                .split(',')
                .nth(1)
                .and_then(|s| s.trim().parse::<f64>().ok())
                .ok_or_else(|| {
                    PlotError::input(&dis_path, format!("line {}: not `step,D`", l + 1))
                })?;
            disagreement.push(v);
        }
        let mut markers = Vec::new();
        let (mut attacked, mut disturbed) = (Vec::new(), Vec::new());
        for a in summary["attacks"].as_array().into_iter().flatten() {
            let nodes = nodes_of(&a["nodes"]);
            let mode = a["mode"]["mode"].as_str().unwrap_or("attack").to_string();
            let step = a["at"].as_u64().unwrap_or(0);
            let kind = match mode.as_str() {
                "disturb" => {
                    disturbed.extend(&nodes);
                    MarkerKind::Disturbance
                }
                "release" => MarkerKind::Attack,
                _ => {
                    attacked.extend(&nodes);
                    MarkerKind::Attack
                }
            };
            markers.push(Marker {
                step,
                kind,
                label: format!("{mode} {nodes:?}"),
            });
        }
        if let Some(k) = summary["detection_step"].as_u64() {
            markers.push(Marker {
                step: k,
                kind: MarkerKind::Alarm,
                label: "alarm".into(),
            });
        }
        let mut defended = Vec::new();
        for c in summary["countermeasures"].as_array().into_iter().flatten() {
            let added = nodes_of(&c["added"]);
            let policy = c["policy"].as_str().unwrap_or("countermeasure");
            let label = if added.is_empty() {
                format!("{policy}: K redesigned")
            } else {
                format!("{policy} +{added:?}")
            };
            defended.extend(&added);
            markers.push(Marker {
                step: c["step"].as_u64().unwrap_or(0),
                kind: MarkerKind::Countermeasure,
                label,
            });
        }
        markers.sort_by_key(|m| m.step);
        for v in [&mut attacked, &mut disturbed] {
            v.sort_unstable();
            v.dedup();
        }
        Ok(RunData {
            dir: dir.to_path_buf(),
            name: scenario.name.clone(),
            n,
            dim,
            states,
            offsets,
            disagreement,
            graph,
            attacked,
            disturbed,
            defended,
            markers,
            summary,
            scenario,
        })
    }

    /// Steps recorded after step 0.
    pub fn steps(&self) -> usize {
        self.states.len().saturating_sub(1)
    }

    /// e_i,c(k) − mean_j e_j,c(k) with e = x − h: `[k][i]`.
    pub fn deviation(&self, c: usize) -> Vec<Vec<f64>> {
        self.relative(c, None)
    }

    /// e_i,c(k) − r_c(k), `[k][i]`: r is agent `reference`'s e, or the agents'
    /// mean when None.
    fn relative(&self, c: usize, reference: Option<usize>) -> Vec<Vec<f64>> {
        self.states
            .iter()
            .map(|xs| {
                let e: Vec<f64> = xs
                    .iter()
                    .zip(&self.offsets)
                    .map(|(x, h)| x[c] - h[c])
                    .collect();
                let r = match reference {
                    Some(l) => e[l],
                    None => e.iter().sum::<f64>() / e.len().max(1) as f64,
                };
                e.iter().map(|v| v - r).collect()
            })
            .collect()
    }

    /// The `frac` settling time of component `c` after step `from`, to the run's
    /// final state: with d_i(k) = e_i,c(k) − r_c(k) for each follower (r the
    /// leader's e — the first attacked node — in a grounded run, the agents' mean
    /// otherwise), the number of steps from `from` until max_i |d_i(k) − d_i(end)|
    /// stays at or below `frac` times its peak after `from`. Measured against the
    /// final value, as settling times are: a frozen leader under unstable A holds
    /// the followers at a fixed offset, which is where they settle. None when the
    /// band is entered only in the run's last tenth (or 20 steps), or nothing moved.
    pub fn settling_time(&self, c: usize, from: u64, frac: f64) -> Option<u64> {
        let leader = self.attacked.first().copied();
        let rel = self.relative(c, leader);
        let end = rel.last()?.clone();
        let dev: Vec<f64> = rel
            .iter()
            .map(|d| {
                d.iter()
                    .zip(&end)
                    .enumerate()
                    .filter(|&(i, _)| Some(i) != leader)
                    .map(|(_, (v, f))| (v - f).abs())
                    .fold(0.0, f64::max)
            })
            .collect();
        let from = from as usize;
        let peak = dev.get(from..)?.iter().copied().fold(0.0, f64::max);
        // NaN-safe: a peak that is not positive (or not a number) has no band.
        if peak.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        // The last step above the band; settled from the one after it.
        let last_out = (from..dev.len()).rev().find(|&k| dev[k] > frac * peak)?;
        // Within the band only over the run's last tenth (or 20 steps) is not
        // settling: the final value itself may still be moving.
        let tail = (dev.len() / 10).max(20);
        (last_out + 1 + tail <= dev.len()).then_some((last_out + 1 - from) as u64)
    }
}

fn read_trajectories(
    path: &Path,
    n: usize,
    dim: usize,
) -> Result<Vec<Vec<[f64; MAX_DIM]>>, PlotError> {
    let text = read(path)?;
    let mut lines = text.lines();
    let header = lines
        .next()
        .ok_or_else(|| PlotError::input(path, "empty"))?;
    if header.split(',').count() != 2 + dim {
        return Err(PlotError::input(
            path,
            format!("header {header:?} does not have step, agent and {dim} states"),
        ));
    }
    let mut states: Vec<Vec<[f64; MAX_DIM]>> = Vec::new();
    for (l, line) in lines.enumerate() {
        let bad = |why: &str| PlotError::input(path, format!("line {}: {why}", l + 2));
        let mut f = line.split(',');
        let k: usize = f
            .next()
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| bad("no step"))?;
        let i: usize = f
            .next()
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| bad("no agent"))?;
        if i >= n {
            return Err(bad("agent out of range"));
        }
        if k == states.len() {
            states.push(vec![[f64::NAN; MAX_DIM]; n]);
        } else if k + 1 != states.len() {
            return Err(bad("steps out of order"));
        }
        for v in &mut states[k][i][..dim] {
            *v = f
                .next()
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| bad("missing or malformed state"))?;
        }
    }
    if states.is_empty() {
        return Err(PlotError::input(path, "no states recorded"));
    }
    Ok(states)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::commands;
    use crate::plan::Plan;
    use crate::scenario::{NETWORK_SCENARIO, parse};

    /// Removes the scratch directory, even when the test fails.
    struct Scratch(PathBuf);
    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    #[test]
    fn a_run_reads_back_and_bad_files_are_named_with_the_line() {
        let guard =
            Scratch(std::env::temp_dir().join(format!("gs-rundata-{}", std::process::id())));
        let dir = guard.0.clone();
        let text = NETWORK_SCENARIO.replace("steps = 300", "steps = 20");
        let ls = parse(Path::new("t.toml"), text).unwrap();
        let plan = Plan::build(&ls).unwrap();
        commands::simulate(&ls, &plan, &dir).unwrap();
        let run = RunData::load(&dir).unwrap();
        assert_eq!((run.n, run.dim, run.steps()), (20, 2, 20));
        assert_eq!(run.states[0][3][..2], plan.x0[3][..2]);
        assert_eq!(run.disagreement.len(), 21);
        // Deviations from the mean sum to zero at every step.
        for row in run.deviation(0) {
            assert!(row.iter().sum::<f64>().abs() < 1e-9);
        }
        let traj = dir.join("trajectories.csv");
        let good = std::fs::read_to_string(&traj).unwrap();
        for (broken, says) in [
            (good.replacen("\n0,3,", "\n0,x,", 1), "line 5: no agent"),
            (
                good.replacen("\n0,3,", "\n0,99,", 1),
                "line 5: agent out of range",
            ),
            (
                "step,agent\n".to_string(),
                "does not have step, agent and 2 states",
            ),
        ] {
            std::fs::write(&traj, broken).unwrap();
            let e = RunData::load(&dir).unwrap_err().to_string();
            assert!(e.contains("trajectories.csv") && e.contains(says), "{e}");
        }
    }
}
