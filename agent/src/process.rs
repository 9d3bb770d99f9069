//! The agent process: join a swarm by id, read its plan, then step in lockstep with
//! the coordinator's clock until told to stop — or until the coordinator is gone.
//!
//! Waiting: an agent spins on the control entry for at most the plan's `spin_us`
//! (the next tick usually arrives within that while the swarm runs), then blocks on
//! its wake socket (`wake`) in bounded slices. It never waits without a timeout, and exits by
//! itself when the coordinator's heartbeat stops.

use crate::protocol::{self, AgentPlan, IpcError, PlanReader, StateSample};
use crate::transport::{OpenError, SharedMemory, Transport};
use law::{AgentStepper, State};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use thiserror::Error;

/// How an agent run can fail.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum AgentError {
    /// Occurs when the swarm name or a derived name is invalid.
    #[error(transparent)]
    Protocol(#[from] protocol::ProtocolError),
    /// Occurs when no coordinator has set up the swarm within the join timeout.
    #[error("swarm {swarm:?} does not exist (waited {waited:.1} s for its coordinator)")]
    SwarmNotFound {
        /// The swarm.
        swarm: String,
        /// Seconds waited.
        waited: f64,
    },
    /// Occurs when the id is not below the swarm's N.
    #[error("agent id {id} is out of range: swarm {swarm:?} has {n} agents (ids 0..{n})")]
    IdOutOfRange {
        /// Requested id.
        id: usize,
        /// Swarm.
        swarm: String,
        /// N.
        n: usize,
    },
    /// Occurs when another process already writes this id's state.
    #[error("agent id {id} of swarm {swarm:?} is already running")]
    IdTaken {
        /// The id.
        id: usize,
        /// Swarm.
        swarm: String,
    },
    /// Occurs when an IPC operation fails.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// Occurs when the plan read from the swarm is not one a stepper can follow.
    #[error("the plan of this agent is malformed: {0}")]
    Plan(law::StepperError),
    /// Occurs when a neighbour's state is not of the step being computed.
    #[error("agent {id}: neighbour {neighbor} holds step {found} where step {expected} was due")]
    StaleNeighbor {
        /// This agent.
        id: usize,
        /// The neighbour.
        neighbor: usize,
        /// The step found.
        found: u64,
        /// The step expected.
        expected: u64,
    },
    /// Occurs when the coordinator's heartbeat stopped.
    #[error(
        "agent {id}: the coordinator is gone (no heartbeat for {silence_ms} ms) at step {step}"
    )]
    CoordinatorGone {
        /// This agent.
        id: usize,
        /// Last step computed.
        step: u64,
        /// Silence observed.
        silence_ms: u64,
    },
    /// Occurs when the coordinator ended the run before it was complete.
    #[error("agent {id}: the coordinator ended the run before its end (at step {step})")]
    Aborted {
        /// This agent.
        id: usize,
        /// Last step computed.
        step: u64,
    },
    /// Occurs when SIGINT or SIGTERM asked the agent to stop.
    #[error("agent {id}: terminated by signal at step {step}")]
    Terminated {
        /// This agent.
        id: usize,
        /// Last step computed.
        step: u64,
    },
}

/// How to run an agent.
#[derive(Debug, Clone)]
pub struct AgentOptions {
    /// Swarm name.
    pub swarm: String,
    /// Agent id.
    pub id: usize,
    /// How long to wait for the swarm's coordinator to appear.
    pub join_timeout: Duration,
}

/// How a run ended well.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outcome {
    /// Steps computed.
    pub steps: u64,
}

/// Poll period while waiting for a swarm to appear.
const JOIN_POLL: Duration = Duration::from_millis(20);

