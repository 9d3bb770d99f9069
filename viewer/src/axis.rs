//! Axes and lines, alike in every figure: the range an axis covers, where its
//! ticks go, how their numbers read, and lines drawn so that the rasteriser
//! cannot throw them outside the plot.

use plotters::coord::combinators::{BindKeyPoints, LogCoord, WithKeyPoints};
use plotters::coord::ranged1d::Ranged;
use plotters::prelude::*;

/// A data range with a margin; never empty; a log range spans a decade at least.
pub(crate) fn padded(lo: f64, hi: f64, log: bool) -> (f64, f64) {
    // Axes stay within ±AXIS_LIMIT: a range that reaches f64's end (a run that
    // overflowed) has no finite padding, and an infinite axis has no ticks.
    const AXIS_LIMIT: f64 = f64::MAX / 8.0;
    let clamp = |v: f64, floor: f64| {
        if v.is_nan() {
            floor
        } else {
            v.clamp(floor, AXIS_LIMIT)
        }
    };
    if log {
        let (lo, hi) = (clamp(lo, 1e-300), clamp(hi, 1e-300));
        if hi <= lo {
            return (lo / 10.0, clamp(lo * 10.0, 1e-300));
        }
        let m = (hi / lo).powf(0.05);
        let (lo, hi) = (clamp(lo / m, 1e-300), clamp(hi * m, 1e-300));
        // At least a decade, so that a nearly constant D still has ticks that
        // read (1, 2 and 5 times a power of ten fall inside).
        if hi / lo >= 10.0 {
            (lo, hi)
        } else {
            let mid = (lo * hi).sqrt();
            let half = 10f64.sqrt();
            (clamp(mid / half, 1e-300), clamp(mid * half, 1e-300))
        }
    } else {
        if hi.partial_cmp(&lo) != Some(std::cmp::Ordering::Greater) {
            // Nothing (lo = ∞, hi = −∞) or a single value: one unit around it.
            let c = if lo.is_finite() {
                clamp(lo, -AXIS_LIMIT)
            } else {
                0.0
            };
            // One unit, unless a unit is lost in c's rounding (|c| ≫ 1).
            let w = if c + 1.0 == c { 0.05 * c.abs() } else { 1.0 };
            return (c - w, c + w);
        }
        let (lo, hi) = (clamp(lo, -AXIS_LIMIT), clamp(hi, -AXIS_LIMIT));
        let m = 0.05 * (hi - lo);
        (clamp(lo - m, -AXIS_LIMIT), clamp(hi + m, -AXIS_LIMIT))
    }
}

/// A linear axis's number, with as many decimals as the axis's span needs and
/// none trailing ("1200", "0.25", "−50").
pub(crate) fn linear_label(v: f64, span: f64) -> String {
    let decimals = if span > 0.0 && span.is_finite() {
        (1.0 - (span / 10.0).log10().floor()).clamp(0.0, 12.0) as usize
    } else {
        0
    };
    let mut t = format!("{v:.decimals$}");
    if t.contains('.') {
        t = t.trim_end_matches('0').trim_end_matches('.').to_string();
    }
    if t == "-0" {
        t = "0".into();
    }
    t.replace('-', "−")
}

/// A log axis's number as a power of ten: "10⁻³", or "2×10⁻³" between powers.
pub(crate) fn log_label(v: f64) -> String {
    if !(v > 0.0 && v.is_finite()) {
        return String::new();
    }
    let mut e = v.log10().floor() as i32;
    let mut m = (v / 10f64.powi(e)).round();
    if m >= 10.0 {
        m = 1.0;
        e += 1;
    }
    const SUP: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut exp: String = e
        .unsigned_abs()
        .to_string()
        .chars()
        .map(|c| SUP[c.to_digit(10).unwrap_or(0) as usize])
        .collect();
    if e < 0 {
        exp.insert(0, '⁻');
    }
    if m == 1.0 {
        format!("10{exp}")
    } else {
        format!("{m:.0}×10{exp}")
    }
}

/// Labels a log axis carries at most: every s-th power of ten when it spans more
/// decades than this.
const MAX_LOG_LABELS: usize = 10;
/// Light grid lines a log axis carries at most.
const MAX_LOG_LIGHT: usize = 60;

/// `m × 10^e` as the nearest f64 (parsed, so that 10⁻⁵⁹ is exactly what its label says).
fn power(m: u32, e: i32) -> f64 {
    format!("{m}e{e}").parse().unwrap_or(f64::NAN)
}

