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
    let mut hub = Hub::open(cx, paced)?;
    loop {
        if let Some(s) = ended(signal) {
            return Err(BridgeError::Signal(s));
        }
        let mut busy = hub.receive(link)?;
        busy |= hub.append_orders()?;
        match hub.forward(link)? {
            Forwarded::Ended(ended) => return ended,
            Forwarded::Sent => busy = true,
            Forwarded::Nothing => {}
        }
        hub.check_hosts()?;
        hub.idle(busy);
    }
}

/// What [`Hub::forward`] did.
enum Forwarded {
    /// The coordinator wrote nothing new.
    Nothing,
    /// A new tick went to the hosts.
    Sent,
    /// The tick ended the run: how.
    Ended(Result<BridgeStats, BridgeError>),
}

/// The hub's state over a run: the coordinator's boards it reads and writes,
/// each other host, and its pacing.
struct Hub<'c, 'l> {
    cx: &'c Context<'l>,
    paced: bool,
    node: protocol::SwarmNode,
    /// The plan board's bytes, as every host gets them.
    plan_bytes: Vec<u8>,
    clock: ClockReader,
    inbox: OrderInbox,
    /// None for this host.
    remotes: Vec<Option<Remote>>,
    /// Readers of every state some host reads, writers of every remote agent's.
    readers: Vec<Option<StateReader>>,
    writers: Vec<Option<StateWriter>>,
    /// Every order delivered so far, in the coordinator's sequence.
    orders: Vec<Delivered>,
    /// The coordinator's port, where the other hosts' orders go, and since
    /// when its writer has been held by someone else.
    port: AttackSender,
    port_busy: Option<Instant>,
    /// The last tick forwarded, and the coordinator's heartbeat with when it
    /// last changed.
    last: Tick,
    beat: (u64, Instant),
    spin: Duration,
    idle: Instant,
    /// Since when every host has answered, and how long the next tick took.
    answered: Option<Instant>,
    tick_waits: runtime::pace::StepClock,
    /// How long the next receive blocks on the link.
    wait: Duration,
    meter: Meter,
    watchdog: std::sync::Arc<crate::Watchdog>,
}

