//! Graph generators: seeded random d-regular graphs and the named families used as
//! trusted test cases (cycle, complete, circulant, Petersen).
//!
//! # Random d-regular graphs
//!
//! Two algorithms, both seeded through [`crate::rng::Rng`] so that a seed gives the
//! same edge list on every machine:
//!
//! * **Pairing model with rejection** (Bollobás): a uniformly random perfect matching
//!   of n·d points, n cells of d; rejected and redrawn as soon as it makes a loop or
//!   a double edge. *Exactly uniform* over labelled d-regular graphs, but it needs
//!   about e^((d²−1)/4) draws, so it is used only for d ≤ 4 (≤ 43 expected draws).
//! * **Steger–Wormald** (1999), the algorithm whose near-uniformity Kim and Vu proved
//!   (the one the paper cites): add one edge at a time, choosing two free points
//!   uniformly and accepting them only if they join distinct, non-adjacent nodes, so
//!   edge {u, v} is added with probability ∝ (d − d_u)(d − d_v); restart when no
//!   suitable pair remains. Asymptotically uniform for d = o(n^(1/3)); measurably
//!   biased on tiny n (see the tests). Used for d ≥ 5.
//!
//! For d > (n−1)/2 the generator builds the complement of a random (n−1−d)-regular
//! graph: the complement map is a bijection, so the distribution carries over, and the
//! sparse algorithms stay in their comfortable range.

use crate::error::{Error, Result};
use crate::graph::Graph;
use crate::rng::Rng;

/// Which algorithm draws a random regular graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RegularMethod {
    /// Pairing with rejection for (effective) d ≤ 4, Steger–Wormald above.
    #[default]
    Auto,
    /// Pairing model with rejection: exactly uniform, slow for large d.
    Pairing,
    /// Steger–Wormald sequential edge addition.
    StegerWormald,
}

