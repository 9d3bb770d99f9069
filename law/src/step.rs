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

    /// A bound, component by component, on how far [`Law::advance`]`(x, u)`
    /// as computed can be from A x + B u in exact arithmetic: each component is
    /// a sum of dim + 1 products, so its error is at most γ_{dim+1} (Σ_c |a_rc|
    /// |x_c| + |b_r| |u|), γ_m = m·u/(1 − m·u) with u = 2⁻⁵³ the unit round-off
    /// (Higham, *Accuracy and Stability of Numerical Algorithms*, §3.1). What
    /// two evaluations at the same x can differ by beyond B·(their inputs'
    /// difference) is at most the sum of their bounds.
    pub fn advance_error(&self, x: &State, u: f64) -> State {
        let n = self.dim;
        let unit = f64::EPSILON / 2.0;
        let m = (n + 1) as f64;
        let gamma = m * unit / (1.0 - m * unit);
        let mut out = [0.0f64; MAX_DIM];
        for r in 0..n {
            let mut acc = 0.0;
            for c in 0..n {
                acc += (self.a[r * MAX_DIM + c] * x[c]).abs();
            }
            // The bound itself rounded up a little (it is computed in floating
            // point too).
            out[r] = gamma * (acc + (self.b[r] * u).abs()) * (1.0 + 4.0 * f64::EPSILON);
        }
        out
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

    /// Σ a_i b_i to about 2⁻¹⁰⁶ relative: error-free products (fused
    /// multiply-add) and sums (Knuth's TwoSum), carried in two doubles.
    fn exact_dot(terms: &[(f64, f64)]) -> f64 {
        let (mut hi, mut lo) = (0.0f64, 0.0f64);
        for &(a, b) in terms {
            let p = a * b;
            let pe = a.mul_add(b, -p);
            let s = hi + p;
            let bb = s - hi;
            let se = (hi - (s - bb)) + (p - bb);
            hi = s;
            lo += se + pe;
        }
        hi + lo
    }

    #[test]
    fn the_advance_error_bounds_the_round_off_at_every_scale() {
        // Seeded states from 1 to 10¹⁸, with inputs small beside them and large.
        let mut seed = 0x2545_F491_4F6C_DD1Du64;
        let mut unit = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let law = law_with(1.07, [0.0476, 0.2036]);
        let mut tight = 0.0f64;
        for case in 0..20_000 {
            let scale = 10f64.powi(case % 19);
            let x = s(&[scale * unit(), scale * 1e-3 * unit()]);
            let u = unit() * 10f64.powi(case % 7 - 3);
            let got = law.advance(&x, u);
            let bound = law.advance_error(&x, u);
            for r in 0..2 {
                let terms: Vec<(f64, f64)> = (0..2)
                    .map(|c| (law.a[r * MAX_DIM + c], x[c]))
                    .chain(std::iter::once((law.b[r], u)))
                    .collect();
                let err = (got[r] - exact_dot(&terms)).abs();
                assert!(
                    err <= bound[r],
                    "x = {x:?}, u = {u}, row {r}: {err} > {}",
                    bound[r]
                );
                if bound[r] > 0.0 {
                    tight = tight.max(err / bound[r]);
                }
            }
        }
        // Not a bound so loose it says nothing: the worst case comes within a
        // factor of ten of it.
        assert!(tight > 0.1, "the worst error was {tight} of its bound");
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
