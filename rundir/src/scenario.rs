//! Scenario files (TOML): what a user writes to describe a run. A boundary that
//! outside programs write and read: keys are never renamed, only added. Parsed
//! here (syntax, unknown keys); every value is validated when the runtime builds
//! its plan, so that a mistake is reported with the field's name before anything
//! is spawned or created.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// A scenario error: which file, which field, what is wrong.
#[derive(Debug, Error)]
#[error("scenario {file}: {field}: {why}")]
pub struct ScenarioError {
    /// The scenario file.
    pub file: String,
    /// The offending field ("graph.d", "dynamics.a", …; "toml" for syntax).
    pub field: String,
    /// What is wrong.
    pub why: String,
}

/// The scenario as written.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Swarm name: every service name starts with it.
    pub name: String,
    /// Steps to run.
    pub steps: u64,
    /// The communication graph.
    pub graph: GraphSpec,
    /// Agent dynamics and gain.
    pub dynamics: DynamicsSpec,
    /// Initial states.
    pub initial: InitialSpec,
    /// Formation offsets (consensus on x_i − h_i).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub formation: Option<FormationSpec>,
    /// What the defender does after detecting and identifying a grounding.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub defence: Option<DefenceSpec>,
    /// Process and measurement noise (absent: the noise-free network).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<NoiseSpec>,
    /// The defender's detector of agents out of the law.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detector: Option<DetectorSpec>,
    /// Attacks, each handed to an attacker process the coordinator starts.
    #[serde(default, rename = "attack", skip_serializing_if = "Vec::is_empty")]
    pub attacks: Vec<AttackSpec>,
    /// The paper's numbers for this scenario, set beside the run's in `report.md`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper: Option<PaperSpec>,
    /// What the state components and a step are, for the figures' axes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plot: Option<PlotSpec>,
}

/// `[plot]`: what the numbers mean, for the figures' axes.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct PlotSpec {
    /// A name for each state component, with its unit ("velocity (m/s)").
    pub states: Option<Vec<String>>,
    /// What one step is ("0.1 s"), shown on the time axes.
    pub step: Option<String>,
}

/// `[paper]`: what the paper reports for the experiment a scenario reproduces. Its
/// graph is not published, so graph-dependent numbers are compared, not asserted.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct PaperSpec {
    /// The paper's section ("6.2").
    pub section: String,
    /// δ of the nongrounded network.
    pub delta: Option<f64>,
    /// δ̄ with the attacked nodes grounded.
    pub delta_bar: Option<f64>,
    /// M(A).
    pub unstable_product: Option<f64>,
    /// λ̄1 after the countermeasure.
    pub lambda_bar1_after: Option<f64>,
    /// δ̄ after the countermeasure.
    pub delta_bar_after: Option<f64>,
    /// A 2 % settling time (steps) that an independent check found, where the
    /// paper shows one only in a figure (section 6.1).
    pub settling_check: Option<f64>,
    /// The state component (1-based) `settling_check` is of; default the last.
    pub settling_component: Option<usize>,
    /// Anything else worth a line in the report.
    pub note: Option<String>,
}

/// `[defence]`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct DefenceSpec {
    /// `none` (observe and report), `redesign` (section 5, 2a), `ground-more`
    /// (2b) or `robust` (item 1).
    #[serde(default)]
    pub policy: Policy,
    /// Act at this step (once an agent is identified) instead of on the alarm.
    pub at: Option<u64>,
    /// ground-more: ground exactly this many more nodes.
    pub add: Option<usize>,
    /// redesign and ground-more: the ζ of the gains designed at run time
    /// (absent: the midpoint of the admissible range, searched outwards when it
    /// certifies none).
    pub zeta: Option<f64>,
    /// ground-more: which nodes — `greedy` (the default: Lemma 3's largest
    /// eigenratio, one at a time), `exact` (a smallest set, the largest δ̄
    /// among those), `degree` or `random`.
    pub strategy: Option<String>,
    /// ground-more with `exact`: grounded spectra the search may evaluate.
    pub strategy_budget: Option<u64>,
    /// ground-more with `random`: the seed of the draws.
    pub strategy_seed: Option<u64>,
}

