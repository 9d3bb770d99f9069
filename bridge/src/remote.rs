//! The bridge of a host without the coordinator: it says hello to the hub
//! until the plan comes, creates this host's boards from the plan's bytes,
//! starts its agents (or waits for agents started here), and then, per step,
//! writes what the hub sent — the orders, the other hosts' states its agents
//! read, the tick — wakes its sleepers, waits for its agents' next states and
//! sends them up. What this host's attack port takes goes up as it comes; its
//! receipts come down with the ticks ([`crate::hub`] says how). It refreshes
//! this host's heartbeat only with the hub's ticks (and, while it starts the
//! agents, with its own): when the hub falls silent, this host's agents stop
//! by themselves, and so does the bridge, leaving nothing behind. It tells the
//! hub it lives at least every [`HELLO_PERIOD`], also while its agents join.
//!
//! **Waiting.** For the hub's frames it blocks on the link, which wakes it
//! when one comes; for its agents' states it yields for the plan's spin
//! budget, then blocks on the link in naps of 1/8 of the time waited
//! ([`runtime::pace::next_nap`]), as the coordinator waits for states. With
//! nothing spinning (a paced or blocking swarm) the first nap is 7/8 of the
//! shortest recent turn of its agents ([`runtime::pace::StepClock`]), so a
//! step costs it a few wake-ups, not one per nap from 20 µs up. (That nap
//! cannot feed on itself: the agents' turn does not wait for the bridge.)

use crate::frame::{self, Kind, TickRecords};
use crate::link::Link;
use crate::meter::Meter;
use crate::{BridgeError, Context, LINK_WAIT, SILENCE, ended};
use agent::protocol::wire::Wire;
use agent::protocol::{self, AgentPlan, Command, Delivered, StateSample, SwarmInfo, Tick};
use rundir::hosts::BridgeStats;
use runtime::host::Host;
use std::process::Child;
use std::sync::atomic::AtomicUsize;
use std::time::{Duration, Instant};

/// How often a host says hello before the plan comes, and at least how often
/// it sends anything at all while it idles (the hub's proof that it lives).
pub const HELLO_PERIOD: Duration = Duration::from_millis(100);

/// How this host's agents are started.
#[derive(Debug, Clone)]
pub struct Agents {
    /// The agent binary; None: agents are started by someone else (`--join`).
    pub bin: Option<std::path::PathBuf>,
    /// How long to wait for the hub, and then for the agents.
    pub join_timeout: Duration,
}

/// Runs this host's share of the swarm until the hub ends the run; says what
/// that took.
pub fn run(
    cx: &Context<'_>,
    link: &impl Link,
    agents: &Agents,
    signal: &AtomicUsize,
) -> Result<BridgeStats, BridgeError> {
    let plans = wait_for_plan(cx, link, agents.join_timeout, signal)?;
    let layout = cx.layout;
    let local: Vec<bool> = (0..layout.n)
        .map(|i| layout.host_of(i) == Some(cx.me))
        .collect();
    let mut host = match Host::create(cx.swarm, &plans, &local, protocol::BRIDGE_NODE) {
        Ok(host) => host,
        Err(e) => {
            // The hub hears why (nothing of the swarm is left on this host).
            let e = BridgeError::from(e);
            let why = e.to_string().into_bytes();
            let _ = cx.send(link, cx.layout.coordinator, Kind::Fault, 0, why, Vec::new());
            return Err(e);
        }
    };
    let mut side = Side {
        cx,
        children: Vec::new(),
        local: layout.hosts[cx.me].agents.clone(),
        tick: Tick::INITIAL,
    };
    let spin = Duration::from_micros(plans.first().map_or(0, |p| p.spin_us));
    let result = side.serve(&mut host, link, agents, spin, signal);
    if let Err(e) = &result {
        // Tell the hub why, if it still listens.
        let _ = cx.send(
            link,
            cx.layout.coordinator,
            Kind::Fault,
            side.tick.step,
            e.to_string().into_bytes(),
            Vec::new(),
        );
    }
    side.stop(&mut host, result.is_ok());
    result
}

