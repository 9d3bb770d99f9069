//! The run directory: what every run leaves behind, every file named once here,
//! written by [`RunWriter`] and read back by the `read_*` functions.
//!
//! | file | content |
//! |---|---|
//! | `scenario.toml` | the scenario as run (the file's text) |
//! | `plan.json` | [`PlanFacts`]: K as used, its source, N, n, the policy |
//! | `graph.json` | the plan's graph, topology JSON format |
//! | `trajectories.csv` | `step,agent,x1,…,xn`, long format, shortest round-trip decimals (so equal files ⇔ equal bits) |
//! | `disagreement.csv` | `step,disagreement`: D(k) = ‖e(k) − 1⊗ē(k)‖, e_i = x_i − h_i |
//! | `events.jsonl` | [`Event`]s, one JSON object a line, with its step |
//! | `attacks.jsonl` | [`AppliedAttack`]s: every attack order the agents received, its source and the step applied |
//! | `summary.json` | [`Summary`]: N, steps, final disagreement, wall time, the defender's conclusions, how it ended |
//! | `run.log` | the coordinator's log |
//! | `report.md`, `analysis.json`, `states`/`disagreement`/`network` `.png` and `.svg` | the viewer's (`coordinator plot`) |
//!
//! A directory holding any of the runtime's files holds a run: the coordinator
//! refuses to write another into it unless told to replace it ([`clear_run`]).

use crate::summary::{AppliedAttack, Event, FORMAT_VERSION, PlanFacts, Summary};
use law::{MAX_DIM, State};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The longest a recorded step waits in memory: a run killed outright loses at
/// most this much of its recording.
pub const FLUSH_PERIOD: Duration = Duration::from_secs(1);
use thiserror::Error;

/// `scenario.toml`.
pub const SCENARIO: &str = "scenario.toml";
/// `plan.json`.
pub const PLAN: &str = "plan.json";
/// `graph.json`.
pub const GRAPH: &str = "graph.json";
/// `trajectories.csv`.
pub const TRAJECTORIES: &str = "trajectories.csv";
/// `disagreement.csv`.
pub const DISAGREEMENT: &str = "disagreement.csv";
/// `events.jsonl`.
pub const EVENTS: &str = "events.jsonl";
/// `attacks.jsonl`.
pub const ATTACKS: &str = "attacks.jsonl";
/// `summary.json`.
pub const SUMMARY: &str = "summary.json";
/// `run.log`.
pub const RUN_LOG: &str = "run.log";
/// `report.md` (the viewer's, from `coordinator plot`).
pub const REPORT: &str = "report.md";
/// `analysis.json` (the viewer's: the topology analysis beside the report).
pub const ANALYSIS: &str = "analysis.json";
/// The viewer's figures of one run, each as `<stem>.png` and `<stem>.svg`.
pub const FIGURES: [&str; 3] = ["states", "disagreement", "network"];

/// The files the runtime writes into a run directory: one of them there means
/// the directory holds a run.
pub const RUN_FILES: [&str; 9] = [
    SCENARIO,
    PLAN,
    GRAPH,
    TRAJECTORIES,
    DISAGREEMENT,
    EVENTS,
    ATTACKS,
    SUMMARY,
    RUN_LOG,
];

/// The run files `dir` holds (none: it holds no run, or does not exist).
pub fn run_files_in(dir: &Path) -> Vec<&'static str> {
    RUN_FILES
        .into_iter()
        .filter(|f| dir.join(f).exists())
        .collect()
}

