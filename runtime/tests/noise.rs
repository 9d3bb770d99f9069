//! The noisy network: the residual's covariance and lag-one correlation as
//! derived (against the sample moments of a long nominal run), the χ²
//! detector's false-alarm rate against its α, a frozen agent found under
//! noise, the defender never handed the seed, and a zero noise that changes
//! no bit.

use law::{MAX_DIM, State};
use rundir::scenario::parse;
use runtime::defence::residual::Residual;
use runtime::plan::Plan;
use runtime::reference::run_steps;
use std::path::Path;

/// A double integrator (its common mode only drifts, so a long run stays at
/// the scale of its noise) on 20 agents, 6-regular, with a stabilising K.
const DOUBLE_INTEGRATOR: &str = "name = \"noisy\"\nsteps = STEPS\n\
    [graph]\nn = 20\nd = 6\nseed = 1051\n\
    [dynamics]\na = [[1.0, 1.0], [0.0, 1.0]]\nb = [0.0, 1.0]\nk = [0.0157, 0.1826]\n\
    [initial]\nseed = 7\nscale = 1.0\n";

fn plan(text: &str) -> Plan {
    Plan::build(
        &parse(Path::new("t.toml"), text.to_string()).expect("scenario"),
        &runtime::host::LIMITS,
    )
    .expect("plan")
}

fn noisy(steps: u64, extra: &str) -> Plan {
    plan(&(DOUBLE_INTEGRATOR.replace("STEPS", &steps.to_string()) + extra))
}

/// Every published state of the plan's run (its own attacks applied).
fn published(plan: &Plan) -> Vec<Vec<State>> {
    let mut steppers = plan.steppers();
    let mut out = Vec::new();
    run_steps(plan, &mut steppers, |_, ys| {
        out.push(ys.to_vec());
        Ok::<_, std::io::Error>(law::Control::INITIAL)
    })
    .expect("run");
    out
}

/// r_i(k) = y_i(k+1) − A y_i(k) − B u_i(k), u from the published states, as
/// the defender computes it (with the network's honest steppers).
fn residuals(plan: &Plan, ys: &[Vec<State>]) -> Vec<Vec<[f64; 2]>> {
    let mut honest = plan.network.honest_steppers();
    (1..ys.len())
        .map(|k| {
            let prev = &ys[k - 1];
            honest
                .iter_mut()
                .enumerate()
                .map(|(i, st)| {
                    let e = st.step(k as u64 - 1, &prev[i], &law::Control::INITIAL, |n| {
                        &prev[n.id]
                    });
                    [ys[k][i][0] - e[0], ys[k][i][1] - e[1]]
                })
                .collect()
        })
        .collect()
}

#[test]
fn the_residual_has_the_derived_covariance_and_lag_one_correlation() {
    let (sw, sv) = (2e-3f64, 1e-3f64);
    let p = noisy(
        5000,
        &format!("[noise]\nprocess = {sw}\nmeasurement = {sv}\nseed = 11\n"),
    );
    let r = residuals(&p, &published(&p));
    // Sample moments over 100,000 agent-steps.
    let (mut c0, mut c1, mut mean, mut m) = ([[0.0f64; 2]; 2], [[0.0f64; 2]; 2], [0.0f64; 2], 0.0);
    for pair in r.windows(2) {
        for (&now, &before) in pair[1].iter().zip(&pair[0]) {
            for a in 0..2 {
                mean[a] += now[a];
                for b in 0..2 {
                    c0[a][b] += now[a] * now[b];
                    c1[a][b] += now[a] * before[b];
                }
            }
            m += 1.0;
        }
    }
    // Σ_r = Σ_w + Σ_v + A Σ_v Aᵀ; Cov(r(k), r(k−1)) = −A Σ_v; A = [[1, 1], [0, 1]].
    let (w2, v2) = (sw * sw, sv * sv);
    let want0 = [[w2 + v2 + 2.0 * v2, v2], [v2, w2 + 2.0 * v2]];
    let want1 = [[-v2, -v2], [0.0, -v2]];
    let det = Residual::new(
        &p.law,
        p.network.noise.as_ref().expect("noise"),
        &p.detector,
    )
    .expect("detector");
    for a in 0..2 {
        assert!(
            (mean[a] / m).abs() < 5.0 * (want0[a][a] / m).sqrt(),
            "mean {a}: {}",
            mean[a] / m
        );
        for b in 0..2 {
            assert!(
                (det.covariance()[a * 2 + b] - want0[a][b]).abs() < 1e-18,
                "the detector's Σ_r"
            );
            // A sample covariance's standard error is about √(Σ_aa Σ_bb / m):
            // 0.3 % here; the bounds are five of them.
            let se = (want0[a][a] * want0[b][b] / m).sqrt();
            let (got0, got1) = (c0[a][b] / m, c1[a][b] / m);
            assert!(
                (got0 - want0[a][b]).abs() < 5.0 * se,
                "Σ_r[{a}][{b}]: sample {got0:e}, derived {:e}",
                want0[a][b]
            );
            assert!(
                (got1 - want1[a][b]).abs() < 5.0 * se,
                "lag one [{a}][{b}]: sample {got1:e}, derived {:e}",
                want1[a][b]
            );
        }
    }
}

