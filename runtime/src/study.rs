//! The residual detector studied on its own (`coordinator detect`): a noisy
//! scenario run many times on independent noise seeds through the in-process
//! reference, every agent's residual tested at every step exactly as the
//! defender tests it, but with no defender acting on the alarms — so that every
//! alarm of an agent not (yet) attacked is a false alarm counted, and an
//! attacked agent's first alarm after its attack is its detection delay. With
//! no attack, the mean of D² is measured against the noise floor too.

use crate::defence::floor::{Role, stationary_d2};
use crate::defence::residual::Chain;
use crate::plan::Plan;
use crate::reference::run_steps;
use law::{Control, MAX_DIM, State};
use rundir::study::{Detection, FloorPoint, Study};

/// Runs `plan` (noisy) `runs` times, noise seeds from its own on, and tests
/// every agent at every step with the plan's detector; D² is averaged from
/// step `settle` on when no agent is attacked. None when the plan has no noise.
pub fn detect(plan: &Plan, runs: u64, settle: u64) -> Option<Study> {
    let det = plan.network.residual.clone()?;
    let noise = plan.agent_noise?;
    let n = plan.n();
    // When each agent is first attacked (u64::MAX: never), and by what.
    let mut attacked_at = vec![u64::MAX; n];
    let mut mode = vec![String::new(); n];
    for a in &plan.attacks {
        if let Ok(r) = a.resolve(n, plan.graph.max_degree(), &plan.law) {
            for &v in &r.nodes {
                if a.at < attacked_at[v] {
                    attacked_at[v] = a.at;
                    mode[v] = a.mode.name().to_string();
                }
            }
        }
    }
    // Each attack's size: its mean shift of the attacked agent's residual at
    // its first attacked step. Without a defender the run is affine in the
    // noise, so the mean is the noise-free twin's shift.
    let mut quiet = plan.clone();
    quiet.agent_noise = None;
    let size: Vec<f64> = {
        let ys = published(&quiet);
        let mut law = quiet.network.honest_steppers();
        (0..n)
            .map(|i| {
                let at = attacked_at[i] as usize;
                let Some(prev) = ys.get(at).filter(|_| at + 1 < ys.len()) else {
                    return f64::NAN;
                };
                let lawful = law[i].step(at as u64, &prev[i], &Control::INITIAL, |nb| &prev[nb.id]);
                det.statistic(&ys[at + 1][i], &lawful, &[0.0; MAX_DIM])
                    .sqrt()
            })
            .collect()
    };
    let (mut clean, mut false_alarms) = (0u64, 0u64);
    let (mut d2, mut samples) = (0.0f64, 0u64);
    let mut detections = Vec::new();
    for r in 0..runs {
        let mut p = plan.clone();
        let seed = noise.seed.wrapping_add(r);
        p.agent_noise = Some(law::Noise { seed, ..noise });
        let ys = published(&p);
        let mut honest = p.network.honest_steppers();
        let mut chains = vec![Chain::default(); n];
        let mut first: Vec<Option<u64>> = vec![None; n];
        // The first step an agent not attacked by then alarmed, after the
        // first attack began.
        let first_attack = attacked_at.iter().copied().min().unwrap_or(u64::MAX);
        let mut honest_alarm = u64::MAX;
        for (k, now) in ys.iter().enumerate().skip(1) {
            let prev = &ys[k - 1];
            let k = k as u64;
            for (i, st) in honest.iter_mut().enumerate() {
                let e = st.step(k - 1, &prev[i], &Control::INITIAL, |nb| &prev[nb.id]);
                let u = st.law_input(&prev[i], |nb| &prev[nb.id]);
                let err = st.law().advance_error(&prev[i], u);
                let alarm = det.test(&mut chains[i], &now[i], &e, &err);
                // State k is the agent's own until its attack's first state,
                // at + 1.
                if k <= attacked_at[i] {
                    clean += 1;
                    false_alarms += u64::from(alarm);
                    if alarm && k > first_attack {
                        honest_alarm = honest_alarm.min(k);
                    }
                } else if alarm && first[i].is_none() {
                    first[i] = Some(k);
                }
            }
        }
        if first_attack == u64::MAX {
            for y in ys.iter().skip(settle as usize) {
                let d = law::disagreement(y, &p.offsets, p.dim()).0;
                d2 += d * d;
                samples += 1;
            }
        }
        for i in 0..n {
            if attacked_at[i] != u64::MAX {
                detections.push(Detection {
                    seed,
                    node: i,
                    mode: mode[i].clone(),
                    at: attacked_at[i],
                    size_sigmas: size[i],
                    alarm: first[i],
                    delay: first[i].map(|k| k - attacked_at[i]),
                    named_first: first[i].is_some_and(|k| k < honest_alarm),
                });
            }
        }
    }
    let floor = (samples > 0)
        .then(|| {
            let predicted = stationary_d2(
                &plan.network,
                plan.network.noise.as_ref()?,
                &plan.k(),
                &vec![Role::Follower; n],
            )?;
            Some(FloorPoint {
                predicted,
                measured: d2 / samples as f64,
                from: settle,
                samples,
            })
        })
        .flatten();
    let alpha = plan.detector.false_alarm_rate;
    let spread = 1.96 * (alpha / clean.max(1) as f64).sqrt();
    Some(Study {
        name: plan.name.clone(),
        detector: plan.detector.kind.name().to_string(),
        false_alarm_rate: alpha,
        runs,
        steps: plan.steps,
        clean_agent_steps: clean,
        false_alarms,
        measured_rate: false_alarms as f64 / clean.max(1) as f64,
        rate_interval: [(alpha - spread).max(0.0), alpha + spread],
        detections,
        floor,
    })
}

/// Every published state of a run of `plan` with no defender acting.
fn published(plan: &Plan) -> Vec<Vec<State>> {
    let mut steppers = plan.steppers();
    let mut out = Vec::with_capacity(plan.steps as usize + 1);
    // Stepping in process cannot fail for a built plan; a failure ends the run.
    let _ = run_steps(plan, &mut steppers, |_, ys| {
        out.push(ys.to_vec());
        Ok::<_, std::io::Error>(Control::INITIAL)
    });
    out
}
