//! Controller synthesis (eqs. 5, 6) and its verification, and the paper's designs:
//! `leaderless`, `grounded(S)` (active countermeasure 2a) and `robust` (passive
//! countermeasure, section 5 item 1).
//!
//! For an interval [λ_lo, λ_hi] of Laplacian eigenvalues with ρ = λ_lo/λ_hi, a ζ in
//! [(1−ρ)/(1+ρ), 1/M(A)) is chosen (the one asked for, or the first of a search
//! from the midpoint outwards that certifies a gain), the modified algebraic Riccati inequality
//! P − AᵀPA + (1−ζ²)AᵀPBBᵀPA/(BᵀPB) > 0 is solved by iterating its equation, and
//! K = 2/(λ_lo+λ_hi) · BᵀPA/(BᵀPB). The proof of Lemma (eq. 14) then makes
//! A − λBK Schur for every λ in the interval. Nothing is taken on trust: the
//! residual must be positive definite, and every A − λBK is checked.

use crate::consensus::{self, Dynamics, fmt_delta, require_consensusable};
use crate::error::{Error, Result};
use crate::graph::{Graph, GroundSet};
use crate::spectrum::{self, Method, Spectrum};
use nalgebra::DMatrix;
use serde::Serialize;

/// Riccati iterations allowed before the certificate is tested anyway.
pub const MARI_MAX_ITERATIONS: usize = 200_000;
/// Riccati iterations after which a slow iteration (ζ near 1/M(A), where its
/// rate tends to 1) is handed to Newton's method, continued from a ζ where the
/// iteration is quick.
pub const MARI_NEWTON_AFTER: usize = 10_000;
/// Newton steps allowed at one ζ (each a Stein equation; it converges
/// quadratically from a stabilising start).
pub const MARI_NEWTON_STEPS: usize = 60;
/// Newton solves allowed along the continuation towards the ζ asked for.
pub const MARI_CONTINUATION_STEPS: usize = 400;
/// The iteration stops early once ‖P_{k+1} − P_k‖ ≤ this × ‖P_k‖.
pub const MARI_STEP_TOL: f64 = 1e-14;
/// The residual's smallest eigenvalue must exceed this many times the bound on
/// its round-off (n ε times the sizes of its terms, [`mari_round_off`]): round-off
/// in the residual of a large P must not pass as positive definiteness.
pub const MARI_PD_MARGIN: f64 = 1e3;
/// Points of [λ_lo, λ_hi] at which the gain is checked when the eigenvalues inside
/// are unknown (sparse path).
pub const INTERVAL_GRID: usize = 257;

/// The admissible ζ interval [(1−ρ)/(1+ρ), 1/M(A)) and its default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ZetaRange {
    /// (1−ρ)/(1+ρ) = 1/δ(ρ).
    pub lo: f64,
    /// 1/M(A).
    pub hi: f64,
    /// Whether `hi` itself is admissible (only when A is Schur).
    pub hi_inclusive: bool,
}

impl ZetaRange {
    /// The documented default: the midpoint of the interval. A ζ near the lower end
    /// covers little more than [λ_lo, λ_hi]; near 1/M(A) the Riccati iteration
    /// converges slowly and P grows without bound. The midpoint keeps margin on both.
    pub fn default_zeta(&self) -> f64 {
        0.5 * (self.lo + self.hi)
    }

    /// Checks a requested ζ.
    pub fn check(&self, zeta: f64) -> Result<()> {
        let upper_ok = if self.hi_inclusive {
            zeta <= self.hi
        } else {
            zeta < self.hi
        };
        if zeta.is_finite() && zeta >= self.lo && upper_ok && zeta > 0.0 {
            Ok(())
        } else {
            Err(Error::ZetaOutOfRange {
                zeta,
                lo: self.lo,
                hi: self.hi,
                close: if self.hi_inclusive { "]" } else { ")" },
            })
        }
    }
}