/// Says hello until the hub answers with the plan (or refuses).
fn wait_for_plan(
    cx: &Context<'_>,
    link: &impl Link,
    timeout: Duration,
    signal: &AtomicUsize,
) -> Result<Vec<AgentPlan>, BridgeError> {
    let start = Instant::now();
    let hub = cx.layout.coordinator;
    loop {
        if let Some(s) = ended(signal) {
            return Err(BridgeError::Signal(s));
        }
        if start.elapsed() >= timeout {
            return Err(BridgeError::HubNeverAnswered {
                hub: cx.layout.hosts[hub].name.clone(),
                endpoint: cx.layout.hosts[hub].endpoint.to_string(),
                waited: timeout.as_secs_f64(),
            });
        }
        cx.hello(link, hub, protocol::NO_STEP)?;
        if let Some(bytes) = link.recv(HELLO_PERIOD)? {
            let f = frame::decode(&bytes, &cx.expect(&[Kind::Plan, Kind::Fault], hub)).map_err(
                |e| BridgeError::Frame {
                    from: cx.layout.hosts[hub].name.clone(),
                    err: e,
                },
            )?;
            if f.kind == Kind::Fault {
                return Err(BridgeError::Refused {
                    by: cx.layout.hosts[hub].name.clone(),
                    why: String::from_utf8_lossy(&f.records).into_owned(),
                });
            }
            return plans_of(cx, &f.records);
        }
    }
}

/// The swarm's facts and N plans, as the coordinator wrote them.
fn plans_of(cx: &Context<'_>, records: &[u8]) -> Result<Vec<AgentPlan>, BridgeError> {
    let bad = |why: String| BridgeError::Plan(why);
    let (info, rest) = records.split_at_checked(SwarmInfo::SIZE).ok_or_else(|| {
        bad(format!(
            "{} bytes, not even the swarm's facts",
            records.len()
        ))
    })?;
    let info = SwarmInfo::from_bytes(info).map_err(|e| bad(e.to_string()))?;
    if info.n_agents as usize != cx.layout.n || rest.len() != cx.layout.n * AgentPlan::SIZE {
        return Err(bad(format!(
            "the hub's plan is for {} agents in {} bytes; the hosts file has {}",
            info.n_agents,
            rest.len(),
            cx.layout.n
        )));
    }
    let plans: Vec<AgentPlan> = rest
        .chunks_exact(AgentPlan::SIZE)
        .map(AgentPlan::from_bytes)
        .collect::<Result<_, _>>()
        .map_err(|e| bad(e.to_string()))?;
    let n = cx.layout.n;
    for (i, p) in plans.iter().enumerate() {
        if p.id as usize != i || p.dim as usize != cx.dim {
            return Err(bad(format!(
                "plan {i} is agent {}'s of dimension {} (expected agent {i}, dimension {})",
                p.id, p.dim, cx.dim
            )));
        }
        // What this host's boards are sized from and its agents index with.
        if p.degree as usize > protocol::MAX_DEGREE || p.group as usize >= n || p.leader > 1 {
            return Err(bad(format!(
                "plan {i} has degree {}, wake group {}, leader flag {} (at most degree {}, a \
                 group below {n}, a flag of 0 or 1)",
                p.degree,
                p.group,
                p.leader,
                protocol::MAX_DEGREE
            )));
        }
        let nbrs = &p.neighbors[..p.degree as usize];
        if nbrs.iter().any(|&j| j as usize >= n || j as usize == i)
            || nbrs.windows(2).any(|w| w[0] >= w[1])
        {
            return Err(bad(format!(
                "plan {i}'s neighbours {nbrs:?} are not distinct other agents of {n}, ascending"
            )));
        }
        let floats = p.a.iter().chain(&p.b).chain(&p.k).chain(&p.x0).chain(&p.h);
        if !floats.chain(&p.neighbor_h).all(|v| v.is_finite()) {
            return Err(bad(format!("plan {i} holds a NaN or infinite number")));
        }
    }
    Ok(plans)
}

/// What crossed this host's port and board, counted: deliveries written,
/// this host's port's orders sent up and their receipts written.
#[derive(Debug, Default)]
struct Counts {
    delivered: u64,
    port_sent: u64,
    receipted: u64,
}

/// This host's side of the run.
struct Side<'a> {
    cx: &'a Context<'a>,
    children: Vec<(usize, Child)>,
    local: Vec<usize>,
    tick: Tick,
}

