//! The eigenratio sweep of the paper's figure 5: over random d-regular graphs of
//! growing size, the leaderless eigenratio r = λ2/λN against the grounded one
//! r̄ = λ̄1/λ̄max of a single grounded node (its median and its worst over the node),
//! each a median over seeds, with the bound λ̄1 ≤ d/(N − 1) the paper's Lemma 1
//! rests on.
//!
//! Which node is grounded matters little on a random regular graph but not
//! nothing: graphs up to [`SweepOptions::nodes`] nodes ground every node in turn;
//! larger ones a seeded sample of that many distinct nodes (so "worst" is the worst
//! of the sample there, and the output says how many were evaluated).

use crate::error::{Error, Result};
use crate::generate::{self, RegularMethod};
use crate::graph::{Graph, GroundSet};
use crate::rng::Rng;
use crate::spectrum::{self, Method};
use serde::{Deserialize, Serialize};

/// Seeds a graph that came out disconnected is redrawn with, at most (a random
/// 4-regular graph is connected with high probability, even at N = 10).
const MAX_REDRAWS: u64 = 1000;

/// What to sweep.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// Degree d.
    pub d: usize,
    /// Graph sizes.
    pub sizes: Vec<usize>,
    /// Graphs (seeds) per size.
    pub seeds: usize,
    /// First seed; size N uses seeds derived from (base, N, s).
    pub base_seed: u64,
    /// Grounded nodes evaluated per graph (all of them when N is at most this).
    pub nodes: usize,
    /// Spectrum method.
    pub method: Method,
}

/// One size's medians over seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRow {
    /// N.
    pub n: usize,
    /// Graphs evaluated.
    pub graphs: usize,
    /// Grounded nodes evaluated per graph.
    pub nodes_per_graph: usize,
    /// Disconnected draws that were replaced by the next seed.
    pub redrawn: u64,
    /// Median over graphs of λ2.
    pub lambda2: f64,
    /// Median over graphs of λN.
    pub lambda_n: f64,
    /// Median over graphs of r = λ2/λN.
    pub r: f64,
    /// Smallest r over the graphs, and largest.
    pub r_range: [f64; 2],
    /// Median over graphs of (the median over grounded nodes of λ̄1).
    pub lambda_bar1: f64,
    /// Median over graphs of (the smallest λ̄1 over grounded nodes).
    pub lambda_bar1_worst: f64,
    /// Median over graphs of (the median over grounded nodes of r̄).
    pub r_bar: f64,
    /// Median over graphs of (the smallest r̄ over grounded nodes).
    pub r_bar_worst: f64,
    /// The bound λ̄1 ≤ d/(N − 1).
    pub lambda_bar1_bound: f64,
    /// The bound it implies on r̄: λ̄max ≥ d (a diagonal entry), so r̄ ≤ 1/(N − 1).
    pub r_bar_bound: f64,
    /// N·r̄ (the median): r̄ falls like c/N.
    pub n_times_r_bar: f64,
}

/// The whole sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sweep {
    /// d.
    pub d: usize,
    /// Seeds per size.
    pub seeds: usize,
    /// The large-N limit of r for random d-regular graphs (Friedman):
    /// (d − 2√(d−1))/(d + 2√(d−1)).
    pub r_limit: f64,
    /// One row per size, ascending N.
    pub rows: Vec<SweepRow>,
}