/// The ζ range for an interval; an error with both numbers when it is empty.
pub fn zeta_range(dynamics: &Dynamics, lo: f64, hi: f64, what: &str) -> Result<ZetaRange> {
    let m = dynamics.unstable_product();
    let r = spectrum::ratio(lo, hi);
    require_consensusable(m, consensus::delta(r), what)?;
    Ok(ZetaRange {
        lo: (1.0 - r) / (1.0 + r),
        hi: 1.0 / m,
        hi_inclusive: dynamics.a_is_schur(),
    })
}

/// A P = Pᵀ > 0 satisfying the MARI (eq. 6), with how it was found.
#[derive(Debug, Clone, PartialEq)]
pub struct MariSolution {
    /// P.
    pub p: DMatrix<f64>,
    /// Riccati iterations run.
    pub iterations: usize,
    /// Whether the iteration reached a fixed point (informative only).
    pub converged: bool,
    /// Smallest eigenvalue of the residual divided by ‖P‖: the certificate's margin.
    pub residual_margin: f64,
}

fn mari_residual(a: &DMatrix<f64>, b: &DMatrix<f64>, p: &DMatrix<f64>, gamma: f64) -> DMatrix<f64> {
    let pb = p * b;
    let bpb = (b.transpose() * &pb)[(0, 0)];
    let apb = a.transpose() * &pb;
    let r = p - a.transpose() * p * a + (&apb * apb.transpose()) * (gamma / bpb);
    0.5 * (&r + r.transpose())
}

/// Newton's method (policy iteration) on eq. (6)'s equation, from `p0`: with
/// F = (BᵀPB)⁻¹BᵀPA the equation reads P = Q + γ(A − BF)ᵀP(A − BF) + (1 − γ)AᵀPA,
/// so each step solves that Stein equation for P at the last F (a linear
/// system in vec P of size n²) — quadratic convergence where the fixed-point
/// iteration's rate tends to 1 as ζ nears 1/M(A). None when a step breaks down
/// (singular, not finite); what it returns is still only a candidate: the
/// certificate test decides.
fn newton_mari(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    gamma: f64,
    p0: &DMatrix<f64>,
) -> Option<(DMatrix<f64>, usize)> {
    let n = a.nrows();
    let at = a.transpose();
    let eye = DMatrix::<f64>::identity(n * n, n * n);
    let open = at.kronecker(&at) * (1.0 - gamma);
    let vec_q = nalgebra::DVector::from_column_slice(q.as_slice());
    let mut p = p0.clone();
    let mut last = f64::INFINITY;
    for step in 1..=MARI_NEWTON_STEPS {
        let pb = &p * b;
        let bpb = (b.transpose() * &pb)[(0, 0)];
        if bpb.is_nan() || bpb <= 0.0 {
            return None;
        }
        let f = (pb.transpose() * a) / bpb;
        let closed_t = (a - b * f).transpose();
        // vec(CᵀXC) = (Cᵀ ⊗ Cᵀ) vec X, column-major.
        let m = &eye - closed_t.kronecker(&closed_t) * gamma - &open;
        let v = m.lu().solve(&vec_q)?;
        let mut next = DMatrix::from_column_slice(n, n, v.as_slice());
        next = 0.5 * (&next + next.transpose());
        if !next.iter().all(|v| v.is_finite()) {
            return None;
        }
        let moved = (&next - &p).norm();
        p = next;
        // Converged — or at its round-off floor, where a large P's steps stop
        // shrinking: the certificate test then judges it.
        if moved <= MARI_STEP_TOL * p.norm() || (step > 2 && moved >= last) {
            return Some((p, step));
        }
        last = moved;
    }
    None
}

/// The fixed-point iteration P ← AᵀPA − γAᵀPB(BᵀPB)⁻¹BᵀPA + Q from `p`, for
/// at most `budget` steps: P, the steps run, whether it reached a fixed point.
fn iterate_mari(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    gamma: f64,
    mut p: DMatrix<f64>,
    budget: usize,
) -> (DMatrix<f64>, usize, bool) {
    let at = a.transpose();
    for done in 1..=budget {
        let pb = &p * b;
        let bpb = (b.transpose() * &pb)[(0, 0)];
        let apb = &at * &pb;
        let mut next = &at * &p * a - (&apb * apb.transpose()) * (gamma / bpb) + q;
        next = 0.5 * (&next + next.transpose());
        let step = (&next - &p).norm();
        let size = p.norm();
        p = next;
        if !p.iter().all(|v| v.is_finite()) {
            return (p, done, false);
        }
        if step <= MARI_STEP_TOL * size {
            return (p, done, true);
        }
    }
    (p, budget, false)
}

