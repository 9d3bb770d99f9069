//! Campaigns: one scenario run many times over axes of overrides (any scenario
//! key, as `--set` takes them), as a full grid or a seeded sample of it, each
//! run through the in-process reference (bit-equal to the swarm) on every
//! core, one row of `results.csv` per run.
//!
//! What this module owns: the campaign file and its hash, the grid and its
//! rows (a row is a pure function of the file and its index, so shards, resumed
//! campaigns and reruns agree), running a row, the CSV row, `campaign.json`,
//! and merging shards.
//!
//! A campaign file:
//!
//! ```toml
//! scenario = "section-6-3.toml"     # relative to this file
//! [axes]                            # each: a list, or { from = a, to = b } (integers, inclusive)
//! "graph.seed" = { from = 1, to = 50 }
//! "defence.policy" = ["ground-more", "redesign"]
//! [sample]                          # optional: this many rows of the grid, drawn by seed
//! count = 20
//! seed = 1
//! ```

use crate::commands::{self, CommandError};
use crate::defence::Defender;
use crate::observers::Observers;
use crate::plan::Plan;
use rundir::scenario::{self, LoadedScenario};
use rundir::summary::{Event, RunMode, Summary};
use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// The largest grid run without `--yes`.
pub const GRID_MAX_UNASKED: u64 = 10_000_000;

/// The most values one axis may have.
pub const AXIS_VALUES_MAX: u64 = 1_000_000;

/// Axes of up to this many values have a plan built for each before anything
/// runs; longer ones (seed ranges) for their first and last.
pub const PLAN_CHECKED_VALUES: usize = 64;

/// The version of `campaign.json` and `results.csv` this build writes.
pub const FORMAT: u32 = 1;

/// What can be wrong with a campaign, named so the user can fix it.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// The campaign file or an axis of it.
    #[error("campaign {file}: {what}")]
    Input {
        /// The file.
        file: String,
        /// What is wrong, and where.
        what: String,
    },
    /// A directory or file could not be written or read.
    #[error("campaign {path}: {err}")]
    Io {
        /// The path.
        path: String,
        /// The error.
        err: std::io::Error,
    },
}

fn input(file: &Path, what: impl Into<String>) -> CampaignError {
    CampaignError::Input {
        file: file.display().to_string(),
        what: what.into(),
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CampaignError + '_ {
    move |err| CampaignError::Io {
        path: path.display().to_string(),
        err,
    }
}

/// One axis: a scenario key and its values, as `--set` writes them.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Axis {
    /// The dotted key.
    pub key: String,
    /// Its values, as TOML text.
    pub values: Vec<String>,
}

/// A seeded sample of the grid.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sample {
    /// Rows drawn.
    pub count: u64,
    /// The draw's seed.
    pub seed: u64,
}

/// A campaign as loaded: the base scenario and the axes.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// The campaign file.
    pub path: PathBuf,
    /// Its text.
    pub text: String,
    /// The base scenario.
    pub base: LoadedScenario,
    /// The axes, in key order.
    pub axes: Vec<Axis>,
    /// The sample, if any.
    pub sample: Option<Sample>,
    /// The hash of the campaign, its scenario and the build: shards and
    /// merges of another campaign (or another build) are refused by it.
    pub hash: String,
}

