//! What a measured rate in `summary.json` is: the exp of the least-squares slope
//! of ln D over a window after its event ([`RATE_FIT_SKIP`], [`RATE_FIT_STEPS`]),
//! of |D − D_end| when D settled on a non-zero value ([`settled_value`]). The
//! runtime fits with these, the report and the figures state and draw them.

/// Steps after an event over which its growth or decay rate is fitted: transients
/// inflate short fits.
pub const RATE_FIT_STEPS: usize = 200;
/// Steps skipped after an event before the fit starts.
pub const RATE_FIT_SKIP: usize = 50;

/// The non-zero value D(k) settled on, if it did: the last 10 % of the run vary
/// by under 1e-4 relative to the last value. A frozen leader under unstable A
/// holds the followers at such a fixed point, which is not consensus, so a decay
/// after a countermeasure shows in |D(k) − D_end|, not in D.
pub fn settled_value(d: &[f64]) -> Option<f64> {
    let &end = d.last()?;
    let tail = &d[d.len() - d.len() / 10..];
    (end > 0.0 && tail.iter().all(|&v| ((v - end) / end).abs() < 1e-4)).then_some(end)
}

/// exp of the least-squares slope of ln D: the per-step rate. D oscillates when the
/// dominant closed-loop eigenvalues are complex, so a fit over many periods is
/// needed, not a ratio of two points.
pub fn fit_rate(d: &[f64]) -> f64 {
    let n = d.len() as f64;
    let mx = (n - 1.0) / 2.0;
    let my = d.iter().map(|v| v.ln()).sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, v) in d.iter().enumerate() {
        let x = i as f64 - mx;
        sxy += x * (v.ln() - my);
        sxx += x * x;
    }
    (sxy / sxx).exp()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_geometric_sequence_fits_its_ratio_and_a_settled_one_is_seen() {
        let d: Vec<f64> = (0..100).map(|k| 3.0 * 0.9f64.powi(k)).collect();
        assert!((fit_rate(&d) - 0.9).abs() < 1e-12);
        assert_eq!(settled_value(&d), None);
        let flat: Vec<f64> = (0..100).map(|k| 2.0 + 1e-9 * k as f64).collect();
        assert!((settled_value(&flat).unwrap() - 2.0).abs() < 1e-6);
        assert_eq!(settled_value(&[]), None);
    }
}
