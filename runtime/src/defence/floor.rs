//! The noise floor: where a noisy network's disagreement settles. Under noise
//! D never reaches zero; in a regime whose loop is stable it settles at a
//! stationary mean E[D²] that the model predicts, and the verdict compares the
//! measured mean of D² over the run's last window with it.
//!
//! Stack the agents' true states' zero-mean parts X (N·n numbers). An agent
//! following the law reads published values, y = x + v, so
//!
//!   x_i(k+1) = (A − d_i BK) x_i + BK Σ_{j∈N(i)} x_j
//!              + w_i − d_i BK v_i + BK Σ_{j∈N(i)} v_j,
//!
//! a leader that stands still (a frozen agent; what the defender takes an
//! identified one for) holds x exactly, and an agent the defender grounds
//! takes the relay, the first leader's published state: x_g(k+1) = x_L + v_L(k).
//! So X(k+1) = F X(k) + G ξ(k), ξ = (w, v) white, and the stationary
//! covariance P solves the discrete Lyapunov equation P = F P Fᵀ + G Q Gᵀ. D is
//! measured over published states: with Π the centring (I − 11ᵀ/N) ⊗ I,
//!
//!   E[D²] = tr(Π P) + (N − 1) tr Σ_v      (+ D*², the still leaders' limit).
//!
//! With no leader, F commutes with Π and the graph's modes decouple: for each
//! Laplacian eigenvalue λ_j, j ≥ 2, P_j = (A − λ_j BK) P_j (A − λ_j BK)ᵀ + Σ_w +
//! λ_j² BK Σ_v (BK)ᵀ, and tr(Π P) = Σ_j tr P_j — any N. With leaders the
//! dense equation is solved (by doubling) up to [`DENSE_MAX`] state numbers.

use crate::plan::{Network, NoiseModel};
use law::MAX_DIM;
use nalgebra::DMatrix;

/// The most state numbers (N · n) the dense solve takes: its cost grows as
/// their cube (N = 200 agents of dimension 2 take about a second).
pub const DENSE_MAX: usize = 400;
/// Doubling steps at most: 2⁶⁴ steps of the dynamics.
const DOUBLING_MAX: usize = 64;
/// The doubling has converged when a step adds less than this, relative.
const DOUBLING_TOL: f64 = 1e-15;

/// How an agent moves in the model of the floor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Follows the law.
    Follower,
    /// Holds its state exactly (frozen; what an identified leader is taken for).
    Still,
    /// Grounded by the defender onto the relay of this agent's published state.
    Relay(usize),
}

/// The stationary E[D²] over published states of the zero-mean part (the
/// deterministic limit's D*² is added by the caller), for agents in `roles`
/// under gain `k`; None when the model has no stationary state (the loop is
/// not stable) or is beyond the dense solve's size.
pub fn stationary_d2(net: &Network, noise: &NoiseModel, k: &[f64], roles: &[Role]) -> Option<f64> {
    let (n, dim) = (net.n(), net.dim());
    if roles.len() != n || k.len() != dim {
        return None;
    }
    let sv = block(&noise.measurement, dim);
    let published = (n as f64 - 1.0) * sv.trace();
    let zero_mean = if roles.iter().all(|r| *r == Role::Follower) {
        modal(net, noise, k)?
    } else if n * dim <= DENSE_MAX {
        let (f, q) = dense_model(net, noise, k, roles);
        centred_trace(&doubling(f, q)?, n, dim)
    } else {
        return None;
    };
    Some(zero_mean + published)
}

/// Σ_{j≥2} tr P_j over the Laplacian's modes (no leader).
fn modal(net: &Network, noise: &NoiseModel, k: &[f64]) -> Option<f64> {
    let dim = net.dim();
    let (a, m) = (block(&net.law.a, dim), gain_block(net, k));
    let (sw, sv) = (block(&noise.process, dim), block(&noise.measurement, dim));
    let msv = &m * &sv * m.transpose();
    let lambdas = topology::spectrum::sorted_eigenvalues(topology::spectrum::laplacian(&net.graph));
    let mut total = 0.0;
    for &l in lambdas.iter().skip(1) {
        let p = doubling(&a - &m * l, &sw + &msv * (l * l))?;
        total += p.trace();
    }
    Some(total)
}

