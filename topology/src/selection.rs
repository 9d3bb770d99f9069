//! The selection study: how many extra nodes each strategy needs to make a
//! network grounded at node 0 consensusable again, against the smallest
//! number (`exact`) and the paper's worst case (N − 2 grounded in all, so N − 3
//! added), over random d-regular graphs and a sweep of A's instability M(A)
//! from just above δ̄({0}) to just below the leaderless δ; and how fast each
//! strategy's set makes the network agree (λ̄1) at exact's count.
//!
//! The criterion is the eigenratio's alone (δ̄(S) > M(A), eq. 4): whether a gain
//! can also be certified at a thin margin is the countermeasure's business,
//! not the choice's.

use crate::consensus;
use crate::error::{Error, Result};
use crate::generate::{self, RegularMethod};
use crate::graph::{Graph, GroundSet};
use crate::rng::Rng;
use crate::select::{self, Strategy};
use crate::spectrum::{self, Method};
use serde::{Deserialize, Serialize};

/// Where the targets sit between δ̄({0}) (0) and the leaderless δ (1).
pub const DEFAULT_FRACTIONS: [f64; 5] = [0.05, 0.25, 0.5, 0.75, 0.95];

/// Grounded spectra one size's exact search may evaluate in the study.
pub const DEFAULT_STUDY_BUDGET: u64 = 50_000;

/// What to study.
#[derive(Debug, Clone)]
pub struct SelectionOptions {
    /// Graph sizes.
    pub sizes: Vec<usize>,
    /// Degree.
    pub d: usize,
    /// Graphs per size (seeds `base_seed..base_seed + seeds`).
    pub seeds: usize,
    /// First seed.
    pub base_seed: u64,
    /// Targets, as fractions of the way from δ̄({0}) to δ.
    pub fractions: Vec<f64>,
    /// Grounded spectra one size's exact search may evaluate.
    pub budget: u64,
}

/// One strategy on one case.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Pick {
    /// [`Strategy::NAMES`].
    pub strategy: String,
    /// Nodes added until δ̄ > M(A) (for exact: the fewest; none when its
    /// search ran out of budget first).
    pub needed: Option<usize>,
    /// δ̄ with exact's count of this strategy's nodes (none when exact's best
    /// set of that count is unknown).
    pub delta_at_exact: Option<f64>,
    /// λ̄1 likewise: the slowest grounded mode's rate.
    pub lambda_bar1_at_exact: Option<f64>,
}

/// One graph and one target.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Case {
    /// N.
    pub n: usize,
    /// The graph's seed.
    pub seed: u64,
    /// The target's place between δ̄({0}) and δ.
    pub fraction: f64,
    /// M(A) = the target δ̄ must exceed.
    pub target: f64,
    /// δ̄({0}).
    pub delta_grounded: f64,
    /// The leaderless δ.
    pub delta: f64,
    /// The paper's worst case: N − 3 added (N − 2 grounded).
    pub worst_case: usize,
    /// Each strategy: greedy, exact, degree, random.
    pub picks: Vec<Pick>,
    /// When exact's count is unknown (its search ran out of budget at this
    /// size, every smaller one ruled out): it is at least this.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exact_at_least: Option<usize>,
}

/// The study (what `topology selection --json` prints).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SelectionStudy {
    /// d.
    pub d: usize,
    /// Graphs per size.
    pub seeds: usize,
    /// Grounded spectra one size's exact search could evaluate.
    pub budget: u64,
    /// Every case.
    pub cases: Vec<Case>,
}

/// The nodes an incremental strategy adds, in order, with δ̄ and λ̄1 after
/// each, until δ̄ exceeds `top` or one follower is left.
fn path(g: &Graph, s0: &GroundSet, strategy: Strategy, top: f64) -> Result<Vec<(f64, f64)>> {
    let mut rng = Rng::new(match strategy {
        Strategy::Random { seed } => seed,
        _ => 0,
    });
    let (mut set, mut out) = (s0.clone(), vec![]);
    while set.len() + 1 < g.n() {
        let (v, s, _) = select::next_node(&strategy, g, &set, Method::Dense, &mut rng)?;
        set = set.with(v);
        out.push((s.delta(), s.lo));
        if s.delta() > top {
            break;
        }
    }
    Ok(out)
}

