//! The typed content of a run directory's JSON files: `summary.json`
//! ([`Summary`]), each line of `events.jsonl` ([`Event`]), the rates
//! ([`Rate`]) and `plan.json` ([`PlanFacts`]). Written by the runtime, read by
//! the viewer and by outside programs; enums where the files hold a fixed set of
//! words.

use crate::num;
use crate::scenario::{Policy, Trigger};
use law::Attack;
use serde::{Deserialize, Serialize};
use topology::analysis::{ser_f64_inf, ser_vec_inf};

/// The version of the run directory's layout that `summary.json`'s `format`
/// names. Readers accept this one and older; files written before the field
/// existed read as 0 (their layout is version 1's without the field). Version 2
/// added `attacks.jsonl` and the summary's `applied_attacks`; version 3 the rate
/// after `disturbed` (agents that listen with an input added); version 4 rates
/// identified from graph modes, with `excited`; version 5 the rate of the
/// `nominal` regime from step 0, and a countermeasure's `zeta`.
pub const FORMAT_VERSION: u32 = 5;

/// How the run was made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunMode {
    /// Real processes, one per agent.
    Swarm,
    /// The in-process reference simulator.
    Reference,
}

/// How the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// Every step was run.
    Completed,
    /// A signal stopped it (the recording is a valid prefix).
    Interrupted,
    /// It failed (the error says why).
    Failed,
}

/// `summary.json`. The lists and the policy read as empty (none) when absent:
/// run directories from before they were added still read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The layout's version ([`FORMAT_VERSION`] when written by this build).
    #[serde(default)]
    pub format: u32,
    /// Swarm name.
    pub name: String,
    /// Processes or in-process.
    pub mode: RunMode,
    /// N.
    pub n_agents: usize,
    /// State dimension.
    pub dim: usize,
    /// Steps asked for.
    pub steps_requested: u64,
    /// Steps completed.
    pub steps_completed: u64,
    /// D at the last recorded step (NaN, written null, when nothing was recorded).
    #[serde(deserialize_with = "num::f64")]
    pub final_disagreement: f64,
    /// Whether D fell below the relative floor.
    pub converged: bool,
    /// Seconds from start to end.
    pub wall_time_s: f64,
    /// Steps per second of the stepping loop.
    pub steps_per_s: f64,
    /// Seconds until all agents had joined (swarm mode).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub join_time_s: Option<f64>,
    /// The gain used.
    pub k: Vec<f64>,
    /// The scenario's attacks (what the attacker processes were given; the
    /// defender does not read this).
    #[serde(default)]
    pub attacks: Vec<Attack>,
    /// Every attack order the swarm's agents received, with the step they
    /// applied it at: the scenario's and any other attacker's (`attacks.jsonl`).
    #[serde(default)]
    pub applied_attacks: Vec<AppliedAttack>,
    /// The first consensus-loss alarm.
    pub detection_step: Option<u64>,
    /// Agents identified as grounded, with the step each was first seen deviating.
    #[serde(default)]
    pub identified: Vec<NodeStep>,
    /// Identified agents that followed the law again, with the step.
    #[serde(default)]
    pub rejoined: Vec<NodeStep>,
    /// The countermeasure policy.
    #[serde(default)]
    pub policy: Policy,
    /// Steps whose states decided a countermeasure (applied from the next step).
    #[serde(default)]
    pub countermeasure_steps: Vec<u64>,
    /// The countermeasure decisions with their numbers (nodes, K, δ̄, predicted
    /// radius): the `countermeasure` and `countermeasure-refused` events.
    #[serde(default)]
    pub countermeasures: Vec<Event>,
    /// Growth/decay of D after each event, predicted by `topology` and measured
    /// (see [`crate::rates`]).
    #[serde(default)]
    pub rates: Vec<Rate>,
    /// After a countermeasure: whether the run ends in consensus ([`Verdict::Consensus`]);
    /// absent while that is not known ([`Verdict::Undetermined`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recovered: Option<bool>,
    /// What the run's end says about consensus, from the theory and the data:
    /// the one verdict the terminal, `report.md` and `metrics` print.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verdict: Option<Verdict>,
    /// How it ended.
    pub outcome: Outcome,
    /// The error, when not completed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The run directory.
    pub run_dir: String,
}

