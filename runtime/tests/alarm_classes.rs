//! The consensus-loss alarm across the classes of dynamics where a growth test
//! on D raised false alarms: stable, marginal, unstable and non-normal (Jordan
//! block) A, 2×2 and 3×3, and formations — on seeded random networks generated
//! here. Nominal runs must never raise it; attacked runs must raise it exactly
//! when the grounded loop's predicted radius is ≥ 1, at the step the attacked
//! agent is identified (its first deviating state) — one step later for a
//! hijack, whose first deviation reads as an added input — and D must then
//! grow; a disturbance (the law plus an input) never raises it. And every
//! measured rate, across the classes, modes and policies, is the predicted one.

use law::Control;
use law::disagreement;
use rundir::scenario::parse;
use rundir::summary::{Event, Rate};
use runtime::defence::Defender;
use runtime::defence::policy::loop_radius;
use runtime::plan::Plan;
use runtime::reference::run_steps;
use std::path::Path;

mod common;
use common::Rng;

/// The classes, each as (name, A rows, B) drawn from `rng`.
fn dynamics(class: usize, rng: &mut Rng) -> (&'static str, Vec<Vec<f64>>, Vec<f64>) {
    match class {
        0 => {
            // Stable: a damped rotation.
            let (r, t) = (rng.range(0.5, 0.98), rng.range(0.1, 1.2));
            (
                "stable",
                vec![
                    vec![r * t.cos(), -r * t.sin()],
                    vec![r * t.sin(), r * t.cos()],
                ],
                vec![0.0, 1.0],
            )
        }
        1 => (
            "double integrator",
            vec![vec![1.0, 1.0], vec![0.0, 1.0]],
            vec![0.0, 1.0],
        ),
        2 => {
            // Marginal: a rotation.
            let t = rng.range(0.05, 0.6);
            (
                "rotation",
                vec![vec![t.cos(), -t.sin()], vec![t.sin(), t.cos()]],
                vec![0.0, 1.0],
            )
        }
        3 => {
            let e = rng.range(0.005, 0.06);
            (
                "unstable 2×2",
                vec![vec![1.0 + e, 1.0], vec![0.0, 1.0]],
                vec![0.0, 1.0],
            )
        }
        4 => {
            let (r, t) = (rng.range(1.001, 1.03), rng.range(0.05, 0.4));
            (
                "unstable rotation",
                vec![
                    vec![r * t.cos(), -r * t.sin()],
                    vec![r * t.sin(), r * t.cos()],
                ],
                vec![0.0, 1.0],
            )
        }
        5 => (
            "triple integrator",
            vec![
                vec![1.0, 1.0, 0.0],
                vec![0.0, 1.0, 1.0],
                vec![0.0, 0.0, 1.0],
            ],
            vec![0.0, 0.0, 1.0],
        ),
        _ => {
            let e = rng.range(0.002, 0.02);
            (
                "unstable 3×3",
                vec![
                    vec![1.0 + e, 1.0, 0.0],
                    vec![0.0, 1.0, 1.0],
                    vec![0.0, 0.0, 1.0],
                ],
                vec![0.0, 0.0, 1.0],
            )
        }
    }
}

const CLASSES: usize = 7;

fn rows(m: &[Vec<f64>]) -> String {
    let r: Vec<String> = m.iter().map(|r| format!("{r:?}")).collect();
    format!("[{}]", r.join(", "))
}

/// A random scenario of class `class`; `formation`: with position offsets
/// (double integrator only: h_i = [5i, 0], an equilibrium of A).
fn scenario(rng: &mut Rng, class: usize, formation: bool, steps: u64) -> (String, String) {
    let (name, a, b) = dynamics(class, rng);
    let d = [3, 4, 6][rng.pick(3)];
    let mut n = 8 + rng.pick(53);
    if n * d % 2 == 1 {
        n += 1;
    }
    let seed = rng.next() % 100_000;
    let mut text = format!(
        "name = \"cls\"\nsteps = {steps}\n[graph]\nn = {n}\nd = {d}\nseed = {seed}\n\
         [dynamics]\na = {}\nb = {b:?}\n[initial]\nseed = {}\nscale = 5.0\n",
        rows(&a),
        seed + 1
    );
    if formation {
        let offsets: Vec<Vec<f64>> = (0..n).map(|i| vec![5.0 * i as f64, 0.0]).collect();
        text += &format!("[formation]\noffsets = {}\n", rows(&offsets));
    }
    (format!("{name}, N = {n}, d = {d}, seed {seed}"), text)
}

