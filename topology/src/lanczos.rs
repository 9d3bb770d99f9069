//! Extreme eigenvalues of a sparse symmetric (grounded) Laplacian by the Lanczos
//! method, without storing the Krylov basis.
//!
//! Why this and not a library: only λ_min and λ_max are needed (r = λ2/λN and
//! r̄ = λ̄1/λ̄max), so a three-term Lanczos recurrence costs one sparse product and a
//! few vector operations per step and O(n) memory. Without reorthogonalisation
//! Lanczos produces duplicate ("ghost") copies of converged Ritz values, which change
//! multiplicities but never the extreme values, so the extremes stay correct (Paige's
//! theory). For the full Laplacian, the known kernel vector **1** is projected out of
//! every new vector, so the smallest Ritz value converges to λ2 and never to 0.
//!
//! A Ritz value θ of the tridiagonal T_m is accepted when its residual bound
//! |β_m s_m| (s the unit eigenvector of T_m for θ) is below `tol`·‖T‖; there is then
//! an eigenvalue within that distance of θ. The extremes of T_m are found by Sturm
//! bisection and s by inverse iteration with a pivoted tridiagonal solve.

use crate::error::{Error, Result};
use crate::rng::Rng;

/// A symmetric matrix of the Laplacian shape: `y_i = diag_i x_i − Σ_{j∈adj(i)} x_j`.
#[derive(Debug, Clone)]
pub struct LaplacianOperator {
    diag: Vec<f64>,
    row_ptr: Vec<usize>,
    cols: Vec<u32>,
}

impl LaplacianOperator {
    /// Builds the operator from per-row diagonals and off-diagonal (−1) columns.
    pub fn new(diag: Vec<f64>, rows: impl Iterator<Item = Vec<u32>>) -> Self {
        let mut row_ptr = vec![0];
        let mut cols = Vec::new();
        for r in rows {
            cols.extend_from_slice(&r);
            row_ptr.push(cols.len());
        }
        LaplacianOperator {
            diag,
            row_ptr,
            cols,
        }
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.diag.len()
    }

    /// y = M x.
    pub fn apply(&self, x: &[f64], y: &mut [f64]) {
        for i in 0..self.diag.len() {
            let mut s = self.diag[i] * x[i];
            for &j in &self.cols[self.row_ptr[i]..self.row_ptr[i + 1]] {
                s -= x[j as usize];
            }
            y[i] = s;
        }
    }
}

/// Result of one Lanczos run: the extreme eigenvalues and how they were reached.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LanczosExtremes {
    /// Smallest eigenvalue (λ2 when the kernel vector was deflated).
    pub min: f64,
    /// Largest eigenvalue.
    pub max: f64,
    /// Lanczos steps taken.
    pub iterations: usize,
    /// Largest residual bound of the two accepted Ritz values.
    pub residual: f64,
}

/// Relative residual at which a Ritz value is accepted.
pub const DEFAULT_TOL: f64 = 1e-11;
/// Lanczos steps allowed before giving up.
pub const MAX_ITERATIONS: usize = 50_000;
const CHECK_EVERY: usize = 8;

