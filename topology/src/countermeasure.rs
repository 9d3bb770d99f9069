//! Grounding extra nodes (Lemma 3, section 5 item 2b).
//!
//! Grounding more nodes never lowers λ̄1 nor raises λ̄max (Lemma 3), so the grounded
//! eigenratio can be pushed back above the consensusability bound. Starting from
//! the set already grounded, nodes are added until M(A) — or a given target — is
//! below δ̄ (and, with dynamics, a stabilising gain exists). Which nodes is the
//! strategy's ([`crate::select`]): by default the greedy rule, the node whose
//! addition gives the largest grounded eigenratio, one at a time (ties within
//! [`TIE_TOL`] go to the lowest id).

use crate::consensus::{self, Dynamics};
use crate::error::{Error, Result};
use crate::graph::{Graph, GroundSet};
use crate::rng::Rng;
use crate::select::{self, Strategy};
use crate::spectrum::{self, Method, Spectrum};
use crate::synthesis::{self, Design, LoopRadius};
use nalgebra::DMatrix;
use serde::Serialize;

/// Eigenratios closer than this count as tied.
pub const TIE_TOL: f64 = 1e-12;

/// Default bound on the nodes the greedy rule may add. Each addition evaluates every
/// remaining node (one grounded spectrum each), so an unbounded search on a large
/// graph far from its target would run for hours; the paper needed fewer than 5.
pub const DEFAULT_MAX_ADDED: usize = 8;

/// How many nodes to add, and by which strategy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    /// Which nodes.
    pub strategy: Strategy,
    /// At least this many, even once δ̄ exceeds the target (more converge faster).
    pub min_added: usize,
    /// At most this many.
    pub max_added: usize,
}

impl Selection {
    /// The greedy rule, adding `min_added` to `max_added` nodes.
    pub fn greedy(min_added: usize, max_added: usize) -> Selection {
        Selection {
            strategy: Strategy::Greedy,
            min_added,
            max_added,
        }
    }
}

/// The choice and what it leads to.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Countermeasure {
    /// The strategy that chose the nodes ([`Strategy::NAMES`]).
    pub strategy: String,
    /// Grounded spectra the choice evaluated (its cost).
    pub spectra: u64,
    /// The bound δ̄ must exceed (M(A) or the user's target).
    pub target: f64,
    /// The set grounded before the countermeasure.
    pub initial: Vec<usize>,
    /// δ̄ of the initial set.
    #[serde(serialize_with = "crate::analysis::ser_f64_inf")]
    pub initial_delta: f64,
    /// Whether δ̄ exceeds the target after the additions (false only when the
    /// `max_added` budget ran out first).
    pub achieved: bool,
    /// Nodes added, in the order chosen (ascending for `exact`, which
    /// chooses them together).
    pub added: Vec<usize>,
    /// δ̄ after each addition (same length as `added`).
    #[serde(serialize_with = "crate::analysis::ser_vec_inf")]
    pub delta_history: Vec<f64>,
    /// λ̄1 after each addition.
    pub lambda_min_history: Vec<f64>,
    /// The final grounded set, ascending.
    pub final_set: Vec<usize>,
    /// λ̄1 and λ̄max of the final set.
    pub final_interval: [f64; 2],
    /// Whether the current gain (if any) stabilises the final grounded loop.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub current_k_stabilises: Option<bool>,
    /// Its spectral radius on the final grounded loop.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub current_k_radius: Option<LoopRadius>,
    /// A gain designed for the final set when the current one does not stabilise it
    /// (or none was given); absent when no dynamics were given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub redesigned: Option<Design>,
    /// Why no gain could be designed for the final set, when one was needed and
    /// none exists (everything else above was still computed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub redesign_failed: Option<String>,
}

