//! The defender: what the coordinator concludes from the states alone (it is
//! never told of attacks — it is handed a [`Network`], which has none), and what
//! it does about it. One job per module:
//!
//! * [`alarm`] — the consensus-loss alarm: the predicted radius of each regime;
//! * [`identify`] — exact identification by recomputing every agent's step;
//! * [`residual`] — under noise, the residual detector that stands in for it;
//! * [`limit`] — where the followers of still leaders go (held or agreement);
//! * [`policy`] — the countermeasures and the loop radii `topology` predicts;
//! * [`rates`] — the measured rates, after the run.
//!
//! The defender is a [`StepObserver`]: the runner's [`crate::observers::Observers`]
//! pushes every step to [`Defender::observe`] (cheap: the alarm, the
//! identification, the leader's relay), then, when it asks, the runner has
//! [`Defender::analyse`] run (spectra and countermeasures, which may take long:
//! the swarm runs it on another thread while the clock thread keeps the
//! heartbeat going), then sends [`Defender::control`] with the next tick.

pub mod alarm;
pub mod floor;
pub mod identify;
pub mod limit;
pub mod policy;
pub mod rates;
pub mod residual;

use crate::observe::{Step, StepObserver};
use crate::plan::Network;
use alarm::Alarm;
use identify::Identifier;
use law::{Control, Law, MAX_DIM, State};
pub use rundir::scenario::{Policy, Trigger};
use rundir::summary::{Event, NoiseFloor, Rate, RateAfter, Verdict};

/// Analysis an observation asked for, done by [`Defender::analyse`] before the
/// next step, in the order asked.
#[derive(Debug, Clone)]
enum Pending {
    /// A regime began: predict its disagreement radius (the alarm's verdict)
    /// and, after agents left or rejoined the law, the rate D follows.
    Regime {
        after: RateAfter,
        step: u64,
        k: Vec<f64>,
        /// Its leaders: the agents out of the law and those the defender grounded.
        leaders: Vec<usize>,
    },
    /// Decide the countermeasure for a regime's leaders (the law boxed: it is
    /// the large one).
    Decide {
        step: u64,
        law: Box<Law>,
        leaders: Vec<usize>,
    },
    /// Identify the modes of a full fit window (boxed: it holds the states).
    Fit(Box<rates::Window>),
}

/// The defender's state over a run.
#[derive(Debug, Clone)]
pub struct Defender {
    policy: Policy,
    trigger: Trigger,
    alarm: Alarm,
    ident: Identifier,
    /// The control the defender wants in force from the next step: the gain
    /// (its epoch counts redesigns) and ground-more's grounded set and relay.
    control: Control,
    /// The identified leader's predicted next state (the control carries it
    /// once the defender grounds agents to follow it).
    relay: State,
    /// Whether the scripted trigger's step acted (on the alarm, every alarm
    /// gets a decision instead).
    acted: bool,
    pending: Vec<Pending>,
    /// Steps at which countermeasures were decided.
    pub countermeasure_steps: Vec<u64>,
    /// Predicted rates after each event (measured by [`Defender::measure_rates`]).
    pub rates: Vec<Rate>,
    /// Each rate's kind of regime (index-aligned with `rates`).
    rate_kinds: Vec<rates::RegimeKind>,
    /// What the fits of the rates are made from, step by step.
    trace: rates::Trace,
    /// The fit window being collected, if any (only the newest rate's).
    window: Option<rates::Window>,
    /// Each rate's modal fit once its window closed (index-aligned with `rates`).
    modal: Vec<Option<rates::ModalFit>>,
    /// x(k − 1), for the increments.
    previous: Vec<State>,
    /// The step the regime in force began.
    regime_start: u64,
    /// Every countermeasure decision (also in `events.jsonl`).
    pub decisions: Vec<Event>,
    /// Under noise, each agent's published state summed over the floor's
    /// window (the last [`FLOOR_WINDOW`] steps of the run, within the regime
    /// in force): the still leaders' mean states, whose limit the floor adds.
    floor_sums: Vec<State>,
    /// The window's first step and how many steps were summed.
    floor_from: Option<u64>,
    floor_count: u64,
}

/// The steps at a noisy run's end over which the mean of D² is measured
/// against the noise floor (fewer when the last regime is shorter).
pub const FLOOR_WINDOW: u64 = 500;
/// Under noise, a rate is fitted only over steps where D is at least this
/// many times the regime's noise floor √E[D²].
pub const NOISE_FIT_MARGIN: f64 = 100.0;
/// The fewest steps of a floor's window for a verdict on it.
pub const FLOOR_WINDOW_MIN: u64 = 100;
/// How far below the floor's root the regime's transient must have decayed
/// (ρ^t times its early size) at the window's start.
const FLOOR_SETTLED: f64 = 0.1;