/// `[noise]`: agent i steps x_i(k+1) = A x_i + B u_i + w_i(k) and publishes
/// y_i(k) = x_i(k) + v_i(k); every controller reads published values only.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// w: a standard deviation σ_w (Σ_w = σ_w² I) or an n×n covariance Σ_w.
    pub process: Option<Spread>,
    /// v: a standard deviation σ_v (Σ_v = σ_v² I) or an n×n covariance Σ_v.
    pub measurement: Option<Spread>,
    /// The seed of every draw (default 1): agent i's noise at step k is a pure
    /// function of (seed, i, k). The defender is never told it.
    pub seed: Option<u64>,
}

/// A noise's size as written: a scalar standard deviation, or a covariance matrix.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(untagged)]
pub enum Spread {
    /// σ: the covariance σ² I.
    Sigma(f64),
    /// Σ, row by row: symmetric positive semi-definite.
    Covariance(Vec<Vec<f64>>),
}

/// `[detector]`: how the defender tells an agent out of the law.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct DetectorSpec {
    /// `exact` (recompute every step bit for bit: the default without noise,
    /// refused with noise, where it would name every agent), `chi2` (the
    /// default with noise) or `cusum`.
    pub kind: Option<DetectorKind>,
    /// α: the false-alarm probability per agent and step the detector is set
    /// to (the noisy detectors only; default [`DEFAULT_FALSE_ALARM_RATE`]).
    pub false_alarm_rate: Option<f64>,
    /// CUSUM's drift b, subtracted from the whitened statistic at each step
    /// (whose mean is its degrees of freedom m): above m (default
    /// [`DEFAULT_CUSUM_BIAS_SIGMAS`] standard deviations of it above).
    pub cusum_bias: Option<f64>,
}

/// CUSUM's default drift: b = m + this·√(2m), the statistic's mean plus this
/// many of its standard deviations (a χ²(m) has variance 2m).
pub const DEFAULT_CUSUM_BIAS_SIGMAS: f64 = 1.0;

/// α when a noisy scenario names none: per agent and step, so a network of N
/// agents raises N·α false alarms per step on average (one in 500 steps at
/// N = 20).
pub const DEFAULT_FALSE_ALARM_RATE: f64 = 1e-4;

/// The defender's detector of agents out of the law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DetectorKind {
    /// Recompute each agent's step bit for bit (noise-free runs).
    Exact,
    /// χ² on each agent's residual, per step.
    Chi2,
    /// CUSUM on each agent's whitened residual (its innovations).
    Cusum,
}

impl DetectorKind {
    /// The word scenarios and files use.
    pub fn name(self) -> &'static str {
        match self {
            DetectorKind::Exact => "exact",
            DetectorKind::Chi2 => "chi2",
            DetectorKind::Cusum => "cusum",
        }
    }
}

/// `[[attack]]`: the targets, the first step, and the mode with its parameters,
/// spelt as [`law::AttackMode`] spells them (`mode = "hijack"`, `k1 = [..]`,
/// `c1 = ..`): the mode is parsed by that one type when the plan is built, so a
/// parameter of another mode or an unknown key is refused there, naming the attack.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, Default)]
pub struct AttackSpec {
    /// One target…
    pub node: Option<usize>,
    /// …or several.
    pub nodes: Option<Vec<usize>>,
    /// First step.
    pub at: u64,
    /// `mode` and its parameters (see [`law::AttackMode`]).
    #[serde(flatten)]
    pub mode: toml::Table,
}