/// Pins this process to the CPU that [`protocol::pin_cpu`] chooses among those it
/// may run on; returns that CPU's id. Only a matter of speed: when the CPUs cannot
/// be read or set (or there is only one), the process runs unpinned.
pub fn pin_self(pin: u64, group: u64) -> Option<usize> {
    let cpus = core_affinity::get_core_ids().filter(|c| c.len() > 1)?;
    let cpu = cpus[protocol::pin_cpu(pin, group, cpus.len())?];
    if core_affinity::set_for_current(cpu) {
        Some(cpu.id)
    } else {
        tracing::warn!(cpu = cpu.id, "could not pin to a CPU; running unpinned");
        None
    }
}

/// Err when a join wait must end: a stop signal, or the join timeout.
fn join_wait_over(
    opts: &AgentOptions,
    stop: &AtomicBool,
    start: Instant,
) -> Result<(), AgentError> {
    if stop.load(Ordering::Relaxed) {
        return Err(AgentError::Terminated {
            id: opts.id,
            step: 0,
        });
    }
    if start.elapsed() >= opts.join_timeout {
        return Err(AgentError::SwarmNotFound {
            swarm: opts.swarm.clone(),
            waited: start.elapsed().as_secs_f64(),
        });
    }
    Ok(())
}

/// Waits for the swarm's root and run id, and returns its configuration.
fn wait_for_swarm(
    opts: &AgentOptions,
    stop: &AtomicBool,
) -> Result<iceoryx2::config::Config, AgentError> {
    let start = Instant::now();
    loop {
        // Look before creating a node, so a missing swarm leaves no files behind.
        // (Only the root and its run id: iceoryx2's `does_exist` lists every node,
        // which made the bring-up of N agents O(N²).)
        match protocol::swarm_config(&opts.swarm) {
            Ok(cfg) => return Ok(cfg),
            Err(protocol::ProtocolError::NotSetUp(_)) => {}
            Err(e) => return Err(e.into()),
        }
        join_wait_over(opts, stop, start)?;
        std::thread::sleep(JOIN_POLL);
    }
}

/// Opens the plan (the coordinator may still be creating it: retried until the
/// join timeout), waits until it is ready, checks the id, and opens the agent's
/// transport. Returns the transport and the agent's plan.
fn join(
    node: &iceoryx2::node::Node<protocol::Ipc>,
    opts: &AgentOptions,
    stop: &AtomicBool,
    start: Instant,
) -> Result<(SharedMemory, AgentPlan), AgentError> {
    let swarm = &opts.swarm;
    let plans = loop {
        match PlanReader::open(node, swarm) {
            Ok(p) => break p,
            Err(e) if start.elapsed() < opts.join_timeout && !stop.load(Ordering::Relaxed) => {
                tracing::debug!(error = %e, "plan not ready yet");
                std::thread::sleep(JOIN_POLL);
            }
            Err(e) if protocol::is_missing(&e) => {
                return Err(AgentError::SwarmNotFound {
                    swarm: swarm.clone(),
                    waited: start.elapsed().as_secs_f64(),
                });
            }
            Err(e) => return Err(e.into()),
        }
    };
    // The coordinator writes the plan entries, then marks them ready.
    while plans.info().ready == 0 {
        join_wait_over(opts, stop, start)?;
        std::thread::sleep(JOIN_POLL);
    }
    let n = plans.info().n_agents as usize;
    if opts.id >= n {
        return Err(AgentError::IdOutOfRange {
            id: opts.id,
            swarm: swarm.clone(),
            n,
        });
    }
    let plan = plans.agent(opts.id)?;
    let degree = (plan.degree as usize).min(protocol::MAX_DEGREE);
    let neighbors: Vec<usize> = plan.neighbors[..degree]
        .iter()
        .map(|&j| j as usize)
        .collect();
    let leads = (plan.leader != 0).then_some(plan.group as usize);
    let transport =
        SharedMemory::open(node, swarm, opts.id, n, &neighbors, leads).map_err(|e| match e {
            OpenError::Taken => AgentError::IdTaken {
                id: opts.id,
                swarm: swarm.clone(),
            },
            OpenError::Ipc(e) => AgentError::Ipc(e),
        })?;
    Ok((transport, plan))
}