impl Defender {
    /// A defender that observes and reports (policy none).
    pub fn new() -> Defender {
        Defender {
            policy: Policy::None,
            trigger: Trigger::default(),
            alarm: Alarm::default(),
            ident: Identifier::default(),
            control: Control::INITIAL,
            relay: [0.0; MAX_DIM],
            acted: false,
            pending: Vec::new(),
            countermeasure_steps: Vec::new(),
            rates: Vec::new(),
            rate_kinds: Vec::new(),
            trace: rates::Trace::default(),
            window: None,
            modal: Vec::new(),
            previous: Vec::new(),
            regime_start: 0,
            decisions: Vec::new(),
            floor_sums: Vec::new(),
            floor_from: None,
            floor_count: 0,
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

    /// The default defender with the network's policy and trigger.
    pub fn for_plan(net: &Network) -> Defender {
        Defender::default()
            .with_policy(net.policy)
            .with_trigger(net.trigger)
    }

    /// The control the next step is computed under: the gain in force (its epoch
    /// counts the redesigns) and, after a ground-more, the defensively grounded
    /// set with the relayed leader state. A decision taken on the states of step
    /// k is in it from then on: agents apply it when computing x(k + 1).
    pub fn control(&self) -> Control {
        self.control
    }

    /// The first consensus-loss alarm.
    pub fn detection_step(&self) -> Option<u64> {
        self.alarm.raised()
    }

    /// Identified agents, ascending, with the step each was first seen deviating.
    pub fn identified(&self) -> &[(usize, u64)] {
        &self.ident.identified
    }

    /// Identified agents that followed the law again, with the step.
    pub fn rejoined(&self) -> &[(usize, u64)] {
        &self.ident.rejoined
    }

    /// The law honest agents follow now: the network's, with the gain in force.
    fn law_in_force(&self, net: &Network) -> Law {
        let mut law = net.law;
        if self.control.gain_epoch != 0 {
            law.k = self.control.gain;
        }
        law
    }

    /// Observes one step (every step, in order, from 0): identification, the
    /// alarm, the leader's relay, and whether a countermeasure is due. Quick;
    /// what takes long waits for [`Defender::analyse`]. Returns what it noticed.
    pub fn observe(&mut self, step: &Step<'_>) -> Vec<Event> {
        let (net, k, xs) = (step.network, step.k, step.states);
        let mut events = Vec::new();
        // The control in force for the step just observed: what was issued after
        // the previous observation.
        let issued = self.control;
        let found = self.ident.observe(net, k, xs, &issued);
        for &node in &found.back {
            events.push(Event::Rejoined { step: k, node });
        }
        // Every identified agent follows the law again: a defence against an
        // attack that ended must not outlive it (an agent left grounded can
        // alone make the network unconsensusable, a redesigned K need not
        // stabilise the leaderless network).
        if !found.back.is_empty()
            && self.ident.deviant().is_empty()
            && let Some(undone) = self.undo(net, k)
        {
            self.decisions.push(undone.clone());
            events.push(undone);
        }
        // The law from the next step on (undone or not).
        let law = self.law_in_force(net);
        if k == 0 || found.changed() {
            // A regime begins: the nominal one at step 0, another whenever agents
            // leave or rejoin the law, or stop listening.
            let leaders = self.ident.leaders();
            self.pending.push(Pending::Regime {
                after: if k == 0 {
                    RateAfter::Nominal
                } else if self.ident.deviant().is_empty() {
                    RateAfter::Rejoined
                } else if leaders.is_empty() {
                    RateAfter::Disturbed
                } else {
                    RateAfter::Grounded
                },
                step: k,
                k: law.k[..net.dim()].to_vec(),
                leaders: self.leaders(&leaders),
            });
        }
        if !found.nodes.is_empty() {
            events.push(Event::Identified {
                step: k,
                nodes: found.nodes,
                residuals: found.residuals,
            });
        }
        self.record(&net.law, xs, step.disagreement);
        self.collect(k as usize, xs, &net.offsets, net.dim());
        if net.noise.is_some() {
            self.sum_floor(net, k, xs);
        }
        // Track the first identified agent: the leader a defensive grounding
        // follows; the control carries it once there is a grounding to follow it.
        if let Some(relay) = self.ident.predict_leader(&law, xs) {
            self.relay = relay;
            if !self.control.grounded.is_empty() {
                self.control.relay = relay;
            }
        }
        // At the trigger's step, act for the agents identified by then (on the
        // alarm instead, the analysis that raises it decides at once).
        if let Some(at) = self.trigger.at
            && k >= at
            && !self.acted
            && !self.ident.leaders().is_empty()
        {
            self.acted = true;
            self.pending.push(Pending::Decide {
                step: k,
                law: Box::new(law),
                leaders: self.leaders(&self.ident.leaders()),
            });
        }
        events
    }

    /// The stationary E[D²] of a regime's grounded set under noise: its
    /// leaders that the defender identified stand still, the others it
    /// grounded take the first one's relay (None: no floor, see
    /// [`floor::stationary_d2`]).
    fn regime_floor(
        &self,
        net: &Network,
        noise: &crate::plan::NoiseModel,
        kind: &rates::RegimeKind,
    ) -> Option<f64> {
        let identified = self.ident.leaders();
        let first = kind
            .leaders
            .iter()
            .copied()
            .find(|l| identified.binary_search(l).is_ok());
        let roles: Vec<floor::Role> = (0..net.n())
            .map(|i| match (kind.leaders.binary_search(&i).is_ok(), first) {
                (false, _) => floor::Role::Follower,
                (true, Some(l)) if i != l && identified.binary_search(&i).is_err() => {
                    floor::Role::Relay(l)
                }
                (true, _) => floor::Role::Still,
            })
            .collect();
        floor::stationary_d2(net, noise, &kind.k, &roles)
    }

    /// Sums step `k`'s published states into the floor's window, which starts
    /// again with each regime.
    fn sum_floor(&mut self, net: &Network, k: u64, xs: &[State]) {
        let from = self
            .regime_start
            .max(net.steps.saturating_sub(FLOOR_WINDOW));
        if k < from {
            return;
        }
        if self.floor_from != Some(from) {
            self.floor_from = Some(from);
            self.floor_sums = vec![[0.0; MAX_DIM]; xs.len()];
            self.floor_count = 0;
        }
        for (s, x) in self.floor_sums.iter_mut().zip(xs) {
            for (a, b) in s.iter_mut().zip(x) {
                *a += b;
            }
        }
        self.floor_count += 1;
    }

    /// The verdict of a noisy run whose last regime is stable: D at the noise
    /// floor its grounded set predicts ([`floor::stationary_d2`], plus the
    /// still leaders' limit D*² at their mean states over the window), or off
    /// it, or not settled yet. None when the model gives no floor (an agent
    /// adding an input; leaders beyond the dense solve's size).
    fn conclude_noisy(
        &self,
        net: &Network,
        noise: &crate::plan::NoiseModel,
        radius: f64,
        start: usize,
        end: usize,
    ) -> Option<Verdict> {
        if !self.ident.disturbed().is_empty() {
            return None;
        }
        let t = &self.trace;
        let (n, dim) = (net.n(), net.dim());
        let k = self.law_in_force(net).k[..dim].to_vec();
        let leaders = self.ident.leaders();
        let relay = leaders
            .first()
            .map_or(floor::Role::Still, |&l| floor::Role::Relay(l));
        let roles: Vec<floor::Role> = (0..n)
            .map(|i| {
                if leaders.binary_search(&i).is_ok() {
                    floor::Role::Still
                } else if self.control.grounded.contains(i) {
                    relay
                } else {
                    floor::Role::Follower
                }
            })
            .collect();
        let zero_mean = floor::stationary_d2(net, noise, &k, &roles)?;
        let undetermined = |more: u64| Verdict::Undetermined {
            radius,
            more_steps: more.max(1),
        };
        let Some(from) = self
            .floor_from
            .filter(|&f| f as usize >= start && f as usize <= end && self.floor_count > 0)
        else {
            return Some(undetermined(FLOOR_WINDOW_MIN));
        };
        let window = &t.disagreement[from as usize..=end];
        let steps = window.len() as u64;
        if steps < FLOOR_WINDOW_MIN {
            return Some(undetermined(FLOOR_WINDOW_MIN - steps));
        }
        // The still leaders' limit, at their mean published states.
        let all = self.leaders(&leaders);
        let dstar = if all.is_empty() {
            0.0
        } else {
            let c = self.floor_count as f64;
            let means: Vec<State> = self.floor_sums.iter().map(|s| s.map(|v| v / c)).collect();
            limit::still_leaders(net, &k, &all, &means)?.disagreement
        };
        // The regime's transient, from its early size at rate ρ, must be well
        // below the floor where the window starts.
        let early = start..=(start + rundir::rates::RATE_FIT_SKIP).min(end);
        let peak = early.map(|i| t.disagreement[i]).fold(0.0f64, f64::max) + dstar;
        let goal = FLOOR_SETTLED * zero_mean.sqrt();
        let left = peak * radius.powf((from as usize - start) as f64);
        if left.is_nan() || left > goal {
            let need = ((goal / peak).ln() / radius.ln()).ceil();
            let more = if need.is_finite() {
                (need as u64).saturating_sub(from - start as u64) + FLOOR_WINDOW_MIN
            } else {
                FLOOR_WINDOW
            };
            return Some(undetermined(more));
        }
        let measured = window.iter().map(|d| d * d).sum::<f64>() / steps as f64;
        let floor = NoiseFloor {
            predicted: zero_mean + dstar * dstar,
            measured,
            from,
            steps,
        };
        Some(if !floor.reached() {
            Verdict::OffFloor { radius, floor }
        } else if dstar * dstar > zero_mean {
            Verdict::Held {
                radius,
                disagreement: dstar,
                at_alarm: self
                    .alarm
                    .raised()
                    .and_then(|k| t.disagreement.get(k as usize).copied()),
                floor: Some(floor),
            }
        } else {
            Verdict::Consensus {
                radius,
                floor: Some(floor),
            }
        })
    }

    /// Records what the rates are later fitted from: D, ‖x‖, the increment and
    /// whether the regime's leaders stood still.
    fn record(&mut self, law: &Law, xs: &[State], d: f64) {
        let dim = law.dim;
        let norm2: f64 = xs.iter().flat_map(|x| x[..dim].iter()).map(|v| v * v).sum();
        let (inc, still, dev) = if self.previous.len() == xs.len() {
            let inc2: f64 = xs
                .iter()
                .zip(&self.previous)
                .flat_map(|(x, p)| (0..dim).map(move |c| x[c] - p[c]))
                .map(|v| v * v)
                .sum();
            let leaders = self.leaders(&self.ident.leaders());
            // Still to working precision: a leader held at a point by its own
            // law (a hijacker at its set point) may dither in the last bits,
            // within the round-off of one step of A at its state.
            let still = !leaders.is_empty()
                && leaders.iter().all(|&l| {
                    let (x, p) = (&xs[l], &self.previous[l]);
                    let err = law.advance_error(p, 0.0);
                    (0..dim).all(|c| (x[c] - p[c]).abs() <= 2.0 * err[c])
                });
            // Δe_i = Δx_i − mean Δx (the offsets are constant): fitted only in
            // regimes forced by a disturbance, so computed only while one is.
            let dev = if self.ident.disturbed().is_empty() {
                0.0
            } else {
                let n = xs.len() as f64;
                let mut mean = [0.0; MAX_DIM];
                for (x, p) in xs.iter().zip(&self.previous) {
                    for c in 0..dim {
                        mean[c] += (x[c] - p[c]) / n;
                    }
                }
                xs.iter()
                    .zip(&self.previous)
                    .flat_map(|(x, p)| (0..dim).map(move |c| x[c] - p[c] - mean[c]))
                    .map(|v| v * v)
                    .sum::<f64>()
                    .sqrt()
            };
            (inc2.sqrt(), still, dev)
        } else {
            (0.0, false, 0.0)
        };
        self.trace.disagreement.push(d);
        self.trace.norm.push(norm2.sqrt());
        self.trace.increment.push(inc);
        self.trace.leaders_still.push(still);
        self.trace.deviation_increment.push(dev);
        self.previous.clear();
        self.previous.extend_from_slice(xs);
    }

    /// Collects step `k`'s deviation into the newest rate's fit window: opens
    /// it the step before the window's first, and hands it to the analysis once
    /// it holds every step it fits.
    fn collect(&mut self, k: usize, xs: &[State], offsets: &[State], dim: usize) {
        if self.window.is_none()
            && let Some(i) = self.rates.len().checked_sub(1)
            && self.modal[i].is_none()
            && k + 1 == self.rates[i].step as usize + rundir::rates::MODE_FIT_SKIP
        {
            self.window = Some(rates::Window::open(i, self.rates[i].step, xs.len() * dim));
        }
        let Some(w) = &mut self.window else {
            return;
        };
        let n = xs.len() as f64;
        let mut mean = [0.0; MAX_DIM];
        for (x, h) in xs.iter().zip(offsets) {
            for c in 0..dim {
                mean[c] += (x[c] - h[c]) / n;
            }
        }
        w.push(
            xs.iter()
                .zip(offsets)
                .flat_map(|(x, h)| (0..dim).map(move |c| x[c] - h[c] - mean[c])),
        );
        if w.full()
            && let Some(w) = self.window.take()
        {
            self.pending.push(Pending::Fit(Box::new(w)));
        }
    }

    /// Fits the modes of a closed window, cut where its regime ended (the step
    /// before the next rate's, or `end`).
    fn finish_window(&mut self, net: &Network, w: &rates::Window, end: usize) {
        let (graph, model) = (&net.graph, policy::dynamics(net));
        let model = model.as_ref();
        let next = self
            .rates
            .get(w.rate + 1)
            .map_or(usize::MAX, |r| (r.step as usize).saturating_sub(1));
        let kind = self.rate_kinds.get(w.rate).cloned().unwrap_or_default();
        let mut end = end.min(next);
        // Under noise, a rate is measured only while D is well above the noise
        // floor: below it, D is the noise, not the regime's decay.
        let mut below = None;
        if let Some(noise) = &net.noise
            && let Some(f) = self.regime_floor(net, noise, &kind)
        {
            let bar = NOISE_FIT_MARGIN * f.sqrt();
            if let Some(s) =
                (w.from..=end).find(|&s| self.trace.disagreement.get(s).is_some_and(|&d| d < bar))
            {
                end = s.saturating_sub(1);
                below = Some((s, bar));
            }
        }
        let mut fit = rates::fit_modes(w, end, &self.trace, &kind, graph, model);
        if let (Err(rates::NoModes::Short(_)), Some((s, bar))) = (&fit, below) {
            fit = Err(rates::NoModes::Short(format!(
                "below the noise floor: D fell under {bar:.3e} ({NOISE_FIT_MARGIN} × √E[D²]) at \
                 step {s}, {} steps into the window; a fit needs {}",
                s - w.from,
                rundir::rates::RATE_FIT_MIN
            )));
        }
        if let Some(slot) = self.modal.get_mut(w.rate) {
            *slot = Some(fit);
        }
    }

    /// A new rate's regime begins at `step`: the window being collected ends
    /// the step before.
    fn push_rate(&mut self, net: &Network, rate: Rate, kind: rates::RegimeKind) {
        let step = rate.step as usize;
        self.rates.push(rate);
        self.rate_kinds.push(kind);
        self.modal.push(None);
        if let Some(w) = self.window.take() {
            self.finish_window(net, &w, step.saturating_sub(1));
        }
    }

    /// Undoes the countermeasure in force, from the next step: the grounded
    /// agents are released and the plan's gain restored. None when there is
    /// nothing to undo.
    fn undo(&mut self, net: &Network, k: u64) -> Option<Event> {
        let released: Vec<usize> = self.control.grounded.iter().collect();
        let changed_gain = self.control.gain_epoch != 0
            && self.control.gain[..net.dim()] != net.law.k[..net.dim()];
        if released.is_empty() && !changed_gain {
            self.acted = false;
            return None;
        }
        self.control.grounded = law::AgentSet::EMPTY;
        let k_restored = changed_gain.then(|| {
            // A new epoch carrying the plan's K: every agent switches at once.
            self.control.gain_epoch += 1;
            self.control.gain = net.law.k;
            net.law.k[..net.dim()].to_vec()
        });
        // A later attack may be countered again.
        self.acted = false;
        Some(Event::CountermeasureUndone {
            step: k,
            released,
            k_restored,
        })
    }

    /// The leaders of a regime with agents `deviant` out of the law: they and
    /// the agents the defender grounded, ascending.
    fn leaders(&self, deviant: &[usize]) -> Vec<usize> {
        let mut all: Vec<usize> = deviant
            .iter()
            .copied()
            .chain(self.control.grounded.iter())
            .collect();
        all.sort_unstable();
        all.dedup();
        all
    }

    /// Whether the last observation left analysis to do before the next step.
    pub fn needs_analysis(&self) -> bool {
        !self.pending.is_empty()
    }

    /// Does the analysis the last observation asked for — the predicted rates
    /// (spectra) and the countermeasure (which may take long) — and applies the
    /// decision to the control. Returns the decision's event, if any.
    pub fn analyse(&mut self, net: &Network) -> Vec<Event> {
        let mut events = Vec::new();
        let mut queue: std::collections::VecDeque<Pending> =
            std::mem::take(&mut self.pending).into();
        while let Some(p) = queue.pop_front() {
            match p {
                Pending::Regime {
                    after,
                    step,
                    k,
                    leaders,
                } => {
                    let Some(radius) = policy::loop_radius(net, &k, &leaders) else {
                        continue;
                    };
                    self.regime_start = step;
                    self.push_rate(
                        net,
                        Rate::predicted(after, step, radius),
                        rates::RegimeKind {
                            leaders: leaders.clone(),
                            k: k.clone(),
                            forced: after == RateAfter::Disturbed,
                        },
                    );
                    let Some(alarm) =
                        self.alarm
                            .regime(step, radius, &leaders, &self.trace.disagreement)
                    else {
                        continue;
                    };
                    events.push(alarm);
                    // Acting on the alarm: every alarm gets a decision, now, for
                    // the step it went up (applied, or refused with the reason).
                    if self.trigger.at.is_none() {
                        queue.push_front(Pending::Decide {
                            step,
                            law: Box::new(self.law_in_force(net)),
                            leaders,
                        });
                    }
                }
                Pending::Decide { step, law, leaders } => {
                    let Some(d) =
                        policy::decide(self.policy, &self.trigger, net, &leaders, &law, step)
                    else {
                        continue;
                    };
                    if let Some(g) = &d.gain {
                        let mut gain = [0.0; MAX_DIM];
                        gain[..g.len()].copy_from_slice(g);
                        self.control.gain_epoch += 1;
                        self.control.gain = gain;
                    }
                    if let Some(set) = d.grounded {
                        // Added to those a countermeasure before grounded.
                        for v in set.iter() {
                            let _ = self.control.grounded.insert(v);
                        }
                        self.control.relay = self.relay;
                    }
                    let mut after = None;
                    if let Some(predicted) = d.predicted {
                        self.countermeasure_steps.push(step);
                        // The countered regime: a loss if the defence leaves ρ ≥ 1.
                        let leaders = self.leaders(&leaders);
                        self.regime_start = step;
                        self.push_rate(
                            net,
                            Rate::predicted(RateAfter::Countermeasure, step, predicted),
                            rates::RegimeKind {
                                leaders: leaders.clone(),
                                k: self.law_in_force(net).k[..net.dim()].to_vec(),
                                forced: !self.ident.disturbed().is_empty(),
                            },
                        );
                        after = self.alarm.countered(
                            step,
                            predicted,
                            &leaders,
                            &self.trace.disagreement,
                        );
                    }
                    self.decisions.push(d.event.clone());
                    events.push(d.event);
                    events.extend(after);
                }
                Pending::Fit(w) => self.finish_window(net, &w, w.to),
            }
        }
        events
    }

    /// [`Defender::observe`] then, if asked, [`Defender::analyse`] on this thread:
    /// what the in-process runners do.
    pub fn observe_and_analyse(&mut self, net: &Network, k: u64, xs: &[State]) -> Vec<Event> {
        let mut events = self.observe(&Step::new(net, k, xs));
        if self.needs_analysis() {
            events.extend(self.analyse(net));
        }
        events
    }

    /// What the run's end says about consensus ([`Verdict`]), for the last
    /// regime. Its predicted radius decides divergence (ρ ≥ 1 − 10⁻⁹, the
    /// alarm's threshold; whether D is growing from its envelope over the
    /// regime). Otherwise: with leaders standing still, the model's limit of the
    /// followers ([`limit::still_leaders`]) decides — a limit apart (D* above
    /// what the arithmetic can tell from zero) is `held` once the followers are
    /// within 10⁻³ of D* of it, whatever D was when the regime began; a limit at
    /// agreement, or moving leaders, is `consensus` once D fell a millionfold in
    /// the regime (absolutely, or relative to ‖x‖ on a growing common
    /// trajectory) or to the round-off floor. Not yet: `undetermined`, with
    /// about the steps still needed at rate ρ.
    pub fn conclude(&self, net: &Network) -> Option<Verdict> {
        /// How far a deviation must fall, relative to its size early in the regime.
        const DECAY: f64 = 1e-6;
        /// How close to a limit apart the followers must be, relative to D*.
        const HELD: f64 = 1e-3;
        let radius = self.alarm.radius()?;
        let t = &self.trace;
        let end = t.disagreement.len().checked_sub(1)?;
        let start = (self.regime_start as usize).min(end);
        if alarm::lost(radius) {
            return Some(Verdict::Diverging {
                radius,
                growing: envelope_grows(&t.disagreement[start..=end]),
            });
        }
        if let Some(noise) = &net.noise
            && let Some(v) = self.conclude_noisy(net, noise, radius, start, end)
        {
            return Some(v);
        }
        let more_steps = |now: f64, goal: f64| {
            let more = ((goal / now).ln() / radius.ln()).ceil();
            if more.is_finite() && more > 0.0 {
                more as u64
            } else {
                1
            }
        };
        // Leaders standing still over the last steps: where the model says the
        // followers go. (In a regime's first step, agents the defender grounded
        // move onto the relay, so one still step is not enough.)
        let leaders = self.leaders(&self.ident.leaders());
        let still = end >= start + 2 && t.leaders_still[end - 1..=end].iter().all(|&s| s);
        if still
            && let Some(lim) = limit::still_leaders(
                net,
                &self.law_in_force(net).k[..net.dim()],
                &leaders,
                &self.previous,
            )
            && lim.disagreement > lim.noise
        {
            let goal = (HELD * lim.disagreement).max(lim.noise);
            if lim.gap <= goal {
                return Some(Verdict::Held {
                    radius,
                    disagreement: t.disagreement[end],
                    at_alarm: self
                        .alarm
                        .raised()
                        .and_then(|k| t.disagreement.get(k as usize).copied()),
                    floor: None,
                });
            }
            return Some(Verdict::Undetermined {
                radius,
                more_steps: more_steps(lim.gap, goal),
            });
        }
        let early = start..=(start + rundir::rates::RATE_FIT_SKIP).min(end);
        let peak = |v: &dyn Fn(usize) -> f64| early.clone().map(v).fold(0.0f64, f64::max);
        // D fell a millionfold — absolutely, or relative to ‖x‖ when the agents
        // agree on a trajectory that grows (a leader with its own unstable
        // dynamics) — or to the round-off floor.
        let d = |k: usize| t.disagreement[k];
        let rel = |k: usize| t.disagreement[k] / t.norm[k].max(f64::MIN_POSITIVE);
        let floor = rundir::rates::ROUND_OFF;
        let target = (DECAY * peak(&d)).max(floor * t.norm[end]);
        if d(end) <= target || rel(end) <= (DECAY * peak(&rel)).max(floor) {
            return Some(Verdict::Consensus {
                radius,
                floor: None,
            });
        }
        Some(Verdict::Undetermined {
            radius,
            more_steps: more_steps(d(end), target),
        })
    }

    /// Fits the measured rate of every predicted one from what was observed
    /// ([`rates::measure`]).
    pub fn measure_rates(&mut self, net: &Network) {
        // A window the run ended in ends with it.
        if let Some(w) = self.window.take() {
            let end = self.trace.norm.len().saturating_sub(1);
            self.finish_window(net, &w, end);
        }
        rates::measure(&mut self.rates, &self.trace, &self.rate_kinds, &self.modal);
    }
}

/// Whether `d` (a regime's D) grows: its envelope over the regime's last
/// quarter (up to 200 steps) above its envelope over the first — not two
/// samples, which an oscillating mode can put either way.
fn envelope_grows(d: &[f64]) -> bool {
    let w = (d.len() / 4).clamp(1, 200);
    let top = |s: &[f64]| {
        s.iter()
            .copied()
            .filter(|v| !v.is_nan())
            .fold(0.0f64, f64::max)
    };
    d.len() >= 2 && top(&d[d.len() - w..]) > top(&d[..w])
}

impl StepObserver for Defender {
    fn step(&mut self, step: &Step<'_>, noticed: &mut Vec<Event>) -> std::io::Result<()> {
        noticed.extend(self.observe(step));
        Ok(())
    }
}

impl Default for Defender {
    fn default() -> Self {
        Defender::new()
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
        let plan = Plan::build(
            &parse(Path::new("t.toml"), text.to_string()).unwrap(),
            &crate::host::LIMITS,
        )
        .unwrap();
        let mut def = Defender::for_plan(&plan);
        let mut events = Vec::new();
        simulate(&plan, &mut |k, xs| {
            events.extend(def.observe_and_analyse(&plan, k, xs));
            Ok(())
        })
        .unwrap();
        def.measure_rates(&plan);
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
            assert!(def.identified().is_empty());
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
        // The grounded loop still converges under the leaderless K (slowly): no
        // loss, so no alarm; the redesign is scripted at step 60.
        let text = platoon(20, 1).replace("steps = 1500", "steps = 700")
            + "\n[defence]\npolicy = \"redesign\"\nat = 60\n\
               [[attack]]\nnode = 6\nat = 40\nmode = \"hijack\"\nk1 = [0.0157, 0.1826]\nc1 = 1.0\n";
        let (plan, mut def, events) = defended(&text);
        def.measure_rates(&plan);
        assert_eq!(def.identified(), vec![(6, 41)], "{events:?}");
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
        // The hijacker closes its own loop with k1: a leader on dynamics of its
        // own (A − B·k1, not A) drives the followers, so no graph mode follows
        // the grounded loop's map alone. The rate is D's, said so, and close.
        assert_eq!(cm.series.as_deref(), Some("disagreement"), "{cm:?}");
        assert!(
            cm.note
                .as_deref()
                .is_some_and(|n| n.contains("drives them")),
            "{cm:?}"
        );
        assert!((measured - cm.predicted).abs() < 5e-3, "{cm:?}");
    }

    #[test]
    fn a_disturbance_is_identified_then_rejoins_at_the_leaderless_rate() {
        // Section 6.1, leaderless: vehicle 5 pushed during steps 10–20 leaves the
        // law from step 11 and follows it again from step 22; what follows decays
        // at the leaderless ρ, not at a grounded one.
        let text = include_str!("../../../scenarios/section-6-1-leaderless-20.toml")
            .replace("steps = 1500", "steps = 400");
        let (def, events) = watch(&text);
        assert_eq!(def.identified(), vec![(5, 11)]);
        assert_eq!(def.rejoined(), vec![(5, 22)]);
        assert!(
            events.contains(&Event::Rejoined { step: 22, node: 5 }),
            "{events:?}"
        );
        let last = def.rates.last().expect("a rate");
        assert_eq!((last.after, last.step), (RateAfter::Rejoined, 22));
        let measured = last.measured.expect("measured");
        assert!((measured - last.predicted).abs() < 1e-6, "{last:?}");
        // The consensus mode (λ1 = 0, where A has eigenvalue 1) is not in it.
        assert!(last.predicted < 0.95, "{last:?}");
    }

    #[test]
    fn a_disturbed_agent_still_listens_so_the_network_stays_leaderless() {
        // The section 6.2 network (unstable A): one leader would cost
        // consensusability, but node 6 pushed by a constant input during steps
        // 40–400 still follows the law plus that input. No alarm, no
        // countermeasure; the regime is the leaderless one, forced: D settles
        // at the offset the input holds, and its increments decay at the
        // leaderless rate.
        let text = NETWORK_SCENARIO.replace("steps = 300", "steps = 600")
            + "\n[defence]\npolicy = \"ground-more\"\n[[attack]]\nnode = 6\nat = 40\n\
               mode = \"disturb\"\ninput = 0.5\nuntil = 400\n";
        let (plan, mut def, events) = defended(&text);
        def.measure_rates(&plan);
        assert_eq!(def.identified(), vec![(6, 41)], "{events:?}");
        assert_eq!(def.detection_step(), None, "{events:?}");
        assert!(def.decisions.is_empty(), "{events:?}");
        assert!(def.control().grounded.is_empty());
        let nominal = def.rates.first().expect("the nominal rate").clone();
        let forced = def
            .rates
            .iter()
            .find(|r| r.after == RateAfter::Disturbed)
            .unwrap_or_else(|| panic!("no disturbed regime: {:?}", def.rates));
        assert_eq!(forced.step, 41);
        // The leaderless radius: what the plan's K gives the network with nobody grounded.
        let plan = Plan::build(
            &parse(Path::new("t.toml"), text.clone()).unwrap(),
            &crate::host::LIMITS,
        )
        .unwrap();
        let leaderless = policy::loop_radius(&plan, &plan.law.k[..2], &[]).expect("radius");
        assert_eq!(forced.predicted, leaderless, "{forced:?}");
        // The nominal regime from step 0 is the same leaderless loop.
        assert_eq!(
            (nominal.after, nominal.step, nominal.predicted),
            (RateAfter::Nominal, 0, leaderless)
        );
        assert!(forced.predicted < 1.0);
        // Under unstable A the states grow, so the deviation meets the
        // round-off floor (relative to ‖x‖) early: a short window, cut there
        // (at step 130, 86 steps in), on which the graph modes still show ρ.
        let m = forced
            .measured
            .unwrap_or_else(|| panic!("not measured: {forced:?}"));
        assert_eq!(
            forced.series.as_deref(),
            Some("graph modes of the increments"),
            "{forced:?}"
        );
        assert!((m - forced.predicted).abs() < 1e-6, "{forced:?}");
        let [from, to] = forced.window.expect("a window");
        assert!(from == 44 && to < 200, "{forced:?}");
        assert_eq!(def.rejoined(), vec![(6, 402)], "{events:?}");
    }

    #[test]
    fn a_long_disturbance_of_the_platoon_decays_at_the_leaderless_rate() {
        // Section 6.1, leaderless, vehicle 5 pushed from step 10 to 900: D
        // settles at the offset the push holds; its increments decay at ρ.
        let text = include_str!("../../../scenarios/section-6-1-leaderless-20.toml")
            .replace("until = 20", "until = 900")
            .replace("steps = 1500", "steps = 1000");
        let (plan, mut def, events) = defended(&text);
        def.measure_rates(&plan);
        assert_eq!(def.detection_step(), None, "{events:?}");
        let forced = def
            .rates
            .iter()
            .find(|r| r.after == RateAfter::Disturbed)
            .unwrap_or_else(|| panic!("no disturbed regime: {:?}", def.rates));
        // The leaderless ρ, not the 0.977 of vehicle 5 grounded. A norm's fit
        // missed it by 3e-3 (the window reaches the round-off floor before
        // the slowest of many close modes takes over); the graph modes
        // separate them.
        let m = forced
            .measured
            .unwrap_or_else(|| panic!("not measured: {forced:?}"));
        assert!((m - forced.predicted).abs() < 1e-6, "{forced:?}");
        assert!((0.9..0.92).contains(&forced.predicted), "{forced:?}");
        assert!(
            forced.note.is_none()
                && forced.series.as_deref() == Some("graph modes of the increments"),
            "{forced:?}"
        );
    }

    #[test]
    fn a_hijacked_agent_is_a_leader_once_its_input_follows_its_own_state() {
        // A hijack's first deviation reads as the law plus an input; the next,
        // whose input differs, shows the agent no longer listens: a leader
        // from then, so the grounded loop's alarm follows one step after the
        // identification.
        let text = NETWORK_SCENARIO.replace("steps = 300", "steps = 120")
            + "\n[[attack]]\nnode = 6\nat = 40\nmode = \"hijack\"\nk1 = [0.0448, 0.2045]\nc1 = 1.0\n";
        let (def, events) = watch(&text);
        assert_eq!(def.identified(), vec![(6, 41)], "{events:?}");
        assert_eq!(def.detection_step(), Some(42), "{events:?}");
        let after: Vec<(RateAfter, u64)> = def.rates.iter().map(|r| (r.after, r.step)).collect();
        assert_eq!(
            after,
            vec![
                (RateAfter::Nominal, 0),
                (RateAfter::Disturbed, 41),
                (RateAfter::Grounded, 42)
            ],
            "{:?}",
            def.rates
        );
    }

    /// `text` run in-process with its scenario's defence acting, as the swarm
    /// runs it: the plan, the defender afterwards, and its events.
    fn defended(text: &str) -> (Plan, Defender, Vec<Event>) {
        let plan = Plan::build(
            &parse(Path::new("t.toml"), text.to_string()).unwrap(),
            &crate::host::LIMITS,
        )
        .unwrap();
        let mut def = Defender::for_plan(&plan);
        let mut events = Vec::new();
        let mut steppers = plan.steppers();
        run_steps(&plan, &mut steppers, |k, xs| {
            events.extend(def.observe_and_analyse(&plan, k, xs));
            Ok::<_, std::io::Error>(def.control())
        })
        .unwrap();
        (plan, def, events)
    }

    /// The rates of `text` run in-process with its defence, measured.
    fn measured_rates(text: &str) -> Vec<Rate> {
        let (plan, mut def, _) = defended(text);
        def.measure_rates(&plan);
        def.rates
    }

    #[test]
    fn a_frozen_leader_holds_the_followers_and_their_increments_decay_at_the_rate() {
        // N = 24, unstable A, node 5 frozen at 60, ground-more: D settles on a
        // non-zero value (the followers' fixed point), which a fit of ln D took
        // for a rate near 1 (0.99946 against 0.99101).
        let text = "name = \"r\"\nsteps = 600\n[graph]\nn = 24\nd = 6\nseed = 31337\n\
                    [dynamics]\na = [[1.07, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\n\
                    [initial]\nseed = 7\nscale = 5.0\n[defence]\npolicy = \"ground-more\"\n\
                    [[attack]]\nnode = 5\nat = 60\nmode = \"freeze\"\n";
        let rates = measured_rates(text);
        let cm = rates
            .iter()
            .find(|r| r.after == RateAfter::Countermeasure)
            .expect("a countermeasure");
        let m = cm.measured.expect("measured");
        assert!((m - cm.predicted).abs() < 1e-6, "{cm:?}");
        assert_eq!(cm.series.as_deref(), Some("graph modes of the increments"));
        // The grounded regime it replaced at once lasted no step: not measured
        // (after the nominal one from step 0).
        assert_eq!(rates[0].after, RateAfter::Nominal);
        let g = &rates[1];
        assert_eq!(
            (g.after, g.step, g.measured),
            (RateAfter::Grounded, 61, None)
        );
        assert!(
            g.note
                .as_deref()
                .is_some_and(|w| w.contains("lasted 0 steps")),
            "{g:?}"
        );
    }

    #[test]
    fn after_a_release_the_fit_stops_at_the_round_off_floor() {
        // Frozen at 40, released at 100 on the section 6.2 network: the
        // leaderless regime decays fast to round-off, which must not enter the fit.
        let text = NETWORK_SCENARIO.replace("steps = 300", "steps = 500")
            + "\n[[attack]]\nnode = 6\nat = 40\nmode = \"freeze\"\n\
               [[attack]]\nnode = 6\nat = 100\nmode = \"release\"\n";
        let rates = measured_rates(&text);
        let back = rates
            .iter()
            .find(|r| r.after == RateAfter::Rejoined)
            .expect("a rejoin");
        // D falls to round-off within 120 steps while close modes still share
        // it (a norm's local rate creeps from 0.80 towards ρ = 0.8307): the
        // window stops at the floor (a window running into round-off gave
        // 0.948), and the graph modes give ρ on what is left.
        let m = back.measured.unwrap_or_else(|| panic!("{back:?}"));
        assert!((m - back.predicted).abs() < 1e-6, "{back:?}");
        let [from, to] = back.window.expect("window");
        assert!(from == 104 && to < 250, "cut at the floor: {back:?}");
        assert_eq!(back.series.as_deref(), Some("graph modes"), "{back:?}");
    }

    #[test]
    fn the_relay_is_exact_from_its_first_step() {
        // Node 6's input cut at 40, ground-more grounds node 10 at the alarm
        // (41): from the first state the relay sets, node 10 is where node 6 is,
        // bit for bit — no step behind (D jumped 500-fold at that step when the
        // first prediction had no earlier state of the leader to go on).
        let text = NETWORK_SCENARIO.replace("steps = 300", "steps = 90")
            + "\n[defence]\npolicy = \"ground-more\"\n[[attack]]\nnode = 6\nat = 40\n\
               mode = \"cut-input\"\n";
        let plan = Plan::build(
            &parse(Path::new("t.toml"), text).unwrap(),
            &crate::host::LIMITS,
        )
        .unwrap();
        let mut def = Defender::for_plan(&plan);
        let mut events = Vec::new();
        let mut states = Vec::new();
        let mut steppers = plan.steppers();
        run_steps(&plan, &mut steppers, |k, xs| {
            events.extend(def.observe_and_analyse(&plan, k, xs));
            states.push(xs.to_vec());
            Ok::<_, std::io::Error>(def.control())
        })
        .unwrap();
        let (at, added) = events
            .iter()
            .find_map(|e| match e {
                Event::Countermeasure { step, added, .. } => Some((*step as usize, added.clone())),
                _ => None,
            })
            .expect("a countermeasure");
        assert_eq!((at, &added[..]), (41, &[10][..]), "{events:?}");
        for (k, xs) in states.iter().enumerate().skip(at + 1) {
            assert_eq!(
                xs[10].map(f64::to_bits),
                xs[6].map(f64::to_bits),
                "step {k}"
            );
        }
    }

    #[test]
    fn a_defence_is_undone_when_the_attack_ends() {
        // Node 6's input cut during steps 40–100 on the section 6.2 network: one
        // leader costs consensusability, so ground-more grounds node 10 to
        // follow it. When node 6 follows the law again, node 10 is released
        // (alone it would keep the network unconsensusable) and the network
        // converges at the leaderless rate.
        let text = NETWORK_SCENARIO.replace("steps = 300", "steps = 500")
            + "\n[defence]\npolicy = \"ground-more\"\n[[attack]]\nnode = 6\nat = 40\n\
               mode = \"cut-input\"\n[[attack]]\nnode = 6\nat = 100\nmode = \"release\"\n";
        let (plan, mut def, events) = defended(&text);
        def.measure_rates(&plan);
        let added = events.iter().find_map(|e| match e {
            Event::Countermeasure { added, step, .. } => Some((*step, added.clone())),
            _ => None,
        });
        let (at, added) = added.unwrap_or_else(|| panic!("no countermeasure: {events:?}"));
        assert_eq!(at, 41);
        let back = def.rejoined().first().map(|r| r.1).expect("node 6 rejoins");
        assert!(
            events.contains(&Event::CountermeasureUndone {
                step: back,
                released: added.clone(),
                k_restored: None,
            }),
            "{events:?}"
        );
        assert!(def.control().grounded.is_empty());
        let last = def.rates.last().expect("a rate");
        assert_eq!((last.after, last.step), (RateAfter::Rejoined, back));
        assert!(last.predicted < 1.0, "{last:?}");
        // With the relay exact from its first step, the network tracks node 6
        // so closely that at the rejoin its deviation may already sit at
        // round-off beside the grown ‖x‖: then no fit can measure the rate,
        // and the note says so.
        let floor = last.note.as_deref().is_some_and(|n| {
            n.contains("round-off floor") || n.contains("no graph mode stayed above")
        });
        assert!(last.measured.is_some_and(|m| m < 1.0) || floor, "{last:?}");
        assert!(
            matches!(def.conclude(&plan), Some(Verdict::Consensus { .. })),
            "{:?}",
            def.conclude(&plan)
        );
    }

    #[test]
    fn a_redesigned_gain_gives_way_to_the_plans_when_the_attacked_agent_is_released() {
        let text = platoon(20, 1).replace("steps = 1500", "steps = 500")
            + "\n[defence]\npolicy = \"redesign\"\nat = 60\n\
               [[attack]]\nnode = 6\nat = 40\nmode = \"freeze\"\n\
               [[attack]]\nnode = 6\nat = 300\nmode = \"release\"\n";
        let (plan, def, events) = defended(&text);
        let redesigned = events.iter().any(|e| {
            matches!(e, Event::Countermeasure { step: 60, k_new, .. } if k_new[..] != plan.law.k[..2])
        });
        assert!(redesigned, "{events:?}");
        let undone = events.iter().find_map(|e| match e {
            Event::CountermeasureUndone {
                step, k_restored, ..
            } => Some((*step, k_restored.clone())),
            _ => None,
        });
        assert_eq!(
            undone,
            Some((301, Some(plan.law.k[..2].to_vec()))),
            "{events:?}"
        );
        // In force from the next step: the plan's K, in a new epoch.
        assert_eq!(def.control().gain[..2], plan.law.k[..2]);
        assert_eq!(def.control().gain_epoch, 2);
    }

    #[test]
    fn an_agent_whose_law_input_rounds_to_nothing_is_not_seen_rejoining() {
        // Cut input under unstable A: the attacked agent's state grows as 1.07^k
        // and, once the followers track it closely, the law's input no longer
        // changes its step in floating point. Bit-equal to the law then proves
        // nothing: it must stay identified, or its defence would be undone and
        // redone at every such step.
        let text = NETWORK_SCENARIO.replace("steps = 300", "steps = 900")
            + "\n[defence]\npolicy = \"ground-more\"\n[[attack]]\nnode = 6\nat = 50\nmode = \"cut-input\"\n";
        let (_, def, events) = defended(&text);
        assert!(def.rejoined().is_empty(), "{:?}", def.rejoined());
        let decisions = events
            .iter()
            .filter(|e| {
                matches!(
                    e,
                    Event::Countermeasure { .. } | Event::CountermeasureUndone { .. }
                )
            })
            .count();
        assert_eq!(decisions, 1, "{events:?}");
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
            assert_eq!(def.identified(), vec![(6, 41)], "{mode}: {events:?}");
            let det = def
                .detection_step()
                .unwrap_or_else(|| panic!("{mode}: not detected"));
            assert!(det > 40, "{mode}: alarm before the attack");
            eprintln!("{mode}: detected at step {det}");
        }
    }
}
