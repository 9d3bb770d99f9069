//! The questions the `topology` command line and the Python package ask, each
//! answered here once as a serialisable value, so that both print the same
//! numbers from the same code: a gain design (or, when there is none, what was
//! computed on the way), a countermeasure with the gain it is checked against,
//! and the Cheeger constant with the paper's bounds. `analyze` is
//! [`crate::analysis::analyze`].

use crate::Dynamics;
use crate::cheeger;
use crate::consensus;
use crate::countermeasure::{self, Countermeasure};
use crate::error::{Error, Result};
use crate::graph::{Graph, GroundSet};
use crate::spectrum::{self, Method};
use crate::synthesis::{self, Design};
use nalgebra::DMatrix;
use serde::Serialize;

/// Which network a gain is designed for.
#[derive(Debug, Clone, Copy)]
pub enum DesignFor<'a> {
    /// The leaderless network: the interval [λ2, λN].
    Leaderless,
    /// The network grounded at a set: [λ̄1, λ̄max].
    Grounded(&'a GroundSet),
    /// One gain for the leaderless network and every single-node grounding.
    Robust,
}

/// What a design computed before it found no gain: the interval, its δ and
/// M(A), with the reason. A question with no answer still says what it knows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NoGain {
    /// The interval the gain had to cover.
    pub interval: [f64; 2],
    /// δ of its ratio.
    #[serde(serialize_with = "crate::analysis::ser_f64_inf")]
    pub delta: f64,
    /// M(A).
    pub unstable_product: f64,
    /// Why there is no gain.
    pub error: String,
    /// Which eigenvalues bound the interval ("λ2, λN" or "λ̄1, λ̄max").
    #[serde(skip)]
    pub symbols: &'static str,
}

/// A design's outcome: a gain, or what was computed and why there is none.
#[derive(Debug, Clone)]
pub enum DesignAnswer {
    /// The gain and everything behind it.
    Gain(Box<Design>),
    /// No gain exists, or none was certified.
    NoGain(NoGain, Error),
}

/// Designs K for `what`. No gain (none exists, or the MARI found no
/// certificate) is an answer, not an error: it carries the interval, δ and M(A).
pub fn design(
    g: &Graph,
    d: &Dynamics,
    what: DesignFor<'_>,
    zeta: Option<f64>,
    method: Method,
) -> Result<DesignAnswer> {
    let design = match what {
        DesignFor::Robust => synthesis::robust(g, d, zeta, method),
        DesignFor::Grounded(set) => synthesis::grounded(g, set, d, zeta, method),
        DesignFor::Leaderless => synthesis::leaderless(g, d, zeta, method),
    };
    match design {
        Ok(design) => Ok(DesignAnswer::Gain(Box::new(design))),
        Err(e) if e.is_no_answer() => {
            let ((lo, hi), symbols) = match what {
                DesignFor::Grounded(set) => {
                    let s = spectrum::grounded_spectrum(g, set, method, false)?;
                    ((s.lo, s.hi), "λ̄1, λ̄max")
                }
                DesignFor::Leaderless => {
                    let s = spectrum::laplacian_spectrum(g, method, false)?;
                    ((s.lo, s.hi), "λ2, λN")
                }
                DesignFor::Robust => {
                    let (full, singles) = synthesis::robust_spectra(g, method)?;
                    (
                        synthesis::robust_interval(&full, &singles),
                        "min λ̄1({v}), λN",
                    )
                }
            };
            let no = NoGain {
                interval: [lo, hi],
                delta: consensus::delta(spectrum::ratio(lo, hi)),
                unstable_product: d.unstable_product(),
                error: e.to_string(),
                symbols,
            };
            Ok(DesignAnswer::NoGain(no, e))
        }
        Err(e) => Err(e),
    }
}

/// A countermeasure and what it was checked against.
#[derive(Debug, Clone)]
pub struct CountermeasureAnswer {
    /// The choice and its consequences.
    pub countermeasure: Countermeasure,
    /// Set when no gain was given and no leaderless one could be designed to
    /// check (the countermeasure was still computed, with a gain designed for
    /// the grounded set).
    pub note: Option<String>,
}

/// Grounds more nodes after `set` (by `sel`'s strategy) against `target` (M(A)
/// when absent), checking the gain `k` — or, when none is given, the designed
/// leaderless gain — on the result.
pub fn countermeasure(
    g: &Graph,
    d: &Dynamics,
    set: &GroundSet,
    k: Option<DMatrix<f64>>,
    target: Option<f64>,
    method: Method,
    sel: &countermeasure::Selection,
) -> Result<CountermeasureAnswer> {
    let mut note = None;
    let k = match k {
        Some(k) => {
            crate::linalg::check_gain(&k, d.n())?;
            Some(k)
        }
        None => {
            let s = spectrum::laplacian_spectrum(g, method, false)?;
            match synthesis::leaderless_for(&s, d, None) {
                Ok(des) => Some(d.gain(&des.k)?),
                Err(e) => {
                    note = Some(format!("no leaderless K to check: {e}"));
                    None
                }
            }
        }
    };
    if let Some(t) = target
        && !t.is_finite()
    {
        return Err(Error::NotFinite("the countermeasure target".into()));
    }
    let target = target.unwrap_or_else(|| d.unstable_product());
    let countermeasure = countermeasure::ground_more(
        g,
        set,
        target,
        Some(countermeasure::Gains {
            dynamics: d,
            current: k.as_ref(),
            zeta: None,
        }),
        method,
        &countermeasure::Selection {
            max_added: sel.max_added.max(sel.min_added),
            ..*sel
        },
    )?;
    Ok(CountermeasureAnswer {
        countermeasure,
        note,
    })
}