/// FNV-1a, 64 bits: a stable hash (not a secure one) of the campaign's texts.
fn fnv1a(parts: &[&[u8]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for part in parts {
        for &b in *part {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        // A separator, so ("ab", "c") and ("a", "bc") differ.
        h ^= 0xff;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The build: the package version, and the commit when the build knew it.
pub fn build() -> String {
    match option_env!("GROUNDING_SWARM_COMMIT") {
        Some(c) => format!("{} ({c})", env!("CARGO_PKG_VERSION")),
        None => env!("CARGO_PKG_VERSION").to_string(),
    }
}

impl Campaign {
    /// Reads a campaign file and its scenario, and checks every axis value
    /// against the scenario alone (an override it would refuse is named with
    /// the axis and the value) and the grid's size (`yes`: above
    /// [`GRID_MAX_UNASKED`] rows too).
    pub fn load(path: &Path, yes: bool) -> Result<Campaign, CampaignError> {
        let text = std::fs::read_to_string(path).map_err(|e| input(path, e.to_string()))?;
        Self::parse(path, text, yes)
    }

    /// [`Campaign::load`] from text.
    pub fn parse(path: &Path, text: String, yes: bool) -> Result<Campaign, CampaignError> {
        let doc: toml::Table = toml::from_str(&text).map_err(|e| input(path, e.message()))?;
        for key in doc.keys() {
            if !["scenario", "axes", "sample"].contains(&key.as_str()) {
                return Err(input(
                    path,
                    format!("unknown key {key:?} (expected scenario, [axes], [sample])"),
                ));
            }
        }
        let scenario_path = match doc.get("scenario") {
            Some(toml::Value::String(s)) => path.parent().unwrap_or(Path::new(".")).join(s),
            _ => return Err(input(path, "scenario: the base scenario's file, a string")),
        };
        let base = scenario::load(&scenario_path).map_err(|e| input(path, e.to_string()))?;
        let mut axes = Vec::new();
        if let Some(t) = doc.get("axes") {
            let t = t
                .as_table()
                .ok_or_else(|| input(path, "axes: a table of KEY = values"))?;
            for (key, v) in t {
                axes.push(Axis {
                    key: key.clone(),
                    values: axis_values(path, key, v)?,
                });
            }
        }
        if axes.is_empty() {
            return Err(input(path, "[axes]: the grid is empty (no axis)"));
        }
        let sample = match doc.get("sample") {
            None => None,
            Some(v) => {
                let s: Sample = v.clone().try_into().map_err(|e: toml::de::Error| {
                    input(path, format!("[sample]: {}", e.message()))
                })?;
                if s.count == 0 {
                    return Err(input(path, "[sample] count: at least 1 row"));
                }
                Some(s)
            }
        };
        let grid = grid_size(&axes);
        let runs = sample.map_or(grid, |s| s.count.min(grid));
        if runs > GRID_MAX_UNASKED && !yes {
            return Err(input(
                path,
                format!(
                    "the campaign has {runs} rows, over {GRID_MAX_UNASKED}: pass --yes to run it"
                ),
            ));
        }
        // Every value against the scenario alone: a value it would refuse is
        // named here, before anything runs.
        // (A plan is built for every value of an axis of up to
        // PLAN_CHECKED_VALUES, for the ends of a longer one, whose values are
        // still each parsed.)
        for a in &axes {
            for (i, v) in a.values.iter().enumerate() {
                let set = vec![format!("{}={v}", a.key)];
                let ls = scenario::with_overrides(base.clone(), &set)
                    .map_err(|e| input(path, format!("axis {} = {v}: {}", a.key, e.why)))?;
                let end = i == 0 || i + 1 == a.values.len();
                if a.values.len() <= PLAN_CHECKED_VALUES || end {
                    Plan::build(&ls, &crate::host::LIMITS).map_err(|e| {
                        input(
                            path,
                            format!("axis {} = {v}: {}: {}", a.key, e.field, e.why),
                        )
                    })?;
                }
            }
        }
        let hash = format!(
            "{:016x}",
            fnv1a(&[text.as_bytes(), base.text.as_bytes(), build().as_bytes()])
        );
        Ok(Campaign {
            path: path.to_path_buf(),
            text,
            base,
            axes,
            sample,
            hash,
        })
    }

    /// The rows the campaign runs, ascending: the grid, or its sample.
    pub fn rows(&self) -> Vec<u64> {
        let grid = grid_size(&self.axes);
        match self.sample {
            Some(s) if s.count < grid => {
                // Floyd's sampling: `count` distinct rows, by the seed alone.
                let mut rng = SplitMix(s.seed);
                let mut chosen = BTreeSet::new();
                for j in grid - s.count..grid {
                    let t = rng.below(j + 1);
                    if !chosen.insert(t) {
                        chosen.insert(j);
                    }
                }
                chosen.into_iter().collect()
            }
            _ => (0..grid).collect(),
        }
    }

    /// Row `row`'s overrides, `KEY=VALUE`, one per axis (the last axis varies
    /// fastest).
    pub fn overrides(&self, row: u64) -> Vec<String> {
        let mut rest = row;
        let mut out = vec![String::new(); self.axes.len()];
        for (i, a) in self.axes.iter().enumerate().rev() {
            let n = a.values.len() as u64;
            out[i] = format!("{}={}", a.key, a.values[(rest % n) as usize]);
            rest /= n;
        }
        out
    }
}

/// The rows of a grid (saturating: a grid this large is refused anyway).
fn grid_size(axes: &[Axis]) -> u64 {
    axes.iter()
        .fold(1u64, |n, a| n.saturating_mul(a.values.len() as u64))
}

/// An axis's values as TOML text: a list, or `{ from, to }` integers.
fn axis_values(path: &Path, key: &str, v: &toml::Value) -> Result<Vec<String>, CampaignError> {
    let values: Vec<String> = match v {
        toml::Value::Array(a) => a.iter().map(toml_text).collect(),
        toml::Value::Table(t) => {
            let get = |k: &str| t.get(k).and_then(toml::Value::as_integer);
            let (Some(from), Some(to)) = (get("from"), get("to")) else {
                return Err(input(
                    path,
                    format!("axis {key}: a list of values, or {{ from = a, to = b }} integers"),
                ));
            };
            if t.len() != 2 || to < from {
                return Err(input(
                    path,
                    format!("axis {key}: from {from} to {to} is no range"),
                ));
            }
            if to.abs_diff(from) >= AXIS_VALUES_MAX {
                return Err(input(
                    path,
                    format!("axis {key}: from {from} to {to} is over {AXIS_VALUES_MAX} values"),
                ));
            }
            (from..=to).map(|i| i.to_string()).collect()
        }
        _ => {
            return Err(input(
                path,
                format!("axis {key}: a list of values, or {{ from = a, to = b }} integers"),
            ));
        }
    };
    if values.is_empty() {
        return Err(input(
            path,
            format!("axis {key}: no values (the grid is empty)"),
        ));
    }
    Ok(values)
}

/// A TOML value as `--set` reads it back.
fn toml_text(v: &toml::Value) -> String {
    match v {
        // A string is written bare only where `--set` cannot read it as any
        // other value (`redesign`); `"true"`, `"7"`, `"[1]"` keep their quotes.
        toml::Value::String(s)
            if !s.is_empty() && toml::from_str::<toml::Table>(&format!("v = {s}")).is_err() =>
        {
            s.clone()
        }
        other => other.to_string(),
    }
}

/// SplitMix64: the sample's draws, the same on every machine.
struct SplitMix(u64);
impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform below `n` (n ≥ 1), by rejection.
    fn below(&mut self, n: u64) -> u64 {
        let zone = u64::MAX - u64::MAX % n;
        loop {
            let v = self.next();
            if v < zone {
                return v % n;
            }
        }
    }
}

/// `--shard K/M`: the K-th (1-based) of M disjoint slices of the rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Shard {
    /// K.
    pub index: u64,
    /// M.
    pub of: u64,
}

impl Shard {
    /// `K/M`, 1 ≤ K ≤ M.
    pub fn parse(text: &str) -> Result<Shard, String> {
        let (k, m) = text
            .split_once('/')
            .ok_or_else(|| format!("--shard {text:?}: write K/M, e.g. 2/3"))?;
        let (Ok(index), Ok(of)) = (k.trim().parse::<u64>(), m.trim().parse::<u64>()) else {
            return Err(format!("--shard {text:?}: K and M are whole numbers"));
        };
        if of == 0 || index == 0 || index > of {
            return Err(format!("--shard {text:?}: K runs from 1 to M"));
        }
        Ok(Shard { index, of })
    }

    /// Whether the shard holds the `i`-th row (in the campaign's order).
    pub fn holds(&self, i: usize) -> bool {
        i as u64 % self.of == self.index - 1
    }
}

/// The columns of `results.csv` after the axes.
pub const COLUMNS: [&str; 20] = [
    "error",
    "outcome",
    "verdict",
    "steps",
    "detection_step",
    "attacked",
    "identified",
    "identified_correct",
    "countermeasure_step",
    "policy",
    "added",
    "delta_bar_before",
    "delta_bar_after",
    "recovered",
    "rate_predicted",
    "rate_measured",
    "final_d",
    "false_alarms",
    "seed",
    "wall_s",
];

/// The header of `results.csv`.
pub fn header(c: &Campaign) -> String {
    let mut h = vec!["row".to_string(), "campaign".to_string()];
    h.extend(c.axes.iter().map(|a| csv(&a.key)));
    h.extend(COLUMNS.iter().map(|s| s.to_string()));
    h.join(",")
}

/// A CSV field: quoted when it holds a comma, a quote or a newline.
fn csv(s: &str) -> String {
    // One record per line: a newline (in an error message, say) becomes a space.
    let s = s.replace(['\n', '\r'], " ");
    if s.contains([',', '"']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s
    }
}

/// A `results.csv` line's fields, quotes understood (`csv`'s inverse).
fn fields(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted) = (Vec::new(), String::new(), false);
    let mut chars = line.chars().peekable();
    while let Some(ch) = chars.next() {
        match (ch, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(std::mem::take(&mut cur)),
            (c, _) => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// A list of ids as one field: "0 7" (space-separated, pandas reads it as text).
fn ids(v: &[usize]) -> String {
    v.iter().map(usize::to_string).collect::<Vec<_>>().join(" ")
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map_or_else(String::new, |v| v.to_string())
}

/// One row run in process: its plan, its summary and its seeds.
pub struct RowRun {
    /// The plan the row's overrides made.
    pub plan: Plan,
    /// How the run went.
    pub summary: Summary,
    /// Its seeds, `graph/initial/noise` (the scenario's, overridden or not;
    /// `-` where it has none).
    pub seeds: String,
}

/// The run of one row in process (or why it could not run); with `keep`, its
/// run directory is written there too (what `coordinator simulate` writes).
pub fn run_row(
    c: &Campaign,
    row: u64,
    keep: Option<&Path>,
    signal: &AtomicUsize,
) -> Result<RowRun, String> {
    let ls =
        scenario::with_overrides(c.base.clone(), &c.overrides(row)).map_err(|e| e.to_string())?;
    let plan =
        Plan::build(&ls, &crate::host::LIMITS).map_err(|e| format!("{}: {}", e.field, e.why))?;
    let sc = &ls.scenario;
    let seed = |s: Option<u64>| s.map_or_else(|| "-".to_string(), |s| s.to_string());
    let seeds = format!(
        "{}/{}/{}",
        seed(sc.graph.seed),
        seed(sc.initial.seed),
        seed(sc.noise.as_ref().and_then(|n| n.seed))
    );
    let t = Instant::now();
    let mut obs = Observers::new(&plan.network, Defender::for_plan(&plan));
    if let Some(dir) = keep {
        // The run directory `coordinator simulate` writes, beside the row.
        obs = obs.witness(commands::recorder(dir, &plan, &ls).map_err(|e| e.to_string())?);
    }
    let result = crate::reference::simulate_into(&plan, &mut obs, signal);
    let wall = t.elapsed();
    let end = commands::ending(RunMode::Reference, wall, wall, None, result.as_ref().err());
    let dir = keep.map_or_else(String::new, |d| d.display().to_string());
    let (summary, written) = obs.finish(&plan, &dir, end);
    written.map_err(|e| format!("run directory {dir}: {e}"))?;
    Ok(RowRun {
        plan,
        summary,
        seeds,
    })
}

/// Row `row`'s line of `results.csv`.
pub fn row_line(c: &Campaign, row: u64, result: &Result<RowRun, String>) -> String {
    let mut f: Vec<String> = vec![row.to_string(), c.hash.clone()];
    for o in c.overrides(row) {
        f.push(csv(o.split_once('=').map_or("", |(_, v)| v)));
    }
    let (plan, s, seeds) = match result {
        Ok(x) => (&x.plan, &x.summary, &x.seeds),
        Err(e) => {
            f.push(csv(e));
            f.extend(std::iter::repeat_n(String::new(), COLUMNS.len() - 1));
            return f.join(",");
        }
    };
    let attacked: BTreeSet<usize> = s
        .attacks
        .iter()
        .flat_map(|a| a.nodes.iter().copied())
        .collect();
    let identified: BTreeSet<usize> = s.identified.iter().map(|i| i.node).collect();
    let cm = s.last_countermeasure();
    let (cm_step, added, delta_after) = match cm {
        Some(Event::Countermeasure {
            step, added, delta, ..
        }) => (Some(*step), added.clone(), Some(*delta)),
        _ => (None, vec![], None),
    };
    // δ̄ of the identified set, as the defender saw it before acting.
    let delta_before = (!identified.is_empty())
        .then(|| {
            let nodes: Vec<usize> = identified.iter().copied().collect();
            let set = topology::GroundSet::new(plan.n(), &nodes).ok()?;
            topology::spectrum::grounded_spectrum(&plan.graph, &set, topology::Method::Auto, false)
                .ok()
                .map(|sp| sp.delta())
        })
        .flatten();
    let last_rate = s.rates.last();
    // Honest agents named: identified but never attacked.
    let false_alarms = identified.difference(&attacked).count();
    f.extend([
        csv(s.error.as_deref().unwrap_or("")),
        serde_json::to_value(s.outcome)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default(),
        s.verdict
            .as_ref()
            .map_or_else(String::new, |v| v.name().to_string()),
        s.steps_completed.to_string(),
        opt(s.detection_step),
        ids(&attacked.iter().copied().collect::<Vec<_>>()),
        ids(&identified.iter().copied().collect::<Vec<_>>()),
        (identified == attacked).to_string(),
        opt(cm_step),
        s.policy.name().to_string(),
        ids(&added),
        opt(delta_before),
        opt(delta_after),
        opt(s.recovered),
        opt(last_rate.map(|r| r.predicted)),
        opt(last_rate.and_then(|r| r.measured)),
        s.final_disagreement.to_string(),
        false_alarms.to_string(),
        seeds.clone(),
        format!("{:.6}", s.wall_time_s),
    ]);
    f.join(",")
}

/// `campaign.json`: what the directory's rows are of.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    /// [`FORMAT`].
    pub format: u32,
    /// The campaign's hash ([`Campaign::hash`]).
    pub hash: String,
    /// The build that computed the rows.
    pub build: String,
    /// The campaign file, as given.
    pub campaign: String,
    /// The base scenario's file.
    pub scenario: String,
    /// The axes.
    pub axes: Vec<Axis>,
    /// The sample, if any.
    pub sample: Option<Sample>,
    /// The shard this directory holds, if any (none: all rows, or a merge).
    pub shard: Option<Shard>,
    /// Rows of the campaign (all shards).
    pub rows_total: u64,
    /// Rows this directory holds.
    pub rows: u64,
    /// Rows whose run failed (an error in the row).
    pub failed: u64,
    /// Rows not run (interrupted), to be done by `--resume`.
    pub missing: u64,
    /// Seconds the last invocation took.
    pub wall_s: f64,
}

impl Manifest {
    /// The manifest of `rows` of campaign `c` (`failed` of them with an
    /// error), no shard, the rest missing.
    fn of(c: &Campaign, rows: u64, failed: u64) -> Manifest {
        let total = c.rows().len() as u64;
        Manifest {
            format: FORMAT,
            hash: c.hash.clone(),
            build: build(),
            campaign: c.path.display().to_string(),
            scenario: c.base.path.display().to_string(),
            axes: c.axes.clone(),
            sample: c.sample,
            shard: None,
            rows_total: total,
            rows,
            failed,
            missing: total.saturating_sub(rows),
            wall_s: 0.0,
        }
    }
}

/// What a campaign invocation did.
#[derive(Debug, Clone)]
pub struct Done {
    /// The manifest written.
    pub manifest: Manifest,
    /// Rows run now (not resumed).
    pub ran: u64,
    /// Whether Ctrl-C (or a signal) stopped it before every row was run.
    pub interrupted: bool,
}

/// How a campaign runs.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// Only this slice of the rows.
    pub shard: Option<Shard>,
    /// Go on with the rows already in `results.csv`.
    pub resume: bool,
    /// Runs at once.
    pub jobs: usize,
    /// Also write each row's run directory, to `runs/row-N` under the
    /// campaign's directory.
    pub keep_runs: bool,
}

/// Row indices already in a `results.csv` (for `--resume`); its header must
/// be this campaign's.
fn done_rows(path: &Path, header: &str, hash: &str) -> Result<BTreeSet<u64>, CampaignError> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(BTreeSet::new());
    };
    // A last line without its newline was cut short (a crash mid-write): it
    // is dropped here and from the file, and its row runs again.
    let complete = match text.rfind('\n') {
        Some(i) => &text[..=i],
        None => "",
    };
    if complete.len() < text.len() {
        std::fs::write(path, complete).map_err(io(path))?;
    }
    let mut lines = complete.lines();
    match lines.next() {
        Some(h) if h == header => {}
        None => return Ok(BTreeSet::new()),
        Some(_) => {
            return Err(input(
                path,
                "holds the results of another campaign (its header differs): choose another --out",
            ));
        }
    }
    let width = fields(header).len();
    let mut rows = BTreeSet::new();
    for line in lines {
        let f = fields(line);
        if f.len() != width {
            return Err(input(
                path,
                format!("a line of {} fields, not {width}: {line}", f.len()),
            ));
        }
        if f[1] != hash {
            return Err(input(
                path,
                format!(
                    "holds rows of campaign {} (this one is {hash}): choose another --out",
                    f[1]
                ),
            ));
        }
        if let Ok(r) = f[0].parse::<u64>() {
            rows.insert(r);
        }
    }
    Ok(rows)
}