/// The stepper of an agent's plan: its law, offset and neighbours (with their
/// offsets) as the coordinator laid them out.
pub fn stepper_of(plan: &AgentPlan) -> Result<AgentStepper, AgentError> {
    let degree = (plan.degree as usize).min(protocol::MAX_DEGREE);
    let neighbors = (0..degree).map(|j| {
        let mut h = [0.0; protocol::MAX_DIM];
        h.copy_from_slice(&plan.neighbor_h[j * protocol::MAX_DIM..(j + 1) * protocol::MAX_DIM]);
        (plan.neighbors[j] as usize, h)
    });
    Ok(
        AgentStepper::new(plan.id as usize, plan.law(), plan.h, neighbors)
            .map_err(AgentError::Plan)?
            .with_noise(plan.noise()),
    )
}

/// Joins the swarm and runs until the coordinator says stop. `stop` is set by the
/// binary's signal handler.
pub fn run(opts: &AgentOptions, stop: &AtomicBool) -> Result<Outcome, AgentError> {
    let start = Instant::now();
    protocol::check_swarm_name(&opts.swarm)?;
    let cfg = wait_for_swarm(opts, stop)?;
    let node = protocol::swarm_node(&cfg, &protocol::agent_node_name(opts.id))?;
    let (mut transport, plan) = join(&node, opts, stop, start)?;
    tracing::debug!(id = opts.id, degree = plan.degree, "joined");
    if let Some(cpu) = pin_self(plan.pin, plan.group) {
        tracing::debug!(id = opts.id, group = plan.group, cpu, "pinned");
    }
    step_loop(&mut transport, &plan, stop)
}

/// The lockstep loop of the agent whose plan is `plan`, over any transport:
/// publish x(0) (joining is publishing it: the coordinator's barrier counts
/// states), then for each tick of step k read the neighbours' step-k states,
/// take the attack orders that arrived, step, publish x(k + 1) — until STOP, a
/// silent coordinator or `stop`. What is published is the state as measured
/// (`AgentStepper::published`: x itself without measurement noise); the agent
/// keeps its true state.
pub fn step_loop(
    transport: &mut impl Transport,
    plan: &AgentPlan,
    stop: &AtomicBool,
) -> Result<Outcome, AgentError> {
    let id = plan.id as usize;
    let mut stepper = stepper_of(plan)?;
    let spin = Duration::from_micros(plan.spin_us);
    let mut x: State = plan.x0;
    let mut k: u64 = 0;
    transport.publish(StateSample {
        step: 0,
        x: stepper.published(0, &x),
    });

    let mut armed_for = protocol::NO_STEP;
    let mut last_heartbeat = u64::MAX;
    let mut heard = Instant::now();
    let mut xs: Vec<State> = vec![[0.0; protocol::MAX_DIM]; stepper.neighbors().len()];
    loop {
        // Wait for the tick of step k (or STOP).
        let waiting = Instant::now();
        let tick = loop {
            let t = transport.tick();
            if t.command == protocol::Command::STOP {
                return Ok(Outcome { steps: k });
            }
            if t.command == protocol::Command::ABORT {
                return Err(AgentError::Aborted { id, step: k });
            }
            if t.command == protocol::Command::RUN && t.step == k {
                break t;
            }
            if t.heartbeat != last_heartbeat {
                last_heartbeat = t.heartbeat;
                heard = Instant::now();
            } else if heard.elapsed() >= Duration::from_millis(protocol::COORDINATOR_SILENCE_MS) {
                return Err(AgentError::CoordinatorGone {
                    id,
                    step: k,
                    silence_ms: heard.elapsed().as_millis() as u64,
                });
            }
            if stop.load(Ordering::Relaxed) {
                return Err(AgentError::Terminated { id, step: k });
            }
            if !spin.is_zero() && waiting.elapsed() < spin {
                // Yield, not a bare spin: N processes share 2 cores, and the one
                // a spinner waits for must get to run.
                std::thread::yield_now();
                continue;
            }
            if armed_for != k {
                // Say what we sleep for, then look at the tick once more before
                // sleeping: whoever writes it next sees this (see `wake`).
                transport.arm(k);
                armed_for = k;
                continue;
            }
            transport.wait()?;
        };
        last_heartbeat = tick.heartbeat;
        heard = Instant::now();

        // Read the neighbours' step-k states, checking every step number.
        for (slot, &neighbor) in stepper.neighbors().iter().enumerate() {
            let sample = transport.neighbor(law::Neighbor { slot, id: neighbor }, k);
            if sample.step != k {
                return Err(AgentError::StaleNeighbor {
                    id,
                    neighbor,
                    found: sample.step,
                    expected: k,
                });
            }
            xs[slot] = sample.x;
        }
        // Orders received by now take effect at their step (or now, if late); the
        // stepper's schedule decides the law.
        let lost = transport.orders(tick.orders, &mut |wire| {
            if wire.targets(id)
                && let Some(order) = wire.order()
            {
                if order.at < k {
                    tracing::warn!(
                        id,
                        at = order.at,
                        step = k,
                        "attack order arrived late; applied now"
                    );
                }
                tracing::info!(id, at = order.at, "attack order received");
                stepper.push(order);
            }
        });
        if lost > 0 {
            tracing::error!(id, lost, "attack orders overwritten before they were read");
        }
        let epoch = stepper.gain_epoch();
        x = stepper.step(k, &x, &tick.control(), |n| &xs[n.slot]);
        if stepper.gain_epoch() != epoch {
            // A redesigned K takes effect for every agent at the same step.
            tracing::info!(
                id,
                step = k,
                epoch = stepper.gain_epoch(),
                "switched to a new gain"
            );
        }
        k += 1;
        transport.publish(StateSample {
            step: k,
            x: stepper.published(k, &x),
        });
    }
}