impl RegularMethod {
    /// Every method with its name, as the command line and the Python package
    /// spell it.
    pub const NAMES: [(&'static str, RegularMethod); 3] = [
        ("auto", RegularMethod::Auto),
        ("pairing", RegularMethod::Pairing),
        ("steger-wormald", RegularMethod::StegerWormald),
    ];

    /// The method called `name`; an unknown name is an error listing the known.
    pub fn from_name(name: &str) -> Result<RegularMethod> {
        crate::error::by_name("random regular method", &Self::NAMES, name)
    }
}

/// The largest degree for which `Auto` uses the pairing model.
pub const PAIRING_MAX_DEGREE: usize = 4;
/// Bound on whole-graph draws of the pairing model.
pub const PAIRING_MAX_TRIES: usize = 100_000;
/// Bound on Steger–Wormald restarts.
pub const STEGER_WORMALD_MAX_TRIES: usize = 1_000;

/// Checks that a d-regular graph on n nodes exists and is asked sensibly.
pub fn check_regular_params(n: usize, d: usize) -> Result<()> {
    crate::graph::check_sizes(n, n.checked_mul(d).map(|e| e / 2))?;
    let fail = |why| Err(Error::InvalidRegular { n, d, why });
    if d < 1 {
        return fail("d must be at least 1");
    }
    if d >= n {
        return fail("d must be below n");
    }
    if (n * d) % 2 == 1 {
        return fail("n·d is odd, so the degrees cannot sum to twice the edge count");
    }
    Ok(())
}

/// A random d-regular graph on n nodes, reproducible from `seed`.
pub fn random_regular(n: usize, d: usize, seed: u64, method: RegularMethod) -> Result<Graph> {
    check_regular_params(n, d)?;
    let mut rng = Rng::new(seed);
    if 2 * d > n - 1 {
        let dc = n - 1 - d;
        if dc == 0 {
            return complete(n);
        }
        let sparse = draw_regular(n, dc, &mut rng, method)?;
        return Ok(sparse.complement());
    }
    draw_regular(n, d, &mut rng, method)
}

fn draw_regular(n: usize, d: usize, rng: &mut Rng, method: RegularMethod) -> Result<Graph> {
    let edges = match method {
        RegularMethod::Pairing => pairing(n, d, rng)?,
        RegularMethod::StegerWormald => steger_wormald(n, d, rng)?,
        RegularMethod::Auto if d <= PAIRING_MAX_DEGREE => pairing(n, d, rng)?,
        RegularMethod::Auto => steger_wormald(n, d, rng)?,
    };
    Graph::from_edges(n, &edges)
}

/// Small per-node adjacency for the generators: degrees stay ≤ d, so a linear scan
/// beats hashing.
struct Partial {
    adj: Vec<Vec<u32>>,
}

impl Partial {
    fn new(n: usize, d: usize) -> Self {
        Partial {
            adj: (0..n).map(|_| Vec::with_capacity(d)).collect(),
        }
    }
    fn clear(&mut self) {
        self.adj.iter_mut().for_each(Vec::clear);
    }
    fn adjacent(&self, u: u32, v: u32) -> bool {
        self.adj[u as usize].contains(&v)
    }
    fn add(&mut self, u: u32, v: u32) {
        self.adj[u as usize].push(v);
        self.adj[v as usize].push(u);
    }
    fn edges(&self) -> Vec<(usize, usize)> {
        let mut e = Vec::new();
        for (u, a) in self.adj.iter().enumerate() {
            for &v in a {
                if u < v as usize {
                    e.push((u, v as usize));
                }
            }
        }
        e
    }
}

fn pairing(n: usize, d: usize, rng: &mut Rng) -> Result<Vec<(usize, usize)>> {
    let m = n * d;
    let mut points: Vec<u32> = Vec::with_capacity(m);
    let mut g = Partial::new(n, d);
    'tries: for _ in 0..PAIRING_MAX_TRIES {
        points.clear();
        points.extend((0..m).map(|p| (p / d) as u32));
        g.clear();
        // The first unmatched point is paired with a uniform one among the rest:
        // this draws a uniform perfect matching, rejected at its first loop or
        // double edge.
        let mut i = 0;
        while i < m {
            let j = i + 1 + rng.index(m - i - 1);
            points.swap(i + 1, j);
            let (u, v) = (points[i], points[i + 1]);
            if u == v || g.adjacent(u, v) {
                continue 'tries;
            }
            g.add(u, v);
            i += 2;
        }
        return Ok(g.edges());
    }
    Err(Error::GenerationFailed {
        n,
        d,
        tries: PAIRING_MAX_TRIES,
    })
}

fn steger_wormald(n: usize, d: usize, rng: &mut Rng) -> Result<Vec<(usize, usize)>> {
    let mut points: Vec<u32> = Vec::with_capacity(n * d);
    let mut g = Partial::new(n, d);
    'tries: for _ in 0..STEGER_WORMALD_MAX_TRIES {
        points.clear();
        points.extend((0..n * d).map(|p| (p / d) as u32));
        g.clear();
        let mut rejected = 0usize;
        while !points.is_empty() {
            let i = rng.index(points.len());
            let j = rng.index(points.len());
            let (u, v) = (points[i], points[j]);
            if i != j && u != v && !g.adjacent(u, v) {
                g.add(u, v);
                let (hi, lo) = (i.max(j), i.min(j));
                points.swap_remove(hi);
                points.swap_remove(lo);
                rejected = 0;
                continue;
            }
            rejected += 1;
            // Many rejections in a row happen only near the end: check whether any
            // suitable pair is left at all, else restart.
            if rejected >= 64 {
                if !suitable_pair_exists(&points, &g) {
                    continue 'tries;
                }
                rejected = 0;
            }
        }
        return Ok(g.edges());
    }
    Err(Error::GenerationFailed {
        n,
        d,
        tries: STEGER_WORMALD_MAX_TRIES,
    })
}