impl<'c, 'l> Hub<'c, 'l> {
    /// Opens the coordinator's boards and finds, for every other host, its
    /// agents and the states they read from elsewhere.
    fn open(cx: &'c Context<'l>, paced: bool) -> Result<Self, BridgeError> {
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
        let clock = ClockReader::open(&node, cx.swarm)?;
        let inbox = OrderInbox::open(&node, cx.swarm)?;
        let remotes: Vec<Option<Remote>> = layout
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
                writers[i] = Some(StateWriter::open(&node, cx.swarm, i).map_err(|e| {
                    BridgeError::Plan(format!("taking agent {i}'s state writer: {e}"))
                })?);
            }
        }
        let port = AttackSender::open(&node, cx.swarm)?;
        let last = clock.tick();
        Ok(Hub {
            cx,
            paced,
            plan_bytes: plan_bytes.0,
            clock,
            inbox,
            remotes,
            readers,
            writers,
            orders: Vec::new(),
            port,
            port_busy: None,
            beat: (last.heartbeat, Instant::now()),
            last,
            spin: Duration::from_micros(plans.first().map_or(0, |p| p.spin_us)),
            idle: Instant::now(),
            answered: None,
            tick_waits: runtime::pace::StepClock::default(),
            wait: Duration::ZERO,
            meter: Meter::new(&layout.hosts[cx.me].name),
            watchdog: crate::Watchdog::start(layout, cx.me),
            node,
        })
    }

    fn name(&self, h: usize) -> String {
        self.cx.layout.hosts[h].name.clone()
    }

    /// Takes what the other hosts sent: hellos (answered with the plan),
    /// states (into the coordinator's boards), their ports' orders (queued),
    /// faults. Returns whether anything came.
    fn receive(&mut self, link: &impl Link) -> Result<bool, BridgeError> {
        let (cx, layout) = (self.cx, self.cx.layout);
        let mut busy = false;
        while let Some(bytes) = link.recv(self.wait)? {
            self.wait = Duration::ZERO;
            busy = true;
            let expect = cx.any(&[Kind::Hello, Kind::States, Kind::Fault, Kind::Orders]);
            let f = match frame::decode(&bytes, &expect) {
                Ok(f) => f,
                Err(err) => {
                    let from = frame::peek(&bytes)
                        .map(|(_, h)| usize::from(h))
                        .filter(|&h| h < layout.hosts.len() && h != cx.me);
                    if let Some(h) = from {
                        let _ = cx.send(
                            link,
                            h,
                            Kind::Fault,
                            self.last.step,
                            err.to_string().into_bytes(),
                            Vec::new(),
                        );
                    }
                    return Err(BridgeError::Frame {
                        from: from.map_or_else(|| "an unknown host".into(), |h| self.name(h)),
                        err,
                    });
                }
            };
            let h = usize::from(f.host);
            let Some(Some(r)) = self.remotes.get_mut(h) else {
                return Err(BridgeError::Plan(format!(
                    "a frame from host #{h}, which is not another host of this swarm"
                )));
            };
            // In range: only the other hosts have a remote.
            let name = &layout.hosts[h].name;
            r.heard = Some(Instant::now());
            self.watchdog.heard(h);
            match f.kind {
                Kind::Hello if f.step == protocol::NO_STEP => {
                    // It has no plan yet: send it, and from then on it owes
                    // the states of step 0. (A hello sent again while the
                    // plan was on its way is answered again; a host that
                    // restarts mid-run is refused when its states of step 0
                    // come: a run does not take a host back.)
                    cx.send(link, h, Kind::Plan, 0, self.plan_bytes.clone(), Vec::new())?;
                    r.owes.get_or_insert(0);
                    tracing::info!(host = %name, "host joined: plan sent");
                }
                Kind::States => {
                    let want = r.owes.ok_or_else(|| {
                        BridgeError::Plan(format!("host {name:?} sent states before its plan"))
                    })?;
                    let ids: Vec<usize> = f.states.iter().map(|(a, _)| *a as usize).collect();
                    if f.step != want || ids != r.agents {
                        return Err(BridgeError::Plan(format!(
                            "host {name:?} sent states of step {} for agents {}, where step {want} of \
                             agents {} was due",
                            f.step,
                            runtime::error::abbreviate(&ids),
                            runtime::error::abbreviate(&r.agents)
                        )));
                    }
                    for (a, x) in &f.states {
                        if let Some(w) = &self.writers[*a as usize] {
                            w.publish(agent::protocol::StateSample {
                                step: f.step,
                                x: *x,
                            });
                        }
                    }
                    r.owes = None;
                    if self.remotes.iter().flatten().all(|r| r.owes.is_none()) {
                        self.meter.answered();
                        self.answered = Some(Instant::now());
                    }
                }
                Kind::Orders => {
                    let from = frame::orders_of(&f.records).map_err(|err| BridgeError::Frame {
                        from: name.clone(),
                        err,
                    })?;
                    // A host's bridge sends up no more than a port's ring
                    // ahead of the receipts it wrote.
                    if r.port.len() + from.len() > protocol::ATTACK_SLOTS {
                        return Err(BridgeError::Plan(format!(
                            "host {name:?} sent {} orders while {} of its port wait for their \
                             receipts (a port holds {})",
                            from.len(),
                            r.port.len(),
                            protocol::ATTACK_SLOTS
                        )));
                    }
                    for d in from {
                        if d.sequence != r.port_next {
                            return Err(BridgeError::Plan(format!(
                                "host {name:?} sent its port's order {} where order {} was due",
                                d.sequence, r.port_next
                            )));
                        }
                        r.port_next += 1;
                        tracing::info!(host = %name, sequence = d.sequence, "an order from the host's port");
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
                        host: name.clone(),
                        step: f.step,
                        why: String::from_utf8_lossy(&f.records).into_owned(),
                    });
                }
                _ => {}
            }
        }
        Ok(busy)
    }

    /// Appends the other hosts' orders to the coordinator's port while it has
    /// room. Returns whether one was appended.
    fn append_orders(&mut self) -> Result<bool, BridgeError> {
        let mut busy = false;
        for r in self.remotes.iter_mut().flatten() {
            for p in r.port.iter_mut() {
                let Stage::Queued(order) = &p.state else {
                    continue;
                };
                match self.port.send(&self.node, order, Instant::now()) {
                    Ok(s) => {
                        p.state = Stage::Appended(s);
                        self.port_busy = None;
                        busy = true;
                    }
                    // Full: the next pass.
                    Err(SendError::Full { .. }) => break,
                    // Another attacker appends, or died holding the writer.
                    Err(SendError::Busy(_)) => {
                        let since = *self.port_busy.get_or_insert_with(Instant::now);
                        if since.elapsed() >= protocol::ATTACK_WRITER_RECLAIM {
                            let _ = self.node.try_cleanup_dead_nodes();
                            self.port_busy = None;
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
        Ok(busy)
    }

    /// Forwards what the coordinator wrote: each new tick, to every host that
    /// said hello, once, with the orders delivered since, the receipts of its
    /// port's orders and, for a new step, its boundary's states. Returns how
    /// the run ended, when the tick ends it.
    fn forward(&mut self, link: &impl Link) -> Result<Forwarded, BridgeError> {
        let tick = self.clock.tick();
        if tick.heartbeat != self.beat.0 {
            self.beat = (tick.heartbeat, Instant::now());
        } else if self.beat.1.elapsed() >= SILENCE {
            return Err(BridgeError::CoordinatorSilent {
                step: tick.step,
                silent: self.beat.1.elapsed().as_secs_f64(),
            });
        }
        if tick == self.last
            && !self
                .remotes
                .iter()
                .flatten()
                .any(|r| r.heard.is_some() && r.sent.is_none())
        {
            return Ok(Forwarded::Nothing);
        }
        let last = self.last;
        if tick.command == protocol::Command::RUN
            && (last.command != protocol::Command::RUN || last.step != tick.step)
        {
            self.meter.step(link);
            if let Some(t) = self.answered.take()
                && self.paced
            {
                self.tick_waits.push(t.elapsed());
            }
        }
        let upto = tick.orders as usize;
        if self.orders.len() < upto {
            let from = self.orders.len();
            let orders = &mut self.orders;
            self.inbox
                .drain_delivered(tick.orders, &mut |d| orders.push(d));
            // Receipts of the other hosts' orders among them.
            for d in &self.orders[from..] {
                for r in self.remotes.iter_mut().flatten() {
                    for p in r.port.iter_mut() {
                        if matches!(p.state, Stage::Appended(s) if s == d.sequence) {
                            p.state = Stage::Done(OrderReceipt::of(p.local, d));
                        }
                    }
                }
            }
        }
        for h in 0..self.remotes.len() {
            self.send_tick(link, h, tick, upto)?;
        }
        self.last = tick;
        self.watchdog.at(tick.step);
        if tick.command.ends() {
            // Every host has it; frames are queued in order behind it.
            std::thread::sleep(Duration::from_millis(50));
            return Ok(Forwarded::Ended(
                if tick.command == protocol::Command::STOP {
                    Ok(self.meter.read(link))
                } else {
                    Err(BridgeError::Aborted { step: tick.step })
                },
            ));
        }
        Ok(Forwarded::Sent)
    }

    /// Sends `tick` to host `h`, if it said hello and has not had it.
    fn send_tick(
        &mut self,
        link: &impl Link,
        h: usize,
        tick: Tick,
        upto: usize,
    ) -> Result<(), BridgeError> {
        let Some(r) = &mut self.remotes[h] else {
            return Ok(());
        };
        if r.heard.is_none() || r.sent == Some(tick) {
            return Ok(());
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
            orders: self
                .orders
                .iter()
                .take(upto)
                .skip(r.orders)
                .copied()
                .collect(),
            receipts,
        };
        let states = if new_step {
            let mut states = Vec::with_capacity(r.boundary.len());
            for &j in &r.boundary {
                let s = self.readers[j].as_ref().map(|x| x.sample(tick.step));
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
        self.cx
            .send(link, h, Kind::Tick, tick.step, records.to_bytes(), states)?;
        if new_step {
            r.owes = Some(tick.step + 1);
            self.meter.asked();
        }
        r.sent = Some(tick);
        r.orders = upto.max(r.orders);
        Ok(())
    }

    /// A host silent for [`SILENCE`] ends the run, named with the step.
    fn check_hosts(&self) -> Result<(), BridgeError> {
        for (h, r) in self.remotes.iter().enumerate() {
            if let Some(Remote { heard: Some(t), .. }) = r
                && t.elapsed() >= SILENCE
            {
                return Err(BridgeError::HostSilent {
                    host: self.name(h),
                    step: self.last.step,
                    silent: t.elapsed().as_secs_f64(),
                });
            }
        }
        Ok(())
    }

    /// Waits for what comes next: blocks on the link while a host owes its
    /// states, else yields for the spin budget (free-running), else naps.
    fn idle(&mut self, busy: bool) {
        if busy {
            self.idle = Instant::now();
        } else if self.remotes.iter().flatten().any(|r| r.owes.is_some()) {
            self.wait = LINK_WAIT;
        } else if self.idle.elapsed() < self.spin && !self.paced {
            std::thread::yield_now();
        } else {
            // Paced, the first nap sleeps most of the period at once.
            std::thread::sleep(runtime::pace::next_nap(
                self.idle.elapsed(),
                self.tick_waits.first_nap(),
            ));
        }
    }
}