/// The alarms the plan's detector raises on its own nominal run, each agent
/// tested at every step as the defender tests it, and the agent-steps tested.
fn nominal_alarms(p: &Plan) -> (u32, u32) {
    let ys = published(p);
    let det = p.network.residual.as_ref().expect("detector");
    let mut honest = p.network.honest_steppers();
    let mut chains = vec![runtime::defence::residual::Chain::default(); p.n()];
    let (mut alarms, mut tests) = (0u32, 0u32);
    for k in 1..ys.len() {
        let prev = &ys[k - 1];
        for (i, st) in honest.iter_mut().enumerate() {
            let e = st.step(k as u64 - 1, &prev[i], &law::Control::INITIAL, |n| {
                &prev[n.id]
            });
            let u = st.law_input(&prev[i], |n| &prev[n.id]);
            let err = st.law().advance_error(&prev[i], u);
            alarms += u32::from(det.test(&mut chains[i], &ys[k][i], &e, &err));
            tests += 1;
        }
    }
    (alarms, tests)
}

#[test]
fn the_chi2_and_cusum_false_alarm_rates_are_their_alpha() {
    // α = 10⁻² over 100,000 agent-steps: 1,000 alarms expected, σ ≈ 31; the
    // bounds are ±20 %, over six σ.
    for kind in ["chi2", "cusum"] {
        let p = noisy(
            5000,
            &format!(
                "[noise]\nprocess = 1e-3\nmeasurement = 1e-3\nseed = 5\n\
                 [detector]\nkind = \"{kind}\"\nfalse_alarm_rate = 0.01\n"
            ),
        );
        let (alarms, tests) = nominal_alarms(&p);
        let rate = f64::from(alarms) / f64::from(tests);
        assert!(
            (0.008..=0.012).contains(&rate),
            "{kind}: {alarms} alarms in {tests} agent-steps: {rate} against α = 0.01"
        );
    }
    // chi2 is the same statistic as the detector's own z against its quantile.
    let p = noisy(
        300,
        "[noise]\nprocess = 1e-3\nmeasurement = 1e-3\nseed = 5\n[detector]\nfalse_alarm_rate = 0.2\n",
    );
    let det = p.network.residual.as_ref().expect("detector");
    let zero = [0.0; MAX_DIM];
    let mut y = zero;
    y[0] = 3e-3;
    let z = det.statistic(&y, &zero, &zero);
    let mut chain = runtime::defence::residual::Chain::default();
    assert_eq!(det.test(&mut chain, &y, &zero, &zero), z > det.threshold());
}

#[test]
fn cusum_finds_a_small_persistent_shift_sooner_than_chi2() {
    // A constant input of 2·10⁻³ added to agent 5's law along B shifts its
    // residual by about 1.2 of its σ there: at α = 10⁻⁶ one step's χ² rarely
    // clears the quantile, while CUSUM accumulates the shift step by step.
    // On each of five noise seeds, CUSUM names agent 5 first, and alone.
    let first = |kind: &str, seed: u64| {
        use runtime::defence::Defender;
        let p = noisy(
            1500,
            &format!(
                "[noise]\nprocess = 1e-3\nmeasurement = 1e-3\nseed = {seed}\n\
                 [detector]\nkind = \"{kind}\"\nfalse_alarm_rate = 1e-6\n\
                 [[attack]]\nnode = 5\nat = 300\nmode = \"disturb\"\ninput = 2e-3\nuntil = 1500\n"
            ),
        );
        let mut def = Defender::for_plan(&p);
        let mut steppers = p.steppers();
        run_steps(&p, &mut steppers, |k, ys| {
            let _ = def.observe_and_analyse(&p.network, k, ys);
            Ok::<_, std::io::Error>(def.control())
        })
        .expect("run");
        def.identified().to_vec()
    };
    for seed in 21..26 {
        let (chi2, cusum) = (first("chi2", seed), first("cusum", seed));
        eprintln!("seed {seed}: chi2 {chi2:?}, cusum {cusum:?}");
        let [(5, at)] = cusum[..] else {
            panic!("seed {seed}: cusum named {cusum:?}");
        };
        assert!(at > 300, "seed {seed}: cusum before the attack");
        assert!(
            chi2.first().is_none_or(|&(_, k)| k > at),
            "seed {seed}: chi2 {chi2:?}, cusum {cusum:?}"
        );
    }
}