/// Runs the campaign's rows (`opts.shard`'s), `opts.jobs` at a time, appending each
/// finished row to `out/results.csv` as it comes (so an interruption keeps every
/// finished row), then writes the rows in order and `campaign.json`. With
/// `resume`, rows already in `results.csv` are skipped. `progress(done,
/// total)` is told each row.
pub fn run(
    c: &Campaign,
    out: &Path,
    opts: &Options,
    signal: &AtomicUsize,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Done, CampaignError> {
    let Options {
        shard,
        resume,
        jobs,
        keep_runs,
    } = *opts;
    let t = Instant::now();
    std::fs::create_dir_all(out).map_err(io(out))?;
    let results = out.join("results.csv");
    let head = header(c);
    let mut have = if resume {
        done_rows(&results, &head, &c.hash)?
    } else {
        if results.exists() {
            return Err(input(
                &results,
                "exists: pass --resume to go on with it, or choose another --out",
            ));
        }
        BTreeSet::new()
    };
    let all = c.rows();
    let mine: Vec<u64> = all
        .iter()
        .enumerate()
        .filter(|(i, _)| shard.is_none_or(|s| s.holds(*i)))
        .map(|(_, &r)| r)
        .collect();
    // Rows in the file that are not this campaign's shard are refused.
    if let Some(r) = have.iter().find(|r| mine.binary_search(r).is_err()) {
        return Err(input(&results, format!("holds row {r}, not of this shard")));
    }
    let todo: Vec<u64> = mine.iter().copied().filter(|r| !have.contains(r)).collect();
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&results)
        .map_err(io(&results))?;
    if have.is_empty() && file.metadata().map(|m| m.len()).unwrap_or(0) == 0 {
        writeln!(file, "{head}").map_err(io(&results))?;
    }
    let total = mine.len() as u64;
    let next = AtomicUsize::new(0);
    let (tx, rx) = std::sync::mpsc::channel::<(u64, String)>();
    let mut ran = 0u64;
    let write_err: Option<std::io::Error> = std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            let tx = tx.clone();
            let (todo, next) = (&todo, &next);
            scope.spawn(move || {
                loop {
                    if signal.load(Ordering::Relaxed) != 0 {
                        break;
                    }
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&row) = todo.get(i) else { break };
                    let keep = keep_runs.then(|| out.join("runs").join(format!("row-{row}")));
                    let result = run_row(c, row, keep.as_deref(), signal);
                    // A run cut short by the signal is not a row: --resume runs it.
                    if signal.load(Ordering::Relaxed) != 0 {
                        break;
                    }
                    if tx.send((row, row_line(c, row, &result))).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let mut err = None;
        for (row, line) in rx {
            if err.is_none() {
                // One write per row, its newline with it.
                if let Err(e) = file.write_all(format!("{line}\n").as_bytes()) {
                    err = Some(e);
                    signal.store(1, Ordering::Relaxed);
                    continue;
                }
                have.insert(row);
                ran += 1;
                progress(have.len() as u64, total);
            }
        }
        err
    });
    if let Some(e) = write_err {
        return Err(CampaignError::Io {
            path: results.display().to_string(),
            err: e,
        });
    }
    drop(file);
    let interrupted = (have.len() as u64) < total;
    let failed = sort_results(&results)?;
    let manifest = Manifest {
        shard,
        missing: total - have.len() as u64,
        wall_s: t.elapsed().as_secs_f64(),
        ..Manifest::of(c, have.len() as u64, failed)
    };
    write_manifest(out, &manifest, c)?;
    Ok(Done {
        manifest,
        ran,
        interrupted,
    })
}

