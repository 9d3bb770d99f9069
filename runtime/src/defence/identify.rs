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
//! own state, not its neighbours') makes it a leader, from that step on. "Above
//! round-off" and "changes" are judged against the error bound of the step's
//! own arithmetic at that state ([`Law::advance_error`]), component by
//! component, never a fixed multiple of ε times the state's size.
//!
//! Under noise no step is bit-equal to anything: the residual detector
//! ([`super::residual`]) tests each agent's residual against the noise instead,
//! an alarm identifies the agent (as a leader: under noise the input it adds
//! cannot be read), and [`super::residual::REJOIN_WINDOW`] quiet steps in a row
//! take it back.

use super::residual::{Chain, REJOIN_WINDOW, Residual};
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

/// A w is read off a deviation only when it is this many times the bound on
/// its error: below, the agent is a leader (the cautious side).
const INPUT_CLEAR: f64 = 4.0;
/// A deviation is B·w (off range(B) otherwise), and two readings of w are the
/// same input, within this many times their error bounds: the bounds are worst
/// cases of the arithmetic, so twice them is beyond doubt.
const INPUT_SAME: f64 = 2.0;

/// What one deviation x − expected says of the input the agent adds.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Reading {
    /// B·w, with w clear of round-off; `err` bounds the reading's error.
    Input { w: f64, err: f64 },
    /// In range(B), but too small against the step's round-off to read w from.
    Unreadable,
    /// Not B times anything: the state was set from outside.
    OffRange,
}

/// Reads the input an agent added from its state `x` and the law's
/// `expected` = advance(prev, u): an agent that listens with input w added
/// computed advance(prev, u + w), so x − expected = B·w up to the round-off of
/// the two evaluations ([`Law::advance_error`] at u and at u + w) and of u + w
/// itself — the tolerance, at this state, of the arithmetic the law runs,
/// component by component (a velocity small beside a position keeps its own
/// precision), whatever the scale of the state.
fn read_input(law: &Law, prev: &State, u: f64, x: &State, expected: &State) -> Reading {
    let dim = law.dim;
    let b = &law.b[..dim];
    let bb: f64 = b.iter().map(|v| v * v).sum();
    if bb == 0.0 {
        return Reading::OffRange;
    }
    let r: Vec<f64> = (0..dim).map(|c| x[c] - expected[c]).collect();
    let w = b.iter().zip(&r).map(|(b, r)| b * r).sum::<f64>() / bb;
    let (e_law, e_added) = (law.advance_error(prev, u), law.advance_error(prev, u + w));
    let unit = f64::EPSILON / 2.0;
    // What each component of x − expected may be beyond B·w.
    let t: Vec<f64> = (0..dim)
        .map(|c| e_law[c] + e_added[c] + (b[c] * (u + w)).abs() * unit)
        .collect();
    let err = b.iter().zip(&t).map(|(b, t)| b.abs() * t).sum::<f64>() / bb;
    let off = (0..dim).any(|c| (r[c] - b[c] * w).abs() > INPUT_SAME * (t[c] + b[c].abs() * err));
    if off {
        Reading::OffRange
    } else if w.abs() > INPUT_CLEAR * err {
        Reading::Input { w, err }
    } else {
        Reading::Unreadable
    }
}

/// Whether the law's step from `prev` to `expected` is told apart, beyond the
/// round-off of the step's arithmetic, from staying put and from moving by A
/// alone: only then does following it show that the agent listens.
fn decisive(law: &Law, prev: &State, expected: &State) -> bool {
    let dim = law.dim;
    // u recovered from the step itself (B·u = expected − A·prev): its size is
    // what the bound needs.
    let moved = cut(law, prev);
    let bb: f64 = law.b[..dim].iter().map(|v| v * v).sum();
    let u = if bb > 0.0 {
        (0..dim)
            .map(|c| law.b[c] * (expected[c] - moved[c]))
            .sum::<f64>()
            / bb
    } else {
        0.0
    };
    let (e_law, e_cut) = (law.advance_error(prev, u), law.advance_error(prev, 0.0));
    let apart = |other: &State, e_other: &[f64]| {
        (0..dim).any(|c| (expected[c] - other[c]).abs() > INPUT_SAME * (e_law[c] + e_other[c]))
    };
    apart(prev, &[0.0; MAX_DIM]) && apart(&moved, &e_cut)
}