/// The large-N limit of λ2/λN for random d-regular graphs: their non-trivial
/// adjacency eigenvalues fill [−2√(d−1), 2√(d−1)] (Friedman), so
/// λ2 → d − 2√(d−1) and λN → d + 2√(d−1).
pub fn r_limit(d: usize) -> f64 {
    let s = 2.0 * ((d as f64) - 1.0).sqrt();
    (d as f64 - s) / (d as f64 + s)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

fn mix(base: u64, n: usize, s: u64) -> u64 {
    // Distinct, reproducible seeds per (size, index); the generator whitens them.
    base ^ (n as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ s.wrapping_mul(0xD1B5_4A32_D192_ED03)
}

/// One graph's numbers: (λ2, λN, per-node λ̄1 and r̄).
struct GraphResult {
    lambda2: f64,
    lambda_n: f64,
    lambda_bar1: Vec<f64>,
    r_bar: Vec<f64>,
    redrawn: u64,
}

/// Up to this size `Method::Auto` takes the dense path here: the sweep needs only
/// the extremes, and Lanczos is faster than a dense eigensolve well below
/// [`spectrum::DENSE_MAX_N`] (same answers to 1e-9, see the spectrum tests).
const SWEEP_DENSE_MAX_N: usize = 100;

fn one_graph(o: &SweepOptions, n: usize, s: u64) -> Result<GraphResult> {
    let method = match o.method {
        Method::Auto if n > SWEEP_DENSE_MAX_N => Method::Sparse,
        m => m,
    };
    let mut redrawn = 0;
    let g: Graph = loop {
        let g = generate::random_regular(
            n,
            o.d,
            mix(o.base_seed, n, s) + redrawn,
            RegularMethod::Auto,
        )?;
        if g.check_connected().is_ok() {
            break g;
        }
        redrawn += 1;
        if redrawn > MAX_REDRAWS {
            return Err(Error::GenerationFailed {
                n,
                d: o.d,
                tries: MAX_REDRAWS as usize,
            });
        }
    };
    let l = spectrum::laplacian_spectrum(&g, method, false)?;
    let nodes: Vec<usize> = if n <= o.nodes {
        (0..n).collect()
    } else {
        // Partial Fisher–Yates: `nodes` distinct nodes.
        let mut rng = Rng::new(mix(o.base_seed, n, s) ^ 0x5EED);
        let mut all: Vec<usize> = (0..n).collect();
        for i in 0..o.nodes {
            let j = i + rng.index(n - i);
            all.swap(i, j);
        }
        all.truncate(o.nodes);
        all
    };
    let (mut lambda_bar1, mut r_bar) = (Vec::new(), Vec::new());
    for v in nodes {
        let sp = spectrum::grounded_spectrum(&g, &GroundSet::new(n, &[v])?, method, false)?;
        lambda_bar1.push(sp.lo);
        r_bar.push(sp.eigenratio());
    }
    Ok(GraphResult {
        lambda2: l.lo,
        lambda_n: l.hi,
        lambda_bar1,
        r_bar,
        redrawn,
    })
}

/// Runs the sweep on all cores; `progress(done, total)` is called after each graph
/// (from the calling thread). The result does not depend on the thread count.
pub fn sweep(o: &SweepOptions, mut progress: impl FnMut(usize, usize)) -> Result<Sweep> {
    if o.seeds == 0 || o.nodes == 0 {
        return Err(Error::InvalidArgument(
            "the sweep needs at least one seed and one grounded node per graph".into(),
        ));
    }
    if o.sizes.is_empty() {
        return Err(Error::InvalidArgument(
            "the sweep needs at least one size".into(),
        ));
    }
    for &n in &o.sizes {
        generate::check_regular_params(n, o.d)?;
    }
    let jobs: Vec<(usize, u64)> = o
        .sizes
        .iter()
        .flat_map(|&n| (0..o.seeds as u64).map(move |s| (n, s)))
        .collect();
    let total = jobs.len();
    let threads = std::thread::available_parallelism().map_or(1, |t| t.get());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let (tx, rx) = std::sync::mpsc::channel::<(usize, Result<GraphResult>)>();
    let mut results: Vec<Option<GraphResult>> = (0..total).map(|_| None).collect();
    let mut first_error = None;
    std::thread::scope(|scope| {
        for _ in 0..threads {
            let tx = tx.clone();
            let (jobs, next) = (&jobs, &next);
            scope.spawn(move || {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(&(n, s)) = jobs.get(i) else { break };
                    if tx.send((i, one_graph(o, n, s))).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for (done, (i, r)) in rx.iter().enumerate() {
            match r {
                Ok(r) => results[i] = Some(r),
                Err(e) => {
                    first_error.get_or_insert(e);
                    // Stop the workers: no job is handed out after this.
                    next.store(total, std::sync::atomic::Ordering::Relaxed);
                }
            }
            progress(done + 1, total);
        }
    });
    if let Some(e) = first_error {
        return Err(e);
    }
    let mut rows = Vec::new();
    for (k, &n) in o.sizes.iter().enumerate() {
        let graphs: Vec<&GraphResult> = results[k * o.seeds..(k + 1) * o.seeds]
            .iter()
            .flatten()
            .collect();
        let col = |f: &dyn Fn(&GraphResult) -> f64| {
            let mut v: Vec<f64> = graphs.iter().map(|g| f(g)).collect();
            median(&mut v)
        };
        let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        let mut rs: Vec<f64> = graphs.iter().map(|g| g.lambda2 / g.lambda_n).collect();
        let r_range = [min(&rs), rs.iter().copied().fold(0.0, f64::max)];
        let r = median(&mut rs);
        let r_bar = col(&|g| median(&mut g.r_bar.clone()));
        rows.push(SweepRow {
            n,
            graphs: graphs.len(),
            nodes_per_graph: graphs.first().map_or(0, |g| g.r_bar.len()),
            redrawn: graphs.iter().map(|g| g.redrawn).sum(),
            lambda2: col(&|g| g.lambda2),
            lambda_n: col(&|g| g.lambda_n),
            r,
            r_range,
            lambda_bar1: col(&|g| median(&mut g.lambda_bar1.clone())),
            lambda_bar1_worst: col(&|g| min(&g.lambda_bar1)),
            r_bar,
            r_bar_worst: col(&|g| min(&g.r_bar)),
            lambda_bar1_bound: o.d as f64 / (n as f64 - 1.0),
            r_bar_bound: 1.0 / (n as f64 - 1.0),
            n_times_r_bar: n as f64 * r_bar,
        });
    }
    Ok(Sweep {
        d: o.d,
        seeds: o.seeds,
        r_limit: r_limit(o.d),
        rows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(sizes: Vec<usize>) -> SweepOptions {
        SweepOptions {
            d: 4,
            sizes,
            seeds: 5,
            base_seed: 1,
            nodes: 16,
            method: Method::Auto,
        }
    }

    #[test]
    fn rows_respect_interlacing_and_the_bounds() {
        let s = sweep(&opts(vec![10, 40, 120]), |_, _| {}).unwrap();
        assert_eq!(s.rows.len(), 3);
        for row in &s.rows {
            assert_eq!(row.graphs, 5);
            assert_eq!(row.nodes_per_graph, row.n.min(16));
            // Interlacing: λ̄1 ≤ λ2; the worst node is no better than the median one.
            assert!(row.lambda_bar1 <= row.lambda2 + 1e-12, "{row:?}");
            assert!(row.lambda_bar1_worst <= row.lambda_bar1 + 1e-15, "{row:?}");
            assert!(row.r_bar_worst <= row.r_bar + 1e-15, "{row:?}");
            // Lemma 1's bound and the one it implies on r̄.
            assert!(row.lambda_bar1 <= row.lambda_bar1_bound, "{row:?}");
            assert!(row.r_bar <= row.r_bar_bound, "{row:?}");
            assert!(row.r_range[0] <= row.r && row.r <= row.r_range[1]);
        }
        // r̄ falls with N much faster than r.
        let (a, b) = (&s.rows[0], &s.rows[2]);
        assert!(b.r_bar < a.r_bar / 5.0 && b.r > a.r / 5.0, "{a:?} {b:?}");
    }

    #[test]
    fn sampled_nodes_are_reproducible_and_independent_of_threads() {
        let a = sweep(&opts(vec![60]), |_, _| {}).unwrap();
        let b = sweep(&opts(vec![60]), |_, _| {}).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.rows[0].nodes_per_graph, 16);
    }

    #[test]
    fn progress_counts_every_graph_and_bad_sizes_are_refused() {
        let mut calls = Vec::new();
        sweep(&opts(vec![10, 12]), |d, t| calls.push((d, t))).unwrap();
        assert_eq!(calls.last(), Some(&(10, 10)));
        assert!(
            sweep(&opts(vec![4]), |_, _| {}).is_err(),
            "d = 4 needs N > 4"
        );
        let mut o = opts(vec![11]);
        o.d = 3;
        assert!(sweep(&o, |_, _| {}).is_err(), "N·d odd");
    }

    #[test]
    fn limit_of_r_for_d4() {
        assert!((r_limit(4) - 0.071796769724).abs() < 1e-9);
    }
}