/// BK as an n×n matrix.
fn gain_block(net: &Network, k: &[f64]) -> DMatrix<f64> {
    let dim = net.dim();
    DMatrix::from_fn(dim, dim, |r, c| net.law.b[r] * k[c])
}

fn block(b: &[f64; MAX_DIM * MAX_DIM], dim: usize) -> DMatrix<f64> {
    DMatrix::from_fn(dim, dim, |r, c| b[r * MAX_DIM + c])
}

/// F and G Q Gᵀ of the stacked model. Columns of F at still agents are left
/// zero: their zero-mean part is zero for ever (no noise reaches them), so
/// nothing they multiply is ever non-zero, and F without them is stable
/// whenever the followers' loop is.
fn dense_model(
    net: &Network,
    noise: &NoiseModel,
    k: &[f64],
    roles: &[Role],
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, dim) = (net.n(), net.dim());
    let (a, m) = (block(&net.law.a, dim), gain_block(net, k));
    let (sw, sv) = (block(&noise.process, dim), block(&noise.measurement, dim));
    let size = n * dim;
    let mut f = DMatrix::<f64>::zeros(size, size);
    // G over ξ = (w_0 … w_{N−1}, v_0 … v_{N−1}).
    let mut g = DMatrix::<f64>::zeros(size, 2 * size);
    let eye = DMatrix::<f64>::identity(dim, dim);
    for (i, role) in roles.iter().enumerate() {
        let (row, v_col) = (i * dim, size + i * dim);
        match *role {
            Role::Follower => {
                let nb = net.graph.neighbors(i);
                let d = nb.len() as f64;
                f.view_mut((row, row), (dim, dim)).copy_from(&(&a - &m * d));
                g.view_mut((row, i * dim), (dim, dim)).copy_from(&eye);
                g.view_mut((row, v_col), (dim, dim)).copy_from(&(&m * -d));
                for &j in nb {
                    if roles[j] != Role::Still {
                        f.view_mut((row, j * dim), (dim, dim)).copy_from(&m);
                    }
                    let mut at = g.view_mut((row, size + j * dim), (dim, dim));
                    at += &m;
                }
            }
            Role::Still => {}
            Role::Relay(source) => {
                if roles.get(source) != Some(&Role::Still) {
                    f.view_mut((row, source * dim), (dim, dim)).copy_from(&eye);
                }
                g.view_mut((row, size + source * dim), (dim, dim))
                    .copy_from(&eye);
            }
        }
    }
    let mut q = DMatrix::<f64>::zeros(2 * size, 2 * size);
    for i in 0..n {
        q.view_mut((i * dim, i * dim), (dim, dim)).copy_from(&sw);
        q.view_mut((size + i * dim, size + i * dim), (dim, dim))
            .copy_from(&sv);
    }
    let gq = &g * q * g.transpose();
    (f, gq)
}

/// tr(Π P): tr P − (1/N) Σ_{a,b} tr P_ab.
fn centred_trace(p: &DMatrix<f64>, n: usize, dim: usize) -> f64 {
    let mut all = 0.0;
    for c in 0..dim {
        for a in 0..n {
            for b in 0..n {
                all += p[(a * dim + c, b * dim + c)];
            }
        }
    }
    p.trace() - all / n as f64
}

