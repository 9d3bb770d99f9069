//! The plan: a validated scenario turned into exactly what the swarm runs — the
//! graph's edge list, A, B, K, x(0), offsets — and each agent's share of it.

use law::{AgentStepper, Attack, AttackMode, Block, Law, Noise, State};
use law::{MAX_AGENTS, MAX_DIM};
use std::sync::Arc;

use crate::defence::residual::Residual;
use rundir::scenario::{DetectorKind, LoadedScenario, Policy, ScenarioError, Spread, Trigger};
use rundir::summary::{AppliedAttack, GainSource, OrderSource, PlanFacts};
use topology::generate::{self, RegularMethod};
use topology::select::Strategy;
use topology::{Dynamics, Graph, Method, synthesis};

/// What a transport can carry, which every plan it runs must fit. The plan is
/// the model and knows no wire: whoever builds a plan to run passes its
/// transport's limits (the shared-memory boards' are `host::LIMITS`).
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Neighbours a state message holds.
    pub max_degree: usize,
    /// Attacks a scenario may schedule (the attack board's slots).
    pub max_attacks: usize,
    /// Whether a swarm name can name the transport's services: why not, if not.
    pub check_name: fn(&str) -> Result<(), String>,
}

/// The network as the defender knows it: everything the swarm runs except the
/// scenario's attacks. The defender is handed this, never a [`Plan`], so "the
/// defender is not told of attacks" holds by type.
#[derive(Debug, Clone)]
pub struct Network {
    /// Swarm name.
    pub name: String,
    /// Steps to run.
    pub steps: u64,
    /// The graph (its edge list is recorded with every run).
    pub graph: Graph,
    /// The step law (A, B, K).
    pub law: Law,
    /// Where K came from.
    pub gain_source: GainSource,
    /// x_i(0).
    pub x0: Vec<State>,
    /// h_i.
    pub offsets: Vec<State>,
    /// The defender's countermeasure policy.
    pub policy: Policy,
    /// When (and for ground-more how many) the defender acts.
    pub trigger: Trigger,
    /// The ζ of the gains the defender designs (None: searched).
    pub defence_zeta: Option<f64>,
    /// How ground-more picks its nodes.
    pub defence_strategy: Strategy,
    /// The noise's covariances, as the defender knows them (never its seed).
    pub noise: Option<NoiseModel>,
    /// How the defender tells agents out of the law.
    pub detector: Detector,
    /// Under noise, the residual detector built from the noise's covariances
    /// and `detector` (its CUSUM threshold solved once, here).
    pub residual: Option<Arc<Residual>>,
}

/// Σ_w and Σ_v: what the defender knows of the noise (row-major blocks).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// Σ_w, the process noise's covariance.
    pub process: Block,
    /// Σ_v, the measurement noise's covariance.
    pub measurement: Block,
}

/// The defender's detector and its false-alarm rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detector {
    /// Exact, χ² or CUSUM.
    pub kind: DetectorKind,
    /// α per agent and step (noisy detectors).
    pub false_alarm_rate: f64,
    /// CUSUM's drift b, when the scenario sets it.
    pub cusum_bias: Option<f64>,
}

/// What the swarm runs: the network and the scenario's attacks. A plan reads as
/// its network (`plan.graph`, `plan.n()`): it *is* a network with attacks added.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Everything but the attacks.
    pub network: Network,
    /// The scenario's attacks, checked against the network, in scenario order.
    pub attacks: Vec<Attack>,
    /// The noise the agents draw, seed and all (none: the noise-free law).
    pub agent_noise: Option<Noise>,
}

impl std::ops::Deref for Plan {
    type Target = Network;
    fn deref(&self) -> &Network {
        &self.network
    }
}

fn finite(ls: &LoadedScenario, field: &str, v: &[f64]) -> Result<(), ScenarioError> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(ls.error(field, format!("entry {i} is {} (NaN or infinite)", v[i]))),
        None => Ok(()),
    }
}

fn rows(
    ls: &LoadedScenario,
    field: &str,
    m: &[Vec<f64>],
    n_rows: usize,
    n_cols: usize,
) -> Result<Vec<State>, ScenarioError> {
    if m.len() != n_rows {
        return Err(ls.error(field, format!("has {} rows, expected {n_rows}", m.len())));
    }
    let mut out = Vec::with_capacity(n_rows);
    for (i, r) in m.iter().enumerate() {
        if r.len() != n_cols {
            return Err(ls.error(
                field,
                format!("row {i} has {} entries, expected {n_cols}", r.len()),
            ));
        }
        finite(ls, &format!("{field}[{i}]"), r)?;
        let mut x = [0.0; MAX_DIM];
        x[..n_cols].copy_from_slice(r);
        out.push(x);
    }
    Ok(out)
}

