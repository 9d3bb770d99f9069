//! The residual detectors of a noisy network (`[detector] kind = "chi2"` or
//! `"cusum"`). The defender reads only what the agents publish, y_i = x_i +
//! v_i, and knows A, B, K, the graph and the noise's covariances — never its
//! seed. The law's input u_i(k) is a function of published values alone, so
//! the coordinator computes it as the agent did, and the residual
//!
//!   r_i(k) = y_i(k+1) − A y_i(k) − B u_i(k) = w_i(k) + v_i(k+1) − A v_i(k)
//!
//! of an honest agent depends on no other agent and on no graph: Gaussian,
//! zero-mean, of covariance Σ_r = Σ_w + Σ_v + A Σ_v Aᵀ, independent across
//! agents, and correlated in time at lag one only (Cov(r(k+1), r(k)) = −A Σ_v).
//!
//! * χ² tests z = rᵀ Σ_r⁺ r against the χ²(m) quantile at 1 − α, m = rank Σ_r:
//!   the rate per agent and step of the marginal test is α exactly, whatever
//!   the lag-one correlation (which only makes its alarms come in pairs).
//! * CUSUM accumulates S(k) = max(0, S(k−1) + z_e(k) − b) and alarms above τ,
//!   resetting S to 0. It runs on the residual's innovations e(k) = r(k) −
//!   Θ_k e(k−1), the Kalman filter of the MA(1) process r (its state is the
//!   last v): white, of covariance Σ_e(k), so that z_e = eᵀ Σ_e⁺ e is an
//!   i.i.d. χ²(m) sequence and τ for α is computed, at plan time, from the
//!   Markov chain of S on a grid (Brook and Evans): the mean run between
//!   alarms (restarted from 0) is 1/α.
//!
//! A residual off the range of its covariance (a direction no noise reaches)
//! is an attack with certainty.
//!
//! The residual is computed in floating point from states that may be large
//! (an unstable A's common mode grows): each statistic is a lower bound over
//! every residual within the round-off of the computation ([`slack`]) of the
//! one computed, so the arithmetic can never raise an alarm — at states where
//! that bound nears σ, a detector loses power, never its false-alarm rate.

use crate::plan::{Detector, NoiseModel};
use law::{Law, MAX_DIM, State};
use nalgebra::DMatrix;
use rundir::scenario::{DEFAULT_CUSUM_BIAS_SIGMAS, DetectorKind};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// Eigenvalues of a covariance below this fraction of its largest are taken
/// as zero: the directions off its range.
const RANK_CUTOFF: f64 = 1e-12;
/// A residual off the range of its covariance by more than this many standard
/// deviations of the largest eigenvalue taken as zero (√(RANK_CUTOFF · λ_max),
/// what a dropped direction's noise can be) is not noise: at 8σ, a chance of
/// about 10⁻¹⁵ a step.
const OFF_RANGE_SIGMAS: f64 = 8.0;
/// The innovations filter's gains are computed until Σ_e moves by less than
/// this, relative to its size, in a step: from there on they are constant.
const FILTER_SETTLED: f64 = 1e-14;
/// The most stages of the filter's gains kept (it settles geometrically,
/// within tens of steps on any model seen).
const FILTER_STAGES_MAX: usize = 10_000;
/// Cells of the grid on which the CUSUM's Markov chain is solved.
const CUSUM_GRID: usize = 300;

/// How many decisive steps an identified agent's statistic must stay under
/// the threshold, with no alarm between, to be taken back into the law (the
/// noisy rejoin: the exact detector rejoins on one decisive step; under noise
/// one quiet step is what a leader shows too, at a rate of 1 − α). A step is
/// decisive when the law's move is told apart, as an attack would be, from
/// staying put and from moving by A alone (`Residual::distinct`): a frozen
/// agent the network has settled on, or a hijacker at its set point, cannot
/// be told from the law, and stays identified.
pub const REJOIN_WINDOW: usize = 50;

/// Why no detector can be built for a network, with the scenario key at fault.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct ResidualError {
    /// The scenario key whose value makes the detector impossible.
    pub key: &'static str,
    /// What is wrong.
    pub message: String,
}

