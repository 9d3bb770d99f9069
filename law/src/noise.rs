//! Process and measurement noise as a pure function of (seed, agent, step):
//! the same bits in the agent process, the reference simulator and on every
//! host, whatever order the agents are computed in and whatever the platform's
//! C library rounds.
//!
//! The model (a scenario's `[noise]`): agent i steps
//! x_i(k+1) = A x_i(k) + B u_i(k) + w_i(k) and publishes y_i(k) = x_i(k) + v_i(k);
//! every controller reads published values only (the law's
//! u_i = K Σ_j ((y_j − h_j) − (y_i − h_i)), a hijacker's −K1 y_i + c1). A frozen
//! agent holds its state exactly (no w) and still publishes it through its
//! noisy sensor; a defensively grounded one publishes the relay the same way.
//!
//! The generator is counter-based: the standard normals of components 2p and
//! 2p + 1 for (seed, stream, agent, step) are Box–Muller's pair on two uniforms,
//! each a SplitMix64 chain over the key and p (Steele, Lea & Flood, "Fast
//! splittable pseudorandom number generators", OOPSLA 2014), and the
//! transcendental functions are the `libm` crate's, pure Rust, so no host's libc
//! can change a bit. w and v are
//! F ξ for a factor F of their covariance (F Fᵀ = Σ, fixed by the plan and
//! handed to every agent as bits).

// Index loops on purpose: the summation order is part of the bit contract.
#![allow(clippy::needless_range_loop)]

use crate::{Block, MAX_DIM, State};

/// The stream of process noise w.
const PROCESS: u64 = 0x7072_6f63; // "proc"
/// The stream of measurement noise v.
const MEASUREMENT: u64 = 0x6d65_6173; // "meas"

/// A run's noise: the seed and the factors of Σ_w and Σ_v.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    /// The seed every draw is keyed by.
    pub seed: u64,
    /// State dimension n.
    pub dim: usize,
    /// F_w, row-major MAX_DIM×MAX_DIM (Σ_w = F_w F_wᵀ); none: no process noise.
    pub process: Option<Block>,
    /// F_v (Σ_v = F_v F_vᵀ); none: no measurement noise, and what is published
    /// is the state itself, bit for bit.
    pub measurement: Option<Block>,
}

impl Noise {
    /// w_i(k): the process noise agent `agent` adds to its step from k.
    pub fn process(&self, agent: usize, k: u64) -> State {
        match &self.process {
            Some(f) => self.draw(f, PROCESS, agent, k),
            None => [0.0; MAX_DIM],
        }
    }

    /// v_i(k): the measurement noise on what agent `agent` publishes for step k.
    pub fn measurement(&self, agent: usize, k: u64) -> State {
        match &self.measurement {
            Some(f) => self.draw(f, MEASUREMENT, agent, k),
            None => [0.0; MAX_DIM],
        }
    }

    /// y_i(k) = x_i(k) + v_i(k): what the agent publishes for step k.
    pub fn publish(&self, agent: usize, k: u64, x: &State) -> State {
        let Some(f) = &self.measurement else {
            return *x;
        };
        let v = self.draw(f, MEASUREMENT, agent, k);
        let mut y = *x;
        for c in 0..self.dim {
            y[c] += v[c];
        }
        y
    }

    /// x⁺ + w_i(k): a step's result with the process noise added (none: x⁺
    /// itself, bit for bit).
    pub fn perturb(&self, agent: usize, k: u64, next: &State) -> State {
        let Some(f) = &self.process else {
            return *next;
        };
        let w = self.draw(f, PROCESS, agent, k);
        let mut out = *next;
        for c in 0..self.dim {
            out[c] += w[c];
        }
        out
    }

    /// F ξ with ξ standard normal, components keyed by (stream, agent, k, c).
    fn draw(&self, f: &Block, stream: u64, agent: usize, k: u64) -> State {
        let n = self.dim.min(MAX_DIM);
        let mut xi = [0.0f64; MAX_DIM];
        for (p, pair) in xi.chunks_mut(2).enumerate().take(n.div_ceil(2)) {
            let (z0, z1) = standard_normals(self.seed, stream, agent as u64, k, p as u64);
            pair[0] = z0;
            pair[1] = z1;
        }
        let mut out = [0.0f64; MAX_DIM];
        for r in 0..n {
            let mut acc = 0.0;
            for c in 0..n {
                acc += f[r * MAX_DIM + c] * xi[c];
            }
            out[r] = acc;
        }
        out
    }
}