/// Newton's method continued in γ = 1 − ζ² towards `gamma`, from halfway
/// between γ = 1 (ζ = 0) and the critical γ_c = 1 − 1/M(A)² (`critical`), where
/// the iteration converges quickly: each solve starts from the last P, whose
/// gain stabilises the next γ when the step is small enough, so the step
/// (the gap to γ_c halved) is shortened until it does. None when it
/// cannot get there.
fn continued_mari(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    gamma: f64,
    critical: f64,
) -> Option<(DMatrix<f64>, usize)> {
    let mut at = critical + 0.5 * (1.0 - critical);
    if at.is_nan() || at <= gamma {
        return None;
    }
    let (mut p, mut work, converged) = iterate_mari(a, b, q, at, q.clone(), MARI_NEWTON_AFTER);
    if !converged {
        return None;
    }
    let positive = |p: &DMatrix<f64>, g: f64| {
        spectrum::sorted_eigenvalues(p.clone())[0] > 0.0
            && spectrum::sorted_eigenvalues(mari_residual(a, b, p, g))[0] > 0.0
    };
    let mut solves = 0;
    while at > gamma {
        let mut shrink = 0.5;
        loop {
            solves += 1;
            if solves > MARI_CONTINUATION_STEPS {
                return None;
            }
            let next = (critical + (at - critical) * shrink).max(gamma);
            match newton_mari(a, b, q, next, &p) {
                Some((candidate, steps)) if positive(&candidate, next) => {
                    (p, at) = (candidate, next);
                    work += steps;
                    break;
                }
                _ => {
                    shrink = 0.5 * (1.0 + shrink);
                    if shrink > 1.0 - 1e-6 {
                        return None;
                    }
                }
            }
        }
    }
    Some((p, work))
}

/// A bound on the round-off in the computed residual of eq. (6) at P: each of
/// its terms is a sum of a few n-term products, so its error is within n ε
/// times their sizes (Frobenius norms, a few times over).
fn mari_round_off(a: &DMatrix<f64>, b: &DMatrix<f64>, p: &DMatrix<f64>, gamma: f64) -> f64 {
    let n = a.nrows() as f64;
    let pb = p * b;
    let bpb = (b.transpose() * &pb)[(0, 0)].abs();
    let apb = a.transpose() * &pb;
    let terms = p.norm() + a.norm() * a.norm() * p.norm() + gamma * apb.norm_squared() / bpb;
    4.0 * n * f64::EPSILON * terms
}