/// `[graph]`: a random d-regular graph (n, d, seed) or a graph file.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct GraphSpec {
    /// Nodes.
    pub n: Option<usize>,
    /// Degree.
    pub d: Option<usize>,
    /// Seed.
    pub seed: Option<u64>,
    /// A graph file in the topology JSON format, relative to the scenario file.
    pub file: Option<String>,
}

/// `[dynamics]`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DynamicsSpec {
    /// A, row by row.
    pub a: Vec<Vec<f64>>,
    /// B (single input): one entry per state.
    pub b: Vec<f64>,
    /// K; designed by topology (leaderless) when absent.
    pub k: Option<Vec<f64>>,
    /// ζ for the designed gain.
    pub zeta: Option<f64>,
}

/// `[initial]`: uniform in [−scale, scale] from a seed, or explicit states.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    /// Seed of the uniform draw.
    pub seed: Option<u64>,
    /// Half-width of the uniform draw.
    pub scale: Option<f64>,
    /// Centre of the uniform draw (default 0); with scale = 0 every agent starts
    /// here (the section 6.1 platoon starts at its lead vehicle's equilibrium).
    pub centre: Option<Vec<f64>>,
    /// Explicit x_i(0), one row per agent.
    pub states: Option<Vec<Vec<f64>>>,
}

/// `[formation]`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FormationSpec {
    /// h_i, one row per agent.
    pub offsets: Vec<Vec<f64>>,
}

/// What the defender does once it has detected and identified a grounding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Policy {
    /// Observe and report only.
    #[default]
    None,
    /// Section 5, 2a: when the grounded network is consensusable, design K for
    /// L̄(S) and switch every agent to it at one step.
    Redesign,
    /// Section 5, 2b (the paper's simulation): ground more nodes, chosen greedily
    /// until M(A) < δ̄(S); they follow the identified leader's trajectory (relayed
    /// in the tick), and K is redesigned for L̄(S) when the current one fails it.
    GroundMore,
    /// Section 5, item 1 (passive): the plan's K is the robust design, which
    /// stabilises the leaderless network and every single-node grounding; nothing
    /// changes at run time. A scenario for which no such K exists is refused.
    Robust,
}

/// When and how much the defender acts, beyond what its policy does.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Trigger {
    // `add` before `at`: `plan.json` has always listed them in this order.
    /// ground-more: ground exactly this many more nodes (greedily), instead of as
    /// few as restore consensusability.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub add: Option<usize>,
    /// Act at the first step ≥ `at` at which an agent has been identified, instead
    /// of on the first alarm (the paper's section 6.3 acts at k = 150).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub at: Option<u64>,
}

impl Trigger {
    /// Checks the trigger against the policy and the run: the field at fault and
    /// why.
    pub fn check(
        &self,
        policy: Policy,
        steps: u64,
        n: usize,
    ) -> Result<(), (&'static str, String)> {
        if let Some(at) = self.at {
            if !matches!(policy, Policy::Redesign | Policy::GroundMore) {
                return Err((
                    "defence.at",
                    format!("policy {} never acts at run time", policy.name()),
                ));
            }
            if at >= steps {
                return Err((
                    "defence.at",
                    format!("step {at} is past the run's last step {}", steps - 1),
                ));
            }
        }
        if let Some(add) = self.add {
            if policy != Policy::GroundMore {
                return Err((
                    "defence.add",
                    format!(
                        "counts nodes to ground: needs policy ground-more, not {}",
                        policy.name()
                    ),
                ));
            }
            if add == 0 || add + 2 > n {
                return Err((
                    "defence.add",
                    format!(
                        "{add} nodes: between 1 and {} (one leader, one follower left)",
                        n.saturating_sub(2)
                    ),
                ));
            }
        }
        Ok(())
    }
}

impl Policy {
    /// Every policy.
    pub const ALL: [Policy; 4] = [
        Policy::None,
        Policy::Redesign,
        Policy::GroundMore,
        Policy::Robust,
    ];

