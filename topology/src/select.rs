//! Which nodes to ground (section 5, item 2b): the strategies a countermeasure
//! picks its extra nodes by. `greedy` is Lemma 3's rule (the node giving the
//! largest grounded eigenratio, one at a time); `exact` finds a smallest set,
//! and among those the largest δ̄, by branch and bound on interlacing bounds;
//! `degree` and `random` are the baselines a reviewer asks for.
//!
//! Maximising the grounded Laplacian's smallest eigenvalue is NP-hard and the
//! objective is monotone but not submodular, so greedy carries no guarantee;
//! `exact` says how far it is on a given graph.
//!
//! The bound behind `exact`: L̄(S ∪ T) is a principal submatrix of L̄(S) with
//! |T| = r rows and columns deleted, so by Cauchy interlacing its smallest
//! eigenvalue is at most μ_{r+1} and its largest at least μ_{m−r} (μ ascending,
//! the m eigenvalues of L̄(S)). With the all-ones vector on the followers, the
//! Rayleigh quotient bounds λ̄1 too: λ̄1(S) ≤ e(S, V∖S)/|V∖S|, and grounding a
//! node t more raises the cut by at most deg(t) − 2·(t's edges to S), a number
//! known before any eigenvalue is computed. Every completion of a partial set
//! by r more nodes therefore has an eigenratio at most min(μ_{r+1}, Rayleigh)
//! / μ_{m−r}: a branch whose bound cannot beat the best set found is not
//! searched, and a child whose edge count already rules it out is not even
//! decomposed.

use crate::consensus;
use crate::countermeasure::{TIE_TOL, best_addition};
use crate::error::{Error, Result};
use crate::graph::{Graph, GroundSet};
use crate::rng::Rng;
use crate::spectrum::{self, Method, Spectrum};
use nalgebra::DMatrix;

/// Grounded spectra an `exact` search may evaluate before it gives up (about
/// 20 s at N = 50 on one core).
pub const DEFAULT_EXACT_BUDGET: u64 = 200_000;

/// The seed of `random` when none is given.
pub const DEFAULT_RANDOM_SEED: u64 = 1;

/// How far an interlacing bound is raised above its computed value before it
/// prunes: the eigenvalues it is made of carry round-off (a few ulps of ‖L̄‖
/// each), and a bound that is low by that much could cut off the optimum.
const BOUND_SLACK: f64 = 1e-9;

/// How the countermeasure picks the nodes it adds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Strategy {
    /// The largest grounded eigenratio, one node at a time (ties to the lowest id).
    #[default]
    Greedy,
    /// A smallest set reaching the target, the largest δ̄ among those; gives
    /// up after `budget` grounded spectra.
    Exact {
        /// Grounded spectra the search may evaluate.
        budget: u64,
    },
    /// The node with the most neighbours not yet grounded (ties: the farthest
    /// from the grounded set, then the lowest id) — on a d-regular graph,
    /// degree alone ties everywhere.
    Degree,
    /// A uniformly random node among those not grounded, one at a time.
    Random {
        /// The draw's seed.
        seed: u64,
    },
}

impl Strategy {
    /// Every strategy's name, as the command line and scenario files spell it.
    pub const NAMES: [&'static str; 4] = ["greedy", "exact", "degree", "random"];

    /// The strategy called `name`, with `exact`'s budget and `random`'s seed
    /// (defaults when none); an unknown name is an error listing the known.
    pub fn from_name(name: &str, budget: Option<u64>, seed: Option<u64>) -> Result<Strategy> {
        let s = match name {
            "greedy" => Strategy::Greedy,
            "exact" => Strategy::Exact {
                budget: budget.unwrap_or(DEFAULT_EXACT_BUDGET),
            },
            "degree" => Strategy::Degree,
            "random" => Strategy::Random {
                seed: seed.unwrap_or(DEFAULT_RANDOM_SEED),
            },
            other => {
                return Err(Error::InvalidArgument(format!(
                    "strategy {other:?} is not one of {}",
                    Self::NAMES.join(", ")
                )));
            }
        };
        if budget == Some(0) {
            return Err(Error::InvalidArgument(
                "an exact search needs a budget of at least 1 spectrum".into(),
            ));
        }
        Ok(s)
    }

    /// Its name ([`Strategy::NAMES`]).
    pub fn name(&self) -> &'static str {
        match self {
            Strategy::Greedy => "greedy",
            Strategy::Exact { .. } => "exact",
            Strategy::Degree => "degree",
            Strategy::Random { .. } => "random",
        }
    }
}

