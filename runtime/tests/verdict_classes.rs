//! The verdicts at their edges, on seeded classes of cases generated here: a
//! second unconsensusable regime after a refused countermeasure (it raises its
//! own alarm and gets its own decision), leaders standing still at a state A does
//! not fix while the common state is large (held, not consensus, whatever D was
//! when the regime began), one to three hijackers settled at their set points
//! (held, not undetermined; identified once, never rejoining), divergence whose
//! D oscillates (growing, decided from the envelope, not from two samples), thin
//! margins (a redesign found by the ζ search, no node grounded instead), and a
//! constant disturbance along a common state growing to 10¹⁵ (one disturbance
//! all the way).

use rundir::scenario::parse;
use rundir::summary::{Event, Outcome, RunMode, Summary, Verdict};
use runtime::defence::Defender;
use runtime::defence::policy::loop_radius;
use runtime::observers::{Ending, Observers};
use runtime::plan::Plan;
use runtime::reference::simulate_into;
use std::path::Path;
use std::sync::atomic::AtomicUsize;
use std::time::Duration;
use topology::{GroundSet, Method, spectrum};

mod common;
use common::Rng;

fn build(text: &str) -> Option<Plan> {
    Plan::build(
        &parse(Path::new("t.toml"), text.to_string()).ok()?,
        &runtime::host::LIMITS,
    )
    .ok()
}

/// The plan run in-process through the observers, as `coordinator simulate`
/// runs it (no run directory): its summary and events.
fn summary(plan: &Plan) -> (Summary, Vec<Event>) {
    struct Events(std::sync::Arc<std::sync::Mutex<Vec<Event>>>);
    impl runtime::observe::StepObserver for Events {
        fn step(
            &mut self,
            _: &runtime::observe::Step<'_>,
            _: &mut Vec<Event>,
        ) -> std::io::Result<()> {
            Ok(())
        }
        fn event(&mut self, e: &Event) -> std::io::Result<()> {
            self.0.lock().expect("events").push(e.clone());
            Ok(())
        }
    }
    let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let mut obs =
        Observers::new(&plan.network, Defender::for_plan(plan)).watch(Events(seen.clone()));
    simulate_into(plan, &mut obs, &AtomicUsize::new(0)).expect("run");
    let ending = Ending {
        mode: RunMode::Reference,
        wall: Duration::ZERO,
        loop_time: Duration::ZERO,
        join_time: None,
        outcome: Outcome::Completed,
        error: None,
    };
    let (s, told) = obs.finish(plan, "", ending);
    told.expect("observers told");
    let events = seen.lock().expect("events").clone();
    (s, events)
}

fn delta_bar(plan: &Plan, nodes: &[usize]) -> f64 {
    let set = GroundSet::new(plan.n(), nodes).expect("set");
    spectrum::grounded_spectrum(&plan.graph, &set, Method::Auto, true)
        .expect("spectrum")
        .delta()
}

/// A stable stand-in for the dynamics, to read the graph's grounded spectra
/// before the case's A is chosen.
const PROBE: &str = "[dynamics]\na = [[0.5, 1.0], [0.0, 0.5]]\nb = [0.0, 1.0]\nk = [0.0, 0.1]\n[initial]\nseed = 1\nscale = 1.0\n";

fn graph_text(rng: &mut Rng, steps: u64) -> (usize, String) {
    let d = [3, 4, 5][rng.pick(3)];
    let mut n = 10 + rng.pick(30);
    if n * d % 2 == 1 {
        n += 1;
    }
    let seed = rng.next() % 100_000;
    (
        n,
        format!("name = \"verdict\"\nsteps = {steps}\n[graph]\nn = {n}\nd = {d}\nseed = {seed}\n"),
    )
}

