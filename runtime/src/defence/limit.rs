//! Where the followers go when the leaders stand still: the fixed point the
//! model predicts, from which the verdict tells agreement from a network held
//! apart, at any scale of the state.
//!
//! With leaders S standing still at x_S and a gain K under which the grounded
//! loop is stable (ρ̄ < 1), every follower i ∉ S converges to the one solution of
//! the step law's fixed-point equation, in e = x − h:
//!
//! (I − A) e_i + BK Σ_{j ∈ N(i)} (e_i − e_j) = (A − I) h_i,
//!
//! i.e. with E_F the followers' deviations as rows and L̄ the grounded Laplacian,
//! E_F (I − A)ᵀ + L̄ E_F (BK)ᵀ = C, C_i = ((A − I) h_i + BK Σ_{j ∈ N(i) ∩ S} e_j)ᵀ.
//! In the eigenvectors of L̄ (L̄ = V Λ Vᵀ, E_F = V Y) it decouples into one
//! dim × dim system per eigenvalue λ: (I − A + λ BK) y = (VᵀC)ᵀ, regular because
//! ρ(A − λBK) < 1. The limit is agreement exactly when A fixes the leaders'
//! common state; otherwise D settles at the limit's disagreement, however small
//! it is beside ‖x‖ and however large D was when the regime began.

use crate::plan::Network;
use law::{MAX_DIM, State};
use nalgebra::{DMatrix, DVector};
use topology::{GroundSet, spectrum};

/// The followers' limit under still leaders.
#[derive(Debug, Clone, PartialEq)]
pub struct Limit {
    /// Every agent's limit state: the leaders where they stand, the followers
    /// at the fixed point.
    pub states: Vec<State>,
    /// The limit's disagreement D*.
    pub disagreement: f64,
    /// How far the followers are from their limit now: ‖x_F − x_F*‖.
    pub gap: f64,
    /// What the arithmetic cannot tell apart at this scale: the solve's error
    /// bound, (n·dim) ε κ ‖x‖ with κ the largest condition number of the
    /// decoupled systems. A D* or gap below it is zero to working precision.
    pub noise: f64,
}