/// Rewrites `results.csv` with its rows in ascending row order (through a
/// temporary file renamed over it); returns the rows that hold an error.
fn sort_results(path: &Path) -> Result<u64, CampaignError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    let mut lines = text.lines();
    let head = lines.next().unwrap_or("").to_string();
    let names = fields(&head);
    let width = names.len();
    let error_col = names
        .iter()
        .position(|h| h == "error")
        .unwrap_or(usize::MAX);
    let mut rows: Vec<(u64, bool, &str)> = lines
        .filter_map(|l| {
            let f = fields(l);
            (f.len() == width).then_some(())?;
            let failed = f.get(error_col).is_some_and(|e| !e.is_empty());
            Some((f[0].parse().ok()?, failed, l))
        })
        .collect();
    rows.sort_by_key(|r| r.0);
    rows.dedup_by_key(|r| r.0);
    let failed = rows.iter().filter(|r| r.1).count() as u64;
    let tmp = path.with_extension("csv.tmp");
    let mut body = head + "\n";
    for (_, _, l) in rows {
        body.push_str(l);
        body.push('\n');
    }
    std::fs::write(&tmp, body).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))?;
    Ok(failed)
}

/// `campaign.json`, and beside it the campaign and base scenario as run (what
/// `rerun` and `merge` read).
fn write_manifest(out: &Path, m: &Manifest, c: &Campaign) -> Result<(), CampaignError> {
    let p = out.join("campaign.json");
    let text = serde_json::to_string_pretty(m).map_err(|e| CampaignError::Io {
        path: p.display().to_string(),
        err: std::io::Error::other(e),
    })? + "\n";
    std::fs::write(&p, text).map_err(io(&p))?;
    let ct = out.join("campaign.toml");
    std::fs::write(&ct, &c.text).map_err(io(&ct))?;
    let st = out.join("scenario.toml");
    std::fs::write(&st, &c.base.text).map_err(io(&st))?;
    Ok(())
}

