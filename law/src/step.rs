//! The step law, once. Runners do not call it directly: [`crate::AgentStepper`]
//! does, for the agent process, the reference simulator and the defender alike,
//! so their trajectories are equal bit for bit.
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's 2-state agent: A = [[a00, 1], [0, 1]], B = [0; 1], K = k.
    pub(super) fn law_with(a00: f64, k: [f64; 2]) -> Law {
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
    pub(super) fn s(v: &[f64]) -> State {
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

/// How an agent computes its next state: the consensus law, or one of the paper's
/// grounding modes (section 2.2), or the law plus a disturbance (section 6.1).
// Fixed-size and Copy on purpose: no heap in the step loop; Ā is the large variant.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// Eqs. (1), (2).
    Law,
    /// Mode 1: x_i(k) = c from the attack on (the state published for k0 + 1 and
    /// after is `c`; with c = x_i(k0), the state simply stops).
    Freeze {
        /// The frozen value.
        c: State,
    },
    /// Mode 2: u_i = 0, x_i(k+1) = Ā x_i(k).
    CutInput {
        /// Ā, row-major MAX_DIM×MAX_DIM block (A by default).
        abar: Block,
    },
    /// Mode 3: u_i = −K1 x_i + c1, so x_i(k+1) = (A − BK1) x_i(k) + B c1.
    Hijack {
        /// K1.
        k1: State,
        /// c1.
        c1: f64,
    },
    /// Not a grounding: the consensus law plus an additive input w.
    Disturb {
        /// w.
        w: f64,
    },
}

/// x(k+1) = M x(k) + B·u for a row-major MAX_DIM×MAX_DIM block M (rows, then
/// columns ascending; the one matrix-vector product of the step law).
fn affine(m: &Block, b: &State, x: &State, u: f64, dim: usize) -> State {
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

/// One step of agent i in `mode`. `Mode::Law` is exactly [`step`]: the same
/// operations in the same order, so an unattacked agent's bits do not depend on
/// which function computed them.
pub fn step_mode<'a>(
    law: &Law,
    mode: &Mode,
    x: &State,
    h: &State,
    neighbors: impl Iterator<Item = (&'a State, &'a State)>,
) -> State {
    match mode {
        Mode::Law => step(law, x, h, neighbors),
        Mode::Freeze { c } => *c,
        Mode::CutInput { abar } => affine(abar, &law.b, x, 0.0, law.dim),
        Mode::Hijack { k1, c1 } => {
            // u = −K1 x + c1, then x⁺ = A x + B u: the law's own advance, so the
            // grounded agent's arithmetic matches the paper's (A − BK1) x + B c1.
            let mut kx = 0.0;
            for c in 0..law.dim {
                kx += k1[c] * x[c];
            }
            law.advance(x, -kx + c1)
        }
        Mode::Disturb { w } => {
            let u = law.input(x, h, neighbors);
            law.advance(x, u + w)
        }
    }
}

#[cfg(test)]
mod mode_tests {
    use super::*;

    use super::tests::s;

    fn law() -> Law {
        super::tests::law_with(1.07, [0.0476, 0.2036])
    }

    #[test]
    fn law_mode_is_bit_identical_to_step() {
        let l = law();
        let (x, h) = (s(&[0.3, -1.7]), s(&[]));
        let nb = [s(&[1.1, 0.2]), s(&[-0.4, 2.5]), s(&[7.0, -3.0])];
        let z = s(&[]);
        let a = step(&l, &x, &h, nb.iter().map(|v| (v, &z)));
        let b = step_mode(&l, &Mode::Law, &x, &h, nb.iter().map(|v| (v, &z)));
        assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
    }

    #[test]
    fn freeze_and_cut_input_ignore_the_neighbours() {
        let l = law();
        let x = s(&[2.0, 1.0]);
        let z = s(&[]);
        let far = [s(&[100.0, 100.0])];
        let c = s(&[5.0, 0.0]);
        assert_eq!(
            step_mode(&l, &Mode::Freeze { c }, &x, &z, far.iter().map(|v| (v, &z))),
            c
        );
        // Cut input with Ā = A: x⁺ = A x exactly.
        let cut = step_mode(
            &l,
            &Mode::CutInput { abar: l.a },
            &x,
            &z,
            far.iter().map(|v| (v, &z)),
        );
        assert_eq!(cut[0], 1.07 * 2.0 + 1.0 * 1.0);
        assert_eq!(cut[1], 1.0);
    }

    #[test]
    fn hijack_converges_to_the_papers_set_point() {
        // Section 6.1's lead vehicle: A double integrator, K1 = K, c1 = 1:
        // c0 = (I − (A − BK1))⁻¹ B c1 = [c1/k1, 0].
        let mut l = law();
        l.a[0] = 1.0;
        let k1 = s(&[0.0157, 0.1826]);
        let mut x = s(&[3.0, -2.0]);
        let z = s(&[]);
        for _ in 0..5000 {
            x = step_mode(
                &l,
                &Mode::Hijack { k1, c1: 1.0 },
                &x,
                &z,
                std::iter::empty(),
            );
        }
        assert!((x[0] - 1.0 / 0.0157).abs() < 1e-6, "{x:?}");
        assert!(x[1].abs() < 1e-9);
    }

    #[test]
    fn disturbance_adds_to_the_input() {
        let l = law();
        let x = s(&[1.0, 2.0]);
        let z = s(&[]);
        let nb = [s(&[2.0, 2.0])];
        let base = step(&l, &x, &z, nb.iter().map(|v| (v, &z)));
        let dist = step_mode(
            &l,
            &Mode::Disturb { w: 0.5 },
            &x,
            &z,
            nb.iter().map(|v| (v, &z)),
        );
        assert_eq!(dist[0], base[0]);
        assert!((dist[1] - base[1] - 0.5).abs() < 1e-15);
    }
}