#[test]
fn a_second_unconsensusable_regime_gets_its_own_alarm_and_decision() {
    let mut rng = Rng(20261222);
    let (mut cases, mut attempts) = (0, 0);
    while cases < 6 {
        attempts += 1;
        assert!(attempts < 4000, "too few cases of the class ({cases})");
        let (n, head) = graph_text(&mut rng, 400);
        let (a, b) = (rng.pick(n), rng.pick(n));
        if a == b {
            continue;
        }
        // Probe the graph with a stable stand-in, then choose A's instability
        // M(A) between δ̄({a}) and δ̄({a, b}): a redesign is refused for a
        // alone and exists once b is grounded too.
        let probe = head.clone() + PROBE;
        let Some(p) = build(&probe) else { continue };
        let (one, two) = (delta_bar(&p, &[a]), delta_bar(&p, &[a, b]));
        if two < one * 1.02 {
            continue;
        }
        let m = one + rng.range(0.2, 0.8) * (two - one);
        let (first, second) = (30 + rng.pick(20) as u64, 120 + rng.pick(40) as u64);
        let text = head
            + &format!(
                "[dynamics]\na = [[{m}, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\n\
                 [initial]\nseed = {}\nscale = 2.0\n[defence]\npolicy = \"redesign\"\n\
                 [[attack]]\nnode = {a}\nat = {first}\nmode = \"freeze\"\n\
                 [[attack]]\nnode = {b}\nat = {second}\nmode = \"freeze\"\n",
                rng.next() % 1000
            );
        let Some(plan) = build(&text) else { continue };
        // The class: the second freeze leaves the gain in force unstable (ρ̄ ≥ 1).
        let k = plan.law.k[..2].to_vec();
        let mut both = vec![a, b];
        both.sort_unstable();
        if loop_radius(&plan, &k, &[a]).is_none_or(|r| r < 1.0)
            || loop_radius(&plan, &k, &both).is_none_or(|r| r < 1.0)
        {
            continue;
        }
        cases += 1;
        let (s, events) = summary(&plan);
        let what = format!(
            "case {cases}: M(A) = {m}, δ̄ {one} → {two}, freeze {a} at {first}, {b} at {second}"
        );
        let alarms: Vec<u64> = events
            .iter()
            .filter_map(|e| match e {
                Event::ConsensusLoss { step, .. } => Some(*step),
                _ => None,
            })
            .collect();
        assert_eq!(alarms, vec![first + 1, second + 1], "{what}: {events:?}");
        // The first decision refused with both numbers, the second applied for
        // both leaders.
        match &s.countermeasures[..] {
            [
                Event::CountermeasureRefused { step: r, .. },
                Event::Countermeasure {
                    step: c,
                    nodes,
                    delta,
                    unstable_product,
                    predicted_radius,
                    ..
                },
            ] => {
                assert_eq!((*r, *c), (first + 1, second + 1), "{what}");
                assert_eq!(nodes, &both, "{what}");
                assert!(
                    delta > unstable_product && *predicted_radius < 1.0,
                    "{what}: {s:?}"
                );
            }
            other => panic!("{what}: {other:?}"),
        }
        assert!(
            matches!(
                s.verdict,
                Some(Verdict::Consensus { .. }) | Some(Verdict::Undetermined { .. })
            ),
            "{what}: the redesign holds: {:?}",
            s.verdict
        );
    }
}

/// A scenario of N agents on a double integrator: every agent spread widely
/// about a large common position, except two that start nearly together with a
/// small velocity — frozen there at step 0, a state A does not fix.
fn held_case(rng: &mut Rng, scale: f64) -> Option<(String, Plan, [usize; 2])> {
    let (n, head) = graph_text(rng, 4000);
    let (a, b) = (rng.pick(n), rng.pick(n));
    if a == b {
        return None;
    }
    let v = rng.range(0.01, 0.1);
    let states: Vec<String> = (0..n)
        .map(|i| {
            if i == a || i == b {
                let p = scale + if i == a { 0.0 } else { 0.5 };
                format!("[{p}, {v}]")
            } else {
                format!(
                    "[{}, {}]",
                    scale + rng.range(-1e5, 1e5),
                    rng.range(-5.0, 5.0)
                )
            }
        })
        .collect();
    let text = head
        + &format!(
            "[dynamics]\na = [[1.0, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\n\
             [initial]\nstates = [{}]\n\
             [[attack]]\nnodes = [{}, {}]\nat = 0\nmode = \"freeze\"\n",
            states.join(", "),
            a.min(b),
            a.max(b)
        );
    let plan = build(&text)?;
    let k = plan.law.k[..2].to_vec();
    let leaders = [a.min(b), a.max(b)];
    (loop_radius(&plan, &k, &leaders)? < 0.99).then_some((text, plan, leaders))
}

