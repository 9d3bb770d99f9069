//! The Cheeger (isoperimetric) constant h(G) by exhaustive search, and the paper's
//! bounds that tie it to the spectrum (eqs. 12, 13).

use crate::error::{Error, Result};
use crate::graph::Graph;
use serde::Serialize;

/// Largest graph for which [`cheeger`] enumerates subsets (2^24 ≈ 1.7e7 of them).
pub const CHEEGER_MAX_N: usize = 24;

/// h(G) = min |∂X|/|X| over nonempty X with |X| ≤ n/2, with one minimising set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cheeger {
    /// h(G).
    pub h: f64,
    /// |∂X| of the minimiser.
    pub boundary: usize,
    /// A minimising set X, ascending.
    pub set: Vec<usize>,
}

/// Exact Cheeger constant, enumerating subsets in Gray-code order so that each step
/// updates |∂X| in O(1) from the toggled node's neighbours inside X.
pub fn cheeger(g: &Graph) -> Result<Cheeger> {
    let n = g.n();
    if n > CHEEGER_MAX_N {
        return Err(Error::CheegerTooLarge {
            n,
            max: CHEEGER_MAX_N,
        });
    }
    if n < 2 {
        return Err(Error::TooFewNodes {
            n,
            min: 2,
            what: "a Cheeger constant",
        });
    }
    let adj: Vec<u32> = (0..n)
        .map(|v| g.neighbors(v).iter().fold(0u32, |m, &w| m | (1 << w)))
        .collect();
    let (mut x, mut size, mut boundary) = (0u32, 0usize, 0i64);
    // Best ratio as a fraction b/s, compared by cross-multiplication (exact).
    let (mut best_b, mut best_s, mut best_x) = (i64::MAX, 1i64, 0u32);
    for step in 1u64..(1u64 << n) {
        let v = step.trailing_zeros() as usize;
        let inside = (adj[v] & x).count_ones() as i64;
        let deg = adj[v].count_ones() as i64;
        if x & (1 << v) == 0 {
            x |= 1 << v;
            size += 1;
            boundary += deg - 2 * inside;
        } else {
            x &= !(1 << v);
            size -= 1;
            boundary -= deg - 2 * inside;
        }
        if size >= 1 && 2 * size <= n && boundary * best_s < best_b * size as i64 {
            best_b = boundary;
            best_s = size as i64;
            best_x = x;
        }
    }
    Ok(Cheeger {
        h: best_b as f64 / best_s as f64,
        boundary: best_b as usize,
        set: (0..n).filter(|&v| best_x & (1 << v) != 0).collect(),
    })
}

/// Eq. (12), lower side: λ2 ≥ h²/(2d), d the largest degree.
pub fn lambda2_lower_bound(h: f64, d: usize) -> f64 {
    h * h / (2.0 * d as f64)
}

/// Eq. (12), upper side: λ2 ≤ 2h.
pub fn lambda2_upper_bound(h: f64) -> f64 {
    2.0 * h
}

/// Eq. (13): λ2/λN ≥ h²/(4d²).
pub fn eigenratio_lower_bound(h: f64, d: usize) -> f64 {
    h * h / (4.0 * (d * d) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{self, RegularMethod};
    use crate::rng::Rng;
    use crate::spectrum::{Method, laplacian_spectrum};

    #[test]
    fn known_values() {
        // Cycle C_n: cutting an arc of n/2 nodes costs 2 edges: h = 2/(n/2).
        assert_eq!(cheeger(&generate::cycle(10).unwrap()).unwrap().h, 0.4);
        // K_n: |X|(n − |X|)/|X| minimised at |X| = n/2.
        assert_eq!(cheeger(&generate::complete(8).unwrap()).unwrap().h, 4.0);
        // Petersen: h = 1 (a 5-cycle has 5 spokes leaving it).
        assert_eq!(cheeger(&generate::petersen()).unwrap().h, 1.0);
        assert!(cheeger(&generate::cycle(25).unwrap()).is_err());
    }

    #[test]
    fn minimiser_is_consistent() {
        let g = generate::random_regular(14, 3, 9, RegularMethod::Auto).unwrap();
        let c = cheeger(&g).unwrap();
        let inside = |v: usize| c.set.contains(&v);
        let cut = g
            .edges()
            .iter()
            .filter(|(i, j)| inside(*i) != inside(*j))
            .count();
        assert_eq!(cut, c.boundary);
        assert!((c.h - cut as f64 / c.set.len() as f64).abs() < 1e-15);
        assert!(2 * c.set.len() <= g.n());
    }

    #[test]
    fn cheeger_inequalities_hold_on_random_small_graphs() {
        let mut rng = Rng::new(77);
        let mut checked = 0;
        for trial in 0..200u64 {
            let n = 6 + rng.index(11);
            // Half random regular, half Erdős–Rényi (non-regular).
            let g = if trial % 2 == 0 {
                let d = 3 + rng.index(3);
                if (n * d) % 2 == 1 || d >= n {
                    continue;
                }
                generate::random_regular(n, d, trial, RegularMethod::Auto).unwrap()
            } else {
                let mut e = Vec::new();
                for i in 0..n {
                    for j in i + 1..n {
                        if rng.unit() < 0.4 {
                            e.push((i, j));
                        }
                    }
                }
                Graph::from_edges(n, &e).unwrap()
            };
            if g.check_connected().is_err() {
                continue;
            }
            let s = laplacian_spectrum(&g, Method::Dense, false).unwrap();
            let h = cheeger(&g).unwrap().h;
            let d = g.max_degree();
            assert!(
                lambda2_lower_bound(h, d) <= s.lo + 1e-12,
                "eq 12 low, trial {trial}"
            );
            assert!(
                s.lo <= lambda2_upper_bound(h) + 1e-12,
                "eq 12 high, trial {trial}"
            );
            assert!(
                eigenratio_lower_bound(h, d) <= s.eigenratio() + 1e-12,
                "eq 13, trial {trial}"
            );
            checked += 1;
        }
        assert!(checked > 120, "only {checked} graphs checked");
    }
}