#[test]
fn the_defender_is_never_told_the_seed() {
    let noise = |seed: u64| {
        noisy(
            200,
            &format!("[noise]\nprocess = 1e-3\nmeasurement = 1e-3\nseed = {seed}\n"),
        )
    };
    let (a, b) = (noise(1), noise(2));
    // What the defender is handed is the same for both seeds…
    assert_eq!(format!("{:?}", a.network), format!("{:?}", b.network));
    // …while the runs differ.
    assert_ne!(published(&a)[100], published(&b)[100]);
}

#[test]
fn a_zero_noise_changes_no_bit() {
    let quiet = noisy(300, "");
    let zero = noisy(
        300,
        "[noise]\nprocess = 0.0\nmeasurement = [[0.0, 0.0], [0.0, 0.0]]\nseed = 3\n",
    );
    assert!(zero.agent_noise.is_none() && zero.network.noise.is_none());
    let bits = |p: &Plan| -> Vec<u64> {
        published(p)
            .iter()
            .flatten()
            .flat_map(|x| x[..MAX_DIM].iter().map(|v| v.to_bits()))
            .collect()
    };
    assert_eq!(bits(&quiet), bits(&zero));
    // The stepper's noisy branch with no factor in it (what a noise of one
    // kind only leaves of the other) computes the noise-free bits too, an
    // attack's mode included.
    let attacked = noisy(
        300,
        "[[attack]]\nnode = 3\nat = 100\nmode = \"hijack\"\nk1 = [0.02, 0.3]\nc1 = 0.5\n",
    );
    let empty = law::Noise {
        seed: 3,
        dim: 2,
        process: None,
        measurement: None,
    };
    let run = |steppers: &mut [law::AgentStepper]| -> Vec<u64> {
        let mut out = Vec::new();
        run_steps(&attacked, steppers, |_, ys| {
            out.extend(ys.iter().flat_map(|x| x.map(f64::to_bits)));
            Ok::<_, std::io::Error>(law::Control::INITIAL)
        })
        .expect("run");
        out
    };
    let plain = run(&mut attacked.steppers());
    let mut through: Vec<law::AgentStepper> = attacked
        .steppers()
        .into_iter()
        .map(|st| st.with_noise(Some(empty)))
        .collect();
    assert_eq!(plain, run(&mut through));
}

#[test]
fn a_frozen_agent_is_found_under_noise_and_no_honest_one_is() {
    use runtime::defence::Defender;
    let p = noisy(
        400,
        "[noise]\nprocess = 1e-3\nmeasurement = 1e-3\nseed = 9\n[detector]\nfalse_alarm_rate = 1e-6\n\
         [[attack]]\nnode = 4\nat = 150\nmode = \"freeze\"\nvalue = [3.0, 0.5]\n",
    );
    let mut def = Defender::for_plan(&p);
    let mut steppers = p.steppers();
    run_steps(&p, &mut steppers, |k, ys| {
        let _ = def.observe_and_analyse(&p.network, k, ys);
        Ok::<_, std::io::Error>(def.control())
    })
    .expect("run");
    assert_eq!(def.identified(), [(4, 151)]);
}