/// Reads a campaign directory's manifest.
pub fn manifest(dir: &Path) -> Result<Manifest, CampaignError> {
    let p = dir.join("campaign.json");
    let text = std::fs::read_to_string(&p).map_err(io(&p))?;
    serde_json::from_str(&text).map_err(|e| input(&p, format!("not a campaign.json: {e}")))
}

/// The campaign a directory holds the rows of, as it was run (from its copies
/// of the campaign file and the base scenario; the base's own path kept for
/// its messages).
pub fn campaign_of(dir: &Path) -> Result<Campaign, CampaignError> {
    let m = manifest(dir)?;
    let text = std::fs::read_to_string(dir.join("campaign.toml"))
        .map_err(io(&dir.join("campaign.toml")))?;
    let base_text = std::fs::read_to_string(dir.join("scenario.toml"))
        .map_err(io(&dir.join("scenario.toml")))?;
    let base = scenario::parse(Path::new(&m.scenario), base_text)
        .map_err(|e| input(&dir.join("scenario.toml"), e.to_string()))?;
    let hash = format!(
        "{:016x}",
        fnv1a(&[text.as_bytes(), base.text.as_bytes(), build().as_bytes()])
    );
    if hash != m.hash {
        return Err(input(
            &dir.join("campaign.json"),
            format!(
                "was computed by build {} (hash {}); this is build {} (hash {hash}): rerun it with that build",
                m.build,
                m.hash,
                build()
            ),
        ));
    }
    // The axes from the hashed text itself, not from the manifest.
    let file = dir.join("campaign.toml");
    let doc: toml::Table = toml::from_str(&text).map_err(|e| input(&file, e.message()))?;
    let mut axes = Vec::new();
    if let Some(t) = doc.get("axes").and_then(toml::Value::as_table) {
        for (key, v) in t {
            axes.push(Axis {
                key: key.clone(),
                values: axis_values(&file, key, v)?,
            });
        }
    }
    if axes.is_empty() {
        return Err(input(&file, "[axes]: the grid is empty"));
    }
    Ok(Campaign {
        path: PathBuf::from(m.campaign.clone()),
        text,
        base,
        axes,
        sample: m.sample,
        hash,
    })
}