/// Runs a plan in-process with the defender answering every step, as the swarm
/// does; returns the events and D(k).
fn watch(plan: &Plan) -> (Vec<Event>, Vec<f64>) {
    let mut def = Defender::for_plan(plan);
    let mut events = Vec::new();
    let mut d = Vec::new();
    let mut steppers = plan.steppers();
    run_steps(plan, &mut steppers, |k, xs| {
        d.push(disagreement(xs, &plan.offsets, plan.dim()).0);
        events.extend(def.observe_and_analyse(plan, k, xs));
        Ok::<Control, std::io::Error>(def.control())
    })
    .expect("run");
    (events, d)
}

fn build(text: &str) -> Option<Plan> {
    // A K that topology cannot design for this class and graph is refused:
    // that case is not a run.
    Plan::build(
        &parse(Path::new("t.toml"), text.to_string()).ok()?,
        &runtime::host::LIMITS,
    )
    .ok()
}

#[test]
fn nominal_runs_never_raise_the_alarm_in_any_class() {
    let mut rng = Rng(20261217);
    let (mut runs, mut per_class) = (0, [0usize; CLASSES + 1]);
    let (mut attempts, mut transients) = (0, 0);
    while runs < 240 {
        attempts += 1;
        assert!(
            attempts < 2000,
            "too few buildable scenarios: {per_class:?}"
        );
        let class = attempts % (CLASSES + 1);
        let formation = class == CLASSES;
        let (what, text) = scenario(&mut rng, if formation { 1 } else { class }, formation, 200);
        let Some(plan) = build(&text) else { continue };
        let (events, d) = watch(&plan);
        assert!(
            events.is_empty(),
            "{what}{}: {events:?}",
            if formation { ", formation" } else { "" }
        );
        // Nominal indeed: the designed gain achieves consensus (its transient may
        // well outlast these steps: the unstable 3×3 class's often does).
        let nominal = loop_radius(&plan, &plan.law.k[..plan.dim()], &[]).expect("ρ");
        assert!(nominal < 1.0, "{what}: ρ = {nominal}");
        assert!(d.iter().all(|v| v.is_finite()), "{what}");
        // Would the growth test this alarm replaced (D(k) ≥ 1.02·D(k − 5) for 3
        // steps in a row, above round-off) have taken this transient for a loss?
        let grows = |k: usize| d[k] >= 1.02 * d[k - 5] && d[k - 5] > 1e-9;
        transients += usize::from((7..d.len()).any(|k| grows(k) && grows(k - 1) && grows(k - 2)));
        runs += 1;
        per_class[class] += 1;
    }
    // Every class is in it, formations included, and so are the transients that
    // fooled a growth test.
    assert!(per_class.iter().all(|&c| c >= 10), "{per_class:?}");
    assert!(
        transients >= 20,
        "{transients} of {runs} runs with a growing transient"
    );
    eprintln!(
        "{runs} nominal runs ({per_class:?} per class), {transients} with a transient a growth test alarms on"
    );
}

