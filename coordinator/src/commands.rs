//! The coordinator's commands as library functions: `run` (the real swarm),
//! `simulate` (the in-process reference) and `bench`. The binary only parses flags
//! and maps outcomes to exit codes.

use crate::plan::Plan;
use crate::record::Recorder;
use crate::reference;
use crate::scenario::{self, LoadedScenario, ScenarioError};
use crate::swarm::{RunError, RunOptions, RunStats, Swarm};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicUsize;
use std::time::{Duration, Instant};
use thiserror::Error;

/// Why a command failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum CommandError {
    /// Occurs for a bad scenario: nothing was spawned or created.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// Occurs when the run directory cannot be written.
    #[error("run directory {dir}: {err}")]
    Output {
        /// The directory.
        dir: String,
        /// The error.
        err: std::io::Error,
    },
    /// Occurs when the swarm failed or was interrupted (the summary says so too).
    #[error(transparent)]
    Run(#[from] RunError),
    /// Occurs when a figure or report cannot be made.
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    /// Occurs for a combination of arguments that does not make sense.
    #[error("{0}")]
    Usage(String),
}

/// `coordinator plot`: each run directory's figures and report, then the
/// side-by-side figure (or figure 5 from a sweep) when `out` is given. Returns the
/// files written.
pub fn plot(
    runs: &[PathBuf],
    out: Option<&Path>,
    labels: &[String],
    component: usize,
    title: Option<&str>,
    sweep: Option<&Path>,
) -> Result<Vec<PathBuf>, CommandError> {
    if runs.is_empty() && sweep.is_none() {
        return Err(CommandError::Usage(
            "plot needs run directories or --sweep FILE".into(),
        ));
    }
    if !labels.is_empty() && labels.len() != runs.len() {
        return Err(CommandError::Usage(format!(
            "{} --label given for {} run directories",
            labels.len(),
            runs.len()
        )));
    }
    if component == 0 {
        return Err(CommandError::Usage("--component counts from 1".into()));
    }
    if sweep.is_some() && out.is_none() {
        return Err(CommandError::Usage("--sweep needs --out STEM".into()));
    }
    // Each directory is read once, for its figures, its report and the comparison.
    let data: Vec<crate::rundata::RunData> = runs
        .iter()
        .map(|d| crate::rundata::RunData::load(d))
        .collect::<Result<_, _>>()?;
    let mut files = Vec::new();
    for run in &data {
        files.extend(crate::plot::plot_run(run)?);
        files.push(crate::report::write(run)?);
    }
    if let Some(stem) = out {
        if let Some(parent) = stem.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|err| CommandError::Output {
                dir: parent.display().to_string(),
                err,
            })?;
        }
        if let Some(sweep) = sweep {
            files.extend(crate::plot::plot_eigenratio(sweep, stem)?);
        }
        if !runs.is_empty() {
            let named: Vec<(&crate::rundata::RunData, String)> = data
                .iter()
                .zip(runs)
                .enumerate()
                .map(|(i, (run, d))| {
                    let label = labels.get(i).cloned().unwrap_or_else(|| {
                        d.file_name()
                            .map_or_else(|| d.display().to_string(), |f| f.to_string_lossy().into())
                    });
                    (run, label)
                })
                .collect();
            let title = title.map_or_else(
                || format!("state x{component}, deviation from the agents' mean"),
                str::to_string,
            );
            files.extend(crate::plot::plot_compare(
                &named,
                component - 1,
                &title,
                stem,
            )?);
        }
    }
    Ok(files)
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Swarm name.
    pub name: String,
    /// "swarm" (processes) or "reference" (in-process).
    pub mode: &'static str,
    /// N.
    pub n_agents: usize,
    /// State dimension.
    pub dim: usize,
    /// Steps asked for.
    pub steps_requested: u64,
    /// Steps completed.
    pub steps_completed: u64,
    /// D at the last recorded step.
    pub final_disagreement: f64,
    /// Whether D fell below the relative floor.
    pub converged: bool,
    /// Seconds from start to end.
    pub wall_time_s: f64,
    /// Steps per second of the stepping loop.
    pub steps_per_s: f64,
    /// Seconds until all agents had joined (swarm mode).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub join_time_s: Option<f64>,
    /// The gain used.
    pub k: Vec<f64>,
    /// The scenario's attacks (what the attacker processes were given; the
    /// defender does not read this).
    pub attacks: Vec<AttackSummary>,
    /// The first consensus-loss alarm.
    pub detection_step: Option<u64>,
    /// Agents identified as grounded, with the step each was first seen deviating.
    pub identified: Vec<IdentifiedNode>,
    /// Identified agents that followed the law again, with the step.
    pub rejoined: Vec<IdentifiedNode>,
    /// The countermeasure policy.
    pub policy: crate::defence::Policy,
    /// Steps whose states decided a countermeasure (applied from the next step).
    pub countermeasure_steps: Vec<u64>,
    /// The countermeasure decisions with their numbers (nodes, K, δ̄, predicted radius).
    pub countermeasures: Vec<crate::defence::Event>,
    /// Growth/decay of D after each event, predicted by `topology` and measured
    /// (least-squares fit of ln D over 200 steps starting 50 after the event).
    pub rates: Vec<crate::defence::Rate>,
    /// After a countermeasure: whether D decays again (measured rate < 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recovered: Option<bool>,
    /// "completed", "interrupted" or "failed".
    pub outcome: &'static str,
    /// The error, when not completed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The run directory.
    pub run_dir: String,
}