#[test]
fn bad_noise_and_detectors_are_refused_naming_the_key() {
    let refused = |extra: &str| -> String {
        let text = DOUBLE_INTEGRATOR.replace("STEPS", "10") + extra;
        match parse(Path::new("t.toml"), text) {
            Err(e) => e.to_string(),
            Ok(ls) => Plan::build(&ls, &runtime::host::LIMITS)
                .err()
                .map(|e| e.to_string())
                .unwrap_or_else(|| panic!("accepted: {extra}")),
        }
    };
    for (extra, key, why) in [
        (
            "[noise]\nprocess = 1e-170\n",
            "noise.process",
            "not a normal number",
        ),
        (
            "[noise]\nmeasurement = 1e160\n",
            "noise.measurement",
            "not a normal number",
        ),
        (
            "[noise]\nprocess = [[1e200, 0.0], [0.0, 1.0]]\n",
            "noise.process",
            "cannot hold",
        ),
        (
            "[noise]\nprocess = 1e-3\n[detector]\nfalse_alarm_rate = 1e-17\n",
            "detector.false_alarm_rate",
            "double precision",
        ),
        (
            "[noise]\nprocess = -1e-3\n",
            "noise.process",
            "standard deviation",
        ),
        (
            "[noise]\nmeasurement = nan\n",
            "noise.measurement",
            "standard deviation",
        ),
        (
            "[noise]\nprocess = [[1.0, 0.5], [0.4, 1.0]]\n",
            "noise.process",
            "not symmetric",
        ),
        (
            "[noise]\nprocess = [[1.0, 2.0], [2.0, 1.0]]\n",
            "noise.process",
            "positive semi-definite",
        ),
        ("[noise]\nprocess = [[1.0, 0.0]]\n", "noise.process", "rows"),
        (
            "[noise]\nprocess = 1e-3\n[detector]\nkind = \"exact\"\n",
            "detector.kind",
            "chi2",
        ),
        ("[detector]\nkind = \"chi2\"\n", "detector.kind", "has none"),
        (
            "[noise]\nprocess = 1e-3\n[detector]\nfalse_alarm_rate = 0.5\n",
            "detector.false_alarm_rate",
            "(0, 0.5)",
        ),
        (
            "[noise]\nprocess = 1e-3\n[detector]\nfalse_alarm_rate = 0.0\n",
            "detector.false_alarm_rate",
            "(0, 0.5)",
        ),
        (
            "[detector]\nkind = \"bayes\"\n",
            "detector.kind",
            "unknown variant",
        ),
        ("[noise]\nsigma = 1\n", "noise", "unknown field"),
        (
            "[noise]\nprocess = 1e-3\n[detector]\nkind = \"cusum\"\ncusum_bias = 1.5\n",
            "detector.cusum_bias",
            "must exceed m = 2",
        ),
        (
            "[noise]\nprocess = 1e-3\n[detector]\nkind = \"chi2\"\ncusum_bias = 4.0\n",
            "detector.cusum_bias",
            "applies to cusum",
        ),
        (
            "[noise]\nprocess = 1e-3\n[detector]\nkind = \"cusum\"\ncusum_bias = 40.0\nfalse_alarm_rate = 0.01\n",
            "detector.cusum_bias",
            "a smaller b",
        ),
        (
            "[detector]\nkind = \"cusum\"\n",
            "detector.kind",
            "has none",
        ),
    ] {
        let e = refused(extra);
        assert!(e.contains(key) && e.contains(why), "{extra}: {e}");
    }
}

#[test]
fn the_section_6_3_story_under_noise_grounds_node_7_once() {
    // Node 0 frozen at 0, a fixed point of A, where the defended network
    // settles: the law there is told from staying put by nothing but the
    // noise, so node 0 stays identified (no rejoin, no undo, no flapping).
    use runtime::defence::Defender;
    let text = rundir::scenario::DEFAULT_SCENARIO.to_string()
        + "\n[noise]\nprocess = 1e-3\nmeasurement = 1e-3\nseed = 1\n\
           [detector]\nfalse_alarm_rate = 1e-6\n";
    let p = plan(&text);
    let mut def = Defender::for_plan(&p);
    let mut steppers = p.steppers();
    run_steps(&p, &mut steppers, |k, ys| {
        let _ = def.observe_and_analyse(&p.network, k, ys);
        Ok::<_, std::io::Error>(def.control())
    })
    .expect("run");
    assert_eq!(def.identified(), [(0, 51)]);
    assert!(def.rejoined().is_empty(), "{:?}", def.rejoined());
    assert_eq!(def.detection_step(), Some(51));
    match &def.decisions[..] {
        [rundir::summary::Event::Countermeasure { added, .. }] => assert_eq!(added, &[7]),
        other => panic!("{other:?}"),
    }
}

