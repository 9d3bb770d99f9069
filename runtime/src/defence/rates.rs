//! The measured rates: after the run, each regime's predicted rate gets the fit
//! [`rundir::rates`] defines, over the deviation the defender recorded.

use rundir::rates::{RATE_FIT_SKIP, RATE_FIT_STEPS, fit_window};
use rundir::summary::Rate;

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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RegimeKind {
    /// It has leaders (agents out of the law that do not listen, or grounded).
    pub leaders: bool,
    /// Agents that listen add constant inputs (a disturbance).
    pub forced: bool,
}

/// Fits the measured rate of every predicted one. A regime's window starts
/// [`RATE_FIT_SKIP`] steps after it began and ends [`RATE_FIT_STEPS`] later,
/// before the next regime begins, or where the deviation reaches the round-off
/// floor. The deviation is D — or, when the regime has leaders and every one
/// stood still throughout the window (a frozen leader, and the agents grounded
/// to follow it), the increments: the followers then settle at the fixed point
/// the leaders hold them at (consensus only when A fixes the leaders' state),
/// and x(k) − x(k − 1) follows the regime's dynamics exactly. In a leaderless
/// regime forced by constant inputs, D settles at the offset they hold, and the
/// deviation's increments are fitted instead.
pub fn measure(rates: &mut [Rate], trace: &Trace, kinds: &[RegimeKind]) {
    let steps: Vec<u64> = rates.iter().map(|r| r.step).collect();
    for (i, r) in rates.iter_mut().enumerate() {
        let from = r.step as usize + RATE_FIT_SKIP;
        // Rates come in the order their regimes began; one that began at the
        // same step as the next (identified, then countered at once) lasted none.
        let next = steps.get(i + 1).map_or(usize::MAX, |&s| s as usize);
        if next != usize::MAX && next < from + rundir::rates::RATE_FIT_MIN {
            r.note = Some(format!(
                "the regime lasted {} steps (the next began at step {next}); a fit skips \
                 {RATE_FIT_SKIP} and needs {} more",
                next - r.step as usize,
                rundir::rates::RATE_FIT_MIN
            ));
            continue;
        }
        let to = (from + RATE_FIT_STEPS).min(next.saturating_sub(1));
        let kind = kinds.get(i).copied().unwrap_or_default();
        let still = kind.leaders
            && to >= from
            && trace
                .leaders_still
                .get(from..=to.min(trace.leaders_still.len().saturating_sub(1)))
                .is_some_and(|w| !w.is_empty() && w.iter().all(|&s| s));
        let (series, name) = if still {
            (&trace.increment, "increments")
        } else if kind.forced && !kind.leaders {
            (&trace.deviation_increment, "deviation increments")
        } else {
            (&trace.disagreement, "disagreement")
        };
        match fit_window(series, &trace.norm, from, to) {
            Ok((rate, window, caveat)) => {
                r.measured = Some(rate);
                r.window = Some(window);
                r.series = Some(name.to_string());
                r.note = caveat;
            }
            Err(why) => r.note = Some(why),
        }
    }
}
