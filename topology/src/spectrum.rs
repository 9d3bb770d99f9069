//! Laplacian L = D − A, grounded Laplacians L̄(S), their spectra and eigenratios.
//!
//! Two paths give the same numbers (checked against each other to 1e-9 in the
//! tests): the dense symmetric eigen-decomposition (every eigenvalue, sorted
//! ascending — nalgebra returns them unsorted), and Lanczos on the sparse matrix for
//! the extremes only (see [`crate::lanczos`]). `Method::Auto` uses the dense one up
//! to [`DENSE_MAX_N`] nodes.

use crate::error::{Error, Result};
use crate::graph::{Graph, GroundSet};
use crate::lanczos::{self, LaplacianOperator};
use nalgebra::DMatrix;
use serde::Serialize;

/// Largest node count for which `Method::Auto` uses the dense eigen-decomposition.
pub const DENSE_MAX_N: usize = 500;

/// Two extremes closer than this (relative) make an eigenratio of exactly 1, so
/// that the complete graph gives δ = ∞ rather than 1e15.
pub const EQUAL_EXTREMES_TOL: f64 = 1e-9;

/// How spectra are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Dense up to [`DENSE_MAX_N`] nodes, sparse Lanczos above.
    #[default]
    Auto,
    /// Dense symmetric eigen-decomposition (every eigenvalue).
    Dense,
    /// Lanczos on the sparse matrix (extremes only).
    Sparse,
}

impl Method {
    /// Every method with its name, as the command line, the JSON reports and the
    /// Python package spell it.
    pub const NAMES: [(&'static str, Method); 3] = [
        ("auto", Method::Auto),
        ("dense", Method::Dense),
        ("sparse", Method::Sparse),
    ];

    /// The method called `name`; an unknown name is an error listing the known.
    pub fn from_name(name: &str) -> Result<Method> {
        crate::error::by_name("spectrum method", &Self::NAMES, name)
    }

    fn dense_for(self, n: usize) -> bool {
        match self {
            Method::Auto => n <= DENSE_MAX_N,
            Method::Dense => true,
            Method::Sparse => false,
        }
    }
}

/// The Laplacian L = D − A as a dense matrix.
pub fn laplacian(g: &Graph) -> DMatrix<f64> {
    let n = g.n();
    let mut l = DMatrix::zeros(n, n);
    for v in 0..n {
        l[(v, v)] = g.degree(v) as f64;
        for &w in g.neighbors(v) {
            l[(v, w)] = -1.0;
        }
    }
    l
}

/// The grounded Laplacian L̄(S): L with the rows and columns of S deleted. Row i of
/// the result is the i-th node not in S, ascending.
pub fn grounded_laplacian(g: &Graph, s: &GroundSet) -> DMatrix<f64> {
    let keep: Vec<usize> = (0..g.n()).filter(|&v| !s.contains(v)).collect();
    let l = laplacian(g);
    l.select_rows(keep.iter()).select_columns(keep.iter())
}

/// The largest matrix the dense solver takes: 10,000 rows is 800 MB of matrix
/// and minutes of work; above it a dense request (`--method dense`, every
/// eigenvalue) is refused by name instead of exhausting memory.
pub const DENSE_LIMIT: usize = 10_000;

/// Every eigenvalue of the `rows`-row matrix `build` makes, by the dense solver,
/// refused above [`DENSE_LIMIT`] rows before anything is allocated.
fn dense(rows: usize, build: impl FnOnce() -> DMatrix<f64>) -> Result<Vec<f64>> {
    if rows > DENSE_LIMIT {
        return Err(Error::InvalidArgument(format!(
            "the dense eigensolver on {rows} rows would hold a {rows}×{rows} matrix; it takes \
             up to {DENSE_LIMIT} rows (the sparse method gives λ2 and λN of larger graphs, \
             without the list of every eigenvalue)"
        )));
    }
    Ok(sorted_eigenvalues(build()))
}

/// All eigenvalues of a symmetric matrix, ascending.
pub fn sorted_eigenvalues(m: DMatrix<f64>) -> Vec<f64> {
    let mut v: Vec<f64> = m.symmetric_eigenvalues().iter().copied().collect();
    v.sort_by(f64::total_cmp);
    v
}

/// The sparse operator of L̄(S) (of L when S is empty), rows in ascending node order.
pub fn laplacian_operator(g: &Graph, s: &GroundSet) -> LaplacianOperator {
    let n = g.n();
    let kept: Vec<usize> = (0..n).filter(|&v| !s.contains(v)).collect();
    let mut index = vec![u32::MAX; n];
    for (k, &v) in kept.iter().enumerate() {
        index[v] = k as u32;
    }
    let diag = kept.iter().map(|&v| g.degree(v) as f64).collect();
    let rows = kept.iter().map(|&v| {
        g.neighbors(v)
            .iter()
            .filter(|&&w| index[w] != u32::MAX)
            .map(|&w| index[w])
            .collect::<Vec<u32>>()
    });
    LaplacianOperator::new(diag, rows)
}

/// The eigenvalues that matter for consensus, of L (leaderless) or L̄(S) (grounded).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spectrum {
    /// λ2 for L, λ̄1 for L̄(S): the lower end of the interval a gain must cover.
    pub lo: f64,
    /// λN for L, λ̄max for L̄(S).
    pub hi: f64,
    /// Every eigenvalue ascending, when the dense path ran (for L it includes λ1 = 0).
    pub eigenvalues: Option<Vec<f64>>,
    /// Which path computed `lo` and `hi`.
    pub method: Method,
}

