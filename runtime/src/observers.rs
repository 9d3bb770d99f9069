//! The observers of one run and the defender, driven alike by every runner —
//! the swarm's clock thread and the reference simulator ([`Observers`]).
//! After each step, [`Observers::step`] says whether the defender has analysis
//! to do ([`Next::Analyse`]: the runner runs [`Observers::analyse`] however it
//! must — the swarm on another thread while it keeps the heartbeat), then the
//! runner applies [`Observers::control`], the defender's decision, to the next
//! tick. At the end, [`Observers::finish`] makes the run's one [`Summary`] and
//! hands it to every observer.

use crate::defence::Defender;
use crate::error::{ObserveError, abbreviate};
use crate::observe::{Step, StepObserver, Witness};
use crate::plan::{Network, Plan};
use law::{Control, State};
use rundir::summary::{AppliedAttack, Event, NodeStep, Outcome, RunMode, Summary, Verdict};
use std::time::Duration;

/// Relative floor under which the disagreement counts as consensus reached
/// (when the defender has no verdict).
pub const CONVERGED_REL: f64 = 1e-6;

/// What the runner does after [`Observers::step`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[must_use]
pub enum Next {
    /// Issue the next tick under [`Observers::control`].
    Tick,
    /// Run [`Observers::analyse`] first (spectra, a countermeasure: it may take
    /// seconds), then issue the next tick under [`Observers::control`].
    Analyse,
}

/// How a run ended, as its runner saw it: what [`Observers::finish`] adds to
/// what the observers saw.
#[derive(Debug, Clone)]
pub struct Ending {
    /// Swarm or reference.
    pub mode: RunMode,
    /// Wall time of the whole run.
    pub wall: Duration,
    /// Wall time of the stepping loop (steps/s is measured over it).
    pub loop_time: Duration,
    /// Until every agent joined (a swarm that started).
    pub join_time: Option<Duration>,
    /// Completed, failed, interrupted.
    pub outcome: Outcome,
    /// Why it did not complete.
    pub error: Option<String>,
}

/// Observers a caller adds to a run beyond the recorder and the defender (a
/// live view, a campaign's row builder, a detector of its own).
#[derive(Default)]
pub struct Extra {
    /// Told the orders too.
    pub witnesses: Vec<Box<dyn Witness>>,
    /// Seeing what the defender sees.
    pub observers: Vec<Box<dyn StepObserver>>,
}

/// Every observer of one run, and the defender: the one place a step, an
/// event, an order and the end are handed out.
pub struct Observers<'n> {
    network: &'n Network,
    defender: Defender,
    witnesses: Vec<Box<dyn Witness + 'n>>,
    observers: Vec<Box<dyn StepObserver + 'n>>,
    /// The last step pushed: k, D(k), ‖ē‖.
    last: Option<(u64, f64, f64)>,
    /// Every order handed to the witnesses, for the summary.
    applied: Vec<AppliedAttack>,
    noticed: Vec<Event>,
}