/// One node added by an incremental strategy (greedy, degree, random): the
/// node, the grounded spectrum it leads to, and the spectra evaluated.
pub(crate) fn next_node(
    strategy: &Strategy,
    g: &Graph,
    set: &GroundSet,
    method: Method,
    rng: &mut Rng,
) -> Result<(usize, Spectrum, u64)> {
    let followers: Vec<usize> = (0..g.n()).filter(|&v| !set.contains(v)).collect();
    if followers.len() < 2 {
        return Err(Error::InvalidGroundSet(
            "no node left to ground while keeping a follower".into(),
        ));
    }
    let v = match strategy {
        Strategy::Greedy => {
            let (v, s) = best_addition(g, set, method)?;
            return Ok((v, s, followers.len() as u64));
        }
        Strategy::Degree => by_degree(g, set, &followers),
        Strategy::Random { .. } => followers[rng.index(followers.len())],
        Strategy::Exact { .. } => {
            return Err(Error::InvalidArgument(
                "the exact strategy chooses a whole set, not one node at a time".into(),
            ));
        }
    };
    let s = spectrum::grounded_spectrum(g, &set.with(v), method, false)?;
    Ok((v, s, 1))
}

/// The follower with the most followers among its neighbours; ties to the
/// farthest (in hops) from the grounded set, then the lowest id.
fn by_degree(g: &Graph, set: &GroundSet, followers: &[usize]) -> usize {
    // Hop distance from the grounded set, breadth first.
    let mut dist = vec![usize::MAX; g.n()];
    let mut queue: std::collections::VecDeque<usize> = set.nodes().iter().copied().collect();
    for &v in set.nodes() {
        dist[v] = 0;
    }
    while let Some(v) = queue.pop_front() {
        for &w in g.neighbors(v) {
            if dist[w] == usize::MAX {
                dist[w] = dist[v] + 1;
                queue.push_back(w);
            }
        }
    }
    let score = |v: usize| {
        let free = g.neighbors(v).iter().filter(|&&w| !set.contains(w)).count();
        (free, dist[v])
    };
    // Ascending ids: a later node must score strictly higher.
    let mut best = followers[0];
    for &v in &followers[1..] {
        if score(v) > score(best) {
            best = v;
        }
    }
    best
}

/// The best set of one size `exact` found: the nodes added (ascending), its
/// grounded spectrum (every eigenvalue), and whether its δ̄ exceeds the target.
#[derive(Debug, Clone)]
pub struct Best {
    /// The nodes added, ascending.
    pub added: Vec<usize>,
    /// L̄ of the initial set with them grounded.
    pub spectrum: Spectrum,
}

/// The search's state: what it may still evaluate and what it has.
struct Search<'g> {
    g: &'g Graph,
    budget: u64,
    evaluated: u64,
    /// The best δ̄ found and its set (ascending node ids).
    best: Option<(f64, Vec<usize>, Spectrum)>,
    /// Prune below this too: a set that cannot exceed it is of no use.
    floor: f64,
    size: usize,
    /// Whether each node is grounded (the initial set and the branch's).
    grounded: Vec<bool>,
}

/// An upper bound on the δ̄ of any completion, from bounds on λ̄1 and λ̄max.
fn delta_bound(lo_max: f64, hi_min: f64) -> f64 {
    consensus::delta(spectrum::ratio(lo_max, hi_min) * (1.0 + BOUND_SLACK) + BOUND_SLACK)
}