/// The ticks of a log axis over `lo..hi` (both > 0): labelled ones and light
/// ones. Over many decades, every s-th power of ten is labelled (s = 1, 2, 5,
/// 10, …, so that at most [`MAX_LOG_LABELS`] are) and the powers between are
/// light; over fewer than three, 1, 2 and 5 times each power are labelled.
/// Written here because plotters' own skips every tick below 2.2 × 10⁻¹⁶ (it
/// takes them for the axis's zero), which leaves a D that falls to 10⁻⁵⁹
/// unlabelled below 10⁻¹³.
pub(crate) fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let (lo, hi) = (lo.min(hi), lo.max(hi));
    if !(lo > 0.0 && hi.is_finite()) {
        return (Vec::new(), Vec::new());
    }
    let inside = |v: &f64| *v >= lo && *v <= hi;
    // Decades that meet the axis, and powers of ten on it.
    let (e_lo, e_hi) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let powers: Vec<i32> = (e_lo..=e_hi).filter(|&e| inside(&power(1, e))).collect();
    if powers.len() < 3 {
        let mantissas = |ms: &[u32]| -> Vec<f64> {
            (e_lo..=e_hi)
                .flat_map(|e| ms.iter().map(move |&m| power(m, e)))
                .filter(inside)
                .collect()
        };
        let mut bold = mantissas(&[1, 2, 5]);
        if bold.len() < 3 {
            bold = mantissas(&[1, 2, 3, 4, 5, 6, 7, 8, 9]);
        }
        let light = mantissas(&[1, 2, 3, 4, 5, 6, 7, 8, 9])
            .into_iter()
            .filter(|v| !bold.contains(v))
            .collect();
        return (bold, light);
    }
    // The first stride of 1, 2, 5 times a power of ten that labels few enough.
    let stride = |n: usize, most: usize| {
        (0..)
            .flat_map(|p: u32| [1, 2, 5].map(|m| m * 10usize.pow(p)))
            .find(|s| n.div_ceil(*s) <= most)
            .unwrap_or(n)
    };
    let s = stride(powers.len(), MAX_LOG_LABELS) as i32;
    let bold: Vec<f64> = powers
        .iter()
        .filter(|e| e.rem_euclid(s) == 0)
        .map(|&e| power(1, e))
        .collect();
    let light = if s == 1 {
        // One decade per label: 2 to 9 times each power between them.
        (e_lo..=e_hi)
            .flat_map(|e| (2..=9).map(move |m| power(m, e)))
            .filter(inside)
            .collect()
    } else {
        let l = stride(powers.len(), MAX_LOG_LIGHT) as i32;
        powers
            .iter()
            .filter(|e| e.rem_euclid(l) == 0 && e.rem_euclid(s) != 0)
            .map(|&e| power(1, e))
            .collect()
    };
    (bold, light)
}

/// A log axis over `lo..hi` with the ticks of [`log_ticks`].
pub(crate) fn log_axis(lo: f64, hi: f64) -> WithKeyPoints<LogCoord<f64>> {
    let (bold, light) = log_ticks(lo, hi);
    (lo..hi)
        .log_scale()
        .with_key_points(bold)
        .with_light_points(light)
}