fn fault(key: &'static str, message: impl Into<String>) -> ResidualError {
    ResidualError {
        key,
        message: message.into(),
    }
}

/// The bound, in the 2-norm, on the round-off in a residual y − expected
/// (`expected` = A y_prev + B u as computed, `err` the bound on its round-off
/// per component, [`law::Law::advance_error`]): twice `err` (the agent's
/// evaluation and this one's) and one unit of rounding at each of y, expected
/// and their difference — which covers the agent's roundings of x + w and
/// x + v wherever they matter (states far above σ, where |x| ≈ |y|; where
/// the noise is the state's size they are ε σ, 10⁻¹⁶ of the statistic's scale).
pub fn slack(dim: usize, y: &State, expected: &State, err: &State) -> f64 {
    (0..dim)
        .map(|c| {
            let d = y[c] - expected[c];
            let s = 2.0 * err[c] + f64::EPSILON * (y[c].abs() + expected[c].abs() + d.abs());
            s * s
        })
        .sum::<f64>()
        .sqrt()
}

/// The test of a zero-mean Gaussian vector of a known covariance: its
/// whitening over the covariance's range, and the projector off it.
#[derive(Debug, Clone)]
struct Whitener {
    dim: usize,
    /// W = Λ^{-1/2} Uᵀ over the range (rank×dim): z = ‖W r‖².
    whiten: Vec<f64>,
    /// ‖W‖₂ = λ_min^{-1/2} over the range: how far z's root moves per unit of r.
    gain: f64,
    /// I − U Uᵀ (dim×dim), when the covariance is singular.
    off_range: Option<Vec<f64>>,
    /// How far off the range a vector may be and still be noise.
    off_tolerance: f64,
    /// The covariance's rank: z's degrees of freedom.
    rank: usize,
}

impl Whitener {
    fn new(dim: usize, cov: &DMatrix<f64>, what: &str) -> Result<Whitener, ResidualError> {
        let cov = (cov + cov.transpose()) * 0.5;
        let eig = nalgebra::SymmetricEigen::new(cov);
        let top = eig.eigenvalues.max();
        if !(top > 0.0 && top.is_finite()) {
            return Err(fault(
                "noise",
                format!("{what} has no positive eigenvalue ({top})"),
            ));
        }
        let on: Vec<usize> = (0..dim)
            .filter(|&j| eig.eigenvalues[j] > RANK_CUTOFF * top)
            .collect();
        let rank = on.len();
        let mut whiten = vec![0.0; rank * dim];
        let mut least = top;
        for (row, &j) in on.iter().enumerate() {
            least = least.min(eig.eigenvalues[j]);
            let s = eig.eigenvalues[j].sqrt();
            for c in 0..dim {
                whiten[row * dim + c] = eig.eigenvectors[(c, j)] / s;
            }
        }
        let off_range = (rank < dim).then(|| {
            let mut p = vec![0.0; dim * dim];
            for r in 0..dim {
                for c in 0..dim {
                    let inside: f64 = on
                        .iter()
                        .map(|&j| eig.eigenvectors[(r, j)] * eig.eigenvectors[(c, j)])
                        .sum();
                    p[r * dim + c] = f64::from(u8::from(r == c)) - inside;
                }
            }
            p
        });
        Ok(Whitener {
            dim,
            whiten,
            gain: least.sqrt().recip(),
            off_range,
            off_tolerance: OFF_RANGE_SIGMAS * (RANK_CUTOFF * top).sqrt(),
            rank,
        })
    }

    /// The pseudo-inverse Wᵀ W of the covariance.
    fn pseudo_inverse(&self) -> DMatrix<f64> {
        let w = DMatrix::from_row_slice(self.rank, self.dim, &self.whiten);
        w.transpose() * w
    }