#[cfg(test)]
mod tests {
    //! The agent's loop over a second transport: an in-memory swarm of threads,
    //! driven by a test clock, must compute what the steppers compute directly.
    use super::*;
    use crate::protocol::{AttackOrder, Command, IpcError, Tick, slot};
    use law::{AgentSet, Control, Grounding, Neighbor, Order};
    use std::sync::{Arc, Mutex};

    struct Mem {
        tick: Mutex<Tick>,
        states: Vec<Mutex<[StateSample; 2]>>,
        orders: Mutex<Vec<AttackOrder>>,
    }

    struct MemTransport {
        swarm: Arc<Mem>,
        id: usize,
        seen: usize,
    }

    impl Transport for MemTransport {
        fn tick(&mut self) -> Tick {
            *self.swarm.tick.lock().unwrap()
        }
        fn neighbor(&self, n: Neighbor, step: u64) -> StateSample {
            self.swarm.states[n.id].lock().unwrap()[slot(step) as usize]
        }
        fn publish(&mut self, s: StateSample) {
            self.swarm.states[self.id].lock().unwrap()[slot(s.step) as usize] = s;
        }
        fn arm(&mut self, _step: u64) {}
        fn wait(&mut self) -> Result<(), IpcError> {
            std::thread::sleep(Duration::from_micros(50));
            Ok(())
        }
        fn orders(&mut self, upto: u64, take: &mut dyn FnMut(AttackOrder)) -> u64 {
            let orders = self.swarm.orders.lock().unwrap();
            for o in &orders[self.seen..upto as usize] {
                take(*o);
            }
            self.seen = upto as usize;
            0
        }
    }

    /// Agent i of a 4-cycle with the paper's unstable 2-state agent.
    fn plan(i: usize) -> AgentPlan {
        let mut p = AgentPlan::EMPTY;
        p.id = i as u64;
        p.dim = 2;
        p.degree = 2;
        p.a[0] = 1.07;
        p.a[1] = 1.0;
        p.a[protocol::MAX_DIM + 1] = 1.0;
        p.b[1] = 1.0;
        p.k[..2].copy_from_slice(&[0.0476, 0.2036]);
        p.x0[..2].copy_from_slice(&[i as f64 - 1.5, 0.25 * i as f64]);
        let mut nb = [(i + 1) % 4, (i + 3) % 4];
        nb.sort_unstable();
        p.neighbors[0] = nb[0] as u64;
        p.neighbors[1] = nb[1] as u64;
        p
    }

