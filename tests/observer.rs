//! The observer seam across processes: one observer, added to a real swarm and
//! to the in-process reference by one line each, sees the same run — every
//! step's D(k) to the bit, every event, every order, the same end.

use grounding_swarm::workspace_bin;
use rundir::scenario::{NETWORK_SCENARIO, parse};
use rundir::summary::{AppliedAttack, Event, Outcome, Summary};
use runtime::observe::{Step, StepObserver, Witness};
use runtime::observers::Extra;
use runtime::plan::{Network, Plan};
use runtime::swarm::RunOptions;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicUsize;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// What the test observer saw.
#[derive(Debug, Default, PartialEq)]
struct Seen {
    begun: usize,
    /// (k, D(k) bits) of every step, in order.
    steps: Vec<(u64, u64)>,
    events: Vec<Event>,
    orders: usize,
    ended: Option<Outcome>,
}

/// The test observer: a tally behind a shared handle, read after the run.
struct Tally(Arc<Mutex<Seen>>);

impl StepObserver for Tally {
    fn begin(&mut self, _network: &Network) -> std::io::Result<()> {
        self.0.lock().expect("tally").begun += 1;
        Ok(())
    }
    fn step(&mut self, step: &Step<'_>, _noticed: &mut Vec<Event>) -> std::io::Result<()> {
        let bits = step.disagreement.to_bits();
        self.0.lock().expect("tally").steps.push((step.k, bits));
        Ok(())
    }
    fn event(&mut self, event: &Event) -> std::io::Result<()> {
        self.0.lock().expect("tally").events.push(event.clone());
        Ok(())
    }
    fn end(&mut self, summary: &Summary) -> std::io::Result<()> {
        self.0.lock().expect("tally").ended = Some(summary.outcome);
        Ok(())
    }
}

impl Witness for Tally {
    fn attack(&mut self, _order: &AppliedAttack) -> std::io::Result<()> {
        self.0.lock().expect("tally").orders += 1;
        Ok(())
    }
}

/// Removes the scratch directory, even when the test fails.
struct Scratch(PathBuf);
impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// `extra` with one tally, and the handle to read it.
fn tallied() -> (Extra, Arc<Mutex<Seen>>) {
    let seen = Arc::new(Mutex::new(Seen::default()));
    let mut extra = Extra::default();
    extra.witnesses.push(Box::new(Tally(seen.clone())));
    (extra, seen)
}

#[test]
fn one_observer_sees_the_same_run_in_the_swarm_and_in_the_reference() {
    let name = format!("t{}-observer", std::process::id());
    let guard = Scratch(std::env::temp_dir().join(format!("gs-test-{name}")));
    // The section 6.2 network, node 0 frozen at step 40, ground-more on the
    // alarm: steps, an order, the alarm, identification and a decision.
    let text = NETWORK_SCENARIO
        .replace("steps = 300", "steps = 120")
        .replacen("name = \"", &format!("name = \"{name}"), 1)
        + "\n[defence]\npolicy = \"ground-more\"\n[[attack]]\nnode = 0\nat = 40\nmode = \"freeze\"\n";
    let ls = parse(Path::new("observer.toml"), text).expect("scenario");
    let plan = Plan::build(&ls, &runtime::host::LIMITS).expect("plan");
    let signal = AtomicUsize::new(0);

    let (extra, reference) = tallied();
    runtime::commands::simulate(&ls, &plan, &guard.0.join("ref"), extra, &signal)
        .expect("reference");

    let (extra, swarm) = tallied();
    let opts = RunOptions {
        join: false,
        rate_hz: None,
        spin_us: None,
        pin: true,
        agent_bin: workspace_bin("agent"),
        attacker_bin: workspace_bin("attacker"),
        join_timeout: Duration::from_secs(20),
        step_timeout: Duration::from_secs(10),
        hold: Duration::ZERO,
        keep_latencies: false,
        hosts: None,
    };
    runtime::commands::run(&ls, &plan, &guard.0.join("swarm"), opts, extra, &signal)
        .map_err(|b| b.1)
        .expect("swarm");

    let (r, s) = (
        reference.lock().expect("tally"),
        swarm.lock().expect("tally"),
    );
    assert_eq!(r.begun, 1);
    assert_eq!(r.steps.len(), 121, "x(0) and 120 steps");
    assert!(r.steps.iter().enumerate().all(|(i, &(k, _))| k == i as u64));
    assert_eq!(r.orders, 1);
    assert!(
        r.events
            .iter()
            .any(|e| matches!(e, Event::Countermeasure { .. })),
        "{:?}",
        r.events
    );
    assert_eq!(r.ended, Some(Outcome::Completed));
    assert_eq!(*r, *s, "the swarm's observer saw another run");
}