/// What ground-more checks gains with: the dynamics, the gain in force (if
/// any) and the ζ a design for the grounded set must use (None: searched, as
/// [`synthesis::ZETA_SEARCH`] does).
#[derive(Debug, Clone, Copy)]
pub struct Gains<'a> {
    /// (A, B).
    pub dynamics: &'a Dynamics,
    /// The gain in force, if any.
    pub current: Option<&'a DMatrix<f64>>,
    /// The ζ of a design.
    pub zeta: Option<f64>,
}

/// Grows `initial` by `sel`'s strategy until `target` < δ̄(S) and at least
/// `min_added` nodes are added, adding at most `max_added` (`min_added` =
/// `max_added` = m grounds exactly m more: the paper's "two more nodes"
/// converge faster than one). With dynamics, it also keeps adding until a
/// stabilising gain exists — the current gain `k`, or one designed for the
/// grounded set: just above the target a design may find no certificate — then
/// checks `k` on the result and redesigns when it fails (and the target was
/// reached). `exact` takes the smallest size whose best set (largest δ̄)
/// passes both; when none up to `max_added` does, the best set of `max_added`.
pub fn ground_more(
    g: &Graph,
    initial: &GroundSet,
    target: f64,
    gains: Option<Gains<'_>>,
    method: Method,
    sel: &Selection,
) -> Result<Countermeasure> {
    let (min_added, max_added) = (sel.min_added, sel.max_added);
    if !target.is_finite() {
        return Err(Error::NotFinite("the countermeasure target".into()));
    }
    if initial.is_empty() {
        return Err(Error::InvalidGroundSet(
            "the countermeasure starts from a grounded set; none given".into(),
        ));
    }
    let mut set = initial.clone();
    let mut spec = spectrum::grounded_spectrum(g, &set, method, false)?;
    let initial_delta = spec.delta();
    let (mut added, mut delta_history, mut lambda_min_history) = (vec![], vec![], vec![]);
    if min_added > max_added {
        return Err(Error::InvalidArgument(format!(
            "at least {min_added} and at most {max_added} nodes to add"
        )));
    }
    if initial.len() + min_added >= g.n() {
        return Err(Error::InvalidGroundSet(format!(
            "grounding {min_added} more of {} nodes leaves no follower",
            g.n()
        )));
    }
    // With dynamics, δ̄ > M(A) is necessary, not enough: at a thin margin no
    // gain may be certified. Keep adding (within the budget) until the gain in
    // use stabilises the grounded loop or one can be designed for it.
    // A design that suffices is preferred to grounding another node.
    let gain_exists = |set: &GroundSet, spec: &Spectrum| -> Result<bool> {
        let Some(Gains {
            dynamics,
            current,
            zeta,
        }) = gains
        else {
            return Ok(true);
        };
        if let Some(k) = current {
            let modes = full_modes(g, set, spec, method)?;
            if synthesis::loop_radius(dynamics, k, &modes, false).radius < 1.0 {
                return Ok(true);
            }
        }
        Ok(synthesis::grounded_for(spec, set, dynamics, zeta).is_ok())
    };
    let mut spectra = 1u64;
    if let Strategy::Exact { budget } = sel.strategy {
        let top = max_added.min(g.n() - 1 - initial.len());
        let mut left = budget;
        // Greedy's sets start each size's search off: exact is never worse.
        let mut greedy = (initial.clone(), Vec::new());
        let mut chosen: Option<(Vec<usize>, Spectrum)> = None;
        for size in min_added..=top {
            if size == 0 {
                if consensus::consensusable(target, spec.delta()) && gain_exists(&set, &spec)? {
                    break;
                }
                continue;
            }
            while greedy.1.len() < size {
                let (v, _) = best_addition(g, &greedy.0, method)?;
                spectra += (g.n() - greedy.0.len()) as u64;
                greedy.0 = greedy.0.with(v);
                greedy.1.push(v);
            }
            let last = size == top;
            // Below the last size, only a set past the target is of use.
            let floor = if last { f64::NEG_INFINITY } else { target };
            let (best, used) =
                select::best_of_size(g, initial, size, floor, Some(&greedy.1), left)?;
            spectra += used;
            left = left.saturating_sub(used);
            let Some(best) = best else { continue };
            let passes = consensus::consensusable(target, best.spectrum.delta()) && {
                let s = best.added.iter().fold(initial.clone(), |s, &v| s.with(v));
                gain_exists(&s, &best.spectrum)?
            };
            if passes || last {
                chosen = Some((best.added, best.spectrum));
                break;
            }
        }
        if let Some((nodes, final_spec)) = chosen {
            // δ̄ after each addition, in ascending order, for the history.
            for (i, &v) in nodes.iter().enumerate() {
                set = set.with(v);
                let s = if i + 1 == nodes.len() {
                    final_spec.clone()
                } else {
                    spectra += 1;
                    spectrum::grounded_spectrum(g, &set, method, false)?
                };
                delta_history.push(s.delta());
                lambda_min_history.push(s.lo);
            }
            added = nodes;
            spec = final_spec;
        }
    } else {
        let mut rng = Rng::new(match sel.strategy {
            Strategy::Random { seed } => seed,
            _ => 0,
        });
        loop {
            let enough = added.len() >= min_added && consensus::consensusable(target, spec.delta());
            if (enough && gain_exists(&set, &spec)?)
                || added.len() >= max_added
                || set.len() + 1 >= g.n()
            {
                break;
            }
            let (v, s, used) = select::next_node(&sel.strategy, g, &set, method, &mut rng)?;
            spectra += used;
            set = set.with(v);
            added.push(v);
            delta_history.push(s.delta());
            lambda_min_history.push(s.lo);
            spec = s;
        }
    }
    let achieved = consensus::consensusable(target, spec.delta());
    let mut cm = Countermeasure {
        strategy: sel.strategy.name().into(),
        spectra,
        target,
        initial: initial.nodes().to_vec(),
        initial_delta,
        achieved,
        added,
        delta_history,
        lambda_min_history,
        final_set: set.nodes().to_vec(),
        final_interval: [spec.lo, spec.hi],
        current_k_stabilises: None,
        current_k_radius: None,
        redesigned: None,
        redesign_failed: None,
    };
    if let Some(Gains {
        dynamics,
        current,
        zeta,
    }) = gains
    {
        let needs_design = match current {
            Some(k) => {
                let r = synthesis::loop_radius(
                    dynamics,
                    k,
                    &full_modes(g, &set, &spec, method)?,
                    false,
                );
                cm.current_k_stabilises = Some(r.radius < 1.0);
                cm.current_k_radius = Some(r);
                r.radius >= 1.0
            }
            None => true,
        };
        if needs_design && achieved {
            match synthesis::grounded_for(&spec, &set, dynamics, zeta) {
                Ok(d) => cm.redesigned = Some(d),
                Err(e) => cm.redesign_failed = Some(e.to_string()),
            }
        }
    }
    Ok(cm)
}

