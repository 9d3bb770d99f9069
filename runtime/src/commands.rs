//! The coordinator's runtime commands as library functions: `run` (the real
//! swarm), `simulate` (the in-process reference) and `bench`. The binary only
//! parses flags and maps outcomes to exit codes.

use crate::defence::Defender;
use crate::error::RunError;
use crate::observers::{Ending, Extra, Observers, planned_summary};
use crate::plan::Plan;
use crate::record::Recorder;
use crate::reference;
use crate::swarm::{RunOptions, RunStats, Swarm};
use rundir::scenario::{self, LoadedScenario, ScenarioError};
use rundir::summary::{Outcome, RunMode, Summary};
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
    /// Occurs for a combination of arguments that does not make sense.
    #[error("{0}")]
    Usage(String),
}

/// Loads and validates a scenario file (or the embedded default when `path` is None).
pub fn load_plan(
    path: Option<&Path>,
    sets: &[String],
) -> Result<(LoadedScenario, Plan), CommandError> {
    let ls = match path {
        Some(p) => scenario::load(p)?,
        None => scenario::parse(
            Path::new("<default scenario>"),
            scenario::DEFAULT_SCENARIO.to_string(),
        )?,
    };
    let ls = scenario::with_overrides(ls, sets)?;
    let plan = Plan::build(&ls, &crate::host::LIMITS)?;
    Ok((ls, plan))
}

pub(crate) fn recorder(
    dir: &Path,
    plan: &Plan,
    ls: &LoadedScenario,
) -> Result<Recorder, CommandError> {
    Recorder::create(dir, plan, &ls.text).map_err(|err| CommandError::Output {
        dir: dir.display().to_string(),
        err,
    })
}

/// How a run ended, for its summary: `error`, if any, decides the outcome.
pub(crate) fn ending(
    mode: RunMode,
    wall: Duration,
    loop_time: Duration,
    join_time: Option<Duration>,
    error: Option<&RunError>,
) -> Ending {
    Ending {
        mode,
        wall,
        loop_time,
        join_time,
        outcome: match error {
            None => Outcome::Completed,
            Some(RunError::Interrupted { .. }) => Outcome::Interrupted,
            Some(_) => Outcome::Failed,
        },
        error: error.map(RunError::to_string),
    }
}

/// `coordinator simulate`: the in-process reference. Stops after the step being
/// recorded when `signal` is set (the summary then says "interrupted").
pub fn simulate(
    ls: &LoadedScenario,
    plan: &Plan,
    out: &Path,
    extra: Extra,
    signal: &AtomicUsize,
) -> Result<Summary, CommandError> {
    let t = Instant::now();
    let rec = recorder(out, plan, ls)?;
    let io = |err| CommandError::Output {
        dir: out.display().to_string(),
        err,
    };
    let mut obs = Observers::new(&plan.network, Defender::for_plan(plan))
        .witness(rec)
        .with(extra);
    let result = match reference::simulate_into(plan, &mut obs, signal) {
        // The directory cannot be written: no summary is attempted.
        Err(RunError::Io(err)) => return Err(io(err)),
        other => other,
    };
    let wall = t.elapsed();
    let end = ending(RunMode::Reference, wall, wall, None, result.as_ref().err());
    let (s, written) = obs.finish(plan, &out.display().to_string(), end);
    written.map_err(io)?;
    match result {
        Ok(()) => Ok(s),
        Err(e) => Err(e.into()),
    }
}

