//! The bridge on the coordinator's host: the hub of the star. The coordinator
//! starts it once its boards exist. It answers each host's hello with the plan
//! (the bytes on the coordinator's plan board), writes the states each host
//! sends up into the coordinator's boards — it is the one writer of the
//! remote agents' state entries there — and forwards every tick the
//! coordinator writes, with the orders delivered since and, for a new step,
//! the states of the agents elsewhere that the host's agents read. The
//! coordinator's loop does not change: it sees every state entry filled, by an
//! agent or by the hub. A host silent for [`SILENCE`], a frame refused, a
//! fault a host reports: the hub exits non-zero naming the host and the step,
//! and the coordinator, which watches it, ends the run.
//!
//! **Orders from other hosts.** A host's bridge sends up what its attack port
//! took; the hub appends each order, stamped with its origin, to the
//! coordinator's port as an attacker would (when the port has room), so the
//! relay checks, stamps and records it like any other; the delivery of port
//! order `s` is delivery `s` (the port is the relay's one source), and its
//! receipt goes back to the host with the tick that counts it, in the host's
//! own sequence.

use crate::frame::{self, Kind, TickRecords};
use crate::link::Link;
use crate::meter::Meter;
use crate::{BridgeError, Context, LINK_WAIT, SILENCE, ended};
use agent::protocol::wire::{Out, Wire};
use agent::protocol::{
    self, AttackOrder, AttackSender, ClockReader, Delivered, OrderInbox, OrderReceipt, PlanReader,
    SendError, StateReader, StateWriter, Tick,
};
use rundir::hosts::BridgeStats;
use std::collections::{BTreeSet, VecDeque};
use std::sync::atomic::AtomicUsize;
use std::time::{Duration, Instant};

/// One other host, as the hub sees it.
struct Remote {
    /// Its agents, ascending.
    agents: Vec<usize>,
    /// The agents elsewhere its agents read, ascending: their states go down
    /// with each step's tick.
    boundary: Vec<usize>,
    /// When it was last heard; None before its first hello.
    heard: Option<Instant>,
    /// The step whose states it owes (0 once it has the plan).
    owes: Option<u64>,
    /// The last tick sent to it, and how many orders it has.
    sent: Option<Tick>,
    orders: usize,
    /// Its port's orders not yet receipted, oldest first, and the number the
    /// next one it sends must have.
    port: VecDeque<Pending>,
    port_next: u64,
}

/// An order of another host's port, on its way.
struct Pending {
    /// Its number on that host's port.
    local: u64,
    state: Stage,
}

enum Stage {
    /// Waiting for room on the coordinator's port.
    Queued(Box<AttackOrder>),
    /// Appended there as order `s`.
    Appended(u64),
    /// Delivered (or refused): its receipt is due.
    Done(OrderReceipt),
}