/// Σ_{j≥0} F^j Q F^jᵀ by doubling (P ← P + F P Fᵀ, F ← F²): None when it does
/// not converge (F not stable) or leaves the finite numbers.
fn doubling(f: DMatrix<f64>, q: DMatrix<f64>) -> Option<DMatrix<f64>> {
    let (mut f, mut p) = (f, (&q + q.transpose()) * 0.5);
    for _ in 0..DOUBLING_MAX {
        let add = &f * &p * f.transpose();
        let (step, size) = (add.norm(), p.norm());
        p += add;
        if !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        if step <= DOUBLING_TOL * size {
            return Some(p);
        }
        f = &f * &f;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Plan;
    use rundir::scenario::parse;
    use std::path::Path;

    fn plan(extra: &str) -> Plan {
        let text = "name = \"floor\"\nsteps = 10\n[graph]\nn = 12\nd = 4\nseed = 3\n\
                    [dynamics]\na = [[1.05, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\n\
                    [initial]\nseed = 2\nscale = 1.0\n[noise]\nprocess = 2e-3\nmeasurement = 1e-3\n"
            .to_string()
            + extra;
        Plan::build(
            &parse(Path::new("t.toml"), text).expect("scenario"),
            &crate::host::LIMITS,
        )
        .expect("plan")
    }

    #[test]
    fn the_modal_floor_equals_the_dense_one_centred() {
        // No leader: the modes' sum against the stacked model projected off
        // the common mode (Π F, Π G Q Gᵀ Π), two independent computations.
        let p = plan("");
        let (net, noise) = (&p.network, p.network.noise.as_ref().unwrap());
        let k = p.k();
        let roles = vec![Role::Follower; net.n()];
        let modal = stationary_d2(net, noise, &k, &roles).unwrap();
        let (n, dim) = (net.n(), net.dim());
        let (f, q) = dense_model(net, noise, &k, &roles);
        let pi = (DMatrix::<f64>::identity(n, n)
            - DMatrix::<f64>::from_element(n, n, 1.0 / n as f64))
        .kronecker(&DMatrix::<f64>::identity(dim, dim));
        let dense = doubling(&pi * f, &pi * q * &pi).unwrap();
        let sv = noise.measurement[0] + noise.measurement[MAX_DIM + 1];
        let want = dense.trace() + (n as f64 - 1.0) * sv;
        assert!(
            (modal - want).abs() < 1e-9 * want,
            "modal {modal:e}, dense {want:e}"
        );
    }

    #[test]
    fn a_scalar_network_by_hand() {
        // Two agents, n = 1, A = a, BK = c, one edge, Σ_v = 0: the difference
        // δ = x_0 − x_1 moves by a − 2c and takes w_0 − w_1 (variance 2σ²), so
        // E[δ²] = 2σ² / (1 − (a − 2c)²), and D² = δ²/2.
        let text = "name = \"two\"\nsteps = 10\n[graph]\nn = 2\nd = 1\nseed = 1\n\
                    [dynamics]\na = [[1.1]]\nb = [1.0]\nk = [0.3]\n\
                    [initial]\nstates = [[1.0], [0.0]]\n[noise]\nprocess = 0.01\n";
        let p = Plan::build(
            &parse(Path::new("t.toml"), text.to_string()).expect("scenario"),
            &crate::host::LIMITS,
        )
        .expect("plan");
        let (net, noise) = (&p.network, p.network.noise.as_ref().unwrap());
        let got = stationary_d2(net, noise, &[0.3], &[Role::Follower; 2]).unwrap();
        let r = 1.1 - 0.6;
        let want = 0.5 * 2.0 * 1e-4 / (1.0 - r * r);
        assert!((got - want).abs() < 1e-15, "{got:e} vs {want:e}");
        // One agent still: the other's x moves by a − c and takes w_1 and no
        // more; D² = x_1²/2.
        let held = stationary_d2(net, noise, &[0.3], &[Role::Still, Role::Follower]).unwrap();
        let r = 1.1 - 0.3;
        let want = 0.5 * 1e-4 / (1.0 - r * r);
        assert!((held - want).abs() < 1e-15, "{held:e} vs {want:e}");
    }

    #[test]
    fn an_unstable_loop_has_no_floor() {
        let p = plan("");
        let (net, noise) = (&p.network, p.network.noise.as_ref().unwrap());
        assert!(stationary_d2(net, noise, &[0.0, 0.0], &vec![Role::Follower; net.n()]).is_none());
    }
}