fn suitable_pair_exists(points: &[u32], g: &Partial) -> bool {
    let mut nodes: Vec<u32> = points.to_vec();
    nodes.sort_unstable();
    nodes.dedup();
    for (a, &u) in nodes.iter().enumerate() {
        for &v in &nodes[a + 1..] {
            if !g.adjacent(u, v) {
                return true;
            }
        }
    }
    false
}

/// The cycle C_n (n ≥ 3).
pub fn cycle(n: usize) -> Result<Graph> {
    if n < 3 {
        return Err(Error::InvalidFamily {
            family: "cycle",
            why: format!("n = {n}, needs n >= 3"),
        });
    }
    circulant(n, &[1])
}

/// The complete graph K_n (n ≥ 2).
pub fn complete(n: usize) -> Result<Graph> {
    if n < 2 {
        return Err(Error::InvalidFamily {
            family: "complete",
            why: format!("n = {n}, needs n >= 2"),
        });
    }
    crate::graph::check_sizes(n, n.checked_mul(n - 1).map(|e| e / 2))?;
    let edges: Vec<_> = (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .collect();
    Graph::from_edges(n, &edges)
}

/// The circulant graph C_n(s_1, …): i ~ i ± s mod n for each offset s in 1..=n/2.
pub fn circulant(n: usize, offsets: &[usize]) -> Result<Graph> {
    let bad = |why: String| Error::InvalidFamily {
        family: "circulant",
        why,
    };
    if n < 3 {
        return Err(bad(format!("n = {n}, needs n >= 3")));
    }
    crate::graph::check_sizes(n, n.checked_mul(offsets.len()))?;
    if offsets.is_empty() {
        return Err(bad("no offsets given".into()));
    }
    let mut offs = offsets.to_vec();
    offs.sort_unstable();
    if let Some(w) = offs.windows(2).find(|w| w[0] == w[1]) {
        return Err(bad(format!("offset {} given twice", w[0])));
    }
    if let Some(&s) = offs.iter().find(|&&s| s == 0 || s > n / 2) {
        return Err(bad(format!("offset {s} is outside 1..={}", n / 2)));
    }
    let mut edges = Vec::new();
    for i in 0..n {
        for &s in &offs {
            let j = (i + s) % n;
            let e = (i.min(j), i.max(j));
            // Offset n/2 (n even) reaches the same partner from both ends.
            if !(2 * s == n && i >= n / 2) {
                edges.push(e);
            }
        }
    }
    Graph::from_edges(n, &edges)
}

/// The Petersen graph: outer 5-cycle 0..5, inner pentagram 5..10, spokes i ~ i+5.
pub fn petersen() -> Graph {
    let mut edges = Vec::with_capacity(15);
    for i in 0..5 {
        edges.push((i, (i + 1) % 5));
        edges.push((5 + i, 5 + (i + 2) % 5));
        edges.push((i, i + 5));
    }
    // A fixed, valid edge list: failure would be a bug in the lines above.
    Graph::from_edges(10, &edges).expect("the Petersen edge list is simple")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    #[test]
    fn parameter_errors() {
        for (n, d, why) in [
            (5, 3, "odd"),
            (4, 4, "below n"),
            (6, 0, "at least 1"),
            (3, 5, "below n"),
        ] {
            let e = random_regular(n, d, 1, RegularMethod::Auto).unwrap_err();
            assert!(e.to_string().contains(why), "{n} {d}: {e}");
        }
    }

    #[test]
    fn regular_simple_connected_reproducible() {
        for method in [
            RegularMethod::Auto,
            RegularMethod::Pairing,
            RegularMethod::StegerWormald,
        ] {
            for &(n, d) in &[
                (20, 6),
                (50, 3),
                (100, 4),
                (30, 5),
                (12, 8),
                (10, 9),
                (200, 6),
            ] {
                if method == RegularMethod::Pairing && d > 6 && 2 * d < n {
                    continue;
                }
                for seed in 0..5 {
                    let g = random_regular(n, d, seed, method).unwrap();
                    assert_eq!(g.regular_degree(), Some(d), "n={n} d={d}");
                    assert_eq!(g.edges().len(), n * d / 2);
                    if d >= 3 {
                        g.check_connected().unwrap();
                    }
                    let again = random_regular(n, d, seed, method).unwrap();
                    assert_eq!(g, again);
                }
            }
        }
    }

    #[test]
    fn seeds_differ() {
        let a = random_regular(20, 6, 1, RegularMethod::Auto).unwrap();
        let b = random_regular(20, 6, 2, RegularMethod::Auto).unwrap();
        assert_ne!(a, b);
    }

    /// Canonical form of a labelled graph: its sorted edge list is already canonical
    /// for labelled graphs.
    fn key(g: &Graph) -> Vec<(usize, usize)> {
        g.edges().to_vec()
    }

    fn is_k33(g: &Graph) -> bool {
        // Bipartite cubic on 6 nodes ⇔ K3,3; the other class is the prism (has triangles).
        (0..6).all(|v| {
            let nb = g.neighbors(v);
            nb.iter().all(|&a| nb.iter().all(|&b| !g.has_edge(a, b)))
        })
    }

    fn census(method: RegularMethod, samples: usize) -> HashMap<Vec<(usize, usize)>, usize> {
        let mut counts = HashMap::new();
        for seed in 0..samples as u64 {
            let g = random_regular(6, 3, seed, method).unwrap();
            *counts.entry(key(&g)).or_insert(0) += 1;
        }
        counts
    }

    #[test]
    fn pairing_is_uniform_over_the_70_cubic_graphs_on_6_nodes() {
        let samples = 70_000;
        let counts = census(RegularMethod::Pairing, samples);
        assert_eq!(counts.len(), 70, "all 70 labelled cubic graphs appear");
        let expected = samples as f64 / 70.0;
        let chi2: f64 = counts
            .values()
            .map(|&c| (c as f64 - expected).powi(2) / expected)
            .sum();
        // 69 degrees of freedom: the 99.9 % quantile is 111.
        assert!(chi2 < 111.0, "chi-square {chi2}");
        let k33: usize = counts
            .iter()
            .filter(|(e, _)| is_k33(&Graph::from_edges(6, e).unwrap()))
            .map(|(_, &c)| c)
            .sum();
        let frac = k33 as f64 / samples as f64;
        assert_eq!(
            counts
                .keys()
                .filter(|e| is_k33(&Graph::from_edges(6, e).unwrap()))
                .count(),
            10
        );
        assert!((frac - 1.0 / 7.0).abs() < 0.01, "K3,3 fraction {frac}");
    }

    #[test]
    fn steger_wormald_reaches_every_cubic_graph_on_6_nodes() {
        // Near-uniform only asymptotically: on 6 nodes each class must appear, with a
        // bounded bias (measured: see the module docs and the closing note).
        let samples = 35_000;
        let counts = census(RegularMethod::StegerWormald, samples);
        assert_eq!(counts.len(), 70);
        let expected = samples as f64 / 70.0;
        for &c in counts.values() {
            let ratio = c as f64 / expected;
            assert!((0.5..2.0).contains(&ratio), "ratio {ratio}");
        }
    }

    #[test]
    fn families() {
        assert_eq!(cycle(10).unwrap().regular_degree(), Some(2));
        assert_eq!(complete(8).unwrap().edges().len(), 28);
        let p = petersen();
        assert_eq!(p.regular_degree(), Some(3));
        assert_eq!(p.edges().len(), 15);
        let c = circulant(8, &[1, 4]).unwrap();
        assert_eq!(c.regular_degree(), Some(3));
        assert!(circulant(8, &[5]).is_err());
        assert!(circulant(8, &[1, 1]).is_err());
        assert!(cycle(2).is_err());
        assert!(complete(1).is_err());
    }
}