#[test]
fn attacked_runs_raise_it_exactly_when_consensus_is_lost_and_at_once() {
    let mut rng = Rng(7_031_337);
    let (mut runs, mut lost, mut kept, mut disturbed, mut would_have) = (0, 0, 0, 0, 0);
    let mut attempts = 0;
    while runs < 80 {
        attempts += 1;
        assert!(attempts < 1000, "too few buildable scenarios");
        // Classes where one grounding may or may not cost consensusability.
        let class = [1, 3, 4, 5, 6][attempts % 5];
        let (what, text) = scenario(&mut rng, class, false, 400);
        let Some(base) = build(&text) else { continue };
        let node = rng.pick(base.n());
        // The hijacker's own feedback: the plan's K (any gain would do).
        let k1 = base.law.k[..base.dim()]
            .iter()
            .map(|v| format!("{v:?}"))
            .collect::<Vec<_>>()
            .join(", ");
        let hijack = format!("mode = \"hijack\"\nk1 = [{k1}]\nc1 = 1.0");
        let modes = [
            "mode = \"freeze\"".to_string(),
            "mode = \"cut-input\"".to_string(),
            hijack,
            "mode = \"disturb\"\ninput = 0.5\nuntil = 300".to_string(),
        ];
        let which = runs % modes.len();
        let mode = &modes[which];
        let attacked = format!("{text}[[attack]]\nnode = {node}\nat = 30\n{mode}\n");
        let Some(plan) = build(&attacked) else {
            continue;
        };
        let predicted = loop_radius(&plan, &plan.law.k[..plan.dim()], &[node]).expect("ρ̄");
        let (events, d) = watch(&plan);
        let identified = events.iter().find_map(|e| match e {
            Event::Identified { step, nodes, .. } if nodes.contains(&node) => Some(*step),
            _ => None,
        });
        // The attack shapes x(31): its first deviating state.
        assert_eq!(identified, Some(31), "{what}, {mode} on {node}: {events:?}");
        let alarms: Vec<(u64, Option<f64>)> = events
            .iter()
            .filter_map(|e| match e {
                Event::ConsensusLoss { step, radius, .. } => Some((*step, *radius)),
                _ => None,
            })
            .collect();
        if which == 3 {
            // The disturbed agent still listens: the network stays leaderless.
            assert!(alarms.is_empty(), "{what}, {mode} on {node}: {alarms:?}");
            disturbed += 1;
            // Where grounding it would cost consensus: the old defender alarmed.
            would_have += usize::from(predicted >= 1.0);
        } else if predicted >= 1.0 {
            let at = if which == 2 { 32 } else { 31 };
            assert_eq!(
                alarms,
                vec![(at, Some(predicted))],
                "{what}, {mode} on {node}"
            );
            if predicted > 1.01 {
                // The unstable mode dominates by the end: D's envelope grows
                // (the mode may oscillate, so maxima over windows are compared).
                let peak =
                    |w: std::ops::RangeInclusive<usize>| d[w].iter().fold(0.0f64, |m, v| m.max(*v));
                let (early, late) = (peak(100..=200), peak(300..=400));
                assert!(
                    late > early,
                    "{what}: D's envelope not growing ({early} → {late})"
                );
            }
            lost += 1;
        } else {
            assert!(
                alarms.is_empty(),
                "{what}, {mode} on {node}, ρ̄ = {predicted}: {alarms:?}"
            );
            kept += 1;
        }
        runs += 1;
    }
    // Both verdicts occur, and disturbances of networks a grounding would cost.
    assert!(
        lost >= 10 && kept >= 10 && disturbed >= 15 && would_have >= 5,
        "{lost} lost, {kept} kept, {disturbed} disturbed ({would_have} where a grounding loses)"
    );
    eprintln!(
        "{runs} attacked runs: {lost} lost consensus (alarmed at once), {kept} kept it (no alarm), \
         {disturbed} disturbed (no alarm; {would_have} of them where a grounding would lose it)"
    );
}

/// `plan` run in-process as [`watch`] runs it; returns the events and the
/// measured rates.
fn rates(plan: &Plan) -> (Vec<Event>, Vec<Rate>) {
    let mut def = Defender::for_plan(plan);
    let mut events = Vec::new();
    let mut steppers = plan.steppers();
    run_steps(plan, &mut steppers, |k, xs| {
        events.extend(def.observe_and_analyse(plan, k, xs));
        Ok::<Control, std::io::Error>(def.control())
    })
    .expect("run");
    def.measure_rates(plan);
    (events, def.rates)
}