#[test]
fn leaders_standing_still_apart_hold_the_network_at_any_scale() {
    let mut rng = Rng(7_2026_1222);
    let (mut cases, mut attempts) = (0, 0);
    while cases < 6 {
        attempts += 1;
        assert!(attempts < 400, "too few cases of the class ({cases})");
        // Common positions from 10³ to 10⁹: D starts near 10⁵·√N and ends near
        // the frozen velocity's pull, a millionfold below: a fall the old test
        // took for consensus.
        let scale = 10f64.powi(3 + 2 * (cases % 4));
        let Some((_, plan, leaders)) = held_case(&mut rng, scale) else {
            continue;
        };
        cases += 1;
        let (s, _) = summary(&plan);
        let what = format!("case {cases}: scale {scale:e}, leaders {leaders:?}");
        let Some(Verdict::Held { disagreement, .. }) = s.verdict else {
            panic!("{what}: {:?} (D = {})", s.verdict, s.final_disagreement);
        };
        // Independently of the model's limit: D settled — run three times as
        // long and it is where it was — and it is not round-off.
        let longer = {
            let mut p = plan.clone();
            p.network.steps *= 3;
            summary(&p).0
        };
        let rel = (longer.final_disagreement - disagreement).abs() / disagreement;
        assert!(
            rel < 1e-3,
            "{what}: {disagreement} then {}",
            longer.final_disagreement
        );
        assert!(
            disagreement > 1e3 * rundir::rates::ROUND_OFF * scale,
            "{what}: D = {disagreement} is round-off at this scale"
        );
        assert!(
            matches!(longer.verdict, Some(Verdict::Held { .. })),
            "{what}: {:?}",
            longer.verdict
        );
    }
}

#[test]
fn hijackers_at_their_set_points_hold_the_network_and_do_not_flap() {
    let mut rng = Rng(31_2026_1222);
    let (mut cases, mut attempts) = (0, 0);
    while cases < 6 {
        attempts += 1;
        assert!(attempts < 1000, "too few cases of the class ({cases})");
        let (n, head) = graph_text(&mut rng, 3000);
        // One to three hijackers, each with its own set point.
        let count = 1 + cases % 3;
        let mut hs: Vec<usize> = Vec::new();
        while hs.len() < count {
            let h = rng.pick(n);
            if !hs.contains(&h) {
                hs.push(h);
            }
        }
        hs.sort_unstable();
        // A = [[0.9, 1], [0, 1.01]] with u = −K1 x + c1, K1 = [0.1, 0.8]: A − BK1
        // is Schur (eigenvalues 0.69, 0.42) and its set point c0 = (p, p/10),
        // p = c1/0.179, keeps an input −p/1000 ≠ 0: (A − I)c0 ≠ 0, A does not
        // fix it. A hijacker settles there (to round-off: it may dither in the
        // last bit), and its followers at a fixed point apart from it.
        let mut text = head
            + &format!(
                "[dynamics]\na = [[0.9, 1.0], [0.0, 1.01]]\nb = [0.0, 1.0]\n\
                 [initial]\nseed = {}\nscale = 3.0\n",
                rng.next() % 1000
            );
        let mut c1s = Vec::new();
        for &h in &hs {
            let c1 = rng.range(0.5, 2.0);
            c1s.push(c1);
            text += &format!(
                "[[attack]]\nnode = {h}\nat = {}\nmode = \"hijack\"\nk1 = [0.1, 0.8]\nc1 = {c1}\n",
                20 + rng.pick(30)
            );
        }
        let Some(plan) = build(&text) else { continue };
        let k = plan.law.k[..2].to_vec();
        if loop_radius(&plan, &k, &hs).is_none_or(|r| r > 0.99) {
            continue;
        }
        cases += 1;
        let (s, events) = summary(&plan);
        let what = format!("case {cases}: hijackers {hs:?}, c1 = {c1s:?}");
        assert!(
            matches!(s.verdict, Some(Verdict::Held { .. })),
            "{what}: {:?} (D = {})",
            s.verdict,
            s.final_disagreement
        );
        // Identified once each, never back: a hijacker's input is not the
        // law's, and where the two cannot be told apart it stays a leader.
        assert!(
            !events.iter().any(|e| matches!(e, Event::Rejoined { .. })),
            "{what}: a hijacker rejoined"
        );
        let identified: Vec<usize> = events
            .iter()
            .filter_map(|e| match e {
                Event::Identified { nodes, .. } => Some(nodes.clone()),
                _ => None,
            })
            .flatten()
            .collect();
        let mut once = identified.clone();
        once.sort_unstable();
        once.dedup();
        assert_eq!(once, hs, "{what}: {identified:?}");
        assert_eq!(
            identified.len(),
            hs.len(),
            "{what}: identified again: {identified:?}"
        );
    }
}