/// Solves eq. (6) for ζ by iterating P ← AᵀPA − (1−ζ²)AᵀPB(BᵀPB)⁻¹BᵀPA + Q from
/// P = Q = I (the iteration is monotone from there) — handing a slow iteration
/// to Newton's method after [`MARI_NEWTON_AFTER`] steps, and going on iterating
/// if Newton's answer is no certificate — then accepts P only if the
/// residual is positive definite with a margin.
pub fn solve_mari(dynamics: &Dynamics, zeta: f64) -> Result<MariSolution> {
    let (a, b) = (dynamics.a(), dynamics.b());
    let n = dynamics.n();
    let gamma = 1.0 - zeta * zeta;
    let q = DMatrix::<f64>::identity(n, n);
    let m = dynamics.unstable_product();
    // Accepted only with the residual positive definite beyond its round-off,
    // and P itself positive definite: the certificate, however P was found.
    let certified = |p: &DMatrix<f64>| -> Option<f64> {
        if !p.iter().all(|v| v.is_finite()) {
            return None;
        }
        let min_eig = spectrum::sorted_eigenvalues(mari_residual(a, b, p, gamma))[0];
        let p_min = spectrum::sorted_eigenvalues(p.clone())[0];
        (min_eig > MARI_PD_MARGIN * mari_round_off(a, b, p, gamma) && p_min > 0.0)
            .then(|| min_eig / p.norm())
    };
    let solution = |p: DMatrix<f64>, iterations: usize, converged: bool| {
        certified(&p).map(|residual_margin| MariSolution {
            p,
            iterations,
            converged,
            residual_margin,
        })
    };
    let (p, mut iterations, converged) =
        iterate_mari(a, b, &q, gamma, q.clone(), MARI_NEWTON_AFTER);
    let mut found = if converged {
        solution(p.clone(), iterations, true)
    } else {
        continued_mari(a, b, &q, gamma, 1.0 - 1.0 / (m * m))
            .and_then(|(p, work)| solution(p, iterations + work, true))
    };
    if found.is_none() && !converged {
        // Newton could not get there: the iteration has the rest of its budget.
        let (p, more, converged) =
            iterate_mari(a, b, &q, gamma, p, MARI_MAX_ITERATIONS - MARI_NEWTON_AFTER);
        iterations += more;
        found = solution(p, iterations, converged);
    }
    found.ok_or(Error::MariFailed {
        iterations,
        zeta,
        inv_m: 1.0 / m,
    })
}

/// Eq. (5): K = 2/(λ_lo+λ_hi) · BᵀPA/(BᵀPB).
pub fn gain_from_p(dynamics: &Dynamics, p: &DMatrix<f64>, lo: f64, hi: f64) -> DMatrix<f64> {
    let (a, b) = (dynamics.a(), dynamics.b());
    let bpb = (b.transpose() * p * b)[(0, 0)];
    (b.transpose() * p * a) * (2.0 / ((lo + hi) * bpb))
}

/// Where a spectral radius was taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RadiusBasis {
    /// Over the actual eigenvalues (dense spectrum known).
    Eigenvalues,
    /// Over a grid of the interval [lo, hi] including both ends: an upper bound on
    /// the radius over the eigenvalues, used when only the extremes are known.
    Interval,
}

/// The closed-loop spectral radius of a gain over one spectrum.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LoopRadius {
    /// max ρ(A − λBK) over the modes.
    pub radius: f64,
    /// The λ attaining it.
    pub worst_lambda: f64,
    /// Eigenvalues or interval.
    pub basis: RadiusBasis,
}

/// max ρ(A − λBK) over the modes of a spectrum: λ2..λN for L (`leaderless`), all
/// λ̄ for L̄(S); over a grid of [lo, hi] when the eigenvalues inside are unknown.
pub fn loop_radius(
    dynamics: &Dynamics,
    k: &DMatrix<f64>,
    s: &Spectrum,
    leaderless: bool,
) -> LoopRadius {
    let grid: Vec<f64>;
    let (modes, basis): (&[f64], _) = match s.modes(leaderless) {
        Some(m) => (m, RadiusBasis::Eigenvalues),
        None => {
            grid = (0..INTERVAL_GRID)
                .map(|i| s.lo + (s.hi - s.lo) * i as f64 / (INTERVAL_GRID - 1) as f64)
                .collect();
            (&grid, RadiusBasis::Interval)
        }
    };
    let mut best = LoopRadius {
        radius: f64::NEG_INFINITY,
        worst_lambda: f64::NAN,
        basis,
    };
    for &l in modes {
        let r = dynamics.mode_radius(k, l);
        if r > best.radius {
            best.radius = r;
            best.worst_lambda = l;
        }
    }
    best
}