impl Search<'_> {
    fn eigen(&mut self, m: &DMatrix<f64>) -> Result<Vec<f64>> {
        if self.evaluated >= self.budget {
            let (delta, set) = self
                .best
                .as_ref()
                .map_or((f64::NAN, vec![]), |(d, s, _)| (*d, s.clone()));
            return Err(Error::BudgetExceeded(format!(
                "the exact search evaluated its budget of {} grounded spectra before it \
                 finished the sets of {} more nodes (the best found: {set:?}, δ̄ = {}, not \
                 proven optimal); raise the budget or choose the greedy strategy",
                self.budget,
                self.size,
                consensus::fmt_delta(delta)
            )));
        }
        self.evaluated += 1;
        Ok(spectrum::sorted_eigenvalues(m.clone()))
    }

    /// Whether a set with this δ̄ would replace the best (or pass the floor).
    fn useful(&self, delta: f64) -> bool {
        delta > self.floor
            && self
                .best
                .as_ref()
                .is_none_or(|(b, _, _)| delta > b + TIE_TOL)
    }

    /// Edges from node v to the grounded set.
    fn to_grounded(&self, v: usize) -> usize {
        self.g
            .neighbors(v)
            .iter()
            .filter(|&&w| self.grounded[w])
            .count()
    }

    /// The Rayleigh bound (x = 1 on the followers): λ̄1(S) ≤ e(S, V∖S)/|V∖S|.
    /// Grounding a node t more changes e(S, V∖S) by deg(t) − 2·(t's edges to
    /// S) at most, so `r` more from `candidates` raise it by at most the sum of
    /// the r largest of those; `cut` is e(S, V∖S), `followers` |V∖S|.
    fn rayleigh(&self, cut: usize, followers: usize, candidates: &[usize], r: usize) -> f64 {
        let mut gains: Vec<i64> = candidates
            .iter()
            .map(|&u| self.g.degree(u) as i64 - 2 * self.to_grounded(u) as i64)
            .collect();
        gains.sort_unstable_by(|a, b| b.cmp(a));
        let raise: i64 = gains.iter().take(r).sum();
        (cut as i64 + raise).max(0) as f64 / (followers - r) as f64
    }

    /// Grounds `r` more of the rows from `from` on of `m` (whose rows are the
    /// nodes `ids`, ascending, `eig` its eigenvalues, `cut` the edges between
    /// the grounded set and them), `chosen` already grounded beyond the
    /// initial set.
    #[allow(clippy::too_many_arguments)]
    fn branch(
        &mut self,
        m: &DMatrix<f64>,
        eig: &[f64],
        ids: &[usize],
        cut: usize,
        from: usize,
        r: usize,
        chosen: &mut Vec<usize>,
    ) -> Result<()> {
        let rows = ids.len();
        // Interlacing: every completion's λ̄1 is at most μ_{r+1}, its λ̄max at
        // least μ_{m−r}; and the Rayleigh bound on λ̄1.
        let hi_min = eig[rows - 1 - r];
        let lo_max = eig[r].min(self.rayleigh(cut, rows, &ids[from..], r));
        if !self.useful(delta_bound(lo_max, hi_min)) {
            return Ok(());
        }
        // r candidates from `from` on (the caller leaves at least one follower).
        for p in from..=(rows - r) {
            let v = ids[p];
            let child_cut = (cut + self.g.degree(v)).saturating_sub(2 * self.to_grounded(v));
            self.grounded[v] = true;
            // Before any eigenvalue: the Rayleigh bound of the child's
            // completions against the λ̄max interlacing keeps (the child's
            // λ̄max after r − 1 more is still at least μ_{m−r} here).
            let child_lo = self.rayleigh(child_cut, rows - 1, &ids[p + 1..], r - 1);
            if self.useful(delta_bound(child_lo, hi_min)) {
                chosen.push(v);
                let child = m.clone().remove_row(p).remove_column(p);
                let child_eig = self.eigen(&child)?;
                if r == 1 {
                    let s = Spectrum {
                        lo: child_eig[0],
                        hi: child_eig[child_eig.len() - 1],
                        eigenvalues: Some(child_eig),
                        method: Method::Dense,
                    };
                    let d = s.delta();
                    if self.useful(d) {
                        self.best = Some((d, chosen.clone(), s));
                    }
                } else {
                    let mut child_ids = ids.to_vec();
                    child_ids.remove(p);
                    self.branch(&child, &child_eig, &child_ids, child_cut, p, r - 1, chosen)?;
                }
                chosen.pop();
            }
            self.grounded[v] = false;
        }
        Ok(())
    }
}