/// Joins shard directories into `out`: one `results.csv` with every row in
/// order and a `campaign.json`; shards of another campaign or build, or two
/// holding the same row, are refused by name.
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<Manifest, CampaignError> {
    let Some(first) = dirs.first() else {
        return Err(input(out, "merge needs shard directories"));
    };
    let c = campaign_of(first)?;
    let head = header(&c);
    let mut rows: Vec<(u64, String)> = Vec::new();
    let mut seen = BTreeSet::new();
    for d in dirs {
        let m = manifest(d)?;
        if m.hash != c.hash {
            return Err(input(
                &d.join("campaign.json"),
                format!(
                    "is of campaign {} (hash {}), not {} (hash {})",
                    m.campaign,
                    m.hash,
                    c.path.display(),
                    c.hash
                ),
            ));
        }
        let p = d.join("results.csv");
        let text = std::fs::read_to_string(&p).map_err(io(&p))?;
        let mut lines = text.lines();
        if lines.next() != Some(head.as_str()) {
            return Err(input(&p, "its header is not the campaign's"));
        }
        for l in lines {
            let Some(r) = fields(l).first().and_then(|r| r.parse::<u64>().ok()) else {
                continue;
            };
            if !seen.insert(r) {
                return Err(input(&p, format!("row {r} is in two shards")));
            }
            rows.push((r, l.to_string()));
        }
    }
    rows.sort_by_key(|r| r.0);
    std::fs::create_dir_all(out).map_err(io(out))?;
    let p = out.join("results.csv");
    let mut body = head + "\n";
    for (_, l) in &rows {
        body.push_str(l);
        body.push('\n');
    }
    std::fs::write(&p, body).map_err(io(&p))?;
    let failed = sort_results(&p)?;
    let m = Manifest::of(&c, rows.len() as u64, failed);
    write_manifest(out, &m, &c)?;
    Ok(m)
}

