//! A run directory read back: the states, D(k), the graph, the attacked and
//! defensively grounded nodes and the steps worth marking — what the figures, the
//! report and the scripts' checks are made from. The files are read with
//! [`rundir::files`]' typed readers; the runtime writes them.

use crate::error::PlotError;
use law::{Effect, MAX_DIM};
use rundir::files;
use rundir::scenario::{self, Scenario};
use rundir::summary::{Event, Summary};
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
    pub summary: Summary,
    /// `scenario.toml`, parsed.
    pub scenario: Scenario,
}

fn read(path: &Path) -> Result<String, PlotError> {
    std::fs::read_to_string(path).map_err(|e| PlotError::input(path, e.to_string()))
}

impl RunData {
    /// Loads `dir` (a directory written by `coordinator run` or `simulate`).
    pub fn load(dir: &Path) -> Result<RunData, PlotError> {
        if !dir.is_dir() {
            return Err(PlotError::input(dir, "not a run directory"));
        }
        let summary = files::read_summary(dir)?;
        let graph_path = dir.join(files::GRAPH);
        let graph = Graph::from_json(&read(&graph_path)?)
            .map_err(|e| PlotError::input(&graph_path, e.to_string()))?;
        let scenario_path = dir.join(files::SCENARIO);
        let scenario = scenario::parse(&scenario_path, read(&scenario_path)?)
            .map_err(|e| PlotError::input(&scenario_path, e.to_string()))?
            .scenario;
        let n = graph.n();
        let dim = summary.dim;
        // Node ids index the states: one the graph lacks is a malformed summary.
        let named = summary
            .attacks
            .iter()
            .chain(summary.applied_attacks.iter().map(|a| &a.attack))
            .flat_map(|a| a.nodes.iter())
            .chain(summary.countermeasures.iter().flat_map(|e| match e {
                Event::Countermeasure { nodes, added, .. } => {
                    nodes.iter().chain(added.iter()).collect::<Vec<_>>()
                }
                _ => Vec::new(),
            }));
        if let Some(bad) = named.into_iter().find(|&&v| v >= n) {
            return Err(PlotError::input(
                &dir.join(files::SUMMARY),
                format!("names node {bad}, but the graph has {n} nodes"),
            ));
        }
        let mut offsets = vec![[0.0; MAX_DIM]; n];
        if let Some(f) = &scenario.formation {
            for (o, h) in offsets.iter_mut().zip(&f.offsets) {
                for (c, v) in h.iter().take(dim).enumerate() {
                    o[c] = *v;
                }
            }
        }
        let states = files::read_trajectories(dir, n, dim)?;
        let disagreement = files::read_disagreement(dir)?;
        let mut markers = Vec::new();
        let (mut attacked, mut disturbed) = (Vec::new(), Vec::new());
        // What the agents received, at the steps they applied it (a run written
        // before `attacks.jsonl` existed: the scenario's attacks, at their steps).
        let applied: Vec<(&law::Attack, u64)> = if summary.format >= 2 {
            summary
                .applied_attacks
                .iter()
                .filter_map(|a| Some((&a.attack, a.applied?)))
                .collect()
        } else {
            summary.attacks.iter().map(|a| (a, a.at)).collect()
        };
        for &(a, step) in &applied {
            let kind = match a.mode.effect() {
                Effect::Disturbs => {
                    disturbed.extend(&a.nodes);
                    MarkerKind::Disturbance
                }
                Effect::Releases => MarkerKind::Attack,
                Effect::Grounds => {
                    attacked.extend(&a.nodes);
                    MarkerKind::Attack
                }
            };
            markers.push(Marker {
                step,
                kind,
                label: if step == a.at {
                    format!("{} {:?}", a.mode.name(), a.nodes)
                } else {
                    format!("{} {:?}, asked for k = {}", a.mode.name(), a.nodes, a.at)
                },
            });
        }
        if let Some(k) = summary.detection_step {
            markers.push(Marker {
                step: k,
                kind: MarkerKind::Alarm,
                label: "alarm".into(),
            });
        }
        let mut defended = Vec::new();
        for c in &summary.countermeasures {
            let (step, label) = match c {
                Event::Countermeasure {
                    step,
                    policy,
                    added,
                    ..
                } => {
                    defended.extend(added);
                    let label = if added.is_empty() {
                        format!("{}: K redesigned", policy.name())
                    } else {
                        format!("{} +{added:?}", policy.name())
                    };
                    (*step, label)
                }
                Event::CountermeasureRefused { step, policy, .. } => {
                    (*step, format!("{} refused", policy.name()))
                }
                Event::CountermeasureUndone {
                    step,
                    released,
                    k_restored,
                } => {
                    let mut label = String::from("defence undone");
                    if !released.is_empty() {
                        label += &format!(": released {released:?}");
                    }
                    if k_restored.is_some() {
                        label += ", K restored";
                    }
                    (*step, label)
                }
                _ => continue,
            };
            markers.push(Marker {
                step,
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

    /// The agent the others follow, if an attack grounded one: the first
    /// attacked node (a leader holds the followers at its state, not at their
    /// mean, so that is what their deviation is best measured from).
    pub fn leader(&self) -> Option<usize> {
        self.attacked.first().copied()
    }

    /// What a states figure draws for component `c`, `[k][i]`, and its axis
    /// label: each agent's e_i,c minus the leader's when there is one
    /// ([`RunData::leader`]), else minus the agents' mean.
    pub fn deviation_for_plot(&self, c: usize) -> (Vec<Vec<f64>>, String) {
        let name = self.state_name(c);
        match self.leader() {
            Some(l) => (
                self.relative(c, Some(l)),
                format!("{name} − node {l}'s (leader)"),
            ),
            None => (self.deviation(c), format!("{name} − mean")),
        }
    }

    /// State component `c`'s name: the scenario's `[plot] states`, or x1, x2, …
    pub fn state_name(&self, c: usize) -> String {
        self.scenario
            .plot
            .as_ref()
            .and_then(|p| p.states.as_ref())
            .and_then(|names| names.get(c).cloned())
            .unwrap_or_else(|| format!("x{}", c + 1))
    }

    /// The time axis's label, with what a step is when the scenario says.
    pub fn step_label(&self) -> String {
        match self.scenario.plot.as_ref().and_then(|p| p.step.as_ref()) {
            Some(step) => format!("step k (one step = {step})"),
            None => "step k".to_string(),
        }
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
