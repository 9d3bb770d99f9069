//! The measured rates: each regime's predicted rate gets a rate identified from
//! the deviation vectors the defender collected over the regime's fit window
//! (the modes of the least-squares linear map from one step's deviation to the
//! next, [`slowest_mode`]); where the deviation does not follow one linear map
//! (a leader driven from outside), the fit [`rundir::rates`] defines, over a
//! norm of it.

use nalgebra::DMatrix;
use rundir::rates::{
    Fit, MODE_FIT_SKIP, RATE_FIT_MIN, RATE_FIT_SKIP, RATE_FIT_STEPS, ROUND_OFF, fit_window,
};
use rundir::summary::Rate;

/// Where a graph mode's signal stops counting: at or below this fraction of
/// ‖x(k)‖ its relative round-off exceeds 1e-7, too coarse to identify its map.
pub const MODE_FLOOR: f64 = 1e-9;
/// Singular values of a mode's data below this fraction of the largest are
/// directions the data never explored: the map is identified without them.
pub const MODE_RANK_TOL: f64 = 1e-8;
/// How far, relative to the data, each step may be from the identified map's
/// image of the one before for the map to count as the mode's dynamics (exact
/// dynamics leave round-off, about 1e-12; a leader driven from outside leaves
/// far more).
pub const MODE_RESIDUAL_TOL: f64 = 1e-6;

/// What the defender records of every step for the fits.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// D(k).
    pub disagreement: Vec<f64>,
    /// ‖x(k)‖: the round-off floor's scale.
    pub norm: Vec<f64>,
    /// ‖x(k) − x(k − 1)‖ over every agent (0 at k = 0).
    pub increment: Vec<f64>,
    /// Whether every leader of the regime in force stood still from k − 1 to k.
    pub leaders_still: Vec<bool>,
    /// ‖e(k) − e(k − 1)‖ of the deviation from the mean e, while an agent adds
    /// a constant input (0 otherwise, and at k = 0): it then decays at the
    /// leaderless rate, as D settles at the offset the input holds.
    pub deviation_increment: Vec<f64>,
}

/// What kind of regime a rate belongs to: what its deviation is fitted from.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RegimeKind {
    /// Its leaders (agents out of the law that do not listen, or grounded),
    /// ascending.
    pub leaders: Vec<usize>,
    /// The gain in force.
    pub k: Vec<f64>,
    /// Agents that listen add constant inputs (a disturbance).
    pub forced: bool,
}

/// A regime's fit window as the run collects it: the deviation from the mean,
/// e_i(k) = x_i(k) − h_i − mean_j (x_j(k) − h_j), of every agent, stacked, for
/// steps `from − 1 ..` (the increments need the step before).
#[derive(Debug, Clone)]
pub struct Window {
    /// The rate (index in the defender's rates) it measures.
    pub rate: usize,
    /// The first step fitted: [`MODE_FIT_SKIP`] after the regime began.
    pub from: usize,
    /// The last step it would fit if the regime and the run last.
    pub to: usize,
    /// Numbers per step: agents × state dimension.
    pub width: usize,
    data: Vec<f64>,
}

impl Window {
    /// The window of rate `rate`, whose regime began at `began`, for states of
    /// `width` numbers; it collects from the step before its first.
    pub fn open(rate: usize, began: u64, width: usize) -> Window {
        let from = began as usize + MODE_FIT_SKIP;
        Window {
            rate,
            from,
            to: from + RATE_FIT_STEPS,
            width,
            data: Vec::with_capacity(width * (RATE_FIT_STEPS + 2)),
        }
    }

    /// The step the window collects from.
    pub fn first(&self) -> usize {
        self.from - 1
    }

    /// Appends the next step's deviation (`width` numbers).
    pub fn push(&mut self, e: impl IntoIterator<Item = f64>) {
        self.data.extend(e);
    }

    /// The last step collected, if any.
    pub fn last(&self) -> Option<usize> {
        (self.data.len() / self.width.max(1))
            .checked_sub(1)
            .map(|n| self.first() + n)
    }

    /// Whether it holds every step it would fit.
    pub fn full(&self) -> bool {
        self.last().is_some_and(|l| l >= self.to)
    }

    fn at(&self, k: usize) -> &[f64] {
        let i = (k - self.first()) * self.width;
        &self.data[i..i + self.width]
    }
}

/// Why a window gave no modal rate.
#[derive(Debug, Clone, PartialEq)]
pub enum NoModes {
    /// Too little of it: the run or the regime ended, or the deviation reached
    /// the round-off floor. No fit of any kind can say more.
    Short(String),
    /// The deviation does not follow one linear map over the window (a leader
    /// driven from outside): a fit of its norm says what it can.
    Nonlinear(String),
}