/// A designed gain with everything behind it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Design {
    /// Which design ("leaderless", "grounded", "robust").
    pub kind: &'static str,
    /// Grounded nodes the design is for (empty for leaderless/robust).
    pub ground: Vec<usize>,
    /// The gain K (1×n).
    pub k: Vec<f64>,
    /// The interval [λ_lo, λ_hi] it covers.
    pub interval: [f64; 2],
    /// ζ used.
    pub zeta: f64,
    /// The admissible ζ range.
    pub zeta_range: ZetaRange,
    /// M(A).
    pub unstable_product: f64,
    /// δ of the interval's ratio (∞ written "inf" in JSON).
    #[serde(serialize_with = "crate::analysis::ser_f64_inf")]
    pub delta: f64,
    /// P of the MARI, row by row.
    pub p: Vec<Vec<f64>>,
    /// Riccati iterations run.
    pub mari_iterations: usize,
    /// Whether the Riccati iteration reached its fixed point (the residual test decides).
    pub mari_converged: bool,
    /// λ_min(residual)/‖P‖ > 0: the certificate.
    pub mari_residual_margin: f64,
    /// Closed-loop radius on the spectrum the design is for.
    pub spectral_radius: LoopRadius,
    /// For `robust`: the worst radius over all single-node groundings, and its node.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub worst_grounding: Option<(usize, LoopRadius)>,
}

/// Where ζ is tried in its admissible range when none is asked for, as
/// fractions of the way from its lower end to its upper: the midpoint first
/// (the documented default), then ever nearer either end. At a thin margin
/// (δ̄ just above M(A)) the midpoint may certify nothing where another ζ does.
pub const ZETA_SEARCH: [f64; 9] = [0.5, 0.25, 0.75, 0.1, 0.9, 0.03, 0.97, 0.01, 0.99];

/// Designs K for the interval [lo, hi] at ζ = `zeta`, or, without one, at the
/// first ζ of [`ZETA_SEARCH`] that certifies a gain; refused with the numbers
/// when none does.
fn design_interval(
    dynamics: &Dynamics,
    lo: f64,
    hi: f64,
    zeta: Option<f64>,
    what: &str,
) -> Result<(DMatrix<f64>, f64, ZetaRange, MariSolution)> {
    let range = zeta_range(dynamics, lo, hi, what)?;
    if let Some(z) = zeta {
        range.check(z)?;
        return design_at(dynamics, lo, hi, z, range);
    }
    let mut last = None;
    for f in ZETA_SEARCH {
        let z = range.lo + f * (range.hi - range.lo);
        if range.check(z).is_err() {
            continue;
        }
        match design_at(dynamics, lo, hi, z, range) {
            Ok(parts) => return Ok(parts),
            Err(e @ (Error::MariFailed { .. } | Error::VerificationFailed { .. })) => {
                last = Some(e);
            }
            Err(e) => return Err(e),
        }
    }
    Err(Error::NoZetaCertifies {
        what: what.to_string(),
        tried: ZETA_SEARCH.len(),
        lo: range.lo,
        hi: range.hi,
        last: last.map_or_else(
            || "no ζ of the range was admissible".into(),
            |e| e.to_string(),
        ),
    })
}

/// K for [lo, hi] at one ζ, checked on the interval's ends and a grid between.
fn design_at(
    dynamics: &Dynamics,
    lo: f64,
    hi: f64,
    zeta: f64,
    range: ZetaRange,
) -> Result<(DMatrix<f64>, f64, ZetaRange, MariSolution)> {
    let sol = solve_mari(dynamics, zeta)?;
    let k = gain_from_p(dynamics, &sol.p, lo, hi);
    // The interval ends and a grid between: the certificate promises all of them.
    for i in 0..INTERVAL_GRID {
        let l = lo + (hi - lo) * i as f64 / (INTERVAL_GRID - 1) as f64;
        let rho = dynamics.mode_radius(&k, l);
        if rho >= 1.0 {
            return Err(Error::VerificationFailed { lambda: l, rho });
        }
    }
    Ok((k, zeta, range, sol))
}

fn verify(r: LoopRadius) -> Result<LoopRadius> {
    if r.radius < 1.0 {
        Ok(r)
    } else {
        Err(Error::VerificationFailed {
            lambda: r.worst_lambda,
            rho: r.radius,
        })
    }
}