    /// The least ‖W r'‖² over every r' within `slack` (2-norm) of `r`:
    /// (‖W r‖ − ‖W‖₂ slack)⁺², or ∞ when every such r' is off the range by
    /// more than noise can be.
    fn statistic(&self, r: &State, slack: f64) -> f64 {
        let dim = self.dim;
        if let Some(p) = &self.off_range {
            let off: f64 = (0..dim)
                .map(|i| (0..dim).map(|j| p[i * dim + j] * r[j]).sum::<f64>().powi(2))
                .sum::<f64>()
                .sqrt();
            // ‖P‖₂ = 1: r' is off the range by at least off − slack.
            if off - slack > self.off_tolerance {
                return f64::INFINITY;
            }
        }
        let norm = (0..self.rank)
            .map(|i| {
                (0..dim)
                    .map(|c| self.whiten[i * dim + c] * r[c])
                    .sum::<f64>()
                    .powi(2)
            })
            .sum::<f64>()
            .sqrt();
        (norm - self.gain * slack).max(0.0).powi(2)
    }
}

/// The χ²(m) quantile at 1 − α.
fn chi2_quantile(m: usize, alpha: f64) -> Result<f64, ResidualError> {
    let chi2 = ChiSquared::new(m as f64).map_err(|e| fault("noise", e.to_string()))?;
    let q = chi2.inverse_cdf(1.0 - alpha);
    if !q.is_finite() {
        return Err(fault(
            "detector.false_alarm_rate",
            format!("the χ²({m}) quantile at 1 − {alpha:e} is {q}"),
        ));
    }
    Ok(q)
}

/// One step of the innovations filter: e(k) = r(k) − Θ e(k−1), and the test
/// of e(k) against Σ_e(k).
#[derive(Debug, Clone)]
struct Stage {
    /// Θ_k (dim×dim, row-major).
    theta: Vec<f64>,
    /// ‖Θ_k‖₂: how far the round-off in e(k−1) carries into e(k).
    theta_norm: f64,
    /// The test against Σ_e(k).
    white: Whitener,
}

/// CUSUM on the innovations of an agent's residual.
#[derive(Debug, Clone)]
struct Cusum {
    /// The filter's stages, the last repeated for ever.
    stages: Vec<Stage>,
    /// b.
    bias: f64,
    /// τ.
    threshold: f64,
}

/// One agent's CUSUM as it runs: its last innovation and the state of S.
#[derive(Debug, Clone, Copy, Default)]
pub struct Chain {
    /// Steps since the chain began (the filter's stage).
    age: usize,
    /// e(k−1).
    last: State,
    /// The bound on the round-off in `last` (2-norm).
    last_slack: f64,
    /// S(k−1).
    sum: f64,
}

impl Chain {
    /// S after the last step.
    pub fn sum(&self) -> f64 {
        self.sum
    }
}

/// The detector's model of an honest agent's residual, and its test.
#[derive(Debug, Clone)]
pub struct Residual {
    dim: usize,
    /// Σ_r, row-major dim×dim.
    covariance: Vec<f64>,
    /// χ² on r.
    chi2: Whitener,
    /// χ²_{m, 1−α}: chi2's alarm, and what tells two states apart for both.
    threshold: f64,
    /// CUSUM, when it is the detector.
    cusum: Option<Cusum>,
    /// The test of an agent the defender grounds, which publishes the relay
    /// through its sensor: y − relay = v, of covariance Σ_v, by χ² at α (none
    /// without measurement noise: then y is the relay, bit for bit).
    relay: Option<(Whitener, f64)>,
}

impl Residual {
    /// The detector of agents following `law` under `noise`, set to `det`'s α
    /// (and for CUSUM its bias).
    pub fn new(law: &Law, noise: &NoiseModel, det: &Detector) -> Result<Residual, ResidualError> {
        let dim = law.dim;
        let block =
            |b: &[f64; MAX_DIM * MAX_DIM]| DMatrix::from_fn(dim, dim, |i, j| b[i * MAX_DIM + j]);
        let a = block(&law.a);
        let (sw, sv) = (block(&noise.process), block(&noise.measurement));
        let sr = &sw + &sv + &a * &sv * a.transpose();
        let sr = (&sr + sr.transpose()) * 0.5;
        let alpha = det.false_alarm_rate;
        let chi2 = Whitener::new(dim, &sr, "the residual's covariance Σ_r")?;
        let threshold = chi2_quantile(chi2.rank, alpha)?;
        let relay = if sv.iter().any(|&v| v != 0.0) {
            let w = Whitener::new(dim, &sv, "Σ_v")?;
            let q = chi2_quantile(w.rank, alpha)?;
            Some((w, q))
        } else {
            None
        };
        let cusum = match det.kind {
            DetectorKind::Cusum => Some(Cusum::new(&a, &sw, &sv, alpha, det.cusum_bias)?),
            _ => None,
        };
        Ok(Residual {
            dim,
            covariance: sr.transpose().iter().copied().collect(),
            chi2,
            threshold,
            cusum,
            relay,
        })
    }