fn build_graph(ls: &LoadedScenario, max_degree: usize) -> Result<Graph, ScenarioError> {
    let g = &ls.scenario.graph;
    let graph = match (&g.file, g.n, g.d) {
        (Some(file), None, None) => {
            if g.seed.is_some() {
                return Err(ls.error("graph.seed", "a seed makes no sense with graph.file"));
            }
            let path = ls.resolve(file);
            let text = rundir::input::read_bounded(&path, rundir::input::MAX_INPUT_FILE)
                .map_err(|e| ls.error("graph.file", format!("{}: {e}", path.display())))?;
            Graph::parse(&text).map_err(|e| ls.error("graph.file", e.to_string()))?
        }
        (None, Some(n), Some(d)) => {
            // The runtime's limits before any work: a huge n is refused at once.
            if !(2..=MAX_AGENTS).contains(&n) {
                return Err(ls.error(
                    "graph.n",
                    format!("{n} nodes; the runtime takes 2..={MAX_AGENTS}"),
                ));
            }
            if d > max_degree {
                return Err(ls.error(
                    "graph.d",
                    format!("degree {d}; messages hold at most {max_degree} neighbours"),
                ));
            }
            generate::random_regular(n, d, g.seed.unwrap_or(1), RegularMethod::Auto)
                .map_err(|e| ls.error("graph.d", e.to_string()))?
        }
        (Some(_), _, _) => return Err(ls.error("graph", "give either file or n and d, not both")),
        _ => return Err(ls.error("graph", "needs n and d (a random d-regular graph) or file")),
    };
    if graph.n() < 2 || graph.n() > MAX_AGENTS {
        return Err(ls.error(
            "graph",
            format!(
                "has {} nodes; the runtime takes 2..={MAX_AGENTS}",
                graph.n()
            ),
        ));
    }
    if graph.max_degree() > max_degree {
        return Err(ls.error(
            "graph",
            format!(
                "has degree {}; messages hold at most {max_degree} neighbours",
                graph.max_degree()
            ),
        ));
    }
    graph
        .check_connected()
        .map_err(|e| ls.error("graph", e.to_string()))?;
    Ok(graph)
}

/// A scenario's `[[attack]]` as an [`Attack`] (the mode parsed by its one type).
fn attack_of(spec: &rundir::scenario::AttackSpec) -> Result<Attack, String> {
    let nodes = match (&spec.node, &spec.nodes) {
        (Some(n), None) => vec![*n],
        (None, Some(v)) => v.clone(),
        _ => return Err("give node = N or nodes = [..]".into()),
    };
    let mode: AttackMode = toml::Value::Table(spec.mode.clone())
        .try_into()
        .map_err(|e: toml::de::Error| e.message().to_string())?;
    Ok(Attack {
        nodes,
        at: spec.at,
        mode,
    })
}

/// `[dynamics]` a and b checked: the state dimension, A's rows, and (A, B).
fn dynamics_of(ls: &LoadedScenario) -> Result<(usize, Vec<State>, Dynamics), ScenarioError> {
    let s = &ls.scenario;
    let dim = s.dynamics.a.len();
    if dim == 0 || dim > MAX_DIM {
        return Err(ls.error(
            "dynamics.a",
            format!("has {dim} rows; the state dimension must be 1..={MAX_DIM}"),
        ));
    }
    let a_rows = rows(ls, "dynamics.a", &s.dynamics.a, dim, dim)?;
    if s.dynamics.b.len() != dim {
        return Err(ls.error(
            "dynamics.b",
            format!(
                "has {} entries; B must be {dim}×1 for a {dim}×{dim} A",
                s.dynamics.b.len()
            ),
        ));
    }
    finite(ls, "dynamics.b", &s.dynamics.b)?;
    let a_mat = nalgebra::DMatrix::from_fn(dim, dim, |i, j| a_rows[i][j]);
    let b_mat = nalgebra::DMatrix::from_column_slice(dim, 1, &s.dynamics.b);
    let dynamics = Dynamics::new(a_mat, b_mat).map_err(|e| ls.error("dynamics", e.to_string()))?;
    Ok((dim, a_rows, dynamics))
}