/// Serves the swarm's other hosts until the coordinator ends the run; says
/// what that took.
///
/// **Waiting.** While a host owes its states, the hub blocks on the link,
/// which wakes it when they come; once none does, the coordinator's next tick
/// follows within microseconds, and the hub yields for it as the coordinator
/// does for states — for the plan's spin budget, then in naps of 1/8 of the
/// time waited ([`runtime::pace::next_nap`]). When the coordinator paces the
/// clock (`paced`), the first nap is 7/8 of the shortest recent wait
/// ([`runtime::pace::StepClock`]) and nothing spins, so the hub sleeps
/// through a period in a few naps. (Free-running, such a first nap would feed
/// on itself: a late hub measures longer waits.)
pub fn run(
    cx: &Context<'_>,
    link: &impl Link,
    paced: bool,
    signal: &AtomicUsize,
) -> Result<BridgeStats, BridgeError> {
    let layout = cx.layout;
    let cfg = protocol::swarm_config(cx.swarm)?;
    let node = protocol::swarm_node(&cfg, protocol::BRIDGE_NODE)?;
    let plan = PlanReader::open(&node, cx.swarm)?;
    let info = plan.info();
    if info.ready == 0 || info.n_agents as usize != layout.n {
        return Err(BridgeError::Plan(format!(
            "the coordinator's plan board holds {} agents (ready: {}); the hosts file has {}",
            info.n_agents, info.ready, layout.n
        )));
    }
    let plans = (0..layout.n)
        .map(|i| plan.agent(i))
        .collect::<Result<Vec<_>, _>>()?;
    let mut plan_bytes = Out::default();
    info.put(&mut plan_bytes);
    for p in &plans {
        p.put(&mut plan_bytes);
    }
    let plan_bytes = plan_bytes.0;
    let clock = ClockReader::open(&node, cx.swarm)?;
    let mut inbox = OrderInbox::open(&node, cx.swarm)?;
    let mut remotes: Vec<Option<Remote>> = layout
        .hosts
        .iter()
        .enumerate()
        .map(|(h, host)| {
            (h != cx.me).then(|| {
                let mine: BTreeSet<usize> = host.agents.iter().copied().collect();
                let boundary: BTreeSet<usize> = host
                    .agents
                    .iter()
                    .flat_map(|&i| {
                        let p = &plans[i];
                        p.neighbors[..p.degree as usize].iter().map(|&j| j as usize)
                    })
                    .filter(|j| !mine.contains(j))
                    .collect();
                Remote {
                    agents: host.agents.clone(),
                    boundary: boundary.into_iter().collect(),
                    heard: None,
                    owes: None,
                    sent: None,
                    orders: 0,
                    port: VecDeque::new(),
                    port_next: 0,
                }
            })
        })
        .collect();
    // Readers of every state some host reads, writers of every remote agent's.
    let read: BTreeSet<usize> = remotes
        .iter()
        .flatten()
        .flat_map(|r| r.boundary.iter().copied())
        .collect();
    let mut readers: Vec<Option<StateReader>> = (0..layout.n).map(|_| None).collect();
    for &j in &read {
        readers[j] = Some(StateReader::open(&node, cx.swarm, j)?);
    }
    let mut writers: Vec<Option<StateWriter>> = (0..layout.n).map(|_| None).collect();
    for r in remotes.iter().flatten() {
        for &i in &r.agents {
            writers[i] =
                Some(StateWriter::open(&node, cx.swarm, i).map_err(|e| {
                    BridgeError::Plan(format!("taking agent {i}'s state writer: {e}"))
                })?);
        }
    }
    let mut orders: Vec<Delivered> = Vec::new();
    // The coordinator's port, where the other hosts' orders go, and since
    // when its writer has been held by someone else.
    let port = AttackSender::open(&node, cx.swarm)?;
    let mut port_busy: Option<Instant> = None;
    let mut last = clock.tick();
    let mut beat = (last.heartbeat, Instant::now());
    let spin = Duration::from_micros(plans.first().map_or(0, |p| p.spin_us));
    let mut idle = Instant::now();
    // Since when every host has answered, and how long the next tick took.
    let mut answered: Option<Instant> = None;
    let mut tick_waits = runtime::pace::StepClock::default();
    let mut wait = Duration::ZERO;
    let mut meter = Meter::new(&layout.hosts[cx.me].name);
    let name = |h: usize| layout.hosts[h].name.clone();
    let watchdog = crate::Watchdog::start(layout, cx.me);
    loop {
        if let Some(s) = ended(signal) {
            return Err(BridgeError::Signal(s));
        }
        let mut busy = false;
        // What the other hosts sent.
        while let Some(bytes) = link.recv(wait)? {
            wait = Duration::ZERO;
            busy = true;
            let expect = cx.any(&[Kind::Hello, Kind::States, Kind::Fault, Kind::Orders]);
            let f = match frame::decode(&bytes, &expect) {
                Ok(f) => f,
                Err(err) => {
                    let from = frame::peek(&bytes)
                        .map(|(_, h)| usize::from(h))
                        .filter(|&h| h < layout.hosts.len() && h != cx.me);
                    if let Some(h) = from {
                        let _ = send(
                            cx,
                            link,
                            h,
                            Kind::Fault,
                            last.step,
                            err.to_string().into_bytes(),
                            Vec::new(),
                        );
                    }
                    return Err(BridgeError::Frame {
                        from: from.map_or_else(|| "an unknown host".into(), name),
                        err,
                    });
                }
            };
            let h = usize::from(f.host);
            let Some(Some(r)) = remotes.get_mut(h) else {
                return Err(BridgeError::Plan(format!(
                    "a frame from host #{h}, which is not another host of this swarm"
                )));
            };
            r.heard = Some(Instant::now());
            watchdog.heard(h);
            match f.kind {
                Kind::Hello if f.step == protocol::NO_STEP => {
                    // It has no plan yet: send it, and from then on it owes
                    // the states of step 0. (A hello sent again while the
                    // plan was on its way is answered again; a host that
                    // restarts mid-run is refused when its states of step 0
                    // come: a run does not take a host back.)
                    send(cx, link, h, Kind::Plan, 0, plan_bytes.clone(), Vec::new())?;
                    r.owes.get_or_insert(0);
                    tracing::info!(host = %name(h), "host joined: plan sent");
                }
                Kind::States => {
                    let want = r.owes.ok_or_else(|| {
                        BridgeError::Plan(format!("host {:?} sent states before its plan", name(h)))
                    })?;
                    let ids: Vec<usize> = f.states.iter().map(|(a, _)| *a as usize).collect();
                    if f.step != want || ids != r.agents {
                        return Err(BridgeError::Plan(format!(
                            "host {:?} sent states of step {} for agents {}, where step {want} of \
                             agents {} was due",
                            name(h),
                            f.step,
                            runtime::error::abbreviate(&ids),
                            runtime::error::abbreviate(&r.agents)
                        )));
                    }
                    for (a, x) in &f.states {
                        if let Some(w) = &writers[*a as usize] {
                            w.publish(agent::protocol::StateSample {
                                step: f.step,
                                x: *x,
                            });
                        }
                    }
                    r.owes = None;
                    if remotes.iter().flatten().all(|r| r.owes.is_none()) {
                        meter.answered();
                        answered = Some(Instant::now());
                    }
                }
                Kind::Orders => {
                    let from = frame::orders_of(&f.records)
                        .map_err(|err| BridgeError::Frame { from: name(h), err })?;
                    // A host's bridge sends up no more than a port's ring
                    // ahead of the receipts it wrote.
                    if r.port.len() + from.len() > protocol::ATTACK_SLOTS {
                        return Err(BridgeError::Plan(format!(
                            "host {:?} sent {} orders while {} of its port wait for their \
                             receipts (a port holds {})",
                            name(h),
                            from.len(),
                            r.port.len(),
                            protocol::ATTACK_SLOTS
                        )));
                    }
                    for d in from {
                        if d.sequence != r.port_next {
                            return Err(BridgeError::Plan(format!(
                                "host {:?} sent its port's order {} where order {} was due",
                                name(h),
                                d.sequence,
                                r.port_next
                            )));
                        }
                        r.port_next += 1;
                        tracing::info!(host = %name(h), sequence = d.sequence, "an order from the host's port");
                        r.port.push_back(Pending {
                            local: d.sequence,
                            state: Stage::Queued(Box::new(AttackOrder {
                                origin: h as u32 + 1,
                                ..d.order
                            })),
                        });
                    }
                }
                Kind::Fault => {
                    return Err(BridgeError::HostFault {
                        host: name(h),
                        step: f.step,
                        why: String::from_utf8_lossy(&f.records).into_owned(),
                    });
                }
                _ => {}
            }
        }
        // The other hosts' orders, onto the coordinator's port while it has room.
        for r in remotes.iter_mut().flatten() {
            for p in r.port.iter_mut() {
                let Stage::Queued(order) = &p.state else {
                    continue;
                };
                match port.send(&node, order, Instant::now()) {
                    Ok(s) => {
                        p.state = Stage::Appended(s);
                        port_busy = None;
                        busy = true;
                    }
                    // Full: the next pass.
                    Err(SendError::Full { .. }) => break,
                    // Another attacker appends, or died holding the writer.
                    Err(SendError::Busy(_)) => {
                        let since = *port_busy.get_or_insert_with(Instant::now);
                        if since.elapsed() >= protocol::ATTACK_WRITER_RECLAIM {
                            let _ = node.try_cleanup_dead_nodes();
                            port_busy = None;
                        }
                        break;
                    }
                    Err(e) => {
                        return Err(BridgeError::Plan(format!(
                            "appending another host's order to the coordinator's port: {e}"
                        )));
                    }
                }
            }
        }
        // What the coordinator wrote.
        let tick = clock.tick();
        if tick.heartbeat != beat.0 {
            beat = (tick.heartbeat, Instant::now());
        } else if beat.1.elapsed() >= SILENCE {
            return Err(BridgeError::CoordinatorSilent {
                step: tick.step,
                silent: beat.1.elapsed().as_secs_f64(),
            });
        }
        if tick != last
            || remotes
                .iter()
                .flatten()
                .any(|r| r.heard.is_some() && r.sent.is_none())
        {
            busy = true;
            if tick.command == protocol::Command::RUN
                && (last.command != protocol::Command::RUN || last.step != tick.step)
            {
                meter.step(link);
                if let Some(t) = answered.take()
                    && paced
                {
                    tick_waits.push(t.elapsed());
                }
            }
            let upto = tick.orders as usize;
            if orders.len() < upto {
                let from = orders.len();
                inbox.drain_delivered(tick.orders, &mut |d| orders.push(d));
                // Receipts of the other hosts' orders among them.
                for d in &orders[from..] {
                    for r in remotes.iter_mut().flatten() {
                        for p in r.port.iter_mut() {
                            if matches!(p.state, Stage::Appended(s) if s == d.sequence) {
                                p.state = Stage::Done(OrderReceipt::of(p.local, d));
                            }
                        }
                    }
                }
            }
            for (h, r) in remotes.iter_mut().enumerate() {
                // Only hosts that said hello, and each tick once.
                let Some(r) = r else { continue };
                if r.heard.is_none() || r.sent == Some(tick) {
                    continue;
                }
                // A host that has not sent its x(0) yet gets the ticks before
                // step 0 (the heartbeat), never a step: the coordinator runs
                // step 0 only once every x(0) is in.
                let new_step = tick.command == protocol::Command::RUN
                    && r.sent
                        .is_none_or(|s| s.command != protocol::Command::RUN || s.step != tick.step);
                let mut receipts = Vec::new();
                while let Some(Pending {
                    state: Stage::Done(receipt),
                    ..
                }) = r.port.front()
                {
                    receipts.push(*receipt);
                    r.port.pop_front();
                }
                let records = TickRecords {
                    tick,
                    orders: orders.iter().take(upto).skip(r.orders).copied().collect(),
                    receipts,
                };
                let states = if new_step {
                    let mut states = Vec::with_capacity(r.boundary.len());
                    for &j in &r.boundary {
                        let s = readers[j].as_ref().map(|x| x.sample(tick.step));
                        match s {
                            Some(s) if s.step == tick.step => states.push((j as u32, s.x)),
                            _ => {
                                return Err(BridgeError::Plan(format!(
                                    "agent {j}'s state of step {} is not on the coordinator's board \
                                     at its tick",
                                    tick.step
                                )));
                            }
                        }
                    }
                    states
                } else {
                    Vec::new()
                };
                send(
                    cx,
                    link,
                    h,
                    Kind::Tick,
                    tick.step,
                    records.to_bytes(),
                    states,
                )?;
                if new_step {
                    r.owes = Some(tick.step + 1);
                    meter.asked();
                }
                r.sent = Some(tick);
                r.orders = upto.max(r.orders);
            }
            last = tick;
            watchdog.at(tick.step);
            if tick.command.ends() {
                // Every host has it; frames are queued in order behind it.
                std::thread::sleep(Duration::from_millis(50));
                return if tick.command == protocol::Command::STOP {
                    Ok(meter.read(link))
                } else {
                    Err(BridgeError::Aborted { step: tick.step })
                };
            }
        }
        for (h, r) in remotes.iter().enumerate() {
            if let Some(Remote { heard: Some(t), .. }) = r
                && t.elapsed() >= SILENCE
            {
                return Err(BridgeError::HostSilent {
                    host: name(h),
                    step: last.step,
                    silent: t.elapsed().as_secs_f64(),
                });
            }
        }
        if busy {
            idle = Instant::now();
        } else if remotes.iter().flatten().any(|r| r.owes.is_some()) {
            wait = LINK_WAIT;
        } else if idle.elapsed() < spin && !paced {
            std::thread::yield_now();
        } else {
            // Paced, the first nap sleeps most of the period at once.
            std::thread::sleep(runtime::pace::next_nap(
                idle.elapsed(),
                tick_waits.first_nap(),
            ));
        }
    }
}

fn send(
    cx: &Context<'_>,
    link: &impl Link,
    to: usize,
    kind: Kind,
    step: u64,
    records: Vec<u8>,
    states: Vec<(u32, law::State)>,
) -> Result<(), BridgeError> {
    let bytes = cx.frame(kind, step, records, states);
    let t = Instant::now();
    link.send(to, &bytes)?;
    if t.elapsed() >= Duration::from_millis(100) {
        tracing::warn!(
            host = %cx.layout.hosts[to].name,
            ms = t.elapsed().as_millis() as u64,
            "a send to the host blocked"
        );
    }
    Ok(())
}
