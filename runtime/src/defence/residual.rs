//! The residual detector of a noisy network (`[detector] kind = "chi2"`). The
//! defender reads only what the agents publish, y_i = x_i + v_i, and knows A,
//! B, K, the graph and the noise's covariances — never its seed. The law's
//! input u_i(k) is a function of published values alone, so the coordinator
//! computes it as the agent did, and the residual
//!
//!   r_i(k) = y_i(k+1) − A y_i(k) − B u_i(k) = w_i(k) + v_i(k+1) − A v_i(k)
//!
//! of an honest agent depends on no other agent and on no graph: Gaussian,
//! zero-mean, of covariance Σ_r = Σ_w + Σ_v + A Σ_v Aᵀ, independent across
//! agents, and correlated in time at lag one only (Cov(r(k+1), r(k)) = −A Σ_v).
//! χ² tests z = rᵀ Σ_r⁺ r against the χ²(m) quantile at 1 − α, m = rank Σ_r:
//! the rate per agent and step of the marginal test is α exactly, whatever
//! the lag-one correlation (which only makes its alarms come in pairs). A
//! residual off the range of Σ_r (a direction no noise reaches) is an attack
//! with certainty.
//!
//! The residual is computed in floating point from states that may be large
//! (an unstable A's common mode grows): each component is first shrunk towards
//! zero by the bound on the round-off of the two evaluations of A y + B u (the
//! agent's and this one's, [`law::Law::advance_error`]), so the arithmetic can
//! never raise an alarm — at states where that bound nears σ, the detector
//! loses power, never its false-alarm rate.

use crate::plan::{Detector, NoiseModel};
use law::{Law, MAX_DIM, State};
use nalgebra::DMatrix;
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// Eigenvalues of Σ_r below this fraction of its largest are taken as zero:
/// the directions off its range.
const RANK_CUTOFF: f64 = 1e-12;
/// A residual off the range of Σ_r by more than this many standard deviations
/// of the largest eigenvalue taken as zero (√(RANK_CUTOFF · λ_max), what a
/// dropped direction's noise can be) is not noise: at 8σ, a chance of about
/// 10⁻¹⁵ a step.
const OFF_RANGE_SIGMAS: f64 = 8.0;

/// How many decisive steps an identified agent's statistic must stay under
/// the threshold, with no alarm between, to be taken back into the law (the
/// noisy rejoin: the exact detector rejoins on one decisive step; under noise
/// one quiet step is what a leader shows too, at a rate of 1 − α). A step is
/// decisive when the law's move is told apart, as an attack would be, from
/// staying put and from moving by A alone (`Residual::distinct`): a frozen
/// agent the network has settled on, or a hijacker at its set point, cannot
/// be told from the law, and stays identified.
pub const REJOIN_WINDOW: usize = 50;

/// The detector's model of an honest agent's residual.
#[derive(Debug, Clone)]
pub struct Residual {
    dim: usize,
    /// Σ_r, row-major dim×dim.
    covariance: Vec<f64>,
    /// W = Λ^{-1/2} Uᵀ over the range of Σ_r (m×dim): z = ‖W r‖².
    whiten: Vec<f64>,
    /// U_r U_rᵀ − I's complement: the projector off the range (dim×dim), when
    /// Σ_r is singular.
    off_range: Option<Vec<f64>>,
    /// How far off the range a residual may be and still be noise.
    off_tolerance: f64,
    /// m = rank Σ_r: the χ² degrees of freedom.
    rank: usize,
    /// χ²_{m, 1−α}.
    threshold: f64,
    /// The test of an agent the defender grounds, which publishes the relay
    /// through its sensor: y − relay = v, of covariance Σ_v (none without
    /// measurement noise: then y is the relay, bit for bit).
    relay: Option<Box<Residual>>,
}

/// Why no detector can be built for a network (a plan that passed validation
/// never gives one: the scenario's noise is non-zero and α in (0, 0.5)).
#[derive(Debug, thiserror::Error)]
#[error("the residual detector: {0}")]
pub struct ResidualError(String);