/// `[defence] strategy` (with its budget and seed): how ground-more picks its
/// nodes; greedy when unset. Only ground-more picks nodes.
fn strategy_of(ls: &LoadedScenario, policy: Policy) -> Result<Strategy, ScenarioError> {
    let Some(d) = ls.scenario.defence.as_ref() else {
        return Ok(Strategy::Greedy);
    };
    for (key, set) in [
        ("defence.strategy", d.strategy.is_some()),
        ("defence.strategy_budget", d.strategy_budget.is_some()),
        ("defence.strategy_seed", d.strategy_seed.is_some()),
    ] {
        if set && policy != Policy::GroundMore {
            return Err(ls.error(
                key,
                format!(
                    "picks the nodes ground-more adds: needs policy ground-more, not {}",
                    policy.name()
                ),
            ));
        }
    }
    let name = d.strategy.as_deref().unwrap_or("greedy");
    let strategy = Strategy::from_name(name, d.strategy_budget, d.strategy_seed)
        .map_err(|e| ls.error("defence.strategy", e.to_string()))?;
    for (key, set, used) in [
        (
            "defence.strategy_budget",
            d.strategy_budget.is_some(),
            matches!(strategy, Strategy::Exact { .. }),
        ),
        (
            "defence.strategy_seed",
            d.strategy_seed.is_some(),
            matches!(strategy, Strategy::Random { .. }),
        ),
    ] {
        if set && !used {
            return Err(ls.error(key, format!("strategy {name} does not use it")));
        }
    }
    Ok(strategy)
}

/// K: the scenario's, checked, or designed by `topology` (for the leaderless
/// network, or one K for every single grounding under policy robust).
fn gain_of(
    ls: &LoadedScenario,
    graph: &Graph,
    dynamics: &Dynamics,
    policy: Policy,
    dim: usize,
) -> Result<(Vec<f64>, GainSource), ScenarioError> {
    let s = &ls.scenario;
    let gain = match &s.dynamics.k {
        Some(_) if policy == Policy::Robust => {
            return Err(ls.error(
                "dynamics.k",
                "policy \"robust\" designs the passive K itself: omit k",
            ));
        }
        Some(k) => {
            if k.len() != dim {
                return Err(ls.error(
                    "dynamics.k",
                    format!("has {} entries; K must be 1×{dim}", k.len()),
                ));
            }
            finite(ls, "dynamics.k", k)?;
            if s.dynamics.zeta.is_some() {
                return Err(ls.error("dynamics.zeta", "only applies when k is designed (omit k)"));
            }
            (k.clone(), GainSource::Given)
        }
        None => {
            if let Some(z) = s.dynamics.zeta {
                finite(ls, "dynamics.zeta", &[z])?;
            }
            let design = if policy == Policy::Robust {
                // The passive countermeasure: one K for the leaderless network
                // and every single grounding, or a refusal with the numbers.
                synthesis::robust(graph, dynamics, s.dynamics.zeta, Method::Auto)
                    .map_err(|e| ls.error("defence.policy", format!("robust: {e}")))?
            } else {
                synthesis::leaderless(graph, dynamics, s.dynamics.zeta, Method::Auto).map_err(
                    |e| {
                        ls.error(
                            "dynamics.k",
                            format!("omitted, and no gain can be designed: {e}"),
                        )
                    },
                )?
            };
            (design.k, GainSource::Designed)
        }
    };
    Ok(gain)
}

/// x_i(0): the scenario's states, or a seeded uniform draw around a centre.
fn initial_states(
    ls: &LoadedScenario,
    n_agents: usize,
    dim: usize,
) -> Result<Vec<State>, ScenarioError> {
    let s = &ls.scenario;
    let centre = match &s.initial.centre {
        None => vec![0.0; dim],
        Some(_) if s.initial.states.is_some() => {
            return Err(ls.error("initial.centre", "centres a random draw: not with states"));
        }
        Some(c) if c.len() != dim => {
            return Err(ls.error(
                "initial.centre",
                format!("has {} entries; the state has {dim}", c.len()),
            ));
        }
        Some(c) => {
            finite(ls, "initial.centre", c)?;
            c.clone()
        }
    };
    let x0 = match (&s.initial.states, s.initial.seed, s.initial.scale) {
        (Some(states), None, None) => rows(ls, "initial.states", states, n_agents, dim)?,
        (None, seed, scale) => {
            let scale = scale.unwrap_or(1.0);
            if !(scale.is_finite() && scale >= 0.0) {
                return Err(ls.error(
                    "initial.scale",
                    format!("{scale} is not a finite non-negative number"),
                ));
            }
            let mut rng = topology::rng::Rng::new(seed.unwrap_or(1));
            (0..n_agents)
                .map(|_| {
                    let mut x = [0.0; MAX_DIM];
                    for (v, c) in x.iter_mut().zip(&centre) {
                        *v = c + scale * (2.0 * rng.unit() - 1.0);
                    }
                    x
                })
                .collect()
        }
        (Some(_), _, _) => {
            return Err(ls.error("initial", "give either states or seed/scale, not both"));
        }
    };
    Ok(x0)
}