/// SplitMix64's step: the golden-ratio increment, then its finaliser.
fn splitmix64(z: u64) -> u64 {
    let mut z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A uniform in (0, 1] from 53 bits of `h` (never 0: its logarithm is taken).
fn unit(h: u64) -> f64 {
    ((h >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Two independent standard normal draws, a pure function of their key (pair
/// p: components 2p and 2p + 1): Box–Muller, √(−2 ln u₁) (cos 2πu₂, sin 2πu₂),
/// with `libm`'s log and sincos (IEEE square root and products are correctly
/// rounded everywhere already).
pub fn standard_normals(seed: u64, stream: u64, agent: u64, k: u64, p: u64) -> (f64, f64) {
    let mut h = splitmix64(seed);
    for part in [stream, agent, k, p] {
        h = splitmix64(h ^ part);
    }
    let u1 = unit(splitmix64(h ^ 1));
    let u2 = unit(splitmix64(h ^ 2));
    let r = (-2.0 * libm::log(u1)).sqrt();
    let (s, c) = libm::sincos(std::f64::consts::TAU * u2);
    (r * c, r * s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Component c of a draw: one of its pair's two normals.
    fn normal(seed: u64, stream: u64, agent: u64, k: u64, c: u64) -> f64 {
        let (z0, z1) = standard_normals(seed, stream, agent, k, c / 2);
        if c.is_multiple_of(2) { z0 } else { z1 }
    }

    fn diag(sigma: f64) -> Option<Block> {
        let mut f = [0.0; MAX_DIM * MAX_DIM];
        for c in 0..2 {
            f[c * MAX_DIM + c] = sigma;
        }
        (sigma != 0.0).then_some(f)
    }

    fn noise(sw: f64, sv: f64) -> Noise {
        Noise {
            seed: 42,
            dim: 2,
            process: diag(sw),
            measurement: diag(sv),
        }
    }

    #[test]
    fn a_draw_is_a_function_of_its_key_alone() {
        // Pinned bits: a change to the generator changes every noisy run, and
        // must be a deliberate one. (The construction as documented, written
        // out independently in Python's integers and math, gives these bits.)
        let z = normal(1, PROCESS, 3, 17, 1);
        assert_eq!(z.to_bits(), normal(1, PROCESS, 3, 17, 1).to_bits());
        assert_eq!(
            z.to_bits(),
            0x3fdd_7777_0fd4_992e,
            "{z} = {:#x}",
            z.to_bits()
        );
        // Every part of the key changes it.
        for other in [
            normal(2, PROCESS, 3, 17, 1),
            normal(1, MEASUREMENT, 3, 17, 1),
            normal(1, PROCESS, 4, 17, 1),
            normal(1, PROCESS, 3, 18, 1),
            normal(1, PROCESS, 3, 17, 0),
        ] {
            assert_ne!(other.to_bits(), z.to_bits());
        }
    }

    #[test]
    fn draws_are_standard_normal_and_uncorrelated() {
        // 200,000 draws over agents and steps: mean, variance, kurtosis, the
        // tail beyond 3σ, and the correlation of neighbouring keys.
        let (mut s1, mut s2, mut s4, mut tail, mut cross, mut lag) =
            (0.0, 0.0, 0.0, 0u32, 0.0, 0.0);
        let m = 200_000u64;
        for j in 0..m {
            let (agent, k) = (j % 100, j / 100);
            let z = normal(7, PROCESS, agent, k, 0);
            let z1 = normal(7, PROCESS, agent, k, 1);
            let zk = normal(7, PROCESS, agent, k + 1, 0);
            s1 += z;
            s2 += z * z;
            s4 += z * z * z * z;
            cross += z * z1;
            lag += z * zk;
            if z.abs() > 3.0 {
                tail += 1;
            }
        }
        let m = m as f64;
        // Standard errors: mean 1/√m ≈ 0.0022, variance √(2/m) ≈ 0.0032,
        // fourth moment √(96/m) ≈ 0.022; bounds at about five of them.
        assert!((s1 / m).abs() < 0.012, "mean {}", s1 / m);
        assert!((s2 / m - 1.0).abs() < 0.016, "variance {}", s2 / m);
        assert!((s4 / m - 3.0).abs() < 0.11, "fourth moment {}", s4 / m);
        assert!(
            (cross / m).abs() < 0.012,
            "components correlated: {}",
            cross / m
        );
        assert!((lag / m).abs() < 0.012, "steps correlated: {}", lag / m);
        // P(|z| > 3) = 0.0026998: 540 expected, σ ≈ 23.
        assert!((430..=650).contains(&tail), "{tail} beyond 3σ");
    }

    #[test]
    fn the_factors_shape_the_draws_and_publishing_adds_v() {
        let n = noise(0.5, 0.0);
        let w = n.process(3, 9);
        let xi0 = normal(42, PROCESS, 3, 9, 0);
        assert_eq!(w[0], 0.5 * xi0);
        assert!(w[2..].iter().all(|&v| v == 0.0));
        assert_eq!(n.perturb(3, 9, &[1.0; MAX_DIM])[0], 1.0 + w[0]);
        // No measurement noise: what is published is the state, bit for bit
        // (a negative zero too, which adding a zero would turn positive).
        let x = [1.5, -0.0, 0.0, 0.0, 0.0, 0.0];
        let same = n.publish(3, 9, &x);
        assert_eq!(same.map(f64::to_bits), x.map(f64::to_bits));
        assert_eq!(
            noise(0.0, 1e-3).perturb(3, 9, &x).map(f64::to_bits),
            x.map(f64::to_bits)
        );
        let noisy = noise(0.0, 1e-3).publish(3, 9, &x);
        assert_ne!(noisy, x);
        assert!((noisy[0] - x[0]).abs() < 1e-2);
    }
}