/// The followers' limit when `leaders` (ascending, non-empty, not every agent)
/// stand still at their states in `xs`, under gain `k`; None when the model
/// gives none (no follower, a singular system: the loop is not stable).
pub fn still_leaders(net: &Network, k: &[f64], leaders: &[usize], xs: &[State]) -> Option<Limit> {
    let (n, dim) = (net.n(), net.dim());
    if leaders.is_empty() || leaders.len() >= n || xs.len() != n || k.len() != dim {
        return None;
    }
    let set = GroundSet::new(n, leaders).ok()?;
    let followers: Vec<usize> = (0..n).filter(|v| !set.contains(*v)).collect();
    let law = &net.law;
    let a = DMatrix::from_fn(dim, dim, |r, c| law.a[r * MAX_DIM + c]);
    let bk = DMatrix::from_fn(dim, dim, |r, c| law.b[r] * k[c]);
    let e = |i: usize| DVector::from_fn(dim, |c, _| xs[i][c] - net.offsets[i][c]);
    let eye = DMatrix::<f64>::identity(dim, dim);
    // C, one row per follower.
    let mut c = DMatrix::<f64>::zeros(followers.len(), dim);
    for (row, &i) in followers.iter().enumerate() {
        let h = DVector::from_fn(dim, |c, _| net.offsets[i][c]);
        let mut pull = DVector::<f64>::zeros(dim);
        for &j in net.graph.neighbors(i) {
            if set.contains(j) {
                pull += e(j);
            }
        }
        let rhs = (&a - &eye) * h + &bk * pull;
        c.set_row(row, &rhs.transpose());
    }
    let eig = spectrum::grounded_laplacian(&net.graph, &set).symmetric_eigen();
    let projected = eig.eigenvectors.transpose() * &c;
    let mut y = DMatrix::<f64>::zeros(followers.len(), dim);
    let mut kappa = 1.0f64;
    for j in 0..followers.len() {
        let m = &eye - &a + &bk * eig.eigenvalues[j];
        let sv = m.clone().svd(false, false).singular_values;
        let (big, small) = (sv.max(), sv.min());
        if small.is_nan() || small <= 0.0 {
            return None;
        }
        kappa = kappa.max(big / small);
        let sol = m.lu().solve(&projected.row(j).transpose())?;
        y.set_row(j, &sol.transpose());
    }
    let e_f = &eig.eigenvectors * y;
    let mut states = xs.to_vec();
    let mut gap2 = 0.0;
    for (row, &i) in followers.iter().enumerate() {
        for c in 0..dim {
            let v = e_f[(row, c)] + net.offsets[i][c];
            gap2 += (xs[i][c] - v).powi(2);
            states[i][c] = v;
        }
    }
    let (disagreement, _) = law::disagreement(&states, &net.offsets, dim);
    let norm = xs
        .iter()
        .flat_map(|x| x[..dim].iter())
        .map(|v| v * v)
        .sum::<f64>()
        .sqrt();
    let noise = (n * dim) as f64 * f64::EPSILON * kappa * norm;
    if !(disagreement.is_finite() && gap2.is_finite()) {
        return None;
    }
    Some(Limit {
        states,
        disagreement,
        gap: gap2.sqrt(),
        noise,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::Plan;
    use rundir::scenario::parse;
    use std::path::Path;

    fn network(text: &str) -> Network {
        Plan::build(
            &parse(Path::new("t.toml"), text.to_string()).expect("scenario"),
            &crate::host::LIMITS,
        )
        .expect("plan")
        .network
    }

    const CHAIN: &str = r#"
name = "limit"
steps = 10
[graph]
n = 12
d = 4
seed = 3
[dynamics]
a = [[1.05, 1.0], [0.0, 1.0]]
b = [0.0, 1.0]
[initial]
seed = 2
scale = 3.0
"#;

    /// The limit is a fixed point of the step law itself: one step of every
    /// follower from it returns it (to the solve's noise).
    #[test]
    fn the_limit_is_a_fixed_point_of_the_law() {
        let net = network(CHAIN);
        let k = net.law.k[..2].to_vec();
        let xs = net.x0.clone();
        let lim = still_leaders(&net, &k, &[0, 5], &xs).expect("a limit");
        for i in (0..net.n()).filter(|i| ![0, 5].contains(i)) {
            let next = law::step::step(
                &net.law,
                &lim.states[i],
                &net.offsets[i],
                net.graph
                    .neighbors(i)
                    .iter()
                    .map(|&j| (&lim.states[j], &net.offsets[j])),
            );
            for c in 0..2 {
                assert!(
                    (next[c] - lim.states[i][c]).abs() <= 1e-9 * (1.0 + lim.states[i][c].abs()),
                    "agent {i}: {:?} → {:?}",
                    lim.states[i],
                    next
                );
            }
        }
        // Two leaders apart, A fixing neither state: D* > 0, well above the noise.
        assert!(lim.disagreement > 1e6 * lim.noise, "{lim:?}");
    }

    /// A leader at a state A fixes (here 0: the position offset of a double
    /// integrator is not needed) holds its followers at agreement.
    #[test]
    fn a_still_leader_at_a_state_a_fixes_is_agreement() {
        let text = CHAIN.replace(
            "a = [[1.05, 1.0], [0.0, 1.0]]",
            "a = [[1.0, 1.0], [0.0, 1.0]]",
        );
        let net = network(&text);
        let k = net.law.k[..2].to_vec();
        let mut xs = net.x0.clone();
        // The leader at rest (velocity 0): A fixes it.
        xs[3] = [7.5, 0.0, 0.0, 0.0, 0.0, 0.0];
        let lim = still_leaders(&net, &k, &[3], &xs).expect("a limit");
        assert!(lim.disagreement <= lim.noise, "{lim:?}");
        for s in &lim.states {
            assert!((s[0] - 7.5).abs() < 1e-9 && s[1].abs() < 1e-9, "{s:?}");
        }
    }
}