/// A window's modal fit and the series it was made on, or why there is none.
pub type ModalFit = Result<ModesFound, NoModes>;

/// What a window's graph modes say.
#[derive(Debug, Clone, PartialEq)]
pub struct ModesFound {
    /// The rate, its window and a caveat.
    pub fit: Fit,
    /// The series it was made on.
    pub series: &'static str,
    /// When the data carried none of the predicted slowest mode: the radius
    /// the theory predicts over the modes they did carry.
    pub excited: Option<f64>,
}

/// The rate of the window `w`, ended at step `end` (the regime's or the run's
/// last), on the graph `graph`. The network is decoupled by the eigenvectors of
/// the Laplacian the regime's followers see — L, or L̄(S) with the leaders S
/// removed — as in the paper: each graph mode of eigenvalue λ carries an
/// n-vector whose map from one step to the next [`mode_rate`] identifies from
/// the data alone (its eigenvalues are those of A − λBK, if the runtime does
/// what the theory says). The rate is the largest among the modes the data
/// show above round-off. What is decomposed is the followers' deviation from
/// the leaders' state (from the mean when there are none) — or, when every
/// leader stood still throughout (the followers settle at the fixed point the
/// leaders hold them at) or listening agents add constant inputs (D settles at
/// the offset they hold), its increments, which then follow the regime's
/// dynamics exactly. Leaders on different moving trajectories drive the
/// followers from outside: refused as [`NoModes::Nonlinear`].
pub fn fit_modes(
    w: &Window,
    end: usize,
    trace: &Trace,
    kind: &RegimeKind,
    graph: &topology::Graph,
    model: Option<&topology::Dynamics>,
) -> ModalFit {
    let from = w.from;
    let to = w.to.min(end).min(w.last().unwrap_or(0));
    if w.last().is_none() || to < from + RATE_FIT_MIN {
        return Err(NoModes::Short(format!(
            "the regime or the run ended {} steps into the window; a fit needs {RATE_FIT_MIN}",
            (to + 1).saturating_sub(from)
        )));
    }
    let n = graph.n();
    let dim = w.width / n.max(1);
    if dim == 0 || dim * n != w.width || kind.leaders.iter().any(|&l| l >= n) {
        return Err(NoModes::Short(format!(
            "a window of {} numbers per step does not fit {n} agents and leaders {:?}",
            w.width, kind.leaders
        )));
    }
    let leaders = &kind.leaders;
    let still = !leaders.is_empty()
        && trace
            .leaders_still
            .get(from..=to)
            .is_some_and(|s| s.iter().all(|&s| s));
    let increments = still || kind.forced;
    let followers: Vec<usize> = (0..n)
        .filter(|v| leaders.binary_search(v).is_err())
        .collect();
    if followers.is_empty() {
        return Err(NoModes::Short(
            "every agent is a leader: nothing follows".into(),
        ));
    }
    let (steps, last) = followers_series(w, trace, kind, &followers, dim, (from, to), still)?;
    if steps.len() <= RATE_FIT_MIN {
        return Err(NoModes::Short(format!(
            "the deviation reached the round-off floor ({ROUND_OFF:e}·‖x‖) {} steps into the window",
            steps.len()
        )));
    }
    let laplacian = if leaders.is_empty() {
        topology::spectrum::laplacian(graph)
    } else {
        let set = topology::GroundSet::new(n, leaders)
            .map_err(|e| NoModes::Short(format!("the leaders: {e}")))?;
        topology::spectrum::grounded_laplacian(graph, &set)
    };
    let eig = laplacian.symmetric_eigen();
    // The consensus mode (λ1 = 0 of L) is not a disagreement.
    let skip = leaders.is_empty().then(|| eig.eigenvalues.imin());
    let projected: Vec<DMatrix<f64>> = steps
        .iter()
        .map(|s| eig.eigenvectors.transpose() * s)
        .collect();
    let (mut rate, mut measured, mut driven) = (f64::NEG_INFINITY, 0usize, 0usize);
    // What the theory predicts for the modes the data carried, and for the
    // slowest they did not (λ, ρ).
    let gain = model.and_then(|d| d.gain(&kind.k).ok());
    let predict = |j: usize| {
        model
            .zip(gain.as_ref())
            .map(|(d, k)| d.mode_radius(k, eig.eigenvalues[j]))
    };
    let (mut carried, mut missing) = (f64::NEG_INFINITY, None::<(f64, f64)>);
    for j in (0..followers.len()).filter(|&j| Some(j) != skip) {
        let ys: Vec<Vec<f64>> = projected
            .iter()
            .map(|p| p.row(j).iter().copied().collect())
            .collect();
        let norms = &trace.norm[from..=last];
        match mode_rate(&ys, norms) {
            ModeRate::Rate(r) => {
                measured += 1;
                rate = rate.max(r);
                carried = carried.max(predict(j).unwrap_or(f64::NEG_INFINITY));
            }
            ModeRate::Driven => driven += 1,
            ModeRate::Faint => {
                if let Some(rho) = predict(j)
                    && missing.is_none_or(|(_, m)| rho > m)
                {
                    missing = Some((eig.eigenvalues[j], rho));
                }
            }
        }
    }
    // One mode off a linear map is enough: the decoupling holds only while
    // the whole network follows the regime's law.
    if driven > 0 {
        return Err(NoModes::Nonlinear(format!(
            "{driven} of the graph modes follow no linear map over the window (they leave more \
             than {MODE_RESIDUAL_TOL:e} of their data unexplained): something drives them from \
             outside"
        )));
    }
    if measured == 0 {
        return Err(NoModes::Short(format!(
            "no graph mode stayed above {MODE_FLOOR:e}·‖x‖ for {RATE_FIT_MIN} steps"
        )));
    }
    let mut caveats = Vec::new();
    // The slowest predicted mode absent from the data (its eigenvector
    // orthogonal to the deviation, as a symmetry of the graph can make it):
    // the deviation decays at the slowest mode present instead.
    let excited = match missing {
        Some((lambda, rho)) if rho > carried + MISSING_TOL && carried.is_finite() => {
            caveats.push(format!(
                "the graph mode λ = {lambda:.5} (ρ = {rho:.5}) carried no deviation above \
                 {MODE_FLOOR:e}·‖x‖ in this run; the {measured} modes it carried predict {carried:.5}"
            ));
            Some(carried)
        }
        _ => None,
    };
    let series = if increments {
        "graph modes of the increments"
    } else {
        "graph modes"
    };
    Ok(ModesFound {
        fit: (
            rate,
            [from as u64, last as u64],
            (!caveats.is_empty()).then(|| caveats.join("; ")),
        ),
        series,
        excited,
    })
}