impl Summary {
    /// The last countermeasure applied (not a refusal), if any.
    pub fn last_countermeasure(&self) -> Option<&Event> {
        self.countermeasures
            .iter()
            .rfind(|e| matches!(e, Event::Countermeasure { .. }))
    }
}

/// Who sent an attack order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum OrderSource {
    /// The scenario's `[[attack]]` number `index`, handed to an attacker process
    /// by the coordinator before step 0.
    Scenario {
        /// Index in the scenario's attack list.
        index: usize,
    },
    /// An attacker process someone else started.
    Attacker,
}

/// One line of `attacks.jsonl`: an attack order as the agents received it — the
/// ground truth beside what the defender concluded (which never sees it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AppliedAttack {
    /// The order's number on the swarm's attack port (0, 1, … in arrival order).
    pub sequence: u64,
    /// Who sent it.
    pub source: OrderSource,
    /// The sending process's id, as it gave it (none in the reference simulator).
    pub pid: Option<u32>,
    /// The order as written; its `at` is the step asked for.
    pub attack: Attack,
    /// The step from which every target applied it (`attack.at`, or the first
    /// step not yet issued when it arrived after that); none when refused.
    pub applied: Option<u64>,
    /// Why the coordinator refused to deliver it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refused: Option<String>,
    /// The host whose attack port it came through, when not the
    /// coordinator's (a swarm across several hosts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<String>,
}

/// What a run's end says about consensus: decided by the last regime's
/// predicted disagreement radius ρ (the theory) and by how far its deviation
/// had decayed by the end (the data).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "verdict", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Verdict {
    /// ρ < 1, the followers' limit is agreement (or the leaders move), and D
    /// fell a millionfold in the last regime (absolutely, or relative to ‖x‖ on
    /// a growing common trajectory) or to the round-off floor: the
    /// agents agree (a leader's followers reach its state when A fixes it, e.g.
    /// a state of 0; a leader that keeps its own dynamics is tracked).
    Consensus {
        /// ρ of the last regime.
        radius: f64,
        /// Under noise: the floor D settled at, as predicted and measured.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        floor: Option<NoiseFloor>,
    },
    /// ρ < 1 and the leaders stand still at a state A does not fix ((A − I)c ≠
    /// 0): the model's limit of the followers is a fixed point apart, D* above
    /// what the arithmetic can tell from zero at that scale, and the followers
    /// are within 10⁻³·D* of it. D settles at `disagreement`.
    Held {
        /// ρ of the last regime.
        radius: f64,
        /// The D they settled at.
        disagreement: f64,
        /// D when the alarm went up, for scale.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        at_alarm: Option<f64>,
        /// Under noise: the floor D settled at, as predicted and measured.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        floor: Option<NoiseFloor>,
    },
    /// Under noise, ρ < 1 and the regime had settled, but the mean of D² over
    /// the last window is not within [`FLOOR_BAND`] of what the model
    /// predicts for its grounded set: an agent that moves where the model
    /// holds it still, or an attack the detector did not find.
    OffFloor {
        /// ρ of the last regime.
        radius: f64,
        /// The floor, as predicted and measured.
        floor: NoiseFloor,
    },
    /// ρ ≥ 1 − 10⁻⁹ (the alarm's threshold: round-off in ρ itself): the last
    /// regime cannot reach consensus.
    Diverging {
        /// ρ of the last regime.
        radius: f64,
        /// Whether D grows: its envelope over the regime's last quarter (up to
        /// 200 steps) above that over its first (it may not yet, from a
        /// converged start).
        growing: bool,
    },
    /// ρ < 1, but the run ended before the last regime's deviation had decayed.
    Undetermined {
        /// ρ of the last regime.
        radius: f64,
        /// About how many more steps it needs.
        more_steps: u64,
    },
}

