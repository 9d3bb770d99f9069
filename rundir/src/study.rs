//! What `coordinator detect` writes (`--json`): the noisy detector measured on
//! its own over many noise seeds — its false-alarm rate against α, each
//! attack's size and detection delay, and for a network with no attack, its
//! stationary disagreement against the noise floor predicted — and what
//! `coordinator plot --noise` reads back.

use serde::{Deserialize, Serialize};

/// One attacked agent in one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// The noise seed of the run.
    pub seed: u64,
    /// The agent.
    pub node: usize,
    /// The attack's mode (`freeze`, `cut-input`, …).
    pub mode: String,
    /// The attack's first step.
    pub at: u64,
    /// The attack's size: the mean shift it puts in the attacked agent's
    /// residual at its first attacked step, in units of the residual's σ
    /// (√(rᵀ Σ_r⁺ r)); with no defender acting the run is affine in the
    /// noise, so the mean is the shift of the run's noise-free twin.
    pub size_sigmas: f64,
    /// Its first alarm from its first attacked state (step at + 1) on.
    pub alarm: Option<u64>,
    /// alarm − at: 1 is found at its first attacked state.
    pub delay: Option<u64>,
    /// Whether it was the first agent to alarm from the attack on (no honest
    /// agent raised an alarm between the attack and its own): the defender
    /// names it, and only it.
    pub named_first: bool,
}

/// The mean of D² a network without attack settled at, against the model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FloorPoint {
    /// E[D²] predicted (the discrete Lyapunov equation, over published states).
    pub predicted: f64,
    /// The mean of D² measured over every run's steps from `from` on.
    pub measured: f64,
    /// The first step measured.
    pub from: u64,
    /// Samples of D² in the mean (runs × steps).
    pub samples: u64,
}

/// One `coordinator detect` study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Study {
    /// The scenario's name.
    pub name: String,
    /// `chi2` or `cusum`.
    pub detector: String,
    /// α per agent and step, as set.
    pub false_alarm_rate: f64,
    /// The runs (noise seeds seed, seed + 1, …).
    pub runs: u64,
    /// Steps per run.
    pub steps: u64,
    /// Agent-steps tested while not attacked.
    pub clean_agent_steps: u64,
    /// Alarms among them.
    pub false_alarms: u64,
    /// false_alarms / clean_agent_steps.
    pub measured_rate: f64,
    /// Where 95 % of measured rates fall when the true rate is α (±1.96
    /// √(α/n) over as many agent-steps).
    pub rate_interval: [f64; 2],
    /// Every attacked agent of every run.
    pub detections: Vec<Detection>,
    /// With no attack: D² against the noise floor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor: Option<FloorPoint>,
}