/// h_i: the formation's offsets (each difference an equilibrium of A), or none.
fn formation_offsets(
    ls: &LoadedScenario,
    n_agents: usize,
    dim: usize,
    a_rows: &[State],
) -> Result<Vec<State>, ScenarioError> {
    let s = &ls.scenario;
    let offsets = match &s.formation {
        Some(f) => rows(ls, "formation.offsets", &f.offsets, n_agents, dim)?,
        None => vec![[0.0; MAX_DIM]; n_agents],
    };
    // Consensus on x − h needs every difference of offsets to be an
    // equilibrium of A: (A − I)(h_i − h_j) = 0 (else x_i − h_i cannot stay
    // equal to x_j − h_j once reached).
    if s.formation.is_some() {
        let scale = a_rows.iter().flatten().fold(1.0f64, |m, v| m.max(v.abs()));
        for (i, h) in offsets.iter().enumerate().skip(1) {
            let diff: Vec<f64> = (0..dim).map(|c| h[c] - offsets[0][c]).collect();
            let size = diff.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let image: Vec<f64> = (0..dim)
                .map(|r| {
                    (0..dim)
                        .map(|c| (a_rows[r][c] - if r == c { 1.0 } else { 0.0 }) * diff[c])
                        .sum()
                })
                .collect();
            let off = image.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if off > 1e-12 * scale * size.max(1.0) {
                return Err(ls.error(
                    "formation.offsets",
                    format!(
                        "row {i}: (A − I)(h_{i} − h_0) = {image:?} ≠ 0, so consensus on x − h is impossible: \
                         every offset difference must be an equilibrium of A (e.g. a position offset for a double integrator)"
                    ),
                ));
            }
        }
    }
    Ok(offsets)
}

/// The largest covariance entry a scenario may give: Σ_r = Σ_w + Σ_v + A Σ_v Aᵀ
/// and its whitening must stay finite.
const SPREAD_MAX: f64 = 1e150;

/// The smallest α a detector may be set to.
pub const MIN_FALSE_ALARM_RATE: f64 = 1e-14;

/// A `[noise]` spread checked: its covariance Σ and a factor F (F Fᵀ = Σ) as
/// row-major blocks, or none when it is zero (no noise of that kind: the
/// noise-free arithmetic, bit for bit).
// Index loops: a symmetric matrix is read by (i, j) and (j, i).
#[allow(clippy::needless_range_loop)]
fn spread_of(
    ls: &LoadedScenario,
    field: &str,
    spread: Option<&Spread>,
    dim: usize,
) -> Result<Option<(Block, Block)>, ScenarioError> {
    let mut cov = [0.0; MAX_DIM * MAX_DIM];
    let mut factor = [0.0; MAX_DIM * MAX_DIM];
    match spread {
        None => return Ok(None),
        Some(Spread::Sigma(s)) => {
            if !(s.is_finite() && *s >= 0.0) {
                return Err(ls.error(
                    field,
                    format!("σ = {s}: a standard deviation is a finite number ≥ 0"),
                ));
            }
            if *s == 0.0 {
                return Ok(None);
            }
            // The defender works with σ²: it must be a normal double, neither
            // rounded to 0 nor to ∞ (the agents would draw noise the detector
            // thinks absent, or could not test).
            if !(s * s).is_normal() {
                return Err(ls.error(
                    field,
                    format!(
                        "σ = {s:e}: σ² = {:e} is not a normal number (σ must lie in about [1e-154, 1e154])",
                        s * s
                    ),
                ));
            }
            for c in 0..dim {
                cov[c * MAX_DIM + c] = s * s;
                factor[c * MAX_DIM + c] = *s;
            }
        }
        Some(Spread::Covariance(m)) => {
            let r = rows(ls, field, m, dim, dim)?;
            let scale = r.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
            for i in 0..dim {
                for j in 0..i {
                    if (r[i][j] - r[j][i]).abs() > 1e-12 * scale {
                        return Err(ls.error(
                            field,
                            format!(
                                "not symmetric: entry ({i}, {j}) is {}, ({j}, {i}) is {}",
                                r[i][j], r[j][i]
                            ),
                        ));
                    }
                }
            }
            if scale == 0.0 {
                return Ok(None);
            }
            if !(scale.is_normal() && scale < SPREAD_MAX) {
                return Err(ls.error(
                    field,
                    format!(
                        "its largest entry, {scale:e}, is outside [{:e}, {SPREAD_MAX:e}): the detector's arithmetic cannot hold it",
                        f64::MIN_POSITIVE
                    ),
                ));
            }
            // Σ = V Λ Vᵀ, F = V Λ^½: a factor of a semi-definite Σ too.
            let sym = nalgebra::DMatrix::from_fn(dim, dim, |i, j| 0.5 * (r[i][j] + r[j][i]));
            let eig = nalgebra::SymmetricEigen::new(sym);
            let least = eig.eigenvalues.min();
            if least < -1e-12 * scale {
                return Err(ls.error(
                    field,
                    format!("not positive semi-definite: it has the eigenvalue {least:.6e} < 0"),
                ));
            }
            for i in 0..dim {
                for j in 0..dim {
                    cov[i * MAX_DIM + j] = 0.5 * (r[i][j] + r[j][i]);
                    factor[i * MAX_DIM + j] =
                        eig.eigenvectors[(i, j)] * eig.eigenvalues[j].max(0.0).sqrt();
                }
            }
        }
    }
    Ok(Some((cov, factor)))
}