    /// Whether the policy acts at run time (and so can be chosen for a run with
    /// `--policy`); `robust` shapes the plan's K before anything runs.
    pub fn acts_at_run_time(self) -> bool {
        !matches!(self, Policy::Robust)
    }

    /// The policy of a name ([`Policy::name`]).
    pub fn from_name(name: &str) -> Option<Policy> {
        Policy::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The name scenario files and `--policy` use.
    pub fn name(self) -> &'static str {
        match self {
            Policy::None => "none",
            Policy::Redesign => "redesign",
            Policy::GroundMore => "ground-more",
            Policy::Robust => "robust",
        }
    }
}

/// A parsed scenario with the file it came from (for relative paths and messages).
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    /// The scenario.
    pub scenario: Scenario,
    /// The file's path as given.
    pub path: PathBuf,
    /// The file's text, recorded with the run.
    pub text: String,
}

impl LoadedScenario {
    /// An error about `field` of this scenario.
    pub fn error(&self, field: &str, why: impl Into<String>) -> ScenarioError {
        ScenarioError {
            file: self.path.display().to_string(),
            field: field.to_string(),
            why: why.into(),
        }
    }

    /// Resolves a path written in the scenario relative to the scenario's directory.
    pub fn resolve(&self, p: &str) -> PathBuf {
        let p = Path::new(p);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.path.parent().unwrap_or(Path::new(".")).join(p)
        }
    }
}

/// Reads and parses a scenario file (syntax and unknown keys; values are checked
/// when the plan is built).
pub fn load(path: &Path) -> Result<LoadedScenario, ScenarioError> {
    let text = crate::input::read_bounded(path, crate::input::MAX_INPUT_FILE).map_err(|e| {
        ScenarioError {
            file: path.display().to_string(),
            field: "file".into(),
            why: e.to_string(),
        }
    })?;
    parse(path, text)
}

/// Parses scenario text.
pub fn parse(path: &Path, text: String) -> Result<LoadedScenario, ScenarioError> {
    let scenario: Scenario = toml::from_str(&text).map_err(|e| ScenarioError {
        file: path.display().to_string(),
        field: e
            .span()
            .map(|s| locate(&text, s.start))
            .unwrap_or_else(|| "toml".into()),
        why: e.message().to_string(),
    })?;
    Ok(LoadedScenario {
        scenario,
        path: path.to_path_buf(),
        text,
    })
}

/// Names the place of byte `at` of a scenario's text: the key written there
/// under its table (`graph.n`, `attack[1].at`), with the line and column — what
/// a syntax or type error points at.
fn locate(text: &str, at: usize) -> String {
    let at = at.min(text.len());
    let before = &text[..at];
    let line_no = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    let line = text[line_start..].lines().next().unwrap_or("");
    // The table: the last header above; arrays of tables are counted.
    let mut table = String::new();
    let mut counts: std::collections::HashMap<String, usize> = Default::default();
    for l in text[..line_start].lines() {
        let l = l.trim();
        if let Some(name) = l.strip_prefix("[[").and_then(|r| r.split("]]").next()) {
            let name = name.trim().to_string();
            let i = counts.entry(name.clone()).or_insert(0);
            table = format!("{name}[{i}]");
            *i += 1;
        } else if let Some(name) = l.strip_prefix('[').and_then(|r| r.split(']').next()) {
            table = name.trim().to_string();
        }
    }
    let key = line
        .split_once('=')
        .map(|(k, _)| k.trim())
        .filter(|k| !k.is_empty() && !k.starts_with('#') && !k.starts_with('['));
    let field = match (table.is_empty(), key) {
        (_, None) if table.is_empty() => "toml".to_string(),
        (_, None) => table,
        (true, Some(k)) => k.to_string(),
        (false, Some(k)) => format!("{table}.{k}"),
    };
    format!("{field} (line {line_no}, column {column})")
}
/// The default scenario (what `run` and `simulate` do without a file, and the
/// main job): the paper's section 6.3 story on the section 6.2 network — node 0
/// frozen at step 50, the defender detecting, identifying and grounding more.
pub const DEFAULT_SCENARIO: &str = include_str!("../../scenarios/section-6-3.toml");

