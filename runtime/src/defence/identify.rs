//! Identification (the paper leaves it open): the coordinator knows A, B, K and
//! every neighbour's state, so it recomputes each agent's step with an honest
//! [`AgentStepper`] — the very code the agents run — under the control it issued:
//! an honest agent's x_i(k+1) matches bit for bit, so any difference names a
//! grounded agent, from the first step it deviates; an identified agent bit-equal
//! to the law again has rejoined — when that step could tell the law apart from
//! a frozen or input-less agent (at states so large that the law's input rounds
//! to nothing, it cannot, and the agent stays identified).
//!
//! An agent out of the law either no longer listens — frozen, its input cut or
//! hijacked: a leader — or still listens and adds an input of its own (a
//! disturbance, section 6.1), which leaves the network leaderless. Every
//! deviation x_i − law is B·w when the agent's next state is A x_i + B(u + w);
//! an agent whose deviations so far are all B times one constant w is taken to
//! listen with that input added. A deviation off range(B) (a state set from
//! outside), exactly the law without its input (a cut), one too small to read
//! above round-off, or a w that changes (a hijacked input follows the agent's
//! own state, not its neighbours') makes it a leader, from that step on.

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

/// A w is read off a deviation only this far above the round-off of the step
/// (in units of ε times the state's scale); below it, the agent is a leader.
const INPUT_CLEAR: f64 = 1e6;
/// Two w read off consecutive deviations are the same input within this many
/// ε of the state's scale (each reading carries a few ε of round-off).
const INPUT_SAME: f64 = 256.0;

/// What one deviation x − expected says of the input the agent adds.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Reading {
    /// B·w, with w clear of round-off; `scale` is the step's size in w's units.
    Input { w: f64, scale: f64 },
    /// In range(B), but too small against the state to read w from.
    Unreadable,
    /// Not B times anything: the state was set from outside.
    OffRange,
}

fn read_input(b: &[f64], x: &[f64], expected: &[f64]) -> Reading {
    let bb: f64 = b.iter().map(|v| v * v).sum();
    if bb == 0.0 {
        return Reading::OffRange;
    }
    let r: Vec<f64> = x.iter().zip(expected).map(|(x, e)| x - e).collect();
    let w = b.iter().zip(&r).map(|(b, r)| b * r).sum::<f64>() / bb;
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let scale = (norm(x) + norm(expected)) / bb.sqrt();
    let off: Vec<f64> = r.iter().zip(b).map(|(r, b)| r - b * w).collect();
    let eps = f64::EPSILON * scale;
    if norm(&off) > INPUT_SAME * eps * bb.sqrt() {
        Reading::OffRange
    } else if w.abs() > INPUT_CLEAR * eps {
        Reading::Input { w, scale }
    } else {
        Reading::Unreadable
    }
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
    /// Agents seen listening with an input added that now no longer listen:
    /// leaders from this step.
    pub stopped_listening: Vec<usize>,
}

impl Found {
    /// Whether anything changed.
    pub fn changed(&self) -> bool {
        !self.nodes.is_empty() || !self.back.is_empty() || !self.stopped_listening.is_empty()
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
    /// Those of them that still listen, with the constant input they add,
    /// ascending by agent.
    added: Vec<(usize, f64)>,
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
                let dim = net.dim();
                // What the deviation says, a cut (the law without its input,
                // where the two differ) being a leader's.
                let reading = || {
                    let cut_now = cut(&net.law, &prev[i]);
                    if *x == cut_now && expected != cut_now {
                        Reading::OffRange
                    } else {
                        read_input(&net.law.b[..dim], &x[..dim], &expected[..dim])
                    }
                };
                match (expected == *x, self.deviant.binary_search(&i)) {
                    (false, Err(at)) => {
                        let r: f64 = (0..dim)
                            .map(|c| (x[c] - expected[c]).powi(2))
                            .sum::<f64>()
                            .sqrt();
                        found.nodes.push(i);
                        found.residuals.push(r);
                        self.deviant.insert(at, i);
                        if let Reading::Input { w, .. } = reading() {
                            let at = self.added.partition_point(|&(v, _)| v < i);
                            self.added.insert(at, (i, w));
                        }
                        if !self.identified.iter().any(|&(v, _)| v == i) {
                            self.identified.push((i, k));
                        }
                    }
                    // Still out of the law: still the same input added? (Where
                    // the state has grown too large to read w, nothing is learnt.)
                    (false, Ok(_)) => {
                        if let Ok(a) = self.added.binary_search_by_key(&i, |&(v, _)| v) {
                            let w0 = self.added[a].1;
                            let same = match reading() {
                                Reading::Input { w, scale } => {
                                    (w - w0).abs() <= INPUT_SAME * f64::EPSILON * scale
                                }
                                Reading::Unreadable => true,
                                Reading::OffRange => false,
                            };
                            if !same {
                                self.added.remove(a);
                                found.stopped_listening.push(i);
                            }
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
                        self.added.retain(|&(v, _)| v != i);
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
    /// rejoined.
    pub fn deviant(&self) -> &[usize] {
        &self.deviant
    }

    /// The deviant agents that no longer listen (ascending): the leaders a
    /// countermeasure grounds around. The others add an input to the law.
    pub fn leaders(&self) -> Vec<usize> {
        self.deviant
            .iter()
            .copied()
            .filter(|v| self.added.binary_search_by_key(v, |&(a, _)| a).is_err())
            .collect()
    }

    /// The deviant agents that still listen, with the input each adds.
    pub fn disturbed(&self) -> &[(usize, f64)] {
        &self.added
    }

    /// The first leader's next state, predicted from its last two: the leader a
    /// defensive grounding follows (None while no agent leads). A frozen
    /// leader stays, a cut-input leader (Ā = A) advances by A — both checked to
    /// the bit, so the grounded set then moves exactly with it; any other law is
    /// followed one step behind (a hijacked leader settles, and so does the lag).
    pub fn predict_leader(&mut self, law: &Law, xs: &[State]) -> Option<State> {
        let now = xs[*self.leaders().first()?];
        let next = match &self.leader_last {
            Some(last) if *last == now => now,
            Some(last) if cut(law, last) == now => cut(law, &now),
            _ => now,
        };
        self.leader_last = Some(now);
        Some(next)
    }
}