#[test]
fn every_measured_rate_is_the_predicted_one_in_every_class_mode_and_policy() {
    /// How close a measured rate must be to the predicted one.
    const WITHIN: f64 = 1e-3;
    let mut rng = Rng(12_172_026);
    let (mut runs, mut measured, mut unmeasured) = (0, 0, Vec::new());
    let (mut worst, mut absent, mut driven) = (0.0f64, 0, 0);
    let mut attempts = 0;
    while runs < 72 {
        attempts += 1;
        assert!(attempts < 1000, "too few buildable scenarios");
        let class = [0, 1, 2, 3, 4, 5, 6][attempts % 7];
        let (what, text) = scenario(&mut rng, class, false, 500);
        let Some(base) = build(&text) else { continue };
        let node = rng.pick(base.n());
        // A hijacker feeding back its neighbours' states with its own gain.
        let k1: Vec<String> = base.law.k[..base.dim()]
            .iter()
            .map(|v| format!("{:?}", 0.5 * v))
            .collect();
        let hijack = format!("mode = \"hijack\"\nk1 = [{}]\nc1 = 1.0", k1.join(", "));
        let mode = [
            "mode = \"freeze\"",
            "mode = \"cut-input\"",
            "mode = \"disturb\"\ninput = 0.5\nuntil = 250",
            &hijack,
        ][runs % 4];
        let policy = ["none", "ground-more", "redesign"][(runs / 4) % 3];
        // Attacked at 30, released at 250 (a disturbance ends then by itself):
        // grounded, countered, disturbed and rejoined regimes.
        let release = if runs % 4 == 2 {
            String::new()
        } else {
            format!("[[attack]]\nnode = {node}\nat = 250\nmode = \"release\"\n")
        };
        let attacked = format!(
            "{text}[defence]\npolicy = \"{policy}\"\n[[attack]]\nnode = {node}\nat = 30\n{mode}\n{release}"
        );
        let Some(plan) = build(&attacked) else {
            continue;
        };
        let (events, rates) = rates(&plan);
        for r in &rates {
            match r.measured {
                Some(m)
                    if !r
                        .series
                        .as_deref()
                        .is_some_and(|s| s.starts_with("graph modes")) =>
                {
                    // A leader driven from outside (a hijacker listening with
                    // its own gain): the grounded loop is not the model, the
                    // rate is a norm's, and the note says why.
                    let why = r.note.as_deref().unwrap_or_default();
                    assert!(why.contains("drive"), "{what}, {mode}: {r:?}");
                    assert!(m.is_finite(), "{r:?}");
                    driven += 1;
                }
                Some(m) => {
                    measured += 1;
                    // The theory's rate for the modes the run carried: the
                    // slowest unless the deviation had none of it.
                    let expected = r.excited.unwrap_or(r.predicted);
                    if r.excited.is_some() {
                        assert!(
                            r.note
                                .as_deref()
                                .is_some_and(|n| n.contains("carried no deviation")),
                            "{what}: {r:?}"
                        );
                        absent += 1;
                    }
                    worst = worst.max((m - expected).abs());
                    assert!(
                        (m - expected).abs() <= WITHIN,
                        "{what}, {mode}, {policy} on {node}: {r:?}\n{events:?}\n{attacked}"
                    );
                }
                None => {
                    let why = r.note.clone().unwrap_or_default();
                    assert!(
                        !why.is_empty(),
                        "{what}: unmeasured without a reason: {r:?}"
                    );
                    unmeasured.push(why);
                }
            }
        }
        runs += 1;
    }
    unmeasured.sort();
    eprintln!(
        "{runs} runs: {measured} rates measured (worst |measured − predicted| = {worst:.1e}; {absent} \
         where the slowest mode was absent), {driven} driven from outside (a norm's rate), {} not: \
         {unmeasured:#?}",
        unmeasured.len()
    );
    assert!(
        measured >= 60 && driven >= 5,
        "{measured} rates measured, {driven} driven"
    );
}