    /// Σ_r, row-major.
    pub fn covariance(&self) -> &[f64] {
        &self.covariance
    }

    /// m = rank Σ_r.
    pub fn rank(&self) -> usize {
        self.chi2.rank
    }

    /// χ²_{m, 1−α}: chi2's threshold.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    /// CUSUM's (b, τ), when it is the detector.
    pub fn cusum(&self) -> Option<(f64, f64)> {
        self.cusum.as_ref().map(|c| (c.bias, c.threshold))
    }

    /// z = rᵀ Σ_r⁺ r for the residual `y` − `expected` (`expected` = A y_prev +
    /// B u as computed, `err` the bound on its round-off per component): the
    /// least over every residual within the computation's round-off
    /// ([`slack`]); infinite off the range of Σ_r.
    pub fn statistic(&self, y: &State, expected: &State, err: &State) -> f64 {
        self.chi2.statistic(
            &difference(self.dim, y, expected),
            slack(self.dim, y, expected, err),
        )
    }

    /// The detector's verdict on one step of an agent that is not grounded by
    /// the defender, its `chain` carried from the agent's last step: whether
    /// it raises an alarm (and for CUSUM, S moves on, back to 0 on an alarm).
    pub fn test(&self, chain: &mut Chain, y: &State, expected: &State, err: &State) -> bool {
        let Some(cu) = &self.cusum else {
            return self.statistic(y, expected, err) > self.threshold;
        };
        let dim = self.dim;
        let st = &cu.stages[chain.age.min(cu.stages.len() - 1)];
        let r = difference(dim, y, expected);
        let mut e = [0.0; MAX_DIM];
        let (mut r_norm, mut last_norm) = (0.0f64, 0.0f64);
        for c in 0..dim {
            let pred: f64 = (0..dim)
                .map(|j| st.theta[c * dim + j] * chain.last[j])
                .sum();
            e[c] = r[c] - pred;
            r_norm += r[c] * r[c];
            last_norm += chain.last[c] * chain.last[c];
        }
        // The round-off in r, that in e(k−1) carried by Θ, and the
        // recursion's own (dim + 1 roundings per component).
        let slack_e = slack(dim, y, expected, err)
            + st.theta_norm * chain.last_slack
            + (dim + 1) as f64 * f64::EPSILON * (r_norm.sqrt() + st.theta_norm * last_norm.sqrt());
        let z = st.white.statistic(&e, slack_e);
        chain.age += 1;
        chain.last = e;
        chain.last_slack = slack_e;
        chain.sum = (chain.sum + z - cu.bias).max(0.0);
        if chain.sum > cu.threshold {
            chain.sum = 0.0;
            true
        } else {
            false
        }
    }

    /// Whether an agent the defender grounds, publishing `y` where the relay
    /// put it at `relay`, left it: through its sensor (y − relay = v) by χ² at
    /// α, or, without measurement noise, by any bit.
    pub fn left_relay(&self, y: &State, relay: &State) -> bool {
        match &self.relay {
            Some((w, q)) => {
                // fl(relay + v): one rounding at the relay's scale.
                let err = relay.map(|v| v.abs() * f64::EPSILON);
                w.statistic(
                    &difference(self.dim, y, relay),
                    slack(self.dim, y, relay, &err),
                ) > *q
            }
            None => y != relay,
        }
    }

    /// Whether `a` and `b`, as the next state of one agent, are told apart by
    /// the detector: their difference as a residual raises a χ² alarm.
    pub fn distinct(&self, a: &State, b: &State) -> bool {
        self.chi2.statistic(&difference(self.dim, a, b), 0.0) > self.threshold
    }
}