/// `[noise]` and `[detector]` checked: the agents' noise (seed and factors),
/// what the defender knows of it (the covariances), and its detector.
fn noise_of(
    ls: &LoadedScenario,
    dim: usize,
) -> Result<(Option<Noise>, Option<NoiseModel>, Detector), ScenarioError> {
    let s = &ls.scenario;
    let spec = s.noise.clone().unwrap_or_default();
    let process = spread_of(ls, "noise.process", spec.process.as_ref(), dim)?;
    let measurement = spread_of(ls, "noise.measurement", spec.measurement.as_ref(), dim)?;
    let noisy = process.is_some() || measurement.is_some();
    let det = s.detector.clone().unwrap_or_default();
    let kind = match det.kind {
        Some(DetectorKind::Exact) if noisy => {
            return Err(ls.error(
                "detector.kind",
                "\"exact\" recomputes every step bit for bit, and under noise every agent \
                 leaves the law at every step: use \"chi2\"",
            ));
        }
        Some(k @ (DetectorKind::Chi2 | DetectorKind::Cusum)) if !noisy => {
            return Err(ls.error(
                "detector.kind",
                format!(
                    "\"{}\" tests residuals against the noise, and this scenario has none \
                     (the exact detector is its detector)",
                    k.name()
                ),
            ));
        }
        Some(k) => k,
        None if noisy => DetectorKind::Chi2,
        None => DetectorKind::Exact,
    };
    let false_alarm_rate = match det.false_alarm_rate {
        Some(_) if kind == DetectorKind::Exact => {
            return Err(ls.error(
                "detector.false_alarm_rate",
                "the exact detector raises no false alarm: a rate applies to chi2 and cusum",
            ));
        }
        Some(a) if !(a > 0.0 && a < 0.5) => {
            return Err(ls.error(
                "detector.false_alarm_rate",
                format!("α = {a}: a false-alarm probability per agent and step in (0, 0.5)"),
            ));
        }
        // Below, 1 − α rounds to within a few units of the last place of 1 and
        // the χ² quantile means nothing.
        Some(a) if a < MIN_FALSE_ALARM_RATE => {
            return Err(ls.error(
                "detector.false_alarm_rate",
                format!(
                    "α = {a:e}: below {MIN_FALSE_ALARM_RATE:e}, 1 − α is 1 to double precision"
                ),
            ));
        }
        Some(a) => a,
        None => rundir::scenario::DEFAULT_FALSE_ALARM_RATE,
    };
    let cusum_bias = match det.cusum_bias {
        Some(_) if kind != DetectorKind::Cusum => {
            return Err(ls.error(
                "detector.cusum_bias",
                format!(
                    "a drift applies to cusum, and the detector is {}",
                    kind.name()
                ),
            ));
        }
        Some(b) if !b.is_finite() => {
            return Err(ls.error("detector.cusum_bias", format!("b = {b}: a finite number")));
        }
        b => b,
    };
    let detector = Detector {
        kind,
        false_alarm_rate,
        cusum_bias,
    };
    if !noisy {
        if spec.seed.is_some() && s.noise.is_some() {
            tracing::debug!("noise.seed given with no noise");
        }
        return Ok((None, None, detector));
    }
    let zero = [0.0; MAX_DIM * MAX_DIM];
    let noise = Noise {
        seed: spec.seed.unwrap_or(1),
        dim,
        process: process.map(|(_, f)| f),
        measurement: measurement.map(|(_, f)| f),
    };
    let model = NoiseModel {
        process: process.map_or(zero, |(c, _)| c),
        measurement: measurement.map_or(zero, |(c, _)| c),
    };
    Ok((Some(noise), Some(model), detector))
}