#[test]
fn an_attack_on_an_agent_the_defender_grounds_is_found_under_noise() {
    // The noisy 6.3 story; node 7, grounded by the defender at step 51 (it
    // publishes the relay through its sensor), is then frozen elsewhere by an
    // attacker: its published state leaves relay + v, and it is identified.
    use runtime::defence::Defender;
    let text = rundir::scenario::DEFAULT_SCENARIO.to_string()
        + "\n[noise]\nprocess = 1e-3\nmeasurement = 1e-3\nseed = 1\n\
           [detector]\nfalse_alarm_rate = 1e-6\n\
           [[attack]]\nnode = 7\nat = 200\nmode = \"freeze\"\nvalue = [0.5, 0.0]\n";
    let p = plan(&text);
    let mut def = Defender::for_plan(&p);
    let mut steppers = p.steppers();
    run_steps(&p, &mut steppers, |k, ys| {
        let _ = def.observe_and_analyse(&p.network, k, ys);
        Ok::<_, std::io::Error>(def.control())
    })
    .expect("run");
    assert_eq!(def.identified(), [(0, 51), (7, 201)]);
}

/// The mean of D² over published states from step `skip` on, in a run of the
/// plan with its defender in the loop, and the defender at the end.
fn mean_d2(p: &Plan, skip: usize) -> (f64, runtime::defence::Defender) {
    let mut def = runtime::defence::Defender::for_plan(p);
    let mut steppers = p.steppers();
    let (mut sum, mut count) = (0.0f64, 0u32);
    run_steps(p, &mut steppers, |k, ys| {
        let _ = def.observe_and_analyse(&p.network, k, ys);
        if k as usize >= skip {
            let d = law::disagreement(ys, &p.offsets, p.dim()).0;
            sum += d * d;
            count += 1;
        }
        Ok::<_, std::io::Error>(def.control())
    })
    .expect("run");
    (sum / f64::from(count), def)
}

#[test]
fn the_stationary_disagreement_is_the_lyapunov_prediction() {
    use runtime::defence::floor::{Role, stationary_d2};
    // Leaderless: the double integrator's 19 disagreement modes. 20,000 steps;
    // D²'s correlation time is tens of steps, so the mean's standard error is
    // about 1.5 %: the bound, 5 %, is the aim.
    let p = noisy(
        20_000,
        "[noise]\nprocess = 1e-3\nmeasurement = 2e-3\nseed = 17\n\
         [detector]\nfalse_alarm_rate = 1e-9\n",
    );
    let want = stationary_d2(
        &p.network,
        p.network.noise.as_ref().expect("noise"),
        &p.k(),
        &vec![Role::Follower; p.n()],
    )
    .expect("floor");
    let (got, def) = mean_d2(&p, 1000);
    assert!(
        (got / want - 1.0).abs() < 0.05,
        "leaderless: mean D² {got:e}, predicted {want:e}"
    );
    match def.conclude(&p.network) {
        Some(rundir::summary::Verdict::Consensus { floor: Some(f), .. }) => {
            assert!(f.reached() && f.steps == 501, "{f:?}")
        }
        other => panic!("{other:?}"),
    }
    // The section 6.3 story: node 0 frozen at 0, node 7 grounded onto its
    // relay by the defender; the rest follow.
    let text = rundir::scenario::DEFAULT_SCENARIO.replace("steps = 1100", "steps = 20000")
        + "\n[noise]\nprocess = 1e-3\nmeasurement = 1e-3\nseed = 2\n\
           [detector]\nfalse_alarm_rate = 1e-9\n";
    let p = plan(&text);
    assert_eq!(p.steps, 20_000);
    let (got, def) = mean_d2(&p, 1000);
    assert_eq!(def.identified(), [(0, 51)]);
    let mut roles = vec![Role::Follower; p.n()];
    roles[0] = Role::Still;
    roles[7] = Role::Relay(0);
    let want = stationary_d2(
        &p.network,
        p.network.noise.as_ref().expect("noise"),
        &p.k(),
        &roles,
    )
    .expect("floor");
    assert!(
        (got / want - 1.0).abs() < 0.05,
        "6.3: mean D² {got:e}, predicted {want:e}"
    );
    match def.conclude(&p.network) {
        Some(rundir::summary::Verdict::Consensus { floor: Some(f), .. }) => {
            assert!(f.reached(), "{f:?}")
        }
        other => panic!("{other:?}"),
    }
}