/// y − x over the first `dim` components.
fn difference(dim: usize, y: &State, x: &State) -> State {
    let mut r = [0.0; MAX_DIM];
    for c in 0..dim {
        r[c] = y[c] - x[c];
    }
    r
}

impl Cusum {
    /// The innovations filter of r(k) = w(k) + v(k+1) − A v(k) and the CUSUM
    /// on it set to α. Its state is v(k): with P(k) the error covariance of
    /// its estimate from r(0..k−1) (P(0) = Σ_v),
    ///
    ///   Σ_e(k) = Σ_w + Σ_v + A P(k) Aᵀ,  Θ_{k+1} = −A Σ_v Σ_e(k)⁺,
    ///   P(k+1) = Σ_v − Σ_v Σ_e(k)⁺ Σ_v,
    ///
    /// and e(k) = r(k) − Θ_k e(k−1) (Θ_0 = 0) is white of covariance Σ_e(k).
    fn new(
        a: &DMatrix<f64>,
        sw: &DMatrix<f64>,
        sv: &DMatrix<f64>,
        alpha: f64,
        bias: Option<f64>,
    ) -> Result<Cusum, ResidualError> {
        let dim = a.nrows();
        let mut stages: Vec<Stage> = Vec::new();
        let mut p = sv.clone();
        let mut theta = DMatrix::<f64>::zeros(dim, dim);
        let mut last_se: Option<DMatrix<f64>> = None;
        loop {
            let se = sw + sv + a * &p * a.transpose();
            let se = (&se + se.transpose()) * 0.5;
            let settled = last_se
                .as_ref()
                .is_some_and(|l| (&se - l).norm() <= FILTER_SETTLED * se.norm());
            let white = Whitener::new(dim, &se, "the innovations' covariance Σ_e")?;
            let inv = white.pseudo_inverse();
            let theta_norm = theta.clone().svd(false, false).singular_values.max();
            stages.push(Stage {
                theta: theta.transpose().iter().copied().collect(),
                theta_norm,
                white,
            });
            if settled || stages.len() == FILTER_STAGES_MAX {
                break;
            }
            theta = -(a * sv * &inv);
            p = sv - sv * &inv * sv;
            last_se = Some(se);
        }
        let worst = stages.iter().map(|s| s.theta_norm).fold(0.0f64, f64::max);
        if worst.is_nan() || worst >= 1.0 {
            return Err(fault(
                "detector.kind",
                format!(
                    "cusum: the innovations filter's gain has ‖Θ‖₂ = {worst:.4} ≥ 1 on this \
                     model, so the bound on its round-off cannot be carried from step to step: \
                     use \"chi2\""
                ),
            ));
        }
        let m = stages.last().map_or(0, |s| s.white.rank);
        let mf = m as f64;
        let bias = bias.unwrap_or(mf + DEFAULT_CUSUM_BIAS_SIGMAS * (2.0 * mf).sqrt());
        if !(bias > mf && bias.is_finite()) {
            return Err(fault(
                "detector.cusum_bias",
                format!(
                    "b = {bias}: it must exceed m = {m}, the whitened statistic's mean under no \
                     attack, or S drifts up without one"
                ),
            ));
        }
        let threshold = cusum_threshold(m, bias, alpha)?;
        Ok(Cusum {
            stages,
            bias,
            threshold,
        })
    }
}