/// The step law's fixed-size matrices.
fn law_of(dim: usize, a_rows: &[State], b_col: &[f64], k: &[f64]) -> Law {
    let mut a = [0.0; MAX_DIM * MAX_DIM];
    for r in 0..dim {
        for c in 0..dim {
            a[r * MAX_DIM + c] = a_rows[r][c];
        }
    }
    let mut b = [0.0; MAX_DIM];
    b[..dim].copy_from_slice(b_col);
    let mut kk = [0.0; MAX_DIM];
    kk[..dim].copy_from_slice(k);
    Law { dim, a, b, k: kk }
}

/// The scenario's attacks, each resolved against the network (nodes, neighbours,
/// sizes), within the transport's limit.
fn attacks_of(
    ls: &LoadedScenario,
    network: &Network,
    limits: &Limits,
) -> Result<Vec<Attack>, ScenarioError> {
    let s = &ls.scenario;
    let mut attacks = Vec::with_capacity(s.attacks.len());
    if s.attacks.len() > limits.max_attacks {
        return Err(ls.error(
            "attack",
            format!(
                "{} attacks; at most {} per scenario",
                s.attacks.len(),
                limits.max_attacks
            ),
        ));
    }
    for (i, spec) in s.attacks.iter().enumerate() {
        let field = format!("attack[{i}]");
        let attack = attack_of(spec).map_err(|why| ls.error(&field, why))?;
        attack
            .resolve(network.n(), network.graph.max_degree(), &network.law)
            .map_err(|e| ls.error(&field, e.to_string()))?;
        attacks.push(attack);
    }
    Ok(attacks)
}

impl Plan {
    /// Validates a scenario, against the model and the `limits` of the transport
    /// that will run it, and builds its plan. Nothing is created or spawned here.
    pub fn build(ls: &LoadedScenario, limits: &Limits) -> Result<Plan, ScenarioError> {
        let s = &ls.scenario;
        (limits.check_name)(&s.name).map_err(|e| ls.error("name", e))?;
        if s.steps == 0 {
            return Err(ls.error("steps", "must be at least 1"));
        }
        let graph = build_graph(ls, limits.max_degree)?;
        let n_agents = graph.n();

        let (dim, a_rows, dynamics) = dynamics_of(ls)?;
        let policy = s.defence.as_ref().map(|d| d.policy).unwrap_or_default();
        let trigger = Trigger {
            at: s.defence.as_ref().and_then(|d| d.at),
            add: s.defence.as_ref().and_then(|d| d.add),
        };
        trigger
            .check(policy, s.steps, graph.n())
            .map_err(|(field, why)| ls.error(field, why))?;
        let defence_zeta = s.defence.as_ref().and_then(|d| d.zeta);
        if let Some(z) = defence_zeta {
            if !matches!(policy, Policy::Redesign | Policy::GroundMore) {
                return Err(ls.error(
                    "defence.zeta",
                    format!(
                        "policy {} designs no gain at run time{}",
                        policy.name(),
                        if policy == Policy::Robust {
                            " (the robust K's ζ is dynamics.zeta)"
                        } else {
                            ""
                        }
                    ),
                ));
            }
            if !(z.is_finite() && z > 0.0 && z <= 1.0) {
                return Err(ls.error(
                    "defence.zeta",
                    format!("{z} is not in (0, 1]: ζ lies in [(1−ρ)/(1+ρ), 1/M(A))"),
                ));
            }
        }
        let defence_strategy = strategy_of(ls, policy)?;
        let (k, gain_source) = gain_of(ls, &graph, &dynamics, policy, dim)?;
        let x0 = initial_states(ls, n_agents, dim)?;
        let offsets = formation_offsets(ls, n_agents, dim, &a_rows)?;
        if let Some(names) = s.plot.as_ref().and_then(|p| p.states.as_ref())
            && names.len() != dim
        {
            return Err(ls.error(
                "plot.states",
                format!("{} names for a state of dimension {dim}", names.len()),
            ));
        }

        let law = law_of(dim, &a_rows, &s.dynamics.b, &k);
        let (noise, noise_model, detector) = noise_of(ls, dim)?;
        let residual = match &noise_model {
            Some(m) => Some(Arc::new(
                Residual::new(&law, m, &detector).map_err(|e| ls.error(e.key, e.message))?,
            )),
            None => None,
        };
        let network = Network {
            name: s.name.clone(),
            steps: s.steps,
            graph,
            law,
            gain_source,
            x0,
            offsets,
            policy,
            trigger,
            defence_zeta,
            defence_strategy,
            noise: noise_model,
            detector,
            residual,
        };
        let attacks = attacks_of(ls, &network, limits)?;
        Ok(Plan {
            network,
            attacks,
            agent_noise: noise,
        })
    }