/// The section 6.2 network alone (N = 20, d = 6, A = [[1.07, 1], [0, 1]],
/// B = [0; 1], gain designed, no attack): the base the tests vary.
pub const NETWORK_SCENARIO: &str = include_str!("../../scenarios/network.toml");

/// The scenario with `--set KEY=VALUE` overrides applied, in order: KEY a
/// dotted path (`graph.seed`, `defence.policy`, `attack[0].at`; a missing
/// table is made), VALUE a TOML value (`7`, `1e-3`, `[0.0, 1.0]`, `"x"`) or,
/// when it is not one, a string (`redesign`). None given: the scenario as it
/// is, its text untouched. Otherwise its text is the overridden scenario
/// written out (floats as the shortest text that reads back to the same
/// bits), under a comment naming the file and the overrides, so a run
/// directory records what ran. A malformed override, an unknown key or a bad
/// value is an error naming the `--set`.
pub fn with_overrides(
    ls: LoadedScenario,
    sets: &[String],
) -> Result<LoadedScenario, ScenarioError> {
    if sets.is_empty() {
        return Ok(ls);
    }
    let file = ls.path.display().to_string();
    let bad = |set: &str, why: String| ScenarioError {
        file: file.clone(),
        field: format!("--set {set}"),
        why,
    };
    let mut doc: toml::Table = toml::from_str(&ls.text).map_err(|e| ScenarioError {
        file: file.clone(),
        field: "toml".into(),
        why: e.message().to_string(),
    })?;
    let mut scenario = ls.scenario;
    for set in sets {
        let Some((key, raw)) = set.split_once('=') else {
            return Err(bad(set, "expected KEY=VALUE".into()));
        };
        let value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(raw.to_string()));
        set_key(&mut doc, key.trim(), value).map_err(|why| bad(set, why))?;
        // Checked one at a time, so an error names the override that made it.
        scenario = doc
            .clone()
            .try_into()
            .map_err(|e: toml::de::Error| bad(set, e.message().to_string()))?;
    }
    let body = toml::to_string(&doc).map_err(|e| ScenarioError {
        file: file.clone(),
        field: "--set".into(),
        why: e.to_string(),
    })?;
    let text = format!(
        "# {file}, with --set {}\n{body}",
        sets.join(" --set ").replace('\n', " ")
    );
    Ok(LoadedScenario {
        scenario,
        path: ls.path,
        text,
    })
}