/// The exact Cheeger constant with the bounds of eqs. 12 and 13.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheegerReport {
    /// h(G).
    pub h: f64,
    /// |∂X| of a minimiser.
    pub boundary: usize,
    /// A minimising set X.
    pub set: Vec<usize>,
    /// The largest degree.
    pub max_degree: usize,
    /// Eq. 12, lower: λ2 ≥ d_max − √(d_max² − h²).
    pub lambda2_lower_bound: f64,
    /// Eq. 12, upper: λ2 ≤ 2h.
    pub lambda2_upper_bound: f64,
    /// Eq. 13: λ2/λN ≥ this.
    pub eigenratio_lower_bound: f64,
}

/// h(G) (n ≤ [`cheeger::CHEEGER_MAX_N`]) and the paper's bounds from it.
pub fn cheeger(g: &Graph) -> Result<CheegerReport> {
    let c = cheeger::cheeger(g)?;
    let d = g.max_degree();
    Ok(CheegerReport {
        h: c.h,
        boundary: c.boundary,
        set: c.set,
        max_degree: d,
        lambda2_lower_bound: cheeger::lambda2_lower_bound(c.h, d),
        lambda2_upper_bound: cheeger::lambda2_upper_bound(c.h),
        eigenratio_lower_bound: cheeger::eigenratio_lower_bound(c.h, d),
    })
}

/// Every eigenvalue of L (no grounded set) or of L̄(S), ascending, by the dense
/// symmetric solver (refused above [`spectrum::DENSE_LIMIT`] rows).
pub fn eigenvalues(g: &Graph, ground: Option<&GroundSet>) -> Result<Vec<f64>> {
    let s = match ground {
        Some(set) => spectrum::grounded_spectrum(g, set, Method::Dense, true)?,
        None => spectrum::laplacian_spectrum(g, Method::Dense, true)?,
    };
    s.eigenvalues
        .ok_or_else(|| Error::InvalidArgument("the dense solver listed no eigenvalues".into()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate;

    fn platoon() -> Dynamics {
        Dynamics::parse("1.07,1;0,1", "0;1").expect("valid dynamics")
    }

    #[test]
    fn a_design_with_no_gain_says_what_it_computed() {
        // Section 6.2: one grounding leaves δ̄ ≈ 1.056 < M(A) = 1.07.
        let g =
            generate::random_regular(20, 6, 1051, generate::RegularMethod::Auto).expect("graph");
        let set = GroundSet::new(20, &[0]).expect("set");
        match design(
            &g,
            &platoon(),
            DesignFor::Grounded(&set),
            None,
            Method::Auto,
        ) {
            Ok(DesignAnswer::NoGain(no, e)) => {
                assert!(e.is_no_answer());
                assert!(no.delta < no.unstable_product, "{no:?}");
                assert!(no.interval[0] > 0.0 && no.interval[0] < no.interval[1]);
                assert_eq!(no.symbols, "λ̄1, λ̄max");
                assert!(no.error.contains("no stabilising gain"), "{}", no.error);
            }
            other => panic!("expected no gain, got {other:?}"),
        }
        // No robust gain either: its interval is [min λ̄1({v}), λN], not L's.
        match design(&g, &platoon(), DesignFor::Robust, None, Method::Auto) {
            Ok(DesignAnswer::NoGain(no, _)) => {
                let full = spectrum::laplacian_spectrum(&g, Method::Auto, false).expect("spectrum");
                assert!(
                    no.interval[0] < full.lo && no.interval[1] == full.hi,
                    "{no:?}"
                );
                assert!(no.error.contains(&format!("{:.6}", no.delta)), "{no:?}");
            }
            other => panic!("expected no robust gain, got {other:?}"),
        }
        match design(&g, &platoon(), DesignFor::Leaderless, None, Method::Auto) {
            Ok(DesignAnswer::Gain(d)) => assert_eq!(d.kind, "leaderless"),
            other => panic!("expected a gain, got {other:?}"),
        }
    }

    #[test]
    fn a_countermeasure_checks_the_designed_leaderless_gain() {
        let g =
            generate::random_regular(20, 6, 1051, generate::RegularMethod::Auto).expect("graph");
        let set = GroundSet::new(20, &[0]).expect("set");
        let a = countermeasure(
            &g,
            &platoon(),
            &set,
            None,
            None,
            Method::Auto,
            &countermeasure::Selection::greedy(0, 8),
        )
        .expect("countermeasure");
        assert!(a.note.is_none());
        assert!(a.countermeasure.achieved);
        assert!(a.countermeasure.current_k_stabilises.is_some());
        assert!(matches!(
            countermeasure(
                &g,
                &platoon(),
                &set,
                None,
                Some(f64::NAN),
                Method::Auto,
                &countermeasure::Selection::greedy(0, 8),
            ),
            Err(Error::NotFinite(_))
        ));
    }

    #[test]
    fn eigenvalues_are_refused_beyond_the_dense_limit_by_name() {
        let g = generate::cycle(spectrum::DENSE_LIMIT + 1).expect("cycle");
        let e = eigenvalues(&g, None).expect_err("too large");
        assert!(e.to_string().contains("10000"), "{e}");
        let p = generate::petersen();
        let e = eigenvalues(&p, None).expect("petersen");
        assert_eq!(e.len(), 10);
        assert!(e[0].abs() < 1e-12 && (e[9] - 5.0).abs() < 1e-12);
    }
}