#[allow(clippy::too_many_arguments)]
fn finish(
    kind: &'static str,
    ground: Vec<usize>,
    dynamics: &Dynamics,
    lo: f64,
    hi: f64,
    parts: (DMatrix<f64>, f64, ZetaRange, MariSolution),
    radius: LoopRadius,
    worst_grounding: Option<(usize, LoopRadius)>,
) -> Design {
    let (k, zeta, range, sol) = parts;
    Design {
        kind,
        ground,
        k: k.iter().copied().collect(),
        interval: [lo, hi],
        zeta,
        zeta_range: range,
        unstable_product: dynamics.unstable_product(),
        delta: consensus::delta(spectrum::ratio(lo, hi)),
        p: (0..sol.p.nrows())
            .map(|i| sol.p.row(i).iter().copied().collect())
            .collect(),
        mari_iterations: sol.iterations,
        mari_converged: sol.converged,
        mari_residual_margin: sol.residual_margin,
        spectral_radius: radius,
        worst_grounding,
    }
}

/// The leaderless design: K for [λ2, λN].
pub fn leaderless(
    g: &Graph,
    dynamics: &Dynamics,
    zeta: Option<f64>,
    method: Method,
) -> Result<Design> {
    let s = spectrum::laplacian_spectrum(g, method, false)?;
    leaderless_for(&s, dynamics, zeta)
}

/// The leaderless design for an already computed spectrum of L.
pub fn leaderless_for(s: &Spectrum, dynamics: &Dynamics, zeta: Option<f64>) -> Result<Design> {
    let parts = design_interval(dynamics, s.lo, s.hi, zeta, "the leaderless network")?;
    let radius = verify(loop_radius(dynamics, &parts.0, s, true))?;
    Ok(finish(
        "leaderless",
        vec![],
        dynamics,
        s.lo,
        s.hi,
        parts,
        radius,
        None,
    ))
}

/// The grounded design (countermeasure 2a): K for [λ̄1, λ̄max] of L̄(S).
pub fn grounded(
    g: &Graph,
    ground: &GroundSet,
    dynamics: &Dynamics,
    zeta: Option<f64>,
    method: Method,
) -> Result<Design> {
    let s = spectrum::grounded_spectrum(g, ground, method, false)?;
    grounded_for(&s, ground, dynamics, zeta)
}

/// The grounded design for an already computed spectrum of L̄(S).
pub fn grounded_for(
    s: &Spectrum,
    ground: &GroundSet,
    dynamics: &Dynamics,
    zeta: Option<f64>,
) -> Result<Design> {
    let what = format!("the network grounded at {:?}", ground.nodes());
    let parts = design_interval(dynamics, s.lo, s.hi, zeta, &what)?;
    let radius = verify(loop_radius(dynamics, &parts.0, s, false))?;
    Ok(finish(
        "grounded",
        ground.nodes().to_vec(),
        dynamics,
        s.lo,
        s.hi,
        parts,
        radius,
        None,
    ))
}

/// The spectra the robust design covers: L's, and L̄({v}) for every node v.
#[allow(clippy::type_complexity)]
pub fn robust_spectra(g: &Graph, method: Method) -> Result<(Spectrum, Vec<(usize, Spectrum)>)> {
    let full = spectrum::laplacian_spectrum(g, method, false)?;
    let mut singles = Vec::with_capacity(g.n());
    for v in 0..g.n() {
        let s = GroundSet::new(g.n(), &[v])?;
        singles.push((v, spectrum::grounded_spectrum(g, &s, method, false)?));
    }
    Ok((full, singles))
}

/// The robust design's interval [min_v λ̄1({v}), λN].
pub fn robust_interval(full: &Spectrum, singles: &[(usize, Spectrum)]) -> (f64, f64) {
    let lo = singles
        .iter()
        .map(|(_, s)| s.lo)
        .fold(f64::INFINITY, f64::min);
    (lo, full.hi)
}