    /// Every agent's stepper, each holding the orders of the scenario's attacks
    /// that target it, in the order the attacker processes deliver them (scenario
    /// order): what the reference simulator runs.
    pub fn steppers(&self) -> Vec<AgentStepper> {
        let mut s: Vec<AgentStepper> = self
            .network
            .honest_steppers()
            .into_iter()
            .map(|st| st.with_noise(self.agent_noise))
            .collect();
        for attack in &self.attacks {
            // Checked when the plan was built.
            if let Ok(r) = attack.resolve(self.n(), self.graph.max_degree(), &self.law) {
                for &v in &r.nodes {
                    s[v].push(r.order);
                }
            }
        }
        s
    }
}

impl Plan {
    /// The scenario's attacks as `attacks.jsonl` records them when nothing else
    /// attacks the swarm: in order, each from the process the coordinator
    /// started for it, applied at the step it names.
    pub fn scenario_orders(&self) -> Vec<AppliedAttack> {
        self.attacks
            .iter()
            .enumerate()
            .filter_map(|(index, attack)| {
                let r = attack
                    .resolve(self.n(), self.graph.max_degree(), &self.law)
                    .ok()?;
                Some(AppliedAttack {
                    sequence: index as u64,
                    source: OrderSource::Scenario { index },
                    pid: None,
                    attack: r.order.written(r.nodes, self.dim()),
                    applied: Some(attack.at),
                    refused: None,
                    host: None,
                })
            })
            .collect()
    }
}

impl Network {
    /// Number of agents N.
    pub fn n(&self) -> usize {
        self.graph.n()
    }

    /// State dimension n.
    pub fn dim(&self) -> usize {
        self.law.dim
    }

    /// K as a vector of the state dimension.
    pub fn k(&self) -> Vec<f64> {
        self.law.k[..self.dim()].to_vec()
    }

    /// The plan's facts as recorded in `plan.json` and printed by `check --json`.
    pub fn facts(&self) -> PlanFacts {
        PlanFacts {
            name: self.name.clone(),
            n_agents: self.n(),
            dim: self.dim(),
            steps: self.steps,
            k: self.k(),
            gain_source: self.gain_source,
            policy: self.policy,
            trigger: self.trigger,
            defence_zeta: self.defence_zeta,
            defence_strategy: (self.defence_strategy != Strategy::Greedy)
                .then(|| self.defence_strategy.name().to_string()),
            detector: self
                .residual
                .as_ref()
                .map(|r| rundir::summary::DetectorFacts {
                    kind: self.detector.kind,
                    false_alarm_rate: self.detector.false_alarm_rate,
                    degrees_of_freedom: r.rank(),
                    threshold: r.cusum().map_or(r.threshold(), |(_, tau)| tau),
                    cusum_bias: r.cusum().map(|(b, _)| b),
                }),
        }
    }

