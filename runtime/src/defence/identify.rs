//! Identification (the paper leaves it open): the coordinator knows A, B, K and
//! every neighbour's state, so it recomputes each agent's step with an honest
//! [`AgentStepper`] — the very code the agents run — under the control it issued:
//! an honest agent's x_i(k+1) matches bit for bit, so any difference names a
//! grounded agent, from the first step it deviates; an identified agent bit-equal
//! to the law again has rejoined — when that step could tell the law apart from
//! a frozen or input-less agent (at states so large that the law's input rounds
//! to nothing, it cannot, and the agent stays identified).

use crate::plan::Network;
use law::attack::step_mode;
use law::{AgentStepper, Control, Law, MAX_DIM, Mode, State};

/// x's next state under the cut-input mode with Ā = A: A·x, no input.
fn cut(law: &Law, x: &State) -> State {
    step_mode(
        law,
        &Mode::CutInput { abar: law.a },
        x,
        &[0.0; MAX_DIM],
        std::iter::empty(),
    )
}

/// What one observation found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Found {
    /// Agents newly out of the law, ascending.
    pub nodes: Vec<usize>,
    /// Their residuals ‖x_i − law‖.
    pub residuals: Vec<f64>,
    /// Identified agents back in the law, ascending.
    pub back: Vec<usize>,
}

impl Found {
    /// Whether anything changed.
    pub fn changed(&self) -> bool {
        !self.nodes.is_empty() || !self.back.is_empty()
    }
}

/// The identification's state over a run.
#[derive(Debug, Clone, Default)]
pub struct Identifier {
    /// One honest stepper per agent (built at the first observation).
    honest: Vec<AgentStepper>,
    prev: Option<Vec<State>>,
    /// Agents out of the law now, ascending.
    deviant: Vec<usize>,
    /// Identified agents, ascending, with the step each was first seen.
    pub identified: Vec<(usize, u64)>,
    /// Identified agents that followed the law again, with the step.
    pub rejoined: Vec<(usize, u64)>,
    /// The leader's previous state, to predict its next one.
    leader_last: Option<State>,
}

impl Identifier {
    /// Observes the states of step `k`; `issued` is the control step k − 1 was
    /// computed under.
    pub fn observe(&mut self, net: &Network, k: u64, xs: &[State], issued: &Control) -> Found {
        if self.honest.is_empty() {
            self.honest = net.honest_steppers();
        }
        let mut found = Found::default();
        if let Some(prev) = &self.prev {
            for (i, x) in xs.iter().enumerate() {
                // What agent i computes if it follows the law (the defender's own
                // grounding included: a grounded agent publishes the relay).
                let expected = self.honest[i].step(k - 1, &prev[i], issued, |n| &prev[n.id]);
                match (expected == *x, self.deviant.binary_search(&i)) {
                    (false, Err(at)) => {
                        let r: f64 = (0..net.dim())
                            .map(|c| (x[c] - expected[c]).powi(2))
                            .sum::<f64>()
                            .sqrt();
                        found.nodes.push(i);
                        found.residuals.push(r);
                        self.deviant.insert(at, i);
                        if !self.identified.iter().any(|&(v, _)| v == i) {
                            self.identified.push((i, k));
                        }
                    }
                    // Bit-equal to the law again: it listens to its neighbours —
                    // if that step tells the law apart from staying put (a
                    // freeze) and from moving by A alone (a cut input): where
                    // the law's input rounds to nothing, it cannot.
                    (true, Ok(at))
                        if expected != prev[i] && expected != cut(&net.law, &prev[i]) =>
                    {
                        self.deviant.remove(at);
                        self.rejoined.push((i, k));
                        found.back.push(i);
                    }
                    _ => {}
                }
            }
            self.identified.sort_unstable();
        }
        match &mut self.prev {
            Some(p) => p.copy_from_slice(xs),
            None => self.prev = Some(xs.to_vec()),
        }
        found
    }

    /// Agents out of the law now (ascending): the identified ones that have not
    /// rejoined. A countermeasure grounds around these.
    pub fn deviant(&self) -> &[usize] {
        &self.deviant
    }

    /// The first deviant agent's next state, predicted from its last two: the
    /// leader a defensive grounding follows (None while nobody deviates). A frozen
    /// leader stays, a cut-input leader (Ā = A) advances by A — both checked to
    /// the bit, so the grounded set then moves exactly with it; any other law is
    /// followed one step behind (a hijacked leader settles, and so does the lag).
    pub fn predict_leader(&mut self, law: &Law, xs: &[State]) -> Option<State> {
        let now = xs[*self.deviant.first()?];
        let next = match &self.leader_last {
            Some(last) if *last == now => now,
            Some(last) if cut(law, last) == now => cut(law, &now),
            _ => now,
        };
        self.leader_last = Some(now);
        Some(next)
    }
}