/// How far, as a factor either way, the measured mean of D² over a noisy
/// run's last window may be from the predicted E[D²] for the network to be
/// at its noise floor (the window's mean of a correlated D² spreads by tens of
/// per cent over a few hundred steps; a missed leader or attack moves it by
/// far more).
pub const FLOOR_BAND: f64 = 2.0;

/// Where a noisy network's disagreement settled: the stationary E[D²] its
/// model predicts (the discrete Lyapunov equation of the regime's grounded
/// set, over published states) and the mean of D² measured over a window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseFloor {
    /// E[D²] predicted (the still leaders' limit D*² included).
    pub predicted: f64,
    /// The mean of D² measured over the window.
    pub measured: f64,
    /// The window's first step.
    pub from: u64,
    /// Its steps.
    pub steps: u64,
}

impl NoiseFloor {
    /// "D² 3.1e-4 over the last 500 steps against 3.0e-4 predicted".
    pub fn text(&self) -> String {
        format!(
            "mean D² {:.3e} over steps {}–{} against E[D²] = {:.3e} predicted",
            self.measured,
            self.from,
            self.from + self.steps.saturating_sub(1),
            self.predicted
        )
    }

    /// Whether the measured mean is within [`FLOOR_BAND`] of the prediction.
    pub fn reached(&self) -> bool {
        let r = self.measured / self.predicted;
        r.is_finite() && (1.0 / FLOOR_BAND..=FLOOR_BAND).contains(&r)
    }
}

impl Verdict {
    /// One line for a person.
    pub fn text(&self) -> String {
        let at_floor = |f: &Option<NoiseFloor>| {
            f.as_ref().map_or_else(String::new, |f| {
                format!(", at the noise floor: {}", f.text())
            })
        };
        match self {
            Verdict::Consensus { radius, floor } => {
                format!("consensus (ρ = {radius:.5}{})", at_floor(floor))
            }
            Verdict::Held {
                radius,
                disagreement,
                at_alarm,
                floor,
            } => format!(
                "held apart at the leaders' fixed point, D → {disagreement:.3e}{} (ρ = {radius:.5}{}): no consensus",
                at_alarm.map_or_else(String::new, |a| format!(" against {a:.3e} at the alarm")),
                at_floor(floor)
            ),
            Verdict::OffFloor { radius, floor } => format!(
                "off the noise floor (ρ = {radius:.5}): {}, outside a factor {FLOOR_BAND} of it",
                floor.text()
            ),
            Verdict::Diverging { radius, growing } => format!(
                "diverging (ρ = {radius:.5} ≥ 1{})",
                if *growing {
                    ", D growing"
                } else {
                    ", D not growing yet"
                }
            ),
            Verdict::Undetermined { radius, more_steps } => format!(
                "undetermined: the last regime (ρ = {radius:.5}) needs about {more_steps} more steps"
            ),
        }
    }

    /// Its name, as `metrics` prints it.
    pub fn name(&self) -> &'static str {
        match self {
            Verdict::Consensus { .. } => "consensus",
            Verdict::Held { .. } => "held",
            Verdict::Diverging { .. } => "diverging",
            Verdict::Undetermined { .. } => "undetermined",
            Verdict::OffFloor { .. } => "off-floor",
        }
    }
}

/// An agent and a step (identified, rejoined).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct NodeStep {
    /// The agent.
    pub node: usize,
    /// The step.
    pub step: u64,
}

/// What a rate follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RateAfter {
    /// The run's first regime, from step 0: every agent in the law (a run
    /// without attacks has this rate only).
    Nominal,
    /// Agents were identified as out of the law: D follows the grounded loop.
    Grounded,
    /// A countermeasure: D follows the countered loop.
    Countermeasure,
    /// Every identified agent follows the law again: the leaderless loop.
    Rejoined,
    /// The agents out of the law all still listen, each adding a constant
    /// input (a disturbance): the leaderless loop, forced.
    Disturbed,
}