/// What the study knows of one size's best δ̄: exactly, or a bound above.
#[derive(Clone, Copy)]
enum Known {
    Exactly(f64, f64),
    AtMost(f64),
    OverBudget,
}

/// The study of one graph: a case per target.
fn graph_cases(n: usize, d: usize, seed: u64, opts: &SelectionOptions) -> Result<Vec<Case>> {
    let g = generate::random_regular(n, d, seed, RegularMethod::Auto)?;
    let s0 = GroundSet::new(n, &[0])?;
    let grounded = spectrum::grounded_spectrum(&g, &s0, Method::Dense, false)?.delta();
    let delta = spectrum::laplacian_spectrum(&g, Method::Dense, false)?.delta();
    // Grounding never raises the eigenratio here; a graph where it does (or
    // a NaN) has no target to sweep.
    if grounded.partial_cmp(&delta) != Some(std::cmp::Ordering::Less) {
        return Ok(vec![]);
    }
    let targets: Vec<f64> = opts
        .fractions
        .iter()
        .map(|f| grounded + f * (delta - grounded))
        .collect();
    let top = targets.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let incremental = [
        Strategy::Greedy,
        Strategy::Degree,
        Strategy::Random { seed },
    ];
    let paths: Vec<Vec<(f64, f64)>> = incremental
        .iter()
        .map(|&s| path(&g, &s0, s, top))
        .collect::<Result<_>>()?;
    let needed = |p: &[(f64, f64)], m: f64| p.iter().position(|&(dl, _)| dl > m).map(|i| i + 1);
    // The best δ̄ of each size, learnt as the targets rise.
    let mut known: Vec<Option<Known>> = vec![None; n];
    let mut cases = vec![];
    for (&fraction, &target) in opts.fractions.iter().zip(&targets) {
        let greedy_needs = needed(&paths[0], target);
        let mut exact: Option<(usize, f64, f64)> = None;
        let mut at_least = None;
        #[allow(clippy::needless_range_loop)] // sizes, not positions
        for size in 1..=greedy_needs.unwrap_or(n - 2) {
            let k = match known[size] {
                Some(Known::Exactly(dl, lo)) => Known::Exactly(dl, lo),
                // E_k ≤ ub ≤ this target: still no set of this size.
                Some(Known::AtMost(ub)) if ub <= target => Known::AtMost(ub),
                Some(Known::OverBudget) => Known::OverBudget,
                _ => match select::best_of_size(&g, &s0, size, target, None, opts.budget) {
                    Ok((Some(b), _)) => Known::Exactly(b.spectrum.delta(), b.spectrum.lo),
                    Ok((None, _)) => Known::AtMost(target),
                    Err(Error::BudgetExceeded(_)) => Known::OverBudget,
                    Err(e) => return Err(e),
                },
            };
            known[size] = Some(k);
            match k {
                Known::Exactly(dl, lo) if consensus::consensusable(target, dl) => {
                    exact = Some((size, dl, lo));
                    break;
                }
                Known::OverBudget => {
                    at_least = Some(size);
                    break;
                }
                _ => {}
            }
        }
        // Out of budget at greedy's own count: every smaller size was ruled
        // out, and greedy's set is a witness, so that count is the fewest
        // (exact's best set of it, and so its δ̄ and λ̄1, stay unknown).
        let proved = match (exact, at_least, greedy_needs) {
            (None, Some(k), Some(g)) if k == g => Some(k),
            _ => None,
        };
        if proved.is_some() {
            at_least = None;
        }
        let count = exact.map(|e| e.0).or(proved);
        let at = |p: &[(f64, f64)]| count.and_then(|c| p.get(c - 1).copied());
        let at = |p: &[(f64, f64)]| if exact.is_some() { at(p) } else { None };
        let mut picks = vec![Pick {
            strategy: "exact".into(),
            needed: count,
            delta_at_exact: exact.map(|e| e.1),
            lambda_bar1_at_exact: exact.map(|e| e.2),
        }];
        for (s, p) in incremental.iter().zip(&paths) {
            picks.push(Pick {
                strategy: s.name().into(),
                needed: needed(p, target),
                delta_at_exact: at(p).map(|x| x.0),
                lambda_bar1_at_exact: at(p).map(|x| x.1),
            });
        }
        // Greedy first, as the tables list them.
        picks.swap(0, 1);
        cases.push(Case {
            n,
            seed,
            fraction,
            target,
            delta_grounded: grounded,
            delta,
            worst_case: n - 3,
            picks,
            exact_at_least: at_least,
        });
    }
    Ok(cases)
}

