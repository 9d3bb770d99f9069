//! The consensus-loss alarm, decided by the model rather than by the shape of
//! D(k). The defender knows the law, the gain in force and the graph, and it
//! knows exactly — from each agent's first deviating state — which agents left
//! the law; with the agents it grounded itself, they are the leaders of the
//! current *regime*. `topology` gives the regime's disagreement radius ρ: ρ̄ of
//! the grounded loop on L̄(S) for leaders S, or ρ on λ2..λN without leaders
//! (the consensus mode λ1 = 0 is not disagreement). The alarm goes up at the
//! step a regime begins whose ρ ≥ 1 — at step 0 when the nominal gain does not
//! achieve consensus, at the identifying step when an attack makes the network
//! unconsensusable — and a regime with ρ < 1 never raises it, however D moves
//! meanwhile.
//!
//! Why not a growth test on D: the closed loops of non-normal A (a Jordan block,
//! an unstable 3×3 A) grow D for several steps on the way to consensus, and a
//! test that waits for growth to persist either mistakes those transients for
//! losses or arrives late on real ones. No growth test is kept beside the model
//! for "growth without an identified cause": identification recomputes every
//! agent's step to the bit, so without an identified agent the states *are*
//! the nominal response, whose fate the nominal regime's ρ decides at step 0.

use rundir::summary::Event;

/// A radius this close below 1 counts as ≥ 1: the margin of round-off in ρ
/// itself, so a loop at the edge of stability (which does not converge) is not
/// called consensus.
pub const RADIUS_TOLERANCE: f64 = 1e-9;

/// Whether a regime of radius `radius` cannot reach consensus: the one
/// threshold the alarm, the verdict and the docs use (ρ ≥ 1 − [`RADIUS_TOLERANCE`]).
pub fn lost(radius: f64) -> bool {
    radius >= 1.0 - RADIUS_TOLERANCE
}

/// The alarm's state over a run: the radius of the regime in force, and the
/// step the alarm first went up.
#[derive(Debug, Clone, Default)]
pub struct Alarm {
    /// ρ of the regime in force (None before the first regime is known).
    radius: Option<f64>,
    raised: Option<u64>,
}

impl Alarm {
    /// A regime begins at step `k` with leaders `nodes` and disagreement radius
    /// `radius` (`d`: D(0..=k) as observed): returns the alarm's event when
    /// consensus is lost in it — in every such regime, once, when it begins,
    /// whether or not the regime before was lost too (another agent frozen
    /// after a refused countermeasure is a new loss, which may be counterable).
    pub fn regime(&mut self, k: u64, radius: f64, nodes: &[usize], d: &[f64]) -> Option<Event> {
        self.radius = Some(radius);
        if !lost(radius) {
            return None;
        }
        self.raise(k, radius, nodes, d)
    }

    /// A countermeasure takes effect at step `k`, leaving radius `radius`: the
    /// alarm goes up only if the regime it countered was not lost (one decided
    /// at a scripted step); a countermeasure that falls short of an alarm
    /// already raised is not a new loss (its event says so).
    pub fn countered(&mut self, k: u64, radius: f64, nodes: &[usize], d: &[f64]) -> Option<Event> {
        let was_lost = self.radius.is_some_and(lost);
        self.radius = Some(radius);
        if !lost(radius) || was_lost {
            return None;
        }
        self.raise(k, radius, nodes, d)
    }

    fn raise(&mut self, k: u64, radius: f64, nodes: &[usize], d: &[f64]) -> Option<Event> {
        self.raised.get_or_insert(k);
        let d_now = d.get(k as usize).copied().unwrap_or(f64::NAN);
        let d_before = k
            .checked_sub(1)
            .and_then(|j| d.get(j as usize).copied())
            .unwrap_or(f64::NAN);
        Some(Event::ConsensusLoss {
            step: k,
            disagreement: d_now,
            ratio: d_now / d_before,
            window: 1,
            radius: Some(radius),
            nodes: nodes.to_vec(),
        })
    }

    /// The step the alarm first went up, if it did.
    pub fn raised(&self) -> Option<u64> {
        self.raised
    }

    /// ρ of the regime in force, once known.
    pub fn radius(&self) -> Option<f64> {
        self.radius
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn it_goes_up_once_in_every_regime_that_loses_consensus() {
        let mut a = Alarm::default();
        let d = [4.0, 3.0, 2.0, 1.0, 1.5, 2.0];
        assert_eq!(a.regime(0, 0.97, &[], &d), None, "a consensus regime");
        let e = a.regime(3, 1.0117, &[0], &d).expect("the loss");
        assert_eq!(
            e,
            Event::ConsensusLoss {
                step: 3,
                disagreement: 1.0,
                ratio: 0.5,
                window: 1,
                radius: Some(1.0117),
                nodes: vec![0],
            }
        );
        assert!(
            a.regime(4, 1.02, &[0, 5], &d).is_some(),
            "another agent out of the law in a lost regime: a new regime, a new alarm"
        );
        assert_eq!(
            a.countered(4, 1.01, &[0, 5, 9], &d),
            None,
            "a countermeasure that falls short of a raised alarm is no new loss"
        );
        assert_eq!(a.regime(5, 0.98, &[0, 7], &d), None, "recovered");
        assert_eq!(a.countered(5, 0.97, &[0, 7], &d), None, "countered, held");
        assert!(
            a.regime(5, 1.0, &[0], &d).is_some(),
            "lost again: ρ = 1 does not converge"
        );
        assert_eq!(a.raised(), Some(3));
        assert_eq!(a.radius(), Some(1.0));
    }

    #[test]
    fn a_regime_below_one_never_raises_it_whatever_d_does() {
        let mut a = Alarm::default();
        // A transient that grows D tenfold on its way to consensus.
        let d: Vec<f64> = (0..200)
            .map(|k| {
                if k < 20 {
                    1.5f64.powi(k)
                } else {
                    0.9f64.powi(k)
                }
            })
            .collect();
        assert_eq!(a.regime(0, 0.9, &[], &d), None);
        assert_eq!(a.raised(), None);
    }
}
