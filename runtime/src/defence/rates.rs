//! The measured rates: after the run, each predicted rate gets the fit
//! [`rundir::rates`] defines, over the recorded D(k).

use rundir::rates::{RATE_FIT_SKIP, RATE_FIT_STEPS, fit_rate, settled_value};
use rundir::summary::{Rate, RateAfter};

/// Fits the measured rate of every predicted one from D(k). After a
/// countermeasure D may settle on a non-zero value instead of vanishing (a frozen
/// leader under unstable A holds the followers at a fixed point that is not
/// consensus), so the fit is of |D(k) − D_end| when D has settled, and of D
/// otherwise. A later event inside a window changes the dynamics: no fit.
pub fn measure(rates: &mut [Rate], d: &[f64]) {
    if d.is_empty() {
        return;
    }
    let settled_at = settled_value(d);
    let (settled, end) = (settled_at.is_some(), settled_at.unwrap_or(0.0));
    let steps: Vec<u64> = rates.iter().map(|r| r.step).collect();
    for r in rates.iter_mut() {
        let from = r.step as usize + RATE_FIT_SKIP;
        let to = from + RATE_FIT_STEPS;
        if to >= d.len() || steps.iter().any(|&s| s > r.step && (s as usize) < to) {
            continue;
        }
        let w: Vec<f64> = d[from..=to]
            .iter()
            .map(|&v| {
                if settled && r.after == RateAfter::Countermeasure {
                    (v - end).abs()
                } else {
                    v
                }
            })
            .collect();
        if w.iter().all(|&v| v > 0.0) {
            r.measured = Some(fit_rate(&w));
        }
    }
}
