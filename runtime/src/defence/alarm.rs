//! The consensus-loss alarm: D(k) = ‖e(k) − 1⊗ē(k)‖ every step (absolute, so it
//! works with leaders and unstable A); the alarm goes up when D(k) ≥ g·D(k − W)
//! with both above a round-off floor of [`FLOOR_REL`]·‖x(k)‖, for
//! [`DEFAULT_PERSIST`] steps in a row. A normalised measure would miss the
//! cut-input mode (its disagreement grows slower than the common trajectory); no
//! floor would alarm on round-off, which grows with A^k. W ≤ 3 false-alarms on the
//! transients of these non-normal blocks; W = 5 does not.

use rundir::summary::Event;

/// Round-off floor of the alarm, relative to ‖x(k)‖.
pub const FLOOR_REL: f64 = 1e-12;
/// Default window W of the alarm.
pub const DEFAULT_WINDOW: usize = 5;
/// Default growth factor g of the alarm.
pub const DEFAULT_GAIN: f64 = 1.02;
/// Consecutive steps the growth must persist: the section 6.1 platoon's start-up
/// transient (random velocities spread the positions before the law catches them)
/// grows D by up to 5 % over a window for a step or two; a loss of consensus keeps
/// growing.
pub const DEFAULT_PERSIST: usize = 3;

/// The alarm's state over a run: D(k) and its floor at every step, the current
/// streak of growing windows, and the step it went up (once).
#[derive(Debug, Clone)]
pub struct Alarm {
    window: usize,
    gain: f64,
    persist: usize,
    streak: usize,
    history: Vec<(f64, f64)>,
    raised: Option<u64>,
}

impl Alarm {
    /// An alarm with window `window` and growth factor `gain`.
    pub fn new(window: usize, gain: f64) -> Alarm {
        Alarm {
            window: window.max(1),
            gain,
            persist: DEFAULT_PERSIST,
            streak: 0,
            history: Vec::new(),
            raised: None,
        }
    }

    /// Takes D(k) and ‖x(k)‖; returns the alarm's event the first time it goes up.
    pub fn push(&mut self, k: u64, d: f64, norm: f64) -> Option<Event> {
        self.history.push((d, FLOOR_REL * norm));
        let n = self.history.len();
        if self.raised.is_some() || n <= self.window {
            return None;
        }
        let (d_now, floor_now) = self.history[n - 1];
        let (d_then, floor_then) = self.history[n - 1 - self.window];
        let growing = d_now > floor_now && d_then > floor_then && d_now >= self.gain * d_then;
        self.streak = if growing { self.streak + 1 } else { 0 };
        if self.streak < self.persist {
            return None;
        }
        self.raised = Some(k);
        Some(Event::ConsensusLoss {
            step: k,
            disagreement: d_now,
            ratio: d_now / d_then,
            window: self.window,
        })
    }

    /// The step the alarm went up, if it did.
    pub fn raised(&self) -> Option<u64> {
        self.raised
    }

    /// D(k) of every step pushed.
    pub fn disagreement(&self) -> Vec<f64> {
        self.history.iter().map(|h| h.0).collect()
    }
}

impl Default for Alarm {
    fn default() -> Self {
        Alarm::new(DEFAULT_WINDOW, DEFAULT_GAIN)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn growth_must_persist_above_the_floor() {
        let mut a = Alarm::new(2, 1.5);
        // D doubles every step from k = 0, but the floor hides the first two.
        let ds = [1e-20, 2e-20, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0];
        let raised: Vec<Option<Event>> = ds
            .iter()
            .enumerate()
            .map(|(k, &d)| a.push(k as u64, d, 1.0))
            .collect();
        // Windows ending at 4, 5, 6 are the first three whose both ends clear the floor.
        assert!(raised[..6].iter().all(Option::is_none), "{raised:?}");
        assert!(matches!(
            raised[6],
            Some(Event::ConsensusLoss {
                step: 6,
                window: 2,
                ..
            })
        ));
        assert!(raised[7].is_none(), "raised once");
        assert_eq!(a.raised(), Some(6));
        assert_eq!(a.disagreement().len(), ds.len());
    }

    #[test]
    fn a_shrinking_disagreement_never_raises_it() {
        let mut a = Alarm::default();
        assert!((0..500).all(|k| a.push(k, 0.99f64.powi(k as i32), 1.0).is_none()));
    }
}