/// Reruns row `row` of the campaign in `dir` alone, writing its full run
/// directory to `out` (as `coordinator simulate` does): the same run, bit for
/// bit, as the campaign's row.
pub fn rerun(
    dir: &Path,
    row: u64,
    out: &Path,
    signal: &AtomicUsize,
) -> Result<Summary, CommandError> {
    let c = campaign_of(dir).map_err(|e| CommandError::Usage(e.to_string()))?;
    if c.rows().binary_search(&row).is_err() {
        return Err(CommandError::Usage(format!(
            "{}: the campaign has no row {row}",
            dir.display()
        )));
    }
    let ls = scenario::with_overrides(c.base.clone(), &c.overrides(row))?;
    let plan = Plan::build(&ls, &crate::host::LIMITS)?;
    commands::simulate(&ls, &plan, out, Default::default(), signal)
}

/// Rows per second and the time left, for a progress line.
pub fn rate(done: u64, total: u64, elapsed: Duration) -> (f64, f64) {
    let s = elapsed.as_secs_f64();
    let per = if s > 0.0 { done as f64 / s } else { 0.0 };
    let left = if per > 0.0 {
        (total - done.min(total)) as f64 / per
    } else {
        0.0
    };
    (per, left)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn campaign(axes: &str) -> Result<Campaign, CampaignError> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        Campaign::parse(
            &dir.join("c.toml"),
            format!("scenario = \"section-6-3.toml\"\n{axes}"),
            false,
        )
    }

    #[test]
    fn the_grid_its_sample_and_shards_are_pure_functions_of_the_file() {
        let c = campaign("[axes]\n\"graph.seed\" = { from = 1, to = 3 }\n\"defence.policy\" = [\"ground-more\", \"redesign\"]\n")
            .unwrap();
        assert_eq!(c.rows(), (0..6).collect::<Vec<_>>());
        assert_eq!(
            c.overrides(0),
            ["defence.policy=ground-more", "graph.seed=1"]
        );
        assert_eq!(c.overrides(5), ["defence.policy=redesign", "graph.seed=3"]);
        let s = campaign(
            "[axes]\n\"graph.seed\" = { from = 1, to = 100 }\n[sample]\ncount = 7\nseed = 3\n",
        )
        .unwrap();
        let rows = s.rows();
        assert_eq!(rows.len(), 7);
        assert_eq!(rows, s.rows());
        assert!(rows.windows(2).all(|w| w[0] < w[1]) && rows[6] < 100);
        // Three shards: disjoint, and together every row.
        let shards: Vec<Shard> = (1..=3)
            .map(|k| Shard::parse(&format!("{k}/3")).unwrap())
            .collect();
        for i in 0..10 {
            assert_eq!(shards.iter().filter(|s| s.holds(i)).count(), 1);
        }
        for bad in ["0/3", "4/3", "3", "a/b", "1/0"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn fields_read_back_what_csv_writes_and_values_round_trip() {
        for v in ["plain", "a,b", "say \"x\"", "[[1.07, 1.0], [0.0, 1.0]]", ""] {
            let line = format!("1,{},z", csv(v));
            assert_eq!(fields(&line), ["1", v, "z"], "{v}");
        }
        assert_eq!(fields(&csv("two\nlines")), ["two lines"]);
        for v in ["redesign", "true", "7", "[1]", "1979-05-27", "0x10"] {
            let text = toml_text(&toml::Value::String(v.into()));
            let back = toml::from_str::<toml::Table>(&format!("v = {text}"))
                .ok()
                .and_then(|mut t| t.remove("v"))
                .unwrap_or_else(|| toml::Value::String(text.clone()));
            assert_eq!(back, toml::Value::String(v.into()), "{v} written {text}");
        }
    }

    #[test]
    fn bad_campaigns_are_named_before_anything_runs() {
        for (axes, says) in [
            ("[axes]\n", "the grid is empty"),
            ("[axes]\n\"graph.seed\" = []\n", "no values"),
            ("[axes]\n\"graph.sed\" = [1]\n", "axis graph.sed = 1"),
            ("[axes]\n\"graph.d\" = [6, 25]\n", "axis graph.d = 25"),
            (
                "[axes]\n\"graph.seed\" = { from = 5, to = 1 }\n",
                "no range",
            ),
            ("[axes]\n\"graph.seed\" = 4\n", "a list of values"),
            ("[axis]\n\"graph.seed\" = [1]\n", "unknown key \"axis\""),
            (
                "[axes]\n\"graph.seed\" = [1]\n[sample]\ncount = 0\nseed = 1\n",
                "at least 1",
            ),
            (
                "[axes]\n\"graph.seed\" = { from = 1, to = 10000 }\n\"initial.seed\" = { from = 1, to = 10000 }\n",
                "pass --yes",
            ),
            (
                "[axes]\n\"graph.seed\" = { from = 1, to = 10000000000 }\n[sample]\ncount = 5\nseed = 1\n",
                "over 1000000 values",
            ),
        ] {
            let e = campaign(axes).expect_err(axes).to_string();
            assert!(e.contains(says), "{axes}: {e}");
        }
    }
}