/// Removes the run `dir` holds: every file this project writes into a run
/// directory (the runtime's, and the viewer's figures, report and analysis),
/// and nothing else, so that `--out` pointed at the wrong directory cannot
/// delete a user's own files. Returns how many files went.
pub fn clear_run(dir: &Path) -> std::io::Result<usize> {
    let viewer = FIGURES
        .iter()
        .flat_map(|s| [format!("{s}.png"), format!("{s}.svg")])
        .chain([REPORT.to_string(), ANALYSIS.to_string()]);
    let mut removed = 0;
    let names = RUN_FILES
        .iter()
        .map(|f| f.to_string())
        .chain(viewer)
        .chain([format!(".{SUMMARY}.tmp")]);
    for name in names {
        match std::fs::remove_file(dir.join(&name)) {
            Ok(()) => removed += 1,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
    }
    Ok(removed)
}

/// A run-directory file that cannot be read or written: which, and why.
#[derive(Debug, Error)]
#[error("{}: {why}", path.display())]
pub struct RunDirError {
    /// The file (or directory).
    pub path: PathBuf,
    /// What is wrong.
    pub why: String,
}

impl RunDirError {
    /// An error about `path`.
    pub fn new(path: impl Into<PathBuf>, why: impl Into<String>) -> RunDirError {
        RunDirError {
            path: path.into(),
            why: why.into(),
        }
    }
}

fn read(path: &Path) -> Result<String, RunDirError> {
    std::fs::read_to_string(path).map_err(|e| RunDirError::new(path, e.to_string()))
}

/// Reads `summary.json`, refusing a format newer than this build's.
pub fn read_summary(dir: &Path) -> Result<Summary, RunDirError> {
    let path = dir.join(SUMMARY);
    let s: Summary =
        serde_json::from_str(&read(&path)?).map_err(|e| RunDirError::new(&path, e.to_string()))?;
    if s.format > FORMAT_VERSION {
        return Err(RunDirError::new(
            &path,
            format!(
                "format {} is newer than this build reads ({FORMAT_VERSION})",
                s.format
            ),
        ));
    }
    if !(1..=MAX_DIM).contains(&s.dim) {
        return Err(RunDirError::new(
            &path,
            format!("\"dim\" = {} is not within 1..={MAX_DIM}", s.dim),
        ));
    }
    Ok(s)
}

/// Reads `events.jsonl`; a malformed line is named by its number.
pub fn read_events(dir: &Path) -> Result<Vec<Event>, RunDirError> {
    read_lines(&dir.join(EVENTS))
}

/// Reads `attacks.jsonl` (empty for a run directory older than the file).
pub fn read_attacks(dir: &Path) -> Result<Vec<AppliedAttack>, RunDirError> {
    let path = dir.join(ATTACKS);
    if !path.exists() {
        return Ok(Vec::new());
    }
    read_lines(&path)
}

fn read_lines<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Vec<T>, RunDirError> {
    read(path)?
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l)
                .map_err(|e| RunDirError::new(path, format!("line {}: {e}", i + 1)))
        })
        .collect()
}

/// Reads `plan.json`.
pub fn read_plan(dir: &Path) -> Result<PlanFacts, RunDirError> {
    let path = dir.join(PLAN);
    serde_json::from_str(&read(&path)?).map_err(|e| RunDirError::new(&path, e.to_string()))
}

/// Reads `disagreement.csv`: D(k) for k = 0, 1, …
pub fn read_disagreement(dir: &Path) -> Result<Vec<f64>, RunDirError> {
    let path = dir.join(DISAGREEMENT);
    let mut d = Vec::new();
    for (l, line) in read(&path)?.lines().enumerate().skip(1) {
        let v = line
            .split(',')
            .nth(1)
            .and_then(|s| s.trim().parse::<f64>().ok())
            .ok_or_else(|| RunDirError::new(&path, format!("line {}: not `step,D`", l + 1)))?;
        d.push(v);
    }
    Ok(d)
}

/// Reads `trajectories.csv` of N agents of dimension `dim`: `states[k][i]`. A
/// malformed line is named by its number and what is wrong with it.
pub fn read_trajectories(dir: &Path, n: usize, dim: usize) -> Result<Vec<Vec<State>>, RunDirError> {
    let path = dir.join(TRAJECTORIES);
    let text = read(&path)?;
    let mut lines = text.lines();
    let header = lines
        .next()
        .ok_or_else(|| RunDirError::new(&path, "empty"))?;
    if header.split(',').count() != 2 + dim {
        return Err(RunDirError::new(
            &path,
            format!("header {header:?} does not have step, agent and {dim} states"),
        ));
    }
    let mut states: Vec<Vec<State>> = Vec::new();
    for (l, line) in lines.enumerate() {
        let bad = |why: &str| RunDirError::new(&path, format!("line {}: {why}", l + 2));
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
        return Err(RunDirError::new(&path, "no states recorded"));
    }
    Ok(states)
}