impl RateAfter {
    /// The word the files use.
    pub fn name(self) -> &'static str {
        match self {
            RateAfter::Nominal => "nominal",
            RateAfter::Grounded => "grounded",
            RateAfter::Countermeasure => "countermeasure",
            RateAfter::Rejoined => "rejoined",
            RateAfter::Disturbed => "disturbed",
        }
    }
}

/// A predicted rate, and (after the run) the measured one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rate {
    /// What happened.
    pub after: RateAfter,
    /// When.
    pub step: u64,
    /// The spectral radius the topology crate predicts for the disagreement.
    #[serde(deserialize_with = "num::f64")]
    pub predicted: f64,
    /// The rate identified from the regime's deviation over its fit window
    /// ([`crate::rates`]); None when it cannot be measured.
    #[serde(default, deserialize_with = "num::opt")]
    pub measured: Option<f64>,
    /// What it was identified from: `graph modes` (the followers' deviation,
    /// decoupled by the Laplacian's eigenvectors), `graph modes of the
    /// increments` (x(k) − x(k − 1), when every leader stood still or listening
    /// agents added constant inputs), or — where the deviation followed no
    /// linear map — the norm fitted: `disagreement` (D), `increments` or
    /// `deviation increments`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub series: Option<String>,
    /// The fit window, first and last step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<[u64; 2]>,
    /// When the run's deviation carried none of the predicted slowest mode
    /// (its eigenvector orthogonal to it, as a symmetry of the graph can make
    /// it): the radius predicted over the graph modes it did carry, which the
    /// measured rate is then to be compared with.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "num::opt"
    )]
    pub excited: Option<f64>,
    /// Why nothing was measured, or what to keep in mind about the number (a
    /// rate still changing over a window the round-off floor cut short).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

impl Rate {
    /// A predicted rate, not measured yet.
    pub fn predicted(after: RateAfter, step: u64, predicted: f64) -> Rate {
        Rate {
            after,
            step,
            predicted,
            measured: None,
            series: None,
            window: None,
            excited: None,
            note: None,
        }
    }
}