/// ‖x − expected‖ over the first `dim` components: an identified agent's residual.
fn distance(x: &State, expected: &State, dim: usize) -> f64 {
    (0..dim)
        .map(|c| (x[c] - expected[c]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Agent `i`, seen out of the law at step `k` with residual `r`: into what the
/// observation found, into the deviant agents (at `at`, ascending), and into the
/// identified ones if it was never there.
fn out_of_law(
    found: &mut Found,
    deviant: &mut Vec<usize>,
    identified: &mut Vec<(usize, u64)>,
    at: usize,
    i: usize,
    k: u64,
    r: f64,
) {
    found.nodes.push(i);
    found.residuals.push(r);
    deviant.insert(at, i);
    if !identified.iter().any(|&(v, _)| v == i) {
        identified.push((i, k));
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
    /// The error bound of each `added` reading (index-aligned).
    added_err: Vec<f64>,
    /// Identified agents, ascending, with the step each was first seen.
    pub identified: Vec<(usize, u64)>,
    /// Identified agents that followed the law again, with the step.
    pub rejoined: Vec<(usize, u64)>,
    /// The first leader and its state the step before the last observed, to
    /// predict its next one (from the step it is identified on).
    leader_last: Option<(usize, State)>,
    /// Under noise, each agent's residual chain (CUSUM's state).
    chains: Vec<Chain>,
    /// Under noise, each agent's run of quiet steps while identified.
    quiet: Vec<usize>,
}

impl Identifier {
    /// Observes the states of step `k`; `issued` is the control step k − 1 was
    /// computed under.
    pub fn observe(&mut self, net: &Network, k: u64, xs: &[State], issued: &Control) -> Found {
        if self.honest.is_empty() {
            self.honest = net.honest_steppers();
        }
        if let Some(det) = &net.residual {
            return self.observe_noisy(net, det, k, xs, issued);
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
                let honest = &self.honest[i];
                let reading = || {
                    let cut_now = cut(&net.law, &prev[i]);
                    if *x == cut_now && expected != cut_now {
                        Reading::OffRange
                    } else {
                        let u = honest.law_input(&prev[i], |n| &prev[n.id]);
                        read_input(honest.law(), &prev[i], u, x, &expected)
                    }
                };
                match (expected == *x, self.deviant.binary_search(&i)) {
                    (false, Err(at)) => {
                        let r = distance(x, &expected, dim);
                        out_of_law(
                            &mut found,
                            &mut self.deviant,
                            &mut self.identified,
                            at,
                            i,
                            k,
                            r,
                        );
                        if let Reading::Input { w, err } = reading() {
                            let at = self.added.partition_point(|&(v, _)| v < i);
                            self.added.insert(at, (i, w));
                            self.added_err.insert(at, err);
                        }
                    }
                    // Still out of the law: still the same input added? (Where
                    // the state has grown too large to read w, nothing is learnt.)
                    (false, Ok(_)) => {
                        if let Ok(a) = self.added.binary_search_by_key(&i, |&(v, _)| v) {
                            let (w0, err0) = (self.added[a].1, self.added_err[a]);
                            let same = match reading() {
                                Reading::Input { w, err } => {
                                    (w - w0).abs() <= INPUT_SAME * (err + err0)
                                }
                                Reading::Unreadable => true,
                                Reading::OffRange => false,
                            };
                            if !same {
                                self.added.remove(a);
                                self.added_err.remove(a);
                                found.stopped_listening.push(i);
                            }
                        }
                    }
                    // Bit-equal to the law again: it listens to its neighbours —
                    // if that step tells the law apart from staying put (a
                    // freeze, or a hijacker settled at its set point) and from
                    // moving by A alone (a cut input) by more than the step's
                    // round-off. Where it cannot (the law's input rounds to
                    // nothing, the agent is at rest), the agent stays in its
                    // class: no rejoin on a coincidence.
                    (true, Ok(at)) if decisive(honest.law(), &prev[i], &expected) => {
                        self.deviant.remove(at);
                        if let Ok(a) = self.added.binary_search_by_key(&i, |&(v, _)| v) {
                            self.added.remove(a);
                            self.added_err.remove(a);
                        }
                        self.rejoined.push((i, k));
                        found.back.push(i);
                    }
                    _ => {}
                }
            }
            self.identified.sort_unstable();
            // The first leader's state before this step: with this step's, it
            // tells how the leader moves from its first deviating step on.
            self.leader_last = self.leaders().first().map(|&l| (l, prev[l]));
        }
        match &mut self.prev {
            Some(p) => p.copy_from_slice(xs),
            None => self.prev = Some(xs.to_vec()),
        }
        found
    }

    /// [`Identifier::observe`] under noise: the residual detector's verdict on
    /// every agent, those the defender grounds tested against the relay.
    fn observe_noisy(
        &mut self,
        net: &Network,
        det: &Residual,
        k: u64,
        ys: &[State],
        issued: &Control,
    ) -> Found {
        if self.chains.len() != ys.len() {
            self.chains = vec![Chain::default(); ys.len()];
            self.quiet = vec![0; ys.len()];
        }
        let mut found = Found::default();
        if let Some(prev) = &self.prev {
            for (i, y) in ys.iter().enumerate() {
                let (expected, u) =
                    self.honest[i].step_input(k - 1, &prev[i], issued, |n| &prev[n.id]);
                if issued.grounded.contains(i) {
                    // Grounded by the defender: it publishes the relay through
                    // its sensor. An attack that takes it over leaves that at
                    // once. Its residual chain starts again when it is let go.
                    self.chains[i] = Chain::default();
                    if det.left_relay(y, &expected)
                        && let Err(at) = self.deviant.binary_search(&i)
                    {
                        let r = distance(y, &expected, net.dim());
                        out_of_law(
                            &mut found,
                            &mut self.deviant,
                            &mut self.identified,
                            at,
                            i,
                            k,
                            r,
                        );
                        self.quiet[i] = 0;
                    }
                    continue;
                }
                let honest = &self.honest[i];
                // Not grounded by the defender, so the honest step is the law's
                // and computed its input.
                let u = u.unwrap_or_else(|| honest.law_input(&prev[i], |n| &prev[n.id]));
                let err = honest.law().advance_error(&prev[i], u);
                let alarm = det.test(&mut self.chains[i], y, &expected, &err);
                match (alarm, self.deviant.binary_search(&i)) {
                    (true, Err(at)) => {
                        let r = distance(y, &expected, net.dim());
                        out_of_law(
                            &mut found,
                            &mut self.deviant,
                            &mut self.identified,
                            at,
                            i,
                            k,
                            r,
                        );
                        self.quiet[i] = 0;
                    }
                    (true, Ok(_)) => self.quiet[i] = 0,
                    (false, Ok(at)) => {
                        // Only a step whose law differs, beyond the noise, from
                        // staying put and from A alone shows the agent listens.
                        let by_a = cut(&net.law, &prev[i]);
                        if det.distinct(&expected, &prev[i]) && det.distinct(&expected, &by_a) {
                            self.quiet[i] += 1;
                        }
                        if self.quiet[i] >= REJOIN_WINDOW {
                            self.deviant.remove(at);
                            self.quiet[i] = 0;
                            self.rejoined.push((i, k));
                            found.back.push(i);
                        }
                    }
                    (false, Err(_)) => {}
                }
            }
            self.identified.sort_unstable();
            self.leader_last = self.leaders().first().map(|&l| (l, prev[l]));
        }
        match &mut self.prev {
            Some(p) => p.copy_from_slice(ys),
            None => self.prev = Some(ys.to_vec()),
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

    /// The first leader's next state, predicted from its last two (its state at
    /// the step before it was identified included, so the first relayed step is
    /// exact too): the leader a defensive grounding follows (None while no
    /// agent leads). A frozen
    /// leader stays, a cut-input leader (Ā = A) advances by A — both checked to
    /// the bit, so the grounded set then moves exactly with it; any other law is
    /// followed one step behind (a hijacked leader settles, and so does the lag).
    pub fn predict_leader(&self, law: &Law, xs: &[State]) -> Option<State> {
        let leader = *self.leaders().first()?;
        let now = xs[leader];
        Some(match &self.leader_last {
            Some((l, last)) if *l == leader && *last == now => now,
            Some((l, last)) if *l == leader && cut(law, last) == now => cut(law, &now),
            _ => now,
        })
    }
}