/// Extreme eigenvalues of `op`; with `deflate_ones`, of `op` restricted to the
/// complement of the all-ones vector (which must then be in its kernel).
pub fn extremes(op: &LaplacianOperator, deflate_ones: bool, tol: f64) -> Result<LanczosExtremes> {
    let n = op.dim();
    let usable = if deflate_ones { n - 1 } else { n };
    assert!(usable >= 1, "Lanczos needs a non-trivial space");
    let mut rng = Rng::new(0x1A9C_2052);
    let mut q: Vec<f64> = (0..n).map(|_| rng.unit() - 0.5).collect();
    if deflate_ones {
        remove_mean(&mut q);
    }
    let nq = norm(&q);
    scale(&mut q, 1.0 / nq);
    let mut q_prev = vec![0.0; n];
    let mut w = vec![0.0; n];
    let mut alpha: Vec<f64> = Vec::new();
    let mut beta: Vec<f64> = Vec::new();
    let mut last_res = f64::INFINITY;
    for _ in 0..MAX_ITERATIONS {
        op.apply(&q, &mut w);
        let b_prev = beta.last().copied().unwrap_or(0.0);
        let mut a = dot(&q, &w);
        for i in 0..n {
            w[i] -= a * q[i] + b_prev * q_prev[i];
        }
        // A second local pass keeps q_{j+1} ⟂ q_j to round-off.
        let c = dot(&q, &w);
        for i in 0..n {
            w[i] -= c * q[i];
        }
        a += c;
        // Project out 1 last: the recurrence itself amplifies a round-off component
        // along 1 like the Lanczos polynomial at 0, so it must go after it.
        if deflate_ones {
            remove_mean(&mut w);
        }
        alpha.push(a);
        let b = norm(&w);
        let m = alpha.len();
        let t_norm = alpha
            .iter()
            .map(|x| x.abs())
            .fold(0.0, f64::max)
            .max(b_prev)
            .max(f64::MIN_POSITIVE);
        let breakdown = b <= 1e-13 * t_norm;
        if breakdown || m.is_multiple_of(CHECK_EVERY) || m == usable {
            let (lo, hi) = tridiag_extremes(&alpha, &beta);
            if breakdown {
                return Ok(LanczosExtremes {
                    min: lo,
                    max: hi,
                    iterations: m,
                    residual: 0.0,
                });
            }
            let scale_t = hi.abs().max(lo.abs()).max(1.0);
            let r_lo = b * last_component(&alpha, &beta, lo).abs();
            let r_hi = b * last_component(&alpha, &beta, hi).abs();
            last_res = r_lo.max(r_hi);
            if last_res <= tol * scale_t {
                return Ok(LanczosExtremes {
                    min: lo,
                    max: hi,
                    iterations: m,
                    residual: last_res,
                });
            }
        }
        beta.push(b);
        std::mem::swap(&mut q_prev, &mut q);
        for i in 0..n {
            q[i] = w[i] / b;
        }
    }
    Err(Error::NoConvergence {
        what: if deflate_ones {
            "λ2 and λN"
        } else {
            "λ̄1 and λ̄max"
        },
        iterations: MAX_ITERATIONS,
        residual: last_res,
    })
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    // Four accumulators: fewer dependency stalls, same result on every run.
    let mut s = [0.0f64; 4];
    let chunks = a.len() / 4;
    for c in 0..chunks {
        for k in 0..4 {
            s[k] += a[4 * c + k] * b[4 * c + k];
        }
    }
    let mut tail = 0.0;
    for i in 4 * chunks..a.len() {
        tail += a[i] * b[i];
    }
    (s[0] + s[1]) + (s[2] + s[3]) + tail
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

fn scale(a: &mut [f64], f: f64) {
    a.iter_mut().for_each(|x| *x *= f);
}

fn remove_mean(a: &mut [f64]) {
    let m = a.iter().sum::<f64>() / a.len() as f64;
    a.iter_mut().for_each(|x| *x -= m);
}

/// Number of eigenvalues of the symmetric tridiagonal (alpha, beta) below x.
fn sturm_count(alpha: &[f64], beta: &[f64], x: f64) -> usize {
    let mut count = 0;
    let mut d = 1.0;
    for i in 0..alpha.len() {
        let b2 = if i == 0 {
            0.0
        } else {
            beta[i - 1] * beta[i - 1]
        };
        d = alpha[i] - x - if i == 0 { 0.0 } else { b2 / d };
        if d == 0.0 {
            d = -f64::EPSILON * (x.abs() + 1.0);
        }
        if d < 0.0 {
            count += 1;
        }
    }
    count
}

/// Smallest and largest eigenvalue of the tridiagonal, by bisection to full precision.
pub(crate) fn tridiag_extremes(alpha: &[f64], beta: &[f64]) -> (f64, f64) {
    let m = alpha.len();
    let (mut glo, mut ghi) = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..m {
        let r = if i > 0 { beta[i - 1].abs() } else { 0.0 }
            + if i + 1 < m { beta[i].abs() } else { 0.0 };
        glo = glo.min(alpha[i] - r);
        ghi = ghi.max(alpha[i] + r);
    }
    let bisect = |k: usize| {
        // Smallest x with sturm_count(x) >= k, i.e. the k-th eigenvalue (1-based).
        let (mut lo, mut hi) = (glo, ghi);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if sturm_count(alpha, beta, mid) >= k {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        0.5 * (lo + hi)
    };
    (bisect(1), bisect(m))
}

/// Last component of the unit eigenvector of the tridiagonal for eigenvalue `theta`,
/// by two steps of inverse iteration.
fn last_component(alpha: &[f64], beta: &[f64], theta: f64) -> f64 {
    let m = alpha.len();
    if m == 1 {
        return 1.0;
    }
    let t_norm = alpha
        .iter()
        .chain(beta.iter())
        .map(|x| x.abs())
        .fold(0.0, f64::max);
    let tiny = f64::EPSILON * t_norm.max(f64::MIN_POSITIVE);
    let lu = TridiagLu::new(alpha, &beta[..m - 1], theta, tiny);
    let mut x = vec![1.0; m];
    for _ in 0..3 {
        lu.solve(&mut x);
        let nx = norm(&x);
        if !nx.is_finite() || nx == 0.0 {
            return 1.0;
        }
        scale(&mut x, 1.0 / nx);
    }
    x[m - 1]
}

/// LU factorisation with partial pivoting of T − σI (LAPACK dgttrf/dgtts2).
struct TridiagLu {
    dl: Vec<f64>,
    d: Vec<f64>,
    du: Vec<f64>,
    du2: Vec<f64>,
    swapped: Vec<bool>,
}

impl TridiagLu {
    fn new(alpha: &[f64], beta: &[f64], sigma: f64, tiny: f64) -> Self {
        let m = alpha.len();
        let mut d: Vec<f64> = alpha.iter().map(|a| a - sigma).collect();
        let mut dl = beta.to_vec();
        let mut du = beta.to_vec();
        let mut du2 = vec![0.0; m.saturating_sub(2)];
        let mut swapped = vec![false; m.saturating_sub(1)];
        for i in 0..m - 1 {
            if d[i].abs() >= dl[i].abs() {
                if d[i] == 0.0 {
                    d[i] = tiny;
                }
                let f = dl[i] / d[i];
                dl[i] = f;
                d[i + 1] -= f * du[i];
            } else {
                let f = d[i] / dl[i];
                d[i] = dl[i];
                dl[i] = f;
                let t = du[i];
                du[i] = d[i + 1];
                d[i + 1] = t - f * d[i + 1];
                if i + 2 < m {
                    du2[i] = du[i + 1];
                    du[i + 1] *= -f;
                }
                swapped[i] = true;
            }
        }
        if d[m - 1] == 0.0 {
            d[m - 1] = tiny;
        }
        TridiagLu {
            dl,
            d,
            du,
            du2,
            swapped,
        }
    }

    fn solve(&self, b: &mut [f64]) {
        let m = self.d.len();
        for i in 0..m - 1 {
            if self.swapped[i] {
                let t = b[i];
                b[i] = b[i + 1];
                b[i + 1] = t - self.dl[i] * b[i];
            } else {
                b[i + 1] -= self.dl[i] * b[i];
            }
        }
        b[m - 1] /= self.d[m - 1];
        if m >= 2 {
            b[m - 2] = (b[m - 2] - self.du[m - 2] * b[m - 1]) / self.d[m - 2];
        }
        for i in (0..m.saturating_sub(2)).rev() {
            b[i] = (b[i] - self.du[i] * b[i + 1] - self.du2[i] * b[i + 2]) / self.d[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tridiagonal_extremes_of_a_path() {
        // T = tridiag(-1, 2, -1) of size m: eigenvalues 2 − 2cos(kπ/(m+1)).
        let m = 30;
        let alpha = vec![2.0; m];
        let beta = vec![-1.0; m - 1];
        let (lo, hi) = tridiag_extremes(&alpha, &beta);
        let pi = std::f64::consts::PI;
        assert!((lo - (2.0 - 2.0 * (pi / 31.0).cos())).abs() < 1e-14);
        assert!((hi - (2.0 - 2.0 * (30.0 * pi / 31.0).cos())).abs() < 1e-14);
        // Last component of the lowest eigenvector: sin(mπ/(m+1))·sqrt(2/(m+1)).
        let s = last_component(&alpha, &beta, lo).abs();
        let exact = (30.0 * pi / 31.0).sin() * (2.0f64 / 31.0).sqrt();
        assert!((s - exact).abs() < 1e-10, "{s} vs {exact}");
    }

    #[test]
    fn path_graph_laplacian() {
        // Path on n nodes: Laplacian eigenvalues 2 − 2cos(kπ/n), k = 0..n−1.
        let n = 300;
        let diag: Vec<f64> = (0..n)
            .map(|i| if i == 0 || i == n - 1 { 1.0 } else { 2.0 })
            .collect();
        let rows = (0..n).map(|i| {
            let mut r = Vec::new();
            if i > 0 {
                r.push((i - 1) as u32);
            }
            if i + 1 < n {
                r.push((i + 1) as u32);
            }
            r
        });
        let op = LaplacianOperator::new(diag, rows);
        let e = extremes(&op, true, DEFAULT_TOL).unwrap();
        let pi = std::f64::consts::PI;
        let l2 = 2.0 - 2.0 * (pi / n as f64).cos();
        let ln = 2.0 - 2.0 * ((n - 1) as f64 * pi / n as f64).cos();
        assert!((e.min - l2).abs() < 1e-9, "{} vs {l2}", e.min);
        assert!((e.max - ln).abs() < 1e-9);
    }
}
