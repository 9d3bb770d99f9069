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

use crate::plan::Network;
use crate::record::disagreement;
use law::step::step_mode;
use law::{AgentSet, AgentStepper, Control, Law, MAX_DIM, Mode, State};
use rundir::rates::{RATE_FIT_SKIP, RATE_FIT_STEPS, fit_rate, settled_value};
pub use rundir::scenario::{Policy, Trigger};
use rundir::summary::{Event, Rate, RateAfter};
use topology::{Dynamics, GroundSet, Method, spectrum, synthesis};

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

/// The defender's state over a run.
#[derive(Debug, Clone)]
pub struct Defender {
    window: usize,
    gain: f64,
    persist: usize,
    streak: usize,
    history: Vec<(f64, f64)>,
    policy: Policy,
    trigger: Trigger,
    /// One honest stepper per agent: the law the defender expects every agent to
    /// follow, under the control it issued (built at the first observation).
    honest: Vec<AgentStepper>,
    /// The control the defender wants in force from the next step: the gain
    /// (its epoch counts redesigns) and ground-more's grounded set and relay.
    control: Control,
    acted: bool,
    /// The leader's previous state, to predict its next one.
    leader_last: Option<State>,
    /// Identified agents, ascending, with the step each was first seen.
    pub identified: Vec<(usize, u64)>,
    /// Agents out of the law now (ascending): the identified ones that have not
    /// rejoined. The countermeasure grounds around these.
    deviant: Vec<usize>,
    /// Identified agents that followed the law again, with the step.
    pub rejoined: Vec<(usize, u64)>,
    /// The first consensus-loss alarm.
    pub detection_step: Option<u64>,
    /// Steps at which countermeasures were decided.
    pub countermeasure_steps: Vec<u64>,
    /// Predicted rates after each event (measured by [`Defender::measure_rates`]).
    pub rates: Vec<Rate>,
    /// Every countermeasure decision (also in `events.jsonl`).
    pub decisions: Vec<Event>,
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
            policy: Policy::None,
            trigger: Trigger::default(),
            honest: Vec::new(),
            control: Control::INITIAL,
            acted: false,
            leader_last: None,
            identified: Vec::new(),
            deviant: Vec::new(),
            rejoined: Vec::new(),
            detection_step: None,
            countermeasure_steps: Vec::new(),
            rates: Vec::new(),
            decisions: Vec::new(),
        }
    }

    /// This defender with a countermeasure policy.
    pub fn with_policy(mut self, policy: Policy) -> Defender {
        self.policy = policy;
        self
    }

    /// This defender with a trigger (when, and for ground-more how many).
    pub fn with_trigger(mut self, trigger: Trigger) -> Defender {
        self.trigger = trigger;
        self
    }

    /// The default defender with the plan's policy and trigger.
    pub fn for_plan(plan: &Network) -> Defender {
        Defender::default()
            .with_policy(plan.policy)
            .with_trigger(plan.trigger)
    }

    /// The control the next step is computed under: the gain in force (its epoch
    /// counts the redesigns) and, after a ground-more, the defensively grounded
    /// set with the relayed leader state. A countermeasure decided on the states
    /// of step k is in it from then on: agents apply it when computing x(k + 1).
    pub fn control(&self) -> Control {
        self.control
    }

    /// The law honest agents follow now: the plan's, with the gain in force.
    fn law_in_force(&self, plan: &Network) -> Law {
        let mut law = plan.law;
        if self.control.gain_epoch != 0 {
            law.k = self.control.gain;
        }
        law
    }

    /// A new gain for every agent from the next step on.
    fn switch_gain(&mut self, k: &[f64]) {
        let mut gain = [0.0; MAX_DIM];
        gain[..k.len()].copy_from_slice(k);
        self.control.gain_epoch += 1;
        self.control.gain = gain;
    }

    /// Predicts the leader's next state from its last two (the previous one kept in
    /// `leader_last`, and `now`): a frozen leader stays, a
    /// cut-input leader (Ā = A) advances by A — both checked to the bit, so the
    /// grounded set then moves exactly with it; any other law is followed one
    /// step behind (a hijacked leader settles, and so does the lag).
    fn predict_leader(&self, law: &Law, now: &State) -> State {
        if let Some(last) = &self.leader_last {
            if last == now {
                return *now;
            }
            let cut = step_mode(
                law,
                &Mode::CutInput { abar: law.a },
                last,
                &[0.0; MAX_DIM],
                std::iter::empty(),
            );
            if cut == *now {
                return step_mode(
                    law,
                    &Mode::CutInput { abar: law.a },
                    now,
                    &[0.0; MAX_DIM],
                    std::iter::empty(),
                );
            }
        }
        *now
    }

    fn dynamics(plan: &Network) -> Option<Dynamics> {
        let n = plan.dim();
        let a = nalgebra::DMatrix::from_fn(n, n, |i, j| plan.law.a[i * MAX_DIM + j]);
        let b = nalgebra::DMatrix::from_column_slice(n, 1, &plan.law.b[..n]);
        Dynamics::new(a, b).ok()
    }

    /// The spectral radius of gain `k`'s disagreement dynamics with `nodes` out
    /// of the law: ρ̄ on L̄(S), or with none, ρ on L's λ2..λN (the consensus mode
    /// λ1 = 0 is not disagreement).
    fn loop_radius(plan: &Network, k: &[f64], nodes: &[usize]) -> Option<f64> {
        let d = Self::dynamics(plan)?;
        let dense = plan.n() <= spectrum::DENSE_MAX_N;
        let s = if nodes.is_empty() {
            spectrum::laplacian_spectrum(&plan.graph, Method::Auto, dense)
        } else {
            let set = GroundSet::new(plan.n(), nodes).ok()?;
            spectrum::grounded_spectrum(&plan.graph, &set, Method::Auto, dense)
        }
        .ok()?;
        Some(synthesis::loop_radius(&d, &d.gain(k).ok()?, &s, nodes.is_empty()).radius)
    }

    fn countermeasure(&mut self, plan: &Network, k: u64, law: &Law) -> Option<Event> {
        if matches!(self.policy, Policy::None | Policy::Robust) {
            return None;
        }
        let nodes = self.deviant.clone();
        let dynamics = Self::dynamics(plan)?;
        let policy = self.policy;
        let refused = |reason: String| Event::CountermeasureRefused {
            step: k,
            policy,
            reason,
        };
        let set = match GroundSet::new(plan.n(), &nodes) {
            Ok(s) => s,
            Err(e) => return Some(refused(e.to_string())),
        };
        match self.policy {
            Policy::None | Policy::Robust => None,
            Policy::Redesign => {
                match synthesis::grounded(&plan.graph, &set, &dynamics, None, Method::Auto) {
                    Ok(design) => {
                        self.switch_gain(&design.k);
                        self.countermeasure_steps.push(k);
                        self.rates.push(Rate {
                            after: RateAfter::Countermeasure,
                            step: k,
                            predicted: design.spectral_radius.radius,
                            measured: None,
                        });
                        Some(Event::Countermeasure {
                            step: k,
                            policy: self.policy,
                            nodes,
                            added: Vec::new(),
                            delta_history: Vec::new(),
                            interval: design.interval,
                            delta: design.delta,
                            unstable_product: design.unstable_product,
                            k_old: law.k[..plan.dim()].to_vec(),
                            k_new: design.k.clone(),
                            predicted_radius: design.spectral_radius.radius,
                        })
                    }
                    Err(e) => Some(refused(e.to_string())),
                }
            }
            Policy::GroundMore => {
                let current = dynamics.gain(&law.k[..plan.dim()]).ok()?;
                let m = dynamics.unstable_product();
                let cm = match topology::countermeasure::ground_more(
                    &plan.graph,
                    &set,
                    m,
                    Some((&dynamics, Some(&current))),
                    Method::Auto,
                    self.trigger.add.unwrap_or(0),
                    self.trigger
                        .add
                        .unwrap_or(topology::countermeasure::DEFAULT_MAX_ADDED),
                ) {
                    Ok(cm) => cm,
                    Err(e) => return Some(refused(e.to_string())),
                };
                // A scripted count is carried out even when it falls short (the
                // event says so); the automatic choice is refused instead.
                if !cm.achieved && self.trigger.add.is_none() {
                    return Some(refused(format!(
                        "δ̄ stays below M(A) = {m:.6} after grounding {} more nodes",
                        cm.added.len()
                    )));
                }
                match AgentSet::from_ids(&cm.added) {
                    Ok(set) => self.control.grounded = set,
                    Err(e) => return Some(refused(e.to_string())),
                }
                let (k_new, predicted) = match &cm.redesigned {
                    Some(d) => {
                        self.switch_gain(&d.k);
                        (d.k.clone(), d.spectral_radius.radius)
                    }
                    None => (
                        law.k[..plan.dim()].to_vec(),
                        cm.current_k_radius.map_or(f64::NAN, |r| r.radius),
                    ),
                };
                self.countermeasure_steps.push(k);
                self.rates.push(Rate {
                    after: RateAfter::Countermeasure,
                    step: k,
                    predicted,
                    measured: None,
                });
                Some(Event::Countermeasure {
                    step: k,
                    policy: self.policy,
                    nodes: cm.final_set.clone(),
                    added: cm.added.clone(),
                    delta_history: cm.delta_history.clone(),
                    interval: cm.final_interval,
                    delta: *cm.delta_history.last().unwrap_or(&cm.initial_delta),
                    unstable_product: m,
                    k_old: law.k[..plan.dim()].to_vec(),
                    k_new,
                    predicted_radius: predicted,
                })
            }
        }
    }

    /// Fits the measured rate of every predicted one from the recorded D(k). After
    /// a countermeasure D may settle on a non-zero value instead of vanishing (a
    /// frozen leader under unstable A holds the followers at a fixed point that is
    /// not consensus), so the fit is of |D(k) − D_end| when D has settled (the last
    /// 10 % of the run vary by under 1e-4 relative), and of D otherwise.
    pub fn measure_rates(&mut self) {
        let d: Vec<f64> = self.history.iter().map(|h| h.0).collect();
        if d.is_empty() {
            return;
        }
        let settled_at = settled_value(&d);
        let (settled, end) = (settled_at.is_some(), settled_at.unwrap_or(0.0));
        let steps: Vec<u64> = self.rates.iter().map(|r| r.step).collect();
        for r in &mut self.rates {
            let from = r.step as usize + RATE_FIT_SKIP;
            let to = from + RATE_FIT_STEPS;
            // A later event inside the window changes the dynamics: no fit.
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

    /// Observes step `k` (states `xs`), given the states of step k − 1 (`prev`;
    /// None at k = 0). Returns what it noticed at this step.
    pub fn observe(
        &mut self,
        plan: &Network,
        k: u64,
        prev: Option<&[State]>,
        xs: &[State],
    ) -> Vec<Event> {
        let mut events = Vec::new();
        if self.honest.is_empty() {
            self.honest = plan.honest_steppers();
        }
        // The control in force for the step just observed: what was issued after
        // the previous observation.
        let issued = self.control;
        let law = self.law_in_force(plan);
        if let Some(prev) = prev {
            let (mut nodes, mut residuals, mut back) = (Vec::new(), Vec::new(), Vec::new());
            for (i, x) in xs.iter().enumerate() {
                // What agent i computes if it follows the law (the defender's own
                // grounding included: a grounded agent publishes the relay).
                let expected = self.honest[i].step(k - 1, &prev[i], &issued, |n| &prev[n.id]);
                let deviant = self.deviant.binary_search(&i);
                match (expected == *x, deviant) {
                    (false, Err(at)) => {
                        let r: f64 = (0..plan.dim())
                            .map(|c| (x[c] - expected[c]).powi(2))
                            .sum::<f64>()
                            .sqrt();
                        nodes.push(i);
                        residuals.push(r);
                        self.deviant.insert(at, i);
                        if !self.identified.iter().any(|&(v, _)| v == i) {
                            self.identified.push((i, k));
                        }
                    }
                    // Bit-equal to the law again: it listens to its neighbours.
                    (true, Ok(at)) => {
                        self.deviant.remove(at);
                        self.rejoined.push((i, k));
                        back.push(i);
                    }
                    _ => {}
                }
            }
            self.identified.sort_unstable();
            for &node in &back {
                events.push(Event::Rejoined { step: k, node });
            }
            if !nodes.is_empty() || !back.is_empty() {
                let k_now = &law.k[..plan.dim()];
                if let Some(predicted) = Self::loop_radius(plan, k_now, &self.deviant) {
                    self.rates.push(Rate {
                        after: if self.deviant.is_empty() {
                            RateAfter::Rejoined
                        } else {
                            RateAfter::Grounded
                        },
                        step: k,
                        predicted,
                        measured: None,
                    });
                }
            }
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
        // Track the first identified agent: the leader a defensive grounding follows.
        if let Some(&leader) = self.deviant.first() {
            let now = xs[leader];
            let relay = self.predict_leader(&law, &now);
            self.leader_last = Some(now);
            // Carried in every control; only the agents the defender grounds use it.
            self.control.relay = relay;
        }
        // Act once, for the agents identified by then: on the first alarm, or at
        // the trigger's step.
        let due = match self.trigger.at {
            Some(at) => k >= at,
            None => self.detection_step.is_some(),
        };
        if due && !self.acted && !self.deviant.is_empty() {
            self.acted = true;
            if let Some(e) = self.countermeasure(plan, k, &law) {
                self.decisions.push(e.clone());
                events.push(e);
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
    use crate::plan::Plan;
    use crate::reference::{run_steps, simulate};
    use rundir::scenario::{NETWORK_SCENARIO, parse};
    use std::path::Path;

    fn watch(text: &str) -> (Defender, Vec<Event>) {
        let plan = Plan::build(&parse(Path::new("t.toml"), text.to_string()).unwrap()).unwrap();
        let mut def = Defender::for_plan(&plan);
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
            let text = NETWORK_SCENARIO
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
    fn redesign_recovers_the_double_integrator_at_the_predicted_rate() {
        // Section 5, 2a on the section 6.1 platoon: node 6 frozen at step 40 (the
        // network now follows a leader); the redesigned K for L̄({6}) makes D decay
        // at the predicted grounded radius.
        let text = platoon(20, 1).replace("steps = 1500", "steps = 700")
            + "\n[[attack]]\nnode = 6\nat = 40\nmode = \"hijack\"\nk1 = [0.0157, 0.1826]\nc1 = 1.0\n";
        let plan = Plan::build(&parse(Path::new("t.toml"), text).unwrap()).unwrap();
        let mut def = Defender::default().with_policy(Policy::Redesign);
        let mut events = Vec::new();
        let mut steppers = plan.steppers();
        let mut prev: Option<Vec<State>> = None;
        run_steps(&plan, &mut steppers, |k, xs| {
            events.extend(def.observe(&plan, k, prev.as_deref(), xs));
            prev = Some(xs.to_vec());
            Ok(def.control())
        })
        .unwrap();
        def.measure_rates();
        assert_eq!(def.identified, vec![(6, 41)], "{events:?}");
        assert!(
            events
                .iter()
                .any(|e| matches!(e, Event::Countermeasure { .. })),
            "{events:?}"
        );
        let cm = def
            .rates
            .iter()
            .find(|r| r.after == RateAfter::Countermeasure)
            .expect("countermeasure rate");
        let measured = cm.measured.expect("measured");
        assert!(cm.predicted < 1.0 && measured < 1.0, "{cm:?}");
        assert!((measured - cm.predicted).abs() < 5e-3, "{cm:?}");
    }

    #[test]
    fn a_disturbance_is_identified_then_rejoins_at_the_leaderless_rate() {
        // Section 6.1, leaderless: vehicle 5 pushed during steps 10–20 leaves the
        // law from step 11 and follows it again from step 22; what follows decays
        // at the leaderless ρ, not at a grounded one.
        let text = include_str!("../../scenarios/section-6-1-leaderless-20.toml")
            .replace("steps = 1500", "steps = 400");
        let (mut def, events) = watch(&text);
        assert_eq!(def.identified, vec![(5, 11)]);
        assert_eq!(def.rejoined, vec![(5, 22)]);
        assert!(
            events.contains(&Event::Rejoined { step: 22, node: 5 }),
            "{events:?}"
        );
        def.measure_rates();
        let last = def.rates.last().expect("a rate");
        assert_eq!((last.after, last.step), (RateAfter::Rejoined, 22));
        let measured = last.measured.expect("measured");
        assert!(
            (measured - last.predicted).abs() < 5e-3 * last.predicted,
            "{last:?}"
        );
        // The consensus mode (λ1 = 0, where A has eigenvalue 1) is not in it.
        assert!(last.predicted < 0.95, "{last:?}");
    }

    #[test]
    fn redesign_refuses_with_the_numbers_when_no_gain_exists() {
        // The section 6.2 network: after one grounding M(A) = 1.07 ≥ δ̄ ≈ 1.056.
        let text = NETWORK_SCENARIO.replace("steps = 300", "steps = 120")
            + "\n[defence]\npolicy = \"redesign\"\n[[attack]]\nnode = 6\nat = 40\nmode = \"freeze\"\n";
        let (def, events) = watch(&text);
        assert!(def.countermeasure_steps.is_empty());
        let refused = events.iter().find_map(|e| match e {
            Event::CountermeasureRefused { reason, .. } => Some(reason.clone()),
            _ => None,
        });
        let reason = refused.expect("a refusal event");
        assert!(
            reason.contains("M(A) = 1.07") && reason.contains("δ = 1.06"),
            "{reason}"
        );
    }

    #[test]
    fn every_grounding_mode_is_identified_at_once_and_detected() {
        for mode in [
            "mode = \"freeze\"",
            "mode = \"cut-input\"",
            "mode = \"hijack\"\nk1 = [0.0448, 0.2045]\nc1 = 1.0",
        ] {
            let text = NETWORK_SCENARIO.replace("steps = 300", "steps = 400")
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