#[test]
fn an_oscillating_divergence_is_growing() {
    let mut rng = Rng(5_2026_1222);
    let (mut cases, mut attempts, mut two_samples_wrong) = (0, 0, 0);
    while cases < 12 {
        attempts += 1;
        assert!(attempts < 2000, "too few cases of the class ({cases})");
        let (n, head) = graph_text(&mut rng, 0);
        // A non-normal A (a Jordan-like block, as the paper's): the grounded
        // loop's slowest modes are complex with nearly parallel eigenvectors,
        // so D swings by more than its growth over tens of steps.
        let m = rng.range(1.0, 1.12);
        let a = [[m, 1.0], [0.0, 1.0]];
        let node = rng.pick(n);
        let text = format!(
            "{}[dynamics]\na = [[{}, {}], [{}, {}]]\nb = [0.0, 1.0]\n\
             [initial]\nseed = {}\nscale = 3.0\n\
             [[attack]]\nnode = {node}\nat = 30\nmode = \"freeze\"\n",
            head.replace("steps = 0", "steps = 3000"),
            a[0][0],
            a[0][1],
            a[1][0],
            a[1][1],
            rng.next() % 1000
        );
        let Some(plan) = build(&text) else { continue };
        let k = plan.law.k[..2].to_vec();
        // Diverging clearly within the run: ρ̄^3000 > 10².
        let Some(rho) = loop_radius(&plan, &k, &[node]) else {
            continue;
        };
        if rho < 1.002 {
            continue;
        }
        cases += 1;
        let (s, _) = summary(&plan);
        let Some(Verdict::Diverging { growing, .. }) = s.verdict else {
            panic!("case {cases}: ρ̄ = {rho}: {:?}", s.verdict);
        };
        assert!(
            growing,
            "case {cases}: ρ̄ = {rho}, D = {}",
            s.final_disagreement
        );
        // Would D(end) > D(end − 50) have said so? Count the cases it would not.
        let mut d = Vec::new();
        let mut steppers = plan.steppers();
        runtime::reference::run_steps(&plan, &mut steppers, |_, xs| {
            d.push(law::disagreement(xs, &plan.offsets, 2).0);
            Ok::<_, std::io::Error>(law::Control::INITIAL)
        })
        .expect("run");
        two_samples_wrong += usize::from(d[d.len() - 1] <= d[d.len() - 51]);
    }
    assert!(
        two_samples_wrong > 0,
        "no case where two samples miss the growth: the class does not oscillate"
    );
}

/// A freeze whose grounded set leaves δ̄ a thin margin above M(A) (10⁻⁵ to
/// 2.5·10⁻³): a gain exists, and the defender must find it — by searching ζ when
/// the midpoint certifies none — rather than refuse (redesign) or ground one
/// more node (ground-more).
#[test]
fn a_thin_margin_is_redesigned_not_refused_nor_grounded_further() {
    let mut rng = Rng(11_2026_1222);
    let (mut cases, mut attempts, mut midpoint_failed) = (0, 0, 0);
    while cases < 8 {
        attempts += 1;
        assert!(attempts < 2000, "too few cases of the class ({cases})");
        let (n, head) = graph_text(&mut rng, 200);
        let a = rng.pick(n);
        let probe = head.clone() + PROBE;
        let Some(p) = build(&probe) else { continue };
        let d1 = delta_bar(&p, &[a]);
        let margin = 10f64.powf(rng.range(-5.0, -2.6));
        let m = d1 - margin;
        if m <= 1.0 {
            continue;
        }
        let policy = ["redesign", "ground-more"][cases % 2];
        let text = head
            + &format!(
                "[dynamics]\na = [[{m}, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\n\
                 [initial]\nseed = {}\nscale = 2.0\n[defence]\npolicy = \"{policy}\"\n\
                 [[attack]]\nnode = {a}\nat = 30\nmode = \"freeze\"\n",
                rng.next() % 1000
            );
        let Some(plan) = build(&text) else { continue };
        let k = plan.law.k[..2].to_vec();
        if loop_radius(&plan, &k, &[a]).is_none_or(|r| r < 1.0) {
            continue;
        }
        cases += 1;
        // Does the midpoint of ζ's range certify a gain for {a}?
        let dynamics = runtime::defence::policy::dynamics(&plan).expect("(A, B)");
        let set = GroundSet::new(n, &[a]).expect("set");
        let spec =
            spectrum::grounded_spectrum(&plan.graph, &set, Method::Auto, true).expect("spectrum");
        let mid = topology::synthesis::zeta_range(&dynamics, spec.lo, spec.hi, "probe")
            .ok()
            .map(|r| r.default_zeta());
        let mid_ok = mid.is_some_and(|z| {
            topology::synthesis::grounded(&plan.graph, &set, &dynamics, Some(z), Method::Auto)
                .is_ok()
        });
        midpoint_failed += usize::from(!mid_ok);
        let (s, _) = summary(&plan);
        let what = format!("case {cases}: {policy}, margin {margin:e}, node {a}");
        match &s.countermeasures[..] {
            [
                Event::Countermeasure {
                    added,
                    delta,
                    unstable_product,
                    predicted_radius,
                    k_old,
                    k_new,
                    zeta,
                    ..
                },
            ] => {
                assert!(
                    added.is_empty(),
                    "{what}: a redesign sufficed, yet {added:?} grounded"
                );
                assert!(
                    delta > unstable_product && *predicted_radius < 1.0,
                    "{what}"
                );
                assert_ne!(k_old, k_new, "{what}: redesigned");
                // The ζ recorded is the one the gain was designed at: designing
                // again at it gives the same K (and, where the midpoint
                // certified none, it is another ζ).
                let z = zeta.unwrap_or_else(|| panic!("{what}: no ζ recorded"));
                let again = topology::synthesis::grounded(
                    &plan.graph,
                    &set,
                    &dynamics,
                    Some(z),
                    Method::Auto,
                )
                .unwrap_or_else(|e| panic!("{what}: the recorded ζ = {z}: {e}"));
                assert_eq!(&again.k, k_new, "{what}: ζ = {z} designs another K");
                assert!(mid_ok || mid != Some(z), "{what}: ζ = {z}, the midpoint");
            }
            other => panic!("{what}: {other:?}"),
        }
    }
    assert!(
        midpoint_failed > 0,
        "no case where the midpoint alone fails: the class tests nothing new"
    );
}

