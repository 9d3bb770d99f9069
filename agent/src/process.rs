//! The agent process: join a swarm by id, read its plan, then step in lockstep with
//! the coordinator's clock until told to stop — or until the coordinator is gone.
//!
//! Waiting: an agent spins on the control entry for at most the plan's `spin_us`
//! (the next tick usually arrives within that while the swarm runs), then blocks on
//! its wake socket (`wake`) in bounded slices. It never waits without a timeout, and exits by
//! itself when the coordinator's heartbeat stops.

use crate::protocol::{self, AgentPlan, Command, StateSample, SwarmInfo, Tick, slot};
use crate::wake::{self, WakeListener, WakeNotifier, Woken};
use iceoryx2::port::reader::EntryHandle;
use iceoryx2::port::writer::EntryHandleMut;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::blackboard::BlackboardOpenError;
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
    /// Occurs when an iceoryx2 operation fails.
    #[error("{what}: {detail}")]
    Ipc {
        /// What was attempted.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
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
    /// Occurs when SIGINT or SIGTERM asked the agent to stop.
    #[error("agent {id}: terminated by signal at step {step}")]
    Terminated {
        /// This agent.
        id: usize,
        /// Last step computed.
        step: u64,
    },
}

/// The error of a failed iceoryx2 call. `what` becomes a `String` only on failure:
/// this runs on every step's hot path.
fn ipc<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> AgentError {
    move |e| AgentError::Ipc {
        what: what.into(),
        detail: format!("{e:?}"),
    }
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

/// Slice of a blocking wait. Every slice costs a wake-up (one `recv`), so an idle
/// swarm of N agents pays N/slice wake-ups per second; 500 ms keeps 200 idle agents
/// near 2 % of one core, and adds at most 0.5 s to noticing a dead coordinator
/// (signals interrupt the wait at once).
const WAIT_SLICE: Duration = Duration::from_millis(500);
/// Poll period while waiting for a swarm to appear.
const JOIN_POLL: Duration = Duration::from_millis(20);

use crate::protocol::Ipc;

struct Ports {
    own: [EntryHandleMut<Ipc, u64, StateSample>; 2],
    neighbors: Vec<[EntryHandle<Ipc, u64, StateSample>; 2]>,
    tick: EntryHandle<Ipc, u64, Tick>,
    armed: EntryHandleMut<Ipc, u64, u64>,
    wake: WakeListener,
    relay: Option<Relay>,
    attack_count: EntryHandle<Ipc, u64, u64>,
    attack_slots: Vec<EntryHandle<Ipc, u64, protocol::AttackOrder>>,
}

/// A leader's: its followers' wake sockets and armed entries, in one order.
struct Relay {
    followers: WakeNotifier,
    armed: Vec<EntryHandle<Ipc, u64, u64>>,
}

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

fn wait_for_swarm(opts: &AgentOptions, stop: &AtomicBool) -> Result<(), AgentError> {
    let start = Instant::now();
    let root = protocol::swarm_root(&opts.swarm);
    loop {
        // Look before creating a node, so a missing swarm leaves no files behind.
        // (Only the directory: iceoryx2's `does_exist` lists every node, which made
        // the bring-up of N agents O(N²).)
        if std::path::Path::new(&root).is_dir() {
            return Ok(());
        }
        join_wait_over(opts, stop, start)?;
        std::thread::sleep(JOIN_POLL);
    }
}

fn open_ports(
    node: &Node<Ipc>,
    opts: &AgentOptions,
    stop: &AtomicBool,
    start: Instant,
) -> Result<(Ports, AgentPlan), AgentError> {
    let swarm = &opts.swarm;
    // The coordinator may still be creating the plan board (it exists, half-made):
    // retry until the join timeout, then report the last reason.
    let plan_name = protocol::plan_service(swarm)?;
    let plan_svc = loop {
        match node
            .service_builder(&plan_name)
            .blackboard_opener::<u64>()
            .max_readers(1)
            .max_nodes(1)
            .open()
        {
            Ok(svc) => break svc,
            Err(e) if start.elapsed() < opts.join_timeout && !stop.load(Ordering::Relaxed) => {
                tracing::debug!(error = ?e, "plan not ready yet");
                std::thread::sleep(JOIN_POLL);
            }
            Err(BlackboardOpenError::DoesNotExist) => {
                return Err(AgentError::SwarmNotFound {
                    swarm: swarm.clone(),
                    waited: start.elapsed().as_secs_f64(),
                });
            }
            Err(e) => return Err(ipc("opening the plan")(e)),
        }
    };
    let plan_reader = plan_svc
        .reader_builder()
        .create()
        .map_err(ipc("plan reader"))?;
    let info = plan_reader
        .entry::<SwarmInfo>(&protocol::INFO_KEY)
        .map_err(ipc("plan info entry"))?;
    // The coordinator writes the plan entries, then marks them ready.
    while info.get().ready == 0 {
        join_wait_over(opts, stop, start)?;
        std::thread::sleep(JOIN_POLL);
    }
    let n = info.get().n_agents as usize;
    if opts.id >= n {
        return Err(AgentError::IdOutOfRange {
            id: opts.id,
            swarm: swarm.clone(),
            n,
        });
    }
    let plan = *plan_reader
        .entry::<AgentPlan>(&(opts.id as u64))
        .map_err(ipc("own plan entry"))?
        .get();

    let own_svc = node
        .service_builder(&protocol::state_service(swarm, opts.id)?)
        .blackboard_opener::<u64>()
        .max_readers(1)
        .max_nodes(1)
        .open()
        .map_err(ipc("opening own state"))?;
    let writer = own_svc
        .writer_builder()
        .create()
        .map_err(|_| AgentError::IdTaken {
            id: opts.id,
            swarm: swarm.clone(),
        })?;
    let own = [
        writer
            .entry::<StateSample>(&0)
            .map_err(ipc("own state slot 0"))?,
        writer
            .entry::<StateSample>(&1)
            .map_err(ipc("own state slot 1"))?,
    ];
    let armed = writer
        .entry::<u64>(&protocol::ARMED_KEY)
        .map_err(ipc("own armed entry"))?;
    let mut neighbors = Vec::with_capacity(plan.degree as usize);
    for &j in &plan.neighbors[..plan.degree as usize] {
        let svc = node
            .service_builder(&protocol::state_service(swarm, j as usize)?)
            .blackboard_opener::<u64>()
            .max_readers(1)
            .max_nodes(1)
            .open()
            .map_err(ipc(format!("opening neighbour {j}'s state")))?;
        let r = svc
            .reader_builder()
            .create()
            .map_err(ipc(format!("neighbour {j} reader")))?;
        neighbors.push([
            r.entry::<StateSample>(&0)
                .map_err(ipc("neighbour slot 0"))?,
            r.entry::<StateSample>(&1)
                .map_err(ipc("neighbour slot 1"))?,
        ]);
    }
    let control = node
        .service_builder(&protocol::control_service(swarm)?)
        .blackboard_opener::<u64>()
        .max_readers(1)
        .max_nodes(1)
        .open()
        .map_err(ipc("opening the control board"))?;
    let tick = control
        .reader_builder()
        .create()
        .map_err(ipc("control reader"))?
        .entry::<Tick>(&protocol::TICK_KEY)
        .map_err(ipc("tick entry"))?;
    // Bound before x(0) is published, so the join barrier implies every wake
    // socket exists; the id is ours (we hold its state writer), so a file left by a
    // dead agent of the same id may be replaced.
    let wake = WakeListener::bind(protocol::wake_socket(swarm, opts.id), WAIT_SLICE)
        .map_err(ipc("binding the wake socket"))?;
    let relay = if plan.leader != 0 {
        let followers = protocol::group_followers(n, plan.group as usize);
        let mut armed = Vec::with_capacity(followers.len());
        for &m in &followers {
            armed.push(
                node.service_builder(&protocol::state_service(swarm, m)?)
                    .blackboard_opener::<u64>()
                    .max_readers(1)
                    .max_nodes(1)
                    .open()
                    .map_err(ipc(format!("opening follower {m}'s state")))?
                    .reader_builder()
                    .create()
                    .map_err(ipc(format!("follower {m} reader")))?
                    .entry::<u64>(&protocol::ARMED_KEY)
                    .map_err(ipc(format!("follower {m}'s armed entry")))?,
            );
        }
        let sockets = followers.iter().map(|&m| protocol::wake_socket(swarm, m));
        Some(Relay {
            followers: WakeNotifier::new(sockets),
            armed,
        })
    } else {
        None
    };
    // The fault-injection port: a compromised node's channel, opened by every agent.
    let attack_reader = node
        .service_builder(&protocol::attack_service(swarm)?)
        .blackboard_opener::<u64>()
        .max_readers(1)
        .max_nodes(1)
        .open()
        .map_err(ipc("opening the attack port"))?
        .reader_builder()
        .create()
        .map_err(ipc("attack reader"))?;
    let attack_count = attack_reader
        .entry::<u64>(&protocol::ATTACK_COUNT_KEY)
        .map_err(ipc("attack count"))?;
    let attack_slots = (0..protocol::ATTACK_SLOTS as u64)
        .map(|i| attack_reader.entry::<protocol::AttackOrder>(&i))
        .collect::<Result<Vec<_>, _>>()
        .map_err(ipc("attack slots"))?;
    Ok((
        Ports {
            own,
            neighbors,
            tick,
            armed,
            wake,
            relay,
            attack_count,
            attack_slots,
        },
        plan,
    ))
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
    AgentStepper::new(plan.id as usize, plan.law(), plan.h, neighbors).map_err(AgentError::Plan)
}

/// Joins the swarm and runs until the coordinator says stop. `stop` is set by the
/// binary's signal handler.
pub fn run(opts: &AgentOptions, stop: &AtomicBool) -> Result<Outcome, AgentError> {
    let start = Instant::now();
    let cfg = protocol::swarm_config(&opts.swarm)?;
    wait_for_swarm(opts, stop)?;
    let name = NodeName::new(&protocol::agent_node_name(opts.id)).map_err(ipc("node name"))?;
    let node = NodeBuilder::new()
        .name(&name)
        .config(&cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(ipc("creating the agent's node"))?;
    let (mut ports, plan) = open_ports(&node, opts, stop, start)?;
    tracing::debug!(id = opts.id, degree = plan.degree, "joined");
    if let Some(cpu) = pin_self(plan.pin, plan.group) {
        tracing::debug!(id = opts.id, group = plan.group, cpu, "pinned");
    }
    let degree = plan.degree as usize;
    let mut stepper = stepper_of(&plan)?;
    let spin = Duration::from_micros(plan.spin_us);

    // Joining is publishing x(0): the coordinator's barrier counts states.
    let mut x: State = plan.x0;
    let mut k: u64 = 0;
    ports.own[0].update_with_copy(StateSample { step: 0, x });

    // Orders already in the ring when this agent joined are for it too: a scenario's
    // attacks are injected before step 0, possibly before a late agent joins.
    let mut orders_seen: u64 = 0;
    let mut relayed = (u64::MAX, Command::WAIT);
    let mut armed_for = protocol::NO_STEP;
    let mut last_heartbeat = u64::MAX;
    let mut heard = Instant::now();
    let mut xs: Vec<State> = vec![[0.0; protocol::MAX_DIM]; degree];
    loop {
        // Wait for the tick of step k (or STOP).
        let waiting = Instant::now();
        let tick = loop {
            let t = *ports.tick.get();
            // A leader passes every new tick on to the followers that sleep for it
            // before doing its own work; everyone for STOP.
            if let Some(Relay { followers, armed }) = &mut ports.relay
                && (t.step, t.command) != relayed
                && t.command != Command::WAIT
            {
                relayed = (t.step, t.command);
                followers.notify(|m| t.command == Command::STOP || *armed[m].get() == t.step);
            }
            if t.command == Command::STOP {
                return Ok(Outcome { steps: k });
            }
            if t.command == Command::RUN && t.step == k {
                break t;
            }
            if t.heartbeat != last_heartbeat {
                last_heartbeat = t.heartbeat;
                heard = Instant::now();
            } else if heard.elapsed() >= Duration::from_millis(protocol::COORDINATOR_SILENCE_MS) {
                return Err(AgentError::CoordinatorGone {
                    id: opts.id,
                    step: k,
                    silence_ms: heard.elapsed().as_millis() as u64,
                });
            }
            if stop.load(Ordering::Relaxed) {
                return Err(AgentError::Terminated {
                    id: opts.id,
                    step: k,
                });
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
                wake::arm(|| ports.armed.update_with_copy(k));
                armed_for = k;
                continue;
            }
            // However it ended (a signal: the stop flag decides, above), look again.
            let _: Woken = ports
                .wake
                .wait()
                .map_err(ipc("waiting on the wake socket"))?;
        };
        last_heartbeat = tick.heartbeat;
        heard = Instant::now();
        // Read the neighbours' step-k states, checking every step number.
        let s = slot(k) as usize;
        for (j, entry) in ports.neighbors.iter().enumerate() {
            let sample = *entry[s].get();
            if sample.step != k {
                return Err(AgentError::StaleNeighbor {
                    id: opts.id,
                    neighbor: plan.neighbors[j] as usize,
                    found: sample.step,
                    expected: k,
                });
            }
            xs[j] = sample.x;
        }
        // Orders received by now take effect at their step (or now, if late); the
        // schedule decides the law.
        let count = *ports.attack_count.get();
        if count.saturating_sub(orders_seen) > protocol::ATTACK_SLOTS as u64 {
            tracing::warn!(
                id = opts.id,
                lost = count - orders_seen - protocol::ATTACK_SLOTS as u64,
                "attack orders overwritten before they were read"
            );
            orders_seen = count - protocol::ATTACK_SLOTS as u64;
        }
        while orders_seen < count {
            let wire =
                *ports.attack_slots[(orders_seen % protocol::ATTACK_SLOTS as u64) as usize].get();
            orders_seen += 1;
            if wire.targets(opts.id)
                && let Some(order) = wire.order()
            {
                if order.at < k {
                    tracing::warn!(
                        id = opts.id,
                        at = order.at,
                        step = k,
                        "attack order arrived late; applied now"
                    );
                }
                tracing::info!(id = opts.id, at = order.at, "attack order received");
                stepper.push(order);
            }
        }
        let epoch = stepper.gain_epoch();
        x = stepper.step(k, &x, &tick.control(), |n| &xs[n.slot]);
        if stepper.gain_epoch() != epoch {
            // A redesigned K takes effect for every agent at the same step.
            tracing::info!(
                id = opts.id,
                step = k,
                epoch = stepper.gain_epoch(),
                "switched to a new gain"
            );
        }
        k += 1;
        ports.own[slot(k) as usize].update_with_copy(StateSample { step: k, x });
    }
}