/// The `size` more nodes whose grounding, with `initial`, gives the largest
/// δ̄ — or none when no set of that size can exceed `floor` (pass −∞ for the
/// best whatever it is). `incumbent` (e.g. greedy's set of that size) starts
/// the search off; ties within [`TIE_TOL`] keep the set found first.
/// Returns the best set and the grounded spectra evaluated.
pub fn best_of_size(
    g: &Graph,
    initial: &GroundSet,
    size: usize,
    floor: f64,
    incumbent: Option<&[usize]>,
    budget: u64,
) -> Result<(Option<Best>, u64)> {
    let ids: Vec<usize> = (0..g.n()).filter(|&v| !initial.contains(v)).collect();
    if size == 0 || size >= ids.len() {
        return Err(Error::InvalidArgument(format!(
            "an exact search grounds 1 to {} more nodes, not {size}",
            ids.len().saturating_sub(1)
        )));
    }
    if ids.len() > spectrum::DENSE_LIMIT {
        return Err(Error::InvalidArgument(format!(
            "an exact search takes every eigenvalue of L̄ at each step: {} followers is \
             above the dense solver's {} rows; choose the greedy strategy",
            ids.len(),
            spectrum::DENSE_LIMIT
        )));
    }
    let mut grounded = vec![false; g.n()];
    for &v in initial.nodes() {
        grounded[v] = true;
    }
    let cut = ids
        .iter()
        .map(|&v| g.neighbors(v).iter().filter(|&&w| grounded[w]).count())
        .sum();
    let mut search = Search {
        g,
        budget,
        evaluated: 0,
        best: None,
        floor,
        size,
        grounded,
    };
    if let Some(inc) = incumbent {
        let set = inc.iter().fold(initial.clone(), |s, &v| s.with(v));
        let s = spectrum::grounded_spectrum(search.g, &set, Method::Dense, false)?;
        search.evaluated += 1;
        let mut sorted = inc.to_vec();
        sorted.sort_unstable();
        if s.delta() > floor {
            search.best = Some((s.delta(), sorted, s));
        }
    }
    let root = spectrum::grounded_laplacian(g, initial);
    let eig = search.eigen(&root)?;
    search.branch(&root, &eig, &ids, cut, 0, size, &mut Vec::new())?;
    let evaluated = search.evaluated;
    Ok((
        search
            .best
            .map(|(_, added, spectrum)| Best { added, spectrum }),
        evaluated,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{self, RegularMethod};

    /// Every subset of `size` of `pool`, lexicographic.
    fn subsets(pool: &[usize], size: usize) -> Vec<Vec<usize>> {
        if size == 0 {
            return vec![vec![]];
        }
        let mut out = vec![];
        for (i, &v) in pool.iter().enumerate() {
            for mut rest in subsets(&pool[i + 1..], size - 1) {
                rest.insert(0, v);
                out.push(rest);
            }
        }
        out
    }

    fn delta_of(g: &Graph, initial: &GroundSet, added: &[usize]) -> f64 {
        let set = added.iter().fold(initial.clone(), |s, &v| s.with(v));
        spectrum::grounded_spectrum(g, &set, Method::Dense, false)
            .unwrap()
            .delta()
    }

    #[test]
    fn exact_equals_brute_force_on_small_graphs() {
        // Every subset of 1–3 more nodes of random 12-node cubic and 14-node
        // 4-regular graphs: the search's δ̄ is the maximum, its set reaches it,
        // and greedy never beats it.
        for (n, d) in [(12, 3), (14, 4)] {
            for seed in 1..=6u64 {
                let g = generate::random_regular(n, d, seed, RegularMethod::Auto).unwrap();
                let s0 = GroundSet::new(n, &[0]).unwrap();
                let pool: Vec<usize> = (1..n).collect();
                let mut greedy = s0.clone();
                for size in 1..=3 {
                    let brute = subsets(&pool, size)
                        .iter()
                        .map(|t| delta_of(&g, &s0, t))
                        .fold(f64::NEG_INFINITY, f64::max);
                    let (best, evaluated) =
                        best_of_size(&g, &s0, size, f64::NEG_INFINITY, None, u64::MAX).unwrap();
                    let best = best.expect("some set");
                    assert_eq!(best.added.len(), size);
                    let got = delta_of(&g, &s0, &best.added);
                    assert!(
                        (got - brute).abs() <= 1e-9 * brute,
                        "n {n} seed {seed} size {size}: {got} against {brute}"
                    );
                    assert!((best.spectrum.delta() - got).abs() <= 1e-9 * got);
                    // The whole tree: the root and every partial set on the way.
                    let tree: u64 = 1
                        + (1..=size)
                            .map(|j| subsets(&pool, j).len() as u64)
                            .sum::<u64>();
                    assert!(evaluated > size as u64, "{evaluated}");
                    if size == 3 {
                        assert!(evaluated < tree, "no pruning: {evaluated} of {tree}");
                    }
                    let (v, _) = best_addition(&g, &greedy, Method::Dense).unwrap();
                    greedy = greedy.with(v);
                    let added: Vec<usize> =
                        greedy.nodes().iter().copied().filter(|&u| u != 0).collect();
                    assert!(delta_of(&g, &s0, &added) <= got * (1.0 + 1e-12));
                }
            }
        }
    }

    #[test]
    fn a_floor_no_set_reaches_is_none_and_an_incumbent_is_kept_on_ties() {
        let g = generate::random_regular(12, 3, 3, RegularMethod::Auto).unwrap();
        let s0 = GroundSet::new(12, &[0]).unwrap();
        let (best, _) = best_of_size(&g, &s0, 1, f64::NEG_INFINITY, None, u64::MAX).unwrap();
        let top = best.unwrap().spectrum.delta();
        let (none, _) = best_of_size(&g, &s0, 1, top * 1.01, None, u64::MAX).unwrap();
        assert!(none.is_none());
        // A cycle: after grounding 0 and 6 every further node ties; the
        // incumbent (the last candidate) is kept.
        let c = generate::cycle(12).unwrap();
        let s = GroundSet::new(12, &[0, 6]).unwrap();
        let (b, _) = best_of_size(&c, &s, 1, f64::NEG_INFINITY, Some(&[11]), u64::MAX).unwrap();
        let b = b.unwrap();
        assert!(
            (b.spectrum.delta() - delta_of(&c, &s, &[11])).abs() < 1e-9,
            "{:?}",
            b.added
        );
    }

    #[test]
    fn a_budget_too_small_says_what_it_found() {
        let g = generate::random_regular(30, 6, 1, RegularMethod::Auto).unwrap();
        let s0 = GroundSet::new(30, &[0]).unwrap();
        let e = best_of_size(&g, &s0, 3, f64::NEG_INFINITY, None, 50).unwrap_err();
        assert!(matches!(e, Error::BudgetExceeded(_)) && e.is_no_answer());
        let text = e.to_string();
        assert!(text.contains("budget of 50"), "{text}");
        assert!(text.contains("3 more nodes"), "{text}");
        assert!(Strategy::from_name("exact", Some(0), None).is_err());
        let bad = Strategy::from_name("best", None, None)
            .unwrap_err()
            .to_string();
        assert!(bad.contains("greedy, exact, degree, random"), "{bad}");
    }

    #[test]
    fn degree_prefers_free_neighbours_then_distance() {
        // A path 0–1–…–7 grounded at 0: every inner node has two free
        // neighbours but 1 (one, beside the grounded 0); the farthest inner
        // node, 6, wins.
        let edges: Vec<(usize, usize)> = (0..7).map(|i| (i, i + 1)).collect();
        let g = Graph::from_edges(8, &edges).unwrap();
        let s0 = GroundSet::new(8, &[0]).unwrap();
        let followers: Vec<usize> = (1..8).collect();
        assert_eq!(by_degree(&g, &s0, &followers), 6);
        // Random draws from the followers only, and by its seed.
        let mut a = Rng::new(5);
        let mut b = Rng::new(5);
        let (va, _, _) = next_node(
            &Strategy::Random { seed: 5 },
            &g,
            &s0,
            Method::Dense,
            &mut a,
        )
        .unwrap();
        let (vb, _, _) = next_node(
            &Strategy::Random { seed: 5 },
            &g,
            &s0,
            Method::Dense,
            &mut b,
        )
        .unwrap();
        assert_eq!(va, vb);
        assert_ne!(va, 0);
    }
}