/// Writes a run directory as a run goes: the static files at creation, then
/// every step's states and D(k), the events as they happen, the summary at the end.
pub struct RunWriter {
    dir: PathBuf,
    dim: usize,
    traj: BufWriter<File>,
    dis: BufWriter<File>,
    events: BufWriter<File>,
    attacks: BufWriter<File>,
    line: String,
    flushed: Instant,
}

impl RunWriter {
    /// Creates `dir` (and parents) and writes `scenario.toml`, `graph.json` and
    /// `plan.json`, and the CSV headers for states of dimension `facts.dim`.
    pub fn create(
        dir: &Path,
        scenario_text: &str,
        graph_json: &str,
        facts: &PlanFacts,
    ) -> std::io::Result<RunWriter> {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join(SCENARIO), scenario_text)?;
        std::fs::write(dir.join(GRAPH), graph_json)?;
        std::fs::write(dir.join(PLAN), serde_json::to_string_pretty(facts)? + "\n")?;
        let mut traj = BufWriter::with_capacity(1 << 20, File::create(dir.join(TRAJECTORIES))?);
        let header: Vec<String> = (1..=facts.dim).map(|c| format!("x{c}")).collect();
        writeln!(traj, "step,agent,{}", header.join(","))?;
        let mut dis = BufWriter::new(File::create(dir.join(DISAGREEMENT))?);
        writeln!(dis, "step,disagreement")?;
        Ok(RunWriter {
            dir: dir.to_path_buf(),
            dim: facts.dim,
            traj,
            dis,
            events: BufWriter::new(File::create(dir.join(EVENTS))?),
            attacks: BufWriter::new(File::create(dir.join(ATTACKS))?),
            line: String::with_capacity(256),
            flushed: Instant::now(),
        })
    }

    /// The run directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Appends the states of step `k` and their disagreement `d`.
    pub fn step(&mut self, k: u64, xs: &[State], d: f64) -> std::io::Result<()> {
        use std::fmt::Write as _;
        for (i, x) in xs.iter().enumerate() {
            self.line.clear();
            let _ = write!(self.line, "{k},{i}");
            for v in &x[..self.dim] {
                // `{:?}` is the shortest decimal that parses back to the same
                // bits, with an exponent where it is shorter (`{}` writes 1e-300
                // with 300 zeros: a converged run's states are tiny numbers).
                let _ = write!(self.line, ",{v:?}");
            }
            self.line.push('\n');
            self.traj.write_all(self.line.as_bytes())?;
        }
        writeln!(self.dis, "{k},{d:?}")?;
        if self.flushed.elapsed() >= FLUSH_PERIOD {
            self.flush()?;
        }
        Ok(())
    }

    /// Appends an event, and flushes: an event is on disk with the steps it
    /// speaks of as soon as it is noticed.
    pub fn event(&mut self, e: &Event) -> std::io::Result<()> {
        writeln!(self.events, "{}", serde_json::to_string(e)?)?;
        self.flush()
    }

    /// Appends an attack order the agents received, and flushes.
    pub fn attack(&mut self, a: &AppliedAttack) -> std::io::Result<()> {
        writeln!(self.attacks, "{}", serde_json::to_string(a)?)?;
        self.flush()
    }

    /// Flushes the streams (the recording so far is then valid).
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.traj.flush()?;
        self.dis.flush()?;
        self.events.flush()?;
        self.attacks.flush()?;
        self.flushed = Instant::now();
        Ok(())
    }

    /// Flushes, then writes `summary.json` (with this build's format version)
    /// atomically: into a temporary file renamed over it, so that a reader never
    /// sees half a summary.
    pub fn summary(&mut self, summary: &Summary) -> std::io::Result<()> {
        self.flush()?;
        let s = Summary {
            format: FORMAT_VERSION,
            ..summary.clone()
        };
        let tmp = self.dir.join(format!(".{SUMMARY}.tmp"));
        std::fs::write(&tmp, serde_json::to_string_pretty(&s)? + "\n")?;
        std::fs::rename(&tmp, self.dir.join(SUMMARY))
    }
}