/// A constant input added to one agent of an unstable network at consensus,
/// followed while the common state grows to 10¹⁵: read as the same input all
/// the way (a disturbance: the network stays leaderless, no alarm), never taken
/// for a leader because the state outgrew a fixed multiple of ε.
#[test]
fn a_constant_disturbance_stays_one_along_a_growing_trajectory() {
    let mut rng = Rng(17_2026_1222);
    let (mut cases, mut attempts) = (0, 0);
    while cases < 8 {
        attempts += 1;
        assert!(attempts < 400, "too few cases of the class ({cases})");
        let e = rng.range(0.03, 0.08);
        // Steps for the common position to grow from about 5 to 10¹⁵.
        let steps = (2e14f64.ln() / (1.0 + e).ln()).ceil() as u64;
        let (n, head) = graph_text(&mut rng, steps);
        let node = rng.pick(n);
        let w = rng.range(1.0, 10.0) * if rng.pick(2) == 0 { -1.0 } else { 1.0 };
        let at = 40 + rng.pick(100) as u64;
        let text = head
            + &format!(
                "[dynamics]\na = [[{}, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\n\
                 [initial]\nseed = {}\nscale = 5.0\ncentre = [5.0, 0.0]\n\
                 [[attack]]\nnode = {node}\nat = {at}\nmode = \"disturb\"\ninput = {w}\nuntil = {steps}\n",
                1.0 + e,
                rng.next() % 1000
            );
        let Some(plan) = build(&text) else { continue };
        cases += 1;
        let (s, events) = summary(&plan);
        let what = format!(
            "case {cases}: A₀₀ = {}, {steps} steps, w = {w} on {node} from {at}",
            1.0 + e
        );
        let x_end = s.final_disagreement;
        assert!(
            !events
                .iter()
                .any(|e| matches!(e, Event::ConsensusLoss { .. })),
            "{what} (D = {x_end}): {:?}",
            events
                .iter()
                .filter(|e| !matches!(e, Event::Identified { .. }))
                .collect::<Vec<_>>()
        );
        assert_eq!(
            s.identified.iter().map(|i| i.node).collect::<Vec<_>>(),
            vec![node],
            "{what}"
        );
        // The nominal regime from step 0, then the disturbed one to the end.
        assert_eq!(
            s.rates.iter().map(|r| r.after).collect::<Vec<_>>(),
            [
                rundir::summary::RateAfter::Nominal,
                rundir::summary::RateAfter::Disturbed
            ],
            "{what}: {:?}",
            s.rates
        );
    }
}
