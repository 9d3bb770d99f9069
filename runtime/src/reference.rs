//! The in-process reference simulator: the same plan, the same stepper
//! ([`law::AgentStepper`], one per agent, holding the scenario's attack orders),
//! one process. The multi-process run must equal it bit for bit.

use crate::error::RunError;
use crate::observers::{Next, Observers};
use crate::plan::Plan;
use law::{AgentStepper, Control, State};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Runs `steppers` (one per agent) over the plan's steps from x(0). `on_step`
/// gets the states of every step k as the agents publish them (under
/// measurement noise y = x + v, which is also what neighbours read) and returns
/// the control under which x(k + 1) is computed — as the swarm's coordinator
/// gets them and answers with a tick.
pub fn run_steps<E>(
    plan: &Plan,
    steppers: &mut [AgentStepper],
    mut on_step: impl FnMut(u64, &[State]) -> Result<Control, E>,
) -> Result<(), E> {
    assert_eq!(steppers.len(), plan.n(), "one stepper per agent");
    let mut x: Vec<State> = plan.x0.clone();
    let mut next = x.clone();
    // Without measurement noise the published states are the states: no copy.
    let measured = plan.agent_noise.is_some_and(|n| n.measurement.is_some());
    let mut y = x.clone();
    let publish = |steppers: &mut [AgentStepper], k: u64, x: &[State], y: &mut [State]| {
        for ((st, xi), yi) in steppers.iter_mut().zip(x).zip(y.iter_mut()) {
            *yi = st.published(k, xi);
        }
    };
    if measured {
        publish(steppers, 0, &x, &mut y);
    }
    let mut control = on_step(0, if measured { &y } else { &x })?;
    for k in 0..plan.steps {
        let seen = if measured { &y } else { &x };
        for (i, st) in steppers.iter_mut().enumerate() {
            next[i] = st.step(k, &x[i], &control, |n| &seen[n.id]);
        }
        std::mem::swap(&mut x, &mut next);
        if measured {
            publish(steppers, k + 1, &x, &mut y);
        }
        control = on_step(k + 1, if measured { &y } else { &x })?;
    }
    Ok(())
}

/// Runs the plan in-process with its scenario's attacks and no defence, handing
/// every step's states to `record`.
pub fn simulate(
    plan: &Plan,
    record: &mut dyn FnMut(u64, &[State]) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let mut steppers = plan.steppers();
    run_steps(plan, &mut steppers, |k, xs| {
        record(k, xs)?;
        Ok(Control::INITIAL)
    })
}