/// One scenario attack, as reported in the summary.
#[derive(Debug, Clone, Serialize)]
pub struct AttackSummary {
    /// Targets.
    pub nodes: Vec<usize>,
    /// First step.
    pub at: u64,
    /// The mode and its parameters.
    pub mode: law::AttackMode,
}

/// An identified agent.
#[derive(Debug, Clone, Serialize)]
pub struct IdentifiedNode {
    /// The agent.
    pub node: usize,
    /// The first step its state deviated from the consensus law.
    pub step: u64,
}

fn attacks_of(plan: &Plan) -> Vec<AttackSummary> {
    plan.attacks
        .iter()
        .map(|a| AttackSummary {
            nodes: a.nodes.clone(),
            at: a.at,
            mode: a.mode.clone(),
        })
        .collect()
}

/// A run directory's figures (see [`crate::report::metrics`]).
pub fn metrics(dir: &Path) -> Result<Vec<(String, serde_json::Value)>, CommandError> {
    let run = crate::rundata::RunData::load(dir)?;
    let a = crate::report::analyse(&run)?;
    Ok(crate::report::metrics(&run, &a))
}

/// One metric as a single shell word: numbers as JSON prints them, lists joined
/// by commas ("" when empty), null as "-".
pub fn metric_text(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Null => "-".into(),
        serde_json::Value::String(s) => s.clone(),
        serde_json::Value::Array(a) => a.iter().map(metric_text).collect::<Vec<_>>().join(","),
        other => other.to_string(),
    }
}

/// Loads and validates a scenario file (or the embedded default when `path` is None).
pub fn load_plan(path: Option<&Path>) -> Result<(LoadedScenario, Plan), CommandError> {
    let ls = match path {
        Some(p) => scenario::load(p)?,
        None => scenario::parse(
            Path::new("<default scenario>"),
            scenario::DEFAULT_SCENARIO.to_string(),
        )?,
    };
    let plan = Plan::build(&ls)?;
    Ok((ls, plan))
}

fn recorder(dir: &Path, plan: &Plan, ls: &LoadedScenario) -> Result<Recorder, CommandError> {
    Recorder::create(dir, plan, &ls.text).map_err(|err| CommandError::Output {
        dir: dir.display().to_string(),
        err,
    })
}