/// The mean number of steps from S = 0 to an alarm of the CUSUM with i.i.d.
/// χ²(m) increments, drift `bias` and threshold `tau`: the Markov chain of S
/// on an atom at 0 and [`CUSUM_GRID`] cells of [0, τ], each cell at its
/// midpoint (Brook and Evans, Biometrika 1972); L = (I − Q)⁻¹ 1 from the atom.
pub fn cusum_run_length(m: usize, bias: f64, tau: f64) -> Result<f64, ResidualError> {
    let chi2 = ChiSquared::new(m as f64).map_err(|e| fault("noise", e.to_string()))?;
    if tau <= 0.0 {
        return Ok(1.0 / chi2.sf(bias));
    }
    let g = CUSUM_GRID;
    let h = tau / g as f64;
    // F(b + t·h/2) for t in −2g..=2g, the only arguments the chain needs.
    let f: Vec<f64> = (0..=4 * g)
        .map(|t| chi2.cdf(bias + (t as f64 - 2.0 * g as f64) * h / 2.0))
        .collect();
    let at = |t: isize| f[(t + 2 * g as isize) as usize];
    let mut q = DMatrix::<f64>::zeros(g + 1, g + 1);
    q[(0, 0)] = at(0);
    for j in 1..=g {
        let j = j as isize;
        q[(0, j as usize)] = at(2 * j) - at(2 * (j - 1));
    }
    for i in 1..=g {
        let ii = i as isize;
        q[(i, 0)] = at(-(2 * ii - 1));
        for j in 1..=g {
            let d = j as isize - ii;
            q[(i, j)] = at(2 * d + 1) - at(2 * d - 1);
        }
    }
    let system = DMatrix::<f64>::identity(g + 1, g + 1) - q;
    let ones = nalgebra::DVector::<f64>::from_element(g + 1, 1.0);
    let l = system
        .lu()
        .solve(&ones)
        .ok_or_else(|| fault("detector", "cusum: the run-length chain is singular"))?;
    Ok(l[0])
}