/// Draws `points` as a line in `style`, broken where a point is not finite and
/// in pieces wherever it turns back by more than a right angle: plotters widens a
/// line wider than a pixel by mitring its corners, and at the near-reversals of
/// a dense, jagged series (thousands of steps over a thousand pixels) those
/// mitres reach far outside the plot. A piece's ends meet, so the line is whole.
pub(crate) fn draw_line<DB, X, Y>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<X, Y>>,
    points: impl IntoIterator<Item = (f64, f64)>,
    style: ShapeStyle,
) -> Result<(), String>
where
    DB: DrawingBackend,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    let mut pieces: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut piece: Vec<(f64, f64)> = Vec::new();
    let mut pixels: Vec<(i32, i32)> = Vec::new();
    for p in points {
        if !(p.0.is_finite() && p.1.is_finite()) {
            pieces.push(std::mem::take(&mut piece));
            pixels.clear();
            continue;
        }
        let q = chart.backend_coord(&p);
        if pixels.last() == Some(&q) {
            continue;
        }
        if let [.., a, b] = pixels[..] {
            let turn =
                (b.0 - a.0) as i64 * (q.0 - b.0) as i64 + (b.1 - a.1) as i64 * (q.1 - b.1) as i64;
            if turn < 0 {
                let corner = piece[piece.len() - 1];
                pieces.push(std::mem::replace(&mut piece, vec![corner]));
                pixels = vec![b];
            }
        }
        piece.push(p);
        pixels.push(q);
    }
    pieces.push(piece);
    for piece in pieces.into_iter().filter(|p| !p.is_empty()) {
        chart
            .draw_series(LineSeries::new(piece, style))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::{linear_label, log_label, log_ticks, padded};

    #[test]
    fn tick_labels_read_as_numbers_not_as_formats() {
        assert_eq!(linear_label(1200.0, 2000.0), "1200");
        assert_eq!(linear_label(-50.0, 300.0), "−50");
        assert_eq!(linear_label(0.25, 0.5), "0.25");
        assert_eq!(linear_label(0.30000000000000004, 1.0), "0.3");
        assert_eq!(linear_label(-0.0, 1.0), "0");
        assert_eq!(log_label(1e-3), "10⁻³");
        assert_eq!(log_label(100.0), "10²");
        assert_eq!(log_label(1.0), "10⁰");
        assert_eq!(log_label(2e-3), "2×10⁻³");
        assert_eq!(log_label(9.99e4), "10⁵");
    }

    #[test]
    fn axes_stay_finite_and_ordered_whatever_the_data() {
        for log in [false, true] {
            for (lo, hi) in [
                (1.0, 2.0),
                (-1e308, 1e308),
                (f64::MAX, f64::MAX),
                (f64::INFINITY, f64::NEG_INFINITY),
                (1e-320, 1e308),
                (3.0, 3.0),
            ] {
                let (a, b) = padded(lo, hi, log);
                assert!(
                    a.is_finite() && b.is_finite() && a < b,
                    "{lo}, {hi}, log {log}: {a}, {b}"
                );
            }
        }
        // Ordinary ranges are padded by 5 % as ever.
        assert_eq!(padded(0.0, 10.0, false), (-0.5, 10.5));
    }

    #[test]
    fn a_log_axis_over_many_decades_is_labelled_from_end_to_end() {
        // D from 10⁵ down to 10⁻⁵⁹: labels all the way down, evenly spaced.
        let (bold, light) = log_ticks(1e-59, 1e5);
        assert!(bold.len() <= 10 && bold.len() >= 4, "{bold:?}");
        assert!(bold.first().is_some_and(|&v| v <= 1e-50), "{bold:?}");
        assert!(bold.last().is_some_and(|&v| v >= 1e-5), "{bold:?}");
        let exps: Vec<i32> = bold.iter().map(|v| v.log10().round() as i32).collect();
        let steps: Vec<i32> = exps.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(steps.iter().all(|&s| s == steps[0] && s == 10), "{exps:?}");
        assert!(light.iter().all(|v| !bold.contains(v)) && !light.is_empty());
        // Each label reads as the power it marks.
        assert_eq!(log_label(bold[0]), "10⁻⁵⁰");
        // An axis from 10⁻¹³ to 10⁷⁴ (a diverging run) likewise.
        let (bold, _) = log_ticks(1.4e-13, 9.5e73);
        let exps: Vec<i32> = bold.iter().map(|v| v.log10().round() as i32).collect();
        assert_eq!(exps, vec![-10, 0, 10, 20, 30, 40, 50, 60, 70]);
    }

    #[test]
    fn a_log_axis_over_a_few_decades_labels_each_power_or_its_multiples() {
        let (bold, light) = log_ticks(1e-3, 2e2);
        assert_eq!(bold, vec![1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0]);
        assert!(light.contains(&2e-3) && light.contains(&9e1) && !light.contains(&3e2));
        // Less than a decade and a half: 1, 2 and 5 times the powers.
        let (bold, _) = log_ticks(3.0, 40.0);
        assert_eq!(bold, vec![5.0, 10.0, 20.0]);
        // The narrowest range padded gives still has three labels.
        let (lo, hi) = padded(70.0, 70.001, true);
        assert!(log_ticks(lo, hi).0.len() >= 3, "{lo} {hi}");
        // Nothing sensible asked: nothing drawn, no panic.
        assert_eq!(log_ticks(0.0, 1.0), (vec![], vec![]));
        assert_eq!(log_ticks(1.0, f64::INFINITY), (vec![], vec![]));
    }
}