/// `coordinator run`: the real swarm. The summary is written whatever happens; on
/// failure or interruption the error is returned after it.
pub fn run(
    ls: &LoadedScenario,
    plan: &Plan,
    out: &Path,
    opts: RunOptions,
    extra: Extra,
    signal: &AtomicUsize,
) -> Result<(Summary, RunStats), Box<(Summary, CommandError)>> {
    let t = Instant::now();
    let run_dir = out.display().to_string();
    let unstarted = || planned_summary(plan, RunMode::Swarm, &run_dir);
    // The swarm first: a coordinator that finds its swarm running must not
    // touch the live run's directory.
    let swarm = match Swarm::create(plan, opts, signal) {
        Err(e @ RunError::AlreadyRunning { .. }) => {
            return Err(Box::new((unstarted(), e.into())));
        }
        other => other,
    };
    let rec = match recorder(out, plan, ls) {
        Ok(r) => r,
        Err(e) => {
            if let Ok(s) = swarm {
                s.shutdown(false);
            }
            return Err(Box::new((unstarted(), e)));
        }
    };
    let mut obs = Observers::new(&plan.network, Defender::for_plan(plan))
        .witness(rec)
        .with(extra);
    let result = match swarm {
        Ok(mut swarm) => {
            let r = swarm.run(&mut obs);
            swarm.shutdown(r.is_ok());
            r
        }
        Err(e) => Err(e),
    };
    let wall = t.elapsed();
    let (stats, err) = match result {
        Ok(stats) => (stats, None),
        Err(e) => (RunStats::default(), Some(e)),
    };
    let loop_time = if stats.loop_time.is_zero() {
        wall
    } else {
        stats.loop_time
    };
    let join_time = err.is_none().then_some(stats.join_time);
    let end = ending(RunMode::Swarm, wall, loop_time, join_time, err.as_ref());
    let (s, written) = obs.finish(plan, &run_dir, end);
    match (err, written) {
        (Some(e), _) => Err(Box::new((s, e.into()))),
        (None, Err(err)) => Err(Box::new((s, CommandError::Output { dir: run_dir, err }))),
        (None, Ok(())) => Ok((s, stats)),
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
    /// Across hosts: what this host's bridge did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bridge: Option<rundir::hosts::BridgeStats>,
}

/// A benchmark across hosts (one N, the hosts file's): this host runs the
/// coordinator, its agents and the hub's bridge; every other host runs
/// `bridge` with the scenario `coordinator bench --print-scenario` prints.
#[derive(Debug, Clone)]
pub struct BenchHosts {
    /// The hosts file's layout.
    pub layout: rundir::hosts::Layout,
    /// The hosts file.
    pub file: PathBuf,
    /// The bridge binary.
    pub bridge_bin: PathBuf,
}

/// The benchmark swarm's name: one of its own per process on one host; the
/// same on every host of a benchmark across hosts, whose bridges are given
/// its scenario.
pub fn bench_name(n: usize, across_hosts: bool) -> String {
    if across_hosts {
        format!("bench{n}")
    } else {
        format!("bench{n}-{}", std::process::id())
    }
}

/// What a benchmark runs: the sizes, the degree, the steps, and the noise.
#[derive(Debug, Clone)]
pub struct BenchSpec {
    /// Swarm sizes.
    pub ns: Vec<usize>,
    /// Degree of the random regular graphs.
    pub d: usize,
    /// Steps per run.
    pub steps: u64,
    /// σ_w = σ_v of a noisy benchmark (none: noise-free).
    pub noise: Option<f64>,
}

/// The χ² detector's α in a noisy benchmark: small enough that no false alarm
/// (and the analysis it would start) is part of the figures — the detector's
/// test of every agent at every step is.
const BENCH_FALSE_ALARM_RATE: f64 = 1e-12;

/// The benchmark scenario for N agents: the section 6.1 platoon (stable, so long
/// runs stay finite) on a random d-regular graph, with the spec's noise.
pub fn bench_scenario(name: &str, n: usize, spec: &BenchSpec) -> String {
    let (d, steps) = (spec.d, spec.steps);
    let mut text = format!(
        "name = \"{name}\"\nsteps = {steps}\n[graph]\nn = {n}\nd = {d}\nseed = 1\n\
         [dynamics]\na = [[1.0, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\nk = [0.0157, 0.1826]\n\
         [initial]\nseed = 7\nscale = 5.0\n"
    );
    if let Some(s) = spec.noise {
        text += &format!(
            "[noise]\nprocess = {s:e}\nmeasurement = {s:e}\nseed = 1\n\
             [detector]\nfalse_alarm_rate = {BENCH_FALSE_ALARM_RATE:e}\n"
        );
    }
    text
}

fn percentile(sorted: &[u64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize] as f64 / 1e3
}

/// `coordinator bench`: runs real swarms of each size and the reference;
/// with `hosts`, the one size of its layout across the hosts.
pub fn bench(
    spec: &BenchSpec,
    base: &RunOptions,
    hosts: Option<&BenchHosts>,
    scratch: &Path,
    signal: &AtomicUsize,
) -> Result<Vec<BenchRow>, CommandError> {
    let mut rows = Vec::new();
    for &n in &spec.ns {
        let name = bench_name(n, hosts.is_some());
        let text = bench_scenario(&name, n, spec);
        let dir: PathBuf = scratch.join(&name);
        let stats_file = scratch.join(format!("{name}-bridge.json"));
        let hosts = match hosts {
            Some(h) => {
                // The hub's bridge reads the scenario's text from a file.
                let file = scratch.join(format!("{name}.toml"));
                std::fs::create_dir_all(scratch)
                    .and_then(|()| std::fs::write(&file, &text))
                    .map_err(|err| CommandError::Output {
                        dir: scratch.display().to_string(),
                        err,
                    })?;
                Some(crate::swarm::Hosts {
                    layout: h.layout.clone(),
                    file: h.file.clone(),
                    scenario: file,
                    bridge_bin: h.bridge_bin.clone(),
                    stats: Some(stats_file.clone()),
                })
            }
            None => None,
        };
        let ls = scenario::parse(Path::new("<bench>"), text)?;
        let plan = Plan::build(&ls, &crate::host::LIMITS)?;
        let opts = RunOptions {
            keep_latencies: true,
            join: false,
            hosts: hosts.clone(),
            ..base.clone()
        };
        let (_s, stats) = run(&ls, &plan, &dir, opts, Extra::default(), signal).map_err(|b| b.1)?;
        let bridge = match hosts {
            Some(_) => Some(
                std::fs::read_to_string(&stats_file)
                    .ok()
                    .and_then(|t| serde_json::from_str(&t).ok())
                    .ok_or_else(|| CommandError::Output {
                        dir: scratch.display().to_string(),
                        err: std::io::Error::other(format!(
                            "the bridge wrote no figures to {}",
                            stats_file.display()
                        )),
                    })?,
            ),
            None => None,
        };
        let t = Instant::now();
        let ref_dir = scratch.join(format!("{name}-ref"));
        simulate(&ls, &plan, &ref_dir, Extra::default(), signal)?;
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
            bridge,
        });
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir_all(scratch.join(format!("{name}-ref")));
    }
    Ok(rows)
}