/// The followers' deviation over steps `from..=to` of the window, each step as
/// a followers × dim matrix, up to the last step above the round-off floor (that
/// step is returned too): from the first leader's state (all leaders share it
/// when they move; Nonlinear when they part), or from 0 without leaders — or its
/// increments, when the leaders stood `still` or listening agents are forced.
fn followers_series(
    w: &Window,
    trace: &Trace,
    kind: &RegimeKind,
    followers: &[usize],
    dim: usize,
    (from, to): (usize, usize),
    still: bool,
) -> Result<(Vec<DMatrix<f64>>, usize), NoModes> {
    let leaders = &kind.leaders;
    let increments = still || kind.forced;
    // The followers' deviation from the first leader (all leaders share its
    // state when they move), or from the mean.
    let signal = |k: usize| -> Result<Vec<f64>, NoModes> {
        let e = w.at(k);
        let base: &[f64] = match leaders.first() {
            Some(&l) => &e[l * dim..(l + 1) * dim],
            None => &[0.0; law::MAX_DIM][..dim],
        };
        if !still {
            let scale = trace.norm.get(k).copied().unwrap_or(0.0);
            for &l in leaders.iter().skip(1) {
                let apart = (0..dim)
                    .map(|c| (e[l * dim + c] - base[c]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if apart > SHARED * scale.max(f64::MIN_POSITIVE) {
                    return Err(NoModes::Nonlinear(format!(
                        "leaders {} and {l} move on different trajectories (step {k}): they \
                         drive the followers from outside",
                        leaders[0]
                    )));
                }
            }
        }
        Ok(followers
            .iter()
            .flat_map(|&v| (0..dim).map(move |c| e[v * dim + c] - base[c]))
            .collect())
    };
    // Per step, the signal as a followers × n matrix (row-major).
    let mut steps: Vec<DMatrix<f64>> = Vec::with_capacity(to + 1 - from);
    let mut previous = if increments {
        Some(signal(from - 1)?)
    } else {
        None
    };
    let mut last = from;
    for k in from..=to {
        let now = signal(k)?;
        let v: Vec<f64> = match &previous {
            Some(p) => now.iter().zip(p).map(|(a, b)| a - b).collect(),
            None => now.clone(),
        };
        let size = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let norm = trace.norm.get(k).copied().unwrap_or(0.0);
        // At or below the floor, NaN or ∞: past what the fit may use.
        if !size.is_finite() || size <= ROUND_OFF * norm.max(f64::MIN_POSITIVE) {
            break;
        }
        steps.push(DMatrix::from_row_slice(followers.len(), dim, &v));
        last = k;
        if increments {
            previous = Some(now);
        }
    }
    Ok((steps, last))
}

/// How much faster than the slowest predicted mode the modes a run carried
/// may be before the rate is said to be theirs.
const MISSING_TOL: f64 = 1e-9;

/// How far apart, relative to ‖x(k)‖, moving leaders may be and still count
/// as sharing one state (agents grounded to follow a leader carry its state).
const SHARED: f64 = 1e-12;

/// What one graph mode's data say.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ModeRate {
    /// The spectral radius of its identified map.
    Rate(f64),
    /// Not above [`MODE_FLOOR`] long enough to say.
    Faint,
    /// Above it, but following no linear map (residual above
    /// [`MODE_RESIDUAL_TOL`]).
    Driven,
}

/// The spectral radius of the least-squares map y(k) ↦ y(k + 1) over the steps
/// where the mode's vector y stays above [`MODE_FLOOR`]·‖x(k)‖ (`norms`, one per
/// step), each step weighed alike (divided by ‖y(k)‖), on the directions the
/// data explored ([`MODE_RANK_TOL`]).
pub fn mode_rate(ys: &[Vec<f64>], norms: &[f64]) -> ModeRate {
    let above = ys
        .iter()
        .zip(norms)
        .take_while(|&(y, &x)| {
            let size = y.iter().map(|v| v * v).sum::<f64>().sqrt();
            size.is_finite() && size > MODE_FLOOR * x.max(f64::MIN_POSITIVE)
        })
        .count();
    if above <= RATE_FIT_MIN || ys[0].is_empty() {
        return ModeRate::Faint;
    }
    let (dim, m) = (ys[0].len(), above - 1);
    let mut x = DMatrix::zeros(dim, m);
    let mut y = DMatrix::zeros(dim, m);
    for k in 0..m {
        let size = ys[k].iter().map(|v| v * v).sum::<f64>().sqrt();
        for c in 0..dim {
            x[(c, k)] = ys[k][c] / size;
            y[(c, k)] = ys[k + 1][c] / size;
        }
    }
    let svd = x.clone().svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return ModeRate::Faint;
    };
    let sigma = &svd.singular_values;
    let top = sigma.iter().copied().fold(0.0, f64::max);
    let rank = sigma.iter().filter(|&&s| s > MODE_RANK_TOL * top).count();
    if rank == 0 {
        return ModeRate::Faint;
    }
    let u = u.columns(0, rank);
    // Ã = Uᵀ Y V Σ⁻¹: the map on the directions the data explored.
    let mut map = u.transpose() * &y * v_t.rows(0, rank).transpose();
    for (j, mut col) in map.column_iter_mut().enumerate() {
        col /= sigma[j];
    }
    let residual = (&y - u * (&map * (u.transpose() * &x))).norm() / y.norm();
    // NaN counts as unexplained.
    if residual.is_nan() || residual > MODE_RESIDUAL_TOL {
        return ModeRate::Driven;
    }
    ModeRate::Rate(topology::linalg::spectral_radius(&map))
}