impl Spectrum {
    /// Eigenratio r = lo/hi, exactly 1 when the extremes agree to round-off.
    pub fn eigenratio(&self) -> f64 {
        ratio(self.lo, self.hi)
    }

    /// δ(r) = (1 + r)/(1 − r), ∞ when r = 1.
    pub fn delta(&self) -> f64 {
        crate::consensus::delta(self.eigenratio())
    }

    /// The eigenvalues a gain acts on: L's λ2..λN (λ1 = 0 dropped) or all of L̄(S).
    /// `None` when only the extremes are known.
    pub fn modes(&self, leaderless: bool) -> Option<&[f64]> {
        self.eigenvalues
            .as_deref()
            .map(|e| if leaderless { &e[1..] } else { e })
    }
}

/// Eigenratio lo/hi with the round-off snap to 1.
pub fn ratio(lo: f64, hi: f64) -> f64 {
    if (hi - lo).abs() <= EQUAL_EXTREMES_TOL * hi.abs() {
        1.0
    } else {
        lo / hi
    }
}

/// Spectrum of the Laplacian: λ2 and λN by `method`; every eigenvalue too when the
/// dense path runs or `all` asks for it. A disconnected graph is an error.
pub fn laplacian_spectrum(g: &Graph, method: Method, all: bool) -> Result<Spectrum> {
    if g.n() < 2 {
        return Err(Error::TooFewNodes {
            n: g.n(),
            min: 2,
            what: "an eigenratio",
        });
    }
    g.check_connected()?;
    if method.dense_for(g.n()) {
        let e = dense(g.n(), || laplacian(g))?;
        return Ok(Spectrum {
            lo: e[1],
            hi: e[e.len() - 1],
            eigenvalues: Some(e),
            method: Method::Dense,
        });
    }
    // The list first: a request too large for it is refused before any work.
    let eigenvalues = all.then(|| dense(g.n(), || laplacian(g))).transpose()?;
    let x = lanczos::extremes(
        &laplacian_operator(g, &GroundSet::default()),
        true,
        lanczos::DEFAULT_TOL,
    )?;
    Ok(Spectrum {
        lo: x.min,
        hi: x.max,
        eigenvalues,
        method: Method::Sparse,
    })
}