/// The spectrum with eigenvalues when they are cheap (dense path), so the radius is
/// taken over the real modes.
fn full_modes(g: &Graph, set: &GroundSet, spec: &Spectrum, method: Method) -> Result<Spectrum> {
    if spec.eigenvalues.is_some() {
        return Ok(spec.clone());
    }
    spectrum::grounded_spectrum(g, set, method, false)
}

/// The node whose grounding (added to `set`) maximises the grounded eigenratio.
/// Candidates are evaluated on all cores; the choice is made afterwards in
/// ascending id order, so it does not depend on the thread count.
pub fn best_addition(g: &Graph, set: &GroundSet, method: Method) -> Result<(usize, Spectrum)> {
    if set.len() + 1 >= g.n() {
        return Err(Error::InvalidGroundSet(
            "no node left to ground while keeping a follower".into(),
        ));
    }
    let candidates: Vec<usize> = (0..g.n()).filter(|&v| !set.contains(v)).collect();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let chunk = candidates.len().div_ceil(threads).max(1);
    let results: Vec<Result<Vec<(usize, Spectrum)>>> = std::thread::scope(|scope| {
        let handles: Vec<_> = candidates
            .chunks(chunk)
            .map(|part| {
                scope.spawn(move || {
                    part.iter()
                        .map(|&v| {
                            Ok((
                                v,
                                spectrum::grounded_spectrum(g, &set.with(v), method, false)?,
                            ))
                        })
                        .collect::<Result<Vec<_>>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    let mut best: Option<(usize, f64, Spectrum)> = None;
    for part in results {
        for (v, s) in part? {
            let r = s.eigenratio();
            // Ascending ids: a later node must beat the best by more than the tie tolerance.
            if best.as_ref().is_none_or(|(_, br, _)| r > br + TIE_TOL) {
                best = Some((v, r, s));
            }
        }
    }
    best.map(|(v, _, s)| (v, s)).ok_or_else(|| {
        Error::InvalidGroundSet("no node left to ground while keeping a follower".into())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{self, RegularMethod};
    use crate::rng::Rng;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Lemma 3: S ⊂ Q ⇒ λ̄1(S) ≤ λ̄1(Q) and λ̄max(S) ≥ λ̄max(Q).
        #[test]
        fn lemma3_monotonicity(seed in 0u64..10_000, n in 8usize..40, d in 3usize..7, picks in 1usize..6, extra in 1usize..5) {
            prop_assume!((n * d) % 2 == 0 && d < n);
            let g = generate::random_regular(n, d, seed, RegularMethod::Auto).unwrap();
            prop_assume!(g.check_connected().is_ok());
            let mut rng = Rng::new(seed ^ 0xABCD);
            let mut nodes: Vec<usize> = (0..n).collect();
            for i in (1..n).rev() { nodes.swap(i, rng.index(i + 1)); }
            let m = picks.min(n - 2);
            let q = (m + extra).min(n - 1);
            let small = GroundSet::new(n, &nodes[..m]).unwrap();
            let big = GroundSet::new(n, &nodes[..q]).unwrap();
            let s = spectrum::grounded_spectrum(&g, &small, Method::Dense, false).unwrap();
            let b = spectrum::grounded_spectrum(&g, &big, Method::Dense, false).unwrap();
            prop_assert!(s.lo <= b.lo + 1e-12, "λ̄1 {} > {}", s.lo, b.lo);
            prop_assert!(s.hi >= b.hi - 1e-12, "λ̄max {} < {}", s.hi, b.hi);
        }
    }

    #[test]
    fn min_added_grounds_more_than_the_target_needs() {
        let g = generate::random_regular(20, 6, 1051, RegularMethod::Auto).unwrap();
        let s0 = GroundSet::new(20, &[0]).unwrap();
        let one = ground_more(
            &g,
            &s0,
            1.07,
            None,
            Method::Dense,
            &Selection::greedy(0, DEFAULT_MAX_ADDED),
        )
        .unwrap();
        assert_eq!(
            one.added.len(),
            1,
            "one node suffices on the paper's network"
        );
        let two =
            ground_more(&g, &s0, 1.07, None, Method::Dense, &Selection::greedy(2, 2)).unwrap();
        assert_eq!(two.added.len(), 2);
        // Greedy: the first pick is the same; the second raises λ̄1 further.
        assert_eq!(two.added[0], one.added[0]);
        assert!(two.final_interval[0] > one.final_interval[0]);
        assert!(two.achieved);
        assert!(matches!(
            ground_more(&g, &s0, 1.07, None, Method::Dense, &Selection::greedy(3, 2)),
            Err(Error::InvalidArgument(_))
        ));
        assert!(matches!(
            ground_more(
                &g,
                &s0,
                1.07,
                None,
                Method::Dense,
                &Selection::greedy(19, 19)
            ),
            Err(Error::InvalidGroundSet(_))
        ));
    }

    #[test]
    fn just_above_the_target_it_keeps_adding_until_a_gain_exists() {
        // M(A) a hair below δ̄ after one more node: δ̄ > M(A), yet no gain can be
        // certified at such a margin, so greedy goes on to a node where one can.
        let g = generate::random_regular(20, 6, 1051, RegularMethod::Auto).unwrap();
        let s0 = GroundSet::new(20, &[0]).unwrap();
        let one = ground_more(&g, &s0, 1.0, None, Method::Dense, &Selection::greedy(1, 1)).unwrap();
        let m = one.delta_history[0] - 1e-6;
        let a = format!("{m},1;0,1");
        let dynamics = Dynamics::parse(&a, "0;1").unwrap();
        assert!((dynamics.unstable_product() - m).abs() < 1e-12);
        let set1 = GroundSet::new(20, &one.final_set).unwrap();
        let spec1 = spectrum::grounded_spectrum(&g, &set1, Method::Dense, false).unwrap();
        assert!(
            synthesis::grounded_for(&spec1, &set1, &dynamics, None).is_err(),
            "the margin is not thin enough to test anything"
        );
        let gains = Gains {
            dynamics: &dynamics,
            current: None,
            zeta: None,
        };
        let cm = ground_more(
            &g,
            &s0,
            m,
            Some(gains),
            Method::Dense,
            &Selection::greedy(0, 8),
        )
        .unwrap();
        assert!(cm.added.len() >= 2, "{:?}", cm.added);
        assert_eq!(cm.added[0], one.added[0]);
        let design = cm.redesigned.expect("a gain for the final set");
        assert!(design.spectral_radius.radius < 1.0);
    }

    #[test]
    fn greedy_picks_the_best_and_stops_at_the_target() {
        let g = generate::random_regular(20, 6, 1051, RegularMethod::Auto).unwrap();
        let s0 = GroundSet::new(20, &[0]).unwrap();
        let cm = ground_more(
            &g,
            &s0,
            1.07,
            None,
            Method::Dense,
            &Selection::greedy(0, DEFAULT_MAX_ADDED),
        )
        .unwrap();
        assert!(*cm.delta_history.last().unwrap() > 1.07);
        assert_eq!(cm.added.len(), cm.delta_history.len());
        // Each step is the best single addition, checked by brute force.
        let mut set = s0.clone();
        for &v in &cm.added {
            let best = (0..20)
                .filter(|u| !set.contains(*u))
                .map(|u| {
                    spectrum::grounded_spectrum(&g, &set.with(u), Method::Dense, false)
                        .unwrap()
                        .eigenratio()
                })
                .fold(f64::NEG_INFINITY, f64::max);
            let got = spectrum::grounded_spectrum(&g, &set.with(v), Method::Dense, false)
                .unwrap()
                .eigenratio();
            assert!(got >= best - TIE_TOL);
            set = set.with(v);
        }
        assert!(cm.achieved);
        // A budget too small leaves the target unreached, and says so.
        let short =
            ground_more(&g, &s0, 1.3, None, Method::Dense, &Selection::greedy(0, 1)).unwrap();
        assert!(!short.achieved && short.added.len() == 1);
        // Already above the target: nothing added.
        let none = ground_more(
            &g,
            &s0,
            1.0,
            None,
            Method::Dense,
            &Selection::greedy(0, DEFAULT_MAX_ADDED),
        )
        .unwrap();
        assert!(none.added.is_empty());
    }

    #[test]
    fn ties_go_to_the_lowest_id() {
        // Grounding nodes of a cycle leaves paths whose spectra are known in closed form.
        let g = generate::cycle(12).unwrap();
        let s0 = GroundSet::new(12, &[0]).unwrap();
        let (v, _) = best_addition(&g, &s0, Method::Dense).unwrap();
        // Grounding the antipode (6) splits the cycle into two paths of 5: the best.
        assert_eq!(v, 6);
        let s1 = GroundSet::new(12, &[0, 6]).unwrap();
        let (v, _) = best_addition(&g, &s1, Method::Dense).unwrap();
        // The untouched path of five fixes λ̄1 and λ̄max whichever node of the other
        // is added: every candidate ties, and the lowest id wins.
        assert_eq!(v, 1);
    }
}