impl<'n> Observers<'n> {
    /// The observers of a run of `network` with `defender` and no other.
    pub fn new(network: &'n Network, defender: Defender) -> Observers<'n> {
        Observers {
            network,
            defender,
            witnesses: Vec::new(),
            observers: Vec::new(),
            last: None,
            applied: Vec::new(),
            noticed: Vec::new(),
        }
    }

    /// These observers and `w`, which is told the orders too.
    pub fn witness(mut self, w: impl Witness + 'n) -> Self {
        self.witnesses.push(Box::new(w));
        self
    }

    /// These observers and `o`, which sees what the defender sees.
    pub fn watch(mut self, o: impl StepObserver + 'n) -> Self {
        self.observers.push(Box::new(o));
        self
    }

    /// These observers and the caller's `extra` ones, after them.
    pub fn with(mut self, extra: Extra) -> Self {
        self.witnesses.extend(
            extra
                .witnesses
                .into_iter()
                .map(|w| w as Box<dyn Witness + 'n>),
        );
        self.observers.extend(
            extra
                .observers
                .into_iter()
                .map(|o| o as Box<dyn StepObserver + 'n>),
        );
        self
    }

    /// The run begins: every observer is handed the network.
    pub fn begin(&mut self) -> std::io::Result<()> {
        let net = self.network;
        for w in &mut self.witnesses {
            w.begin(net)?;
        }
        for o in &mut self.observers {
            o.begin(net)?;
        }
        self.defender.begin(net)
    }

    /// Pushes the states `xs` of step `k` (every step, in order, from 0): the
    /// witnesses record them, then — unless a state left f64, which ends the
    /// run there, recorded, with the agents named — the observers and the
    /// defender observe them, and what they noticed is handed to all.
    pub fn step(&mut self, k: u64, xs: &[State]) -> Result<Next, ObserveError> {
        let step = Step::new(self.network, k, xs);
        let mut noticed = std::mem::take(&mut self.noticed);
        noticed.clear();
        for w in &mut self.witnesses {
            w.step(&step, &mut noticed)?;
        }
        // The last step is the last one recorded: a step the recorder could
        // not write is not in the summary either.
        self.last = Some((k, step.disagreement, step.mean_norm));
        let overflowed = step.overflowed();
        if !overflowed.is_empty() {
            return Err(ObserveError::Overflow {
                step: k,
                agents: abbreviate(&overflowed),
            });
        }
        self.defender.step(&step, &mut noticed)?;
        for o in &mut self.observers {
            o.step(&step, &mut noticed)?;
        }
        self.events(&noticed)?;
        self.noticed = noticed;
        Ok(if self.defender.needs_analysis() {
            Next::Analyse
        } else {
            Next::Tick
        })
    }

    /// Runs the defender's analysis the last step asked for, and hands its
    /// events to every observer.
    pub fn analyse(&mut self) -> std::io::Result<()> {
        let events = self.defender.analyse(self.network);
        self.events(&events)
    }

    /// The control the next step is computed under: the defender's decision
    /// (a decision taken on the states of step k applies from x(k + 1) on).
    pub fn control(&self) -> Control {
        self.defender.control()
    }

    /// Hands an attack order the agents received to the witnesses.
    pub fn attack(&mut self, order: AppliedAttack) -> std::io::Result<()> {
        for w in &mut self.witnesses {
            w.attack(&order)?;
        }
        self.applied.push(order);
        Ok(())
    }

    fn events(&mut self, events: &[Event]) -> std::io::Result<()> {
        for e in events {
            tracing::info!(step = e.step(), event = ?e, "defender");
            for w in &mut self.witnesses {
                w.event(e)?;
            }
            for o in &mut self.observers {
                o.event(e)?;
            }
        }
        Ok(())
    }

    /// The run ended: the defender measures its rates and concludes, the
    /// summary is made (the plan's facts, what was observed, how it ended), and
    /// every observer is handed it (the recorder writes `summary.json`).
    /// Returns the summary, and whether every observer took it.
    pub fn finish(
        mut self,
        plan: &Plan,
        run_dir: &str,
        ending: Ending,
    ) -> (Summary, std::io::Result<()>) {
        self.defender.measure_rates(self.network);
        let mut s = planned_summary(plan, ending.mode, run_dir);
        let def = &self.defender;
        let verdict = def.conclude(self.network);
        let (steps, d, m) = self.last.unwrap_or((0, f64::NAN, f64::NAN));
        s.steps_completed = steps;
        s.final_disagreement = d;
        s.converged = match &verdict {
            Some(v) => matches!(v, Verdict::Consensus { .. }),
            None => d <= CONVERGED_REL * m.max(1.0),
        };
        s.wall_time_s = ending.wall.as_secs_f64();
        s.steps_per_s = if ending.loop_time.is_zero() {
            0.0
        } else {
            steps as f64 / ending.loop_time.as_secs_f64()
        };
        s.join_time_s = ending.join_time.map(|t| t.as_secs_f64());
        s.applied_attacks = std::mem::take(&mut self.applied);
        s.detection_step = def.detection_step();
        s.identified = node_steps(def.identified());
        s.rejoined = node_steps(def.rejoined());
        s.countermeasure_steps = def.countermeasure_steps.clone();
        s.countermeasures = def.decisions.clone();
        s.rates = def.rates.clone();
        // One verdict for everything that says how the run ended.
        // Not known while the verdict is not (the run ended first).
        s.recovered = (!def.countermeasure_steps.is_empty()
            && !matches!(verdict, Some(Verdict::Undetermined { .. })))
        .then_some(matches!(verdict, Some(Verdict::Consensus { .. })));
        s.verdict = verdict;
        s.outcome = ending.outcome;
        s.error = ending.error;
        let told = self.end(&s);
        (s, told)
    }

    fn end(&mut self, s: &Summary) -> std::io::Result<()> {
        for w in &mut self.witnesses {
            w.end(s)?;
        }
        for o in &mut self.observers {
            o.end(s)?;
        }
        Ok(())
    }
}

fn node_steps(v: &[(usize, u64)]) -> Vec<NodeStep> {
    v.iter()
        .map(|&(node, step)| NodeStep { node, step })
        .collect()
}

/// The summary of a run of `plan` that observed nothing yet: the plan's facts
/// (the one place a [`Summary`] is made).
pub fn planned_summary(plan: &Plan, mode: RunMode, run_dir: &str) -> Summary {
    Summary {
        format: rundir::summary::FORMAT_VERSION,
        name: plan.name.clone(),
        mode,
        n_agents: plan.n(),
        dim: plan.dim(),
        steps_requested: plan.steps,
        steps_completed: 0,
        final_disagreement: f64::NAN,
        converged: false,
        wall_time_s: 0.0,
        steps_per_s: 0.0,
        join_time_s: None,
        k: plan.k(),
        attacks: plan.attacks.clone(),
        applied_attacks: Vec::new(),
        detection_step: None,
        identified: Vec::new(),
        rejoined: Vec::new(),
        policy: plan.policy,
        countermeasure_steps: Vec::new(),
        countermeasures: Vec::new(),
        rates: Vec::new(),
        recovered: None,
        verdict: None,
        outcome: Outcome::Failed,
        error: None,
        run_dir: run_dir.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::Recorder;
    use crate::reference::simulate_into;
    use rundir::scenario::{NETWORK_SCENARIO, parse};
    use std::path::Path;
    use std::sync::atomic::AtomicUsize;
    use std::sync::{Arc, Mutex};

    /// A blind observer that counts: the whole of what adding one takes.
    struct Count(Arc<Mutex<(u64, usize, Vec<f64>)>>);
    impl StepObserver for Count {
        fn step(&mut self, step: &Step<'_>, _: &mut Vec<Event>) -> std::io::Result<()> {
            let mut c = self.0.lock().expect("count");
            c.0 += 1;
            c.2.push(step.disagreement);
            Ok(())
        }
        fn event(&mut self, _: &Event) -> std::io::Result<()> {
            self.0.lock().expect("count").1 += 1;
            Ok(())
        }
    }

    #[test]
    fn an_added_observer_sees_every_step_and_event_the_recorder_writes() {
        let dir = std::env::temp_dir().join(format!("gs-observe-{}", std::process::id()));
        let text = NETWORK_SCENARIO.replace("steps = 300", "steps = 90")
            + "\n[defence]\npolicy = \"ground-more\"\n[[attack]]\nnode = 3\nat = 30\nmode = \"freeze\"\n";
        let ls = parse(Path::new("t.toml"), text).expect("scenario");
        let plan = Plan::build(&ls, &crate::host::LIMITS).expect("plan");
        let rec = Recorder::create(&dir, &plan, &ls.text).expect("recorder");
        let count = Arc::new(Mutex::new((0, 0, Vec::new())));
        let mut obs = Observers::new(&plan.network, Defender::for_plan(&plan))
            .witness(rec)
            .watch(Count(count.clone()));
        simulate_into(&plan, &mut obs, &AtomicUsize::new(0)).expect("run");
        let ending = Ending {
            mode: RunMode::Reference,
            wall: Duration::ZERO,
            loop_time: Duration::ZERO,
            join_time: None,
            outcome: Outcome::Completed,
            error: None,
        };
        let (summary, written) = obs.finish(&plan, &dir.display().to_string(), ending);
        written.expect("summary written");
        let events = rundir::files::read_events(&dir).expect("events");
        let d = rundir::files::read_disagreement(&dir).expect("D");
        let _ = std::fs::remove_dir_all(&dir);
        let c = count.lock().expect("count");
        assert_eq!(c.0, 91, "x(0) and 90 steps");
        assert!(!events.is_empty(), "the freeze raises an alarm");
        assert_eq!(c.1, events.len());
        assert_eq!(c.2, d, "one D(k), as recorded");
        assert_eq!(summary.steps_completed, 90);
        assert_eq!(summary.applied_attacks.len(), 1);
        assert!(summary.detection_step.is_some());
    }
}