/// Spectrum of the grounded Laplacian L̄(S): λ̄1 and λ̄max by `method`; every
/// eigenvalue too when the dense path runs or `all` asks for it. The graph must be connected, so that L̄(S) is positive
/// definite.
pub fn grounded_spectrum(g: &Graph, s: &GroundSet, method: Method, all: bool) -> Result<Spectrum> {
    g.check_connected()?;
    if s.is_empty() {
        return Err(Error::InvalidGroundSet("no node is grounded".into()));
    }
    let m = g.n() - s.len();
    if method.dense_for(m) || m < 3 {
        let e = dense(m, || grounded_laplacian(g, s))?;
        return Ok(Spectrum {
            lo: e[0],
            hi: e[e.len() - 1],
            eigenvalues: Some(e),
            method: Method::Dense,
        });
    }
    let eigenvalues = all
        .then(|| dense(m, || grounded_laplacian(g, s)))
        .transpose()?;
    let x = lanczos::extremes(&laplacian_operator(g, s), false, lanczos::DEFAULT_TOL)?;
    Ok(Spectrum {
        lo: x.min,
        hi: x.max,
        eigenvalues,
        method: Method::Sparse,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dense_request_too_large_is_refused_before_allocating() {
        let g = crate::generate::cycle(DENSE_LIMIT + 2).expect("cycle");
        for e in [
            laplacian_spectrum(&g, Method::Dense, false).expect_err("dense"),
            laplacian_spectrum(&g, Method::Sparse, true).expect_err("all"),
            grounded_spectrum(
                &g,
                &GroundSet::new(g.n(), &[0]).expect("set"),
                Method::Sparse,
                true,
            )
            .expect_err("all grounded"),
        ] {
            assert!(e.to_string().contains("up to 10000 rows"), "{e}");
        }
    }

    #[test]
    fn method_names_are_the_json_names() {
        for (name, m) in Method::NAMES {
            assert_eq!(
                serde_json::to_string(&m).expect("serialise"),
                format!("\"{name}\"")
            );
            assert_eq!(Method::from_name(name), Ok(m));
        }
        let e = Method::from_name("Dense").expect_err("case matters");
        assert!(e.to_string().contains("auto, dense, sparse"), "{e}");
    }
    use crate::generate::{self, RegularMethod};
    use std::f64::consts::PI;

    fn close(a: &[f64], b: &[f64], tol: f64) {
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(b) {
            assert!((x - y).abs() < tol, "{a:?} vs {b:?}");
        }
    }

    fn ground(g: &Graph, nodes: &[usize]) -> GroundSet {
        GroundSet::new(g.n(), nodes).unwrap()
    }

    #[test]
    fn paper_four_node_example() {
        // Section 3 remark: L has {0,1,3,4}; grounding node 0 (the paper's node 1) gives {1,1,3}.
        let g = Graph::from_edges(4, &[(0, 1), (0, 2), (0, 3), (1, 3)]).unwrap();
        let s = laplacian_spectrum(&g, Method::Dense, true).unwrap();
        close(
            s.eigenvalues.as_deref().unwrap(),
            &[0.0, 1.0, 3.0, 4.0],
            1e-12,
        );
        let gs = grounded_spectrum(&g, &ground(&g, &[0]), Method::Dense, true).unwrap();
        close(gs.eigenvalues.as_deref().unwrap(), &[1.0, 1.0, 3.0], 1e-12);
        assert!((s.lo - gs.lo).abs() < 1e-12, "λ2 = λ̄1 here");
    }

    #[test]
    fn petersen() {
        let g = generate::petersen();
        let s = laplacian_spectrum(&g, Method::Dense, true).unwrap();
        let mut want = vec![0.0];
        want.extend([2.0; 5]);
        want.extend([5.0; 4]);
        close(s.eigenvalues.as_deref().unwrap(), &want, 1e-12);
        let gs = grounded_spectrum(&g, &ground(&g, &[3]), Method::Dense, false).unwrap();
        assert!((gs.lo - (2.0 - 3f64.sqrt())).abs() < 1e-12, "{}", gs.lo);
        let sp = laplacian_spectrum(&g, Method::Sparse, false).unwrap();
        assert!(
            (sp.lo - 2.0).abs() < 1e-10 && (sp.hi - 5.0).abs() < 1e-10,
            "{sp:?}"
        );
        let gsp = grounded_spectrum(&g, &ground(&g, &[3]), Method::Sparse, false).unwrap();
        assert!((gsp.lo - (2.0 - 3f64.sqrt())).abs() < 1e-10, "{gsp:?}");
    }

    #[test]
    fn cycle_c10() {
        let g = generate::cycle(10).unwrap();
        let s = laplacian_spectrum(&g, Method::Dense, true).unwrap();
        let mut want: Vec<f64> = (0..10)
            .map(|k| 2.0 - 2.0 * (2.0 * PI * k as f64 / 10.0).cos())
            .collect();
        want.sort_by(f64::total_cmp);
        close(s.eigenvalues.as_deref().unwrap(), &want, 1e-12);
        // Grounding one node of C10 leaves the path P9 with both ends tied to ground:
        // eigenvalues 2 − 2cos(πk/10), k = 1..9.
        let gs = grounded_spectrum(&g, &ground(&g, &[0]), Method::Dense, true).unwrap();
        let want: Vec<f64> = (1..10)
            .map(|k| 2.0 - 2.0 * (PI * k as f64 / 10.0).cos())
            .collect();
        close(gs.eigenvalues.as_deref().unwrap(), &want, 1e-12);
    }

    #[test]
    fn complete_k8() {
        let g = generate::complete(8).unwrap();
        let s = laplacian_spectrum(&g, Method::Dense, false).unwrap();
        assert_eq!(s.eigenratio(), 1.0);
        assert_eq!(s.delta(), f64::INFINITY);
        let gs = grounded_spectrum(&g, &ground(&g, &[0]), Method::Dense, false).unwrap();
        assert!((gs.delta() - 9.0 / 7.0).abs() < 1e-12, "{}", gs.delta());
        let sp = laplacian_spectrum(&g, Method::Sparse, false).unwrap();
        assert_eq!(sp.delta(), f64::INFINITY);
    }

    #[test]
    fn disconnected_is_an_error() {
        let g = Graph::from_edges(4, &[(0, 1), (2, 3)]).unwrap();
        let e = laplacian_spectrum(&g, Method::Auto, false).unwrap_err();
        assert!(e.to_string().starts_with("graph is disconnected: λ2 = 0"));
        assert!(grounded_spectrum(&g, &ground(&g, &[0]), Method::Auto, false).is_err());
    }

    #[test]
    fn sorted_and_interlaced() {
        let g = generate::random_regular(40, 5, 3, RegularMethod::Auto).unwrap();
        let e = laplacian_spectrum(&g, Method::Dense, true)
            .unwrap()
            .eigenvalues
            .unwrap();
        assert!(e.windows(2).all(|w| w[0] <= w[1]));
        assert!(e[0].abs() < 1e-12);
        let ge = grounded_spectrum(&g, &ground(&g, &[7]), Method::Dense, true)
            .unwrap()
            .eigenvalues
            .unwrap();
        // Cauchy interlacing: λ_i ≤ λ̄_i ≤ λ_{i+1}.
        for i in 0..ge.len() {
            assert!(e[i] <= ge[i] + 1e-12 && ge[i] <= e[i + 1] + 1e-12);
        }
    }

    #[test]
    fn sparse_matches_dense_on_many_graphs() {
        let mut worst = 0.0f64;
        for (n, d) in [
            (30, 3),
            (60, 4),
            (100, 6),
            (151, 4),
            (200, 8),
            (400, 3),
            (333, 6),
        ] {
            for seed in 0..6u64 {
                let g = generate::random_regular(n, d, seed, RegularMethod::Auto).unwrap();
                let dense = laplacian_spectrum(&g, Method::Dense, false).unwrap();
                let sparse = laplacian_spectrum(&g, Method::Sparse, false).unwrap();
                worst = worst
                    .max((dense.lo - sparse.lo).abs())
                    .max((dense.hi - sparse.hi).abs());
                let mut s = vec![(seed as usize * 7) % n];
                if seed % 2 == 1 {
                    s.push((seed as usize * 13 + 1) % n);
                    s.dedup();
                }
                let set = ground(&g, &s);
                let gd = grounded_spectrum(&g, &set, Method::Dense, false).unwrap();
                let gsp = grounded_spectrum(&g, &set, Method::Sparse, false).unwrap();
                worst = worst
                    .max((gd.lo - gsp.lo).abs())
                    .max((gd.hi - gsp.hi).abs());
            }
        }
        assert!(worst < 1e-9, "worst difference {worst:e}");
    }
}