fn summary(
    plan: &Plan,
    rec: &Recorder,
    mode: &'static str,
    wall: Duration,
    loop_time: Duration,
    steps: u64,
) -> Summary {
    Summary {
        name: plan.name.clone(),
        mode,
        n_agents: plan.n(),
        dim: plan.dim(),
        steps_requested: plan.steps,
        steps_completed: steps,
        final_disagreement: rec.last_disagreement,
        converged: rec.converged(),
        wall_time_s: wall.as_secs_f64(),
        steps_per_s: if loop_time.is_zero() {
            0.0
        } else {
            steps as f64 / loop_time.as_secs_f64()
        },
        join_time_s: None,
        k: plan.k(),
        attacks: attacks_of(plan),
        detection_step: rec.defender.detection_step,
        identified: rec
            .defender
            .identified
            .iter()
            .map(|&(node, step)| IdentifiedNode { node, step })
            .collect(),
        rejoined: rec
            .defender
            .rejoined
            .iter()
            .map(|&(node, step)| IdentifiedNode { node, step })
            .collect(),
        policy: plan.policy,
        countermeasure_steps: rec.defender.countermeasure_steps.clone(),
        countermeasures: rec.defender.decisions.clone(),
        rates: rec.defender.rates.clone(),
        recovered: rec
            .defender
            .rates
            .iter()
            .rfind(|r| r.after == "countermeasure")
            .map(|r| r.measured.is_some_and(|m| m < 1.0)),
        outcome: "completed",
        error: None,
        run_dir: rec.dir().display().to_string(),
    }
}

/// `coordinator simulate`: the in-process reference.
pub fn simulate(ls: &LoadedScenario, plan: &Plan, out: &Path) -> Result<Summary, CommandError> {
    let t = Instant::now();
    let mut rec = recorder(out, plan, ls)?;
    let io = |err| CommandError::Output {
        dir: out.display().to_string(),
        err,
    };
    reference::simulate_into(plan, &mut rec).map_err(io)?;
    rec.defender.measure_rates();
    let wall = t.elapsed();
    let s = summary(plan, &rec, "reference", wall, wall, plan.steps);
    rec.write_summary(&s).map_err(io)?;
    Ok(s)
}

/// `coordinator run`: the real swarm. The summary is written whatever happens; on
/// failure or interruption the error is returned after it.
pub fn run(
    ls: &LoadedScenario,
    plan: &Plan,
    out: &Path,
    opts: RunOptions,
    signal: &AtomicUsize,
) -> Result<(Summary, RunStats), Box<(Summary, CommandError)>> {
    let t = Instant::now();
    let mut rec =
        recorder(out, plan, ls).map_err(|e| Box::new((summary_without_recording(plan, out), e)))?;
    let result = match Swarm::create(plan, opts, signal) {
        Ok(mut swarm) => {
            let r = swarm.run(&mut rec);
            swarm.shutdown();
            r
        }
        Err(e) => Err(e),
    };
    let wall = t.elapsed();
    rec.defender.measure_rates();
    let (stats, err) = match result {
        Ok(stats) => (stats, None),
        Err(e) => (RunStats::default(), Some(e)),
    };
    let steps = rec.last_step.unwrap_or(0);
    let loop_time = if stats.loop_time.is_zero() {
        wall
    } else {
        stats.loop_time
    };
    let mut s = summary(plan, &rec, "swarm", wall, loop_time, steps);
    if err.is_none() {
        s.join_time_s = Some(stats.join_time.as_secs_f64());
    }
    if let Some(e) = &err {
        s.outcome = if matches!(e, RunError::Interrupted { .. }) {
            "interrupted"
        } else {
            "failed"
        };
        s.error = Some(e.to_string());
    }
    let written = rec.write_summary(&s);
    match (err, written) {
        (Some(e), _) => Err(Box::new((s, e.into()))),
        (None, Err(err)) => Err(Box::new((
            s,
            CommandError::Output {
                dir: out.display().to_string(),
                err,
            },
        ))),
        (None, Ok(())) => Ok((s, stats)),
    }
}

