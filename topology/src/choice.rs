//! Where a countermeasure's numbers fall among the choices it could have made:
//! over seeded random d-regular graphs with the same grounded set, the λ̄1 and
//! δ̄ after grounding m more nodes chosen greedily (max grounded eigenratio,
//! Lemma 3, what `ground_more` does) and chosen at random (every m-subset of
//! the other nodes, each as likely). A value from elsewhere — the paper's
//! section 6.3 numbers, on a graph it did not publish — is then placed by its
//! percentile in each distribution: like for like with a greedy choice only if
//! it sits among the greedy ones.

use crate::countermeasure::best_addition;
use crate::error::{Error, Result};
use crate::generate::{self, RegularMethod};
use crate::spectrum;
use crate::{GroundSet, Method};
use serde::Serialize;

/// The distributions for m more nodes.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Distribution {
    /// Nodes added.
    pub more: usize,
    /// λ̄1 after a greedy choice, one per graph, ascending.
    pub greedy_lambda_bar1: Vec<f64>,
    /// δ̄ after a greedy choice, one per graph, ascending.
    pub greedy_delta: Vec<f64>,
    /// λ̄1 after each m-subset of the other nodes, over every graph, ascending.
    pub random_lambda_bar1: Vec<f64>,
    /// δ̄ likewise, ascending.
    pub random_delta: Vec<f64>,
}

/// The comparison over `seeds` graphs.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Choices {
    /// N.
    pub n: usize,
    /// d.
    pub d: usize,
    /// Graphs (seeds 1..=seeds).
    pub seeds: usize,
    /// The grounded set every graph starts from.
    pub initial: Vec<usize>,
    /// One per m = 1..=more.
    pub distributions: Vec<Distribution>,
}

/// The largest number of subsets per graph the random distribution enumerates.
pub const MAX_SUBSETS: usize = 10_000;

fn subsets(pool: &[usize], m: usize, out: &mut Vec<Vec<usize>>, cur: &mut Vec<usize>, from: usize) {
    if cur.len() == m {
        out.push(cur.clone());
        return;
    }
    for i in from..pool.len() {
        cur.push(pool[i]);
        subsets(pool, m, out, cur, i + 1);
        cur.pop();
    }
}

/// The distributions of λ̄1 and δ̄ after grounding 1..=`more` more nodes, greedy
/// and at random, over random `d`-regular graphs of `n` nodes (seeds 1..=`seeds`,
/// the runtime's generator) grounded at `initial`.
pub fn choices(
    n: usize,
    d: usize,
    seeds: usize,
    initial: &[usize],
    more: usize,
) -> Result<Choices> {
    if more == 0 || initial.len() + more >= n {
        return Err(Error::InvalidArgument(format!(
            "--more {more} with {} grounded of {n} nodes leaves no follower (or adds none)",
            initial.len()
        )));
    }
    let others = n - initial.len();
    let count = |m: usize| (0..m).fold(1usize, |c, i| c.saturating_mul(others - i) / (i + 1));
    if count(more) > MAX_SUBSETS {
        return Err(Error::InvalidArgument(format!(
            "{} subsets of {more} of {others} nodes per graph; at most {MAX_SUBSETS}",
            count(more)
        )));
    }
    let mut dists: Vec<Distribution> = (1..=more)
        .map(|m| Distribution {
            more: m,
            greedy_lambda_bar1: Vec::new(),
            greedy_delta: Vec::new(),
            random_lambda_bar1: Vec::new(),
            random_delta: Vec::new(),
        })
        .collect();
    for seed in 1..=seeds as u64 {
        let g = generate::random_regular(n, d, seed, RegularMethod::Auto)?;
        let start = GroundSet::new(n, initial)?;
        let pool: Vec<usize> = (0..n).filter(|v| !start.contains(*v)).collect();
        let mut greedy = start.clone();
        for dist in dists.iter_mut() {
            let (v, s) = best_addition(&g, &greedy, Method::Dense)?;
            greedy = greedy.with(v);
            dist.greedy_lambda_bar1.push(s.lo);
            dist.greedy_delta.push(s.delta());
            let mut all = Vec::new();
            subsets(&pool, dist.more, &mut all, &mut Vec::new(), 0);
            for extra in all {
                let set = extra.iter().fold(start.clone(), |s, &v| s.with(v));
                let s = spectrum::grounded_spectrum(&g, &set, Method::Dense, false)?;
                dist.random_lambda_bar1.push(s.lo);
                dist.random_delta.push(s.delta());
            }
        }
    }
    for dist in dists.iter_mut() {
        for v in [
            &mut dist.greedy_lambda_bar1,
            &mut dist.greedy_delta,
            &mut dist.random_lambda_bar1,
            &mut dist.random_delta,
        ] {
            v.sort_by(f64::total_cmp);
        }
    }
    Ok(Choices {
        n,
        d,
        seeds,
        initial: initial.to_vec(),
        distributions: dists,
    })
}

/// The percentile (0–100) of `x` in the ascending `sorted`: the share below it,
/// ties counted half.
pub fn percentile(sorted: &[f64], x: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let below = sorted.partition_point(|&v| v < x);
    let upto = sorted.partition_point(|&v| v <= x);
    100.0 * (below as f64 + 0.5 * (upto - below) as f64) / sorted.len() as f64
}

/// The value at percentile `p` (0–100) of the ascending `sorted`.
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((p / 100.0) * (sorted.len() - 1) as f64).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn greedy_is_the_best_single_choice_and_random_holds_every_subset() {
        let c = choices(12, 3, 4, &[0], 2).unwrap();
        let (one, two) = (&c.distributions[0], &c.distributions[1]);
        assert_eq!(one.greedy_delta.len(), 4);
        assert_eq!(one.random_delta.len(), 4 * 11);
        assert_eq!(two.random_delta.len(), 4 * 55);
        // The greedy single choice maximises δ̄: no random choice beats the best
        // greedy one, and the worst greedy one beats the median random one.
        let max_random = one.random_delta.last().copied().unwrap();
        assert!(*one.greedy_delta.last().unwrap() >= max_random - 1e-12);
        assert!(one.greedy_delta[0] >= quantile(&one.random_delta, 50.0));
        // Lemma 3: grounding more never lowers λ̄1.
        assert!(quantile(&two.random_lambda_bar1, 50.0) >= quantile(&one.random_lambda_bar1, 50.0));
    }

    #[test]
    fn percentiles_and_quantiles() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(percentile(&v, 0.5), 0.0);
        assert_eq!(percentile(&v, 2.0), 37.5);
        assert_eq!(percentile(&v, 9.0), 100.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 100.0), 4.0);
        assert!(choices(10, 3, 1, &[0], 0).is_err());
        assert!(choices(40, 3, 1, &[0], 4).is_err(), "too many subsets");
    }
}