/// The robust design (section 5, item 1): one K for the leaderless network and
/// every single-node grounding, covering [min_v λ̄1({v}), λN]. By interlacing
/// λ̄max({v}) ≤ λN, so this interval holds every mode of every case.
pub fn robust(g: &Graph, dynamics: &Dynamics, zeta: Option<f64>, method: Method) -> Result<Design> {
    let (full, singles) = robust_spectra(g, method)?;
    let (lo, hi) = robust_interval(&full, &singles);
    let parts = design_interval(
        dynamics,
        lo,
        hi,
        zeta,
        "the robust design (leaderless and every single grounding)",
    )?;
    let radius = verify(loop_radius(dynamics, &parts.0, &full, true))?;
    let mut worst: Option<(usize, LoopRadius)> = None;
    for (v, s) in &singles {
        let r = verify(loop_radius(dynamics, &parts.0, s, false))?;
        if worst.is_none_or(|(_, w)| r.radius > w.radius) {
            worst = Some((*v, r));
        }
    }
    Ok(finish(
        "robust",
        vec![],
        dynamics,
        lo,
        hi,
        parts,
        radius,
        worst,
    ))
}

/// Formats "M(A) vs δ" for human output.
pub fn consensusability_line(m: f64, delta: f64, symbol: &str) -> String {
    format!(
        "M(A) = {m:.6} {} {symbol} = {}",
        if consensus::consensusable(m, delta) {
            "<"
        } else {
            ">="
        },
        fmt_delta(delta)
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{self, RegularMethod};

    fn dyn_(a: &str) -> Dynamics {
        Dynamics::parse(a, "0;1").unwrap()
    }

    #[test]
    fn section_6_1_gain_is_stable_exactly_on_its_interval() {
        // A − λBK = [[1,1],[−λk1, 1−λk2]]; Jury: Schur ⇔ 0 < λ < 4/(2k2 − k1).
        let d = dyn_("1,1;0,1");
        let k = d.parse_gain("0.0157,0.1826").unwrap();
        let edge: f64 = 4.0 / (2.0 * 0.1826 - 0.0157);
        assert!((edge - 11.445).abs() < 1e-3);
        assert_eq!(
            d.mode_radius(&k, 0.0),
            1.0,
            "λ = 0 is the Jordan block itself"
        );
        for i in 1..1000 {
            let l = edge * i as f64 / 1000.0;
            assert!(d.mode_radius(&k, l) < 1.0, "λ = {l}");
        }
        assert!(d.mode_radius(&k, edge * (1.0 - 1e-9)) < 1.0);
        assert!(d.mode_radius(&k, edge * (1.0 + 1e-9)) > 1.0);
        assert!(d.mode_radius(&k, -1e-6) > 1.0);
    }

    #[test]
    fn near_its_limit_the_mari_is_certified_by_newtons_method() {
        // ζ within 10⁻⁵ of 1/M(A): the fixed-point iteration's rate is about
        // (ζ M)² → 1, far too slow for its budget; Newton's method, from where it
        // stands, solves the equation, and the certificate holds: the residual
        // is Q = I to round-off and positive definite.
        for (a, m) in [
            ("1.2,1;0,1", 1.2),
            ("1.07,1;0,1", 1.07),
            ("1.1,0.3;0,0.95", 1.1),
        ] {
            let d = dyn_(a);
            assert!((d.unstable_product() - m).abs() < 1e-12);
            for gap in [1e-3, 1e-4, 1e-5] {
                let zeta = (1.0 - gap) / m;
                let sol =
                    solve_mari(&d, zeta).unwrap_or_else(|e| panic!("A = {a}, ζ = {zeta}: {e}"));
                let r = mari_residual(d.a(), d.b(), &sol.p, 1.0 - zeta * zeta);
                let off = (&r - DMatrix::<f64>::identity(2, 2)).norm();
                assert!(off < 1e-3, "A = {a}, ζ = {zeta}: R = {r}");
                assert!(sol.residual_margin > 0.0, "{sol:?}");
                if gap <= 1e-5 {
                    assert!(
                        (MARI_NEWTON_AFTER..2 * MARI_NEWTON_AFTER).contains(&sol.iterations),
                        "A = {a}, ζ = {zeta}: {} iterations: Newton was not what solved it",
                        sol.iterations
                    );
                }
            }
            // At 1/M(A) itself no P exists: still refused.
            assert!(solve_mari(&d, 1.0 / m).is_err(), "A = {a}");
        }
    }

    #[test]
    fn designed_gain_makes_every_mode_schur() {
        for seed in 0..10 {
            let g = generate::random_regular(20, 6, seed, RegularMethod::Auto).unwrap();
            for a in ["1.07,1;0,1", "1,1;0,1", "0.9,0.5;0,0.8", "1.2,0;0,0.5"] {
                let d = Dynamics::parse(a, "0;1")
                    .or_else(|_| Dynamics::parse(a, "1;1"))
                    .unwrap();
                let design = match leaderless(&g, &d, None, Method::Dense) {
                    Ok(x) => x,
                    Err(Error::NotConsensusable { .. }) => continue,
                    Err(e) => panic!("{e}"),
                };
                let k = d.gain(&design.k).unwrap();
                let e = spectrum::laplacian_spectrum(&g, Method::Dense, true).unwrap();
                for &l in &e.eigenvalues.unwrap()[1..] {
                    assert!(d.mode_radius(&k, l) < 1.0, "seed {seed} A {a} λ {l}");
                }
                assert!(design.mari_residual_margin > 0.0);
            }
        }
    }

    #[test]
    fn zeta_bounds_and_errors() {
        let g = generate::random_regular(20, 6, 1, RegularMethod::Auto).unwrap();
        let d = dyn_("1.07,1;0,1");
        let s = spectrum::laplacian_spectrum(&g, Method::Dense, false).unwrap();
        let range = zeta_range(&d, s.lo, s.hi, "x").unwrap();
        assert!((range.hi - 1.0 / 1.07).abs() < 1e-15);
        assert!((range.lo - 1.0 / s.delta()).abs() < 1e-12);
        assert!(matches!(
            leaderless_for(&s, &d, Some(range.hi)),
            Err(Error::ZetaOutOfRange { .. })
        ));
        assert!(matches!(
            leaderless_for(&s, &d, Some(range.lo * 0.99)),
            Err(Error::ZetaOutOfRange { .. })
        ));
        // Close to 1/M the iteration is slow, but a certificate is still found.
        let near = leaderless_for(&s, &d, Some(range.lo + 0.999 * (range.hi - range.lo))).unwrap();
        assert!(near.spectral_radius.radius < 1.0);
        // At the lower end the interval is just covered.
        let low = leaderless_for(&s, &d, Some(range.lo)).unwrap();
        assert!(low.spectral_radius.radius < 1.0);
    }

    #[test]
    fn not_consensusable_names_both_numbers() {
        let g = generate::cycle(30).unwrap();
        let d = dyn_("1.5,1;0,1");
        let e = leaderless(&g, &d, None, Method::Dense).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("M(A) = 1.5") && msg.contains("δ = 1.0"),
            "{msg}"
        );
    }

    #[test]
    fn robust_design_survives_every_single_grounding() {
        let g = generate::random_regular(16, 6, 4, RegularMethod::Auto).unwrap();
        let d = dyn_("1.02,1;0,1");
        let design = robust(&g, &d, None, Method::Dense).unwrap();
        let k = d.gain(&design.k).unwrap();
        for v in 0..16 {
            let s = GroundSet::new(16, &[v]).unwrap();
            let e = spectrum::grounded_spectrum(&g, &s, Method::Dense, true).unwrap();
            for &l in e.eigenvalues.as_deref().unwrap() {
                assert!(d.mode_radius(&k, l) < 1.0);
            }
        }
        assert!(design.worst_grounding.unwrap().1.radius < 1.0);
        // With A = 1.07 no robust gain exists on these graphs: an error, not a number.
        let g20 = generate::random_regular(20, 6, 1, RegularMethod::Auto).unwrap();
        assert!(matches!(
            robust(&g20, &dyn_("1.07,1;0,1"), None, Method::Dense),
            Err(Error::NotConsensusable { .. })
        ));
    }
}