/// Runs the plan in-process through its observers, the defender acting exactly
/// as it does for the swarm: a control it decides on the states of step k takes
/// effect when x(k + 1) is computed. A signal (its number in `signal`, set by
/// the binary's handler) stops it after the step being observed.
pub fn simulate_into(
    plan: &Plan,
    obs: &mut Observers<'_>,
    signal: &AtomicUsize,
) -> Result<(), RunError> {
    obs.begin()?;
    // The scenario's attacks, as the swarm's relay records them when nothing
    // else attacks it: each applied at the step it names.
    for a in plan.scenario_orders() {
        obs.attack(a)?;
    }
    let mut steppers = plan.steppers();
    run_steps(plan, &mut steppers, |k, xs| {
        if obs.step(k, xs)? == Next::Analyse {
            obs.analyse()?;
        }
        match signal.load(Ordering::Relaxed) {
            0 => Ok(obs.control()),
            s => Err(RunError::Interrupted {
                signal: s as i32,
                step: k,
            }),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use law::disagreement;
    use law::{Grounding, Order};
    use rundir::scenario::{NETWORK_SCENARIO, parse};
    use std::path::Path;
    use topology::{Dynamics, GroundSet, Method, spectrum, synthesis};

    /// D(k) of the default scenario (section 6.2) with node 0 attacked at step 40.
    fn run(what: Grounding, steps: u64) -> (Plan, Vec<f64>) {
        let text = NETWORK_SCENARIO.replace("steps = 300", &format!("steps = {steps}"));
        let plan = Plan::build(
            &parse(Path::new("t.toml"), text).unwrap(),
            &crate::host::LIMITS,
        )
        .unwrap();
        let mut steppers = plan.network.honest_steppers();
        steppers[0].push(Order { at: 40, what });
        let mut d = Vec::new();
        run_steps(&plan, &mut steppers, |_, xs| {
            d.push(disagreement(xs, &plan.offsets, plan.dim()).0);
            Ok::<_, std::io::Error>(Control::INITIAL)
        })
        .unwrap();
        (plan, d)
    }

    /// ρ̄ = max_i ρ(A − λ̄_i BK) over L̄({0}): the predicted growth rate of D.
    fn predicted(plan: &Plan) -> f64 {
        let a = nalgebra::DMatrix::from_fn(2, 2, |i, j| plan.law.a[i * law::MAX_DIM + j]);
        let b = nalgebra::DMatrix::from_column_slice(2, 1, &plan.law.b[..2]);
        let d = Dynamics::new(a, b).unwrap();
        let k = d.gain(&plan.k()).unwrap();
        let s = spectrum::grounded_spectrum(
            &plan.graph,
            &GroundSet::new(plan.n(), &[0]).unwrap(),
            Method::Dense,
            true,
        )
        .unwrap();
        synthesis::loop_radius(&d, &k, &s, false).radius
    }

    /// Growth rate per step: the least-squares slope of ln D over [from, to]. D
    /// oscillates when the dominant closed-loop eigenvalues are complex, so a fit
    /// over many periods is needed, not a ratio of two points.
    fn rate(d: &[f64], from: usize, to: usize) -> f64 {
        let pts: Vec<(f64, f64)> = (from..=to).map(|k| (k as f64, d[k].ln())).collect();
        let n = pts.len() as f64;
        let (mx, my) = (
            pts.iter().map(|p| p.0).sum::<f64>() / n,
            pts.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
        (sxy / sxx).exp()
    }

    #[test]
    fn grounding_destroys_consensus_at_the_predicted_rate() {
        // Section 6.2: M(A) = 1.07 > δ̄, so the followers' error grows at
        // ρ̄ = max ρ(A − λ̄_i BK) from the topology crate. Freeze and hijack throw
        // the network far from consensus, and D's fitted rate is ρ̄.
        let k = {
            let (plan, _) = run(Grounding::Release, 1);
            plan.law.k
        };
        for what in [
            Grounding::Freeze { c: None },
            Grounding::Hijack { k1: k, c1: 1.0 },
        ] {
            let (plan, d) = run(what, 500);
            assert!(
                d[40] < d[0] * 1e-2,
                "{what:?}: no consensus before the attack"
            );
            let rho = predicted(&plan);
            assert!(rho > 1.0);
            let measured = rate(&d, 250, 500);
            assert!(
                (measured - rho).abs() < 2e-3,
                "{what:?}: measured {measured}, predicted {rho}"
            );
        }
    }

    #[test]
    fn cut_input_after_consensus_diverges_slowly() {
        // Cutting the input of an agent already at consensus leaves it on the
        // consensus trajectory (the paper's remark): only the residual disagreement
        // and the round-off of states growing as 1.07^k seed the unstable grounded
        // modes, so D grows, but from ~1e-3 and slower than the common trajectory.
        let (plan, d) = run(Grounding::CutInput { abar: None }, 500);
        let rho = predicted(&plan);
        let measured = rate(&d, 250, 500);
        assert!(measured > 1.0 && measured < 1.07, "measured {measured}");
        assert!(
            measured >= rho - 2e-3,
            "measured {measured} below ρ̄ = {rho}"
        );
        assert!(
            d[100] < 1e-1 && d[500] > d[100],
            "D(100) = {}, D(500) = {}",
            d[100],
            d[500]
        );
    }

    #[test]
    fn unattacked_schedule_path_is_the_plain_law() {
        let text = NETWORK_SCENARIO.replace("steps = 300", "steps = 50");
        let plan = Plan::build(
            &parse(Path::new("t.toml"), text).unwrap(),
            &crate::host::LIMITS,
        )
        .unwrap();
        let mut plain = Vec::new();
        simulate(&plan, &mut |_, xs| {
            plain.push(xs.to_vec());
            Ok(())
        })
        .unwrap();
        // Hand-rolled loop over the bare law: the same bits.
        let mut x = plan.x0.clone();
        for k in 0..50usize {
            let next: Vec<State> = (0..plan.n())
                .map(|i| {
                    let nb = plan
                        .graph
                        .neighbors(i)
                        .iter()
                        .map(|&j| (&x[j], &plan.offsets[j]));
                    law::step::step(&plan.law, &x[i], &plan.offsets[i], nb)
                })
                .collect();
            x = next;
            assert_eq!(x, plain[k + 1]);
        }
    }
}