/// Runs the study, the graphs shared out over the cores (each graph's cases
/// depend on it alone, so the result does not depend on the thread count).
pub fn study(
    opts: &SelectionOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<SelectionStudy> {
    if opts.seeds == 0 || opts.sizes.is_empty() || opts.fractions.is_empty() {
        return Err(Error::InvalidArgument(
            "the selection study needs sizes, seeds and targets".into(),
        ));
    }
    if let Some(f) = opts.fractions.iter().find(|f| !(**f > 0.0 && **f < 1.0)) {
        return Err(Error::InvalidArgument(format!(
            "a target fraction of {f} is not strictly between δ̄({{0}}) (0) and δ (1)"
        )));
    }
    for &n in &opts.sizes {
        if !(5..=spectrum::DENSE_LIMIT).contains(&n) {
            return Err(Error::InvalidArgument(format!(
                "the selection study takes N from 5 to {}, not {n}",
                spectrum::DENSE_LIMIT
            )));
        }
    }
    let jobs: Vec<(usize, u64)> = opts
        .sizes
        .iter()
        .flat_map(|&n| (0..opts.seeds as u64).map(move |i| (n, opts.base_seed + i)))
        .collect();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<(usize, Result<Vec<Case>>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = vec![];
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(&(n, seed)) = jobs.get(i) else { break };
                        mine.push((i, graph_cases(n, opts.d, seed, opts)));
                        let k = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                        progress(k, jobs.len());
                    }
                    mine
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    results.sort_by_key(|r| r.0);
    let mut cases = vec![];
    for (_, r) in results {
        cases.extend(r?);
    }
    Ok(SelectionStudy {
        d: opts.d,
        seeds: opts.seeds,
        budget: opts.budget,
        cases,
    })
}

/// One row of the summary: a size, a target fraction and a strategy.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Row {
    /// N.
    pub n: usize,
    /// The target's fraction.
    pub fraction: f64,
    /// The strategy.
    pub strategy: String,
    /// Cases where it reached the target (and, for the comparison, exact's
    /// count is known).
    pub cases: usize,
    /// Mean nodes added.
    pub mean_needed: f64,
    /// The most it needed.
    pub max_needed: usize,
    /// Cases where it needed exactly exact's count.
    pub optimal: usize,
    /// The most it needed beyond exact's count.
    pub max_excess: usize,
    /// Mean λ̄1 at exact's count, relative to exact's set (none when no
    /// case of the row knows exact's set).
    pub lambda_bar1_ratio: Option<f64>,
}

