//! The countermeasure policies (section 5): what the defender does once it has
//! detected and identified a grounding, with the numbers behind each decision,
//! and the loop radii `topology` predicts for the disagreement. Everything here
//! may take long (spectra, the greedy ground-more on all cores): the swarm runs
//! it off the clock thread ([`super::Defender::analyse`]).

use crate::plan::Network;
use law::{AgentSet, Law, MAX_DIM};
use rundir::scenario::{Policy, Trigger};
use rundir::summary::Event;
use topology::select::Strategy;
use topology::{Dynamics, GroundSet, Method, spectrum, synthesis};

/// A decision: the event that reports it and what changes from the next step.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The `countermeasure` or `countermeasure-refused` event.
    pub event: Event,
    /// A new gain for every agent (redesign; ground-more when the current K fails).
    pub gain: Option<Vec<f64>>,
    /// Agents the defender grounds (ground-more).
    pub grounded: Option<AgentSet>,
    /// The predicted radius of the countered loop (None when refused).
    pub predicted: Option<f64>,
}

/// The network's (A, B) as `topology` takes them.
pub fn dynamics(net: &Network) -> Option<Dynamics> {
    let n = net.dim();
    let a = nalgebra::DMatrix::from_fn(n, n, |i, j| net.law.a[i * MAX_DIM + j]);
    let b = nalgebra::DMatrix::from_column_slice(n, 1, &net.law.b[..n]);
    Dynamics::new(a, b).ok()
}

/// The spectral radius of gain `k`'s disagreement dynamics with `nodes` out of
/// the law: ρ̄ on L̄(S), or with none, ρ on L's λ2..λN (the consensus mode λ1 = 0
/// is not disagreement).
pub fn loop_radius(net: &Network, k: &[f64], nodes: &[usize]) -> Option<f64> {
    let d = dynamics(net)?;
    let dense = net.n() <= spectrum::DENSE_MAX_N;
    let s = if nodes.is_empty() {
        spectrum::laplacian_spectrum(&net.graph, Method::Auto, dense)
    } else {
        let set = GroundSet::new(net.n(), nodes).ok()?;
        spectrum::grounded_spectrum(&net.graph, &set, Method::Auto, dense)
    }
    .ok()?;
    Some(synthesis::loop_radius(&d, &d.gain(k).ok()?, &s, nodes.is_empty()).radius)
}

/// What `policy` decides at step `k` for the agents `leaders` that no longer
/// listen — those out of the law and those the defender already grounds —,
/// under `law` (the gain in force). Ground-more grows that set; redesign designs
/// for it. None: the policy never acts at run time; otherwise a decision, applied
/// or refused with the reason.
pub fn decide(
    policy: Policy,
    trigger: &Trigger,
    net: &Network,
    leaders: &[usize],
    law: &Law,
    k: u64,
) -> Option<Decision> {
    if matches!(policy, Policy::None | Policy::Robust) {
        return None;
    }
    let nodes = leaders.to_vec();
    let refused = |reason: String| Decision {
        event: Event::CountermeasureRefused {
            step: k,
            policy,
            reason,
        },
        gain: None,
        grounded: None,
        predicted: None,
    };
    if nodes.is_empty() {
        return Some(refused(
            "no agent is out of the law: the gain in force itself does not reach consensus, \
             and grounding or a grounded redesign counters a grounding"
                .into(),
        ));
    }
    let Some(dynamics) = dynamics(net) else {
        return Some(refused(
            "the plan's (A, B) are not a system topology takes".into(),
        ));
    };
    let set = match GroundSet::new(net.n(), &nodes) {
        Ok(s) => s,
        Err(e) => return Some(refused(e.to_string())),
    };
    let k_old = law.k[..net.dim()].to_vec();
    match policy {
        Policy::None | Policy::Robust => None,
        Policy::Redesign => {
            match synthesis::grounded(&net.graph, &set, &dynamics, net.defence_zeta, Method::Auto) {
                Ok(design) => Some(Decision {
                    event: Event::Countermeasure {
                        step: k,
                        policy,
                        nodes,
                        added: Vec::new(),
                        strategy: None,
                        delta_history: Vec::new(),
                        interval: design.interval,
                        delta: design.delta,
                        unstable_product: design.unstable_product,
                        k_old,
                        k_new: design.k.clone(),
                        zeta: Some(design.zeta),
                        predicted_radius: design.spectral_radius.radius,
                        margins: Some([
                            design.delta - design.unstable_product,
                            1.0 - design.spectral_radius.radius,
                        ]),
                    },
                    gain: Some(design.k.clone()),
                    grounded: None,
                    predicted: Some(design.spectral_radius.radius),
                }),
                Err(e) => Some(refused(e.to_string())),
            }
        }
        Policy::GroundMore => {
            let current = match dynamics.gain(&k_old) {
                Ok(g) => g,
                Err(e) => return Some(refused(format!("the gain in force: {e}"))),
            };
            let m = dynamics.unstable_product();
            let cm = match topology::countermeasure::ground_more(
                &net.graph,
                &set,
                m,
                Some(topology::countermeasure::Gains {
                    dynamics: &dynamics,
                    current: Some(&current),
                    zeta: net.defence_zeta,
                }),
                Method::Auto,
                &topology::countermeasure::Selection {
                    strategy: net.defence_strategy,
                    min_added: trigger.add.unwrap_or(0),
                    max_added: trigger
                        .add
                        .unwrap_or(topology::countermeasure::DEFAULT_MAX_ADDED),
                },
            ) {
                Ok(cm) => cm,
                Err(e) => return Some(refused(e.to_string())),
            };
            // A scripted count is carried out even when it falls short (the
            // event says so); the automatic choice is refused instead.
            if !cm.achieved && trigger.add.is_none() {
                return Some(refused(format!(
                    "δ̄ stays below M(A) = {m:.6} after grounding {} more nodes",
                    cm.added.len()
                )));
            }
            let grounded = match AgentSet::from_ids(&cm.added) {
                Ok(set) => set,
                Err(e) => return Some(refused(e.to_string())),
            };
            let (gain, k_new, zeta, predicted) = match &cm.redesigned {
                Some(d) => (
                    Some(d.k.clone()),
                    d.k.clone(),
                    Some(d.zeta),
                    d.spectral_radius.radius,
                ),
                None => (
                    None,
                    k_old.clone(),
                    None,
                    cm.current_k_radius.map_or(f64::NAN, |r| r.radius),
                ),
            };
            Some(Decision {
                event: Event::Countermeasure {
                    step: k,
                    policy,
                    nodes: cm.final_set.clone(),
                    added: cm.added.clone(),
                    strategy: (net.defence_strategy != Strategy::Greedy)
                        .then(|| cm.strategy.clone()),
                    delta_history: cm.delta_history.clone(),
                    interval: cm.final_interval,
                    delta: *cm.delta_history.last().unwrap_or(&cm.initial_delta),
                    unstable_product: m,
                    k_old,
                    k_new,
                    zeta,
                    predicted_radius: predicted,
                    margins: Some([
                        cm.delta_history.last().unwrap_or(&cm.initial_delta) - m,
                        1.0 - predicted,
                    ]),
                },
                gain,
                grounded: Some(grounded),
                predicted: Some(predicted),
            })
        }
    }
}