/// τ at which the CUSUM's mean run between alarms is 1/α (bisection: the run
/// length grows with τ).
fn cusum_threshold(m: usize, bias: f64, alpha: f64) -> Result<f64, ResidualError> {
    let want = 1.0 / alpha;
    let at_zero = cusum_run_length(m, bias, 0.0)?;
    if at_zero >= want {
        return Err(fault(
            "detector.cusum_bias",
            format!(
                "cusum at α = {alpha:e} with b = {bias}: a single step exceeds b with \
                 probability {:e} ≤ α, so no threshold gives α; a smaller b",
                1.0 / at_zero
            ),
        ));
    }
    let (mut lo, mut hi) = (0.0f64, bias);
    while cusum_run_length(m, bias, hi)? < want {
        lo = hi;
        hi *= 2.0;
        if !hi.is_finite() || hi > 1e12 {
            return Err(fault(
                "detector.false_alarm_rate",
                format!("cusum: no threshold reaches a run of 1/α = {want:e} steps"),
            ));
        }
    }
    while hi - lo > 1e-7 * hi {
        let mid = 0.5 * (lo + hi);
        if cusum_run_length(m, bias, mid)? < want {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law_2() -> Law {
        let mut a = [0.0; MAX_DIM * MAX_DIM];
        a[0] = 1.07;
        a[1] = 1.0;
        a[MAX_DIM + 1] = 1.0;
        let mut b = [0.0; MAX_DIM];
        b[1] = 1.0;
        Law {
            dim: 2,
            a,
            b,
            k: [0.0; MAX_DIM],
        }
    }

    fn diag(v: [f64; 2]) -> [f64; MAX_DIM * MAX_DIM] {
        let mut m = [0.0; MAX_DIM * MAX_DIM];
        m[0] = v[0];
        m[MAX_DIM + 1] = v[1];
        m
    }

    fn chi2(alpha: f64) -> Detector {
        Detector {
            kind: DetectorKind::Chi2,
            false_alarm_rate: alpha,
            cusum_bias: None,
        }
    }

    fn cusum(alpha: f64) -> Detector {
        Detector {
            kind: DetectorKind::Cusum,
            ..chi2(alpha)
        }
    }

    #[test]
    fn the_covariance_and_threshold_by_hand() {
        // Σ_w = σ_w² I, Σ_v = σ_v² I: Σ_r = (σ_w² + σ_v²) I + σ_v² A Aᵀ, and
        // A Aᵀ = [[1.07² + 1, 1], [1, 1]].
        let (sw, sv) = (0.02f64, 0.03f64);
        let noise = NoiseModel {
            process: diag([sw * sw; 2]),
            measurement: diag([sv * sv; 2]),
        };
        let r = Residual::new(&law_2(), &noise, &chi2(1e-3)).unwrap();
        let want = [
            sw * sw + sv * sv + sv * sv * (1.07 * 1.07 + 1.0),
            sv * sv,
            sv * sv,
            sw * sw + 2.0 * sv * sv,
        ];
        for (g, w) in r.covariance().iter().zip(want) {
            assert!((g - w).abs() < 1e-15, "{:?} vs {want:?}", r.covariance());
        }
        assert_eq!(r.rank(), 2);
        // χ²(2): the quantile at 1 − α is −2 ln α.
        assert!(
            (r.threshold() - (-2.0 * 1e-3f64.ln())).abs() < 1e-9,
            "{}",
            r.threshold()
        );
        // z of a residual e: eᵀ Σ_r⁻¹ e.
        let e = [0.05, -0.01, 0.0, 0.0, 0.0, 0.0];
        let det = want[0] * want[3] - want[1] * want[2];
        let quad =
            (want[3] * e[0] * e[0] - 2.0 * want[1] * e[0] * e[1] + want[0] * e[1] * e[1]) / det;
        let z = r.statistic(&e, &[0.0; MAX_DIM], &[0.0; MAX_DIM]);
        assert!((z - quad).abs() < 1e-9 * quad, "{z} vs {quad}");
    }

    #[test]
    fn a_residual_off_a_singular_range_is_an_attack_and_round_off_is_never_one() {
        // Process noise along B only, no measurement noise: Σ_r = σ² B Bᵀ, rank 1.
        let noise = NoiseModel {
            process: diag([0.0, 1e-4]),
            measurement: [0.0; MAX_DIM * MAX_DIM],
        };
        let r = Residual::new(&law_2(), &noise, &chi2(1e-3)).unwrap();
        assert_eq!(r.rank(), 1);
        let zero = [0.0; MAX_DIM];
        let along = [0.0, 0.02, 0.0, 0.0, 0.0, 0.0];
        assert!((r.statistic(&along, &zero, &zero) - 4.0).abs() < 1e-9);
        let off = [1e-6, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(r.statistic(&off, &zero, &zero), f64::INFINITY);
        // The same deviation within the round-off bound: nothing.
        let err = [1e-6, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(r.statistic(&off, &zero, &err), 0.0);
    }

    #[test]
    fn the_statistic_is_a_lower_bound_over_the_round_off_box() {
        // Strongly correlated Σ_r: a residual along the short axis, whose
        // components each shrunk to zero would *raise* z, must come out at or
        // below z of every residual within the slack of it.
        let noise = NoiseModel {
            process: {
                let mut m = diag([1e-4, 1e-4]);
                m[1] = 0.99e-4;
                m[MAX_DIM] = 0.99e-4;
                m
            },
            measurement: [0.0; MAX_DIM * MAX_DIM],
        };
        let r = Residual::new(&law_2(), &noise, &chi2(1e-3)).unwrap();
        let zero = [0.0; MAX_DIM];
        let y = [1e-3, -0.9e-3, 0.0, 0.0, 0.0, 0.0];
        let err = [2e-5, 2e-5, 0.0, 0.0, 0.0, 0.0];
        let z = r.statistic(&y, &zero, &err);
        let s = slack(2, &y, &zero, &err);
        assert!(s > 2.0 * 2e-5 * std::f64::consts::SQRT_2 * 0.999);
        for t in 0..64 {
            let angle = f64::from(t) * std::f64::consts::TAU / 64.0;
            let moved = [
                y[0] + s * angle.cos(),
                y[1] + s * angle.sin(),
                0.0,
                0.0,
                0.0,
                0.0,
            ];
            let exact = r.statistic(&moved, &zero, &zero);
            assert!(z <= exact * (1.0 + 1e-12), "{z} > {exact} at {t}");
        }
        assert!(z > 0.0 && z < r.statistic(&y, &zero, &zero));
    }

    #[test]
    fn the_cusum_run_length_by_hand_and_against_simulation() {
        // At τ = 0 every step above b alarms: a geometric run, 1 / P(z > b).
        let chi2_2 = ChiSquared::new(2.0).unwrap();
        let b = 4.0;
        let l0 = cusum_run_length(2, b, 0.0).unwrap();
        assert!((l0 - 1.0 / chi2_2.sf(b)).abs() < 1e-9 * l0);
        // The chain's threshold for α = 10⁻³ against 2,000,000 simulated
        // χ²(2) steps (z = −2 ln U for χ²(2)): 2,000 alarms expected, σ ≈ 45.
        let alpha = 1e-3;
        let tau = cusum_threshold(2, b, alpha).unwrap();
        let rl = cusum_run_length(2, b, tau).unwrap();
        assert!((rl * alpha - 1.0).abs() < 1e-5, "run {rl} at τ = {tau}");
        let (mut s, mut alarms) = (0.0f64, 0u32);
        let steps = 2_000_000u64;
        for k in 0..steps {
            let (g1, g2) = law::noise::standard_normals(99, 0, 0, k, 0);
            s = (s + g1 * g1 + g2 * g2 - b).max(0.0);
            if s > tau {
                alarms += 1;
                s = 0.0;
            }
        }
        let rate = f64::from(alarms) / steps as f64;
        assert!(
            (rate / alpha - 1.0).abs() < 0.1,
            "{alarms} alarms in {steps} steps at τ = {tau}: {rate:e} against α = {alpha:e}"
        );
    }

    #[test]
    fn the_innovations_filter_settles_and_whitens() {
        // Σ_v only, scalar A = a: r = v(k+1) − a v(k) is MA(1) with θ = −a
        // when |a| < 1 (the innovations filter's gain goes to −a·σ²/Σ_e → −a,
        // Σ_e → σ²).
        let mut law = law_2();
        law.dim = 1;
        law.a = [0.0; MAX_DIM * MAX_DIM];
        law.a[0] = 0.6;
        let noise = NoiseModel {
            process: [0.0; MAX_DIM * MAX_DIM],
            measurement: diag([1e-2, 0.0]),
        };
        let r = Residual::new(&law, &noise, &cusum(1e-3)).unwrap();
        let cu = r.cusum.as_ref().unwrap();
        let last = cu.stages.last().unwrap();
        assert!((last.theta[0] + 0.6).abs() < 1e-6, "{}", last.theta[0]);
        assert_eq!(cu.stages[0].theta[0], 0.0);
        // Σ_e → σ²: W → 1/σ.
        assert!((last.white.whiten[0].abs() - 10.0).abs() < 1e-4);
        // The innovations of a simulated r are white: lag-one correlation ≈ 0.
        let mut chain = Chain::default();
        let (mut c0, mut c1, mut before) = (0.0f64, 0.0f64, 0.0f64);
        let v = |k: u64| 0.1 * law::noise::standard_normals(3, 0, 0, k, 0).0;
        for k in 0..200_000u64 {
            let rk = v(k + 1) - 0.6 * v(k);
            let zero = [0.0; MAX_DIM];
            let mut y = zero;
            y[0] = rk;
            r.test(&mut chain, &y, &zero, &zero);
            let e = chain.last[0];
            c0 += e * e;
            c1 += e * before;
            before = e;
        }
        assert!(
            (c0 / 200_000.0 / 1e-2 - 1.0).abs() < 0.02,
            "{}",
            c0 / 200_000.0
        );
        assert!((c1 / c0).abs() < 0.01, "lag one {}", c1 / c0);
    }

    #[test]
    fn a_cusum_bias_at_or_below_the_mean_is_refused_by_key() {
        let noise = NoiseModel {
            process: diag([1e-4, 1e-4]),
            measurement: diag([1e-4, 1e-4]),
        };
        let low = Detector {
            cusum_bias: Some(2.0),
            ..cusum(1e-3)
        };
        let e = Residual::new(&law_2(), &noise, &low).unwrap_err();
        assert_eq!(e.key, "detector.cusum_bias");
        assert!(e.message.contains("m = 2"), "{e}");
        let ok = Residual::new(&law_2(), &noise, &cusum(1e-3)).unwrap();
        let (b, tau) = ok.cusum().unwrap();
        assert!((b - 4.0).abs() < 1e-12 && tau > 0.0, "{b} {tau}");
    }
}