/// The summary table: one row per size, target fraction and strategy, over
/// the cases where exact's count is known.
pub fn summarise(s: &SelectionStudy) -> Vec<Row> {
    let mut keys: Vec<(usize, u64)> = s
        .cases
        .iter()
        .map(|c| (c.n, c.fraction.to_bits()))
        .collect();
    keys.sort_unstable();
    keys.dedup();
    let mut rows = vec![];
    for (n, fb) in keys {
        let cases: Vec<&Case> = s
            .cases
            .iter()
            .filter(|c| c.n == n && c.fraction.to_bits() == fb)
            .filter(|c| {
                c.picks
                    .iter()
                    .any(|p| p.strategy == "exact" && p.needed.is_some())
            })
            .collect();
        for name in ["greedy", "exact", "degree", "random"] {
            let mut got = vec![];
            for c in &cases {
                let exact = c.picks.iter().find(|p| p.strategy == "exact");
                let me = c.picks.iter().find(|p| p.strategy == name);
                if let (Some(e), Some(m)) = (exact, me)
                    && let (Some(en), Some(mn)) = (e.needed, m.needed)
                {
                    let ratio = match (m.lambda_bar1_at_exact, e.lambda_bar1_at_exact) {
                        (Some(a), Some(b)) if b > 0.0 => a / b,
                        _ => f64::NAN,
                    };
                    got.push((mn, en, ratio));
                }
            }
            if got.is_empty() {
                continue;
            }
            let ratios: Vec<f64> = got.iter().map(|g| g.2).filter(|r| r.is_finite()).collect();
            rows.push(Row {
                n,
                fraction: f64::from_bits(fb),
                strategy: name.into(),
                cases: got.len(),
                mean_needed: got.iter().map(|g| g.0 as f64).sum::<f64>() / got.len() as f64,
                max_needed: got.iter().map(|g| g.0).max().unwrap_or(0),
                optimal: got.iter().filter(|g| g.0 == g.1).count(),
                max_excess: got
                    .iter()
                    .map(|g| g.0.saturating_sub(g.1))
                    .max()
                    .unwrap_or(0),
                lambda_bar1_ratio: (!ratios.is_empty())
                    .then(|| ratios.iter().sum::<f64>() / ratios.len() as f64),
            });
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_study_agrees_with_the_countermeasure_and_exact_is_never_beaten() {
        let opts = SelectionOptions {
            sizes: vec![14],
            d: 4,
            seeds: 4,
            base_seed: 1,
            fractions: vec![0.2, 0.6],
            budget: u64::MAX,
        };
        let s = study(&opts, &|_, _| {}).unwrap();
        assert_eq!(s.cases.len(), 8);
        for c in &s.cases {
            let exact = c.picks.iter().find(|p| p.strategy == "exact").unwrap();
            let e = exact.needed.expect("an exact count at N = 14");
            for p in &c.picks {
                let need = p.needed.expect("every strategy gets there by N − 2");
                assert!(need >= e, "{} beat exact: {c:?}", p.strategy);
                assert!(need <= c.worst_case.max(e));
                // At exact's count, no strategy's δ̄ beats exact's.
                if let Some(dl) = p.delta_at_exact {
                    assert!(dl <= exact.delta_at_exact.unwrap() * (1.0 + 1e-12));
                }
            }
            // The countermeasure's exact strategy finds the same count.
            let g = generate::random_regular(c.n, 4, c.seed, RegularMethod::Auto).unwrap();
            let cm = crate::countermeasure::ground_more(
                &g,
                &GroundSet::new(c.n, &[0]).unwrap(),
                c.target,
                None,
                Method::Dense,
                &crate::countermeasure::Selection {
                    strategy: Strategy::Exact { budget: u64::MAX },
                    min_added: 0,
                    max_added: c.n - 3,
                },
            )
            .unwrap();
            assert_eq!(cm.added.len(), e, "{c:?}");
            let greedy = c.picks.iter().find(|p| p.strategy == "greedy").unwrap();
            let gm = crate::countermeasure::ground_more(
                &g,
                &GroundSet::new(c.n, &[0]).unwrap(),
                c.target,
                None,
                Method::Dense,
                &crate::countermeasure::Selection::greedy(0, c.n - 3),
            )
            .unwrap();
            assert_eq!(Some(gm.added.len()), greedy.needed);
        }
        let rows = summarise(&s);
        assert!(
            rows.iter()
                .all(|r| r.strategy != "exact" || r.optimal == r.cases)
        );
        assert!(
            study(
                &SelectionOptions {
                    fractions: vec![1.0],
                    ..opts
                },
                &|_, _| {}
            )
            .is_err()
        );
    }
}