/// Fills in the measured rate of every predicted one: the modal fit of its
/// window where there is one (`modal`, index-aligned with `rates`); where the
/// window's deviation followed no linear map, the fit of a norm instead — D, or
/// the increments' norms as [`fit_modes`] chooses its series — with the reason
/// in the note. A regime too short for a window says so.
pub fn measure(
    rates: &mut [Rate],
    trace: &Trace,
    kinds: &[RegimeKind],
    modal: &[Option<ModalFit>],
) {
    let steps: Vec<u64> = rates.iter().map(|r| r.step).collect();
    for (i, r) in rates.iter_mut().enumerate() {
        // Rates come in the order their regimes began; one that began at the
        // same step as the next (identified, then countered at once) lasted none.
        let next = steps.get(i + 1).map_or(usize::MAX, |&s| s as usize);
        if next != usize::MAX && next < r.step as usize + MODE_FIT_SKIP + RATE_FIT_MIN {
            r.note = Some(format!(
                "the regime lasted {} steps (the next began at step {next}); a fit skips \
                 {MODE_FIT_SKIP} and needs {RATE_FIT_MIN} more",
                next - r.step as usize,
            ));
            continue;
        }
        let driven = match modal.get(i).cloned().flatten() {
            Some(Ok(found)) => {
                let (rate, window, caveat) = found.fit;
                r.measured = Some(rate);
                r.window = Some(window);
                r.series = Some(found.series.to_string());
                r.note = caveat;
                r.excited = found.excited;
                continue;
            }
            Some(Err(NoModes::Short(why))) => {
                r.note = Some(why);
                continue;
            }
            Some(Err(NoModes::Nonlinear(why))) => Some(why),
            None => None,
        };
        let from = r.step as usize + RATE_FIT_SKIP;
        let to = (from + RATE_FIT_STEPS).min(next.saturating_sub(1));
        let kind = kinds.get(i).cloned().unwrap_or_default();
        let still = !kind.leaders.is_empty()
            && to >= from
            && trace
                .leaders_still
                .get(from..=to.min(trace.leaders_still.len().saturating_sub(1)))
                .is_some_and(|w| !w.is_empty() && w.iter().all(|&s| s));
        let (series, name) = if still {
            (&trace.increment, "increments")
        } else if kind.forced && kind.leaders.is_empty() {
            (&trace.deviation_increment, "deviation increments")
        } else {
            (&trace.disagreement, "disagreement")
        };
        match fit_window(series, &trace.norm, from, to) {
            Ok((rate, window, caveat)) => {
                r.measured = Some(rate);
                r.window = Some(window);
                r.series = Some(name.to_string());
                r.note = match (driven, caveat) {
                    (Some(d), Some(c)) => Some(format!("{d}; fitted on its norm: {c}")),
                    (Some(d), None) => Some(format!("{d}; fitted on its norm")),
                    (None, c) => c,
                };
            }
            Err(why) => r.note = Some(why),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y(k + 1) = G y(k) from y(0), `steps` of them.
    fn orbit(g: [[f64; 2]; 2], y0: [f64; 2], steps: usize) -> Vec<Vec<f64>> {
        let mut y = y0;
        (0..steps)
            .map(|_| {
                let now = y.to_vec();
                y = [
                    g[0][0] * y[0] + g[0][1] * y[1],
                    g[1][0] * y[0] + g[1][1] * y[1],
                ];
                now
            })
            .collect()
    }

    #[test]
    fn a_mode_map_is_identified_from_its_orbit_and_a_driven_one_refused() {
        // A non-normal map with the complex pair 0.9 ± 0.3i: ρ = √0.9.
        let g = [[0.9, 3.0], [-0.03, 0.9]];
        let rho = (0.81f64 + 0.09).sqrt();
        let ys = orbit(g, [1.0, 0.5], 120);
        let norms = vec![1.0; ys.len()];
        match mode_rate(&ys, &norms) {
            ModeRate::Rate(r) => assert!((r - rho).abs() < 1e-12, "{r} against {rho}"),
            other => panic!("{other:?}"),
        }
        // The same orbit pushed by an input that varies: no one map explains it.
        let driven: Vec<Vec<f64>> = ys
            .iter()
            .enumerate()
            .map(|(k, y)| vec![y[0] + 1e-3 * (k as f64).sin(), y[1]])
            .collect();
        assert_eq!(mode_rate(&driven, &norms), ModeRate::Driven);
        // Below MODE_FLOOR · ‖x‖ from the start: too faint to say.
        assert_eq!(mode_rate(&ys, &vec![1e12; ys.len()]), ModeRate::Faint);
        // A real dominant mode: the data soon lie along one direction, whose
        // rate is still found, and the unexplored one does not invent a larger.
        let ys = orbit([[0.95, 0.0], [0.0, 0.2]], [1.0, 1.0], 150);
        match mode_rate(&ys, &vec![1.0; ys.len()]) {
            ModeRate::Rate(r) => assert!((r - 0.95).abs() < 1e-12, "{r}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_window_collects_from_the_step_before_its_first() {
        let mut w = Window::open(0, 10, 2);
        assert_eq!((w.first(), w.from, w.to), (12, 13, 13 + RATE_FIT_STEPS));
        assert_eq!(w.last(), None);
        for k in 12..=13 + RATE_FIT_STEPS {
            assert!(!w.full());
            w.push([k as f64, -(k as f64)]);
        }
        assert!(w.full());
        assert_eq!(w.last(), Some(13 + RATE_FIT_STEPS));
        assert_eq!(w.at(20), &[20.0, -20.0]);
    }
}