    /// Every agent's stepper with no order: the law as honest agents follow it
    /// (what the defender recomputes to identify the ones that do not).
    pub fn honest_steppers(&self) -> Vec<AgentStepper> {
        (0..self.n())
            .map(|i| {
                let nb = self
                    .graph
                    .neighbors(i)
                    .iter()
                    .map(|&j| (j, self.offsets[j]));
                // A graph's adjacency is sorted and loop-free (topology::Graph).
                AgentStepper::new(i, self.law, self.offsets[i], nb)
                    .expect("a Graph's neighbours are ascending and exclude the node")
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rundir::scenario::{NETWORK_SCENARIO, parse};
    use std::path::Path;

    fn plan(text: &str) -> Result<Plan, ScenarioError> {
        Plan::build(
            &parse(Path::new("t.toml"), text.to_string()).unwrap(),
            &crate::host::LIMITS,
        )
    }

    #[test]
    fn default_plan() {
        let p = plan(NETWORK_SCENARIO).unwrap();
        assert_eq!(p.n(), 20);
        assert_eq!(p.gain_source, GainSource::Designed);
    }

    #[test]
    fn a_scripted_defence_is_planned() {
        let text = NETWORK_SCENARIO.replace(
            "scale = 5.0",
            "scale = 5.0\n[defence]\npolicy = \"ground-more\"\nat = 150\nadd = 2",
        );
        let p = plan(&text).unwrap();
        assert_eq!(p.trigger.at, Some(150));
        assert_eq!(p.trigger.add, Some(2));
    }

    #[test]
    fn bad_values_name_their_field() {
        let cases = [
            ("n = 20\nd = 6", "n = 21\nd = 5", "graph.d", "odd"),
            ("d = 6", "d = 20", "graph.d", "below n"),
            ("steps = 300", "steps = 0", "steps", "at least 1"),
            ("b = [0.0, 1.0]", "b = [0.0, 1.0, 2.0]", "dynamics.b", "2×1"),
            (
                "a = [[1.07, 1.0], [0.0, 1.0]]",
                "a = [[1.07, nan], [0.0, 1.0]]",
                "dynamics.a[0]",
                "NaN",
            ),
            (
                "a = [[1.07, 1.0], [0.0, 1.0]]",
                "a = [[1.07, 1.0], [0.0]]",
                "dynamics.a",
                "row 1",
            ),
            (
                "scale = 5.0",
                "scale = inf",
                "initial.scale",
                "not a finite",
            ),
            (
                "name = \"demo\"",
                "name = \"de mo\"",
                "name",
                "invalid swarm name",
            ),
            (
                "a = [[1.07, 1.0], [0.0, 1.0]]",
                "a = [[1.9, 1.0], [0.0, 1.0]]",
                "dynamics.k",
                "no gain",
            ),
            (
                "scale = 5.0",
                "scale = 5.0\ncentre = [1.0]",
                "initial.centre",
                "has 1 entries",
            ),
            (
                "scale = 5.0",
                "scale = 5.0\n[defence]\npolicy = \"none\"\nat = 10",
                "defence.at",
                "never acts",
            ),
            (
                "scale = 5.0",
                "scale = 5.0\n[defence]\npolicy = \"ground-more\"\nat = 300",
                "defence.at",
                "past the run's last step 299",
            ),
            (
                "scale = 5.0",
                "scale = 5.0\n[defence]\npolicy = \"redesign\"\nadd = 1",
                "defence.add",
                "needs policy ground-more",
            ),
            (
                "scale = 5.0",
                "scale = 5.0\n[defence]\npolicy = \"ground-more\"\nadd = 19",
                "defence.add",
                "between 1 and 18",
            ),
        ];
        let attack = |spec: &str| ("scale = 5.0", format!("scale = 5.0\n[[attack]]\n{spec}"));
        let attacks = [
            (
                attack("node = 3\nat = 5\nmode = \"melt\""),
                "attack[0]",
                "unknown variant `melt`",
            ),
            (
                attack("node = 3\nat = 5"),
                "attack[0]",
                "missing field `mode`",
            ),
            (
                attack("node = 3\nat = 5\nmode = \"hijack\"\nk1 = [0.1, 0.2]"),
                "attack[0]",
                "missing field `c1`",
            ),
            (
                attack("node = 3\nat = 5\nmode = \"freeze\"\nk1 = [0.1, 0.2]"),
                "attack[0]",
                "unknown field `k1`",
            ),
            (
                attack("node = 3\nat = 5\nmode = \"release\"\nuntill = 9"),
                "attack[0]",
                "unknown field `untill`",
            ),
            (
                attack("node = 20\nat = 5\nmode = \"freeze\""),
                "attack[0]",
                "node 20 does not exist",
            ),
            (
                attack("nodes = [1]\nnode = 2\nat = 5\nmode = \"freeze\""),
                "attack[0]",
                "give node = N or nodes",
            ),
            (
                attack("node = 1\nat = 5\nmode = \"freeze\"\nvalue = [1.0]"),
                "attack[0]",
                "has 1 entries",
            ),
        ];
        let huge = [
            (
                ("n = 20\nd = 6", "n = 100000000\nd = 6".to_string()),
                "graph.n",
                "2..=1024",
            ),
            (
                ("n = 20\nd = 6", "n = 64\nd = 40".to_string()),
                "graph.d",
                "at most 32",
            ),
            (
                (
                    "n = 20\nd = 6\nseed = 1051",
                    "file = \"/dev/zero\"".to_string(),
                ),
                "graph.file",
                "not a regular file",
            ),
        ];
        for ((from, to), field, why) in attacks.into_iter().chain(huge) {
            let e = plan(&NETWORK_SCENARIO.replace(from, &to)).unwrap_err();
            assert_eq!(e.field, field, "{to}: {e}");
            assert!(e.why.contains(why), "{to}: {e}");
        }
        for (from, to, field, why) in cases {
            let e = plan(&NETWORK_SCENARIO.replace(from, to)).unwrap_err();
            assert_eq!(e.field, field, "{to}: {e}");
            assert!(e.why.contains(why), "{to}: {e}");
        }
    }
}