/// Sets the dotted `key` of `doc` to `value`; why not, when it cannot be.
fn set_key(doc: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(format!("{key:?} is not a dotted key such as graph.seed"));
    }
    let parts: Vec<&str> = key.split('.').collect();
    let mut table = doc;
    for (i, part) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        // `name[index]`: an element of an array of tables (`attack[0]`).
        let (name, index) = match part.split_once('[') {
            Some((name, rest)) => {
                let idx = rest
                    .strip_suffix(']')
                    .and_then(|n| n.parse::<usize>().ok())
                    .ok_or_else(|| format!("{part:?}: write name[index], e.g. attack[0]"))?;
                (name, Some(idx))
            }
            None => (*part, None),
        };
        match index {
            None if last => {
                table.insert(name.to_string(), value);
                return Ok(());
            }
            None => {
                let entry = table
                    .entry(name.to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()));
                table = entry
                    .as_table_mut()
                    .ok_or_else(|| format!("{name} is not a table"))?;
            }
            Some(idx) => {
                let array = table
                    .get_mut(name)
                    .and_then(toml::Value::as_array_mut)
                    .ok_or_else(|| format!("{name} is not a list of tables here"))?;
                let len = array.len();
                let element = array
                    .get_mut(idx)
                    .ok_or_else(|| format!("{name}[{idx}]: the scenario has {len}"))?;
                if last {
                    *element = value;
                    return Ok(());
                }
                table = element
                    .as_table_mut()
                    .ok_or_else(|| format!("{name}[{idx}] is not a table"))?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_set_any_key_and_name_the_bad_ones() {
        let base = parse(Path::new("n.toml"), NETWORK_SCENARIO.to_string()).expect("network");
        let set = |sets: &[&str]| {
            let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
            with_overrides(base.clone(), &sets)
        };
        let ls = set(&[
            "graph.seed=7",
            "steps=600",
            "defence.policy=redesign",
            "initial.scale=0.5",
        ])
        .expect("overrides");
        assert_eq!(ls.scenario.graph.seed, Some(7));
        assert_eq!(ls.scenario.steps, 600);
        assert_eq!(
            ls.scenario.defence.as_ref().map(|d| d.policy),
            Some(Policy::Redesign)
        );
        // The recorded text reads back to the same scenario, and says how it came.
        assert_eq!(
            parse(Path::new("r.toml"), ls.text.clone())
                .expect("text")
                .scenario,
            ls.scenario
        );
        assert!(
            ls.text
                .starts_with("# n.toml, with --set graph.seed=7 --set steps=600"),
            "{}",
            ls.text
        );
        // None: the text untouched.
        assert_eq!(set(&[]).expect("none").text, NETWORK_SCENARIO);
        for (sets, says) in [
            (
                vec!["graph.sed=7"],
                "--set graph.sed=7: unknown field `sed`",
            ),
            (vec!["steps=many"], "--set steps=many"),
            (vec!["steps"], "expected KEY=VALUE"),
            (vec!["graph..n=3"], "not a dotted key"),
            (vec!["attack[3].at=5"], "attack[3]"),
            (vec!["steps.n=5"], "steps is not a table"),
        ] {
            let e = set(&sets).expect_err(says).to_string();
            assert!(e.contains(says), "{sets:?}: {e}");
        }
    }

    #[test]
    fn the_embedded_scenarios_parse() {
        let s = parse(Path::new("default"), DEFAULT_SCENARIO.to_string()).unwrap();
        assert_eq!(s.scenario.attacks.len(), 1);
        let s = parse(Path::new("network.toml"), NETWORK_SCENARIO.to_string()).unwrap();
        assert_eq!(s.scenario.graph.n, Some(20));
    }

    #[test]
    fn type_errors_and_duplicates_name_the_key_line_and_column() {
        let text = NETWORK_SCENARIO.replace("n = 20", "n = \"twenty\"");
        let e = parse(Path::new("x.toml"), text).unwrap_err();
        assert!(e.field.starts_with("graph.n (line 7, column"), "{e}");
        let text = NETWORK_SCENARIO.replace("d = 6", "d = 6\nd = 7");
        let e = parse(Path::new("x.toml"), text).unwrap_err();
        assert!(e.field.starts_with("graph.d (line 9,"), "{e}");
        assert!(e.why.contains("duplicate key"), "{e}");
        let text =
            format!("{NETWORK_SCENARIO}\n[[attack]]\nnode = 1\nat = -5\nmode = \"freeze\"\n");
        let e = parse(Path::new("x.toml"), text).unwrap_err();
        assert!(e.field.starts_with("attack[0].at (line"), "{e}");
    }

    #[test]
    fn unknown_keys_are_named() {
        let text = NETWORK_SCENARIO.replace("steps =", "stepz = 3\nsteps =");
        let e = parse(Path::new("x.toml"), text).unwrap_err().to_string();
        assert!(e.contains("stepz"), "{e}");
        let text = NETWORK_SCENARIO.replace("[graph]", "[graph]\ndegree = 3");
        let e = parse(Path::new("x.toml"), text).unwrap_err().to_string();
        assert!(e.contains("degree"), "{e}");
    }
}
