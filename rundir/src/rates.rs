//! What a measured rate in `summary.json` is. The runtime identifies it from
//! the regime's deviation vectors over a window of up to [`RATE_FIT_STEPS`]
//! steps from [`MODE_FIT_SKIP`] after the regime began, ending where the next
//! regime begins or the deviation reaches the round-off floor ([`ROUND_OFF`] ×
//! ‖x(k)‖): the network is decoupled by the eigenvectors of the Laplacian its
//! followers see (L, or L̄(S) without the leaders S), each graph mode's map from
//! one step to the next is identified by least squares, and the rate is the
//! largest spectral radius among them (series `graph modes`, or `graph modes of
//! the increments` when the leaders stood still or listening agents added
//! constant inputs). Where the deviation follows no linear map (leaders driven
//! from outside), the rate is the exp of the least-squares slope of the log of
//! a norm of it — D(k), or the increments ‖x(k) − x(k − 1)‖ — from
//! [`RATE_FIT_SKIP`] after the regime began ([`fit_window`]). The report states
//! them.

/// Steps after an event over which its growth or decay rate is fitted: transients
/// inflate short fits.
pub const RATE_FIT_STEPS: usize = 200;
/// Steps skipped after an event before a fit of a norm starts: its transient
/// mixes every mode.
pub const RATE_FIT_SKIP: usize = 50;
/// Steps skipped after an event before the graph modes are identified: their
/// maps hold from the regime's first steps (agents grounded by the defender
/// land on the leader's state in the first), so no transient needs to pass.
pub const MODE_FIT_SKIP: usize = 3;

/// Relative size of the round-off floor of a deviation: below ROUND_OFF·‖x(k)‖
/// (about 500 ε) a deviation is noise of the arithmetic, not of the dynamics.
pub const ROUND_OFF: f64 = 1e-13;
/// Fewest steps a fit window may have.
pub const RATE_FIT_MIN: usize = 20;

/// A fit: the rate, its window (first and last step), and a caveat when the
/// window was cut short while the rate was still changing.
pub type Fit = (f64, [u64; 2], Option<String>);

/// The fit of `series[from..=to]`, cut at the first step whose value is at or
/// below `ROUND_OFF · norms[k]`, or why there is none. A window the floor cut
/// short may end before the slowest mode took over: when its two halves fit
/// rates more than [`RATE_SETTLED`] apart, the caveat says so.
pub fn fit_window(series: &[f64], norms: &[f64], from: usize, to: usize) -> Result<Fit, String> {
    let to = to.min(series.len().saturating_sub(1));
    if to < from + RATE_FIT_MIN {
        return Err(format!(
            "the regime or the run ended {} steps into the window; a fit needs {RATE_FIT_MIN}",
            (to + 1).saturating_sub(from)
        ));
    }
    let end = (from..=to)
        .find(|&k| {
            // At or below the floor, NaN or ∞: past what the fit may use.
            let above = series[k] > ROUND_OFF * norms[k].max(f64::MIN_POSITIVE);
            !above || !series[k].is_finite()
        })
        .map_or(to, |k| k.saturating_sub(1));
    if end < from + RATE_FIT_MIN {
        return Err(format!(
            "the deviation reached the round-off floor ({ROUND_OFF:e}·‖x‖) {} steps into the window",
            (end + 1).saturating_sub(from)
        ));
    }
    let mut caveat = None;
    if end < from + RATE_FIT_STEPS {
        let mid = (from + end) / 2;
        let (first, second) = (fit_rate(&series[from..=mid]), fit_rate(&series[mid..=end]));
        if (first - second).abs() > RATE_SETTLED {
            caveat = Some(format!(
                "the deviation reached the round-off floor at step {} while its rate was still changing ({first:.5} → {second:.5} over the window): the slowest mode had not fully taken over",
                end + 1
            ));
        }
    }
    Ok((
        fit_rate(&series[from..=end]),
        [from as u64, end as u64],
        caveat,
    ))
}

/// How much the fitted rates of a short window's two halves may differ for its
/// fit to count as the regime's rate.
pub const RATE_SETTLED: f64 = 1e-3;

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
    fn the_window_stops_at_the_round_off_floor_and_short_ones_say_why() {
        // Decays at 0.8 to 1e-16 of ‖x‖ = 1, then round-off noise.
        let series: Vec<f64> = (0..300)
            .map(|k| {
                if k < 160 {
                    0.8f64.powi(k)
                } else {
                    1e-17 * (1.0 + (k % 3) as f64)
                }
            })
            .collect();
        let norms = vec![1.0; 300];
        let (rate, window, caveat) = fit_window(&series, &norms, 50, 250).unwrap();
        assert!((rate - 0.8).abs() < 1e-12, "{rate}");
        assert_eq!(caveat, None);
        // 0.8^k > 1e-13 up to k = 134.
        assert_eq!(window, [50, 134]);
        let e = fit_window(&series, &norms, 50, 400).map(|f| f.1);
        assert_eq!(e, Ok([50, 134]), "the floor, not the run's end");
        let e = fit_window(&series, &norms, 285, 400).unwrap_err();
        assert!(e.contains("the regime or the run ended 15 steps"), "{e}");
        let e = fit_window(&series, &norms, 120, 250).unwrap_err();
        assert!(e.contains("round-off floor"), "{e}");
        // Two close modes, cut by the floor before the slower one took over.
        let two: Vec<f64> = (0..300)
            .map(|k| 0.7f64.powi(k) + 1e-3 * 0.8f64.powi(k))
            .collect();
        let (_, _, caveat) = fit_window(&two, &norms, 0, 200).unwrap();
        assert!(caveat.is_some_and(|c| c.contains("still changing")));
    }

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