    #[test]
    fn the_loop_over_an_in_memory_transport_equals_the_steppers() {
        const STEPS: u64 = 30;
        let swarm = Arc::new(Mem {
            tick: Mutex::new(Tick::INITIAL),
            states: (0..4)
                .map(|_| Mutex::new([StateSample::EMPTY; 2]))
                .collect(),
            orders: Mutex::new(Vec::new()),
        });
        // Agent 2 frozen from step 10, before the swarm starts (as a scenario's).
        let freeze = Order {
            at: 10,
            what: Grounding::Freeze { c: None },
        };
        swarm.orders.lock().unwrap().push(AttackOrder::new(
            &AgentSet::from_ids(&[2]).unwrap(),
            &freeze,
        ));
        // From step 20: a new gain, and agent 3 grounded onto a relay.
        let mut defended = Control::INITIAL;
        defended.gain_epoch = 1;
        defended.gain[..2].copy_from_slice(&[0.03, 0.25]);
        defended.grounded = AgentSet::from_ids(&[3]).unwrap();
        defended.relay[..2].copy_from_slice(&[0.5, -0.5]);
        let control_at = |k: u64| {
            if k >= 20 { defended } else { Control::INITIAL }
        };

        let stop = Arc::new(AtomicBool::new(false));
        let agents: Vec<_> = (0..4)
            .map(|id| {
                let (swarm, stop) = (Arc::clone(&swarm), Arc::clone(&stop));
                std::thread::spawn(move || {
                    let mut t = MemTransport { swarm, id, seen: 0 };
                    step_loop(&mut t, &plan(id), &stop)
                })
            })
            .collect();
        let wait_for = |step: u64| {
            let deadline = Instant::now() + Duration::from_secs(10);
            loop {
                let states: Vec<StateSample> = swarm
                    .states
                    .iter()
                    .map(|s| s.lock().unwrap()[slot(step) as usize])
                    .collect();
                if states.iter().all(|s| s.step == step) {
                    return states;
                }
                assert!(Instant::now() < deadline, "step {step} not delivered");
                std::thread::yield_now();
            }
        };
        let mut recorded = vec![wait_for(0)];
        for k in 0..STEPS {
            *swarm.tick.lock().unwrap() = Tick {
                step: k,
                command: Command::RUN,
                heartbeat: k + 1,
                orders: 1,
                ..Tick::INITIAL
            }
            .with_control(&control_at(k));
            recorded.push(wait_for(k + 1));
        }
        swarm.tick.lock().unwrap().command = Command::STOP;
        for a in agents {
            let outcome = a.join().unwrap().unwrap();
            assert_eq!(outcome.steps, STEPS);
        }

        // The same steps, computed by the steppers directly.
        let mut steppers: Vec<AgentStepper> =
            (0..4).map(|i| stepper_of(&plan(i)).unwrap()).collect();
        steppers[2].push(freeze);
        let mut x: Vec<State> = (0..4).map(|i| plan(i).x0).collect();
        for k in 0..STEPS {
            let prev = x.clone();
            for (i, st) in steppers.iter_mut().enumerate() {
                x[i] = st.step(k, &prev[i], &control_at(k), |n| &prev[n.id]);
            }
            for (i, s) in recorded[k as usize + 1].iter().enumerate() {
                assert_eq!(
                    s.x.map(f64::to_bits),
                    x[i].map(f64::to_bits),
                    "agent {i}, step {}",
                    k + 1
                );
            }
        }
        // The attack and the defence both showed.
        assert_eq!(recorded[11][2].x, recorded[12][2].x, "agent 2 frozen");
        assert_eq!(recorded[21][3].x, defended.relay, "agent 3 on the relay");
    }
}