/// One thing the defender noticed: a line of `events.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "kebab-case")]
pub enum Event {
    /// Agents whose state at `step` is not what the consensus law gives.
    Identified {
        /// The step of the deviating states.
        step: u64,
        /// Newly identified agents.
        nodes: Vec<usize>,
        /// Their residuals ‖x_i(step) − law‖.
        #[serde(deserialize_with = "num::vec")]
        residuals: Vec<f64>,
    },
    /// An identified agent that follows the consensus law again at `step` (a
    /// disturbance that ended, an attack released): no longer a leader.
    Rejoined {
        /// The first step whose state is the law's again.
        step: u64,
        /// The agent.
        node: usize,
    },
    /// A countermeasure applied, with the numbers behind it.
    Countermeasure {
        /// The step whose states decided it (agents apply it from the next one).
        step: u64,
        /// The policy.
        policy: Policy,
        /// The grounded set it was designed for.
        nodes: Vec<usize>,
        /// ground-more: the nodes grounded by the defender, in the order chosen.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        added: Vec<usize>,
        /// ground-more: the strategy that chose them, when not greedy.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        strategy: Option<String>,
        /// ground-more: δ̄ after each addition.
        #[serde(
            default,
            skip_serializing_if = "Vec::is_empty",
            serialize_with = "ser_vec_inf",
            deserialize_with = "num::vec"
        )]
        delta_history: Vec<f64>,
        /// λ̄1 and λ̄max of L̄(S).
        interval: [f64; 2],
        /// δ̄ of L̄(S) ("inf" when r̄ = 1).
        #[serde(serialize_with = "ser_f64_inf", deserialize_with = "num::f64")]
        delta: f64,
        /// M(A).
        unstable_product: f64,
        /// K before.
        k_old: Vec<f64>,
        /// K after.
        k_new: Vec<f64>,
        /// The ζ of the MARI the new K was designed at (none: K kept, or a run
        /// directory from before it was recorded).
        #[serde(
            default,
            skip_serializing_if = "Option::is_none",
            deserialize_with = "num::opt"
        )]
        zeta: Option<f64>,
        /// The predicted spectral radius of the grounded loop under the new K.
        #[serde(deserialize_with = "num::f64")]
        predicted_radius: f64,
        /// The margins reached: δ̄ − M(A), and 1 − the predicted radius (none
        /// in run directories from before they were recorded).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        margins: Option<[f64; 2]>,
    },
    /// The policy could not act, and why (e.g. no gain exists: M(A) ≥ δ̄).
    CountermeasureRefused {
        /// The step.
        step: u64,
        /// The policy.
        policy: Policy,
        /// Why.
        reason: String,
    },
    /// Every identified agent follows the law again: the countermeasure is
    /// undone from the next step — the agents the defender grounded follow the
    /// law again, and the gain is the plan's once more.
    CountermeasureUndone {
        /// The step.
        step: u64,
        /// The agents the defender grounded, released.
        released: Vec<usize>,
        /// The gain restored (none: the gain was never changed).
        k_restored: Option<Vec<f64>>,
    },
    /// A regime began whose predicted disagreement radius is ≥ 1: consensus is
    /// lost (see the runtime's alarm).
    ConsensusLoss {
        /// The step.
        step: u64,
        /// D(step).
        #[serde(deserialize_with = "num::f64")]
        disagreement: f64,
        /// D(step)/D(step − W), as observed (null at step 0).
        #[serde(deserialize_with = "num::f64")]
        ratio: f64,
        /// W.
        window: usize,
        /// The predicted disagreement radius of the regime that began at this
        /// step (≥ 1: consensus lost); none in run directories from before the
        /// alarm was model-based.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        radius: Option<f64>,
        /// The regime's leaders: agents out of the law, and those the defender
        /// grounded.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        nodes: Vec<usize>,
    },
}

impl Event {
    /// The step the event is of.
    pub fn step(&self) -> u64 {
        match self {
            Event::Identified { step, .. }
            | Event::Rejoined { step, .. }
            | Event::Countermeasure { step, .. }
            | Event::CountermeasureRefused { step, .. }
            | Event::CountermeasureUndone { step, .. }
            | Event::ConsensusLoss { step, .. } => *step,
        }
    }
}

/// Where the gain came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GainSource {
    /// Written in the scenario.
    Given,
    /// Designed by `topology` (leaderless, eqs. 5, 6).
    Designed,
}

/// `plan.json`, and what `coordinator check --json` prints: the plan's facts.
/// (Fields in alphabetical order: the order these files have always had.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanFacts {
    /// State dimension.
    pub dim: usize,
    /// Where K came from.
    pub gain_source: GainSource,
    /// K as used.
    pub k: Vec<f64>,
    /// N.
    pub n_agents: usize,
    /// Swarm name.
    pub name: String,
    /// The countermeasure policy.
    pub policy: Policy,
    /// Steps to run.
    pub steps: u64,
    /// When (and for ground-more how many) the defender acts.
    pub trigger: Trigger,
    /// The ζ of the defender's designs, when the scenario fixes it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub defence_zeta: Option<f64>,
    /// ground-more's strategy, when not greedy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub defence_strategy: Option<String>,
    /// Under noise, the residual detector as set (none: the exact detector).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detector: Option<DetectorFacts>,
}

/// A noisy run's residual detector, as set from the scenario: what its
/// alarms mean.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectorFacts {
    /// `chi2` or `cusum`.
    pub kind: crate::scenario::DetectorKind,
    /// α per agent and step.
    pub false_alarm_rate: f64,
    /// m: the statistic's degrees of freedom (the rank of its covariance).
    pub degrees_of_freedom: usize,
    /// χ²(m)'s quantile at 1 − α for chi2; τ for cusum.
    pub threshold: f64,
    /// cusum's drift b.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cusum_bias: Option<f64>,
}