impl Side<'_> {
    fn serve(
        &mut self,
        host: &mut Host,
        link: &impl Link,
        agents: &Agents,
        spin: Duration,
        signal: &AtomicUsize,
    ) -> Result<BridgeStats, BridgeError> {
        let cx = self.cx;
        let mut meter = Meter::new(&cx.layout.hosts[cx.me].name);
        let hub = cx.layout.coordinator;
        let hub_name = cx.layout.hosts[hub].name.clone();
        // The writers of the agents that run elsewhere: this host's copy of
        // their states is the bridge's to write.
        let mut remote = Vec::new();
        for i in (0..cx.layout.n).filter(|i| self.local.binary_search(i).is_err()) {
            remote.push((i, host.writer(i)?));
        }
        // The tick before step 0, before the first agent can look for it
        // (the hub's heartbeats refresh it).
        host.publish(self.tick);
        self.spawn_agents(host, link, agents)?;
        let mut awaiting = Some(0u64);
        let joined_by = Instant::now() + agents.join_timeout;
        let (mut heard, mut sent, mut scanned) = (Instant::now(), Instant::now(), Instant::now());
        // Since when this host's agents' states are awaited.
        let mut since = Instant::now();
        // How long this host's agents took of late (steps after 0): with
        // nothing spinning, the first nap of a wait for their states.
        let mut turns = runtime::pace::StepClock::default();
        let mut counts = Counts::default();
        let mut ran: Option<u64> = None;
        loop {
            if let Some(s) = ended(signal) {
                return Err(BridgeError::Signal(s));
            }
            let mut busy = false;
            // An attacker appends only while fewer than a ring's worth wait
            // for their receipts: the slots read here are not overwritten yet
            // (a count beyond that was not written by an attacker, and is not
            // followed past the ring).
            let appended = host
                .attack()
                .count()
                .min(counts.receipted + protocol::ATTACK_SLOTS as u64);
            if appended > counts.port_sent {
                let up: Vec<Delivered> = (counts.port_sent..appended)
                    .map(|s| Delivered {
                        sequence: s,
                        order: host.attack().order(s),
                    })
                    .collect();
                cx.send(
                    link,
                    cx.layout.coordinator,
                    Kind::Orders,
                    self.tick.step,
                    frame::order_records(&up),
                    Vec::new(),
                )?;
                tracing::info!(orders = up.len(), "orders of this host's port sent up");
                counts.port_sent = appended;
                busy = true;
            }
            if let Some(step) = awaiting {
                // Polled while it spins: read until the first agent not
                // there yet, and gather the states only once all are.
                let ready = self
                    .local
                    .iter()
                    .all(|&i| host.sample(i, step).step == step);
                let states = ready.then(|| {
                    self.local
                        .iter()
                        .map(|&i| (i as u32, host.sample(i, step).x))
                        .collect::<Vec<_>>()
                });
                if let Some(states) = states {
                    if step > 0 {
                        turns.push(since.elapsed());
                    }
                    cx.send(
                        link,
                        cx.layout.coordinator,
                        Kind::States,
                        step,
                        Vec::new(),
                        states,
                    )?;
                    meter.answered();
                    sent = Instant::now();
                    awaiting = None;
                    busy = true;
                } else if step == 0 && Instant::now() >= joined_by {
                    let missing: Vec<usize> = self
                        .local
                        .iter()
                        .copied()
                        .filter(|&i| host.sample(i, 0).step != 0)
                        .collect();
                    return Err(BridgeError::AgentsNeverJoined {
                        missing: runtime::error::abbreviate(&missing),
                        waited: agents.join_timeout.as_secs_f64(),
                    });
                }
            }
            let wait = match awaiting {
                _ if busy => Duration::ZERO,
                None => LINK_WAIT,
                Some(_) if since.elapsed() < spin => {
                    std::thread::yield_now();
                    Duration::ZERO
                }
                Some(_) => runtime::pace::next_nap(
                    since.elapsed(),
                    if spin.is_zero() {
                        turns.first_nap()
                    } else {
                        Duration::ZERO
                    },
                ),
            };
            if let Some(bytes) = link.recv(wait)? {
                let f = frame::decode(
                    &bytes,
                    &cx.expect(&[Kind::Tick, Kind::Fault, Kind::Plan], hub),
                )
                .map_err(|err| BridgeError::Frame {
                    from: hub_name.clone(),
                    err,
                })?;
                heard = Instant::now();
                if f.kind == Kind::Plan {
                    // The answer to a hello sent while the first was on its way.
                    continue;
                }
                if f.kind == Kind::Fault {
                    return Err(BridgeError::Refused {
                        by: hub_name.clone(),
                        why: String::from_utf8_lossy(&f.records).into_owned(),
                    });
                }
                let tick = self.take_tick(host, &f, &remote, &mut counts, &hub_name)?;
                self.tick = tick;
                host.publish(tick);
                host.wake(tick);
                if tick.command == Command::RUN && ran != Some(tick.step) {
                    ran = Some(tick.step);
                    awaiting = Some(tick.step + 1);
                    since = Instant::now();
                    meter.step(link);
                    meter.asked();
                }
                if tick.command.ends() {
                    return if tick.command == Command::STOP {
                        Ok(meter.read(link))
                    } else {
                        Err(BridgeError::Aborted { step: tick.step })
                    };
                }
            }
            if heard.elapsed() >= SILENCE {
                return Err(BridgeError::HubSilent {
                    hub: hub_name.clone(),
                    step: self.tick.step,
                    silent: heard.elapsed().as_secs_f64(),
                });
            }
            // Also while this host's agents join (or a step takes long): the
            // hub's proof that this host lives.
            if sent.elapsed() >= HELLO_PERIOD {
                cx.hello(link, cx.layout.coordinator, self.tick.step)?;
                sent = Instant::now();
            }
            if scanned.elapsed() >= HELLO_PERIOD {
                scanned = Instant::now();
                for (id, child) in &mut self.children {
                    if let Ok(Some(status)) = child.try_wait() {
                        return Err(BridgeError::AgentDied {
                            id: *id,
                            step: self.tick.step,
                            status: status.to_string(),
                        });
                    }
                }
            }
        }
    }

    /// Applies a tick frame from the hub to this host's boards: the orders
    /// delivered since (each once, in order, and all the tick counts), the
    /// receipts of this host's port's orders, the boundary's states. Returns
    /// the tick.
    fn take_tick(
        &self,
        host: &mut Host,
        f: &frame::Frame,
        remote: &[(usize, protocol::StateWriter)],
        counts: &mut Counts,
        hub_name: &str,
    ) -> Result<Tick, BridgeError> {
        let TickRecords {
            tick,
            orders,
            receipts,
        } = TickRecords::from_bytes(&f.records).map_err(|err| BridgeError::Frame {
            from: hub_name.to_string(),
            err,
        })?;
        if tick.step != f.step || tick.step < self.tick.step {
            return Err(BridgeError::Plan(format!(
                "a tick of step {} in a frame of step {} after step {}",
                tick.step, f.step, self.tick.step
            )));
        }
        // Each delivery once, in order, and all that the tick counts:
        // an agent skips an order the tick counts but its board lacks.
        for d in orders {
            if d.sequence != counts.delivered {
                return Err(BridgeError::Plan(format!(
                    "the hub sent delivery {} where delivery {} was due",
                    d.sequence, counts.delivered
                )));
            }
            host.deliver(d);
            counts.delivered += 1;
        }
        if tick.orders != counts.delivered {
            return Err(BridgeError::Plan(format!(
                "the hub's tick of step {} counts {} deliveries, of which it sent {}",
                tick.step, tick.orders, counts.delivered
            )));
        }
        for r in receipts {
            if r.sequence != counts.receipted || r.sequence >= counts.port_sent {
                return Err(BridgeError::Plan(format!(
                    "the hub sent the receipt of this host's order {} where order {} was \
                     due ({} sent up)",
                    r.sequence, counts.receipted, counts.port_sent
                )));
            }
            host.receipt(r);
            counts.receipted += 1;
        }
        for (agent, x) in &f.states {
            let at = remote.binary_search_by_key(&(*agent as usize), |(i, _)| *i);
            let Ok(at) = at else {
                return Err(BridgeError::Plan(format!(
                    "the hub sent agent {agent}'s state, which runs on this host"
                )));
            };
            remote[at].1.publish(StateSample {
                step: f.step,
                x: *x,
            });
        }
        Ok(tick)
    }

    /// Starts this host's agents (unless they are started by hand), keeping
    /// the hub and the agents started first hearing this host meanwhile.
    fn spawn_agents(
        &mut self,
        host: &Host,
        link: &impl Link,
        agents: &Agents,
    ) -> Result<(), BridgeError> {
        let Some(bin) = &agents.bin else {
            return Ok(());
        };
        let mut beat = Instant::now();
        for id in self.local.clone() {
            // Spawning many takes a while: the first agents, and the hub,
            // must keep hearing this host meanwhile.
            if beat.elapsed() >= HELLO_PERIOD {
                beat = Instant::now();
                self.keep_alive(host, link)?;
            }
            let child = runtime::children::spawn_agent(bin, self.cx.swarm, id, agents.join_timeout)
                .map_err(|err| BridgeError::Spawn {
                    id,
                    bin: bin.display().to_string(),
                    err: err.to_string(),
                })?;
            self.children.push((id, child));
        }
        Ok(())
    }

    /// While the bridge spawns this host's agents (and reads no frame): a
    /// hello tells the hub this host lives, and the tick, written again with
    /// a heartbeat of its own, tells the agents started first that their
    /// host's bridge does. (Agents only look for a heartbeat that changed.)
    fn keep_alive(&mut self, host: &Host, link: &impl Link) -> Result<(), BridgeError> {
        self.cx
            .hello(link, self.cx.layout.coordinator, self.tick.step)?;
        self.tick.heartbeat = self.tick.heartbeat.wrapping_add(1);
        host.publish(self.tick);
        Ok(())
    }

    /// Ends this host's agents (STOP when the run completed, ABORT otherwise),
    /// reaps them, and removes this host's share of the swarm.
    fn stop(&mut self, host: &mut Host, completed: bool) {
        let last = Tick {
            step: self.tick.step,
            command: if completed {
                Command::STOP
            } else {
                Command::ABORT
            },
            heartbeat: self.tick.heartbeat + 1,
            ..self.tick
        };
        if host.is_open() && !self.tick.command.ends() {
            host.publish(last);
            host.wake(last);
        }
        runtime::children::reap(&mut self.children);
        host.release();
        host.remove_files();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use agent::protocol::wire::Out;

    const HOSTS: &str = "insecure = true\n\
        [[host]]\nname = \"a\"\nagents = \"0-1\"\nendpoint = \"tcp/127.0.0.1:7447\"\n\
        [[host]]\nname = \"b\"\nagents = \"2-3\"\nendpoint = \"tcp/127.0.0.1:7448\"\n";

    /// A ring of four agents of dimension 2, as the hub would send it.
    fn plans() -> Vec<AgentPlan> {
        (0..4u64)
            .map(|i| {
                let mut p = AgentPlan {
                    id: i,
                    dim: 2,
                    degree: 2,
                    group: i / 2 * 2,
                    leader: u64::from(i % 2 == 0),
                    ..AgentPlan::EMPTY
                };
                let mut nbrs = [(i + 3) % 4, (i + 1) % 4];
                nbrs.sort_unstable();
                p.neighbors[..2].copy_from_slice(&nbrs);
                p
            })
            .collect()
    }

    fn bytes(plans: &[AgentPlan]) -> Vec<u8> {
        let info = SwarmInfo {
            n_agents: plans.len() as u64,
            ready: 1,
        };
        let mut out = Out::default();
        info.put(&mut out);
        for p in plans {
            p.put(&mut out);
        }
        out.0
    }

    fn refusal(layout: &rundir::hosts::Layout, plans: &[AgentPlan]) -> String {
        let cx = Context {
            layout,
            me: 1,
            swarm: "s",
            hash: 0,
            dim: 2,
        };
        match plans_of(&cx, &bytes(plans)) {
            Ok(_) => String::new(),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn a_plan_that_this_host_could_not_run_safely_is_refused_by_name() {
        let layout = rundir::hosts::Layout::parse(HOSTS, 4).expect("hosts");
        assert_eq!(refusal(&layout, &plans()), "", "a sound plan is taken");
        let mut bad = plans();
        bad[1].degree = protocol::MAX_DEGREE as u64 + 1;
        assert!(refusal(&layout, &bad).contains("plan 1 has degree 33"));
        let mut bad = plans();
        bad[2].group = 4;
        assert!(refusal(&layout, &bad).contains("wake group 4"));
        let mut bad = plans();
        bad[3].neighbors[1] = 4;
        assert!(refusal(&layout, &bad).contains("plan 3's neighbours [0, 4]"));
        let mut bad = plans();
        bad[0].neighbors[..2].copy_from_slice(&[3, 1]);
        assert!(refusal(&layout, &bad).contains("ascending"));
        let mut bad = plans();
        bad[0].neighbors[0] = 0;
        assert!(refusal(&layout, &bad).contains("plan 0's neighbours"));
        let mut bad = plans();
        bad[2].k[1] = f64::NAN;
        assert!(refusal(&layout, &bad).contains("plan 2 holds a NaN"));
        let mut bad = plans();
        bad[1].id = 3;
        assert!(refusal(&layout, &bad).contains("plan 1 is agent 3's"));
        assert!(refusal(&layout, &plans()[..3]).contains("for 3 agents"));
    }
}
