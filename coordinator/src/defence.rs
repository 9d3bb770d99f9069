//! The defender's eyes: what the coordinator concludes from the states alone (it is
//! never told of attacks).
//!
//! * **Consensus loss** — D(k) = ‖e(k) − 1⊗ē(k)‖ every step (absolute, so it works
//!   with leaders and unstable A); the alarm goes up when D(k) ≥ g·D(k − W) with both
//!   above a round-off floor of [`FLOOR_REL`]·‖x(k)‖, for [`DEFAULT_PERSIST`] steps in a row. A normalised measure would miss
//!   the cut-input mode (its disagreement grows slower than the common trajectory);
//!   no floor would alarm on round-off, which grows with A^k. W ≤ 3 false-alarms on
//!   the transients of these non-normal blocks; W = 5 does not.
//! * **Identification** (the paper leaves it open) — the coordinator knows A, B, K and
//!   every neighbour's state, so it recomputes each agent's step with the very
//!   function the agents run: an honest agent's x_i(k+1) matches bit for bit, so any
//!   difference names a grounded agent, from the first step it deviates.

use crate::plan::Plan;
use crate::record::disagreement;
use agent::dynamics::{self, State};
use serde::Serialize;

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

/// One thing the defender noticed.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "event", rename_all = "kebab-case")]
pub enum Event {
    /// Agents whose state at `step` is not what the consensus law gives.
    Identified {
        /// The step of the deviating states.
        step: u64,
        /// Newly identified agents.
        nodes: Vec<usize>,
        /// Their residuals ‖x_i(step) − law‖.
        residuals: Vec<f64>,
    },
    /// D grew over the window: consensus is being lost.
    ConsensusLoss {
        /// The step.
        step: u64,
        /// D(step).
        disagreement: f64,
        /// D(step)/D(step − W).
        ratio: f64,
        /// W.
        window: usize,
    },
}

/// The defender's state over a run.
#[derive(Debug, Clone)]
pub struct Defender {
    window: usize,
    gain: f64,
    persist: usize,
    streak: usize,
    history: Vec<(f64, f64)>,
    /// Identified agents, ascending, with the step each was first seen.
    pub identified: Vec<(usize, u64)>,
    /// The first consensus-loss alarm.
    pub detection_step: Option<u64>,
}

impl Defender {
    /// A defender with window `window` and growth factor `gain`.
    pub fn new(window: usize, gain: f64) -> Defender {
        Defender {
            window: window.max(1),
            gain,
            persist: DEFAULT_PERSIST,
            streak: 0,
            history: Vec::new(),
            identified: Vec::new(),
            detection_step: None,
        }
    }

    /// Observes step `k` (states `xs`), given the states of step k − 1 (`prev`;
    /// None at k = 0). Returns what it noticed at this step.
    pub fn observe(
        &mut self,
        plan: &Plan,
        k: u64,
        prev: Option<&[State]>,
        xs: &[State],
    ) -> Vec<Event> {
        let mut events = Vec::new();
        if let Some(prev) = prev {
            let (mut nodes, mut residuals) = (Vec::new(), Vec::new());
            for (i, x) in xs.iter().enumerate() {
                if self.identified.iter().any(|&(v, _)| v == i) {
                    continue;
                }
                let nb = plan
                    .graph
                    .neighbors(i)
                    .iter()
                    .map(|&j| (&prev[j], &plan.offsets[j]));
                let expected = dynamics::step(&plan.law, &prev[i], &plan.offsets[i], nb);
                if expected != *x {
                    let r: f64 = (0..plan.dim())
                        .map(|c| (x[c] - expected[c]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    nodes.push(i);
                    residuals.push(r);
                    self.identified.push((i, k));
                }
            }
            self.identified.sort_unstable();
            if !nodes.is_empty() {
                events.push(Event::Identified {
                    step: k,
                    nodes,
                    residuals,
                });
            }
        }
        let (d, _) = disagreement(xs, &plan.offsets, plan.dim());
        let norm = xs
            .iter()
            .flat_map(|x| x[..plan.dim()].iter())
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt();
        self.history.push((d, FLOOR_REL * norm));
        let n = self.history.len();
        if self.detection_step.is_none() && n > self.window {
            let (d_now, floor_now) = self.history[n - 1];
            let (d_then, floor_then) = self.history[n - 1 - self.window];
            let growing = d_now > floor_now && d_then > floor_then && d_now >= self.gain * d_then;
            self.streak = if growing { self.streak + 1 } else { 0 };
            if self.streak >= self.persist {
                self.detection_step = Some(k);
                events.push(Event::ConsensusLoss {
                    step: k,
                    disagreement: d_now,
                    ratio: d_now / d_then,
                    window: self.window,
                });
            }
        }
        events
    }
}

impl Default for Defender {
    fn default() -> Self {
        Defender::new(DEFAULT_WINDOW, DEFAULT_GAIN)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::simulate;
    use crate::scenario::{DEFAULT_SCENARIO, parse};
    use std::path::Path;

    fn watch(text: &str) -> (Defender, Vec<Event>) {
        let plan = Plan::build(&parse(Path::new("t.toml"), text.to_string()).unwrap()).unwrap();
        let mut def = Defender::default();
        let mut events = Vec::new();
        let mut prev: Option<Vec<State>> = None;
        simulate(&plan, &mut |k, xs| {
            events.extend(def.observe(&plan, k, prev.as_deref(), xs));
            prev = Some(xs.to_vec());
            Ok(())
        })
        .unwrap();
        (def, events)
    }

    fn platoon(n: usize, seed: u64) -> String {
        format!(
            "name = \"p\"\nsteps = 1500\n[graph]\nn = {n}\nd = 6\nseed = {seed}\n[dynamics]\n\
             a = [[1.0, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\nk = [0.0157, 0.1826]\n[initial]\nseed = {seed}\nscale = 5.0\n"
        )
    }

    #[test]
    fn no_false_alarm_on_the_nominal_paper_scenarios() {
        for seed in [1051, 1, 2, 3, 4] {
            let text = DEFAULT_SCENARIO
                .replace("seed = 1051", &format!("seed = {seed}"))
                .replace("steps = 300", "steps = 600");
            let (def, events) = watch(&text);
            assert!(events.is_empty(), "6.2 network, seed {seed}: {events:?}");
            assert!(def.identified.is_empty());
        }
        for (n, seed) in [(20, 1), (100, 1), (20, 7)] {
            let (_, events) = watch(&platoon(n, seed));
            assert!(events.is_empty(), "6.1 platoon N = {n}: {events:?}");
        }
    }

    #[test]
    fn every_grounding_mode_is_identified_at_once_and_detected() {
        for mode in [
            "mode = \"freeze\"",
            "mode = \"cut-input\"",
            "mode = \"hijack\"\nk1 = [0.0448, 0.2045]\nc1 = 1.0",
        ] {
            let text = DEFAULT_SCENARIO.replace("steps = 300", "steps = 400")
                + &format!("\n[[attack]]\nnode = 6\nat = 40\n{mode}\n");
            let (def, events) = watch(&text);
            assert_eq!(def.identified, vec![(6, 41)], "{mode}: {events:?}");
            let det = def
                .detection_step
                .unwrap_or_else(|| panic!("{mode}: not detected"));
            assert!(det > 40, "{mode}: alarm before the attack");
            eprintln!("{mode}: detected at step {det}");
        }
    }
}
