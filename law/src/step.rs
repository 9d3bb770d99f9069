//! The consensus law, once (the grounding modes' laws are in [`crate::attack`]).
//! Runners do not call it directly: [`crate::AgentStepper`] does, for the agent
//! process, the reference simulator and the defender alike, so their trajectories
//! are equal bit for bit.
//!
//! Eq. (2): u_i(k) = K Σ_{j ∈ N_i, ascending j} ((x_j − h_j) − (x_i − h_i)),
//! eq. (1): x_i(k+1) = A x_i(k) + B u_i(k).
//! Every sum runs in a fixed order (neighbours ascending, then components
//! ascending); Rust never contracts a·b + c into a fused multiply-add on its own, so
//! the same inputs give the same bits in every binary.

// Index loops on purpose: they spell out the summation order the bit-equality
// contract depends on.
#![allow(clippy::needless_range_loop)]

use crate::{Block, MAX_DIM, State};

/// The agent dynamics and gain, as the step law uses them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Law {
    /// State dimension n.
    pub dim: usize,
    /// A, row-major MAX_DIM×MAX_DIM block.
    pub a: Block,
    /// B.
    pub b: State,
    /// K.
    pub k: State,
}

impl Law {
    /// u = K Σ_j ((x_j − h_j) − (x_i − h_i)), neighbours in the order given.
    pub fn input<'a>(
        &self,
        x: &State,
        h: &State,
        neighbors: impl Iterator<Item = (&'a State, &'a State)>,
    ) -> f64 {
        let n = self.dim;
        let mut s = [0.0f64; MAX_DIM];
        for (xj, hj) in neighbors {
            for c in 0..n {
                s[c] += (xj[c] - hj[c]) - (x[c] - h[c]);
            }
        }
        let mut u = 0.0;
        for c in 0..n {
            u += self.k[c] * s[c];
        }
        u
    }

    /// x(k+1) = A x(k) + B u.
    pub fn advance(&self, x: &State, u: f64) -> State {
        affine(&self.a, &self.b, x, u, self.dim)
    }
}

/// One consensus step of agent i: eqs. (1), (2).
pub fn step<'a>(
    law: &Law,
    x: &State,
    h: &State,
    neighbors: impl Iterator<Item = (&'a State, &'a State)>,
) -> State {
    let u = law.input(x, h, neighbors);
    law.advance(x, u)
}

/// x(k+1) = M x(k) + B·u for a row-major MAX_DIM×MAX_DIM block M (rows, then
/// columns ascending; the one matrix-vector product of the step law).
pub(crate) fn affine(m: &Block, b: &State, x: &State, u: f64, dim: usize) -> State {
    let mut out = [0.0f64; MAX_DIM];
    for r in 0..dim {
        let mut acc = 0.0;
        for c in 0..dim {
            acc += m[r * MAX_DIM + c] * x[c];
        }
        out[r] = acc + b[r] * u;
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The paper's 2-state agent: A = [[a00, 1], [0, 1]], B = [0; 1], K = k.
    pub(crate) fn law_with(a00: f64, k: [f64; 2]) -> Law {
        let mut a = [0.0; MAX_DIM * MAX_DIM];
        a[0] = a00;
        a[1] = 1.0;
        a[MAX_DIM + 1] = 1.0;
        let mut b = [0.0; MAX_DIM];
        b[1] = 1.0;
        let mut kk = [0.0; MAX_DIM];
        kk[..2].copy_from_slice(&k);
        Law {
            dim: 2,
            a,
            b,
            k: kk,
        }
    }

    fn law() -> Law {
        law_with(1.0, [0.0157, 0.1826])
    }

    /// A state from its first entries.
    pub(crate) fn s(v: &[f64]) -> State {
        let mut x = [0.0; MAX_DIM];
        x[..v.len()].copy_from_slice(v);
        x
    }

    #[test]
    fn double_integrator_step_by_hand() {
        let l = law();
        let x = s(&[1.0, 2.0]);
        let (x1, x2) = (s(&[3.0, 2.0]), s(&[1.0, 5.0]));
        let z = s(&[]);
        let next = step(&l, &x, &z, [(&x1, &z), (&x2, &z)].into_iter());
        // Σ (x_j − x_i) = (2, 0) + (0, 3) = (2, 3); u = 0.0157·2 + 0.1826·3.
        let u = 0.0157 * 2.0 + 0.1826 * 3.0;
        assert_eq!(next[0], 1.0 + 2.0);
        assert_eq!(next[1], 2.0 + u);
        assert!(next[2..].iter().all(|&v| v == 0.0));
    }

    #[test]
    fn offsets_shift_the_consensus() {
        let l = law();
        // Two agents already in formation (x − h equal): u = 0.
        let (x, h) = (s(&[5.0, 1.0]), s(&[5.0, 0.0]));
        let (xj, hj) = (s(&[0.0, 1.0]), s(&[0.0, 0.0]));
        assert_eq!(l.input(&x, &h, [(&xj, &hj)].into_iter()), 0.0);
    }
}