impl Residual {
    /// The detector of agents following `law` under `noise`, set to `det`'s α.
    pub fn new(law: &Law, noise: &NoiseModel, det: &Detector) -> Result<Residual, ResidualError> {
        let dim = law.dim;
        let block =
            |b: &[f64; MAX_DIM * MAX_DIM]| DMatrix::from_fn(dim, dim, |i, j| b[i * MAX_DIM + j]);
        let a = block(&law.a);
        let (sw, sv) = (block(&noise.process), block(&noise.measurement));
        let sr = &sw + &sv + &a * &sv * a.transpose();
        let mut r = Residual::of_covariance(dim, sr, det.false_alarm_rate)?;
        if sv.iter().any(|&v| v != 0.0) {
            r.relay = Some(Box::new(Residual::of_covariance(
                dim,
                sv,
                det.false_alarm_rate,
            )?));
        }
        Ok(r)
    }

    /// The χ² test at α of a zero-mean Gaussian residual of covariance `sr`.
    fn of_covariance(dim: usize, sr: DMatrix<f64>, alpha: f64) -> Result<Residual, ResidualError> {
        let sr = (&sr + sr.transpose()) * 0.5;
        let eig = nalgebra::SymmetricEigen::new(sr.clone());
        let top = eig.eigenvalues.max();
        if !(top > 0.0 && top.is_finite()) {
            return Err(ResidualError(format!(
                "the residual's covariance Σ_r has no positive eigenvalue ({top})"
            )));
        }
        let on: Vec<usize> = (0..dim)
            .filter(|&j| eig.eigenvalues[j] > RANK_CUTOFF * top)
            .collect();
        let rank = on.len();
        let mut whiten = vec![0.0; rank * dim];
        for (row, &j) in on.iter().enumerate() {
            let s = eig.eigenvalues[j].sqrt();
            for c in 0..dim {
                whiten[row * dim + c] = eig.eigenvectors[(c, j)] / s;
            }
        }
        let off_tolerance = OFF_RANGE_SIGMAS * (RANK_CUTOFF * top).sqrt();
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
        let chi2 = ChiSquared::new(rank as f64).map_err(|e| ResidualError(e.to_string()))?;
        let threshold = chi2.inverse_cdf(1.0 - alpha);
        if !threshold.is_finite() {
            return Err(ResidualError(format!(
                "the χ²({rank}) quantile at 1 − {alpha:e} is {threshold}"
            )));
        }
        Ok(Residual {
            dim,
            covariance: sr.transpose().iter().copied().collect(),
            whiten,
            off_range,
            off_tolerance,
            rank,
            threshold,
            relay: None,
        })
    }

    /// The test of an agent the defender grounds (none: no measurement noise,
    /// and its published state must be the relay exactly).
    pub fn relay(&self) -> Option<&Residual> {
        self.relay.as_deref()
    }

    /// Σ_r, row-major.
    pub fn covariance(&self) -> &[f64] {
        &self.covariance
    }

    /// m = rank Σ_r.
    pub fn rank(&self) -> usize {
        self.rank
    }

    /// χ²_{m, 1−α}: a statistic above it is an alarm.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    /// z = rᵀ Σ_r⁺ r for the residual `y` − `expected` (`expected` = A y_prev +
    /// B u as computed, `err` the bound on its round-off): each component
    /// shrunk towards zero by twice `err` first (the agent's evaluation and
    /// this one's); infinite off the range of Σ_r.
    pub fn statistic(&self, y: &State, expected: &State, err: &State) -> f64 {
        let dim = self.dim;
        let mut r = [0.0f64; MAX_DIM];
        for c in 0..dim {
            let d = y[c] - expected[c];
            r[c] = d.signum() * (d.abs() - 2.0 * err[c]).max(0.0);
        }
        if let Some(p) = &self.off_range {
            let off: f64 = (0..dim)
                .map(|i| (0..dim).map(|j| p[i * dim + j] * r[j]).sum::<f64>().powi(2))
                .sum::<f64>()
                .sqrt();
            if off > self.off_tolerance {
                return f64::INFINITY;
            }
        }
        (0..self.rank)
            .map(|i| {
                (0..dim)
                    .map(|c| self.whiten[i * dim + c] * r[c])
                    .sum::<f64>()
                    .powi(2)
            })
            .sum()
    }

    /// Whether `a` and `b`, as the next state of one agent, are told apart by
    /// the detector: their difference as a residual raises an alarm.
    pub fn distinct(&self, a: &State, b: &State) -> bool {
        self.alarms(self.statistic(a, b, &[0.0; MAX_DIM]))
    }

    /// Whether statistic `z` raises an alarm.
    pub fn alarms(&self, z: f64) -> bool {
        z > self.threshold
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rundir::scenario::DetectorKind;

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
}