fn summary_without_recording(plan: &Plan, out: &Path) -> Summary {
    Summary {
        name: plan.name.clone(),
        mode: "swarm",
        n_agents: plan.n(),
        dim: plan.dim(),
        steps_requested: plan.steps,
        steps_completed: 0,
        final_disagreement: f64::NAN,
        converged: false,
        wall_time_s: 0.0,
        steps_per_s: 0.0,
        join_time_s: None,
        k: plan.k(),
        attacks: attacks_of(plan),
        detection_step: None,
        identified: Vec::new(),
        rejoined: Vec::new(),
        policy: plan.policy,
        countermeasure_steps: Vec::new(),
        countermeasures: Vec::new(),
        rates: Vec::new(),
        recovered: None,
        outcome: "failed",
        error: None,
        run_dir: out.display().to_string(),
    }
}

/// One line of the benchmark table.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// N.
    pub n: usize,
    /// Steps run.
    pub steps: u64,
    /// Steps per second.
    pub steps_per_s: f64,
    /// Median step latency (µs).
    pub p50_us: f64,
    /// 99th percentile step latency (µs).
    pub p99_us: f64,
    /// CPU µs per agent-step, all processes.
    pub cpu_us_per_agent_step: f64,
    /// Share of that CPU taken by the coordinator.
    pub coordinator_cpu_share: f64,
    /// Seconds until all agents joined.
    pub join_s: f64,
    /// The in-process reference's steps per second (recording included).
    pub reference_steps_per_s: f64,
}

/// The benchmark scenario for N agents: the section 6.1 platoon (stable, so long
/// runs stay finite) on a random d-regular graph.
pub fn bench_scenario(name: &str, n: usize, d: usize, steps: u64) -> String {
    format!(
        "name = \"{name}\"\nsteps = {steps}\n[graph]\nn = {n}\nd = {d}\nseed = 1\n\
         [dynamics]\na = [[1.0, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\nk = [0.0157, 0.1826]\n\
         [initial]\nseed = 7\nscale = 5.0\n"
    )
}

fn percentile(sorted: &[u64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize] as f64 / 1e3
}

/// `coordinator bench`: runs real swarms of each size and the reference.
pub fn bench(
    ns: &[usize],
    d: usize,
    steps: u64,
    base: &RunOptions,
    scratch: &Path,
    signal: &AtomicUsize,
) -> Result<Vec<BenchRow>, CommandError> {
    let mut rows = Vec::new();
    for &n in ns {
        let name = format!("bench{n}-{}", std::process::id());
        let text = bench_scenario(&name, n, d, steps);
        let ls = scenario::parse(Path::new("<bench>"), text)?;
        let plan = Plan::build(&ls)?;
        let dir: PathBuf = scratch.join(&name);
        let opts = RunOptions {
            keep_latencies: true,
            join: false,
            ..base.clone()
        };
        let (_s, stats) = run(&ls, &plan, &dir, opts, signal).map_err(|b| b.1)?;
        let t = Instant::now();
        simulate(&ls, &plan, &scratch.join(format!("{name}-ref")))?;
        let ref_time = t.elapsed().as_secs_f64();
        let mut lat = stats.latencies_ns.clone();
        lat.sort_unstable();
        let agent_steps = (n as u64 * stats.steps) as f64;
        let total_cpu = stats.coordinator_cpu + stats.agents_cpu.unwrap_or(0.0);
        rows.push(BenchRow {
            n,
            steps: stats.steps,
            steps_per_s: stats.steps as f64 / stats.loop_time.as_secs_f64(),
            p50_us: percentile(&lat, 0.5),
            p99_us: percentile(&lat, 0.99),
            cpu_us_per_agent_step: total_cpu * 1e6 / agent_steps,
            coordinator_cpu_share: if total_cpu > 0.0 {
                stats.coordinator_cpu / total_cpu
            } else {
                0.0
            },
            join_s: stats.join_time.as_secs_f64(),
            reference_steps_per_s: plan.steps as f64 / ref_time,
        });
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir_all(scratch.join(format!("{name}-ref")));
    }
    Ok(rows)
}
